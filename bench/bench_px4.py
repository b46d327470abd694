"""PX4 SITL (SIH) flown by ``swarm-agent sitl --autopilot px4 --fast``: cruise speed,
mission times, safety and CPU, measured (numbers, no pass/fail thresholds).

Modes (``.venv/bin/python bench/bench_px4.py MODE [N] [NAME=VALUE ...]``; the extra
``NAME=VALUE`` go to PX4 as ``--param``):

- ``speed N``: one UAV, 60 m straight, nothing around; cruise speed = median ground
  speed while 15–45 m along the line (away from the acceleration and the arrival),
  beside ``max_speed_mps``.
- ``ca2 N`` / ``ca4 N``: N consecutive runs of the scenario; per run every UAV's
  mission time, the closest pair, pairs under the safety distance, alarms, autopilot
  faults, CPU per agent and per PX4 instance (% of one core over the process's life).

Needs a PX4 build (``$SWARM_AGENT_PX4_BUILD``); says so and returns without one.
``make bench`` runs ``speed 1`` only.
"""

from __future__ import annotations

import csv
import json
import statistics
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import Any

from swarm_agent.sitl.px4 import px4_unavailable_reason

ROOT = Path(__file__).resolve().parent.parent
SOLO = """name = "solo"
description = "1 UAV, 60 m straight north, nothing around"
duration_limit_s = 90

[defaults]
max_speed_mps = {speed}
reaction_distance_m = 10.0
safety_distance_m = 5.0

[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[60.0, 0.0]]
"""


def sitl(scenario: Path, out: Path, params: list[str]) -> dict[str, Any]:
    argv = [sys.executable, "-m", "swarm_agent", "sitl", str(scenario), "--out", str(out)]
    argv += ["--autopilot", "px4", "--fast", "--no-figures"]
    for p in params:
        argv += ["--param", p]
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=600)
    if proc.returncode != 0 and not (out / "metrics.json").exists():
        return {"error": proc.stderr.strip().splitlines()[-1:] or [f"exit {proc.returncode}"]}
    return dict(json.loads((out / "metrics.json").read_text()))


def cruise_speed(out: Path, lo_m: float = 15.0, hi_m: float = 45.0) -> float | None:
    speeds = []
    with (out / "trajectory.csv").open() as fh:
        for row in csv.DictReader(fh):
            if row["state"] == "FLYING" and lo_m <= float(row["north_m"]) <= hi_m:
                speeds.append(float(row["speed_mps"]))
    return statistics.median(speeds) if speeds else None


def speed(n: int, params: list[str], max_speed: float = 2.0) -> None:
    with tempfile.TemporaryDirectory(prefix="bench-px4-") as tmp:
        scenario = Path(tmp) / "solo.toml"
        scenario.write_text(SOLO.format(speed=max_speed))
        for k in range(n):
            out = Path(tmp) / f"solo{k}"
            m = sitl(scenario, out, params)
            if "error" in m:
                print(f"run {k + 1}: failed: {m['error']}")
                continue
            v = cruise_speed(out)
            t = m["uavs"][0]["mission_time_s"]
            share = f"{100 * v / max_speed:.1f} %" if v is not None else "-"
            print(
                f"run {k + 1}: cruise {v:.3f} m/s = {share} of {max_speed:g} m/s, "
                f"mission time {t} s (60 m at {max_speed:g} m/s: {60 / max_speed:.1f} s), "
                f"faults {m.get('autopilot_faults') or '{}'}"
            )


def scenario_runs(name: str, n: int, params: list[str]) -> None:
    scenario = ROOT / "scenarios" / f"{name}.toml"
    rows = []
    tmp = tempfile.mkdtemp(prefix=f"bench-px4-{name}-")  # kept: the runs' logs
    print(f"outputs in {tmp}", flush=True)
    for k in range(n):
        m = sitl(scenario, Path(tmp) / f"run{k}", params)
        if "error" in m:
            print(f"run {k + 1}: failed: {m['error']}", flush=True)
            rows.append({"ok": False})
            continue
        times = [u["mission_time_s"] for u in m["uavs"]]
        ok = bool(m["all_reached"]) and m["safety_violations"] == 0 and not m["alarms"]
        row = {
            "ok": ok,
            "times": times,
            "min_d": m["min_distance_m"],
            "agent_cpu": list((m.get("agent_cpu_pct") or {}).values()),
            "px4_cpu": list((m.get("autopilot_cpu_pct") or {}).values()),
        }
        rows.append(row)
        print(
            f"run {k + 1}: {'ok' if ok else 'FAILED'} mission times {times} s, "
            f"closest {m['min_distance_m']:.2f} m, pairs under safety "
            f"{m['safety_violations']}, alarms {m['alarms'] or '{}'}, autopilot faults "
            f"{m.get('autopilot_faults') or '{}'}, CPU % agents {row['agent_cpu']} "
            f"PX4 {row['px4_cpu']}",
            flush=True,
        )
    good = [r for r in rows if r.get("times")]
    print(f"{name}: {sum(r['ok'] for r in rows)}/{n} runs with every UAV at its goal, no pair")
    print("  under the safety distance and no alarm")
    if good:
        times = [t for r in good for t in r["times"] if t is not None]
        cpu_a = [c for r in good for c in r["agent_cpu"] if c is not None]
        cpu_p = [c for r in good for c in r["px4_cpu"] if c is not None]
        print(
            f"  mission time mean {statistics.mean(times):.2f} s, worst {max(times):.2f} s; "
            f"closest pair worst {min(r['min_d'] for r in good):.2f} m; CPU % of a core: "
            f"agent mean {statistics.mean(cpu_a):.1f} (max {max(cpu_a):.1f}), PX4 instance "
            f"mean {statistics.mean(cpu_p):.1f} (max {max(cpu_p):.1f})"
        )


def main() -> None:
    """``make bench``: one cruise-speed run."""
    run(["speed", "1"])


def run(argv: list[str]) -> None:
    args = list(argv)
    reason = px4_unavailable_reason()
    if reason is not None:
        print(f"skipped: {reason}")
        return
    mode = args.pop(0) if args and "=" not in args[0] else "speed"
    n = int(args.pop(0)) if args and args[0].isdigit() else 1
    params = [a for a in args if "=" in a]
    if mode == "speed":
        speed(n, params)
    elif mode in ("ca2", "ca4"):
        scenario_runs(mode, n, params)
    else:
        raise SystemExit(f"unknown mode {mode!r} (speed, ca2, ca4)")


if __name__ == "__main__":
    run(sys.argv[1:])
