"""Choose a radio by URL scheme (the connection strings of STYLE.md):

- ``mem://NAME[?loss=P&latency=S&seed=N]`` — the in-process medium NAME, from the
  ``mem_media`` dict the caller (the simulator) passes; created on first use with the
  given options (later URLs naming the same medium must not set options).
- ``udp-broadcast://[ADDR]:PORT[?iface=LOCAL&mtu=N]`` — ADDR defaults to
  255.255.255.255; on one machine use 127.255.255.255.
- ``udp-multicast://GROUP:PORT[?ttl=1&iface=ADDR&mtu=N]``.
- ``xbee:///dev/ttyUSB0?baud=115200`` — handled by ``radios.xbee`` (imported lazily
  so that other radios do not need digi-xbee).

Fault modes by URL, for trying a real agent on a bad link (as crazyflie-lib-python's
``?loss=`` URIs): any radio URL may add ``fault=KIND:KEY=VALUE,...;KIND:...`` (the fault
kinds of ``[[fault]]`` tables that act on a radio: loss, burst, latency, duplicate,
reorder, silent) and ``fault_seed=N``; the UDP and XBee URLs also take the shorthands
``loss=P`` (uniform receive loss) and ``latency=S[&jitter=S]`` (receive delay), e.g.
``udp-broadcast://:47000?loss=0.3&latency=0.5``. (On ``mem://`` URLs ``loss`` and
``latency`` stay the medium's own.) The radio is then wrapped in the simulator's
``FaultyRadio`` (``sim.faults.url_fault_radio``, imported only then).

``open_radio`` only constructs the radio; ``await radio.open()`` opens it.
"""

from __future__ import annotations

import importlib
from urllib.parse import SplitResult, parse_qsl, urlencode, urlsplit, urlunsplit

from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.radios.udp import (
    DEFAULT_BROADCAST_ADDR,
    DEFAULT_MTU,
    UdpBroadcastRadio,
    UdpMulticastRadio,
)

SCHEMES = ("mem", "udp-broadcast", "udp-multicast", "xbee")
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
    seed = _int(url, "fault_seed", opts.get("fault_seed", "0"))
    if not faults:
        raise ValueError(f"radio URL {url!r}: fault_seed= without any fault")
    clean = urlunsplit(parts._replace(query=urlencode(rest, safe="/:,")))
    return clean, ";".join(faults), seed


def _query(url: str, parts: SplitResult, allowed: tuple[str, ...]) -> dict[str, str]:
    try:
        pairs = parse_qsl(parts.query, keep_blank_values=True, strict_parsing=bool(parts.query))
    except ValueError:
        raise ValueError(f"radio URL {url!r}: malformed query {parts.query!r}") from None
    out: dict[str, str] = {}
    for k, v in pairs:
        if k not in allowed:
            raise ValueError(
                f"radio URL {url!r}: unknown option {k!r} (allowed: {', '.join(allowed)})"
            )
        if k in out:
            raise ValueError(f"radio URL {url!r}: option {k!r} given twice")
        out[k] = v
    return out


def _number(url: str, name: str, text: str, kind: type[int] | type[float]) -> float:
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"radio URL {url!r}: {name}={text!r} is not a {kind.__name__}") from None


def _int(url: str, name: str, text: str) -> int:
    return int(_number(url, name, text, int))


def _host_port(url: str, parts: SplitResult, default_host: str | None) -> tuple[str, int]:
    if parts.path not in ("", "/"):
        raise ValueError(f"radio URL {url!r}: unexpected path {parts.path!r}")
    try:
        port = parts.port
    except ValueError as exc:
        raise ValueError(f"radio URL {url!r}: bad port ({exc})") from None
    if port is None:
        raise ValueError(f"radio URL {url!r}: a port is required, e.g. {parts.scheme}://:47000")
    host = parts.hostname or default_host
    if host is None:
        raise ValueError(f"radio URL {url!r}: an address is required before the port")
    return host, port


def open_radio(
    url: str, *, node_id: int, mem_media: dict[str, MemoryMedium] | None = None
) -> Radio:
    """The radio ``url`` names (not yet opened), behind the faults its query names, if
    any. Bad URL → ValueError saying what is wrong."""
    inner_url, faults, seed = split_fault_options(url)
    radio = _open_radio(inner_url, node_id=node_id, mem_media=mem_media)
    if not faults:
        return radio
    from swarm_agent.experiments.faults import url_fault_radio

    return url_fault_radio(radio, faults, node_id=node_id, seed=seed, source=f"radio URL {url!r}")


def _open_radio(
    url: str, *, node_id: int, mem_media: dict[str, MemoryMedium] | None = None
) -> Radio:
    parts = urlsplit(url)
    scheme = parts.scheme
    if scheme not in SCHEMES:
        raise ValueError(
            f"radio URL {url!r}: unknown scheme {scheme!r} (use one of "
            + ", ".join(f"{s}://" for s in SCHEMES)
            + ")"
        )
    try:
        if scheme == "mem":
            return _mem(url, parts, node_id, mem_media)
        if scheme == "udp-broadcast":
            q = _query(url, parts, ("iface", "mtu"))
            addr, port = _host_port(url, parts, DEFAULT_BROADCAST_ADDR)
            return UdpBroadcastRadio(
                port,
                addr,
                iface=q.get("iface"),
                mtu=_int(url, "mtu", q.get("mtu", str(DEFAULT_MTU))),
            )
        if scheme == "udp-multicast":
            q = _query(url, parts, ("ttl", "iface", "mtu"))
            group, port = _host_port(url, parts, None)
            return UdpMulticastRadio(
                group,
                port,
                ttl=_int(url, "ttl", q.get("ttl", "1")),
                iface=q.get("iface"),
                mtu=_int(url, "mtu", q.get("mtu", str(DEFAULT_MTU))),
            )
    except ValueError as exc:
        msg = str(exc)
        if url in msg:
            raise
        raise ValueError(f"radio URL {url!r}: {msg}") from None
    return _xbee(url)


def _mem(
    url: str, parts: SplitResult, node_id: int, mem_media: dict[str, MemoryMedium] | None
) -> MemoryRadio:
    name = parts.netloc
    if not name or parts.path not in ("", "/"):
        raise ValueError(f"radio URL {url!r}: expected mem://NAME")
    if mem_media is None:
        raise ValueError(
            f"radio URL {url!r}: mem:// radios only exist inside one process "
            "(the simulator); use udp-broadcast:// or xbee:// here"
        )
    q = _query(url, parts, ("loss", "latency", "seed"))
    medium = mem_media.get(name)
    if medium is None:
        medium = MemoryMedium(
            loss=_number(url, "loss", q.get("loss", "0"), float),
            latency_s=_number(url, "latency", q.get("latency", "0"), float),
            seed=_int(url, "seed", q.get("seed", "0")),
        )
        mem_media[name] = medium
    elif q:
        raise ValueError(
            f"radio URL {url!r}: medium {name!r} already exists; set its options only once"
        )
    return MemoryRadio(medium, node_id)


def _xbee(url: str) -> Radio:
    try:
        xbee = importlib.import_module("swarm_agent.radios.xbee")
    except ImportError as exc:
        raise RadioError(f"xbee support not available ({exc})") from exc
    from_url = getattr(xbee, "from_url", None)
    if from_url is None:
        raise RadioError("xbee support not available (radios.xbee has no from_url)")
    radio: Radio = from_url(url)
    return radio
