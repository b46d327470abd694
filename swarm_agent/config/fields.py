"""The pieces profiles and scenarios share: strict numbers, NED points, the origin and
the behaviour keys (SPEC §10)."""

from __future__ import annotations

import re
from typing import Annotated, Any

from pydantic import (
    BaseModel,
    BeforeValidator,
    ConfigDict,
    Field,
    Strict,
    ValidationInfo,
    field_validator,
)
from pydantic_core import PydanticCustomError

from swarm_agent.config.errors import show
from swarm_agent.core.params import (
    BEHAVIOUR_KEYS,
    CHOICE_KEYS,
    BehaviourParams,
)

#: UAV ids and flock numbers are small integers (they travel in every message).
MAX_UAV_ID = 65535  # the wire carries 16-bit sender ids; 0 is the base station
MAX_FLOCK = 255

Number = Annotated[float, Strict()]
"""A finite number (TOML integer or float; strings and booleans are refused)."""
Integer = Annotated[int, Strict()]
Flag = Annotated[bool, Strict()]


def _ned_shape(value: Any) -> Any:
    if not isinstance(value, list | tuple) or len(value) != 2:
        raise PydanticCustomError(
            "config_ned", "must be [north_m, east_m], two numbers (got {got})", {"got": show(value)}
        )
    return value


NedPoint = Annotated[tuple[Number, Number], BeforeValidator(_ned_shape)]
"""A horizontal position ``[north_m, east_m]`` in metres from the mission origin."""


class ConfigModel(BaseModel):
    model_config = ConfigDict(
        extra="forbid", frozen=True, allow_inf_nan=False, use_attribute_docstrings=True
    )


class GeoPoint(ConfigModel):
    """A geodetic point: the mission origin."""

    lat_deg: Annotated[Number, Field(ge=-90.0, le=90.0)]
    """Latitude, degrees north (WGS-84)."""
    lon_deg: Annotated[Number, Field(ge=-180.0, le=180.0)]
    """Longitude, degrees east (WGS-84)."""
    alt_amsl_m: Annotated[Number, Field(ge=-500.0, le=9000.0)]
    """Altitude above mean sea level of the ground at the origin, metres."""


def _tidy_behaviour_message(text: str, name: str, value: float) -> str:
    """BehaviourParams says ``name: must be > 0, got -1.0``; we say ``must be > 0 (got -1)``."""
    text = text.removeprefix(f"{name}: ")
    text = re.sub(r",? got .*$", "", text)
    return f"{text} (got {show(value)})"


class BehaviourKeys(ConfigModel):
    """The behaviour keys of SPEC §10; a key left out takes its default (core.params)."""

    max_speed_mps: Number | None = None
    """Cruise speed, m/s (default 2.0)."""
    safety_distance_m: Number | None = None
    """No UAV of another flock may come closer, m (default 5.0)."""
    reaction_distance_m: Number | None = None
    """Width of the reaction zone outside the safety distance, m (default 10.0)."""
    comm_period_s: Number | None = None
    """FLOCAM broadcast period, s (default 1.0)."""
    neighbor_ttl_s: Number | None = None
    """A silent neighbour is dropped after this, s (default 3 × comm_period_s)."""
    min_flock_distance_m: Number | None = None
    """Flock members may not come closer, m (default 2.0)."""
    flock_range_m: Number | None = None
    """Width of the flock band, m (default reaction_distance_m / 2)."""
    street_width_m: Number | None = None
    """Width of the virtual street, m (default 10.0)."""
    goal_tolerance_m: Number | None = None
    """A lone UAV has reached a goal closer than this, m (default 1.0)."""
    altitude_m: Number | None = None
    """Flight altitude above the origin, m (default 10.0)."""
    max_accel_mps2: Number | None = None
    """Horizontal acceleration limit, m/s² (default 2.29)."""
    jerk_mps3: Number | None = None
    """Jerk limit, m/s³ (default 2.09)."""
    gps_hacc_m: Number | None = None
    """GPS horizontal accuracy 1σ, m (default 1.0)."""
    planner_period_s: Number | None = None
    """Planner tick period, s (default 0.1)."""
    flock_join_angle_deg: Number | None = None
    """``flocking = "dynamic"``: partners' goals lie within this angle, degrees (default 30)."""
    flock_join_shared_m: Number | None = None
    """``flocking = "dynamic"``: shared way needed to join, m (default 3 × max flock distance)."""
    flock_size_max: Number | None = None
    """``flocking = "dynamic"``: most members of a flock (default 5)."""
    planner: str | None = None
    """Which planner decides: "force-torque" (default), "orca" or "potential-field"."""

    landing: str | None = None
    """Where to land at a goal shared with others: "goal" (default: on the goal) or "pads"
    (on a pad of its own around it, ``swarm_agent.core.landing``)."""
    flocking: str | None = None
    """How flocks form: "fixed" (default: by the profile's flock number) or "dynamic"
    (a UAV with flock 0 joins UAVs whose way shares its own, ``swarm_agent.core.dynamic_flock``)."""

    @field_validator(*CHOICE_KEYS)
    @classmethod
    def _known_choice(cls, value: str | None, info: ValidationInfo) -> str | None:
        allowed = CHOICE_KEYS[info.field_name or ""]
        if value is not None and value not in allowed:
            raise PydanticCustomError(
                "config_choice",
                "must be one of {allowed} (got {got})",
                {"allowed": ", ".join(f'"{n}"' for n in allowed), "got": show(value)},
            )
        return value

    @field_validator(*BEHAVIOUR_KEYS)
    @classmethod
    def _in_range(cls, value: float | None, info: ValidationInfo) -> float | None:
        # BehaviourParams owns the ranges; validate the key alone so the error names it.
        if value is None:
            return None
        name = info.field_name or ""
        try:
            one: dict[str, Any] = {name: value}
            BehaviourParams(**one)
        except ValueError as exc:
            raise PydanticCustomError(
                "config_behaviour",
                "{reason}",
                {"reason": _tidy_behaviour_message(str(exc), name, value)},
            ) from None
        return value

    def behaviour_overrides(self) -> dict[str, Any]:
        """The behaviour keys that were set (numbers, ``planner``, ``landing``, ``flocking``)."""
        out: dict[str, Any] = {k: v for k in BEHAVIOUR_KEYS if (v := getattr(self, k)) is not None}
        for key in CHOICE_KEYS:
            if (choice := getattr(self, key)) is not None:
                out[key] = choice
        return out
