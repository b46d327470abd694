"""The mission state machine of SPEC §7 (fig. 3.3), pure: events in, transitions out.

More in docs/modules.md."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import IntEnum

from swarm_agent.core.neighbours import Vec2


class MissionState(IntEnum):
    """Mission states; the integer value travels in FLOCAM messages."""

    IDLE = 0
    PREPARING = 1
    AT_START = 2
    FLYING = 3
    AT_GOAL = 4
    LANDING = 5
    DONE = 6
    ALARM = 7


class AlarmCause(IntEnum):
    """Why a UAV is in ALARM, as a code small enough for FLOCAM's flags (4 bits)."""

    NONE = 0
    TASK = 1
    """A coroutine of the agent or its mission sequencer died."""
    LINK = 2
    """The flight-controller link was lost."""
    TELEMETRY = 3
    """Telemetry went stale."""
    BATTERY = 4
    GEOFENCE = 5
    PILOT = 6
    """The flight mode was changed outside the agent (a pilot or ground station)."""
    RADIO = 7
    CLOCK = 8
    """Authenticated frames keep failing the freshness window: a wall clock is wrong."""
    SHUTDOWN = 9
    OTHER = 15


#: Reason text prefixes (as the agent words them) → cause; first match wins.
_CAUSE_PREFIXES: tuple[tuple[str, AlarmCause], ...] = (
    ("task ", AlarmCause.TASK),
    ("mission sequencer", AlarmCause.TASK),
    ("vehicle link", AlarmCause.LINK),
    ("telemetry", AlarmCause.TELEMETRY),
    ("battery", AlarmCause.BATTERY),
    ("geofence", AlarmCause.GEOFENCE),
    ("flight mode", AlarmCause.PILOT),
    ("radio", AlarmCause.RADIO),
    ("clock", AlarmCause.CLOCK),
    ("shutdown", AlarmCause.SHUTDOWN),
)


def alarm_cause(reason: str | None) -> AlarmCause:
    """The cause code of an ALARM reason (``NONE`` for no reason, ``OTHER`` if unknown)."""
    if not reason:
        return AlarmCause.NONE
    text = reason.strip().lower()
    for prefix, cause in _CAUSE_PREFIXES:
        if text.startswith(prefix):
            return cause
    return AlarmCause.OTHER


class MissionEvent(IntEnum):
    """What can happen to a mission."""

    PREPARE = 0
    """The agent starts: open links, arm, take off."""
    READY = 1
    """Hovering at the mission altitude."""
    START = 2
    STOP = 3
    LAND = 4
    GOAL_REACHED = 5
    LANDED = 6
    FAULT = 7


#: States in which the UAV is (or may be) airborne under the agent's control.
AIRBORNE_STATES = frozenset(
    {MissionState.PREPARING, MissionState.AT_START, MissionState.FLYING, MissionState.AT_GOAL}
)
#: States after which nothing more happens.
FINAL_STATES = frozenset({MissionState.DONE})


@dataclass(frozen=True, slots=True)
class Transition:
    """A state change and why it happened."""

    time_s: float
    old: MissionState
    new: MissionState
    event: MissionEvent
    reason: str = ""


@dataclass
class Mission:
    """Mission progress of one UAV. ``handle`` returns the transition made, or None
    when the event does not apply in the current state (it is then ignored)."""

    goals: tuple[Vec2, ...]
    state: MissionState = MissionState.IDLE
    goal_index: int = 0
    alarm_reason: str | None = None
    landed: bool = False
    history: list[Transition] = field(default_factory=list)
    _clock_started_s: float | None = None
    _clock_accum_s: float = 0.0
    _mission_end_s: float | None = None

    def __post_init__(self) -> None:
        if not self.goals:
            raise ValueError("a mission needs at least one goal")

    @property
    def current_goal(self) -> Vec2:
        return self.goals[min(self.goal_index, len(self.goals) - 1)]

    @property
    def finished(self) -> bool:
        """True once every goal has been reached."""
        return self.goal_index >= len(self.goals)

    def mission_time_s(self, now: float) -> float:
        """Time spent FLYING so far (excludes take-off, hover and landing)."""
        running = now - self._clock_started_s if self._clock_started_s is not None else 0.0
        return self._clock_accum_s + running

    def restart_clock(self, now: float) -> None:
        """Start the running clock segment afresh at ``now``: the agent calls this once
        offboard control is accepted, so the setpoint warm-up (hovering) is excluded."""
        if self._clock_started_s is not None:
            self._clock_started_s = now

    @property
    def mission_end_s(self) -> float | None:
        """When the last goal was reached (caller's clock), if it was."""
        return self._mission_end_s

    def handle(self, event: MissionEvent, now: float, reason: str = "") -> Transition | None:
        s = self.state
        E, S = MissionEvent, MissionState
        if event is E.FAULT:
            if s in (S.ALARM, S.DONE):
                return None
            return self._go(S.ALARM, event, now, reason or "fault")
        if s is S.ALARM:
            if event is E.LANDED:
                self.landed = True
            return None  # ALARM is final: nothing else is acted on
        new: MissionState | None = None
        if event is E.PREPARE and s is S.IDLE:
            new = S.PREPARING
        elif event is E.READY and s is S.PREPARING:
            new = S.AT_START
        elif event is E.START and s is S.AT_START:
            new = S.FLYING
        elif event is E.STOP and s is S.FLYING:
            new = S.AT_START
        elif event is E.LAND and s in (S.PREPARING, S.AT_START, S.FLYING, S.AT_GOAL):
            new = S.LANDING
        elif event is E.GOAL_REACHED and s is S.FLYING:
            self.goal_index += 1
            if self.finished:
                self._stop_clock(now)
                self._mission_end_s = now
                new = S.AT_GOAL
            else:
                # Next goal: stay FLYING (record the waypoint passage).
                return self._go(S.FLYING, event, now, reason or f"goal {self.goal_index} reached")
        elif event is E.LANDED and s in (S.LANDING, S.AT_GOAL):
            self.landed = True
            new = S.DONE
        if new is None:
            return None
        return self._go(new, event, now, reason)

    def _stop_clock(self, now: float) -> None:
        if self._clock_started_s is not None:
            self._clock_accum_s += now - self._clock_started_s
            self._clock_started_s = None

    def _go(self, new: MissionState, event: MissionEvent, now: float, reason: str) -> Transition:
        old = self.state
        if old is MissionState.FLYING and new is not MissionState.FLYING:
            self._stop_clock(now)
        if new is MissionState.FLYING and self._clock_started_s is None:
            self._clock_started_s = now
        if new is MissionState.ALARM:
            self.alarm_reason = reason
        self.state = new
        t = Transition(now, old, new, event, reason)
        self.history.append(t)
        return t
