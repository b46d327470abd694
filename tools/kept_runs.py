"""What the table tools share: the kept runs of a sweep, and how a number is printed."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any


def setups(out: Path) -> Iterator[tuple[Path, list[Path], list[dict[str, Any]]]]:
    """Per setup of a sweep run with ``--keep-runs`` (``OUT/runs/<setup>/seed_<n>/``), in
    name order: its folder, its ``metrics.json`` files and their documents; setups with no
    finished run are left out."""
    for setup in sorted(p for p in (out / "runs").iterdir() if p.is_dir()):
        files = sorted(setup.glob("seed_*/metrics.json"))
        if files:
            yield setup, files, [json.loads(m.read_text()) for m in files]


def mean(xs: list[float]) -> float | None:
    """The mean, or None of nothing."""
    return math.fsum(xs) / len(xs) if xs else None


def fmt(x: float | None, digits: int) -> str:
    """``x`` to ``digits`` places; an em dash for None."""
    return "—" if x is None else f"{x:.{digits}f}"
