"""Summary statistics for repeated runs (SPEC §9): the mean with a 95 % Student-t
confidence interval, the quantile from ``scipy.stats.t``."""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

from scipy.stats import t as student_t

__all__ = ["MeanCI", "mean_ci"]


@dataclass(frozen=True, slots=True)
class MeanCI:
    """Mean of a sample with the half width of its Student-t confidence interval."""

    n: int
    """Number of finite values used."""
    mean: float | None
    """Sample mean; None when there are no values."""
    half_width: float | None
    """Half width of the interval (mean ± half_width); None when n < 2."""
    std: float | None
    """Sample standard deviation (ddof = 1); None when n < 2."""
    confidence: float = 0.95

    @property
    def low(self) -> float | None:
        """Lower end of the interval."""
        if self.mean is None or self.half_width is None:
            return None
        return self.mean - self.half_width

    @property
    def high(self) -> float | None:
        """Upper end of the interval."""
        if self.mean is None or self.half_width is None:
            return None
        return self.mean + self.half_width

    def to_dict(self) -> dict[str, float | int | None]:
        """JSON-friendly form (None for undefined values)."""
        return {
            "n": self.n,
            "mean": self.mean,
            "ci": self.half_width,
            "low": self.low,
            "high": self.high,
            "std": self.std,
        }


def mean_ci(values: Iterable[float | None], confidence: float = 0.95) -> MeanCI:
    """Mean and Student-t confidence interval of the finite values (None/NaN skipped)."""
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence: must be in (0, 1), got {confidence!r}")
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    n = len(xs)
    if n == 0:
        return MeanCI(0, None, None, None, confidence)
    mean = math.fsum(xs) / n
    if n == 1:
        return MeanCI(1, mean, None, None, confidence)
    var = math.fsum((x - mean) ** 2 for x in xs) / (n - 1)
    std = math.sqrt(var)
    half = float(student_t.ppf(0.5 + confidence / 2.0, n - 1)) * std / math.sqrt(n)
    return MeanCI(n, mean, half, std, confidence)
