"""Software in the loop: a scenario (SPEC §10) flown in real time by real processes.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextlib
import ctypes
import errno
import json
import math
import os
import random
import signal
import socket
import subprocess
import sys
import threading
import weakref
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np

from swarm_agent.config.plan import UavPlan, plan_run
from swarm_agent.config.scenario import Scenario, UavSpec
from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.params import BehaviourParams

SAMPLE_PERIOD_S = 0.1
"""Trajectory sampling period (10 Hz, as ``swarm-agent sim``)."""
FAST_AUTOPILOT_PARAMS: dict[str, float] = {"MPC_TKO_SPEED": 3.0, "MPC_LAND_SPEED": 3.0}
"""``--fast``: climb and descend at 3 m/s (the mission itself is flown unchanged)."""
PORT_RANGE = (20000, 32000)
"""Below Linux's ephemeral ports (32768–60999), so an outgoing socket never takes one."""
RADIO_BROADCAST_ADDR = "127.255.255.255"
#: Agent states after which the mission proper is over.
MISSION_OVER = frozenset({"AT_GOAL", "LANDING", "DONE", "ALARM"})
#: Agent states before START.
BEFORE_START = frozenset({"IDLE", "PREPARING"})
POLL_S = 0.2
"""How often the logs are read."""
FC_PREFIX = "FC_"
"""``state`` prefix for a UAV whose agent died: the autopilot's flight mode follows."""


class SitlError(Exception):
    """The run could not be set up or carried out (not a bad scenario: that is ConfigError)."""


@dataclass(frozen=True)
class SitlOptions:
    """How to run a scenario in SITL."""

    autopilot: Literal["sim", "px4", "ardupilot"] = "sim"
    px4_build: Path | None = None
    """PX4 build directory (``--autopilot px4``); None: search (see ``sitl.px4``)."""
    ardupilot_build: Path | None = None
    """ArduPilot tree (``--autopilot ardupilot``); None: search (see ``sitl.ardupilot``)."""
    autopilot_params: Mapping[str, float] = field(default_factory=dict)
    """PX4 parameters for every autopilot (``autopilot-sim --param`` or ``PX4_PARAM_*``)."""
    fast: bool = False
    """Fast take-off and landing (``FAST_AUTOPILOT_PARAMS``) to save wall time."""
    seed: int = 0
    """Recorded in metrics.json (a SITL run is not reproducible to the bit anyway)."""
    figures: bool = True
    start_timeout_s: float = 120.0
    """How long the agents may take to reach AT_START (connect, arm, take off)."""
    landing_grace_s: float = 60.0
    """After the duration limit and LAND, how long the agents get to land and exit."""
    stop_grace_s: float = 10.0
    """After SIGTERM, how long a process gets before SIGKILL."""

    def autopilot_param_set(self) -> dict[str, float]:
        fast = FAST_AUTOPILOT_PARAMS
        if self.autopilot == "ardupilot":
            from swarm_agent.sitl.ardupilot import FAST_PARAMS as fast
        return {**(fast if self.fast else {}), **self.autopilot_params}


# ------------------------------------------------------------------------------ processes

_children: weakref.WeakSet[Child] = weakref.WeakSet()
"""Every child still known, for the last-resort ``kill_all``."""


def _pdeathsig() -> Callable[[], None] | None:
    """A ``preexec_fn`` asking Linux to SIGTERM the child when we die (None elsewhere)."""
    if not sys.platform.startswith("linux"):
        return None
    try:
        prctl = ctypes.CDLL(None, use_errno=True).prctl
    except (OSError, AttributeError):
        return None

    def preexec() -> None:
        prctl(1, signal.SIGTERM)  # PR_SET_PDEATHSIG

    return preexec


_PREEXEC = _pdeathsig()


