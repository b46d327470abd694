"""Mean and Student-t confidence interval (SPEC §9)."""

from __future__ import annotations

import math

import pytest

from swarm_agent.analysis.stats import mean_ci


@pytest.mark.parametrize(
    ("n", "expected"),
    [(2, 12.7062), (3, 4.3027), (10, 2.2622), (30, 2.0452), (31, 2.0423), (121, 1.9799)],
)
def test_half_width_uses_the_tabled_t_quantile(n: int, expected: float) -> None:
    ci = mean_ci([float(k % 2) for k in range(n)])
    assert ci.half_width is not None and ci.std is not None
    assert ci.half_width / (ci.std / math.sqrt(n)) == pytest.approx(expected, abs=5e-5)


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
