"""Eight UAVs over real MAVLink on one machine: ``swarm-agent sitl`` flies the 8-UAV
circle swap with every UAV its own agent process and its own ``autopilot-sim`` process
(16 processes). Measured here: ≈ 55–60 s wall, ≈ 18.3 Hz at every autopilot, p99
interval ≈ 70 ms, ≈ 4.5 % of a core per agent (a loaded 2-core machine)."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
CIRCLE8 = ROOT / "scenarios" / "extra" / "circle8_v2_r10.toml"


@pytest.mark.sitl
async def test_eight_uavs_swap_a_circle_over_real_mavlink(tmp_path: Path) -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "swarm_agent",
        "sitl",
        str(CIRCLE8),
        "--out",
        str(tmp_path),
        "--fast",
        "--no-figures",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        stdout, stderr = await asyncio.wait_for(proc.communicate(), 300.0)
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    assert proc.returncode == 0, stderr.decode()[-2000:]
    m = json.loads((tmp_path / "metrics.json").read_text())
    print(f"\ncircle8: {stdout.decode().strip()}")
    assert m["all_reached"] is True and m["alarms"] == {} and m["timed_out"] is False
    assert m["safety_violations"] == 0 and m["min_distance_m"] >= 5.0
    assert len(m["uavs"]) == 8 and all(u["reached_goal"] for u in m["uavs"])
    assert set(m["setpoint_stats"]) == {str(k) for k in range(1, 9)}
    for uav, st in m["setpoint_stats"].items():
        # The stream's functional contract at every autopilot, with room for a loaded CI
        # machine running 16 processes on its cores: well above PX4's 2 Hz offboard
        # minimum and no gap as long as its offboard-loss timeout (the ≥ 19 Hz, p99 ≤
        # 100 ms load target of 16 UAVs is measured by bench/, not asserted here).
        assert st["rate_hz"] >= 5.0 and st["interval_p99_ms"] <= 300.0, (uav, st)
        assert st["gaps"] == 0 and st["duration_s"] > 20.0
    assert all(cpu is not None and cpu > 0 for cpu in m["agent_cpu_s"].values())
