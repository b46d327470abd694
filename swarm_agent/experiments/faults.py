"""Fault injection: named, reproducible faults as wrappers of the ordinary interfaces.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import dataclasses
import math
import time
from collections import deque
from collections.abc import AsyncIterator, Callable, Sequence
from typing import TYPE_CHECKING, Any, Protocol

import numpy as np
import numpy.typing as npt

from swarm_agent.analysis.metrics import UavOutcome, UavSpec, compute_metrics
from swarm_agent.analysis.trajectory import Trajectory
from swarm_agent.config.fault_option import parse_fault_option
from swarm_agent.config.scenario import (
    FaultBurst,
    FaultClockSkew,
    FaultDuplicate,
    FaultGpsGlitch,
    FaultLatency,
    FaultLinkDrop,
    FaultLoss,
    FaultRadioDead,
    FaultReorder,
    FaultSilent,
    FaultSpec,
    FaultStaleTelemetry,
    FaultStarve,
    FaultTaskRaise,
)
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import Mission, MissionState
from swarm_agent.core.neighbour_table import NeighbourTable
from swarm_agent.core.neighbours import Vec2, Vec3
from swarm_agent.radios.base import Radio, RadioStats
from swarm_agent.runtime.config import AgentConfig
from swarm_agent.sim.models import Mode
from swarm_agent.sim.vloop import VirtualTimeEventLoop
from swarm_agent.vehicles.base import Telemetry, Vehicle

if TYPE_CHECKING:
    from swarm_agent.sim.world import SimWorld

__all__ = [
    "FaultPlan",
    "FaultyRadio",
    "FaultyVehicle",
    "InjectedFault",
    "airborne_mask",
    "charge_time",
    "url_fault_radio",
    "url_fault_vehicle",
]

#: Seed-sequence tag of the fault streams (keeps them apart from the world's).
_FAULT_STREAM = 0x0FA17
#: Height above the origin from which a UAV counts as airborne (``airborne_mask``), m.
AIRBORNE_M = 0.5
#: How often ``FaultPlan.run`` looks at the agents and the world, s of loop time.
MONITOR_PERIOD_S = 0.05

_RADIO_KINDS = (FaultLoss, FaultBurst, FaultLatency, FaultDuplicate, FaultReorder, FaultSilent)
_VEHICLE_KINDS = (FaultGpsGlitch, FaultStaleTelemetry, FaultTaskRaise)


class InjectedFault(RuntimeError):
    """The exception an injected ``task_raise`` fault raises."""


class AgentView(Protocol):
    """What the plan watches of an agent (``swarm_agent.runtime.agent.Agent`` has it)."""

    @property
    def cfg(self) -> AgentConfig: ...

    @property
    def mission(self) -> Mission: ...

    @property
    def table(self) -> NeighbourTable: ...


def charge_time(seconds: float) -> None:
    """Block the running loop for ``seconds``: no other callback runs meanwhile.

    On a ``VirtualTimeEventLoop`` a blocking call (``time.sleep``, a slow planner)
    costs wall time but no virtual time, so this advances the virtual clock instead —
    timers due meanwhile fire late, exactly as after a real blocking call. On any
    other loop it blocks for real.
    """
    if not (math.isfinite(seconds) and seconds >= 0):
        raise ValueError(f"charge_time: seconds must be finite and >= 0, got {seconds}")
    loop = asyncio.get_running_loop()
    if isinstance(loop, VirtualTimeEventLoop):
        loop._now += seconds  # the loop's own clock; see swarm_agent.sim.vloop
    else:
        time.sleep(seconds)  # the fault is the blocking call itself


def _uav_of(spec: FaultSpec) -> int | None:
    uav = getattr(spec, "uav", None)
    return uav if isinstance(uav, int) else None


class FaultPlan:
    """The faults of one run, their clocks and counters.

    ``world`` is needed for ``link_drop``, ``radio_dead`` and the landing records;
    ``origin`` for ``gps_glitch`` (to shift latitude/longitude with the NED position).
    """

    def __init__(
        self,
        faults: Sequence[FaultSpec],
        seed: int,
        *,
        world: SimWorld | None = None,
        origin: Origin | None = None,
    ) -> None:
        self.faults: tuple[FaultSpec, ...] = tuple(faults)
        self.seed = seed
        self.world = world
        self.origin = origin
        for spec in self.faults:
            if isinstance(spec, FaultLinkDrop | FaultRadioDead) and world is None:
                raise ValueError(f"fault {spec.kind!r} needs the simulated world")
            if isinstance(spec, FaultGpsGlitch) and origin is None:
                raise ValueError("fault 'gps_glitch' needs the mission origin")
        self.counts: dict[str, int] = {}
        """What was injected, by what (``loss_dropped``, ``duplicated``, …)."""
        self.activated_s: list[float | None] = [None] * len(self.faults)
        """Loop time each fault first acted (None: never)."""
        self.agents: list[AgentView] = []
        self.mission_start_s: float | None = None
        self.starved_s = 0.0
        self.expired: list[dict[str, Any]] = []
        self.reactions: dict[int, dict[str, Any]] = {}
        self._land_cmd: dict[int, float] = {}

    # ----------------------------------------------------------------- clocks
    def rng(self, uav_id: int, index: int) -> np.random.Generator:
        """The generator of fault ``index`` at UAV ``uav_id`` (independent streams)."""
        return np.random.default_rng([self.seed, _FAULT_STREAM, uav_id, index])

    def attach(self, agents: Sequence[AgentView]) -> None:
        """The agents whose missions define the mission start (and are watched)."""
        self.agents = list(agents)

    def mission_start(self) -> float | None:
        """Loop time of the first FLYING transition of any attached agent."""
        if self.mission_start_s is None:
            starts = [
                next((t.time_s for t in a.mission.history if t.new is MissionState.FLYING), None)
                for a in self.agents
            ]
            known = [s for s in starts if s is not None]
            if known:
                self.mission_start_s = min(known)
        return self.mission_start_s

    def window(self, index: int) -> tuple[float, float] | None:
        """``(start, end)`` loop times of fault ``index``; None while not yet known."""
        spec = self.faults[index]
        if spec.at_s is None:
            start = -math.inf
        else:
            t0 = self.mission_start()
            if t0 is None:
                return None
            start = t0 + float(spec.at_s)
        duration = getattr(spec, "duration_s", None)
        return start, (start + float(duration) if duration is not None else math.inf)

    def active(self, index: int, now: float) -> bool:
        """Whether fault ``index`` acts at loop time ``now`` (records its first activity)."""
        w = self.window(index)
        if w is None or not (w[0] <= now < w[1]):
            return False
        self._mark(index, now if w[0] == -math.inf else w[0])
        return True

    def _mark(self, index: int, t: float) -> None:
        if self.activated_s[index] is None:
            self.activated_s[index] = t

    def count(self, key: str, n: int = 1) -> None:
        self.counts[key] = self.counts.get(key, 0) + n

    def _for(self, uav_id: int, kinds: tuple[type, ...]) -> list[tuple[int, Any]]:
        return [
            (k, f)
            for k, f in enumerate(self.faults)
            if isinstance(f, kinds) and _uav_of(f) in (None, uav_id)
        ]

    # ----------------------------------------------------------------- wrapping
    def radio(self, uav_id: int, inner: Radio) -> Radio:
        """``inner`` behind the radio faults that hit ``uav_id`` (or ``inner`` itself)."""
        faults = self._for(uav_id, _RADIO_KINDS)
        if not faults:
            return inner
        return FaultyRadio(inner, self, uav_id, faults)

    def vehicle(self, uav_id: int, inner: Vehicle) -> Vehicle:
        """``inner`` behind the vehicle faults that hit ``uav_id`` (or ``inner`` itself)."""
        faults = [(k, f) for k, f in self._for(uav_id, _VEHICLE_KINDS) if f.uav == uav_id]
        if not faults:
            return inner
        return FaultyVehicle(inner, self, uav_id, faults)

    def wall(self, uav_id: int, wall: Callable[[], float]) -> Callable[[], float]:
        """``wall`` with the clock skews of ``uav_id`` added (or ``wall`` itself)."""
        skews = [(k, f) for k, f in enumerate(self.faults) if isinstance(f, FaultClockSkew)]
        skews = [(k, f) for k, f in skews if f.uav == uav_id]
        if not skews:
            return wall

        def skewed() -> float:
            now = asyncio.get_running_loop().time()
            return wall() + sum(float(f.offset_s) for k, f in skews if self.active(k, now))

        return skewed

    def note_land_command(self, uav_id: int, now: float) -> None:
        self._land_cmd.setdefault(uav_id, now)

    # ----------------------------------------------------------------- run
    async def run(self, agents: Sequence[AgentView] | None = None) -> None:
        """Watch the agents and carry out the timed faults; runs until cancelled."""
        if agents is not None:
            self.attach(agents)
        if not self.faults:
            return
        async with asyncio.TaskGroup() as tg:
            for k, spec in enumerate(self.faults):
                if isinstance(spec, FaultLinkDrop | FaultRadioDead):
                    tg.create_task(self._kill(k, spec), name=f"fault-{k}-{spec.kind}")
                elif isinstance(spec, FaultStarve):
                    tg.create_task(self._starve(k, spec), name=f"fault-{k}-starve")
            tg.create_task(self._monitor(), name="fault-monitor")

    async def settle(self, timeout_s: float) -> None:
        """After the agents have finished: let the world run on (at most ``timeout_s``)
        while a faulty UAV is still in the air — an agent that lost its vehicle link
        ends at once, but its UAV is still flying (or landing by the failsafe)."""
        if not self.faults or self.world is None:
            return
        world = self.world
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        # The world signals nothing; polling costs nothing in virtual time.
        while world.vehicles.in_air().any() and loop.time() < deadline:  # noqa: ASYNC110
            await asyncio.sleep(MONITOR_PERIOD_S)

    async def _until_start(self, index: int) -> tuple[float, float]:
        loop = asyncio.get_running_loop()
        while (w := self.window(index)) is None:  # noqa: ASYNC110 (mission start: polled)
            await asyncio.sleep(MONITOR_PERIOD_S)
        if w[0] > loop.time():
            await asyncio.sleep(w[0] - loop.time())
        return w

    async def _kill(self, index: int, spec: FaultLinkDrop | FaultRadioDead) -> None:
        assert self.world is not None
        world = self.world
        start, _ = await self._until_start(index)
        i = world.index_of(spec.uav)
        self._mark(index, start)
        if isinstance(spec, FaultRadioDead):
            world.kill_radio(i)
            return
        world.kill_link(i)
        self.count("links_dropped")
        if spec.failsafe != "land":
            return
        # The autopilot's offboard-loss failsafe: once setpoints have stopped for
        # COM_OF_LOSS_T it leaves offboard (the model: HOLD); PX4 configured with
        # COM_OBL_RC_ACT = Land then lands by itself. The agent cannot: no link.
        model = world.vehicles
        while int(model.mode[i]) not in (Mode.HOLD, Mode.GROUND, Mode.LAND):  # noqa: ASYNC110
            await asyncio.sleep(world.dt)
        if int(model.mode[i]) == Mode.HOLD:
            model.land(i)
            self.count("failsafe_landings")

    async def _starve(self, index: int, spec: FaultStarve) -> None:
        loop = asyncio.get_running_loop()
        start, end = await self._until_start(index)
        self._mark(index, max(start, loop.time()))
        block, every = float(spec.block_s), float(spec.every_s)
        while loop.time() + block <= end:
            charge_time(block)
            self.starved_s += block
            self.count("starvations")
            await asyncio.sleep(every - block)

    async def _monitor(self) -> None:
        """Record mission start, ALARMs, landings and neighbour expiries as they happen."""
        loop = asyncio.get_running_loop()
        seen: dict[int, dict[int, float]] = {}
        while True:
            now = loop.time()
            self.mission_start()
            for a in self.agents:
                uid = a.cfg.uav_id
                heard = seen.setdefault(uid, {})
                current = {n.id for n in a.table}
                for nid in list(heard):
                    if nid not in current:
                        last = heard.pop(nid)
                        self.expired.append(
                            {
                                "uav": uid,
                                "neighbour": nid,
                                "t_s": round(now, 3),
                                "last_heard_s": round(last, 3),
                            }
                        )
                for nid in current:
                    t = a.table.heard_s(nid)
                    if t is not None:
                        heard[nid] = t
                self._watch_landing(a, now)
            await asyncio.sleep(MONITOR_PERIOD_S)

    def _reaction(self, a: AgentView) -> dict[str, Any] | None:
        alarm = next((t for t in a.mission.history if t.new is MissionState.ALARM), None)
        if alarm is None:
            return None
        return self.reactions.setdefault(
            a.cfg.uav_id, {"alarm_s": round(alarm.time_s, 3), "alarm_reason": alarm.reason}
        )

    def _watch_landing(self, a: AgentView, now: float) -> None:
        r = self._reaction(a)
        if r is None or self.world is None:
            return
        i = self.world.index_of(a.cfg.uav_id)
        mode = int(self.world.vehicles.mode[i])
        if "landing_s" not in r and mode == Mode.LAND:
            r["landing_s"] = round(now, 3)
        if "landing_s" in r and "landed_s" not in r and not self.world.vehicles.in_air()[i]:
            r["landed_s"] = round(now, 3)

    def _final_reactions(self, traj: Trajectory | None) -> None:
        """Complete the records at the end of the run (it may end between two looks)."""
        now = asyncio.get_running_loop().time() if _loop_running() else None
        for a in self.agents:
            if now is not None:
                self._watch_landing(a, now)
            r = self._reaction(a)
            if r is None:
                continue
            uid = a.cfg.uav_id
            if uid in self._land_cmd:
                r["land_command_s"] = round(self._land_cmd[uid], 3)
            if self.world is not None:
                i = self.world.index_of(uid)
                r["airborne_at_end"] = bool(self.world.vehicles.in_air()[i])
            if traj is not None and "landing_s" in r and "landed_s" not in r:
                k = traj.uav_ids.index(uid)
                on_ground = (traj.t_s >= r["landing_s"]) & (traj.down_m[:, k] > -0.05)
                hits = np.flatnonzero(on_ground)
                if hits.size:
                    r["landed_s"] = round(float(traj.t_s[hits[0]]), 3)

    def report(
        self,
        traj: Trajectory | None = None,
        uav_specs: Sequence[UavSpec] = (),
        outcomes: Sequence[UavOutcome] = (),
    ) -> dict[str, Any]:
        """What was injected and how the agents reacted (JSON-ready, loop times).

        With the run's trajectory, ``airborne`` repeats the distance metrics over every
        instant both UAVs are in the air, whatever their mission state: the mission
        metrics leave out a UAV in ALARM, but a UAV hovering or landing after a fault
        is still an obstacle, and hiding it would hide the degradation.
        """
        self._final_reactions(traj)
        airborne: dict[str, Any] | None = None
        if traj is not None and len(traj.t_s):
            m = compute_metrics(
                traj, uav_specs, outcomes, scenario="", seed=self.seed, mask=airborne_mask(traj)
            )
            airborne = {
                k: m[k]
                for k in (
                    "min_distance_m",
                    "min_distance_other_m",
                    "safety_violations",
                    "violations",
                )
            }
        return {
            "airborne": airborne,
            "specs": [f.model_dump(exclude_none=True) for f in self.faults],
            "mission_start_s": (
                round(self.mission_start_s, 3) if self.mission_start_s is not None else None
            ),
            "activated_s": [round(t, 3) if t is not None else None for t in self.activated_s],
            "counts": dict(sorted(self.counts.items())),
            "starved_s": round(self.starved_s, 3),
            "reactions": {str(k): v for k, v in sorted(self.reactions.items())},
            "expired": list(self.expired),
        }


def _loop_running() -> bool:
    try:
        asyncio.get_running_loop()
    except RuntimeError:
        return False
    return True


def airborne_mask(traj: Trajectory) -> npt.NDArray[np.bool_]:
    """(T, N): the UAV is more than ``AIRBORNE_M`` above the origin, position finite."""
    down = traj.down_m
    return np.isfinite(traj.north_m) & np.isfinite(traj.east_m) & (down < -AIRBORNE_M)


class FaultyRadio:
    """A ``Radio`` whose received frames suffer the plan's radio faults, and whose
    transmitter may go silent. Statistics are the inner radio's (``stats``), plus the
    fault's drops under ``dropped_by_reason`` ("fault_loss", "fault_burst",
    "fault_silent")."""

    def __init__(
        self, inner: Radio, plan: FaultPlan, uav_id: int, faults: Sequence[tuple[int, Any]]
    ) -> None:
        self.inner = inner
        self.plan = plan
        self.uav_id = uav_id
        self.max_frame_bytes: int = inner.max_frame_bytes
        self.stats: RadioStats = inner.stats
        self._faults = [(k, f, plan.rng(uav_id, k)) for k, f in faults]
        self._bad: dict[int, bool] = {}
        self._queue: deque[bytes] = deque()
        self._waiter: asyncio.Future[None] | None = None
        self._in_flight: set[asyncio.TimerHandle] = set()

    @property
    def healthy(self) -> bool:
        return self.inner.healthy

    async def open(self) -> None:
        await self.inner.open()

    async def close(self) -> None:
        for h in self._in_flight:
            h.cancel()
        self._in_flight.clear()
        await self.inner.close()
        self._wake()

    async def send(self, frame: bytes) -> None:
        now = asyncio.get_running_loop().time()
        for k, f, _ in self._faults:
            if isinstance(f, FaultSilent) and self.plan.active(k, now):
                self.plan.count("silenced")
                self.stats.drop("fault_silent")
                return
        await self.inner.send(frame)

    def frames(self) -> AsyncIterator[bytes]:
        return self._frames()

    def _wake(self) -> None:
        w = self._waiter
        if w is not None and not w.done():
            w.set_result(None)

    def _push(self, frame: bytes) -> None:
        self._queue.append(frame)
        self._wake()

    def _deliver_later(self, delay: float, frame: bytes) -> None:
        loop = asyncio.get_running_loop()

        def fire() -> None:
            self._in_flight.discard(handle)
            self._push(frame)

        handle = loop.call_later(delay, fire)
        self._in_flight.add(handle)

    def _on_frame(self, frame: bytes) -> None:
        now = asyncio.get_running_loop().time()
        plan = self.plan
        plan.count("frames_in")
        delay = 0.0
        copies: list[float] = []
        for k, f, rng in self._faults:
            if isinstance(f, FaultSilent) or not plan.active(k, now):
                continue
            if isinstance(f, FaultLoss):
                if rng.random() < f.p:
                    plan.count("loss_dropped")
                    self.stats.drop("fault_loss")
                    return
            elif isinstance(f, FaultBurst):
                bad = self._bad.get(k, False)
                bad = (rng.random() >= f.p_exit) if bad else (rng.random() < f.p_enter)
                self._bad[k] = bad
                if rng.random() < (f.loss_bad if bad else f.loss_good):
                    plan.count("burst_dropped")
                    self.stats.drop("fault_burst")
                    return
            elif isinstance(f, FaultLatency):
                extra = f.mean_s + f.jitter_s * (2.0 * rng.random() - 1.0)
                delay += max(0.0, extra)
                plan.count("delayed")
            elif isinstance(f, FaultReorder):
                if rng.random() < f.p:
                    delay += f.delay_s
                    plan.count("reordered")
            elif isinstance(f, FaultDuplicate) and rng.random() < f.p:
                copies.append(f.delay_s)
                plan.count("duplicated")
        for extra in [0.0, *copies]:
            if delay + extra > 0:
                self._deliver_later(delay + extra, frame)
            else:
                self._push(frame)

    async def _pump(self) -> None:
        async for frame in self.inner.frames():
            self._on_frame(frame)

    async def _frames(self) -> AsyncIterator[bytes]:
        loop = asyncio.get_running_loop()
        pump = loop.create_task(self._pump(), name=f"faulty-radio-{self.uav_id}")
        pump.add_done_callback(lambda _: self._wake())
        try:
            while True:
                while self._queue:
                    yield self._queue.popleft()
                if pump.done() and not self._in_flight:
                    if not pump.cancelled() and (exc := pump.exception()) is not None:
                        raise exc
                    return
                self._waiter = loop.create_future()
                try:
                    await self._waiter
                finally:
                    self._waiter = None
        finally:
            pump.cancel()


class FaultyVehicle:
    """A ``Vehicle`` behind the plan's vehicle faults of one UAV.

    ``gps_glitch``: the position estimate jumps by ``jump_m`` — telemetry (NED and
    latitude/longitude) is shifted, and so are the setpoints on their way back (the
    autopilot flies in its own, equally shifted, frame), so the true path is the
    agent's plan executed on a wrong belief of where it is. ``stale_telemetry``:
    snapshots are swallowed while the vehicle flies on. ``task_raise``: the named
    coroutine's vehicle call raises ``InjectedFault``.
    """

    def __init__(
        self, inner: Vehicle, plan: FaultPlan, uav_id: int, faults: Sequence[tuple[int, Any]]
    ) -> None:
        self.inner = inner
        self.plan = plan
        self.uav_id = uav_id
        self._faults = list(faults)
        self._jumps: dict[int, tuple[float, float]] = {}
        for k, f in self._faults:
            if isinstance(f, FaultGpsGlitch):
                bearing = f.bearing_deg
                if bearing is None:
                    bearing = float(plan.rng(uav_id, k).uniform(0.0, 360.0))
                b = math.radians(float(bearing))
                self._jumps[k] = (f.jump_m * math.cos(b), f.jump_m * math.sin(b))
        self._offset: tuple[float, float] = (0.0, 0.0)
        """The glitch offset of the last snapshot handed to the agent."""

    def __getattr__(self, name: str) -> Any:
        return getattr(self.inner, name)

    def _active(self, kind: type, now: float, task: str | None = None) -> list[int]:
        return [
            k
            for k, f in self._faults
            if isinstance(f, kind)
            and (task is None or getattr(f, "task", None) == task)
            and self.plan.active(k, now)
        ]

    def _raise_if(self, task: str) -> None:
        now = asyncio.get_running_loop().time()
        if self._active(FaultTaskRaise, now, task):
            self.plan.count(f"raised_{task}")
            raise InjectedFault(f"injected fault: the {task} coroutine's vehicle call raised")

    async def connect(self) -> None:
        await self.inner.connect()

    async def wait_ready(self, timeout_s: float) -> None:
        await self.inner.wait_ready(timeout_s)

    async def arm(self) -> None:
        await self.inner.arm()

    async def takeoff(self, altitude_m: float) -> None:
        await self.inner.takeoff(altitude_m)

    async def set_position_setpoint(
        self, position_ned: Vec3, speed_mps: float, velocity_ne: Vec2 = (0.0, 0.0)
    ) -> None:
        self._raise_if("setpoints")
        dn, de = self._offset
        if dn or de:
            position_ned = (position_ned[0] - dn, position_ned[1] - de, position_ned[2])
        await self.inner.set_position_setpoint(position_ned, speed_mps, velocity_ne)

    async def start_offboard(self) -> None:
        await self.inner.start_offboard()

    async def hold(self) -> None:
        await self.inner.hold()

    async def land(self) -> None:
        self.plan.note_land_command(self.uav_id, asyncio.get_running_loop().time())
        await self.inner.land()

    async def disarm(self) -> None:
        await self.inner.disarm()

    async def close(self) -> None:
        await self.inner.close()

    def telemetry(self) -> AsyncIterator[Telemetry]:
        return self._telemetry()

    def _glitched(self, t: Telemetry, dn: float, de: float) -> Telemetry:
        n, e, d = t.position_ned
        assert self.plan.origin is not None
        lat, lon, _ = self.plan.origin.to_geodetic(n + dn, e + de, d)
        return dataclasses.replace(
            t, position_ned=(n + dn, e + de, d), latitude_deg=lat, longitude_deg=lon
        )

    async def _telemetry(self) -> AsyncIterator[Telemetry]:
        loop = asyncio.get_running_loop()
        async for t in self.inner.telemetry():
            now = loop.time()
            self._raise_if("telemetry")
            if self._active(FaultStaleTelemetry, now):
                self.plan.count("stale_dropped")
                continue
            dn = de = 0.0
            for k in self._active(FaultGpsGlitch, now):
                jn, je = self._jumps[k]
                dn, de = dn + jn, de + je
            if dn or de:
                self.plan.count("glitched_snapshots")
                t = self._glitched(t, dn, de)
            self._offset = (dn, de)
            yield t


def url_fault_radio(
    inner: Radio, text: str, *, node_id: int, seed: int = 0, source: str = "radio URL"
) -> FaultyRadio:
    """``inner`` behind the radio faults of a URL's ``fault=`` text (``parse_fault_option``
    form; only the radio kinds: loss, burst, latency, duplicate, reorder, silent).

    Receive faults act on what this node hears, ``silent`` on what it sends; ``at_s``
    counts from the mission start of the agents attached to ``radio.plan`` (``attach``;
    a fault with ``at_s`` on a radio no agent uses never starts), others from the start.
    The random draws come from ``seed``. ``ValueError`` names a bad or unsupported fault.
    """
    specs = parse_fault_option(text, source, uav=node_id if node_id >= 1 else None, on="radio")
    if not specs:
        raise ValueError(f"{source}: fault= names no fault")
    plan = FaultPlan(specs, seed)
    radio = plan.radio(node_id, inner)
    if not isinstance(radio, FaultyRadio):  # every fault was for another UAV's receiver
        raise ValueError(f"{source}: no fault applies to node {node_id} (check their uav=)")
    return radio


def url_fault_vehicle(
    inner: Vehicle,
    text: str,
    *,
    uav_id: int,
    origin: Origin,
    seed: int = 0,
    source: str = "vehicle url",
) -> FaultyVehicle:
    """``inner`` behind the vehicle faults of a URL's ``fault=`` text (``parse_fault_option``
    form; only the vehicle kinds: gps_glitch, stale_telemetry, task_raise), all for UAV
    ``uav_id``.

    ``at_s`` counts from the mission start of the agents attached to ``vehicle.plan``
    (``attach``; until one is attached and flying, no fault starts); ``origin`` turns a
    glitch's NED shift into latitude/longitude. The random draws (a glitch's bearing when
    none is given) come from ``seed``. ``ValueError`` names a bad or unsupported fault.
    """
    specs = parse_fault_option(text, source, uav=uav_id, on="vehicle")
    if not specs:
        raise ValueError(f"{source}: fault= names no fault")
    vehicle = FaultPlan(specs, seed, origin=origin).vehicle(uav_id, inner)
    assert isinstance(vehicle, FaultyVehicle)  # every fault is uav_id's
    return vehicle
