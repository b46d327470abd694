"""Safety distances derived from the vehicle's limits (SPEC §4, dissertation §4.1.3, §4.2.5).

More in docs/modules.md."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Any

from swarm_agent.core.params import BehaviourParams

__all__ = [
    "PRESET_REACTION_DISTANCES_M",
    "DistanceBreakdown",
    "DistanceInputError",
    "braking_distance_m",
    "breakdown",
    "flight_step_m",
    "flock_distances_m",
    "preset_reaction_distance_m",
    "reaction_distance_m",
]

#: Reaction distances the dissertation's evaluation uses (chapter 5), by max speed in m/s.
PRESET_REACTION_DISTANCES_M: dict[float, float] = {1.0: 5.0, 2.0: 10.0, 3.0: 15.0}

_PRESET_TOLERANCE = 1e-9


class DistanceInputError(ValueError):
    """A bad input to a distance calculation; ``field`` names the parameter, ``reason`` says why."""

    def __init__(self, field: str, reason: str) -> None:
        super().__init__(f"{field}: {reason}")
        self.field = field
        self.reason = reason


def _check(field: str, value: float, *, allow_zero: bool = False) -> float:
    if not isinstance(value, int | float) or isinstance(value, bool):
        raise DistanceInputError(field, f"expected a number, got {value!r}")
    if not math.isfinite(value):
        raise DistanceInputError(field, f"must be finite, got {value!r}")
    if allow_zero:
        if value < 0:
            raise DistanceInputError(field, f"must be >= 0, got {value!r}")
    elif value <= 0:
        raise DistanceInputError(field, f"must be > 0, got {value!r}")
    return float(value)


def braking_distance_m(speed_mps: float, accel_mps2: float, jerk_mps3: float) -> float:
    """Distance to stop from ``speed_mps``: deceleration ramps up at the jerk limit, then holds.

    ``t1 = a/j``, ``v1 = v0 − a²/(2j)``; if ``v1 > 0`` the distance is
    ``v0·t1 − j·t1³/6 + v1²/(2a)``; otherwise the ramp alone stops the vehicle after
    ``t = sqrt(2·v0/j)`` and the distance is ``(2/3)·v0·t``. Zero speed gives 0.
    """
    v0 = _check("speed_mps", speed_mps, allow_zero=True)
    a = _check("accel_mps2", accel_mps2)
    j = _check("jerk_mps3", jerk_mps3)
    t1 = a / j
    v1 = v0 - a * a / (2.0 * j)
    if v1 > 0.0:
        return v0 * t1 - j * t1**3 / 6.0 + v1 * v1 / (2.0 * a)
    t = math.sqrt(2.0 * v0 / j)
    return 2.0 / 3.0 * v0 * t


def reaction_distance_m(
    max_speed_mps: float,
    accel_mps2: float = 2.29,
    jerk_mps3: float = 2.09,
    comm_period_s: float = 1.0,
    gps_hacc_m: float = 1.0,
) -> float:
    """(4.12): ``d_brake(v_rel) + v_rel·comm_period + 2·gps_hacc`` with ``v_rel = 2·max_speed``."""
    return breakdown(
        max_speed_mps, accel_mps2, jerk_mps3, comm_period_s, gps_hacc_m
    ).reaction_distance_m


def preset_reaction_distance_m(max_speed_mps: float) -> float | None:
    """The evaluation's reaction distance for 1, 2 or 3 m/s (5, 10, 15 m); None for any other speed.

    There is deliberately no rule for other speeds: the presets are the dissertation's
    rounded figures, not a formula. Use :func:`reaction_distance_m` instead.
    """
    for speed, d in PRESET_REACTION_DISTANCES_M.items():
        if abs(max_speed_mps - speed) <= _PRESET_TOLERANCE:
            return d
    return None


def flock_distances_m(
    reaction_distance_m: float, min_flock_distance_m: float = 2.0
) -> tuple[float, float, float]:
    """(flock_range, desired, max) for a reaction distance (4.39, SPEC §4).

    ``flock_range = d_reaction/2``, ``desired = d_min_flock + range``,
    ``max = desired + range``.
    """
    d_r = _check("reaction_distance_m", reaction_distance_m)
    d_min = _check("min_flock_distance_m", min_flock_distance_m)
    flock_range = d_r / 2.0
    desired = d_min + flock_range
    return flock_range, desired, desired + flock_range


@dataclass(frozen=True, slots=True)
class DistanceBreakdown:
    """Every figure of the reaction and flock distance calculation for one max speed.

    The flock distances are derived from the preset reaction distance when the speed
    has one (1, 2, 3 m/s — as the evaluation does), else from the computed one;
    ``flock_basis`` says which.
    """

    max_speed_mps: float
    accel_mps2: float
    jerk_mps3: float
    comm_period_s: float
    gps_hacc_m: float
    """GPS horizontal accuracy, 1σ."""
    min_flock_distance_m: float
    relative_speed_mps: float
    """v_rel = 2·max_speed: head-on, one UAV reacting late."""
    braking_distance_m: float
    """d_brake(v_rel)."""
    own_braking_distance_m: float
    """d_brake(max_speed): what one UAV needs to stop (used for the flight step)."""
    next_message_distance_m: float
    """v_rel·comm_period: closing distance until the neighbour's next message."""
    gps_hacc_2sigma_m: float
    """2·gps_hacc."""
    reaction_distance_m: float
    """(4.12): braking + next message + GPS 2σ."""
    preset_reaction_distance_m: float | None
    """The evaluation's value (5/10/15 m for 1/2/3 m/s); None for other speeds."""
    flock_basis: str
    """"preset" or "computed": which reaction distance the flock distances use."""
    flock_range_m: float
    desired_flock_distance_m: float
    max_flock_distance_m: float

    def to_dict(self) -> dict[str, Any]:
        """JSON-friendly dict of every field."""
        return asdict(self)