class Child:
    """One child process: started at once, reaped by ``wait4`` in a thread so its own CPU
    time is known exactly, stopped with SIGTERM then SIGKILL."""

    def __init__(
        self,
        name: str,
        argv: Sequence[str],
        *,
        output: Path,
        env: Mapping[str, str] | None = None,
        cwd: Path | None = None,
    ) -> None:
        self.name = name
        self.argv = list(argv)
        self._loop = asyncio.get_running_loop()
        self.started_s = self._loop.time()
        self.exit_s: float | None = None
        self.cpu_s: float | None = None
        """User + system CPU seconds of the process, once it has exited."""
        self._exited: asyncio.Future[int] = self._loop.create_future()
        self._lock = threading.Lock()
        self._returncode: int | None = None
        output.parent.mkdir(parents=True, exist_ok=True)
        with output.open("wb") as fh:
            self._proc = subprocess.Popen(
                self.argv,
                stdin=subprocess.DEVNULL,
                stdout=fh,
                stderr=subprocess.STDOUT,
                env=dict(env) if env is not None else None,
                cwd=cwd,
                start_new_session=True,
                preexec_fn=_PREEXEC,
            )
        self.pid = self._proc.pid
        self.output = output
        _children.add(self)
        threading.Thread(target=self._reap, name=f"reap-{name}", daemon=True).start()

    def _reap(self) -> None:
        cpu: float | None = None
        while True:
            try:
                _, status, usage = os.wait4(self.pid, 0)
                code = os.waitstatus_to_exitcode(status)
                cpu = usage.ru_utime + usage.ru_stime
                break
            except InterruptedError:
                continue
            except ChildProcessError:  # reaped elsewhere: exit status unknown
                code = -1
                break
        with self._lock:
            self._returncode = code
            self._proc.returncode = code  # Popen must never wait for it or signal it again
        with contextlib.suppress(RuntimeError):  # the loop may be gone (interpreter exit)
            self._loop.call_soon_threadsafe(self._done, code, cpu)

    def _done(self, code: int, cpu: float | None) -> None:
        self.exit_s = self._loop.time()
        self.cpu_s = cpu
        if not self._exited.done():
            self._exited.set_result(code)

    def last_output(self, max_chars: int = 300) -> str:
        """The last non-empty line the process printed."""
        try:
            with self.output.open("rb") as fh:
                fh.seek(0, os.SEEK_END)
                fh.seek(max(0, fh.tell() - 4096))
                tail = fh.read().decode("utf-8", errors="replace")
        except OSError:
            return ""
        lines = [ln.strip() for ln in tail.splitlines() if ln.strip()]
        return lines[-1][:max_chars] if lines else ""

    @property
    def returncode(self) -> int | None:
        with self._lock:
            return self._returncode

    @property
    def running(self) -> bool:
        return self.returncode is None

    def send_signal(self, sig: int) -> bool:
        """Signal the process if it still runs; True if sent."""
        with self._lock:
            if self._returncode is not None:
                return False
            try:
                os.kill(self.pid, sig)
            except ProcessLookupError:
                return False
            return True

    async def wait(self, timeout_s: float | None = None) -> int | None:
        """The exit code, or None if still running after ``timeout_s``."""
        try:
            return await asyncio.wait_for(asyncio.shield(self._exited), timeout_s)
        except TimeoutError:
            return None

    async def stop(self, grace_s: float) -> int | None:
        """SIGTERM, wait ``grace_s``, SIGKILL; the exit code."""
        if self.running:
            self.send_signal(signal.SIGTERM)
            code = await self.wait(grace_s)
            if code is not None:
                return code
            self.send_signal(signal.SIGKILL)
        return await self.wait(5.0)


def kill_all() -> None:
    """SIGKILL every child still running (last resort, synchronous)."""
    for child in list(_children):
        child.send_signal(signal.SIGKILL)


# ------------------------------------------------------------------------------ ports


def _udp_free(host: str, port: int) -> bool:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        try:
            s.bind((host, port))
        except OSError as exc:
            if exc.errno in (errno.EADDRINUSE, errno.EACCES):
                return False
            raise
    return True


def port_free(port: int) -> bool:
    """No UDP socket on ``port`` (any address; one bound with SO_REUSEPORT also counts)."""
    return _udp_free("0.0.0.0", port) and _udp_free("127.0.0.1", port)


def pick_ports(n: int, rng: random.Random | None = None, tries: int = 200) -> list[int]:
    """``n`` free UDP ports from a random base in ``PORT_RANGE`` (consecutive when possible)."""
    rng = rng or random.Random()
    lo, hi = PORT_RANGE
    chosen: list[int] = []
    for _ in range(tries):
        base = rng.randrange(lo, hi - n)
        chosen = [p for p in range(base, base + n) if port_free(p)]
        if len(chosen) == n:
            return chosen
    raise SitlError(f"no {n} free UDP ports found in {lo}..{hi}")


# ------------------------------------------------------------------------------ logs


class JsonlTail:
    """Reads the complete new lines of a growing JSON-lines file."""

    def __init__(self, path: Path) -> None:
        self.path = path
        self._pos = 0
        self._partial = b""

    def read(self) -> list[dict[str, Any]]:
        try:
            with self.path.open("rb") as fh:
                fh.seek(self._pos)
                data = fh.read()
        except FileNotFoundError:
            return []
        self._pos += len(data)
        lines = (self._partial + data).split(b"\n")
        self._partial = lines.pop()
        out = []
        for line in lines:
            if not line.strip():
                continue
            try:
                record = json.loads(line)
            except ValueError:
                continue  # a line torn by a killed process
            if isinstance(record, dict):
                out.append(record)
        return out


@dataclass
class AgentTrack:
    """What one agent's JSON log said."""

    transitions: list[tuple[float, str]] = field(default_factory=list)
    """(loop time, new state) of every state change, ALARM included."""
    state: str = "IDLE"
    """Latest state seen in any record."""
    alarm_reason: str | None = None
    reached_goals: int = 0
    mission_time_s: float | None = None
    """Mission time when the last goal was reached."""
    stop: dict[str, Any] | None = None
    """The ``agent_stop`` record, once written."""
    errors: list[str] = field(default_factory=list)

    def feed(self, record: Mapping[str, Any], n_goals: int) -> None:
        if isinstance(record.get("state"), str):
            self.state = record["state"]
        event = record.get("event")
        if event in ("state", "alarm") and isinstance(record.get("new"), str):
            self.transitions.append((float(record.get("t", math.nan)), record["new"]))
            self.state = record["new"]
            goal_index = record.get("goal_index")
            if isinstance(goal_index, int):
                self.reached_goals = max(self.reached_goals, goal_index)
            if record["new"] == "AT_GOAL" and self.reached_goals >= n_goals:
                mt = record.get("mission_time_s")
                self.mission_time_s = float(mt) if isinstance(mt, int | float) else None
            if event == "alarm":
                self.alarm_reason = str(record.get("reason") or "alarm")
        elif event == "agent_stop":
            self.stop = dict(record)
            if isinstance(record.get("final_state"), str):
                self.state = record["final_state"]
            if record.get("alarm_reason") and self.alarm_reason is None:
                self.alarm_reason = str(record["alarm_reason"])
        elif event == "error":
            self.errors.append(f"{record.get('task')}: {record.get('error')}")


