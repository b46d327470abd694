"""One SITL run orchestrated (``SitlHarness``, ``run_sitl``): launch, START, watching and
fault injection, the end and the outputs."""

from __future__ import annotations

import asyncio
import contextlib
import signal
import sys
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

from swarm_agent.config.plan import UavPlan, plan_run
from swarm_agent.config.scenario import Scenario, UavSpec
from swarm_agent.core import messages as msg
from swarm_agent.sitl.harness.analysis import build_trajectory, setpoint_stats
from swarm_agent.sitl.harness.autopilots import (
    ardupilot_observer,
    check_available,
    ports_needed,
    px4_observer,
    start_ardupilot_autopilot,
    start_px4_autopilot,
    start_sim_autopilot,
    vehicle_url,
)
from swarm_agent.sitl.harness.logs import JsonlTail
from swarm_agent.sitl.harness.metrics import (
    autopilot_faults_per_uav,
    cpu_figures,
    exit_codes,
    flight_metrics,
)
from swarm_agent.sitl.harness.options import SitlError, SitlOptions
from swarm_agent.sitl.harness.ports import pick_ports
from swarm_agent.sitl.harness.processes import Child
from swarm_agent.sitl.harness.profiles import profile_document
from swarm_agent.sitl.harness.slots import UavSlot, kill_all_of

if TYPE_CHECKING:
    from swarm_agent.sitl.px4 import MavlinkObserver

RADIO_BROADCAST_ADDR = "127.255.255.255"
#: Agent states after which the mission proper is over.
MISSION_OVER = frozenset({"AT_GOAL", "LANDING", "DONE", "ALARM"})
#: Agent states before START.
BEFORE_START = frozenset({"IDLE", "PREPARING"})
POLL_S = 0.2
"""How often the logs are read."""


