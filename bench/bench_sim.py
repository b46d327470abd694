"""Real-time factor of the built-in simulator with full agents (every UAV a real ``Agent``).

Rows:

- ``circleN``: N UAVs evenly spaced on a circle (10 m apart, radius at least 20 m),
  each flying to the antipode, measured GPS, XBee loss model. 4 and 16 UAVs fly the
  whole mission; 100 and 1000 are cut off by the scenario's duration limit (then the
  agents land, which is simulated too). RTF = simulated seconds / wall second.
- ``ca4``: ``scenarios/ca4.toml``, seed 0.

Rows of up to 16 UAVs report the fastest of three runs.
- A per-component profile (cProfile, tottime grouped by module) of the 4- and
  100-UAV rows, run separately so it does not slow the timed rows.
- The chapter-5 grid (``scenarios/grids/chapter5.toml``) with three repetitions on
  all cores, extrapolated to the 30 repetitions of the real sweep: an *estimate* (one
  repetition alone overestimates: its longest runs finish one by one at the end, with a
  core idle). The real thing: ``swarm-agent sweep scenarios/grids/chapter5.toml``.

Run: ``.venv/bin/python bench/run.py bench_sim`` (``bench_sim quick`` skips the
1000-UAV row and the sweep).
"""

from __future__ import annotations

import cProfile
import math
import os
import pstats
import sys
import tempfile
import time
from pathlib import Path

from swarm_agent.config.scenario import Scenario, load_scenario, load_scenario_text
from swarm_agent.experiments.runner import SimRun, simulate
from swarm_agent.sim.vloop import run_virtual

ROOT = Path(__file__).resolve().parent.parent
SPACING_M = 10.0
#: (UAVs, duration limit s): small swarms fly the whole crossing, large ones a slice.
ROWS = ((4, 120.0), (16, 180.0), (100, 30.0), (1000, 15.0))
SWEEP_REPEAT = 30
SWEEP_SAMPLE_REPEAT = 3


def circle_scenario(n: int, duration_s: float) -> Scenario:
    """``n`` UAVs on a circle, each to the antipode."""
    radius = max(20.0, n * SPACING_M / (2.0 * math.pi))
    head = f"""
name = "circle{n}"
duration_limit_s = {duration_s}
[defaults]
max_speed_mps = 2.0
reaction_distance_m = 10.0
safety_distance_m = 5.0
comm_period_s = 1.0
[world]
gps = "measured"
packet_loss = "xbee"
"""
    points = []
    for k in range(n):
        a = 2.0 * math.pi * k / n
        start = (round(radius * math.cos(a), 3), round(radius * math.sin(a), 3))
        points.append((k + 1, start, (-start[0], -start[1])))
    body = "".join(
        f"[[uav]]\nid = {i}\nstart = [{s[0]}, {s[1]}]\ngoals = [[{g[0]}, {g[1]}]]\n"
        for i, s, g in points
    )
    return load_scenario_text(head + body, f"circle{n}")


def timed(scenario: Scenario, seed: int = 0, repeat: int = 1) -> tuple[SimRun, float, float]:
    """(run, wall s, CPU s) of a simulated run: the fastest of ``repeat`` (other
    processes on the machine only ever make a run slower)."""
    best: tuple[SimRun, float, float] | None = None
    for _ in range(repeat):
        t0, c0 = time.perf_counter(), time.process_time()
        run = run_virtual(simulate(scenario, seed))
        result = (run, time.perf_counter() - t0, time.process_time() - c0)
        if best is None or result[1] < best[1]:
            best = result
    assert best is not None
    return best


#: Profile buckets: first matching path fragment wins.
BUCKETS = (
    ("physics (sim/models, sim/world)", ("sim/models.py", "sim/world.py")),
    ("sim vehicle + radio", ("sim/vehicle.py", "radios/sim.py")),
    ("agent runtime", ("runtime/",)),
    ("planner + neighbours", ("core/planner.py", "core/neighbour", "core/vec.py", "core/dist")),
    ("codec + HMAC", ("core/messages.py", "hmac", "{built-in method _hashlib")),
    ("geodesy (pymap3d)", ("pymap3d", "core/geo.py")),
    ("recorder + metrics", ("analysis/trajectory.py", "analysis/metrics.py")),
    ("asyncio + event loop", ("asyncio/", "sim/vloop.py", "selectors.py", "_asyncio", "heapq")),
    ("numpy", ("numpy",)),
)


