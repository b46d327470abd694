"""Whole simulated missions under radio and clock faults: what is specified for each
(project issue 6) — safe at ≤ 10 % loss, degradation beyond reported, replays never
acted on, silent neighbours expired, clock skew inside / outside the window."""

from __future__ import annotations

import pytest
from fault_scenarios import ca2, fly

from swarm_agent.runtime.agent import SILENT_HOLD_PERIODS


def _fault(body: str) -> str:
    return "[[fault]]\n" + body + "\n"


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_ten_percent_uniform_loss_is_safe(seed: int) -> None:
    m = fly(ca2(_fault('kind = "loss"\np = 0.1'), packet_loss='"none"'), seed)
    assert m["all_reached"] and not m["timed_out"]
    assert m["safety_violations"] == 0
    assert m["faults"]["airborne"]["safety_violations"] == 0
    assert m["faults"]["counts"]["loss_dropped"] > 0


def test_fifty_percent_loss_completes_and_reports_the_loss() -> None:
    m = fly(ca2(_fault('kind = "loss"\np = 0.5'), packet_loss='"none"'), 1)
    assert not m["timed_out"]
    assert m["all_reached"]
    counts = m["faults"]["counts"]
    assert 0.4 < counts["loss_dropped"] / counts["frames_in"] < 0.6
    # The min distance is in the metrics whatever it is: degradation is reported.
    assert m["min_distance_m"] is not None


def test_duplicated_frames_are_counted_as_replays_and_never_acted_on() -> None:
    # The same wrapper and random draws, without the copies.
    plain = fly(ca2(_fault('kind = "duplicate"\np = 0.0')), 1)
    m = fly(ca2(_fault('kind = "duplicate"\np = 1.0')), 1)
    duplicated = m["faults"]["counts"]["duplicated"]
    assert duplicated > 50
    # Every copy is a replay; so is each command relay copy heard (the other UAV passing
    # on the START it already heard from the base station).
    relayed = m["radio"]["relayed"]
    assert duplicated <= m["radio"]["rejected"]["replay"] <= duplicated + relayed
    # Never acted on: the mission flies exactly as without the duplicates.
    assert m["min_distance_m"] == plain["min_distance_m"]
    assert [u["mission_time_s"] for u in m["uavs"]] == [u["mission_time_s"] for u in plain["uavs"]]


def test_latency_and_reordering_degrade_gracefully() -> None:
    m = fly(ca2(_fault('kind = "latency"\nmean_s = 2.0\njitter_s = 1.0')), 1)
    assert m["all_reached"] and m["safety_violations"] == 0
    assert m["faults"]["counts"]["delayed"] > 50
    # Jitter beyond the send period reorders; the older frame is dropped as a replay.
    assert m["radio"]["rejected"]["replay"] > 0


def test_a_silent_neighbour_is_held_until_its_expiry_not_dropped_at_the_ttl() -> None:
    """A neighbour whose last message said it was flying is kept (dead-reckoned, with a
    growing uncertainty) for SILENT_HOLD_PERIODS comm periods, not the 3-period ttl."""
    m = fly(ca2(_fault('kind = "silent"\nuav = 2\nat_s = 3.0')), 1)
    f = m["faults"]
    silent_from = f["activated_s"][0]
    assert silent_from == pytest.approx(f["mission_start_s"] + 3.0)
    expiry = next(e for e in f["expired"] if e["uav"] == 1 and e["neighbour"] == 2)
    hold, period = SILENT_HOLD_PERIODS * 1.0, 1.0
    assert expiry["last_heard_s"] < silent_from
    assert silent_from + 3.0 + period < expiry["t_s"] <= silent_from + hold + period
    assert f["counts"]["silenced"] > 10
    assert m["all_reached"] and m["safety_violations"] == 0


def test_clock_skew_inside_the_window_is_harmless() -> None:
    m = fly(ca2(_fault('kind = "clock_skew"\nuav = 2\noffset_s = 0.5')), 1)
    assert m["all_reached"] and m["safety_violations"] == 0
    assert not m["radio"]["rejected"].get("stale") and not m["radio"]["rejected"].get("future")


def test_clock_skew_beyond_the_window_rejects_frames_and_alarms() -> None:
    m = fly(ca2(_fault('kind = "clock_skew"\nuav = 2\noffset_s = 120.0'), limit_s=40.0), 1)
    rejected = m["radio"]["rejected"]
    # UAV 1 finds UAV 2's frames 120 s in the future; UAV 2 finds everything else
    # (UAV 1 and the base station's START) 120 s old.
    assert rejected["future"] >= 3 and rejected["stale"] >= 3
    # Neither can hear the other: both supervisors see only rejected frames and raise
    # ALARM before flying (without that check UAV 1 flew into UAV 2's hover point).
    assert not m["all_reached"]
    assert set(m["alarms"]) == {"1", "2"}
    assert all("clock" in reason for reason in m["alarms"].values())
    assert m["faults"]["airborne"]["safety_violations"] == 0


def test_gps_glitch_does_not_crash_and_is_reported() -> None:
    glitch = 'kind = "gps_glitch"\nuav = 1\nat_s = 6.0\njump_m = 5.0\nduration_s = 3.0'
    m = fly(ca2(_fault(glitch)), 1)
    assert not m["timed_out"] and m["all_reached"]
    assert m["faults"]["counts"]["glitched_snapshots"] >= 25  # 3 s of 10 Hz telemetry
    assert m["min_distance_m"] > 0


def test_a_faulty_run_is_reproducible() -> None:
    text = ca2(_fault('kind = "burst"\np_enter = 0.1\np_exit = 0.3'))
    a, b = fly(text, 4), fly(text, 4)
    assert a == b
