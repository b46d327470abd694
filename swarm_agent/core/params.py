"""Behaviour parameters (the behaviour keys of SPEC §10) as one frozen value type."""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields
from typing import Any

#: Names of the behaviour keys, fixed by SPEC §10 (plus ``planner_period_s``).
BEHAVIOUR_KEYS: tuple[str, ...] = (
    "max_speed_mps",
    "safety_distance_m",
    "reaction_distance_m",
    "comm_period_s",
    "neighbor_ttl_s",
    "min_flock_distance_m",
    "flock_range_m",
    "street_width_m",
    "goal_tolerance_m",
    "altitude_m",
    "max_accel_mps2",
    "jerk_mps3",
    "gps_hacc_m",
    "planner_period_s",
    "flock_join_angle_deg",
    "flock_join_shared_m",
    "flock_size_max",
)

#: The planners a UAV can fly with (behaviour key ``planner``, ``swarm_agent.core.planners``):
#: the seed's force/torque rules (the default) and the two baselines of issue #15.
PLANNER_NAMES: tuple[str, ...] = ("force-torque", "orca", "potential-field")

#: Where a UAV lands at a goal it shares with others (behaviour key ``landing``, issue #19,
#: ``swarm_agent.core.landing``): "goal" — on the goal itself, whoever is there (the seed's
#: behaviour, the default); "pads" — on a pad of its own around the shared goal.
LANDING_NAMES: tuple[str, ...] = ("goal", "pads")

#: How a UAV comes to fly in a flock (behaviour key ``flocking``, issue #19,
#: ``swarm_agent.core.dynamic_flock``): "fixed" — with the UAVs of its profile's flock
#: number (the seed's behaviour, the default); "dynamic" — a UAV with flock 0 also joins
#: nearby UAVs whose way shares its own, and leaves where its way turns off.
FLOCKING_NAMES: tuple[str, ...] = ("fixed", "dynamic")
#: The behaviour keys that name a choice (strings, so not in BEHAVIOUR_KEYS) and their
#: allowed values.
CHOICE_KEYS: dict[str, tuple[str, ...]] = {
    "planner": PLANNER_NAMES,
    "landing": LANDING_NAMES,
    "flocking": FLOCKING_NAMES,
}


