"""Two-dimensional vector helpers in the horizontal NED plane (north, east), SPEC §1.

More in docs/modules.md."""

from __future__ import annotations

import math

from swarm_agent.core.neighbours import Vec2

__all__ = [
    "EPS",
    "ZERO",
    "Vec2",
    "add",
    "cos_sim",
    "cross",
    "dist",
    "dot",
    "is_finite",
    "norm",
    "rot_right",
    "scale",
    "sub",
    "unit",
]

#: Below this length a vector counts as zero (SPEC §1: ``unit`` of it is the zero vector).
EPS = 1e-9

ZERO: Vec2 = (0.0, 0.0)


def add(a: Vec2, b: Vec2) -> Vec2:
    """a + b."""
    return (a[0] + b[0], a[1] + b[1])


def sub(a: Vec2, b: Vec2) -> Vec2:
    """a − b."""
    return (a[0] - b[0], a[1] - b[1])


def scale(v: Vec2, k: float) -> Vec2:
    """k·v."""
    return (v[0] * k, v[1] * k)


def dot(a: Vec2, b: Vec2) -> float:
    """a·b."""
    return a[0] * b[0] + a[1] * b[1]


def cross(a: Vec2, b: Vec2) -> float:
    """z-component of a × b in (north, east): positive when b is to the right of a."""
    return a[0] * b[1] - a[1] * b[0]


def norm(v: Vec2) -> float:
    """‖v‖."""
    return math.hypot(v[0], v[1])


def dist(a: Vec2, b: Vec2) -> float:
    """‖a − b‖."""
    return math.hypot(a[0] - b[0], a[1] - b[1])


def unit(v: Vec2) -> Vec2:
    """v/‖v‖, or the zero vector when ‖v‖ < 1e-9."""
    n = math.hypot(v[0], v[1])
    if n < EPS:
        return ZERO
    return (v[0] / n, v[1] / n)


def cos_sim(a: Vec2, b: Vec2) -> float:
    """Cosine similarity a·b/(‖a‖‖b‖) in [−1, 1]; 0 when either vector is ~zero."""
    na = math.hypot(a[0], a[1])
    nb = math.hypot(b[0], b[1])
    if na < EPS or nb < EPS:
        return 0.0
    c = (a[0] * b[0] + a[1] * b[1]) / (na * nb)
    # Rounding can push a parallel pair just past ±1.
    return 1.0 if c > 1.0 else -1.0 if c < -1.0 else c


def rot_right(v: Vec2, theta_rad: float) -> Vec2:
    """R(θ)·v with R(θ) = [[cos θ, −sin θ], [sin θ, cos θ]]: a clockwise turn seen from above.

    North (1, 0) turned right by 90° is east (0, 1).
    """
    c = math.cos(theta_rad)
    s = math.sin(theta_rad)
    return (c * v[0] - s * v[1], s * v[0] + c * v[1])


def is_finite(v: Vec2) -> bool:
    """Both components finite."""
    return math.isfinite(v[0]) and math.isfinite(v[1])
