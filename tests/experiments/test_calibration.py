"""Calibration through the real agent: one UAV alone, in the simulator with every
coroutine, telemetry and setpoint rate as it flies, against the ideal mission times
``d/v + v/a`` (the README's calibration table comes from the same function:
``tools/calibration_table.py``)."""

from __future__ import annotations

import pytest

from swarm_agent.experiments.calibration import (
    LEGS,
    SPEEDS,
    fly_lone_leg,
    ideal_time_s,
    markdown_table,
)

CASES = [(name, n, e, v) for name, n, e in LEGS for v in SPEEDS]


@pytest.mark.parametrize(("leg", "north", "east", "speed"), CASES)
def test_a_lone_uav_flies_at_its_set_speed_and_arrives_within_3_percent(
    leg: str, north: float, east: float, speed: float
) -> None:
    r = fly_lone_leg(leg, north, east, speed)
    assert r.ideal_s == pytest.approx(ideal_time_s(r.distance_m, speed))
    assert abs(r.time_error) <= 0.03, (leg, speed, r.mission_time_s, r.ideal_s)
    # Cruise at the set speed (within 2 %), and never above it (the limit is the limit).
    assert abs(r.cruise_error) <= 0.02, (leg, speed, r.cruise_mps)
    assert r.cruise_mps <= speed * 1.005
    # The mission path: the straight leg, horizontally, without climb or landing, up to
    # the goal tolerance (1 m), where the mission clock stops (less up to two 10 Hz samples).
    assert r.distance_m - 1.1 - 0.2 * speed <= r.path_length_m <= r.distance_m - 0.9


def test_the_result_does_not_hang_on_the_seed() -> None:
    # Another seed shifts the phases of the agent's coroutines against each other.
    r = fly_lone_leg("40 m", 40.0, 0.0, 2.0, seed=7)
    assert abs(r.time_error) <= 0.03 and abs(r.cruise_error) <= 0.02


def test_the_table_has_one_row_per_leg() -> None:
    r = fly_lone_leg("20 m", 20.0, 0.0, 3.0)
    table = markdown_table([r, r]).splitlines()
    assert len(table) == 4 and table[2].startswith("| 20 m | 3 |")
