"""Whether the autopilot stays in the mode the agent asked for. Pure (mode reports and
``now`` in, an ALARM reason out); imports the standard library only.

More in docs/modules.md."""

from __future__ import annotations

import math
from collections import deque

#: Grace, in heartbeat periods, for the acknowledged mode to show.
GRACE_PERIODS = 3.0
#: The least grace, s.
GRACE_FLOOR_S = 1.0
#: The most grace, s (a heartbeat this rare means a link problem, watched elsewhere).
GRACE_CEILING_S = 10.0
#: The period assumed until two mode reports have been timed (MAVLink's nominal 1 Hz), s.
DEFAULT_PERIOD_S = 1.0
#: How many recent report intervals the period is taken over.
PERIOD_WINDOW = 8


class ModeWatch:
    """Feed every telemetry snapshot to ``report``; ``start`` once the autopilot
    acknowledged the mode; ``check`` says why to ALARM, or None."""

    def __init__(
        self,
        expected: str = "OFFBOARD",
        *,
        periods: float = GRACE_PERIODS,
        floor_s: float = GRACE_FLOOR_S,
        ceiling_s: float = GRACE_CEILING_S,
    ) -> None:
        if not (math.isfinite(periods) and periods > 0):
            raise ValueError(f"periods must be finite and > 0, got {periods}")
        if not (math.isfinite(floor_s) and 0 <= floor_s <= ceiling_s):
            raise ValueError(f"need 0 <= floor_s <= ceiling_s, got {floor_s}, {ceiling_s}")
        self.expected = expected
        self.periods = periods
        self.floor_s = floor_s
        self.ceiling_s = ceiling_s
        self.mode: str | None = None
        """The mode last reported."""
        self.seen = False
        """The expected mode has shown since ``start``."""
        self._intervals: deque[float] = deque(maxlen=PERIOD_WINDOW)
        self._last_report_s: float | None = None
        self.started_s: float | None = None
        """When the autopilot acknowledged the mode (None: nothing watched)."""

    @property
    def period_s(self) -> float:
        """The heartbeat period as measured: the longest recent interval between reports."""
        return max(self._intervals) if self._intervals else DEFAULT_PERIOD_S

    @property
    def grace_s(self) -> float:
        """How long after ``start`` the expected mode may take to show."""
        return min(self.ceiling_s, max(self.floor_s, self.periods * self.period_s))

    @property
    def active(self) -> bool:
        return self.started_s is not None

    def report(self, mode: str, report_s: float | None) -> None:
        """The mode in a telemetry snapshot; ``report_s``: when the autopilot's last mode
        report (heartbeat) arrived, None where the vehicle cannot tell."""
        self.mode = mode
        if self.started_s is not None and mode == self.expected:
            self.seen = True
        if report_s is None or not math.isfinite(report_s):
            return
        last = self._last_report_s
        if last is not None and report_s > last:
            self._intervals.append(report_s - last)
        if last is None or report_s > last:
            self._last_report_s = report_s

    def start(self, now: float) -> None:
        """The autopilot acknowledged the switch to the expected mode at ``now``."""
        self.started_s = now
        self.seen = self.mode == self.expected

    def stop(self) -> None:
        """The agent itself leaves the mode (hold, land): nothing to watch."""
        self.started_s = None
        self.seen = False

    def check(self, now: float) -> str | None:
        """An ALARM reason, or None while all is well (or nothing is watched)."""
        if self.started_s is None or self.mode is None:
            return None
        if self.seen:
            if self.mode != self.expected:
                return f"flight mode changed to {self.mode} (pilot took over?)"
            return None
        waited = now - self.started_s
        if waited > self.grace_s:
            return (
                f"flight mode {self.mode}, not {self.expected}, {waited:.2f} s after the "
                f"autopilot accepted {self.expected} (grace {self.grace_s:.2f} s = "
                f"{self.periods:g} × heartbeat period {self.period_s:.2f} s)"
            )
        return None
