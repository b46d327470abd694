"""Pick the vehicle backend by URL scheme (``sim://``, ``udp://``, ``tcp://``, ``serial://``)."""

from __future__ import annotations

from urllib.parse import urlsplit

from swarm_agent.core.geo import Origin
from swarm_agent.core.params import BehaviourParams
from swarm_agent.vehicles.base import Vehicle

MAVSDK_SCHEMES = ("udp", "udpin", "udpout", "tcp", "tcpin", "tcpout", "serial")


def open_vehicle(
    url: str, origin: Origin, params: BehaviourParams, *, autopilot: str = "auto"
) -> Vehicle:
    """The vehicle behind ``url`` (not yet connected); ``autopilot`` (auto, px4,
    ardupilot) for a MAVLink one. ValueError for an unknown scheme."""
    scheme = urlsplit(url).scheme
    if scheme == "sim":
        from swarm_agent.sim.world import open_sim_vehicle

        return open_sim_vehicle(url, (origin.lat_deg, origin.lon_deg, origin.alt_amsl_m), params)
    if scheme in MAVSDK_SCHEMES:
        from swarm_agent.vehicles.mavsdk_vehicle import MavsdkVehicle

        return MavsdkVehicle(url, origin, autopilot=autopilot)
    raise ValueError(
        f"vehicle url {url!r}: unknown scheme {scheme!r} "
        f"(expected sim:// or one of {', '.join(s + '://' for s in MAVSDK_SCHEMES)})"
    )
