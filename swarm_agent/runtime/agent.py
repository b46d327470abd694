"""The agent: one UAV's coroutines on one event loop, in one ``asyncio.TaskGroup``.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import time
from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass, field
from typing import Any, TypeVar

from swarm_agent.core import messages as msg
from swarm_agent.core.agent_core import (
    SILENT_GROWTH_SHARE,
    SILENT_HOLD_PERIODS,
    WIDEN_BY_ACCURACY,
    AgentCore,
    Ending,
)
from swarm_agent.core.goal_block import GoalBlockWatch
from swarm_agent.core.mission import AIRBORNE_STATES, Mission, MissionEvent, MissionState
from swarm_agent.core.mode_watch import ModeWatch
from swarm_agent.core.neighbour_table import NeighbourTable
from swarm_agent.core.planner import Decision
from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.runtime.config import AgentConfig
from swarm_agent.runtime.logs import AgentLog, JsonlSink
from swarm_agent.runtime.netguard import RejectionSummary, install_frame_filter
from swarm_agent.runtime.relay import CommandRelay
from swarm_agent.vehicles.base import Telemetry, Vehicle, VehicleError

T = TypeVar("T")


#: The supervisor's tick, s.
SUPERVISOR_PERIOD_S = 0.1

__all__ = [
    "SILENT_GROWTH_SHARE",
    "SILENT_HOLD_PERIODS",
    "SUPERVISOR_PERIOD_S",
    "WIDEN_BY_ACCURACY",
    "Agent",
    "AgentResult",
]


class _Alarm(Exception):
    """Raised inside the sequencer when the mission went to ALARM meanwhile."""


@dataclass
class AgentResult:
    """How an agent's run ended."""

    uav_id: int
    final_state: MissionState
    reached_goals: int
    goals: int
    mission_time_s: float
    alarm_reason: str | None
    radio_stats: dict[str, Any] = field(default_factory=dict)
    goal_blocked_s: float | None = None
    """Loop time the goal was first found blocked (another UAV hovering on it)."""
    flock_time_s: float | None = None
    """``flocking = "dynamic"``: time flown as a member of a dynamic flock (else None)."""
    flock_spans: list[tuple[int, float, float | None]] = field(default_factory=list)
    """``flocking = "dynamic"``: (flock, joined, left or None) of each membership."""
    mate_intervals: list[tuple[int, float, float]] = field(default_factory=list)
    """``flocking = "dynamic"``: (other UAV, from, to) flown with under the flock rules."""

    @property
    def reached_goal(self) -> bool:
        return self.reached_goals >= self.goals