@dataclass
class TruthTrack:
    """What one autopilot's truth log said."""

    t: list[float] = field(default_factory=list)
    values: list[tuple[float, float, float, float, float]] = field(default_factory=list)
    """north, east, down, vn, ve per state record."""
    modes: list[str] = field(default_factory=list)
    setpoint_t: list[float] = field(default_factory=list)
    events: list[tuple[float, str, str]] = field(default_factory=list)
    """(loop time, event, mode) of mode changes and failsafes."""
    texts: list[tuple[float, str, str]] = field(default_factory=list)
    """(loop time, severity, text) of the autopilot's STATUSTEXTs (PX4 runs)."""

    def feed(self, record: Mapping[str, Any]) -> None:
        kind = record.get("kind")
        t = record.get("t_s")
        if not isinstance(t, int | float):
            return
        if kind == "state":
            try:
                vals = tuple(
                    float(record[k]) for k in ("north_m", "east_m", "down_m", "vn_mps", "ve_mps")
                )
            except (KeyError, TypeError, ValueError):
                return
            if self.t and t <= self.t[-1]:
                return
            self.t.append(float(t))
            self.values.append(vals)  # type: ignore[arg-type]
            self.modes.append(str(record.get("mode", "UNKNOWN")))
        elif kind == "setpoint":
            self.setpoint_t.append(float(t))
        elif kind == "event":
            self.events.append((float(t), str(record.get("event")), str(record.get("mode"))))
        elif kind == "statustext":
            self.texts.append((float(t), str(record.get("severity")), str(record.get("text"))))

    @property
    def latest(self) -> tuple[float, float, float, float, float] | None:
        return self.values[-1] if self.values else None


# ------------------------------------------------------------------------------ analysis


def setpoint_stats(times: Sequence[float], gap_s: float = 1.0) -> dict[str, Any]:
    """Rate and interval statistics of a setpoint stream (receive times in seconds).

    ``rate_hz`` is over the whole stream (first to last setpoint); the percentiles are
    of the intervals between consecutive setpoints; ``gaps`` counts intervals longer
    than ``gap_s`` (PX4's offboard-loss timeout: a gap that long loses offboard).
    """
    t = np.asarray(sorted(times), dtype=float)
    if len(t) < 2:
        return {"count": len(t), "duration_s": 0.0, "rate_hz": None, "gaps": 0}
    dt = np.diff(t)
    duration = float(t[-1] - t[0])
    return {
        "count": len(t),
        "duration_s": round(duration, 3),
        "rate_hz": round((len(t) - 1) / duration, 2) if duration > 0 else None,
        "interval_p50_ms": round(float(np.percentile(dt, 50)) * 1000, 1),
        "interval_p99_ms": round(float(np.percentile(dt, 99)) * 1000, 1),
        "interval_max_ms": round(float(dt.max()) * 1000, 1),
        "gaps": int((dt > gap_s).sum()),
    }


def state_at(
    grid: np.ndarray,
    transitions: Sequence[tuple[float, str]],
    initial: str = "IDLE",
) -> list[str]:
    """The state at each grid time, from (time, new state) transitions (a step function)."""
    if not transitions:
        return [initial] * len(grid)
    ts = np.asarray([t for t, _ in transitions], dtype=float)
    names = [s for _, s in transitions]
    idx = np.searchsorted(ts, grid, side="right") - 1
    return [names[i] if i >= 0 else initial for i in idx]


