"""Tests for the 2-D vector helpers (SPEC §1)."""

from __future__ import annotations

import math

import pytest

from swarm_agent.core.vec import (
    add,
    cos_sim,
    cross,
    dist,
    dot,
    is_finite,
    norm,
    rot_right,
    scale,
    sub,
    unit,
)


def test_arithmetic() -> None:
    assert add((1.0, 2.0), (3.0, -5.0)) == (4.0, -3.0)
    assert sub((1.0, 2.0), (3.0, -5.0)) == (-2.0, 7.0)
    assert scale((1.0, -2.0), 3.0) == (3.0, -6.0)
    assert dot((1.0, 2.0), (3.0, 4.0)) == 11.0
    assert norm((3.0, 4.0)) == 5.0
    assert dist((1.0, 1.0), (4.0, 5.0)) == 5.0


def test_cross_is_positive_when_b_is_to_the_right_of_a() -> None:
    assert cross((1.0, 0.0), (0.0, 1.0)) == 1.0  # east is right of north
    assert cross((1.0, 0.0), (0.0, -1.0)) == -1.0


def test_unit() -> None:
    assert unit((3.0, 4.0)) == pytest.approx((0.6, 0.8))
    assert norm(unit((-7.0, 2.0))) == pytest.approx(1.0)


def test_unit_of_a_tiny_vector_is_zero() -> None:
    assert unit((0.0, 0.0)) == (0.0, 0.0)
    assert unit((5e-10, 5e-10)) == (0.0, 0.0)
    assert unit((1e-8, 0.0)) == pytest.approx((1.0, 0.0))


def test_cos_sim() -> None:
    assert cos_sim((1.0, 0.0), (2.0, 0.0)) == pytest.approx(1.0)
    assert cos_sim((1.0, 0.0), (-3.0, 0.0)) == pytest.approx(-1.0)
    assert cos_sim((1.0, 0.0), (0.0, 5.0)) == pytest.approx(0.0)
    assert cos_sim((1.0, 1.0), (1.0, 0.0)) == pytest.approx(math.sqrt(0.5))


def test_cos_sim_is_zero_for_zero_vectors_and_clipped() -> None:
    assert cos_sim((0.0, 0.0), (1.0, 0.0)) == 0.0
    assert cos_sim((1.0, 0.0), (1e-12, 0.0)) == 0.0
    for k in range(1, 200):
        v = (0.1 * k, 0.3 * k)
        assert -1.0 <= cos_sim(v, scale(v, 7.0)) <= 1.0
        assert -1.0 <= cos_sim(v, scale(v, -7.0)) <= 1.0


def test_rot_right_turns_north_to_east() -> None:
    e = rot_right((1.0, 0.0), math.pi / 2)
    assert e == pytest.approx((0.0, 1.0))
    # East turned right is south, south is west.
    assert rot_right((0.0, 1.0), math.pi / 2) == pytest.approx((-1.0, 0.0))
    assert rot_right((-1.0, 0.0), math.pi / 2) == pytest.approx((0.0, -1.0))


def test_rot_right_small_angle_is_clockwise() -> None:
    v = rot_right((1.0, 0.0), math.radians(10.0))
    assert v[1] > 0.0  # heading north, a right turn gains east
    assert cross((1.0, 0.0), v) > 0.0
    assert norm(v) == pytest.approx(1.0)


def test_is_finite() -> None:
    assert is_finite((1.0, 2.0))
    assert not is_finite((math.nan, 2.0))
    assert not is_finite((1.0, math.inf))