class Agent:
    """One UAV's agent. ``await agent.run()`` flies the mission and returns."""

    def __init__(
        self,
        config: AgentConfig,
        vehicle: Vehicle,
        radio: Radio,
        keyring: msg.Keyring,
        *,
        wall: Callable[[], float] = time.time,
        log: AgentLog | None = None,
    ):
        self.cfg = config
        self.params = config.params
        self.vehicle = vehicle
        self.radio = radio
        self.keyring = keyring
        self.wall = wall
        self.core: AgentCore[Telemetry] = AgentCore(config, keyring)
        self.rejections = RejectionSummary(self.verifier, radio.stats, 0.0)
        """Refused frames, summed up once a second (never one log line each)."""
        # Relay delays; seeded again with the wall clock in ``run`` (reproducible in the
        # simulator, whose wall clock starts the same in every run).
        self.relay = CommandRelay(
            radio,
            random.Random(config.uav_id),
            on_error=lambda e: self.log.warning("relay_send_failed", error=e),
        )
        self._streaming = asyncio.Event()
        self._shutdown_requested = False
        self._changed: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._log_arg = log
        self.log: AgentLog = log or AgentLog(
            config.uav_id, self._state_name, self._now_or_zero, wall, None
        )
        self._tg_tasks: list[asyncio.Task[None]] = []

    # ------------------------------------------------------- the core's state
    @property
    def mission(self) -> Mission:
        return self.core.mission

    @property
    def table(self) -> NeighbourTable:
        return self.core.table

    @property
    def verifier(self) -> msg.FrameVerifier:
        return self.core.verifier

    @property
    def telem(self) -> Telemetry | None:
        return self.core.telem

    @property
    def decision(self) -> Decision | None:
        return self.core.decision

    @property
    def counters(self) -> dict[str, int]:
        return self.core.counters

    @property
    def mode_watch(self) -> ModeWatch:
        return self.core.mode_watch

    @property
    def goal_watch(self) -> GoalBlockWatch:
        return self.core.goal_watch

    @property
    def goal_blocked_s(self) -> float | None:
        """Loop time the goal was first found blocked (another UAV hovering on it)."""
        return self.core.goal_blocked_s

    # ----------------------------------------------------------------- helpers
    def _flush(self) -> None:
        """Write the core's log notes and wake the waiters of a state change."""
        for n in self.core.notes_to_log():
            # ``state``: the mission state when the note was made (a command is logged in
            # the state it found), in the record's own ``state`` place.
            getattr(self.log, n.level)(n.event, state=n.state, **n.fields)
            if n.sync:
                self.log.sync()
        if self.core.state_changed():
            assert self._changed is not None
            self._changed.set()

    @property
    def streaming(self) -> bool:
        """Whether the setpoint stream is on (``_setpoints`` sleeps on it otherwise)."""
        return self._streaming.is_set()

    @streaming.setter
    def streaming(self, on: bool) -> None:
        if on:
            self._streaming.set()
        else:
            self._streaming.clear()

    def _state_name(self) -> str:
        return self.mission.state.name

    def _now_or_zero(self) -> float:
        return self._loop.time() if self._loop is not None else 0.0

    def now(self) -> float:
        assert self._loop is not None
        return self._loop.time()

    def count(self, key: str, n: int = 1) -> None:
        self.core.count(key, n)

    def event(self, ev: MissionEvent, reason: str = "") -> None:
        """Feed an event to the mission state machine; log and signal a transition."""
        self.core.handle(ev, self.now(), reason)
        self._flush()

    def alarm(self, reason: str) -> None:
        self.event(MissionEvent.FAULT, reason)

    def request_shutdown(self, reason: str = "shutdown requested") -> None:
        """SIGINT/SIGTERM: land where it is, close the links, flush the log, exit."""
        if self._loop is None:
            return
        self.log.warning("shutdown", reason=reason)
        self._shutdown_requested = True
        self.event(MissionEvent.LAND, reason)  # in ALARM: ends the beacon instead

    async def _wait_state(self, pred: Callable[[MissionState], bool]) -> MissionState:
        assert self._changed is not None
        while not pred(self.mission.state):
            self._changed.clear()
            await self._changed.wait()
        return self.mission.state

    async def _step(self, aw: Awaitable[T], timeout_s: float | None = None) -> T:
        """Await a vehicle command, abandoning it if the mission goes to ALARM."""
        task: asyncio.Future[T] = asyncio.ensure_future(aw)
        alarm = asyncio.ensure_future(
            self._wait_state(lambda s: s in (MissionState.ALARM, MissionState.LANDING))
        )
        waiters: set[asyncio.Future[Any]] = {task, alarm}
        try:
            done, _ = await asyncio.wait(
                waiters, timeout=timeout_s, return_when=asyncio.FIRST_COMPLETED
            )
            if task in done:
                return task.result()
            if alarm in done:
                raise _Alarm(self.mission.alarm_reason or self.mission.state.name)
            raise VehicleError(f"command timed out after {timeout_s} s")
        finally:
            pending = {f for f in waiters if not f.done()}
            for f in pending:
                f.cancel()
            if pending:
                await asyncio.wait(pending)
            if task.done() and not task.cancelled():
                task.exception()  # retrieved: an abandoned command's error is not news

    # -------------------------------------------------------------------- run
    async def run(self) -> AgentResult:
        self._loop = asyncio.get_running_loop()
        self._changed = asyncio.Event()
        self.relay.rng.seed(self.cfg.uav_id * 1_000_003 + int(self.wall() * 1000))
        if self._log_arg is None and self.cfg.logging.dir is not None:
            sink = JsonlSink(
                self.cfg.logging.dir / f"uav{self.cfg.uav_id}.jsonl",
                self.now,
                self.cfg.logging.flush_interval_s,
            )
            self.log = AgentLog(
                self.cfg.uav_id,
                self._state_name,
                self.now,
                self.wall,
                sink,
                console=self.cfg.logging.console,
            )
        # Building a decision record costs a dict a tick: only when it goes to a file.
        self.core.log_decisions = self.cfg.logging.log_decisions and self.log.sink is not None
        self.log.info(
            "agent_start",
            flock=self.cfg.flock,
            goals=[list(g) for g in self.cfg.goals_ne],
            params=self.params.to_dict(),
        )
        self.rejections = RejectionSummary(self.verifier, self.radio.stats, self.now())
        try:
            install_frame_filter(self.radio)
            await self.radio.open()
            async with asyncio.TaskGroup() as tg:
                self._spawn(tg, "receive", self._receive)
                self._spawn(tg, "expiry", self._expiry)
                self._spawn(tg, "supervisor", self._supervisor)
                tg.create_task(self._sequencer(tg), name="mission")
        finally:
            self.relay.cancel()
            with contextlib.suppress(Exception):
                await self.radio.close()
            with contextlib.suppress(Exception):
                await self.vehicle.close()
            self.log.info(
                "agent_stop",
                final_state=self.mission.state.name,
                mission_time_s=round(self.mission.mission_time_s(self.now()), 3),
                alarm_reason=self.mission.alarm_reason,
                radio=self.radio_stats(),
            )
            self.log.close()
        return self.result_so_far()

    def result_so_far(self) -> AgentResult:
        """How the mission stands now (also for a run that was cut short)."""
        return AgentResult(
            uav_id=self.cfg.uav_id,
            final_state=self.mission.state,
            reached_goals=self.mission.goal_index,
            goals=len(self.cfg.goals_ne),
            mission_time_s=self.mission.mission_time_s(self.now()),
            alarm_reason=self.mission.alarm_reason,
            radio_stats=self.radio_stats(),
            goal_blocked_s=self.goal_blocked_s,
            flock_time_s=self.core.flock_time_s(self.now()) if self.core.dynamic else None,
            mate_intervals=self.core.mates_so_far(self.now()) if self.core.dynamic else [],
            flock_spans=list(self.core.flock_spans),
        )

    def radio_stats(self) -> dict[str, Any]:
        st = self.radio.stats
        return {
            "frames_sent": st.frames_sent,
            "frames_received": st.frames_received,
            "send_failures": st.send_failures,
            "radio_dropped": dict(st.dropped_by_reason),
            "kernel_dropped": st.kernel_dropped,
            "rejected": dict(self.core.verifier.counts),
            "neighbour_duplicates": self.core.table.duplicates,
            "relayed": self.relay.relayed,
            "accepted": dict(self.core.counters),
        }

    def _spawn(
        self, tg: asyncio.TaskGroup, name: str, fn: Callable[[], Coroutine[Any, Any, None]]
    ) -> None:
        self._tg_tasks.append(tg.create_task(self._guard(name, fn), name=name))

    async def _guard(self, name: str, fn: Callable[[], Coroutine[Any, Any, None]]) -> None:
        try:
            await fn()
        except asyncio.CancelledError:
            raise
        except Exception as exc:
            self.log.error("error", task=name, error=repr(exc))
            self.alarm(f"task {name} died: {exc!r}")

    # --------------------------------------------------------------- sequencer
    async def _sequencer(self, tg: asyncio.TaskGroup) -> None:
        try:
            await self._fly(tg)
        except _Alarm:
            pass
        except Exception as exc:  # the sequencer itself failed: still land
            self.log.error("error", task="mission", error=repr(exc))
            self.alarm(f"mission sequencer failed: {exc!r}")
        finally:
            try:
                await self._land_and_finish()
            finally:
                for t in self._tg_tasks:
                    t.cancel()

    async def _fly(self, tg: asyncio.TaskGroup) -> None:
        cfg, S = self.cfg, MissionState
        self.event(MissionEvent.PREPARE)
        await self._step(self.vehicle.connect(), cfg.safety.ready_timeout_s)
        self._spawn(tg, "telemetry", self._telemetry)
        await self._step(self.vehicle.wait_ready(cfg.safety.ready_timeout_s))
        self._spawn(tg, "broadcast", self._broadcast)
        await self._step(self.vehicle.arm(), cfg.safety.command_timeout_s)
        await self._step(self.vehicle.takeoff(self.params.altitude_m), cfg.safety.command_timeout_s)
        self.event(MissionEvent.READY)
        self._spawn(tg, "planner", self._planner)
        self._spawn(tg, "setpoints", self._setpoints)
        if cfg.auto_start:
            self.event(MissionEvent.START, "auto_start")
        while True:
            state = await self._wait_state(lambda s: s is not S.AT_START)
            if state is not S.FLYING:
                return
            await self._begin_offboard()
            state = await self._wait_state(lambda s: s is not S.FLYING)
            self.streaming = False
            self.core.offboard_stopped()
            if state is S.AT_START:  # STOP: hold here until START again
                await self._step(self.vehicle.hold(), cfg.safety.command_timeout_s)
                continue
            return

    async def _begin_offboard(self) -> None:
        self._require_telem()
        self.core.hover_here()
        self.streaming = True
        # PX4 accepts offboard only after setpoints have been streaming for a while.
        await asyncio.sleep(self.cfg.offboard_warmup_s)
        await self._step(self.vehicle.start_offboard(), self.cfg.safety.command_timeout_s)
        # Acknowledged; the mode shows with the next heartbeats (core/mode_watch.py).
        self.core.offboard_started(self.now())
        self.log.info(
            "offboard",
            setpoint=list(self.core.setpoint.position_ned) if self.core.setpoint else None,
            mode_grace_s=round(self.core.mode_watch.grace_s, 3),
        )

    async def _land_and_finish(self) -> None:
        S, E = MissionState, Ending
        self.streaming = False
        self.core.offboard_stopped()
        ending = self.core.ending()
        if ending in (E.ALARM_HOLD, E.ALARM_LAND, E.ALARM_GROUND):
            try:
                if ending is E.ALARM_HOLD:
                    await asyncio.wait_for(self.vehicle.hold(), 5.0)
                elif ending is E.ALARM_LAND:
                    await asyncio.wait_for(self.vehicle.land(), self.cfg.safety.command_timeout_s)
                    self.event(MissionEvent.LANDED)
                    self.log.info("landed")
            except Exception as exc:
                self.log.error("error", task="alarm_landing", error=repr(exc))
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self.vehicle.disarm(), 5.0)
            self.log.sync()
            await self._alarm_beacon()
            return
        if ending is E.HOLD:
            await self.vehicle.hold()
            return
        if ending in (E.LAND, E.GROUND):
            if self.mission.state is not S.AT_GOAL:
                self.event(MissionEvent.LAND, "shutdown")
            if ending is E.LAND:
                await asyncio.wait_for(self.vehicle.land(), self.cfg.safety.command_timeout_s)
            with contextlib.suppress(VehicleError):
                await self.vehicle.disarm()
            self.event(MissionEvent.LANDED)
            await self._farewell()

    async def _farewell(self) -> None:
        """Tell the neighbours this UAV is DONE (on the ground), so that they drop it at
        once instead of holding a silent, possibly airborne neighbour and keeping clear
        of its goal (the crowd guard's right of way at shared goals)."""
        m = self.core.farewell(self.now(), self.wall())
        if m is None:
            return
        with contextlib.suppress(RadioError, ValueError):
            await self.radio.send(msg.encode(m, self.keyring))

    async def _alarm_beacon(self) -> None:
        """After an ALARM the UAV may still be in the air (a lost link with an autopilot
        that holds): keep broadcasting its last known state — with a growing uncertainty,
        see ``core.agent_rules.reported_kinematics`` — and receiving, for as long as it is
        known airborne (until fresh telemetry shows it on the ground, the agent is shut
        down, or ``alarm_beacon_s``), so others can avoid it."""
        loop_deadline = self.now() + self.cfg.safety.alarm_beacon_s
        while self.now() < loop_deadline and not self._shutdown_requested:
            if not self.core.beacon_needed(self.now()):
                return
            await asyncio.sleep(self.params.comm_period_s / 2)
        self.log.warning("alarm_beacon_ended", after_s=self.cfg.safety.alarm_beacon_s)

    def _require_telem(self) -> Telemetry:
        if self.telem is None:
            raise VehicleError("no telemetry yet")
        return self.telem

    # -------------------------------------------------------------- coroutines
    async def _telemetry(self) -> None:
        period = 1.0 / self.cfg.logging.telemetry_hz
        last_log = -math.inf
        async for t in self.vehicle.telemetry():
            now = self.now()
            self.core.on_telemetry(t, now)
            if now - last_log >= period and self.log.sink is not None:
                last_log = now
                self.log.debug(
                    "telemetry",
                    ned=[round(x, 3) for x in t.position_ned],
                    vel=[round(x, 3) for x in t.velocity_ned],
                    hacc=round(t.gps_hacc_m, 2),
                    armed=t.armed,
                    in_air=t.in_air,
                    battery=round(t.battery_pct, 1),
                    mode=t.flight_mode,
                    link=t.link_ok,
                )
        if self.mission.state in AIRBORNE_STATES:
            raise VehicleError("telemetry stream ended")

    async def _broadcast(self) -> None:
        while True:
            m = self.core.flocam(self.now(), self.wall()) if self.core.broadcasting else None
            if m is not None:
                try:
                    await self.radio.send(msg.encode(m, self.keyring))
                except RadioError as exc:
                    self.count("send_error")
                    self.log.warning("radio_send_failed", error=str(exc))
            await asyncio.sleep(self.params.comm_period_s)

    async def _receive(self) -> None:
        async for frame in self.radio.frames():
            self._on_frame(frame)

    def _on_frame(self, frame: bytes) -> None:
        now = self.now()
        m = self.core.on_frame(frame, now, self.wall())
        if isinstance(m, msg.Rejected):
            self.rejections.note(m)
        elif isinstance(m, msg.Service):
            self.relay.offer(frame, m)  # accepted, so authentic and new: pass it on once
            self.core.on_command(m, now)
        self._flush()

    async def _expiry(self) -> None:
        while True:
            await asyncio.sleep(self.params.comm_period_s / 2)
            self.core.expire(self.now())
            self._flush()

    async def _planner(self) -> None:
        S = MissionState
        period = self.params.planner_period_s
        start = self.now()
        while True:
            if self.mission.state is S.FLYING:
                await asyncio.sleep(period)
            else:
                # Nothing to plan: sleep until FLYING, then resume in phase.
                await self._wait_state(lambda s: s is S.FLYING)
                await self._next_tick(start, period)
            if self.mission.state is not S.FLYING or self.telem is None:
                continue
            self._plan_once()

    def _plan_once(self) -> None:
        self._require_telem()
        self.core.plan(self.now())
        self._flush()

    async def _setpoints(self) -> None:
        period = 1.0 / self.cfg.setpoint_hz
        start = self.now()
        while True:
            if not self.streaming:
                # Stream off: sleep until it is switched on, then resume in phase.
                await self._streaming.wait()
                await self._next_tick(start, period)
                if not self.streaming:
                    continue
            sp = self.core.setpoint
            if sp is not None:
                await self.vehicle.set_position_setpoint(sp.position_ned, sp.speed_mps, sp.ff_ne)
            self.core.next_setpoint_at(self.now() + period)
            await asyncio.sleep(period)

    async def _next_tick(self, start: float, period: float) -> None:
        """Sleep until the next instant ``start + k·period`` (k whole), so that a periodic
        loop that slept through idle ticks resumes on the grid it had been ticking on."""
        now = self.now()
        await asyncio.sleep(start + math.ceil((now - start) / period) * period - now)

    async def _supervisor(self) -> None:
        while True:
            await asyncio.sleep(SUPERVISOR_PERIOD_S)
            now = self.now()
            refused = self.rejections.summary(now)
            if refused is not None:
                self.log.info("frames_rejected", **refused)
            reason = self.core.check(now, self.radio.healthy)
            self._flush()
            if reason is not None:
                self.alarm(reason)