@dataclass(frozen=True, slots=True)
class BehaviourParams:
    """Everything the planner needs to know about how this UAV should behave.

    ``neighbor_ttl_s`` and ``flock_range_m`` may be ``None``: their SPEC defaults
    (3 × comm period, half the reaction distance) are then derived, see ``ttl_s`` and
    ``flock_range``.
    """

    max_speed_mps: float = 2.0
    """Cruise speed and speed-setpoint ceiling."""
    safety_distance_m: float = 5.0
    """No UAV of another flock may come closer than this."""
    reaction_distance_m: float = 10.0
    """Width of the reaction zone outside the safety distance."""
    comm_period_s: float = 1.0
    """Period of the FLOCAM broadcast."""
    neighbor_ttl_s: float | None = None
    """A neighbour silent for this long is removed (default 3 × comm period)."""
    min_flock_distance_m: float = 2.0
    """Flock members may not come closer than this."""
    flock_range_m: float | None = None
    """Width of the flock band (default reaction distance / 2)."""
    street_width_m: float = 10.0
    """Width of the virtual street a flock travels along."""
    goal_tolerance_m: float = 1.0
    """A UAV flying alone has reached a goal closer than this."""
    altitude_m: float = 10.0
    """Flight altitude above the mission origin."""
    max_accel_mps2: float = 2.29
    """Horizontal acceleration limit of the vehicle (measured)."""
    jerk_mps3: float = 2.09
    """Jerk limit of the vehicle (measured)."""
    gps_hacc_m: float = 1.0
    """GPS horizontal accuracy, 1σ."""
    planner_period_s: float = 0.1
    """Planner tick period."""
    planner: str = "force-torque"
    """Which planner decides (one of PLANNER_NAMES); not a number, so not in BEHAVIOUR_KEYS."""
    landing: str = "goal"
    """Where to land at a shared goal (one of LANDING_NAMES); not in BEHAVIOUR_KEYS either."""
    flocking: str = "fixed"
    """How flocks form (one of FLOCKING_NAMES); not in BEHAVIOUR_KEYS either."""
    flock_join_angle_deg: float = 30.0
    """``flocking = "dynamic"``: goals of partners lie within this angle of each other."""
    flock_join_shared_m: float | None = None
    """``flocking = "dynamic"``: joining needs this much shared way (default 3 ×
    max flock distance)."""
    flock_size_max: float = 5
    """``flocking = "dynamic"``: a flock takes no more members than this."""

    def __post_init__(self) -> None:
        for key, allowed in CHOICE_KEYS.items():
            if getattr(self, key) not in allowed:
                raise ValueError(
                    f"{key}: must be one of {', '.join(repr(n) for n in allowed)}, "
                    f"got {getattr(self, key)!r}"
                )
        for f in fields(self):
            value = getattr(self, f.name)
            if value is None or f.name in CHOICE_KEYS:
                continue
            if not isinstance(value, int | float) or isinstance(value, bool):
                raise ValueError(f"{f.name}: expected a number, got {value!r}")
            if not math.isfinite(value):
                raise ValueError(f"{f.name}: must be finite, got {value!r}")
            if f.name == "altitude_m":
                if value <= 0:
                    raise ValueError(f"{f.name}: must be > 0, got {value!r}")
            elif f.name in ("gps_hacc_m",):
                if value < 0:
                    raise ValueError(f"{f.name}: must be >= 0, got {value!r}")
            elif f.name == "flock_join_angle_deg":
                if not 0 < value < 90:
                    raise ValueError(f"{f.name}: must be within 0..90 (exclusive), got {value!r}")
            elif f.name == "flock_size_max":
                if value < 2 or value != int(value):
                    raise ValueError(f"{f.name}: must be a whole number ≥ 2, got {value!r}")
            elif value <= 0:
                raise ValueError(f"{f.name}: must be > 0, got {value!r}")

    # Resolved views (never None after __post_init__).
    @property
    def ttl_s(self) -> float:
        """Neighbour expiry time, resolved (default 3 × comm period)."""
        if self.neighbor_ttl_s is None:
            return 3.0 * self.comm_period_s
        return self.neighbor_ttl_s

    @property
    def flock_range(self) -> float:
        """Flock range, resolved (default reaction distance / 2)."""
        if self.flock_range_m is None:
            return self.reaction_distance_m / 2.0
        return self.flock_range_m

    @property
    def desired_flock_distance_m(self) -> float:
        """d_desired = d_min_flock + flock_range (4.39)."""
        return self.min_flock_distance_m + self.flock_range

    @property
    def max_flock_distance_m(self) -> float:
        """d_max_flock = d_desired + flock_range (4.39)."""
        return self.desired_flock_distance_m + self.flock_range

    @property
    def join_shared_m(self) -> float:
        """Shared way needed to join a dynamic flock, resolved (default 3 × max flock
        distance)."""
        if self.flock_join_shared_m is None:
            return 3.0 * self.max_flock_distance_m
        return self.flock_join_shared_m

    @property
    def avoidance_radius_m(self) -> float:
        """Outer border of the reaction zone: d_safety + d_reaction."""
        return self.safety_distance_m + self.reaction_distance_m

    def replace(self, **changes: Any) -> BehaviourParams:
        """A copy with some keys changed (derived defaults recomputed if not given)."""
        data = asdict(self)
        data.update(changes)
        return BehaviourParams(**data)

    def to_dict(self) -> dict[str, float]:
        """The behaviour keys with resolved values."""
        out = {k: float(getattr(self, k)) for k in BEHAVIOUR_KEYS if getattr(self, k) is not None}
        out["neighbor_ttl_s"] = self.ttl_s
        out["flock_range_m"] = self.flock_range
        out["flock_join_shared_m"] = self.join_shared_m
        return out
