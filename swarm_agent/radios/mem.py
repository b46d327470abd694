"""In-process radio for the simulator and tests: every ``MemoryRadio`` on one
``MemoryMedium`` hears every other one's broadcasts.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import random
from collections.abc import AsyncIterator, Callable
from urllib.parse import urlsplit

from swarm_agent.radios.base import RadioError, RadioStats, frames_until_closed
from swarm_agent.radios.url import integer, number, query

#: The URL schemes this driver opens (``open_url``).
SCHEMES = ("mem",)

DEFAULT_MAX_FRAME_BYTES = 100
"""As an XBee 802.15.4 frame, so the simulated fleet meets the real limit."""
DEFAULT_QUEUE_FRAMES = 256


class MemoryMedium:
    """The shared channel. Counters in ``counts``: delivered, lost, overflow."""

    def __init__(
        self,
        *,
        loss: float = 0.0,
        latency_s: float = 0.0,
        seed: int | None = 0,
        rng: random.Random | None = None,
        loss_fn: Callable[[int, int], float] | None = None,
        max_frame_bytes: int = DEFAULT_MAX_FRAME_BYTES,
        queue_frames: int = DEFAULT_QUEUE_FRAMES,
    ) -> None:
        if not 0.0 <= loss <= 1.0:
            raise ValueError(f"loss must be a probability 0..1, got {loss}")
        if not 0.0 <= latency_s < float("inf"):
            raise ValueError(f"latency_s must be finite and >= 0, got {latency_s}")
        if max_frame_bytes < 1 or queue_frames < 1:
            raise ValueError("max_frame_bytes and queue_frames must be positive")
        self.loss = loss
        self.latency_s = latency_s
        self.loss_fn = loss_fn
        self.rng = rng if rng is not None else random.Random(seed)
        self.max_frame_bytes = max_frame_bytes
        self.queue_frames = queue_frames
        self._radios: list[MemoryRadio] = []
        self.counts: dict[str, int] = {"delivered": 0, "lost": 0, "overflow": 0}

    @property
    def radios(self) -> tuple[MemoryRadio, ...]:
        """The radios currently open on this medium."""
        return tuple(self._radios)

    def _attach(self, radio: MemoryRadio) -> None:
        if radio not in self._radios:
            self._radios.append(radio)

    def _detach(self, radio: MemoryRadio) -> None:
        if radio in self._radios:
            self._radios.remove(radio)

    def _broadcast(self, sender: MemoryRadio, frame: bytes) -> None:
        loop = asyncio.get_running_loop() if self.latency_s > 0 else None
        for r in list(self._radios):
            if r is sender or r.node_id == sender.node_id:
                continue
            p = self.loss_fn(sender.node_id, r.node_id) if self.loss_fn else self.loss
            # Draw even when p is 0 so adding loss elsewhere does not reshuffle the rest.
            if self.rng.random() < p:
                self.counts["lost"] += 1
                continue
            if loop is None:
                self._deliver(r, frame)
            else:
                loop.call_later(self.latency_s, self._deliver, r, frame)

    def _deliver(self, r: MemoryRadio, frame: bytes) -> None:
        if r.closed:
            return
        if r._queue.qsize() >= self.queue_frames:
            self.counts["overflow"] += 1
            r.stats.drop("overflow")
            return
        self.counts["delivered"] += 1
        r.stats.frames_received += 1
        r._queue.put_nowait(frame)


class MemoryRadio:
    """A node on a ``MemoryMedium``. Never hears frames of its own ``node_id``."""

    def __init__(self, medium: MemoryMedium, node_id: int) -> None:
        self.medium = medium
        self.node_id = node_id
        self.max_frame_bytes = medium.max_frame_bytes
        self.stats = RadioStats()
        self._queue: asyncio.Queue[bytes | None] = asyncio.Queue()
        self._opened = False
        self.closed = False

    def __repr__(self) -> str:
        return f"MemoryRadio(node_id={self.node_id})"

    @property
    def healthy(self) -> bool:
        return self._opened and not self.closed

    async def open(self) -> None:
        if self.closed:
            raise RadioError("memory radio is closed; create a new one")
        self._opened = True
        self.medium._attach(self)

    async def send(self, frame: bytes) -> None:
        if not self.healthy:
            self.stats.send_failures += 1
            raise RadioError("memory radio is not open" if not self.closed else "radio closed")
        if len(frame) > self.max_frame_bytes:
            self.stats.send_failures += 1
            raise RadioError(f"frame of {len(frame)} bytes exceeds {self.max_frame_bytes}")
        self.stats.frames_sent += 1
        self.medium._broadcast(self, bytes(frame))

    def frames(self) -> AsyncIterator[bytes]:
        """Received frames, in order, until ``close()``."""
        return frames_until_closed(self._queue)

    async def close(self) -> None:
        if self.closed:
            return
        self.closed = True
        self.medium._detach(self)
        self._queue.put_nowait(None)


def open_url(
    url: str, *, node_id: int, mem_media: dict[str, MemoryMedium] | None = None
) -> MemoryRadio:
    """``mem://NAME[?loss=P&latency=S&seed=N]``: a radio on the medium NAME of
    ``mem_media`` (created on first use with the given options; later URLs naming the same
    medium must not set options)."""
    parts = urlsplit(url)
    name = parts.netloc
    if not name or parts.path not in ("", "/"):
        raise ValueError(f"radio URL {url!r}: expected mem://NAME")
    if mem_media is None:
        raise ValueError(
            f"radio URL {url!r}: mem:// radios only exist inside one process "
            "(the simulator); use udp-broadcast:// or xbee:// here"
        )
    q = query(url, parts, ("loss", "latency", "seed"))
    medium = mem_media.get(name)
    if medium is None:
        medium = MemoryMedium(
            loss=number(url, "loss", q.get("loss", "0"), float),
            latency_s=number(url, "latency", q.get("latency", "0"), float),
            seed=integer(url, "seed", q.get("seed", "0")),
        )
        mem_media[name] = medium
    elif q:
        raise ValueError(
            f"radio URL {url!r}: medium {name!r} already exists; set its options only once"
        )
    return MemoryRadio(medium, node_id)
