"""Mean and Student-t confidence interval (SPEC §9) without scipy."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.sim.stats import mean_ci, t_cdf, t_quantile


@pytest.mark.parametrize(
    ("p", "df", "expected"),
    [
        (0.975, 1, 12.7062),
        (0.975, 2, 4.3027),
        (0.975, 9, 2.2622),
        (0.975, 29, 2.0452),
        (0.975, 30, 2.0423),
        (0.975, 120, 1.9799),
        (0.995, 5, 4.0321),
        (0.95, 10, 1.8125),
        (0.9, 3, 1.6377),
    ],
)
def test_t_quantile_matches_tables(p: float, df: int, expected: float) -> None:
    assert t_quantile(p, df) == pytest.approx(expected, abs=5e-5)


def test_t_quantile_tends_to_normal() -> None:
    assert t_quantile(0.975, 1e7) == pytest.approx(1.959964, abs=1e-5)


def test_t_quantile_is_antisymmetric_and_zero_at_median() -> None:
    assert t_quantile(0.5, 7) == 0.0
    assert t_quantile(0.025, 7) == pytest.approx(-t_quantile(0.975, 7), rel=1e-12)


def test_t_cdf_one_degree_is_cauchy() -> None:
    for t in (-3.0, -0.5, 0.0, 1.0, 2.0, 40.0):
        assert t_cdf(t, 1) == pytest.approx(0.5 + math.atan(t) / math.pi, abs=1e-12)


@given(
    p=st.floats(min_value=0.001, max_value=0.999),
    df=st.floats(min_value=0.5, max_value=500.0),
)
def test_quantile_inverts_cdf(p: float, df: float) -> None:
    assert t_cdf(t_quantile(p, df), df) == pytest.approx(p, abs=1e-9)


@pytest.mark.parametrize(("p", "df"), [(0.0, 3), (1.0, 3), (0.5, 0), (0.9, -1.0)])
def test_bad_arguments_are_rejected(p: float, df: float) -> None:
    with pytest.raises(ValueError, match=r"^(p|df):"):
        t_quantile(p, df)


def test_mean_ci_of_a_small_sample() -> None:
    ci = mean_ci([1.0, 2.0, 3.0, 4.0])
    assert ci.n == 4
    assert ci.mean == pytest.approx(2.5)
    assert ci.std == pytest.approx(math.sqrt(5.0 / 3.0))
    # t(0.975, 3) · s / √n
    assert ci.half_width is not None
    assert ci.half_width == pytest.approx(3.182446 * math.sqrt(5.0 / 3.0) / 2.0, rel=1e-6)
    assert ci.low == pytest.approx(2.5 - ci.half_width)
    assert ci.high == pytest.approx(2.5 + ci.half_width)


def test_thirty_repetitions_use_t_29() -> None:
    values = [float(k % 5) for k in range(30)]
    ci = mean_ci(values)
    assert ci.half_width is not None and ci.std is not None
    assert ci.half_width / (ci.std / math.sqrt(30)) == pytest.approx(2.04523, abs=1e-5)


def test_missing_values_are_skipped() -> None:
    ci = mean_ci([1.0, None, float("nan"), 3.0])
    assert ci.n == 2
    assert ci.mean == pytest.approx(2.0)


def test_degenerate_samples() -> None:
    empty = mean_ci([])
    assert (empty.n, empty.mean, empty.half_width) == (0, None, None)
    one = mean_ci([4.2])
    assert (one.n, one.mean, one.half_width, one.std) == (1, 4.2, None, None)
    assert one.to_dict() == {
        "n": 1,
        "mean": 4.2,
        "ci": None,
        "low": None,
        "high": None,
        "std": None,
    }
    same = mean_ci([2.0, 2.0, 2.0])
    assert same.half_width == 0.0


def test_other_confidence_levels() -> None:
    ci90 = mean_ci([1.0, 2.0, 4.0], confidence=0.90)
    ci99 = mean_ci([1.0, 2.0, 4.0], confidence=0.99)
    assert ci90.half_width is not None and ci99.half_width is not None
    assert ci90.half_width < ci99.half_width
    with pytest.raises(ValueError, match="confidence"):
        mean_ci([1.0, 2.0], confidence=95)
