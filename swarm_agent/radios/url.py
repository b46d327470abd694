"""The pieces of a radio URL every driver parses alike: query options, numbers, host and port."""

from __future__ import annotations

from urllib.parse import SplitResult, parse_qsl


def query(url: str, parts: SplitResult, allowed: tuple[str, ...]) -> dict[str, str]:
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


def number(url: str, name: str, text: str, kind: type[int] | type[float]) -> float:
    try:
        return kind(text)
    except ValueError:
        raise ValueError(f"radio URL {url!r}: {name}={text!r} is not a {kind.__name__}") from None


def integer(url: str, name: str, text: str) -> int:
    return int(number(url, name, text, int))


def host_port(url: str, parts: SplitResult, default_host: str | None) -> tuple[str, int]:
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