#: Issue 16's targets on 2 cores: real-time factor by UAV count, chapter-5 × 30 wall time.
TARGET_RTF = {4: 500.0, 16: 50.0, 100: 30.0, 1000: 3.0}
TARGET_SWEEP_S = 120.0


def profile_summary(scenario: Scenario) -> str:
    """Share of profiled time per component (profiling roughly doubles the cost)."""
    prof = cProfile.Profile()
    prof.enable()
    run_virtual(simulate(scenario, 0))
    prof.disable()
    stats = pstats.Stats(prof).stats  # type: ignore[attr-defined]
    totals: dict[str, float] = {}
    for (filename, _line, func), (_cc, _nc, tottime, _ct, _callers) in stats.items():
        where = f"{filename} {func}"
        name = next((label for label, keys in BUCKETS if any(k in where for k in keys)), "other")
        totals[name] = totals.get(name, 0.0) + tottime
    total = sum(totals.values()) or 1.0
    parts = sorted(totals.items(), key=lambda kv: -kv[1])
    return ", ".join(f"{name} {100 * t / total:.0f}%" for name, t in parts if t / total >= 0.01)


def sweep_estimate() -> None:
    """Chapter-5 grid × SWEEP_SAMPLE_REPEAT on all cores; extrapolated to ×30."""
    from swarm_agent.experiments.sweep import load_grid, run_sweep

    grid = load_grid(ROOT / "scenarios" / "grids" / "chapter5.toml")
    jobs = os.cpu_count() or 1
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        result = run_sweep(grid, out, repeat=SWEEP_SAMPLE_REPEAT, jobs=jobs, progress=False)
        wall = time.perf_counter() - t0
    runs = result.ran
    print(
        f"chapter-5 grid ×{SWEEP_SAMPLE_REPEAT}: {runs} runs on {jobs} cores in {wall:.1f} s "
        f"({wall / max(runs, 1) * jobs:.2f} s per run per core, {result.failed} failed)"
    )
    total = wall * SWEEP_REPEAT / SWEEP_SAMPLE_REPEAT
    print(
        f"ESTIMATE chapter-5 × {SWEEP_REPEAT}: {total:.0f} s ({total / 60:.1f} min; "
        f"target ≤ {TARGET_SWEEP_S / 60:.0f} min, {total / TARGET_SWEEP_S:.2f}× it)"
    )


def main() -> None:
    quick = "quick" in sys.argv[1:]
    print(
        f"{'row':>10} {'UAVs':>5} {'sim s':>7} {'wall s':>7} {'cpu s':>7} {'RTF':>8} "
        f"{'target':>7} {'of it':>6}"
    )
    rows = [(n, d) for n, d in ROWS if not (quick and n > 100)]
    for n, duration in rows:
        run, wall, cpu = timed(circle_scenario(n, duration), repeat=3 if n <= 16 else 1)
        sim_s = float(run.metrics["simulated_s"])
        target = TARGET_RTF.get(n)
        vs = f"{target:>7.0f} {sim_s / wall / target:>6.2f}" if target else ""
        print(
            f"{'circle' + str(n):>10} {n:>5} {sim_s:>7.1f} {wall:>7.2f} {cpu:>7.2f} "
            f"{sim_s / wall:>8.1f} {vs}",
            flush=True,
        )
    run, wall, cpu = timed(load_scenario(ROOT / "scenarios" / "ca4.toml"), repeat=3)
    sim_s = float(run.metrics["simulated_s"])
    print(f"{'ca4':>10} {4:>5} {sim_s:>7.1f} {wall:>7.2f} {cpu:>7.2f} {sim_s / wall:>8.1f}")
    for n, duration in ((4, 120.0), (100, 30.0)):
        print(f"profile circle{n}: {profile_summary(circle_scenario(n, duration))}", flush=True)
    if not quick:
        sweep_estimate()


if __name__ == "__main__":
    main()
