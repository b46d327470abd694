"""A shared IEEE 802.15.4 channel for the simulator's radio medium (issue 11).

More in docs/modules.md."""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import numpy.typing as npt

#: 802.15.4 O-QPSK PHY at 2.4 GHz: 250 kbit/s, 62.5 ksymbol/s.
BIT_RATE_BPS = 250_000.0
SYMBOL_S = 16e-6
#: aUnitBackoffPeriod (20 symbols), CCA duration (8), aTurnaroundTime (12).
UNIT_BACKOFF_S = 20 * SYMBOL_S
CCA_S = 8 * SYMBOL_S
TURNAROUND_S = 12 * SYMBOL_S
#: Preamble 4, SFD 1, PHR 1.
PHY_OVERHEAD_BYTES = 6
#: Frame control 2, sequence 1, destination PAN 2, destination 2 (broadcast), 64-bit
#: source 8, FCS 2.
MAC_OVERHEAD_BYTES = 17
#: aMaxPHYPacketSize: the MAC frame (header, payload, FCS) may not exceed it.
MAX_PSDU_BYTES = 127
#: macMinBE, macMaxBE, macMaxCSMABackoffs (the standard's defaults; XBee RN = 3 is the same).
MAC_MIN_BE = 3
MAC_MAX_BE = 5
MAC_MAX_CSMA_BACKOFFS = 4
#: Longest possible frame on air (aMaxPHYPacketSize + PHY header).
MAX_AIRTIME_S = (MAX_PSDU_BYTES + PHY_OVERHEAD_BYTES) * 8 / BIT_RATE_BPS

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.intp]


def airtime_s(payload_bytes: int) -> float:
    """Time a broadcast frame with ``payload_bytes`` of payload occupies the channel."""
    if not isinstance(payload_bytes, int) or isinstance(payload_bytes, bool) or payload_bytes < 0:
        raise ValueError(f"payload_bytes: expected an integer >= 0, got {payload_bytes!r}")
    if payload_bytes + MAC_OVERHEAD_BYTES > MAX_PSDU_BYTES:
        raise ValueError(
            f"payload_bytes: {payload_bytes} + {MAC_OVERHEAD_BYTES} bytes of MAC framing "
            f"exceed the 802.15.4 maximum of {MAX_PSDU_BYTES}"
        )
    return (PHY_OVERHEAD_BYTES + MAC_OVERHEAD_BYTES + payload_bytes) * 8 / BIT_RATE_BPS


@dataclass
class ChannelStats:
    """What the shared channel did over a run."""

    frames: int = 0
    """Frames handed to a radio's MAC."""
    transmitted: int = 0
    """Frames that went on air."""
    cca_busy: int = 0
    """Clear-channel assessments that found the channel busy (each is one back-off)."""
    lost_cca: int = 0
    """Frames dropped after macMaxCSMABackoffs + 1 busy CCAs (never sent)."""
    lost_collision: int = 0
    """Frame copies the distance model would have delivered, lost to an overlapping frame."""
    lost_half_duplex: int = 0
    """Frame copies lost because the receiver was transmitting at the time."""
    airtime_s: float = 0.0
    """Sum of all frames' time on air (the offered load, seconds)."""
    busy_s: float = 0.0
    """Time at least one frame was on air somewhere (the union of the frames' airtimes)."""
    busy_by_second: dict[int, float] = field(default_factory=dict)
    """``busy_s`` per whole second of loop time."""
    access_delay_sum_s: float = 0.0
    """Sum over transmitted frames of the time from the MAC's hand-over to going on air."""
    access_delay_max_s: float = 0.0

    def report(self, duration_s: float) -> dict[str, Any]:
        """The ``radio`` keys of ``metrics.json`` for a run of ``duration_s``."""
        share = self.busy_s / duration_s if duration_s > 0 else 0.0
        peak = max(self.busy_by_second.values(), default=0.0)
        mean_delay = self.access_delay_sum_s / self.transmitted if self.transmitted else 0.0
        return {
            "channel_busy_share": round(share, 6),
            "channel_busy_peak_share": round(peak, 6),
            "airtime_share": round(self.airtime_s / duration_s if duration_s > 0 else 0.0, 6),
            "lost_collision": self.lost_collision,
            "lost_half_duplex": self.lost_half_duplex,
            "lost_cca": self.lost_cca,
            "cca_busy": self.cca_busy,
            "transmitted": self.transmitted,
            "access_delay_mean_ms": round(1e3 * mean_delay, 4),
            "access_delay_max_ms": round(1e3 * self.access_delay_max_s, 4),
        }


@dataclass(slots=True)
class _Job:
    """One frame in a radio's MAC."""

    sender: int
    frame: bytes
    receivers: IntArray
    """Radios the distance model lets decode it (before collisions)."""
    rx_delay_s: float
    """Delivery delay after the end of the frame on air."""
    queued_at: float
    backoffs: int = 0
    be: int = MAC_MIN_BE


@dataclass(slots=True)
class _Tx:
    """One frame on air."""

    job: _Job
    pos: FloatArray
    """The sender's position when it went on air."""
    start: float
    end: float


