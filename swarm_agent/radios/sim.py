"""The simulator's radio: a ``Radio`` on the in-process medium of a ``SimWorld``.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import AsyncIterator
from typing import Protocol

from swarm_agent.radios.base import RadioError, RadioStats

#: Frames a radio buffers for a slow reader before dropping the oldest.
RX_QUEUE_FRAMES = 1024


class SimMedium(Protocol):
    """What a ``SimRadio`` needs from its world."""

    def radio_opened(self, i: int) -> None: ...

    def radio_closed(self, i: int) -> None: ...

    def radio_alive(self, i: int) -> bool: ...

    def broadcast(self, sender: int, frame: bytes) -> None: ...


class SimRadio:
    """Radio ``index`` of a simulated world, behind the ``Radio`` protocol."""

    max_frame_bytes: int = 100

    def __init__(self, medium: SimMedium, index: int) -> None:
        self._medium = medium
        self._i = index
        self.stats = RadioStats()
        self._open = False
        self._closed = False
        self._queue: deque[bytes] = deque()
        self._waiter: asyncio.Future[None] | None = None

    @property
    def healthy(self) -> bool:
        return self._open and not self._closed and self._medium.radio_alive(self._i)

    async def open(self) -> None:
        if self._closed:
            raise RadioError(f"sim radio {self._i}: closed, cannot reopen")
        self._open = True
        self._medium.radio_opened(self._i)

    async def send(self, frame: bytes) -> None:
        if not isinstance(frame, bytes | bytearray | memoryview):
            raise RadioError(
                f"sim radio {self._i}: a frame must be bytes, got {type(frame).__name__}"
            )
        data = bytes(frame)
        if len(data) > self.max_frame_bytes:
            self.stats.send_failures += 1
            raise RadioError(
                f"sim radio {self._i}: frame of {len(data)} bytes exceeds "
                f"max_frame_bytes {self.max_frame_bytes}"
            )
        if not self._open or self._closed:
            self.stats.send_failures += 1
            raise RadioError(f"sim radio {self._i}: not open")
        if not self._medium.radio_alive(self._i):
            self.stats.send_failures += 1
            raise RadioError(f"sim radio {self._i}: radio lost")
        self.stats.frames_sent += 1
        self._medium.broadcast(self._i, data)

    def push(self, frame: bytes) -> bool:
        """Hand a frame from the medium to this radio; False if it could not take it."""
        if not self._open or self._closed or not self._medium.radio_alive(self._i):
            return False
        if len(self._queue) >= RX_QUEUE_FRAMES:
            self._queue.popleft()
            self.stats.drop("rx_overflow")
        self._queue.append(frame)
        self.stats.frames_received += 1
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)
        return True

    def frames(self) -> AsyncIterator[bytes]:
        return self._frames()

    async def _frames(self) -> AsyncIterator[bytes]:
        while True:
            while self._queue:
                yield self._queue.popleft()
            if self._closed:
                return
            self._waiter = asyncio.get_running_loop().create_future()
            try:
                await self._waiter
            finally:
                self._waiter = None

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._open = False
        self._queue.clear()
        self._medium.radio_closed(self._i)
        waiter = self._waiter
        if waiter is not None and not waiter.done():
            waiter.set_result(None)
