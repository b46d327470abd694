"""A vehicle from its URL: the driver whose scheme it is (``drivers``) opens it."""

from __future__ import annotations

from swarm_agent.core.geo import Origin
from swarm_agent.core.params import BehaviourParams
from swarm_agent.vehicles.base import Vehicle
from swarm_agent.vehicles.drivers import check_vehicle_url, driver

__all__ = ["check_vehicle_url", "open_vehicle"]


def open_vehicle(
    url: str, origin: Origin, params: BehaviourParams, *, autopilot: str = "auto"
) -> Vehicle:
    """The vehicle behind ``url`` (not yet connected); ``autopilot`` (auto, px4,
    ardupilot) for a MAVLink one. ValueError for an unknown scheme."""
    vehicle: Vehicle = driver(url).open_url(url, origin, params, autopilot=autopilot)
    return vehicle