class SharedChannel:
    """One 802.15.4 channel shared by ``n`` radios (module docstring)."""

    def __init__(
        self,
        n: int,
        *,
        now: Callable[[], float],
        call_later: Callable[..., Any],
        positions: Callable[[], FloatArray],
        deliver: Callable[[bytes, list[int]], None],
        rng: np.random.Generator,
        range_m: float = 100.0,
        sense_range_m: float | None = None,
        host_jitter_s: float = 0.02,
    ) -> None:
        if not isinstance(n, int) or n < 1:
            raise ValueError(f"n: expected a radio count >= 1, got {n!r}")
        sense = range_m if sense_range_m is None else sense_range_m
        for name, value in (("range_m", range_m), ("sense_range_m", sense)):
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"{name}: must be a finite distance > 0, got {value!r}")
        if not (math.isfinite(host_jitter_s) and host_jitter_s >= 0):
            raise ValueError(f"host_jitter_s: must be >= 0, got {host_jitter_s!r}")
        self.n = n
        self.range_m = float(range_m)
        self.sense_range_m = float(sense)
        self.host_jitter_s = float(host_jitter_s)
        self.stats = ChannelStats()
        self._now = now
        self._call_later = call_later
        self._positions = positions
        self._deliver = deliver
        self._rng = rng
        self._queues: list[deque[_Job]] = [deque() for _ in range(n)]
        self._air: list[_Tx] = []
        """Frames on air or recently ended (kept while they may overlap a later one)."""
        self._busy_until = -math.inf
        self._range2 = self.range_m**2
        self._sense2 = self.sense_range_m**2

    # -- the sender's MAC ---------------------------------------------------------------
    def submit(self, sender: int, frame: bytes, receivers: IntArray, rx_delay_s: float) -> None:
        """Radio ``sender`` transmits ``frame``; ``receivers`` passed the distance model."""
        self.stats.frames += 1
        job = _Job(sender, frame, receivers, max(0.0, rx_delay_s), self._now())
        queue = self._queues[sender]
        queue.append(job)
        if len(queue) == 1:
            jitter = self._rng.uniform(0.0, self.host_jitter_s) if self.host_jitter_s else 0.0
            self._back_off(job, jitter)

    def _back_off(self, job: _Job, extra_s: float = 0.0) -> None:
        slots = int(self._rng.integers(0, 1 << job.be))
        self._call_later(extra_s + slots * UNIT_BACKOFF_S + CCA_S, self._cca, job)

    def _cca(self, job: _Job) -> None:
        t = self._now()
        me = self._positions()[job.sender]
        for tx in self._air:
            if tx.start < t and tx.end > t - CCA_S and tx.job.sender != job.sender:
                d = tx.pos - me
                if float(d @ d) <= self._sense2:
                    self.stats.cca_busy += 1
                    job.backoffs += 1
                    if job.backoffs > MAC_MAX_CSMA_BACKOFFS:
                        self.stats.lost_cca += 1
                        self._next(job.sender)
                        return
                    job.be = min(job.be + 1, MAC_MAX_BE)
                    self._back_off(job)
                    return
        start = t + TURNAROUND_S
        end = start + airtime_s(len(job.frame))
        tx = _Tx(job, me.copy(), start, end)
        self._air.append(tx)
        self._account(start, end, start - job.queued_at)
        self._call_later(end - t, self._end, tx)

    def _account(self, start: float, end: float, access_delay: float) -> None:
        s = self.stats
        s.transmitted += 1
        s.airtime_s += end - start
        s.access_delay_sum_s += access_delay
        s.access_delay_max_s = max(s.access_delay_max_s, access_delay)
        lo = max(start, self._busy_until)
        if end > lo:
            s.busy_s += end - lo
            # A frame is far shorter than a second: at most two bins.
            second = math.floor(lo)
            cut = min(end, second + 1.0)
            s.busy_by_second[second] = s.busy_by_second.get(second, 0.0) + (cut - lo)
            if end > cut:
                s.busy_by_second[second + 1] = s.busy_by_second.get(second + 1, 0.0) + (end - cut)
        self._busy_until = max(self._busy_until, end)

    def _next(self, sender: int) -> None:
        queue = self._queues[sender]
        queue.popleft()
        if queue:
            self._back_off(queue[0])

    # -- the receivers ------------------------------------------------------------------
    def _end(self, tx: _Tx) -> None:
        t = self._now()
        # Keep only frames that may still overlap one that ends from now on.
        self._air = [o for o in self._air if o.end > t - MAX_AIRTIME_S]
        receivers = tx.job.receivers
        if receivers.size:
            keep = np.ones(receivers.size, dtype=np.bool_)
            pos = None
            for o in self._air:
                if o is tx or not (o.start < tx.end and o.end > tx.start):
                    continue
                talking = receivers == o.job.sender
                if talking.any():
                    self.stats.lost_half_duplex += int(np.count_nonzero(keep & talking))
                    keep &= ~talking
                if pos is None:
                    pos = self._positions()[receivers]
                diff = pos - o.pos
                hit = np.einsum("ij,ij->i", diff, diff) <= self._range2
                self.stats.lost_collision += int(np.count_nonzero(keep & hit))
                keep &= ~hit
            if not keep.all():
                receivers = receivers[keep]
        if receivers.size:
            if tx.job.rx_delay_s > 0:
                self._call_later(tx.job.rx_delay_s, self._deliver, tx.job.frame, receivers.tolist())
            else:
                self._deliver(tx.job.frame, receivers.tolist())
        self._next(tx.job.sender)
