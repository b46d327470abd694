"""The radio interface: broadcast frames, receive frames, nothing else."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from dataclasses import dataclass, field
from typing import Protocol, runtime_checkable


class RadioError(Exception):
    """The radio cannot send (frame too large, port lost, closed)."""


@dataclass
class RadioStats:
    """Counters every radio keeps."""

    frames_sent: int = 0
    frames_received: int = 0
    send_failures: int = 0
    dropped_by_reason: dict[str, int] = field(default_factory=dict)

    def drop(self, reason: str) -> None:
        self.dropped_by_reason[reason] = self.dropped_by_reason.get(reason, 0) + 1


@runtime_checkable
class Radio(Protocol):
    """A broadcast radio. ``frames()`` yields received payloads (bytes) until closed.

    A radio never delivers a node's own frames back to it.
    """

    max_frame_bytes: int
    stats: RadioStats

    @property
    def healthy(self) -> bool:
        """False once the radio can no longer send or receive (e.g. serial port lost)."""
        ...

    async def open(self) -> None: ...

    async def send(self, frame: bytes) -> None:
        """Broadcast one frame; raises RadioError if it is larger than max_frame_bytes."""

    def frames(self) -> AsyncIterator[bytes]: ...

    async def close(self) -> None: ...


async def frames_until_closed(queue: asyncio.Queue[bytes | None]) -> AsyncIterator[bytes]:
    """Yield the frames put on ``queue`` until the ``None`` a radio puts there on close
    (put back, so that any other reader of the same radio ends too)."""
    while True:
        frame = await queue.get()
        if frame is None:
            queue.put_nowait(None)
            return
        yield frame