def build_trajectory(
    uav_ids: Sequence[int],
    truth: Mapping[int, TruthTrack],
    agents: Mapping[int, AgentTrack],
    agent_death_s: Mapping[int, float | None],
    *,
    period_s: float = SAMPLE_PERIOD_S,
    t0: float | None = None,
) -> Any:
    """The run as a ``Trajectory`` on common instants ``t0 + k·period_s``.

    Positions and velocities are interpolated linearly between the truth samples
    (``analysis.trajectory.resample``: NaN outside a UAV's truth log and inside a gap in it
    longer than ``resample``'s ``MAX_GAP_S``). ``state`` is the agent's state at that instant;
    after ``agent_death_s[uav]`` (the agent died without finishing) it is ``FC_`` +
    the autopilot's flight mode. ``t_s`` counts from ``t0`` (default: the first truth
    sample of any UAV).
    """
    from swarm_agent.analysis.trajectory import Trajectory, resample

    starts = [truth[u].t[0] for u in uav_ids if truth[u].t]
    ends = [truth[u].t[-1] for u in uav_ids if truth[u].t]
    if not starts:
        raise SitlError("no autopilot recorded any state: nothing to make a trajectory of")
    origin_t = min(starts) if t0 is None else t0
    k = math.floor((max(ends) - origin_t) / period_s + 1e-9)
    grid = np.asarray(origin_t + period_s * np.arange(max(k, 0) + 1), dtype=np.float64)
    n_t, n = len(grid), len(uav_ids)
    cols = {c: np.full((n_t, n), np.nan) for c in ("n", "e", "d", "vn", "ve")}
    states: list[list[str]] = []
    for j, u in enumerate(uav_ids):
        tr = truth[u]
        agent_states = state_at(grid, agents[u].transitions if u in agents else [])
        if tr.t:
            t = np.asarray(tr.t, dtype=np.float64)
            vals = np.asarray(tr.values, dtype=np.float64)
            inside = (grid >= t[0]) & (grid <= t[-1])
            at = resample(grid, t, vals)
            for c, name in enumerate(("n", "e", "d", "vn", "ve")):
                cols[name][:, j] = at[:, c]
            mode_idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
            death = agent_death_s.get(u)
            if death is not None:
                for r in np.flatnonzero((grid >= death) & inside):
                    agent_states[r] = FC_PREFIX + tr.modes[mode_idx[r]]
        states.append(agent_states)
    state_names: list[str] = []
    index: dict[str, int] = {}
    codes = np.zeros((n_t, n), dtype=np.int16)
    for j in range(n):
        for i, s in enumerate(states[j]):
            if s not in index:
                index[s] = len(state_names)
                state_names.append(s)
            codes[i, j] = index[s]
    return Trajectory.from_columns(np.round(grid - origin_t, 6), uav_ids, cols, codes, state_names)


# ------------------------------------------------------------------------------ the run


@dataclass
class UavSlot:
    """One UAV of the run: its processes, files and what they recorded."""

    spec: UavSpec
    params: BehaviourParams
    index: int
    sysid: int
    vehicle_url: str
    profile: Path
    agent_log: Path
    truth_log: Path
    autopilot: Child | None = None
    agent: Child | None = None
    agent_track: AgentTrack = field(default_factory=AgentTrack)
    truth: TruthTrack = field(default_factory=TruthTrack)
    agent_tail: JsonlTail | None = None
    truth_tail: JsonlTail | None = None

    @property
    def id(self) -> int:
        return int(self.spec.id)


@dataclass
class SitlRun:
    """Everything one SITL run produced."""

    scenario: Scenario
    out_dir: Path
    trajectory: Any
    metrics: dict[str, Any]
    timed_out: bool


def profile_document(
    origin: Origin,
    uav: UavPlan,
    *,
    vehicle_url: str,
    radio_url: str,
    key_file: Path,
    log_dir: Path,
    ready_timeout_s: float = 60.0,
    autopilot: str = "auto",
) -> dict[str, Any]:
    """The mission profile (as a TOML document) of one UAV of a run's plan
    (``config.plan``): its origin, goals, behaviour keys as set (numbers and names) and
    safety limits."""
    return {
        "uav": {"id": uav.id, "flock": uav.flock, "name": f"uav{uav.id}"},
        "vehicle": {"url": vehicle_url, "autopilot": autopilot},
        "radio": {"url": radio_url},
        "security": {"key_file": str(key_file)},
        "mission": {
            "origin": {
                "lat_deg": origin.lat_deg,
                "lon_deg": origin.lon_deg,
                "alt_amsl_m": origin.alt_amsl_m,
            },
            "goals": [list(g) for g in uav.goals_ne],
            "auto_start": False,
            "land_at_end": True,
        },
        "behaviour": dict(uav.behaviour),
        "safety": {
            "geofence_radius_m": uav.geofence_radius_m,
            "min_altitude_m": uav.min_altitude_m,
            "max_altitude_m": uav.max_altitude_m,
            "ready_timeout_s": float(ready_timeout_s),
        },
        "logging": {"dir": str(log_dir), "console": False, "telemetry_hz": 5.0},
    }


