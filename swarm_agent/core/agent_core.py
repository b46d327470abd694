"""One UAV's agent without I/O: frames, telemetry and commands in, setpoints, FLOCAMs,
ALARM reasons and log notes out; ``runtime/agent.py`` is its asyncio adapter."""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from enum import Enum
from functools import partial
from typing import Any, Generic, Literal, Protocol, TypeVar

from swarm_agent.core import messages as msg
from swarm_agent.core.agent_rules import (
    ClockCheck,
    LimitsView,
    TelemetryView,
    alarm_action,
    command_event,
    reported_kinematics,
    vehicle_check,
)
from swarm_agent.core.distances import braking_distance_m
from swarm_agent.core.dynamic_flock import DynamicFlock, dynamic_flock_id
from swarm_agent.core.feedforward import feedforward_ne
from swarm_agent.core.geo import Origin
from swarm_agent.core.goal_block import GoalBlock, GoalBlockWatch
from swarm_agent.core.landing import AreaMemory, PadAssignment, area_radius_m, assign
from swarm_agent.core.lead import planning_lead_s, predicted_own
from swarm_agent.core.mission import (
    Mission,
    MissionEvent,
    MissionState,
    Transition,
    alarm_cause,
)
from swarm_agent.core.mode_watch import ModeWatch
from swarm_agent.core.neighbour_table import NeighbourTable, neighbour_state_from_flocam
from swarm_agent.core.neighbours import NeighbourEstimate, OwnState, Vec2, Vec3
from swarm_agent.core.params import BehaviourParams
from swarm_agent.core.planner import Decision
from swarm_agent.core.planners import plan as plan_decision

#: How often the supervisor looks at the clock check, s (the other checks: every tick).
CLOCK_CHECK_PERIOD_S = 1.0
#: A flight-controller silence longer than this, ridden out within the grace, is logged
#: as a link gap when the link comes back, s (telemetry normally arrives at 10 Hz).
LINK_GAP_LOG_S = 0.3
#: A neighbour that falls silent while in the air is kept (dead-reckoned, widened) this
#: many comm periods after its last message, instead of the ttl (SPEC: 3 periods).
SILENT_HOLD_PERIODS = 10.0
#: How fast a silent neighbour's uncertainty grows, as a share of this UAV's max speed
#: per second of silence beyond one comm period (``NeighbourTable.estimates``).
SILENT_GROWTH_SHARE = 0.5
#: A pad that moved less than this (a centre re-decoded from a FLOCAM's goal) is not
#: noted again, m.
PAD_NOTE_M = 0.5
#: Whether a neighbour reporting a worse GPS accuracy than this UAV's nominal one (a UAV
#: in ALARM reports how far it may have drifted) is widened by the difference.
WIDEN_BY_ACCURACY = True


class TelemetrySnapshot(TelemetryView, Protocol):
    """The telemetry (``vehicles.base.Telemetry``) the core reads."""

    @property
    def latitude_deg(self) -> float: ...

    @property
    def longitude_deg(self) -> float: ...

    @property
    def altitude_amsl_m(self) -> float: ...

    @property
    def in_air(self) -> bool: ...

    @property
    def flight_mode(self) -> str: ...

    @property
    def mode_report_s(self) -> float | None: ...


class SafetyView(LimitsView, Protocol):
    """The safety limits (``runtime.config.SafetyLimits``) the core reads."""

    @property
    def goal_blocked_s(self) -> float: ...

    @property
    def goal_blocked_action(self) -> Literal["hold", "land"]: ...


class AgentSettings(Protocol):
    """One UAV's configuration (``runtime.config.AgentConfig``) as the core reads it."""

    @property
    def uav_id(self) -> int: ...

    @property
    def origin(self) -> Origin: ...

    @property
    def goals_ne(self) -> tuple[Vec2, ...]: ...

    @property
    def params(self) -> BehaviourParams: ...

    @property
    def flock(self) -> int: ...

    @property
    def land_at_end(self) -> bool: ...

    @property
    def safety(self) -> SafetyView: ...

    @property
    def setpoint_hz(self) -> float: ...


T = TypeVar("T", bound=TelemetrySnapshot)


@dataclass(frozen=True, slots=True)
class Setpoint:
    """What the setpoint stream sends: a position, the speed to fly there at, and the
    velocity feed-forward (``core.feedforward``)."""

    position_ned: Vec3
    speed_mps: float
    ff_ne: tuple[float, float] = (0.0, 0.0)


