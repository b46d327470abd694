"""Tests for the braking, reaction, preset and flock distances (SPEC §4) and the flight step."""

from __future__ import annotations

import itertools
import math

import pytest

from swarm_agent.core.distances import (
    DistanceInputError,
    braking_distance_m,
    breakdown,
    flight_step_m,
    flock_distances_m,
    preset_reaction_distance_m,
    reaction_distance_m,
)
from swarm_agent.core.params import BehaviourParams

A = 2.29
J = 2.09


@pytest.mark.parametrize(("v0", "expected"), [(2.0, 1.855), (4.0, 5.570), (6.0, 11.033)])
def test_braking_distance_matches_spec(v0: float, expected: float) -> None:
    assert braking_distance_m(v0, A, J) == pytest.approx(expected, abs=0.005)


def test_braking_distance_ramp_only() -> None:
    # v0 ≤ a²/(2j) ≈ 1.2546 m/s: the jerk ramp alone stops the vehicle.
    v0 = 1.0
    t = math.sqrt(2.0 * v0 / J)
    assert braking_distance_m(v0, A, J) == pytest.approx(2.0 / 3.0 * v0 * t)
    assert braking_distance_m(v0, A, J) == pytest.approx(0.652, abs=0.001)


def test_braking_distance_is_continuous_at_the_ramp_boundary() -> None:
    v_b = A * A / (2.0 * J)
    below = braking_distance_m(v_b * (1 - 1e-9), A, J)
    above = braking_distance_m(v_b * (1 + 1e-9), A, J)
    assert below == pytest.approx(above, rel=1e-6)
    assert below == pytest.approx(A**3 / (3.0 * J * J), rel=1e-6)


def test_braking_distance_zero_speed_and_monotonic() -> None:
    assert braking_distance_m(0.0, A, J) == 0.0
    values = [braking_distance_m(0.1 * k, A, J) for k in range(100)]
    assert all(b > a for a, b in itertools.pairwise(values))


def test_higher_jerk_brakes_shorter() -> None:
    assert braking_distance_m(4.0, A, 11.0) < braking_distance_m(4.0, A, J)


@pytest.mark.parametrize(("speed", "brake"), [(1.0, 1.855), (2.0, 5.570), (3.0, 11.033)])
def test_reaction_distance(speed: float, brake: float) -> None:
    # (4.12) with v_rel = 2·max_speed and gps 2σ = 2·1 m.
    expected = brake + 2.0 * speed * 1.0 + 2.0
    assert reaction_distance_m(speed) == pytest.approx(expected, abs=0.005)
    assert reaction_distance_m(speed, comm_period_s=0.5, gps_hacc_m=0.0) == pytest.approx(
        brake + speed, abs=0.005
    )


def test_presets() -> None:
    assert preset_reaction_distance_m(1.0) == 5.0
    assert preset_reaction_distance_m(2.0) == 10.0
    assert preset_reaction_distance_m(3.0) == 15.0
    assert preset_reaction_distance_m(2.5) is None
    assert preset_reaction_distance_m(4.0) is None


@pytest.mark.parametrize(
    ("speed", "flock_range", "desired", "maximum"),
    [(1.0, 2.5, 4.5, 7.0), (2.0, 5.0, 7.0, 12.0), (3.0, 7.5, 9.5, 17.0)],
)
def test_flock_distance_table(
    speed: float, flock_range: float, desired: float, maximum: float
) -> None:
    b = breakdown(speed)
    assert b.flock_basis == "preset"
    assert b.flock_range_m == pytest.approx(flock_range)
    assert b.desired_flock_distance_m == pytest.approx(desired)
    assert b.max_flock_distance_m == pytest.approx(maximum)
    assert b.preset_reaction_distance_m == pytest.approx(2.0 * flock_range)
    # (4.39): max − min = reaction distance.
    assert b.max_flock_distance_m - b.min_flock_distance_m == pytest.approx(2.0 * flock_range)


def test_flock_distances_function() -> None:
    assert flock_distances_m(10.0, 2.0) == pytest.approx((5.0, 7.0, 12.0))


def test_breakdown_without_preset_uses_computed_reaction() -> None:
    b = breakdown(2.5)
    assert b.preset_reaction_distance_m is None
    assert b.flock_basis == "computed"
    assert b.flock_range_m == pytest.approx(b.reaction_distance_m / 2.0)
    assert b.reaction_distance_m == pytest.approx(
        b.braking_distance_m + b.next_message_distance_m + b.gps_hacc_2sigma_m
    )
    assert b.relative_speed_mps == 5.0
    assert b.own_braking_distance_m == pytest.approx(braking_distance_m(2.5, A, J))


def test_breakdown_fields_at_two_mps() -> None:
    d = breakdown(2.0).to_dict()
    assert d["braking_distance_m"] == pytest.approx(5.570, abs=0.005)
    assert d["reaction_distance_m"] == pytest.approx(11.570, abs=0.005)
    assert d["preset_reaction_distance_m"] == 10.0
    assert d["next_message_distance_m"] == 4.0
    assert d["gps_hacc_2sigma_m"] == 2.0


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"max_speed_mps": 0.0}, "max_speed_mps"),
        ({"max_speed_mps": -1.0}, "max_speed_mps"),
        ({"max_speed_mps": math.nan}, "max_speed_mps"),
        ({"max_speed_mps": 2.0, "jerk_mps3": 0.0}, "jerk_mps3"),
        ({"max_speed_mps": 2.0, "accel_mps2": -2.0}, "accel_mps2"),
        ({"max_speed_mps": 2.0, "comm_period_s": 0.0}, "comm_period_s"),
        ({"max_speed_mps": 2.0, "gps_hacc_m": -0.1}, "gps_hacc_m"),
        ({"max_speed_mps": 2.0, "min_flock_distance_m": 0.0}, "min_flock_distance_m"),
        ({"max_speed_mps": 2.0, "jerk_mps3": math.inf}, "jerk_mps3"),
    ],
)
def test_breakdown_rejects_bad_values(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ValueError, match=field) as info:
        breakdown(**kwargs)
    assert isinstance(info.value, DistanceInputError)
    assert info.value.field == field


def test_gps_hacc_zero_is_allowed() -> None:
    assert breakdown(2.0, gps_hacc_m=0.0).gps_hacc_2sigma_m == 0.0


def test_braking_rejects_negative_speed() -> None:
    with pytest.raises(ValueError, match="speed_mps"):
        braking_distance_m(-1.0, A, J)


def test_flight_step() -> None:
    p = BehaviourParams(max_speed_mps=2.0, planner_period_s=0.1)
    assert flight_step_m(p) == pytest.approx(braking_distance_m(2.0, A, J) + 0.2)
    assert flight_step_m(p.replace(max_speed_mps=3.0)) > flight_step_m(p)
    assert flight_step_m(p.replace(planner_period_s=0.5)) == pytest.approx(
        braking_distance_m(2.0, A, J) + 1.0
    )