class SitlHarness:
    """Runs one scenario in SITL. Use as ``async with SitlHarness(...) as h:`` — leaving
    the block always stops every process — then ``await h.launch()``,
    ``await h.start_mission()``, ``await h.finish()``; or just :func:`run_sitl`.

    In between, fault injection and observation: ``kill_agent``, ``kill_autopilot``,
    ``send``, ``wait_for`` (a condition over ``states()`` / ``position()``),
    ``slot(uav_id)`` (its ``agent_track`` and ``truth`` records).
    """

    def __init__(
        self, scenario: Scenario, out_dir: Path, options: SitlOptions | None = None
    ) -> None:
        self.scenario = scenario
        self.out_dir = Path(out_dir)
        self.options = options or SitlOptions()
        self.plan = plan_run(scenario)
        self.origin = self.plan.origin
        self.slots: list[UavSlot] = []
        self.radio_port: int | None = None
        self.events: list[dict[str, Any]] = []
        self.start_sent_s: float | None = None
        self.timed_out = False
        self._keyring: msg.Keyring | None = None
        self._base: Any = None
        self._watcher: asyncio.Task[None] | None = None
        self._observer_task: asyncio.Task[None] | None = None
        self._changed = asyncio.Event()
        self._wall0: float | None = None
        self._closed = False

    # -- context ----------------------------------------------------------------------
    async def __aenter__(self) -> SitlHarness:
        return self

    async def __aexit__(self, *exc: object) -> None:
        await self.close()

    def _now(self) -> float:
        return asyncio.get_running_loop().time()

    def note(self, what: str, **fields: Any) -> None:
        """Record a run event (times in loop seconds; made relative when written)."""
        self.events.append({"t": self._now(), "what": what, **fields})

    def slot(self, uav_id: int) -> UavSlot:
        for s in self.slots:
            if s.id == uav_id:
                return s
        raise KeyError(f"no UAV {uav_id} in this run (have {[s.id for s in self.slots]})")

    def states(self) -> dict[int, str]:
        """Latest agent state per UAV; ``EXITED`` when the agent process is gone without a
        final state."""
        out = {}
        for s in self.slots:
            st = s.agent_track.state
            if s.agent is not None and not s.agent.running and st not in ("DONE", "ALARM"):
                st = "EXITED"
            out[s.id] = st
        return out

    def position(self, uav_id: int) -> tuple[float, float, float] | None:
        """Latest (north, east, down) from the UAV's autopilot truth log."""
        latest = self.slot(uav_id).truth.latest
        return None if latest is None else latest[:3]

    # -- launch -----------------------------------------------------------------------
    async def launch(self) -> None:
        """Write key and profiles, start every autopilot and agent and the base station."""
        from swarm_agent.config.toml_out import dump_toml
        from swarm_agent.radios.udp import UdpBroadcastRadio
        from swarm_agent.runtime.base_station import BaseStation
        from swarm_agent.runtime.keys import new_key, write_keyfile

        opts = self.options
        uavs = self.scenario.uavs
        if opts.autopilot == "px4":
            from swarm_agent.sitl.px4 import MAX_INSTANCES, px4_unavailable_reason

            reason = px4_unavailable_reason(opts.px4_build)
            if reason is not None:
                raise SitlError(reason)
            if len(uavs) > MAX_INSTANCES:
                raise SitlError(f"PX4 SITL runs at most {MAX_INSTANCES} UAVs, got {len(uavs)}")
        if opts.autopilot == "ardupilot":
            from swarm_agent.sitl.ardupilot import ardupilot_unavailable_reason

            reason = ardupilot_unavailable_reason(opts.ardupilot_build)
            if reason is not None:
                raise SitlError(reason)
        out = self.out_dir
        sitl_dir, log_dir, truth_dir = out / "sitl", out / "logs", out / "truth"
        for d in (sitl_dir, log_dir, truth_dir):
            d.mkdir(parents=True, exist_ok=True)
        self._wall0 = self._now()

        key_file = sitl_dir / "fleet.key"
        self._keyring = msg.Keyring({1: new_key()})
        write_keyfile(key_file, self._keyring, overwrite=True)

        own_ports = {"sim": len(uavs), "px4": 0, "ardupilot": len(uavs) + 1}[opts.autopilot]
        ports = pick_ports(1 + own_ports)
        self.radio_port = ports[0]
        radio_url = f"udp-broadcast://{RADIO_BROADCAST_ADDR}:{self.radio_port}"
        for k, (spec, uav) in enumerate(zip(uavs, self.plan.uavs, strict=True)):
            if opts.autopilot in ("sim", "ardupilot"):
                url = f"udpin://127.0.0.1:{ports[1 + k]}"
            else:
                from swarm_agent.sitl.px4 import API_PORT_BASE

                url = f"udpin://0.0.0.0:{API_PORT_BASE + k}"
            slot = UavSlot(
                spec=spec,
                params=uav.params,
                index=k,
                sysid=k + 1,
                vehicle_url=url,
                profile=sitl_dir / f"uav{spec.id}.toml",
                agent_log=log_dir / f"uav{spec.id}.jsonl",
                truth_log=truth_dir / f"uav{spec.id}.jsonl",
            )
            for stale in (slot.agent_log, slot.truth_log):
                stale.unlink(missing_ok=True)  # the agent's log appends
            doc = profile_document(
                self.origin,
                uav,
                vehicle_url=url,
                radio_url=radio_url,
                key_file=key_file,
                log_dir=log_dir,
                ready_timeout_s=60.0 if opts.autopilot == "sim" else 120.0,
            )
            slot.profile.write_text(
                dump_toml(doc, header=f"SITL profile of uav{spec.id}, {self.scenario.name}"),
                encoding="utf-8",
            )
            slot.agent_tail = JsonlTail(slot.agent_log)
            slot.truth_tail = JsonlTail(slot.truth_log)
            self.slots.append(slot)

        if opts.autopilot == "sim":
            self._start_sim_autopilots()
        elif opts.autopilot == "ardupilot":
            await self._start_ardupilot_autopilots(ports[-1])
        else:
            await self._start_px4_autopilots()
        self._watcher = asyncio.create_task(self._watch(), name="sitl-watch")
        radio = UdpBroadcastRadio(self.radio_port, RADIO_BROADCAST_ADDR)
        await radio.open()
        self._base = BaseStation(radio, self._keyring)
        for slot in self.slots:
            slot.agent = Child(
                f"agent{slot.id}",
                [
                    sys.executable,
                    "-m",
                    "swarm_agent",
                    "run",
                    "--profile",
                    str(slot.profile),
                    "--log-dir",
                    str(log_dir),
                    "--quiet",
                ],
                output=log_dir / f"agent{slot.id}.out",
            )
        self.note("launched", radio_port=self.radio_port)

    def _start_sim_autopilots(self) -> None:
        o = self.origin
        params = self.options.autopilot_param_set()
        for slot in self.slots:
            port = int(slot.vehicle_url.rsplit(":", 1)[1])
            argv = [
                sys.executable,
                "-m",
                "swarm_agent",
                "autopilot-sim",
                "--connect",
                f"udpout://127.0.0.1:{port}",
                "--sysid",
                str(slot.sysid),
                # "=" form: a negative value would otherwise read as an option.
                f"--origin={o.lat_deg!r},{o.lon_deg!r},{o.alt_amsl_m!r}",
                f"--start={float(slot.spec.start[0])!r},{float(slot.spec.start[1])!r}",
                "--truth-log",
                str(slot.truth_log),
                f"--gps-hacc={float(slot.params.gps_hacc_m)!r}",
            ]
            for name, value in params.items():
                argv += ["--param", f"{name}={value!r}"]
            slot.autopilot = Child(
                f"autopilot{slot.id}",
                argv,
                output=self.out_dir / "logs" / f"autopilot{slot.id}.out",
            )

    async def _start_px4_autopilots(self) -> None:
        from swarm_agent.sitl.px4 import GCS_PORT, MavlinkObserver, Px4Instance, find_px4_build

        build = find_px4_build(self.options.px4_build)
        assert build is not None
        busy = [p for p in [GCS_PORT, *(14540 + s.index for s in self.slots)] if not port_free(p)]
        if busy:
            raise SitlError(f"PX4 SITL ports {busy} are in use (another SITL run or PX4?)")
        observer = MavlinkObserver(
            f"udpin://0.0.0.0:{GCS_PORT}",
            self.origin,
            {s.sysid: s.truth_log for s in self.slots},
        )
        self._observer_task = asyncio.create_task(observer.run(), name="px4-observer")
        await asyncio.wait_for(observer.ready.wait(), 10.0)
        for slot in self.slots:
            workdir = self.out_dir / "px4" / f"instance_{slot.index}"
            if workdir.exists():
                import shutil

                shutil.rmtree(workdir)  # stale parameters would override ours
            workdir.mkdir(parents=True)
            home = self.origin.to_geodetic(
                float(slot.spec.start[0]), float(slot.spec.start[1]), 0.0
            )
            inst = Px4Instance(
                slot.index, build, workdir, home, params=self.options.autopilot_param_set()
            )
            slot.autopilot = Child(
                f"px4-{slot.index}",
                inst.argv(),
                output=self.out_dir / "logs" / f"autopilot{slot.id}.out",
                env=inst.env(),
                cwd=workdir,
            )

    async def _start_ardupilot_autopilots(self, observer_port: int) -> None:
        import shutil

        from swarm_agent.sitl.ardupilot import ArduPilotInstance, find_ardupilot_build
        from swarm_agent.sitl.px4 import MavlinkObserver

        build = find_ardupilot_build(self.options.ardupilot_build)
        assert build is not None
        observer = MavlinkObserver(
            f"udpin://127.0.0.1:{observer_port}",
            self.origin,
            {s.sysid: s.truth_log for s in self.slots},
        )
        self._observer_task = asyncio.create_task(observer.run(), name="ardupilot-observer")
        await asyncio.wait_for(observer.ready.wait(), 10.0)
        for slot in self.slots:
            workdir = self.out_dir / "ardupilot" / f"instance_{slot.index}"
            if workdir.exists():
                shutil.rmtree(workdir)  # eeprom.bin keeps the parameters of an earlier run
            workdir.mkdir(parents=True)
            home = self.origin.to_geodetic(
                float(slot.spec.start[0]), float(slot.spec.start[1]), 0.0
            )
            inst = ArduPilotInstance(
                slot.index,
                build,
                workdir,
                home,
                agent_port=int(slot.vehicle_url.rsplit(":", 1)[1]),
                observer_port=observer_port,
                params=self.options.autopilot_param_set(),
            )
            inst.params_file.write_text(inst.params_text(), encoding="utf-8")
            slot.autopilot = Child(
                f"arducopter-{slot.index}",
                inst.argv(),
                output=self.out_dir / "logs" / f"autopilot{slot.id}.out",
                cwd=workdir,
            )

    # -- watching ---------------------------------------------------------------------
    def poll(self) -> bool:
        """Read what the logs say now; True if anything new."""
        new = False
        for s in self.slots:
            if s.agent_tail is not None:
                for r in s.agent_tail.read():
                    s.agent_track.feed(r, len(s.spec.goals))
                    new = True
            if s.truth_tail is not None:
                for r in s.truth_tail.read():
                    s.truth.feed(r)
                    new = True
        return new

    async def _watch(self) -> None:
        while True:
            changed = self.poll()
            for s in self.slots:
                for child in (s.agent, s.autopilot):
                    if child is not None and not child.running:
                        changed = True  # exits count as news too
            if changed:
                self._changed.set()
            await asyncio.sleep(POLL_S)

    async def wait_for(self, cond: Callable[[], bool], timeout_s: float) -> bool:
        """Wait until ``cond()`` holds (re-checked whenever the logs move); False on timeout."""
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while True:
            self.poll()
            if cond():
                return True
            left = deadline - loop.time()
            if left <= 0:
                return False
            self._changed.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._changed.wait(), min(left, 1.0))

    def _agent_alive(self, s: UavSlot) -> bool:
        return s.agent is not None and s.agent.running

    def _dead_autopilots(self) -> list[str]:
        """A line for every autopilot that has exited: name, code, its last output line."""
        out = []
        for s in self.slots:
            ap = s.autopilot
            if ap is not None and not ap.running:
                last = ap.last_output() or "(no output)"
                out.append(f"{ap.name} exited with {ap.returncode}: {last}")
        return out

    # -- commands ---------------------------------------------------------------------
    async def send(self, command: msg.Command, target_id: int = 0, repeat: int = 3) -> None:
        """Broadcast a service command from the base station (real UDP)."""
        assert self._base is not None, "launch() first"
        self.note(f"send {command.name}", target=target_id, repeat=repeat)
        for i in range(repeat):
            await self._base.radio.send(self._base.service_frame(command, target_id))
            if i + 1 < repeat:
                await asyncio.sleep(0.2)

    async def start_mission(self) -> None:
        """Wait until every agent hovers at its start (or is out), then START them.

        SitlError when an autopilot exits before that (a setup problem, with the end of
        its output) or when no agent gets ready at all.
        """
        waited = await self.wait_for(
            lambda: (
                bool(self._dead_autopilots())
                or all(st not in BEFORE_START for st in self.states().values())
            ),
            self.options.start_timeout_s,
        )
        dead = self._dead_autopilots()
        if dead:
            raise SitlError("before the start: " + "; ".join(dead))
        states = self.states()
        if not waited:
            late = {u: st for u, st in states.items() if st in BEFORE_START}
            self.note("start timeout", states=late)
        ready = [u for u, st in states.items() if st == "AT_START"]
        if not ready:
            dead = self._dead_autopilots()
            raise SitlError(
                f"no agent reached AT_START within {self.options.start_timeout_s:g} s "
                f"(states {states}" + (f"; {', '.join(dead)}" if dead else "") + ")"
            )
        self.start_sent_s = self._now()
        await self.send(msg.Command.START)
        # A START lost or too early for some agent: repeat for those still waiting.
        for _ in range(10):
            if await self.wait_for(
                lambda: all(st != "AT_START" for st in self.states().values()), 1.0
            ):
                break
            await self.send(msg.Command.START, repeat=1)

    def kill_agent(self, uav_id: int, sig: int = signal.SIGKILL) -> None:
        s = self.slot(uav_id)
        assert s.agent is not None
        s.agent.send_signal(sig)
        self.note("kill agent", uav=uav_id, signal=signal.Signals(sig).name)

    def kill_autopilot(self, uav_id: int, sig: int = signal.SIGKILL) -> None:
        s = self.slot(uav_id)
        assert s.autopilot is not None
        s.autopilot.send_signal(sig)
        self.note("kill autopilot", uav=uav_id, signal=signal.Signals(sig).name)

    async def wait_agents(self, timeout_s: float) -> bool:
        """Wait for every agent process to exit; False on timeout."""
        return await self.wait_for(
            lambda: not any(self._agent_alive(s) for s in self.slots), timeout_s
        )

    # -- the end ----------------------------------------------------------------------
    async def finish(self) -> SitlRun:
        """Fly to the end (duration limit → LAND), stop everything, write the outputs."""
        limit = float(self.scenario.duration_limit_s)
        start = self.start_sent_s if self.start_sent_s is not None else self._now()
        left = max(0.0, start + limit - self._now())
        over = await self.wait_for(
            lambda: all(st in MISSION_OVER or st == "EXITED" for st in self.states().values()),
            left,
        )
        if not over:
            self.timed_out = True
            self.note("duration limit", states=self.states())
            await self.send(msg.Command.LAND)
        if not await self.wait_agents(self.options.landing_grace_s):
            self.note("agents still running: stopping them", states=self.states())
        await self._stop_processes()
        self.poll()
        return self._collect()

    async def _stop_processes(self) -> None:
        grace = self.options.stop_grace_s
        await asyncio.gather(
            *(s.agent.stop(grace) for s in self.slots if s.agent is not None),
            return_exceptions=True,
        )
        await asyncio.gather(
            *(s.autopilot.stop(grace) for s in self.slots if s.autopilot is not None),
            return_exceptions=True,
        )

    async def close(self) -> None:
        """Stop every process and task (idempotent; also on errors and cancellation)."""
        if self._closed:
            return
        self._closed = True
        try:
            await self._stop_processes()
        finally:
            for task in (self._watcher, self._observer_task):
                if task is not None:
                    task.cancel()
                    with contextlib.suppress(asyncio.CancelledError, Exception):
                        await task
            if self._base is not None:
                with contextlib.suppress(Exception):
                    await self._base.radio.close()
            kill_all_of(self.slots)

    # -- outputs ----------------------------------------------------------------------
    def _collect(self) -> SitlRun:
        from swarm_agent.analysis.metrics import UavOutcome, compute_metrics
        from swarm_agent.analysis.metrics import UavSpec as MetricsSpec

        ids = [s.id for s in self.slots]
        death = {
            s.id: (s.agent.exit_s if s.agent is not None and s.agent_track.stop is None else None)
            for s in self.slots
        }
        traj = build_trajectory(
            ids,
            {s.id: s.truth for s in self.slots},
            {s.id: s.agent_track for s in self.slots},
            death,
        )
        outcomes = []
        for s in self.slots:
            a = s.agent_track
            reached = a.reached_goals >= len(s.spec.goals)
            outcomes.append(UavOutcome(s.id, reached, a.mission_time_s if reached else None))
        specs = [MetricsSpec.from_params(s.id, int(s.spec.flock), s.params) for s in self.slots]
        metrics = compute_metrics(
            traj, specs, outcomes, scenario=self.scenario.name, seed=self.options.seed
        )
        t0 = min((s.truth.t[0] for s in self.slots if s.truth.t), default=0.0)

        def rel(t: float | None) -> float | None:
            return None if t is None else round(t - t0, 3)

        metrics["runner"] = "sitl"
        metrics["autopilot"] = self.options.autopilot
        metrics["timed_out"] = self.timed_out
        metrics["alarms"] = {
            str(s.id): s.agent_track.alarm_reason for s in self.slots if s.agent_track.alarm_reason
        }
        metrics["final_states"] = {str(u): st for u, st in self.states().items()}
        metrics["setpoint_stats"] = {
            str(s.id): (
                setpoint_stats(s.truth.setpoint_t) if self.options.autopilot == "sim" else None
            )
            for s in self.slots
        }
        metrics["agent_cpu_s"] = {
            str(s.id): _round(s.agent.cpu_s if s.agent else None) for s in self.slots
        }
        metrics["agent_cpu_pct"] = {str(s.id): _cpu_pct(s.agent) for s in self.slots}
        metrics["autopilot_cpu_s"] = {
            str(s.id): _round(s.autopilot.cpu_s if s.autopilot else None) for s in self.slots
        }
        metrics["autopilot_cpu_pct"] = {str(s.id): _cpu_pct(s.autopilot) for s in self.slots}
        metrics["autopilot_faults"] = self._autopilot_faults(rel)
        metrics["exit_codes"] = {
            str(s.id): {
                "agent": s.agent.returncode if s.agent else None,
                "autopilot": s.autopilot.returncode if s.autopilot else None,
            }
            for s in self.slots
        }
        metrics["radio"] = {str(s.id): (s.agent_track.stop or {}).get("radio") for s in self.slots}
        metrics["events"] = [
            {**{k: v for k, v in e.items() if k != "t"}, "t_s": rel(e["t"])} for e in self.events
        ]
        metrics["start_t_s"] = rel(self.start_sent_s)
        metrics["duration_s"] = round(float(traj.t_s[-1]) if len(traj.t_s) else 0.0, 3)
        metrics["wall_s"] = round(self._now() - (self._wall0 or self._now()), 2)
        metrics["world"] = (
            "not simulated in SITL: lossless loopback UDP radio, exact autopilot positions"
        )
        run = SitlRun(self.scenario, self.out_dir, traj, metrics, self.timed_out)
        write_outputs(run, figures=self.options.figures)
        return run

    def _autopilot_faults(
        self, rel: Callable[[float | None], float | None]
    ) -> dict[str, list[dict[str, Any]]]:
        """Per UAV, what its autopilot said of its own failures (PX4: STATUSTEXTs and
        console warnings; see ``sitl.px4.autopilot_faults``) — so that a PX4 instance
        that lost its sensors does not pass for an agent's failure."""
        if self.options.autopilot != "px4":
            return {}
        from swarm_agent.sitl.px4 import autopilot_faults

        out: dict[str, list[dict[str, Any]]] = {}
        for s in self.slots:
            console = self.out_dir / "logs" / f"autopilot{s.id}.out"
            try:
                lines = console.read_text(encoding="utf-8", errors="replace").splitlines()
            except OSError:
                lines = []
            faults = autopilot_faults(s.truth.texts, lines)
            if faults:
                out[str(s.id)] = [{**f, "t_s": rel(f["t_s"])} for f in faults]
        return out


def kill_all_of(slots: Iterable[UavSlot]) -> None:
    for s in slots:
        for child in (s.agent, s.autopilot):
            if child is not None:
                child.send_signal(signal.SIGKILL)


def _round(x: float | None) -> float | None:
    return None if x is None else round(x, 3)


def _cpu_pct(child: Child | None) -> float | None:
    if child is None or child.cpu_s is None or child.exit_s is None:
        return None
    life = child.exit_s - child.started_s
    return round(100.0 * child.cpu_s / life, 2) if life > 0 else None


def write_outputs(run: SitlRun, *, figures: bool) -> None:
    """metrics.json, trajectory.csv and (optionally) the figures, as ``swarm-agent sim``."""
    from swarm_agent.analysis.outputs import write_run_outputs

    write_run_outputs(run.out_dir, run.trajectory, run.metrics, run.scenario, figures=figures)


async def run_sitl(
    scenario: Scenario, out_dir: Path, options: SitlOptions | None = None
) -> SitlRun:
    """Fly ``scenario`` once in SITL and write the outputs into ``out_dir``."""
    async with SitlHarness(scenario, out_dir, options) as harness:
        await harness.launch()
        await harness.start_mission()
        return await harness.finish()