@dataclass
class SitlRun:
    """Everything one SITL run produced."""

    scenario: Scenario
    out_dir: Path
    trajectory: Any
    metrics: dict[str, Any]
    timed_out: bool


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
        check_available(self.options, len(self.scenario.uavs))
        out = self.out_dir
        sitl_dir, log_dir, truth_dir = out / "sitl", out / "logs", out / "truth"
        for d in (sitl_dir, log_dir, truth_dir):
            d.mkdir(parents=True, exist_ok=True)
        self._wall0 = self._now()
        key_file, keyring = self._write_key(sitl_dir)
        ports = pick_ports(1 + ports_needed(self.options.autopilot, len(self.scenario.uavs)))
        radio_port = self.radio_port = ports[0]
        radio_url = f"udp-broadcast://{RADIO_BROADCAST_ADDR}:{radio_port}"
        for k, (spec, uav) in enumerate(zip(self.scenario.uavs, self.plan.uavs, strict=True)):
            self._add_slot(
                k,
                spec,
                uav,
                vehicle_url(self.options.autopilot, k, ports),
                radio_url=radio_url,
                key_file=key_file,
                sitl_dir=sitl_dir,
                log_dir=log_dir,
                truth_dir=truth_dir,
            )
        await self._start_autopilots(ports)
        self._watcher = asyncio.create_task(self._watch(), name="sitl-watch")
        await self._open_base_station(radio_port, keyring)
        self._start_agents(log_dir)
        self.note("launched", radio_port=self.radio_port)

    def _write_key(self, sitl_dir: Path) -> tuple[Path, msg.Keyring]:
        """A new fleet key for this run, written to ``sitl/fleet.key``."""
        from swarm_agent.runtime.keys import new_key, write_keyfile

        key_file = sitl_dir / "fleet.key"
        self._keyring = keyring = msg.Keyring({1: new_key()})
        write_keyfile(key_file, keyring, overwrite=True)
        return key_file, keyring

    def _add_slot(
        self,
        k: int,
        spec: UavSpec,
        uav: UavPlan,
        url: str,
        *,
        radio_url: str,
        key_file: Path,
        sitl_dir: Path,
        log_dir: Path,
        truth_dir: Path,
    ) -> None:
        """UAV ``k`` of the run: its slot, its profile written, its logs cleared."""
        from swarm_agent.config.toml_out import dump_toml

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
            ready_timeout_s=60.0 if self.options.autopilot == "sim" else 120.0,
        )
        slot.profile.write_text(
            dump_toml(doc, header=f"SITL profile of uav{spec.id}, {self.scenario.name}"),
            encoding="utf-8",
        )
        slot.agent_tail = JsonlTail(slot.agent_log)
        slot.truth_tail = JsonlTail(slot.truth_log)
        self.slots.append(slot)

    async def _start_autopilots(self, ports: Sequence[int]) -> None:
        if self.options.autopilot == "sim":
            self._start_sim_autopilots()
        elif self.options.autopilot == "ardupilot":
            await self._start_ardupilot_autopilots(ports[-1])
        else:
            await self._start_px4_autopilots()

    def _start_sim_autopilots(self) -> None:
        params = self.options.autopilot_param_set()
        for slot in self.slots:
            slot.autopilot = start_sim_autopilot(slot, self.origin, params, self.out_dir)

    async def _start_px4_autopilots(self) -> None:
        from swarm_agent.sitl.px4 import find_px4_build

        build = find_px4_build(self.options.px4_build)
        assert build is not None
        await self._start_observer(px4_observer(self.slots, self.origin), "px4-observer")
        for slot in self.slots:
            slot.autopilot = start_px4_autopilot(
                slot, build, self.origin, self.options.autopilot_param_set(), self.out_dir
            )

    async def _start_ardupilot_autopilots(self, observer_port: int) -> None:
        from swarm_agent.sitl.ardupilot import find_ardupilot_build

        build = find_ardupilot_build(self.options.ardupilot_build)
        assert build is not None
        observer = ardupilot_observer(self.slots, self.origin, observer_port)
        await self._start_observer(observer, "ardupilot-observer")
        for slot in self.slots:
            slot.autopilot = start_ardupilot_autopilot(
                slot,
                build,
                self.origin,
                self.options.autopilot_param_set(),
                self.out_dir,
                observer_port,
            )

    async def _start_observer(self, observer: MavlinkObserver, name: str) -> None:
        """Run the MAVLink observer (stopped by ``close``) and wait until it listens."""
        self._observer_task = asyncio.create_task(observer.run(), name=name)
        await asyncio.wait_for(observer.ready.wait(), 10.0)

    async def _open_base_station(self, radio_port: int, keyring: msg.Keyring) -> None:
        from swarm_agent.radios.udp import UdpBroadcastRadio
        from swarm_agent.runtime.base_station import BaseStation

        radio = UdpBroadcastRadio(radio_port, RADIO_BROADCAST_ADDR)
        await radio.open()
        self._base = BaseStation(radio, keyring)

    def _start_agents(self, log_dir: Path) -> None:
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
        traj = self._trajectory()
        run = SitlRun(self.scenario, self.out_dir, traj, self._metrics(traj), self.timed_out)
        write_outputs(run, figures=self.options.figures)
        return run

    def _trajectory(self) -> Any:
        """The run resampled from the truth logs (``FC_`` states once an agent died)."""
        death = {
            s.id: (s.agent.exit_s if s.agent is not None and s.agent_track.stop is None else None)
            for s in self.slots
        }
        return build_trajectory(
            [s.id for s in self.slots],
            {s.id: s.truth for s in self.slots},
            {s.id: s.agent_track for s in self.slots},
            death,
        )

    def _metrics(self, traj: Any) -> dict[str, Any]:
        """``metrics.json``: the sim's metrics, then the SITL figures (times from the first
        truth sample)."""
        metrics = flight_metrics(
            traj, self.slots, scenario=self.scenario.name, seed=self.options.seed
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
        metrics.update(cpu_figures(self.slots))
        metrics["autopilot_faults"] = autopilot_faults_per_uav(
            self.options.autopilot, self.slots, self.out_dir, rel
        )
        metrics["exit_codes"] = exit_codes(self.slots)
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
        return metrics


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
