"""The radio drivers (``DRIVERS``): each declares its schemes and parses its own URL;
here also the fault options any radio URL may carry. More in docs/modules.md."""

from __future__ import annotations

import importlib
from types import ModuleType
from typing import TYPE_CHECKING
from urllib.parse import parse_qsl, urlencode, urlsplit, urlunsplit

from swarm_agent.config.fault_option import parse_fault_option
from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.radios.url import integer

if TYPE_CHECKING:
    from swarm_agent.radios.mem import MemoryMedium

#: The radio drivers, in the order they are asked: each module declares ``SCHEMES`` and
#: ``open_url(url, *, node_id, mem_media)``, which parses its own URL.
DRIVERS = ("swarm_agent.radios.mem", "swarm_agent.radios.udp", "swarm_agent.radios.xbee")
#: Query options that name faults rather than configure the radio.
FAULT_OPTIONS = ("fault", "fault_seed", "loss", "latency", "jitter")


def split_fault_options(url: str) -> tuple[str, str, int]:
    """``(url without the fault options, fault text, fault seed)``; fault text ``""``
    when the URL names none. ``ValueError`` on a malformed or contradictory option."""
    parts = urlsplit(url)
    if not parts.query:
        return url, "", 0
    try:
        pairs = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=True)
    except ValueError:
        raise ValueError(f"radio URL {url!r}: malformed query {parts.query!r}") from None
    ours = ("fault", "fault_seed") if parts.scheme == "mem" else FAULT_OPTIONS
    opts: dict[str, str] = {}
    rest: list[tuple[str, str]] = []
    for k, v in pairs:
        if k not in ours:
            rest.append((k, v))
        elif k in opts:
            raise ValueError(f"radio URL {url!r}: option {k!r} given twice")
        else:
            opts[k] = v
    if not opts:
        return url, "", 0
    faults: list[str] = []
    if "loss" in opts:
        faults.append(f"loss:p={opts['loss']}")
    if "latency" in opts:
        jitter = opts.get("jitter", "0")
        faults.append(f"latency:mean_s={opts['latency']},jitter_s={jitter}")
    elif "jitter" in opts:
        raise ValueError(f"radio URL {url!r}: jitter= needs latency= (e.g. latency=0.5&jitter=0.2)")
    if opts.get("fault"):
        faults.append(opts["fault"])
    elif "fault" in opts:
        raise ValueError(f"radio URL {url!r}: fault= is empty (e.g. fault=loss:p=0.3)")
    seed = integer(url, "fault_seed", opts.get("fault_seed", "0"))
    if not faults:
        raise ValueError(f"radio URL {url!r}: fault_seed= without any fault")
    clean = urlunsplit(parts._replace(query=urlencode(rest, safe="/:,")))
    return clean, ";".join(faults), seed


def driver(url: str) -> ModuleType:
    """The first driver module (imported only when asked) whose ``SCHEMES`` hold ``url``'s
    scheme. ValueError for an unknown scheme; RadioError when a driver that might take it
    cannot be imported."""
    scheme = urlsplit(url).scheme
    known: list[str] = []
    missing: list[str] = []
    for name in DRIVERS:
        try:
            mod = importlib.import_module(name)
        except ImportError as exc:
            missing.append(f"{name.rpartition('.')[2]} support not available ({exc})")
            continue
        if scheme in mod.SCHEMES:
            return mod
        known += mod.SCHEMES
    if missing:
        raise RadioError(f"radio URL {url!r}: " + "; ".join(missing))
    raise ValueError(
        f"radio URL {url!r}: unknown scheme {scheme!r} (use one of "
        + ", ".join(f"{s}://" for s in known)
        + ")"
    )


def schemes() -> tuple[str, ...]:
    """Every scheme some driver opens."""
    return tuple(s for name in DRIVERS for s in importlib.import_module(name).SCHEMES)


def open_plain(
    url: str, *, node_id: int, mem_media: dict[str, MemoryMedium] | None = None
) -> Radio:
    mod = driver(url)
    try:
        radio: Radio = mod.open_url(url, node_id=node_id, mem_media=mem_media)
    except ValueError as exc:
        if url in str(exc):
            raise
        raise ValueError(f"radio URL {url!r}: {exc}") from None
    return radio


def check_radio_url(url: str) -> str:
    """``url`` if a radio could be made from it (nothing is opened), its fault options
    included; else ValueError (or RadioError when its driver is not available) saying
    what is wrong."""
    inner, faults, _ = split_fault_options(url)
    open_plain(inner, node_id=1, mem_media={})
    if faults:  # the node id is known only when opened: 1 stands in for it
        parse_fault_option(faults, f"radio URL {url!r}", uav=1, on="radio")
    return url
