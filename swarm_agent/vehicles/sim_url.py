"""The ``sim://`` URL, parsed where a profile check and the simulator both may read it
(``sim_driver`` opens it)."""

from __future__ import annotations

import math
from typing import TypedDict
from urllib.parse import parse_qsl, urlsplit

from swarm_agent.vehicles.base import FAULT_OPTIONS

#: The URL schemes of the ``sim://`` driver (``sim_driver``).
SCHEMES = ("sim",)


class SimOptions(TypedDict):
    """What a ``sim://`` URL says (defaults filled in)."""

    start: tuple[float, float]
    seed: int
    gps: str
    id: int


def _number(url: str, key: str, text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise ValueError(f"vehicle url {url!r}: {key}={text!r} is not a number") from None
    if not math.isfinite(value):
        raise ValueError(f"vehicle url {url!r}: {key}={text!r} must be finite")
    return value


def _integer(url: str, key: str, text: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise ValueError(f"vehicle url {url!r}: {key}={text!r} is not an integer") from None


def parse_url(url: str) -> SimOptions:
    """``sim://?start=N,E&seed=S&gps=ideal|measured&id=K`` → its options; ValueError
    saying what is wrong. The fault options (``FAULT_OPTIONS``) are skipped: the
    driver checks them (``drivers.fault_options``)."""
    parts = urlsplit(url)
    if parts.scheme != "sim":
        raise ValueError(f"vehicle url {url!r}: not a sim:// URL")
    if parts.netloc or parts.path not in ("", "/"):
        raise ValueError(f"vehicle url {url!r}: sim:// takes options only, as in sim://?start=N,E")
    options = SimOptions(start=(0.0, 0.0), seed=0, gps="measured", id=1)
    for key, value in parse_qsl(parts.query, keep_blank_values=True, strict_parsing=False):
        if key == "start":
            fields = value.split(",")
            if len(fields) != 2:
                raise ValueError(
                    f"vehicle url {url!r}: start must be two numbers, start=NORTH,EAST in"
                    f" metres (got start={value!r})"
                )
            options["start"] = (_number(url, key, fields[0]), _number(url, key, fields[1]))
        elif key == "seed":
            options["seed"] = _integer(url, key, value)
        elif key == "gps":
            if value not in ("ideal", "measured"):
                raise ValueError(
                    f"vehicle url {url!r}: gps={value!r}, expected 'ideal' or 'measured'"
                )
            options["gps"] = value
        elif key == "id":
            options["id"] = _integer(url, key, value)
        elif key not in FAULT_OPTIONS:
            raise ValueError(
                f"vehicle url {url!r}: unknown option {key!r} (known: start, seed, gps, id, "
                + ", ".join(FAULT_OPTIONS)
                + ")"
            )
    return options


def given_start(url: str) -> tuple[float, float] | None:
    """The start ``(north_m, east_m)`` a ``sim://`` URL names; None when it names none."""
    options = parse_url(url)
    named = any(k == "start" for k, _ in parse_qsl(urlsplit(url).query, keep_blank_values=True))
    return options["start"] if named else None
