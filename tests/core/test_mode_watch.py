"""The mode watch: the grace after offboard starts comes from the measured heartbeat
period; a mode change after the mode showed counts at once. Time is stepped by hand."""

from __future__ import annotations

import pytest

from swarm_agent.core.mode_watch import DEFAULT_PERIOD_S, ModeWatch


def heartbeats(w: ModeWatch, mode: str, times: list[float]) -> None:
    for t in times:
        w.report(mode, t)


def test_the_grace_is_three_measured_heartbeat_periods() -> None:
    w = ModeWatch()
    assert w.period_s == DEFAULT_PERIOD_S and w.grace_s == pytest.approx(3.0)
    heartbeats(w, "HOLD", [0.0, 1.0, 2.0, 3.0])
    assert w.period_s == pytest.approx(1.0) and w.grace_s == pytest.approx(3.0)
    # One late heartbeat (a loaded machine) widens the grace: the longest recent interval.
    heartbeats(w, "HOLD", [4.6, 5.6])
    assert w.period_s == pytest.approx(1.6) and w.grace_s == pytest.approx(4.8)
    # A fast autopilot: never under the floor.
    fast = ModeWatch(floor_s=1.0)
    heartbeats(fast, "HOLD", [0.0, 0.1, 0.2, 0.3])
    assert fast.grace_s == pytest.approx(1.0)
    # Nor over the ceiling.
    slow = ModeWatch(ceiling_s=10.0)
    heartbeats(slow, "HOLD", [0.0, 30.0])
    assert slow.grace_s == pytest.approx(10.0)


def test_repeated_snapshots_of_one_report_do_not_count_as_intervals() -> None:
    w = ModeWatch()
    for t in (0.0, 0.0, 0.0, 1.0, 1.0, 2.0, None, 2.0):
        w.report("HOLD", t)
    assert w.period_s == pytest.approx(1.0)


def test_offboard_showing_late_within_the_grace_is_no_alarm() -> None:
    """The race PX4 lost: OFFBOARD acknowledged at 10.0, the old mode still in the
    telemetry 1.03 s later, OFFBOARD in the next heartbeat."""
    w = ModeWatch()
    heartbeats(w, "HOLD", [7.0, 8.0, 9.0, 10.0])
    w.start(10.0)
    w.report("HOLD", 10.0)
    assert w.check(10.5) is None
    assert w.check(11.03) is None  # the old 1.0 s grace raised ALARM here
    w.report("HOLD", 11.0)
    assert w.check(11.9) is None
    w.report("OFFBOARD", 12.0)
    assert w.seen and w.check(12.1) is None


def test_offboard_never_showing_alarms_after_the_grace() -> None:
    w = ModeWatch()
    heartbeats(w, "HOLD", [0.0, 1.0, 2.0])
    w.start(2.0)
    w.report("HOLD", 3.0)
    w.report("HOLD", 4.0)
    assert w.check(4.99) is None
    reason = w.check(5.01)
    assert reason is not None and reason.startswith("flight mode HOLD, not OFFBOARD")
    assert "grace 3.00 s" in reason


def test_a_take_over_after_offboard_showed_alarms_at_once() -> None:
    w = ModeWatch()
    heartbeats(w, "HOLD", [0.0, 1.0, 2.0])
    w.start(2.0)
    w.report("OFFBOARD", 3.0)
    assert w.check(3.0) is None
    w.report("POSCTL", 4.0)
    reason = w.check(4.0)  # no grace any more
    assert reason == "flight mode changed to POSCTL (pilot took over?)"


def test_already_in_the_mode_at_start_counts_as_seen() -> None:
    w = ModeWatch()
    w.report("OFFBOARD", 0.0)
    w.start(0.5)
    assert w.seen
    w.report("HOLD", 1.0)
    assert w.check(1.0) is not None


def test_nothing_is_watched_before_start_or_after_stop() -> None:
    w = ModeWatch()
    w.report("HOLD", 0.0)
    assert w.check(100.0) is None
    w.start(0.0)
    w.report("OFFBOARD", 1.0)
    w.stop()
    w.report("HOLD", 2.0)  # the agent itself switched to HOLD (STOP)
    assert w.check(2.0) is None and not w.active
    # Started again: the old OFFBOARD does not count as seen.
    w.start(3.0)
    assert not w.seen and w.check(3.5) is None


def test_other_expected_mode_names() -> None:
    w = ModeWatch("GUIDED")
    w.start(0.0)
    w.report("GUIDED", 0.5)
    assert w.check(0.5) is None
    w.report("LOITER", 1.5)
    assert w.check(1.5) == "flight mode changed to LOITER (pilot took over?)"


@pytest.mark.parametrize(
    "kwargs", [{"periods": 0.0}, {"floor_s": -1.0}, {"floor_s": 5.0, "ceiling_s": 2.0}]
)
def test_bad_settings_are_refused(kwargs: dict[str, float]) -> None:
    with pytest.raises(ValueError):
        ModeWatch(**kwargs)
