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
    kernel_dropped: int | None = None
    """Datagrams the operating system dropped before we read them (a full receive
    buffer, or the frame filter in the kernel), where it says (Linux ``SO_RXQ_OVFL``);
    None where it cannot be read."""

    def drop(self, reason: str, n: int = 1) -> None:
        self.dropped_by_reason[reason] = self.dropped_by_reason.get(reason, 0) + n


@dataclass(frozen=True, slots=True)
class FrameFilter:
    """What a frame of the fleet looks like from outside, before any cryptography: its
    first bytes (magic, format version) and its possible lengths. A radio that is given
    one (``radio.frame_filter = ...`` before ``open()``, where the radio has that
    attribute) drops anything else as early as it can — in the kernel where it can
    (UDP on Linux) — and counts it under ``dropped_by_reason["filtered"]``."""

    prefix: bytes
    lengths: frozenset[int]

    def __post_init__(self) -> None:
        if not self.lengths or min(self.lengths) < len(self.prefix):
            raise ValueError("FrameFilter: lengths must be given and not shorter than prefix")

    def passes(self, frame: bytes) -> bool:
        return len(frame) in self.lengths and frame.startswith(self.prefix)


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
