"""The vehicle drivers (``DRIVERS``): each declares its schemes and parses its own URL."""

from __future__ import annotations

import importlib
from types import ModuleType
from urllib.parse import urlsplit

#: The vehicle drivers, in the order they are asked: each module declares ``SCHEMES``,
#: ``parse_url(url)``, which checks its own URL (ValueError or ``VehicleError`` saying what
#: is wrong), and ``open_url(url, origin, params, *, autopilot)``.
DRIVERS = ("swarm_agent.vehicles.sim_driver", "swarm_agent.vehicles.mavsdk_vehicle")


def schemes() -> tuple[str, ...]:
    """Every scheme some driver opens."""
    return tuple(s for name in DRIVERS for s in importlib.import_module(name).SCHEMES)


def driver(url: str) -> ModuleType:
    """The first driver module (imported only when asked) whose ``SCHEMES`` hold ``url``'s
    scheme; ValueError for an unknown scheme."""
    scheme = urlsplit(url).scheme
    for name in DRIVERS:
        mod = importlib.import_module(name)
        if scheme in mod.SCHEMES:
            return mod
    raise ValueError(
        f"vehicle url {url!r}: unknown scheme {scheme!r} (use one of "
        + ", ".join(f"{s}://" for s in schemes())
        + ")"
    )


def check_vehicle_url(url: str) -> str:
    """``url`` if a vehicle could be made from it (nothing is opened); else ValueError or
    ``VehicleError`` saying what is wrong."""
    driver(url).parse_url(url)
    return url