@dataclass(frozen=True, slots=True)
class Note:
    """A log record for the adapter to write: level, event, the mission state when it
    was made, its fields; ``sync``: write it to disk at once (an ALARM)."""

    level: Literal["debug", "info", "warning", "error"]
    event: str
    state: str
    fields: dict[str, Any] = field(default_factory=dict)
    sync: bool = False


class Ending(Enum):
    """What the adapter does with the vehicle once the mission sequence is over."""

    ALARM_HOLD = "alarm_hold"
    """ALARM, airborne, link lost and ``lost_link_action = "hold"``: hold, disarm, beacon."""
    ALARM_LAND = "alarm_land"
    """ALARM, airborne: land (then LANDED), disarm, beacon."""
    ALARM_GROUND = "alarm_ground"
    """ALARM on the ground: disarm, beacon."""
    HOLD = "hold"
    """All goals reached and ``land_at_end`` off: hold there."""
    LAND = "land"
    """Land (LAND event first unless at the goal), disarm, LANDED, farewell."""
    GROUND = "ground"
    """As LAND but not airborne: no landing command."""
    NOTHING = "nothing"


class AgentCore(Generic[T]):
    """The state and decisions of one UAV's agent. Every entry point takes the time
    (``now``: the agent's monotonic clock; ``wall``: Unix time, for the wire); log
    records and state changes are read out with ``notes_to_log`` and ``state_changed``."""

    def __init__(self, config: AgentSettings, keyring: msg.Keyring) -> None:
        self.cfg = config
        self.params = p = config.params
        self.mission = Mission(goals=config.goals_ne)
        self.table = NeighbourTable()
        self.verifier = msg.FrameVerifier(keyring)
        self.mode_watch = ModeWatch("OFFBOARD")
        self.goal_watch = GoalBlockWatch(
            config.safety.goal_blocked_s,
            p.safety_distance_m,
            watch_within_m=p.safety_distance_m + p.reaction_distance_m,
        )
        self.telem: T | None = None
        self.decision: Decision | None = None
        self.setpoint: Setpoint | None = None
        self.counters: dict[str, int] = {}
        self.peer_clock_rejected = 0
        """Authenticated frames of other UAVs refused as stale/future (the clock check)."""
        self.goal_blocked_s: float | None = None
        """When the goal was first found blocked (another UAV hovering on it)."""
        self.log_decisions = False
        """Whether each planner decision becomes a debug note."""
        self.offboard_on = False
        # How far the UAV can be from its last report once we lost it: the autopilot flies
        # on for up to a second (offboard-loss timeout), then brakes.
        self.drift_bound_m = p.max_speed_mps * 1.0 + braking_distance_m(
            p.max_speed_mps, p.max_accel_mps2, p.jerk_mps3
        )
        self._next_setpoint_s: float | None = None
        self._hold_ne: Vec2 | None = None
        self._goal_geodetic: tuple[Vec2, tuple[float, float, float]] | None = None
        self._last_ts: float | None = None
        self._msg_id = 0
        self._clock_check = ClockCheck()
        self._next_clock_check = -math.inf
        self._gap_s = 0.0  # the longest silence of the flight controller in the current gap
        self._notes: list[Note] = []
        self._changed = False
        self._area = AreaMemory()  # landing = "pads": who lands in this UAV's area
        self._pad: PadAssignment | None = None
        self._left_flock = False
        self._dyn: DynamicFlock | None = None
        if p.flocking == "dynamic" and self.cfg.flock == 0:
            dynamic_flock_id(self.cfg.uav_id)  # ValueError for an id no dynamic flock can carry
            self._dyn = DynamicFlock(self.cfg.uav_id)
        self._flock_now = self.cfg.flock
        """The flock number broadcast now (the profile's, or a dynamic flock's)."""
        self.flock_spans: list[tuple[int, float, float | None]] = []
        """(dynamic flock, joined, left or None): this UAV's memberships."""
        self._mates: dict[int, float] = {}  # flown with under the flock rules, since
        self.mate_intervals: list[tuple[int, float, float]] = []
        """(other UAV, from, to): when this UAV flew with it under the flock rules (a
        dynamic flock's member, or a former one it does not avoid while they separate)."""

    # ------------------------------------------------------------ read-outs
    def notes_to_log(self) -> list[Note]:
        """The log records made since the last call, oldest first."""
        notes, self._notes = self._notes, []
        return notes

    def state_changed(self) -> bool:
        """Whether the mission changed state since the last call."""
        changed, self._changed = self._changed, False
        return changed

    def count(self, key: str, n: int = 1) -> None:
        self.counters[key] = self.counters.get(key, 0) + n

    def note(
        self,
        level: Literal["debug", "info", "warning", "error"],
        event: str,
        *,
        sync: bool = False,
        **fields: Any,
    ) -> None:
        self._notes.append(Note(level, event, self.mission.state.name, fields, sync))

    # --------------------------------------------------------------- mission
    def handle(self, ev: MissionEvent, now: float, reason: str = "") -> Transition | None:
        """Feed an event to the mission state machine; a transition is noted."""
        tr = self.mission.handle(ev, now, reason)
        if tr is None:
            return None
        fields: dict[str, Any] = {
            "old": tr.old.name,
            "new": tr.new.name,
            "cause": tr.event.name,
            "reason": tr.reason,
            "mission_time_s": round(self.mission.mission_time_s(now), 3),
            "goal_index": self.mission.goal_index,
        }
        if tr.new is MissionState.ALARM:
            self.note("error", "alarm", sync=True, **fields)
        else:
            self.note("info", "state", **fields)
        self._changed = True
        return tr

    def alarm(self, reason: str, now: float) -> Transition | None:
        return self.handle(MissionEvent.FAULT, now, reason)

    # ---------------------------------------------------------------- inputs
    def on_telemetry(self, t: T, now: float) -> None:
        """A telemetry snapshot from the flight controller."""
        self.telem = t
        self.mode_watch.report(t.flight_mode, t.mode_report_s)

    def on_frame(
        self, frame: bytes, now: float, wall: float
    ) -> msg.Flocam | msg.Service | msg.Rejected | None:
        """A frame from the radio; what the verifier made of it (None: it failed)."""
        try:
            m = self.verifier.accept(frame, wall)
        except Exception as exc:  # the verifier must not raise; never let it kill the loop
            self.count("verifier_error")
            self.note("error", "error", task="receive", error=repr(exc))
            return None
        if isinstance(m, msg.Rejected):
            if m.reason in ("stale", "future") and m.sender_id not in (
                None,
                msg.BASE_STATION_ID,
                self.cfg.uav_id,
            ):
                self.peer_clock_rejected += 1  # an authenticated UAV we cannot use
        elif isinstance(m, msg.Flocam):
            if m.sender_id == self.cfg.uav_id:
                self.count("own_id")
                return m
            st = neighbour_state_from_flocam(m, self.cfg.origin, now, wall)
            if self.table.update(st, now):
                self.count("flocam")
        return m

    def on_command(self, service: msg.Service, now: float) -> MissionEvent | None:
        """An accepted SERVICE frame: the mission event it raised, if it is for us."""
        ev = command_event(service, self.cfg.uav_id)
        if ev is None:
            return None
        self.count("service")
        self.note("info", "command", command=service.command.name, sender=service.sender_id)
        self.handle(ev, now, f"{service.command.name} from {service.sender_id}")
        return ev

    def expire(self, now: float) -> list[int]:
        """Drop the neighbours silent too long; their ids."""
        gone = self.table.expire(
            now, self.params.ttl_s, hold_s=SILENT_HOLD_PERIODS * self.params.comm_period_s
        )
        if gone:
            self.note("info", "neighbours_expired", ids=gone)
        return gone

    # -------------------------------------------------------------- outputs
    @property
    def broadcasting(self) -> bool:
        """Whether FLOCAMs go out (telemetry known, mission neither idle nor done)."""
        return self.telem is not None and self.mission.state not in (
            MissionState.DONE,
            MissionState.IDLE,
        )

    def flocam(self, now: float, wall: float) -> msg.Flocam | None:
        """The FLOCAM to broadcast now (None before the first telemetry)."""
        t = self.telem
        if t is None:
            return None
        goal = self.mission.current_goal
        if self._goal_geodetic is None or self._goal_geodetic[0] != goal:
            geo = self.cfg.origin.to_geodetic(goal[0], goal[1], -self.params.altitude_m)
            self._goal_geodetic = (goal, geo)
        glat, glon, _ = self._goal_geodetic[1]
        self._last_ts = msg.next_timestamp(self._last_ts, wall)
        k = reported_kinematics(t, now, self.cfg.safety.telemetry_stale_s, self.drift_bound_m)
        return msg.Flocam(
            sender_id=self.cfg.uav_id,
            message_id=self._next_id(wall),
            timestamp_s=self._last_ts,
            lat_deg=t.latitude_deg,
            lon_deg=t.longitude_deg,
            alt_amsl_m=t.altitude_amsl_m,
            velocity_ned=k.velocity_ned,
            accel_ned=k.accel_ned,
            goal_lat_deg=glat,
            goal_lon_deg=glon,
            flock=(
                self._flock_now if self.mission.state is MissionState.FLYING else self.cfg.flock
            ),
            gps_hacc_m=k.gps_hacc_m,
            mission_state=int(self.mission.state),
            alarm_cause=(
                int(alarm_cause(self.mission.alarm_reason))
                if self.mission.state is MissionState.ALARM
                else 0
            ),
        )

    def farewell(self, now: float, wall: float) -> msg.Flocam | None:
        """The last FLOCAM, saying DONE, so that neighbours drop this UAV at once instead
        of holding a silent, possibly airborne neighbour (None unless DONE)."""
        if self.mission.state is not MissionState.DONE:
            return None
        return self.flocam(now, wall)

    def _next_id(self, wall: float) -> int:
        if self._msg_id == 0:
            # Start from the wall clock so a restarted agent's ids keep increasing.
            self._msg_id = int(wall * 10) & 0xFFFFFFFF
        self._msg_id = (self._msg_id + 1) & 0xFFFFFFFF
        return self._msg_id

    # --------------------------------------------------------------- offboard
    def hover_here(self) -> Setpoint:
        """The setpoint before offboard starts: hover where the telemetry says."""
        t = self.telem
        if t is None:
            raise ValueError("no telemetry yet")
        self.setpoint = Setpoint(
            (t.position_ned[0], t.position_ned[1], -self.params.altitude_m),
            self.params.max_speed_mps,
        )
        return self.setpoint

    def offboard_started(self, now: float) -> None:
        """The autopilot accepted offboard at ``now``: the mission clock restarts and the
        mode watch begins (the mode shows with the next heartbeats)."""
        self.mission.restart_clock(now)
        self.offboard_on = True
        self.mode_watch.start(now)

    def offboard_stopped(self) -> None:
        """The agent leaves offboard (hold, land): nothing to watch."""
        self.offboard_on = False
        self.mode_watch.stop()

    def next_setpoint_at(self, t: float) -> None:
        """When the setpoint stream sends next (the planner's lead time ends there)."""
        self._next_setpoint_s = t

    # ---------------------------------------------------------------- planner
    def plan(self, now: float) -> Setpoint | None:
        """One planner tick while FLYING; the setpoint to stream from now on."""
        t = self.telem
        if t is None or self.mission.state is not MissionState.FLYING:
            if self.flock_spans and self.flock_spans[-1][2] is None:
                f, t0, _ = self.flock_spans[-1]
                self.flock_spans[-1] = (f, t0, now)
            if self._mates:  # not flying with anybody any more
                self.mate_intervals += [(o, t0, now) for o, t0 in self._mates.items()]
                self._mates.clear()
            return self.setpoint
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
        if self._dyn is not None:
            own, estimates = self._dynamic_flock(own, goal, estimates, now)
        if (
            self.params.landing == "pads"
            and self.cfg.land_at_end
            and self.mission.goal_index == len(self.mission.goals) - 1
        ):
            goal, own, estimates = self._landing_pad(own, goal, estimates)
        d = plan_decision(own, goal, estimates, self.params, now)
        block = self.goal_watch.update(
            now, goal, own.flock, estimates, d.arrived, d.goal_distance_m
        )
        if block is not None:
            self._on_goal_block(block, own.position_ne, now)
            if self.mission.state is not MissionState.FLYING:
                return self.setpoint
        if self._hold_ne is not None:
            # Goal blocked: hover here, as the UAV on the goal does (others avoid both).
            d = replace(d, waypoint_ne=self._hold_ne, arrived=False)
        self.decision = d
        if self.log_decisions:
            self.note("debug", "decision", **d.to_log_dict())
        if d.arrived:
            if self.setpoint is not None:  # hover at the last waypoint meanwhile
                self.setpoint = replace(self.setpoint, ff_ne=(0.0, 0.0))
            # The next tick plans towards the next goal, if there is one.
            self.handle(MissionEvent.GOAL_REACHED, now, f"goal {self.mission.goal_index + 1}")
            return self.setpoint
        p = self.params
        self.setpoint = Setpoint(
            (d.waypoint_ne[0], d.waypoint_ne[1], -p.altitude_m),
            d.speed_mps,
            feedforward_ne(
                (d.waypoint_ne[0] - own.position_ne[0], d.waypoint_ne[1] - own.position_ne[1]),
                d.speed_mps,
                p.max_accel_mps2,
                p.jerk_mps3,
                p.planner_period_s,
            ),
        )
        return self.setpoint

    def _dynamic_flock(
        self, own: OwnState, goal: Vec2, estimates: list[NeighbourEstimate], now: float
    ) -> tuple[OwnState, list[NeighbourEstimate]]:
        """``flocking = "dynamic"``: join, stay in or leave a flock (``core/dynamic_flock.py``);
        the own state and neighbours to plan with."""
        assert self._dyn is not None
        u = self._dyn.update(now, own.position_ne, own.velocity_ne, goal, estimates, self.params)
        for event, fields in u.notes:
            self.note("info", event, **fields)
        self._flock_now = u.announce
        span = self.flock_spans[-1] if self.flock_spans else None
        if span is not None and span[2] is None and span[0] != u.flock:
            self.flock_spans[-1] = (span[0], span[1], now)
            span = None
        if u.flock and (span is None or span[2] is not None):
            self.flock_spans.append((u.flock, now, None))
        for other in [o for o in self._mates if o not in u.mates]:
            self.mate_intervals.append((other, self._mates.pop(other), now))
        for other in u.mates:
            self._mates.setdefault(other, now)
        if u.excluded:
            estimates = [nb for nb in estimates if nb.id not in u.excluded]
        return replace(own, flock=u.flock), estimates

    @property
    def dynamic(self) -> bool:
        """Whether this UAV forms dynamic flocks (``flocking = "dynamic"``, flock 0)."""
        return self._dyn is not None

    def flock_time_s(self, now: float) -> float:
        """Time flown as a member of a dynamic flock (``flock_spans``; an open one to ``now``)."""
        return sum((now if t1 is None else t1) - t0 for _, t0, t1 in self.flock_spans)

    def mates_so_far(self, now: float) -> list[tuple[int, float, float]]:
        """``mate_intervals`` with the open ones closed at ``now``."""
        return self.mate_intervals + [(o, t0, now) for o, t0 in self._mates.items()]

    def _landing_pad(
        self, own: OwnState, goal: Vec2, estimates: list[NeighbourEstimate]
    ) -> tuple[Vec2, OwnState, list[NeighbourEstimate]]:
        """``landing = "pads"``, on the last leg: the goal, own state and neighbours to plan
        with (``core/landing.py``). A flock member flies with its flock to the shared goal
        until it is where the flock would have arrived (``max_flock_distance_m``), then on
        its own to its pad; neighbours of the area are planned against at their pads, so
        that the crowd guard's right of way acts only between UAVs that share a pad."""
        p = self.params
        self._area.update(((nb.id, nb.goal_ne) for nb in estimates), goal, area_radius_m(p))
        a = assign(self.cfg.uav_id, goal, self._area.goals, p)
        old = self._pad
        if (
            old is None
            or (old.members, old.shared_with) != (a.members, a.shared_with)
            or math.dist(old.pad, a.pad) > PAD_NOTE_M
        ):
            self._pad = a
            if len(a.members) == 1:
                why = "alone in the area: its own goal"
            elif a.shared_with is not None:
                why = f"more UAVs than pads: after uav {a.shared_with}, on its pad"
            else:
                why = f"rank {a.rank} of the ids announcing this area: pad {a.pad_index}"
            self.note(
                "info",
                "landing_pad",
                pad=[round(a.pad[0], 3), round(a.pad[1], 3)],
                pad_index=a.pad_index,
                rank=a.rank,
                centre=[round(a.centre[0], 3), round(a.centre[1], 3)],
                members=list(a.members),
                shared_with=a.shared_with,
                reason=why,
            )
        if own.flock != 0 and not self._left_flock:
            if math.dist(own.position_ne, a.centre) > p.max_flock_distance_m:
                return goal, own, estimates  # still flying with the flock to the shared goal
            # Where the flock would have arrived: on to the pad alone, for good (a pad
            # beyond that distance must not pull it back into the flock).
            self._left_flock = True
            self.note("info", "landing_leaves_flock", flock=own.flock, pad=list(a.pad))
        by_id = a.pads_by_id
        return (
            a.pad,
            replace(own, flock=0),
            [replace(nb, goal_ne=by_id[nb.id]) if nb.id in by_id else nb for nb in estimates],
        )

    def _on_goal_block(self, block: GoalBlock, position_ne: Vec2, now: float) -> None:
        action = self.cfg.safety.goal_blocked_action
        if block.kind == "cleared":
            self._hold_ne = None
            self.note("info", "goal_unblocked", blocker=block.blocker_id)
            return
        self.count("goal_blocked")
        if self.goal_blocked_s is None:
            self.goal_blocked_s = now
        self.note(
            "warning",
            "goal_blocked",
            blocker=block.blocker_id,
            blocker_distance_m=round(block.blocker_distance_m or 0.0, 2),
            occupied_s=round(block.occupied_s, 2),
            goal=list(self.mission.current_goal),
            action=action,
        )
        if action == "land":
            self.handle(MissionEvent.LAND, now, f"goal blocked by uav {block.blocker_id}")
        else:
            self._hold_ne = position_ne

    # ------------------------------------------------------------- supervisor
    def check(self, now: float, radio_healthy: bool = True) -> str | None:
        """One supervisor tick: why to go to ALARM now, or None (nothing is changed:
        the adapter raises the ALARM)."""
        S = MissionState
        state = self.mission.state
        if state in (S.ALARM, S.DONE, S.IDLE):
            return None
        if not radio_healthy:
            return "radio unhealthy"
        if now >= self._next_clock_check:
            # A wrong clock is a standing condition judged over seconds: once a
            # second is soon enough, and the window stays a few samples long.
            self._next_clock_check = now + CLOCK_CHECK_PERIOD_S
            clock = self._clock_check.check(
                now, self.peer_clock_rejected, self.counters.get("flocam", 0)
            )
            if clock is not None:
                return clock
        t = self.telem
        if t is None:
            return None
        silent = t.link_silent_s + (now - t.time_s)
        if silent > LINK_GAP_LOG_S:
            self._gap_s = max(self._gap_s, silent)
        elif self._gap_s:
            self.count("link_gaps")
            self.note("warning", "vehicle_link_gap", gap_s=round(self._gap_s, 3), resumed=True)
            self._gap_s = 0.0
        mode_check: Callable[[], str | None] | None = (
            partial(self.mode_watch.check, now) if self.offboard_on else None
        )
        return vehicle_check(state, t, now, self.cfg.safety, mode_check)

    # ----------------------------------------------------------------- ending
    def ending(self) -> Ending:
        """What to do with the vehicle when the mission sequence is over."""
        S = MissionState
        state = self.mission.state
        airborne = self.telem is not None and self.telem.in_air
        if state is S.ALARM:
            if not airborne:
                return Ending.ALARM_GROUND
            if alarm_action(self.mission.alarm_reason, self.cfg.safety) == "hold":
                return Ending.ALARM_HOLD
            return Ending.ALARM_LAND
        if state is S.AT_GOAL and not self.cfg.land_at_end:
            return Ending.HOLD
        if state in (S.AT_GOAL, S.LANDING, S.AT_START, S.FLYING, S.PREPARING):
            # Short of the goal the adapter raises LAND first: then it lands either way.
            return Ending.GROUND if state is S.AT_GOAL and not airborne else Ending.LAND
        return Ending.NOTHING

    def beacon_needed(self, now: float) -> bool:
        """After an ALARM: whether the UAV may still be airborne, so its last known state
        is still worth broadcasting (until fresh telemetry shows it on the ground)."""
        t = self.telem
        if t is None:
            return False
        fresh = now - t.time_s <= self.cfg.safety.telemetry_stale_s and t.link_ok
        return not (fresh and not t.in_air)
