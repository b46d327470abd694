"""Declarative configuration: mission profiles (one per UAV) and scenario files.

Both are TOML, validated with pydantic on load; a bad file is a ``ConfigError``
naming the file, the field and what is wrong.
"""

from swarm_agent.config.errors import ConfigError, Issue
from swarm_agent.config.fields import BehaviourKeys, GeoPoint
from swarm_agent.config.profile import (
    GeoGoal,
    Profile,
    geodetic_to_ned,
    load_profile,
    load_profile_text,
    ned_to_geodetic,
)
from swarm_agent.config.scenario import (
    DEFAULT_ORIGIN,
    Scenario,
    UavSpec,
    World,
    load_scenario,
    load_scenario_text,
)

__all__ = [
    "DEFAULT_ORIGIN",
    "BehaviourKeys",
    "ConfigError",
    "GeoGoal",
    "GeoPoint",
    "Issue",
    "Profile",
    "Scenario",
    "UavSpec",
    "World",
    "geodetic_to_ned",
    "load_profile",
    "load_profile_text",
    "load_scenario",
    "load_scenario_text",
    "ned_to_geodetic",
]