def breakdown(
    max_speed_mps: float,
    accel_mps2: float = 2.29,
    jerk_mps3: float = 2.09,
    comm_period_s: float = 1.0,
    gps_hacc_m: float = 1.0,
    min_flock_distance_m: float = 2.0,
) -> DistanceBreakdown:
    """The full distance calculation for ``max_speed_mps``; DistanceInputError on bad values."""
    v = _check("max_speed_mps", max_speed_mps)
    a = _check("accel_mps2", accel_mps2)
    j = _check("jerk_mps3", jerk_mps3)
    period = _check("comm_period_s", comm_period_s)
    hacc = _check("gps_hacc_m", gps_hacc_m, allow_zero=True)
    d_min = _check("min_flock_distance_m", min_flock_distance_m)
    v_rel = 2.0 * v
    brake = braking_distance_m(v_rel, a, j)
    next_msg = v_rel * period
    gps2 = 2.0 * hacc
    reaction = brake + next_msg + gps2
    preset = preset_reaction_distance_m(v)
    basis = "preset" if preset is not None else "computed"
    flock_range, desired, maximum = flock_distances_m(
        preset if preset is not None else reaction, d_min
    )
    return DistanceBreakdown(
        max_speed_mps=v,
        accel_mps2=a,
        jerk_mps3=j,
        comm_period_s=period,
        gps_hacc_m=hacc,
        min_flock_distance_m=d_min,
        relative_speed_mps=v_rel,
        braking_distance_m=brake,
        own_braking_distance_m=braking_distance_m(v, a, j),
        next_message_distance_m=next_msg,
        gps_hacc_2sigma_m=gps2,
        reaction_distance_m=reaction,
        preset_reaction_distance_m=preset,
        flock_basis=basis,
        flock_range_m=flock_range,
        desired_flock_distance_m=desired,
        max_flock_distance_m=maximum,
    )


def flight_step_m(params: BehaviourParams) -> float:
    """The §3.9 flight step: braking distance at max speed + max speed × planner period.

    Long enough that the flight controller, chasing a waypoint this far ahead, keeps
    flying at ``max_speed`` instead of slowing down to arrive.
    """
    return _flight_step(
        params.max_speed_mps, params.max_accel_mps2, params.jerk_mps3, params.planner_period_s
    )


@lru_cache(maxsize=64)
def _flight_step(max_speed_mps: float, accel: float, jerk: float, period_s: float) -> float:
    # Cached: the planner asks for it every tick with the same few parameter sets.
    return braking_distance_m(max_speed_mps, accel, jerk) + max_speed_mps * period_s
