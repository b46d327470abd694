"""The listening side of ``base watch``: authenticated, read-only (it never sends),
feeding a ``SwarmView`` and a JSON-lines log."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import IO, Any

from swarm_agent.core import messages as msg
from swarm_agent.radios.base import Radio
from swarm_agent.watch.view import SwarmView

#: Format of the watch log (``watch_start`` record's ``format``).
LOG_FORMAT = "swarm-agent watch v1"


class WatchLog:
    """Append-only JSON-lines file: one record per line, flushed as written."""

    def __init__(self, path: Path) -> None:
        self.path = path
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            self._f: IO[str] | None = path.open("a", encoding="utf-8")
        except OSError as exc:
            raise ValueError(f"--log {path}: cannot open for writing: {exc.strerror}") from None
        self.records = 0

    def write(self, record: Mapping[str, Any]) -> None:
        if self._f is None:
            return
        self._f.write(json.dumps(record, separators=(",", ":")) + "\n")
        self._f.flush()
        self.records += 1

    def close(self) -> None:
        if self._f is None:
            return
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()
        self._f = None


def start_record(view: SwarmView, now_s: float, **extra: Any) -> dict[str, Any]:
    """The log's first record: what the report needs to know about the listener."""
    o = view.origin
    return {
        "event": "watch_start",
        "format": LOG_FORMAT,
        "ts": round(now_s, 4),
        "origin": None if o is None else [o.lat_deg, o.lon_deg, o.alt_amsl_m],
        "origin_source": view.origin_source,
        "safety_distance_m": view.safety_distance_m,
        "min_flock_distance_m": view.min_flock_distance_m,
        "comm_period_s": view.comm_period_s,
        **extra,
    }


async def listen(
    radio: Radio,
    keyring: msg.Keyring,
    view: SwarmView,
    *,
    wall: Callable[[], float],
    log: WatchLog | None = None,
) -> None:
    """Hear ``radio`` until it closes: FLOCAMs go into ``view`` (and ``log``), service
    commands someone else sent are logged, rejected frames are counted."""
    verifier = msg.FrameVerifier(keyring)
    origin_logged = view.origin is not None
    async for frame in radio.frames():
        now = wall()
        m = verifier.accept(frame, now)
        if isinstance(m, msg.Flocam):
            heard = view.hear(m, now)
            if log is not None:
                if not origin_logged and view.origin is not None:
                    o = view.origin
                    log.write(
                        {
                            "event": "origin",
                            "ts": round(now, 4),
                            "origin": [o.lat_deg, o.lon_deg, o.alt_amsl_m],
                            "origin_source": view.origin_source,
                        }
                    )
                    origin_logged = True
                log.write(heard.record())
        elif isinstance(m, msg.Service):
            view.commands.append((now, m.command.name, m.target_id))
            if log is not None:
                log.write(
                    {
                        "event": "service",
                        "ts": round(now, 4),
                        "sender": m.sender_id,
                        "command": m.command.name,
                        "target": m.target_id,
                    }
                )
        else:
            view.reject(m.reason)
