"""What an agent (or the base station) does about a hostile network: junk is dropped
before any cryptography, and refused frames are summed up, not logged one by one.

More in docs/modules.md."""

from __future__ import annotations

from collections import Counter
from typing import Any

from swarm_agent.core import messages as msg
from swarm_agent.radios.base import FrameFilter, Radio, RadioStats

#: At most one rejected-frames summary per this many seconds.
SUMMARY_PERIOD_S = 1.0
#: Senders named in a summary.
TOP_SOURCES = 3
#: Distinct senders counted per summary period (a flood with random sender ids must not
#: grow the tally without bound); the rest count as "other".
MAX_TRACKED_SOURCES = 256
#: Radio drops that are not news.
_QUIET_DROPS = frozenset({"own"})
#: Radio counters that count something other than frames (reported, not summed).
_NOT_FRAMES = frozenset({"throttled_slices"})

FLEET_FRAME_FILTER = FrameFilter(msg.FRAME_PREFIX, msg.FRAME_SIZES)
"""Magic, format version and the frame lengths of the fleet's messages."""


def install_frame_filter(radio: Radio) -> bool:
    """Give ``radio`` the fleet's frame filter if it takes one (before ``open()``)."""
    if hasattr(radio, "frame_filter") and getattr(radio, "frame_filter", None) is None:
        setattr(radio, "frame_filter", FLEET_FRAME_FILTER)  # noqa: B010 (not in the Protocol)
        return True
    return False


class RejectionSummary:
    """Counts refused frames between summaries; ``summary(now)`` returns the fields of
    one log record (or None when nothing was refused, or the period has not passed)."""

    def __init__(self, verifier: msg.FrameVerifier, stats: RadioStats, start_s: float) -> None:
        self._verifier = verifier
        self._stats = stats
        self._last_s = start_s
        self._rejected = dict(verifier.counts)
        self._dropped = dict(stats.dropped_by_reason)
        self._kernel = stats.kernel_dropped or 0
        self._sources: Counter[str] = Counter()
        self.summaries = 0
        self.total_refused = 0

    def note(self, rejected: msg.Rejected) -> None:
        """A frame the verifier refused (its reason is counted by the verifier)."""
        key = "?" if rejected.sender_id is None else str(rejected.sender_id)
        if key in self._sources or len(self._sources) < MAX_TRACKED_SOURCES:
            self._sources[key] += 1
        else:
            self._sources["other"] += 1

    def summary(self, now_s: float) -> dict[str, Any] | None:
        window = now_s - self._last_s
        if window < SUMMARY_PERIOD_S:
            return None
        counts = self._verifier.counts
        rejected = {r: n - self._rejected.get(r, 0) for r, n in counts.items()}
        rejected = {r: n for r, n in rejected.items() if n > 0}
        drops = self._stats.dropped_by_reason
        dropped = {
            r: n - self._dropped.get(r, 0) for r, n in drops.items() if r not in _QUIET_DROPS
        }
        dropped = {r: n for r, n in dropped.items() if n > 0}
        kernel_now = self._stats.kernel_dropped
        kernel = (kernel_now - self._kernel) if kernel_now is not None else 0
        self._last_s = now_s
        self._rejected = dict(counts)
        self._dropped = dict(drops)
        self._kernel = kernel_now or 0
        sources = self._sources.most_common(TOP_SOURCES)
        self._sources = Counter()
        total = (
            sum(rejected.values())
            + sum(n for r, n in dropped.items() if r not in _NOT_FRAMES)
            + max(kernel, 0)
        )
        if total == 0 and not dropped:
            return None
        self.summaries += 1
        self.total_refused += total
        fields: dict[str, Any] = {
            "window_s": round(window, 3),
            "refused": total,
            "rate_per_s": round(total / window, 1),
            "rejected": rejected,
            "radio_dropped": dropped,
            "top_senders": [[s, n] for s, n in sources],
        }
        if kernel_now is not None:
            fields["kernel_dropped"] = kernel
        return fields
