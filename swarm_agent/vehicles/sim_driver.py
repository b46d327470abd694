"""The ``sim://`` driver: a vehicle in a one-vehicle world of the simulator (its URL is
parsed by ``sim_url``, which the simulator and profile checks share)."""

from __future__ import annotations

from typing import TYPE_CHECKING

from swarm_agent.vehicles import sim_url
from swarm_agent.vehicles.drivers import fault_options
from swarm_agent.vehicles.sim_url import SCHEMES, SimOptions

if TYPE_CHECKING:
    from swarm_agent.core.geo import Origin
    from swarm_agent.core.params import BehaviourParams
    from swarm_agent.vehicles.base import Vehicle

__all__ = ["SCHEMES", "open_url", "parse_url"]


def parse_url(url: str) -> SimOptions:
    """The options of a ``sim://`` URL (``sim_url.parse_url``), its fault options checked."""
    options = sim_url.parse_url(url)
    fault_options(url)
    return options


def open_url(
    url: str, origin: Origin, params: BehaviourParams, *, autopilot: str = "auto"
) -> Vehicle:
    """A simulated vehicle in its own world, physics started on ``connect()``
    (``autopilot`` is ignored; the fault options are the factory's)."""
    from swarm_agent.sim.world import open_sim_vehicle

    return open_sim_vehicle(url, (origin.lat_deg, origin.lon_deg, origin.alt_amsl_m), params)
