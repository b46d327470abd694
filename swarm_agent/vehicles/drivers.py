"""The vehicle drivers (``DRIVERS``): each declares its schemes and parses its own URL;
here also the fault options any vehicle URL may carry, which every driver's check reads."""

from __future__ import annotations

import importlib
from types import ModuleType
from urllib.parse import parse_qsl, urlsplit

from swarm_agent.config.fault_option import parse_fault_option
from swarm_agent.vehicles.base import FAULT_OPTIONS

#: The vehicle drivers, in the order they are asked: each module declares ``SCHEMES``,
#: ``parse_url(url)``, which checks its own URL and its fault options (``fault_options``;
#: ValueError or ``VehicleError`` saying what is wrong), and ``open_url(url, origin,
#: params, *, autopilot)``.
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


def fault_options(url: str) -> tuple[str, int]:
    """``(fault text, fault seed)`` of ``url``'s ``fault=`` and ``fault_seed=`` options
    (``("", 0)`` when it names none), the text checked: vehicle kinds only
    (``config.fault_option``). ValueError naming the URL, the fault and the field."""
    opts: dict[str, str] = {}
    for key, value in parse_qsl(urlsplit(url).query, keep_blank_values=True):
        if key in FAULT_OPTIONS:
            if key in opts:
                raise ValueError(f"vehicle url {url!r}: option {key!r} given twice")
            opts[key] = value
    if not opts:
        return "", 0
    text = opts.get("fault")
    if text is None:
        raise ValueError(f"vehicle url {url!r}: fault_seed= without fault=")
    if not text.strip():
        raise ValueError(
            f"vehicle url {url!r}: fault= is empty (e.g. fault=stale_telemetry:at_s=5)"
        )
    seed_text = opts.get("fault_seed", "0")
    if not seed_text.isdigit():
        raise ValueError(f"vehicle url {url!r}: fault_seed={seed_text!r} is not an integer >= 0")
    # The UAV id is known only when the vehicle is opened: 1 stands in for it.
    parse_fault_option(text, f"vehicle url {url!r}", uav=1, on="vehicle")
    return text, int(seed_text)


def check_vehicle_url(url: str) -> str:
    """``url`` if a vehicle could be made from it (nothing is opened); else ValueError or
    ``VehicleError`` saying what is wrong."""
    driver(url).parse_url(url)
    return url
