"""Agent logs: structlog JSON lines to a per-UAV file, readable console output.

More in docs/modules.md."""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable, MutableMapping
from pathlib import Path
from typing import IO, Any

import structlog


class JsonlSink:
    """Appends JSON lines to a file; flushes at most every ``flush_interval_s``
    (by the injected clock) and on demand; ``sync()`` also fsyncs (ALARM, exit).

    Records wait in memory as whole lines and reach the file in one ``os.write`` per
    flush, never split by a buffer boundary; so a SIGKILLed process leaves every
    record written up to its last flush, and no torn last line (flushed data is in
    the kernel's page cache, which survives the process).
    """

    #: Flush early when this many bytes wait (bounds memory and the loss on a kill).
    MAX_PENDING_BYTES = 256 * 1024

    def __init__(self, path: Path, clock: Callable[[], float], flush_interval_s: float = 1.0):
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        self._fd: int | None = os.open(path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666)
        self._clock = clock
        self._interval = flush_interval_s
        self._last_flush = clock()
        self._pending: list[str] = []
        self._pending_bytes = 0

    def write(self, record: MutableMapping[str, Any]) -> None:
        if self._fd is None:
            return
        # One string per record: the newline is never separated from its record.
        line = json.dumps(record, separators=(",", ":"), default=_json_default) + "\n"
        self._pending.append(line)
        self._pending_bytes += len(line)
        now = self._clock()
        if (
            now - self._last_flush >= self._interval
            or self._pending_bytes >= self.MAX_PENDING_BYTES
        ):
            self.flush()
            self._last_flush = now

    def flush(self) -> None:
        """Hand the waiting lines to the kernel (one write; retried if short)."""
        if self._fd is None or not self._pending:
            return
        data = memoryview("".join(self._pending).encode("utf-8"))
        self._pending.clear()
        self._pending_bytes = 0
        while data:
            data = data[os.write(self._fd, data) :]

    def sync(self) -> None:
        if self._fd is not None:
            self.flush()
            os.fsync(self._fd)

    def close(self) -> None:
        if self._fd is not None:
            try:
                self.sync()
            finally:
                os.close(self._fd)
                self._fd = None


def _json_default(obj: Any) -> Any:
    if hasattr(obj, "tolist"):
        return obj.tolist()
    if isinstance(obj, tuple | set | frozenset):
        return list(obj)
    if hasattr(obj, "name") and hasattr(obj, "value"):
        return obj.name
    return repr(obj)


# Console shows only what a person watching needs; the file gets everything.
CONSOLE_EVENTS = frozenset(
    {"state", "alarm", "agent_start", "agent_stop", "command", "goal", "radio_stats", "error"}
)


class AgentLog:
    """The logger of one agent: ``log.info(event, **fields)``."""

    def __init__(
        self,
        uav_id: int,
        state: Callable[[], str],
        clock: Callable[[], float],
        wall: Callable[[], float],
        sink: JsonlSink | None,
        console: bool = False,
        console_stream: IO[str] | None = None,
    ):
        self.sink = sink
        self._uav_id = uav_id
        self._state = state
        self._clock = clock
        self._wall = wall
        self._console = console
        self._renderer = structlog.dev.ConsoleRenderer(colors=False)
        self._console_stream = console_stream or sys.stderr

    @property
    def enabled(self) -> bool:
        """False when records go nowhere (callers may skip building them)."""
        return self.sink is not None or self._console

    def _emit(self, level: str, event: str, fields: dict[str, Any]) -> None:
        if self.sink is None and not (
            self._console and (event in CONSOLE_EVENTS or level in ("warning", "error"))
        ):
            return
        record: dict[str, Any] = {
            "event": event,
            "level": level,
            "uav": self._uav_id,
            "state": self._state(),
            "t": round(self._clock(), 4),
            "ts": round(self._wall(), 4),
        }
        record.update(fields)
        if self.sink is not None:
            self.sink.write(record)
        if self._console and (event in CONSOLE_EVENTS or level in ("warning", "error")):
            line = self._renderer(None, level, dict(record))
            print(line, file=self._console_stream, flush=True)

    def debug(self, event: str, **fields: Any) -> None:
        self._emit("debug", event, fields)

    def info(self, event: str, **fields: Any) -> None:
        self._emit("info", event, fields)

    def warning(self, event: str, **fields: Any) -> None:
        self._emit("warning", event, fields)

    def error(self, event: str, **fields: Any) -> None:
        self._emit("error", event, fields)

    def sync(self) -> None:
        if self.sink is not None:
            self.sink.sync()

    def close(self) -> None:
        if self.sink is not None:
            self.sink.close()
