"""`make bench`: every benchmark, printed as numbers (no pass/fail thresholds)."""

from __future__ import annotations

import importlib
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))

BENCHES = [
    "bench_planner",
    "bench_planners",
    "bench_world",
    "bench_sim",
    "bench_fuzz",
    "bench_px4",
]


def main() -> None:
    only = sys.argv[1:]
    for name in BENCHES:
        if only and name not in only:
            continue
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as exc:
            if exc.name == name:
                continue
            raise
        print(f"\n=== {name} ===", flush=True)
        t0 = time.perf_counter()
        mod.main()
        print(f"({name}: {time.perf_counter() - t0:.1f} s)", flush=True)


if __name__ == "__main__":
    main()
