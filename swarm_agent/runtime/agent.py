"""The agent: one UAV's coroutines on one event loop, in one ``asyncio.TaskGroup``.

Named coroutines: ``mission`` (the sequencer: connect, arm, take off, offboard,
land), ``telemetry``, ``broadcast``, ``receive``, ``expiry``, ``planner``,
``setpoints`` and ``supervisor``. Every coroutine but the sequencer runs under a
guard: if it raises, the mission goes to ALARM with the reason and the sequencer
lands the UAV where it is. Time comes from the running loop only, wall-clock
timestamps (logs, the wire) from the injected ``wall`` callable, so the simulator
runs this code unchanged in virtual time.
"""

from __future__ import annotations

import asyncio
import contextlib
import math
import random
import time
from collections.abc import Awaitable, Callable, Coroutine
from dataclasses import dataclass, field, replace
from typing import Any, TypeVar

from swarm_agent.core import messages as msg
from swarm_agent.core.distances import braking_distance_m
from swarm_agent.core.goal_block import GoalBlock, GoalBlockWatch
from swarm_agent.core.lead import planning_lead_s, predicted_own
from swarm_agent.core.mission import (
    AIRBORNE_STATES,
    Mission,
    MissionEvent,
    MissionState,
    alarm_cause,
)
from swarm_agent.core.mode_watch import ModeWatch
from swarm_agent.core.neighbour_table import NeighbourTable, neighbour_state_from_flocam
from swarm_agent.core.neighbours import Vec3
from swarm_agent.core.planner import Decision
from swarm_agent.core.planners import plan
from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.runtime.base_station import BASE_STATION_ID
from swarm_agent.runtime.config import AgentConfig
from swarm_agent.runtime.logs import AgentLog, JsonlSink
from swarm_agent.runtime.netguard import RejectionSummary, install_frame_filter
from swarm_agent.runtime.relay import CommandRelay
from swarm_agent.vehicles.base import Telemetry, Vehicle, VehicleError

T = TypeVar("T")


