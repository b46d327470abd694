"""Faults an agent must not fly on: a dead coroutine, a lost flight-controller link,
stale telemetry, a dead radio → ALARM within a second and a landing where it is;
a starved loop within its budget → the mission goes on (project issue 6)."""

from __future__ import annotations

from typing import Any

import pytest
from fault_scenarios import ca2, fly, solo

STALE_S = 1.0
"""SafetyLimits.telemetry_stale_s: telemetry is stale only after this long."""
POLL_S = 0.05
"""Resolution of the plan's landing records (MONITOR_PERIOD_S)."""


def _run(fault: str) -> tuple[dict[str, Any], float, dict[str, Any]]:
    m = fly(solo("[[fault]]\n" + fault + "\n"), 1)
    faults = m["faults"]
    (t_fault,) = faults["activated_s"]
    assert t_fault == pytest.approx(faults["mission_start_s"] + 5.0)
    return m, t_fault, faults["reactions"]["1"]


def _landed_where_it_was(m: dict[str, Any], r: dict[str, Any]) -> None:
    assert not m["all_reached"] and not m["uavs"][0]["reached_goal"]
    assert r["landed_s"] > r["landing_s"]
    assert r["airborne_at_end"] is False
    assert m["faults"]["airborne"]["safety_violations"] == 0


@pytest.mark.parametrize("task", ["setpoints", "telemetry"])
def test_a_coroutine_that_raises_alarms_and_lands_within_a_second(task: str) -> None:
    m, t, r = _run(f'kind = "task_raise"\nuav = 1\nat_s = 5.0\ntask = "{task}"')
    assert f"task {task} died" in r["alarm_reason"] and "InjectedFault" in r["alarm_reason"]
    assert t <= r["alarm_s"] <= t + 0.2
    assert r["land_command_s"] == r["alarm_s"]
    assert r["landing_s"] <= t + 1.0
    _landed_where_it_was(m, r)


def test_stale_telemetry_alarms_once_stale_and_lands() -> None:
    m, t, r = _run('kind = "stale_telemetry"\nuav = 1\nat_s = 5.0')
    assert r["alarm_reason"].startswith("telemetry stale")
    # Stale means older than STALE_S; the last snapshot may be 0.1 s older than the
    # fault, the supervisor looks every 0.1 s.
    assert t + STALE_S - 0.1 <= r["alarm_s"] <= t + STALE_S + 0.25
    assert r["landing_s"] <= r["alarm_s"] + POLL_S + 1e-9
    assert m["faults"]["counts"]["stale_dropped"] > 50
    _landed_where_it_was(m, r)


def test_a_lost_link_alarms_at_once_and_the_autopilot_failsafe_lands() -> None:
    m, t, r = _run('kind = "link_drop"\nuav = 1\nat_s = 5.0')
    assert "link to the flight controller lost" in r["alarm_reason"]
    assert t <= r["alarm_s"] <= t + 0.1
    # The agent cannot command a landing without the link: PX4's offboard-loss
    # failsafe (COM_OF_LOSS_T = 1 s, then Land) does, a second after the last setpoint.
    assert "land_command_s" not in r or r["land_command_s"] >= r["alarm_s"]
    assert r["landing_s"] <= t + 1.0 + POLL_S
    assert m["faults"]["counts"]["failsafe_landings"] == 1
    _landed_where_it_was(m, r)


def test_a_lost_link_with_a_hold_failsafe_leaves_the_uav_hovering_and_says_so() -> None:
    _, t, r = _run('kind = "link_drop"\nuav = 1\nat_s = 5.0\nfailsafe = "hold"')
    assert t <= r["alarm_s"] <= t + 0.1
    assert "landing_s" not in r
    assert r["airborne_at_end"] is True  # reported, not hidden


def test_a_dead_radio_alarms_and_lands() -> None:
    m, t, r = _run('kind = "radio_dead"\nuav = 1\nat_s = 5.0')
    assert r["alarm_reason"] == "radio unhealthy"
    assert t <= r["alarm_s"] <= t + 0.15
    assert r["landing_s"] <= t + 1.0
    _landed_where_it_was(m, r)


def test_a_starved_loop_within_budget_still_flies_safely() -> None:
    m = fly(ca2('[[fault]]\nkind = "starve"\nblock_s = 0.3\nevery_s = 1.0\n'), 1)
    assert m["all_reached"] and not m["alarms"]
    assert m["safety_violations"] == 0
    assert m["faults"]["starved_s"] > 10.0


def test_a_loop_starved_beyond_the_telemetry_limit_alarms() -> None:
    m = fly(solo('[[fault]]\nkind = "starve"\nblock_s = 1.2\nevery_s = 3.0\nat_s = 2.0\n'), 1)
    (reason,) = m["alarms"].values()
    assert reason.startswith("telemetry stale")
    r = m["faults"]["reactions"]["1"]
    assert r["alarm_s"] <= m["faults"]["activated_s"][0] + 1.2 + 0.2
    assert r["airborne_at_end"] is False
