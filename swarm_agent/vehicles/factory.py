"""A vehicle from its URL, behind the faults the URL names (the driver whose scheme it is,
``drivers``, opens the vehicle)."""

from __future__ import annotations

from swarm_agent.core.geo import Origin
from swarm_agent.core.params import BehaviourParams
from swarm_agent.vehicles.base import Vehicle
from swarm_agent.vehicles.drivers import check_vehicle_url, driver, fault_options

__all__ = ["check_vehicle_url", "open_vehicle"]


def open_vehicle(
    url: str,
    origin: Origin,
    params: BehaviourParams,
    *,
    autopilot: str = "auto",
    uav_id: int = 1,
) -> Vehicle:
    """The vehicle behind ``url`` (not yet connected), behind the faults its ``fault=``
    option names for UAV ``uav_id``, if any; ``autopilot`` (auto, px4, ardupilot) for a
    MAVLink one. ValueError (or ``VehicleError``) saying what is wrong with the URL."""
    mod = driver(url)
    faults, seed = fault_options(url)
    vehicle: Vehicle = mod.open_url(url, origin, params, autopilot=autopilot)
    if not faults:
        return vehicle
    from swarm_agent.experiments.faults import url_fault_vehicle

    return url_fault_vehicle(
        vehicle, faults, uav_id=uav_id, origin=origin, seed=seed, source=f"vehicle url {url!r}"
    )