#: The supervisor's clock check: this many stale/future rejections within the window,
#: with no FLOCAM accepted, mean this UAV cannot be heard (or hear) — ALARM.
CLOCK_CHECK_WINDOW_S = 5.0
CLOCK_CHECK_MIN_REJECTED = 3
#: How often the supervisor looks at the clock check, s (the other checks: every tick).
CLOCK_CHECK_PERIOD_S = 1.0
#: The supervisor's tick, s.
SUPERVISOR_PERIOD_S = 0.1
#: A flight-controller silence longer than this, ridden out within the grace, is logged
#: as a link gap when the link comes back, s (telemetry normally arrives at 10 Hz).
LINK_GAP_LOG_S = 0.3
#: A neighbour that falls silent while in the air is kept (dead-reckoned, widened) this
#: many comm periods after its last message, instead of the ttl (SPEC: 3 periods).
SILENT_HOLD_PERIODS = 10.0
#: How fast a silent neighbour's uncertainty grows, as a share of this UAV's max speed
#: per second of silence beyond one comm period (``NeighbourTable.estimates``).
SILENT_GROWTH_SHARE = 0.5
#: How fast the reported position accuracy of a UAV in ALARM that lost its flight
#: controller grows while it may still be hovering (GPS drift under a holding autopilot).
ALARM_DRIFT_MPS = 0.1
#: Whether a neighbour reporting a worse GPS accuracy than this UAV's nominal one (a UAV
#: in ALARM reports how far it may have drifted) is widened by the difference.
WIDEN_BY_ACCURACY = True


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
        self.mission = Mission(goals=config.goals_ne)
        self.table = NeighbourTable()
        self.verifier = msg.FrameVerifier(keyring)
        self.rejections = RejectionSummary(self.verifier, radio.stats, 0.0)
        """Refused frames, summed up once a second (never one log line each)."""
        # Relay delays; seeded again with the wall clock in ``run`` (reproducible in the
        # simulator, whose wall clock starts the same in every run).
        self.relay = CommandRelay(
            radio,
            random.Random(config.uav_id),
            on_error=lambda e: self.log.warning("relay_send_failed", error=e),
        )
        self.telem: Telemetry | None = None
        self.decision: Decision | None = None
        self.setpoint_ned: Vec3 | None = None
        self.setpoint_speed_mps: float = config.params.max_speed_mps
        self._next_setpoint_s: float | None = None
        """When ``_setpoints`` sends next (its clock); the planner's lead time ends there."""
        self._streaming = asyncio.Event()
        self.counters: dict[str, int] = {}
        self.peer_clock_rejected = 0
        self._shutdown_requested = False
        p = config.params
        # How far the UAV can be from its last report once we lost it: the autopilot flies
        # on for up to a second (offboard-loss timeout), then brakes.
        self._drift_bound_m = p.max_speed_mps * 1.0 + braking_distance_m(
            p.max_speed_mps, p.max_accel_mps2, p.jerk_mps3
        )
        """Authenticated frames of other UAVs refused as stale/future (the clock check)."""
        self._changed: asyncio.Event | None = None
        self._loop: asyncio.AbstractEventLoop | None = None
        self._msg_id = {"flocam": 0, "service": 0}
        self._log_arg = log
        self.log: AgentLog = log or AgentLog(
            config.uav_id, self._state_name, self._now_or_zero, wall, None
        )
        self._tg_tasks: list[asyncio.Task[None]] = []
        self._offboard_on = False
        self.mode_watch = ModeWatch("OFFBOARD")
        self._last_ts: float | None = None
        self.goal_watch = GoalBlockWatch(
            config.safety.goal_blocked_s,
            p.safety_distance_m,
            watch_within_m=p.safety_distance_m + p.reaction_distance_m,
        )
        self.goal_blocked_s: float | None = None
        self._hold_ne: tuple[float, float] | None = None
        # The current goal and its geodetic position (the wire carries the latter).
        self._goal_geodetic: tuple[tuple[float, float], tuple[float, float, float]] | None = None

    # ----------------------------------------------------------------- helpers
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
        self.counters[key] = self.counters.get(key, 0) + n

    def event(self, ev: MissionEvent, reason: str = "") -> None:
        """Feed an event to the mission state machine; log and signal a transition."""
        tr = self.mission.handle(ev, self.now(), reason)
        if tr is None:
            return
        fields: dict[str, Any] = {
            "old": tr.old.name,
            "new": tr.new.name,
            "cause": tr.event.name,
            "reason": tr.reason,
            "mission_time_s": round(self.mission.mission_time_s(self.now()), 3),
            "goal_index": self.mission.goal_index,
        }
        if tr.new is MissionState.ALARM:
            self.log.error("alarm", **fields)
            self.log.sync()
        else:
            self.log.info("state", **fields)
        assert self._changed is not None
        self._changed.set()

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
        )

    def radio_stats(self) -> dict[str, Any]:
        st = self.radio.stats
        return {
            "frames_sent": st.frames_sent,
            "frames_received": st.frames_received,
            "send_failures": st.send_failures,
            "radio_dropped": dict(st.dropped_by_reason),
            "kernel_dropped": st.kernel_dropped,
            "rejected": dict(self.verifier.counts),
            "neighbour_duplicates": self.table.duplicates,
            "relayed": self.relay.relayed,
            "accepted": dict(self.counters),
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
            self._offboard_on = False
            self.mode_watch.stop()
            if state is S.AT_START:  # STOP: hold here until START again
                await self._step(self.vehicle.hold(), cfg.safety.command_timeout_s)
                continue
            return

    async def _begin_offboard(self) -> None:
        t = self._require_telem()
        self.setpoint_ned = (t.position_ned[0], t.position_ned[1], -self.params.altitude_m)
        self.setpoint_speed_mps = self.params.max_speed_mps
        self.streaming = True
        # PX4 accepts offboard only after setpoints have been streaming for a while.
        await asyncio.sleep(self.cfg.offboard_warmup_s)
        await self._step(self.vehicle.start_offboard(), self.cfg.safety.command_timeout_s)
        self.mission.restart_clock(self.now())
        self._offboard_on = True
        # Acknowledged; the mode shows with the next heartbeats (core/mode_watch.py).
        self.mode_watch.start(self.now())
        self.log.info(
            "offboard",
            setpoint=list(self.setpoint_ned),
            mode_grace_s=round(self.mode_watch.grace_s, 3),
        )

    async def _land_and_finish(self) -> None:
        S = MissionState
        self.streaming = False
        self._offboard_on = False
        self.mode_watch.stop()
        airborne = self.telem is not None and self.telem.in_air
        if self.mission.state is S.ALARM:
            action = "land"
            if "link" in (self.mission.alarm_reason or ""):
                action = self.cfg.safety.lost_link_action
            if airborne:
                try:
                    if action == "hold":
                        await asyncio.wait_for(self.vehicle.hold(), 5.0)
                    else:
                        await asyncio.wait_for(
                            self.vehicle.land(), self.cfg.safety.command_timeout_s
                        )
                        self.event(MissionEvent.LANDED)
                        self.log.info("landed")
                except Exception as exc:
                    self.log.error("error", task="alarm_landing", error=repr(exc))
            with contextlib.suppress(Exception):
                await asyncio.wait_for(self.vehicle.disarm(), 5.0)
            self.log.sync()
            await self._alarm_beacon()
            return
        if self.mission.state is S.AT_GOAL and not self.cfg.land_at_end:
            await self.vehicle.hold()
            return
        if self.mission.state in (S.AT_GOAL, S.LANDING, S.AT_START, S.FLYING, S.PREPARING):
            if self.mission.state is not S.AT_GOAL:
                self.event(MissionEvent.LAND, "shutdown")
            if airborne or self.mission.state is S.LANDING:
                await asyncio.wait_for(self.vehicle.land(), self.cfg.safety.command_timeout_s)
            with contextlib.suppress(VehicleError):
                await self.vehicle.disarm()
            self.event(MissionEvent.LANDED)
            await self._farewell()

    async def _farewell(self) -> None:
        """Tell the neighbours this UAV is DONE (on the ground), so that they drop it at
        once instead of holding a silent, possibly airborne neighbour and keeping clear
        of its goal (the crowd guard's right of way at shared goals)."""
        t = self.telem
        if t is None or self.mission.state is not MissionState.DONE:
            return
        with contextlib.suppress(RadioError, ValueError):
            await self.radio.send(msg.encode(self._flocam(t), self.keyring))

    async def _alarm_beacon(self) -> None:
        """After an ALARM the UAV may still be in the air (a lost link with an autopilot
        that holds): keep broadcasting its last known state — with a growing uncertainty,
        see ``_flocam`` — and receiving, for as long as it is known airborne (until fresh
        telemetry shows it on the ground, the agent is shut down, or ``alarm_beacon_s``),
        so others can avoid it."""
        loop_deadline = self.now() + self.cfg.safety.alarm_beacon_s
        while self.now() < loop_deadline and not self._shutdown_requested:
            t = self.telem
            if t is None:
                return
            fresh = self.now() - t.time_s <= self.cfg.safety.telemetry_stale_s and t.link_ok
            if fresh and not t.in_air:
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
            self.telem = t
            self.mode_watch.report(t.flight_mode, t.mode_report_s)
            now = self.now()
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
        S = MissionState
        while True:
            t = self.telem
            if t is not None and self.mission.state not in (S.DONE, S.IDLE):
                frame = msg.encode(self._flocam(t), self.keyring)
                try:
                    await self.radio.send(frame)
                except RadioError as exc:
                    self.count("send_error")
                    self.log.warning("radio_send_failed", error=str(exc))
            await asyncio.sleep(self.params.comm_period_s)

    def _next_id(self, kind: str) -> int:
        if self._msg_id[kind] == 0:
            # Start from the wall clock so a restarted agent's ids keep increasing.
            self._msg_id[kind] = int(self.wall() * 10) & 0xFFFFFFFF
        self._msg_id[kind] = (self._msg_id[kind] + 1) & 0xFFFFFFFF
        return self._msg_id[kind]

    def _flocam(self, t: Telemetry) -> msg.Flocam:
        goal = self.mission.current_goal
        if self._goal_geodetic is None or self._goal_geodetic[0] != goal:
            geo = self.cfg.origin.to_geodetic(goal[0], goal[1], -self.params.altitude_m)
            self._goal_geodetic = (goal, geo)
        glat, glon, _ = self._goal_geodetic[1]
        self._last_ts = msg.next_timestamp(self._last_ts, self.wall())
        velocity, accel, hacc = t.velocity_ned, t.accel_ned, t.gps_hacc_m
        age = self.now() - t.time_s
        if age > self.cfg.safety.telemetry_stale_s or not t.link_ok:
            # Last known position only: do not let others dead-reckon an old velocity,
            # and widen the reported accuracy by how far it may have gone since.
            velocity, accel = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0)
            # Growing while it may drift, up to twice the accuracy: a holding autopilot
            # flies on its GPS estimate, whose error wanders within about 2σ.
            drift = min(ALARM_DRIFT_MPS * max(0.0, age), 2.0 * t.gps_hacc_m)
            hacc = t.gps_hacc_m + self._drift_bound_m + drift
        return msg.Flocam(
            sender_id=self.cfg.uav_id,
            message_id=self._next_id("flocam"),
            timestamp_s=self._last_ts,
            lat_deg=t.latitude_deg,
            lon_deg=t.longitude_deg,
            alt_amsl_m=t.altitude_amsl_m,
            velocity_ned=velocity,
            accel_ned=accel,
            goal_lat_deg=glat,
            goal_lon_deg=glon,
            flock=self.cfg.flock,
            gps_hacc_m=hacc,
            mission_state=int(self.mission.state),
            alarm_cause=(
                int(alarm_cause(self.mission.alarm_reason))
                if self.mission.state is MissionState.ALARM
                else 0
            ),
        )

    async def _receive(self) -> None:
        async for frame in self.radio.frames():
            self._on_frame(frame)

    def _on_frame(self, frame: bytes) -> None:
        now = self.now()
        try:
            m = self.verifier.accept(frame, self.wall())
        except Exception as exc:  # the verifier must not raise; never let it kill the loop
            self.count("verifier_error")
            self.log.error("error", task="receive", error=repr(exc))
            return
        if isinstance(m, msg.Rejected):
            self.rejections.note(m)
            if m.reason in ("stale", "future") and m.sender_id not in (
                None,
                BASE_STATION_ID,
                self.cfg.uav_id,
            ):
                self.peer_clock_rejected += 1  # an authenticated UAV we cannot use
            return
        if isinstance(m, msg.Flocam):
            if m.sender_id == self.cfg.uav_id:
                self.count("own_id")
                return
            st = neighbour_state_from_flocam(m, self.cfg.origin, now, self.wall())
            if self.table.update(st, now):
                self.count("flocam")
        elif isinstance(m, msg.Service):
            self.relay.offer(frame, m)  # accepted, so authentic and new: pass it on once
            if m.target_id not in (0, self.cfg.uav_id):
                return
            self.count("service")
            ev = {
                msg.Command.START: MissionEvent.START,
                msg.Command.STOP: MissionEvent.STOP,
                msg.Command.LAND: MissionEvent.LAND,
            }[m.command]
            self.log.info("command", command=m.command.name, sender=m.sender_id)
            self.event(ev, f"{m.command.name} from {m.sender_id}")

    async def _expiry(self) -> None:
        while True:
            await asyncio.sleep(self.params.comm_period_s / 2)
            gone = self.table.expire(
                self.now(),
                self.params.ttl_s,
                hold_s=SILENT_HOLD_PERIODS * self.params.comm_period_s,
            )
            if gone:
                self.log.info("neighbours_expired", ids=gone)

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
        t = self._require_telem()
        now = self.now()
        # Plan from where the UAV will be when this decision reaches the autopilot: the
        # telemetry's age plus the wait for the next setpoint (core/lead.py).
        lead = planning_lead_s(t.time_s, now, self._next_setpoint_s, 1.0 / self.cfg.setpoint_hz)
        own = predicted_own(
            self.cfg.uav_id,
            (t.position_ned[0], t.position_ned[1]),
            (t.velocity_ned[0], t.velocity_ned[1]),
            self.cfg.flock,
            lead,
        )
        own = replace(own, gps_hacc_m=t.gps_hacc_m, down_m=t.position_ned[2])
        estimates = self.table.estimates(
            own,
            now,
            self.params.comm_period_s,
            nominal_hacc_m=self.params.gps_hacc_m if WIDEN_BY_ACCURACY else None,
            silent_growth_mps=SILENT_GROWTH_SHARE * self.params.max_speed_mps,
        )
        goal = self.mission.current_goal
        d = plan(own, goal, estimates, self.params, now)
        block = self.goal_watch.update(
            now, goal, self.cfg.flock, estimates, d.arrived, d.goal_distance_m
        )
        if block is not None:
            self._on_goal_block(block, own.position_ne)
            if self.mission.state is not MissionState.FLYING:
                return
        if self._hold_ne is not None:
            # Goal blocked: hover here, as the UAV on the goal does (others avoid both).
            d = replace(d, waypoint_ne=self._hold_ne, arrived=False)
        self.decision = d
        if self.cfg.logging.log_decisions and self.log.sink is not None:
            self.log.debug("decision", **d.to_log_dict())
        if d.arrived:
            # The next tick plans towards the next goal, if there is one.
            self.event(MissionEvent.GOAL_REACHED, f"goal {self.mission.goal_index + 1}")
            return
        self.setpoint_ned = (d.waypoint_ne[0], d.waypoint_ne[1], -self.params.altitude_m)
        self.setpoint_speed_mps = d.speed_mps

    def _on_goal_block(self, block: GoalBlock, position_ne: tuple[float, float]) -> None:
        action = self.cfg.safety.goal_blocked_action
        if block.kind == "cleared":
            self._hold_ne = None
            self.log.info("goal_unblocked", blocker=block.blocker_id)
            return
        self.count("goal_blocked")
        if self.goal_blocked_s is None:
            self.goal_blocked_s = self.now()
        self.log.warning(
            "goal_blocked",
            blocker=block.blocker_id,
            blocker_distance_m=round(block.blocker_distance_m or 0.0, 2),
            occupied_s=round(block.occupied_s, 2),
            goal=list(self.mission.current_goal),
            action=action,
        )
        if action == "land":
            self.event(MissionEvent.LAND, f"goal blocked by uav {block.blocker_id}")
        else:
            self._hold_ne = position_ne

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
            if self.setpoint_ned is not None:
                await self.vehicle.set_position_setpoint(self.setpoint_ned, self.setpoint_speed_mps)
            self._next_setpoint_s = self.now() + period
            await asyncio.sleep(period)

    async def _next_tick(self, start: float, period: float) -> None:
        """Sleep until the next instant ``start + k·period`` (k whole), so that a periodic
        loop that slept through idle ticks resumes on the grid it had been ticking on."""
        now = self.now()
        await asyncio.sleep(start + math.ceil((now - start) / period) * period - now)

    def _clock_suspect(self, window: list[tuple[float, int, int]]) -> str | None:
        """Authenticated frames from other UAVs keep failing the freshness window and
        none pass: a wall clock is wrong (this UAV's or theirs), and they cannot hear
        each other. Old or early base-station commands alone do not count."""
        now = self.now()
        window.append((now, self.peer_clock_rejected, self.counters.get("flocam", 0)))
        while window and now - window[0][0] > CLOCK_CHECK_WINDOW_S:
            window.pop(0)
        rejected = window[-1][1] - window[0][1]
        accepted = window[-1][2] - window[0][2]
        if rejected >= CLOCK_CHECK_MIN_REJECTED and accepted == 0:
            return (
                f"clock: {rejected} authenticated UAV frames rejected as stale/future and none "
                f"accepted in {CLOCK_CHECK_WINDOW_S:.0f} s (this UAV's or the senders' wall clock "
                "is wrong: they cannot hear each other)"
            )
        return None

    async def _supervisor(self) -> None:
        S, lim = MissionState, self.cfg.safety
        clock_window: list[tuple[float, int, int]] = []
        next_clock_check = -math.inf
        gap_s = 0.0  # the longest silence of the flight controller in the current gap
        while True:
            await asyncio.sleep(SUPERVISOR_PERIOD_S)
            refused = self.rejections.summary(self.now())
            if refused is not None:
                self.log.info("frames_rejected", **refused)
            state = self.mission.state
            if state in (S.ALARM, S.DONE, S.IDLE):
                continue
            if not self.radio.healthy:
                self.alarm("radio unhealthy")
                continue
            now = self.now()
            if now >= next_clock_check:
                # A wrong clock is a standing condition judged over seconds: once a
                # second is soon enough, and the window stays a few samples long.
                next_clock_check = now + CLOCK_CHECK_PERIOD_S
                clock = self._clock_suspect(clock_window)
                if clock is not None:
                    self.alarm(clock)
                    continue
            t = self.telem
            if t is None:
                continue
            silent = t.link_silent_s + (now - t.time_s)
            if silent > LINK_GAP_LOG_S:
                gap_s = max(gap_s, silent)
            elif gap_s:
                self.count("link_gaps")
                self.log.warning("vehicle_link_gap", gap_s=round(gap_s, 3), resumed=True)
                gap_s = 0.0
            if not t.link_ok:
                self.alarm("vehicle link lost")
            elif t.link_silent_s > lim.link_grace_s:
                self.alarm(
                    f"vehicle link lost (no position for {t.link_silent_s:.2f} s > "
                    f"link_grace_s {lim.link_grace_s:g} s)"
                )
            elif now - t.time_s > lim.telemetry_stale_s:
                self.alarm(f"telemetry stale ({now - t.time_s:.2f} s)")
            elif state in (S.FLYING, S.AT_START) and t.battery_pct < lim.battery_floor_pct:
                self.alarm(f"battery {t.battery_pct:.0f}% below floor {lim.battery_floor_pct:.0f}%")
            elif state is S.FLYING:
                r = math.hypot(t.position_ned[0], t.position_ned[1])
                alt = -t.position_ned[2]
                if r > lim.geofence_radius_m:
                    self.alarm(f"geofence: {r:.1f} m from origin > {lim.geofence_radius_m} m")
                elif not (lim.min_altitude_m <= alt <= lim.max_altitude_m):
                    self.alarm(f"geofence: altitude {alt:.1f} m outside band")
                elif self._offboard_on and (mode := self.mode_watch.check(now)) is not None:
                    self.alarm(mode)
