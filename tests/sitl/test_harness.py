"""The SITL harness: its pure parts (log tails, trajectory resampling, setpoint
statistics, profiles, ports, child processes), the CLI's input checks, and ca2 at 2 m/s
flown through ``swarm-agent sitl`` — real agent and autopilot processes, MAVLink and
the UDP broadcast radio on loopback."""

from __future__ import annotations

import asyncio
import json
import math
import signal
import socket
import sys
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import pytest_asyncio

from swarm_agent.cli import main
from swarm_agent.config.plan import plan_run
from swarm_agent.config.profile import load_profile
from swarm_agent.config.scenario import load_scenario_text
from swarm_agent.core.messages import Keyring
from swarm_agent.runtime.keys import new_key, write_keyfile
from swarm_agent.sitl.harness import (
    FC_PREFIX,
    AgentTrack,
    Child,
    JsonlTail,
    TruthTrack,
    build_trajectory,
    pick_ports,
    port_free,
    profile_document,
    setpoint_stats,
    state_at,
)
from swarm_agent.sitl.px4 import px4_unavailable_reason

ROOT = Path(__file__).resolve().parents[2]
CA2 = ROOT / "scenarios" / "ca2.toml"

# -- pure parts --------------------------------------------------------------------------


def test_jsonl_tail_reads_only_complete_new_lines(tmp_path: Path) -> None:
    path = tmp_path / "log.jsonl"
    tail = JsonlTail(path)
    assert tail.read() == []  # no file yet
    with path.open("w") as fh:
        fh.write('{"a": 1}\n{"b": ')
        fh.flush()
        assert tail.read() == [{"a": 1}]
        fh.write('2}\nnot json\n\n[1, 2]\n{"c": 3}\n')
    assert tail.read() == [{"b": 2}, {"c": 3}]  # torn and non-object lines skipped
    assert tail.read() == []


def test_agent_track_follows_states_goals_and_alarm() -> None:
    track = AgentTrack()
    records: list[dict[str, Any]] = [
        {"event": "agent_start", "state": "IDLE", "t": 1.0},
        {"event": "state", "new": "PREPARING", "t": 1.1, "goal_index": 0},
        {"event": "state", "new": "AT_START", "t": 5.0, "goal_index": 0},
        {"event": "state", "new": "FLYING", "t": 6.0, "goal_index": 0},
        {"event": "state", "new": "FLYING", "t": 9.0, "goal_index": 1, "mission_time_s": 3.0},
        {"event": "telemetry", "state": "FLYING", "t": 9.5},
        {"event": "state", "new": "AT_GOAL", "t": 12.0, "goal_index": 2, "mission_time_s": 6.0},
    ]
    for r in records:
        track.feed(r, n_goals=2)
    assert track.state == "AT_GOAL"
    assert track.reached_goals == 2 and track.mission_time_s == 6.0
    assert [s for _, s in track.transitions] == [
        "PREPARING",
        "AT_START",
        "FLYING",
        "FLYING",
        "AT_GOAL",
    ]
    alarm = AgentTrack()
    alarm.feed({"event": "alarm", "new": "ALARM", "t": 3.0, "reason": "vehicle link lost"}, 1)
    alarm.feed({"event": "agent_stop", "final_state": "ALARM", "t": 4.0}, 1)
    assert alarm.state == "ALARM" and alarm.alarm_reason == "vehicle link lost"
    assert alarm.stop is not None and alarm.reached_goals == 0 and alarm.mission_time_s is None


def test_setpoint_stats() -> None:
    times = [i * 0.05 for i in range(201)]  # 20 Hz for 10 s ...
    times += [10.0 + 1.5 + i * 0.1 for i in range(11)]  # ... a 1.5 s gap, then 10 Hz
    st = setpoint_stats(times)
    assert st["count"] == 212
    assert st["duration_s"] == pytest.approx(12.5)
    assert st["rate_hz"] == pytest.approx(211 / 12.5, abs=0.01)
    assert st["interval_p50_ms"] == pytest.approx(50.0, abs=0.1)
    assert st["interval_max_ms"] == pytest.approx(1500.0, abs=0.1)
    assert st["gaps"] == 1
    assert setpoint_stats([1.0])["rate_hz"] is None


def test_state_at_is_a_step_function() -> None:
    grid = np.array([0.0, 1.0, 1.5, 2.0, 3.0])
    assert state_at(grid, [(1.0, "A"), (2.0, "B")]) == ["IDLE", "A", "A", "B", "B"]
    assert state_at(grid, []) == ["IDLE"] * 5


def _truth(t0: float, n: int, north: float, mode: str = "HOLD") -> TruthTrack:
    tr = TruthTrack()
    for i in range(n):
        tr.feed(
            {
                "kind": "state",
                "t_s": t0 + 0.1 * i,
                "north_m": north + i,
                "east_m": 0.0,
                "down_m": -10.0,
                "vn_mps": 10.0,
                "ve_mps": 0.0,
                "mode": mode if i < n - 2 else "LAND",
            }
        )
    tr.feed({"kind": "setpoint", "t_s": t0})
    tr.feed({"kind": "state", "t_s": t0, "north_m": 99.0})  # not newer: ignored
    return tr


def test_build_trajectory_resamples_and_marks_a_dead_agent() -> None:
    truth = {1: _truth(100.0, 11, 0.0), 2: _truth(100.05, 11, 50.0)}
    agents = {1: AgentTrack(), 2: AgentTrack()}
    agents[1].transitions = [(100.15, "FLYING")]
    agents[2].transitions = [(100.0, "FLYING")]
    traj = build_trajectory([1, 2], truth, agents, {1: None, 2: 100.55})
    assert traj.t_s[0] == 0.0 and traj.t_s[-1] == pytest.approx(1.0)
    assert len(traj.t_s) == 11
    # UAV 2 starts 50 ms later: NaN first, then interpolated halfway between samples.
    assert math.isnan(traj.north_m[0, 1])
    assert traj.north_m[1, 1] == pytest.approx(50.5)
    assert traj.north_m[5, 0] == pytest.approx(5.0)
    states = traj.states()
    assert list(states[:3, 0]) == ["IDLE", "IDLE", "FLYING"]
    # After its agent died, UAV 2's state is its autopilot's flight mode.
    assert states[5, 1] == "FLYING"
    assert states[6, 1] == FC_PREFIX + "HOLD"
    assert states[10, 1] == FC_PREFIX + "LAND"  # the mode of the last sample before
    assert traj.extra["speed_mps"][5, 0] == pytest.approx(10.0)


def test_build_trajectory_does_not_interpolate_across_a_gap_in_the_truth_log() -> None:
    truth = _truth(100.0, 11, 0.0)
    for name in ("t", "values", "modes"):  # samples 3..6 lost: a 0.5 s hole, kept
        getattr(truth, name)[3:7] = []
    held = build_trajectory([1], {1: truth}, {1: AgentTrack()}, {1: None})
    assert held.north_m[4, 0] == pytest.approx(4.0)
    long = _truth(100.0, 11, 0.0)
    long.t[6:] = [t + 1.0 for t in long.t[6:]]  # a 1.1 s hole after sample 5
    traj = build_trajectory([1], {1: long}, {1: AgentTrack()}, {1: None})
    assert traj.north_m[5, 0] == pytest.approx(5.0) and traj.north_m[17, 0] == pytest.approx(7.0)
    assert np.isnan(traj.north_m[6:16, 0]).all()


def test_profile_document_is_a_valid_profile(tmp_path: Path) -> None:
    from swarm_agent.config.toml_out import dump_toml

    scenario = load_scenario_text(
        """
name = "t"
duration_limit_s = 60
[defaults]
max_speed_mps = 3.0
reaction_distance_m = 15.0
[[uav]]
id = 7
start = [-30.0, 0.0]
goals = [[30.0, 5.0], [0.0, 0.0]]
flock = 2
altitude_m = 12.0
"""
    )
    key = tmp_path / "fleet.key"
    write_keyfile(key, Keyring({1: new_key()}))
    plan = plan_run(scenario)
    doc = profile_document(
        plan.origin,
        plan.uavs[0],
        vehicle_url="udpin://127.0.0.1:20001",
        radio_url="udp-broadcast://127.255.255.255:20000",
        key_file=key,
        log_dir=tmp_path / "logs",
    )
    path = tmp_path / "uav7.toml"
    path.write_text(dump_toml(doc))
    profile = load_profile(path)
    assert profile.id == 7 and profile.flock == 2
    assert profile.behaviour_params() == scenario.params_for(scenario.uavs[0])
    assert profile.goals_ned() == [(30.0, 5.0), (0.0, 0.0)]
    assert profile.mission.auto_start is False
    assert profile.vehicle.url == "udpin://127.0.0.1:20001"
    # The run plan's limits, as the simulator flies them.
    uav = plan.uavs[0]
    assert (
        profile.safety.geofence_radius_m,
        profile.safety.min_altitude_m,
        profile.safety.max_altitude_m,
    ) == (uav.geofence_radius_m, uav.min_altitude_m, uav.max_altitude_m)
    assert profile.mission.origin.lat_deg == plan.origin.lat_deg


def test_profile_document_keeps_a_planner_name(tmp_path: Path) -> None:
    from swarm_agent.config.toml_out import dump_toml

    scenario = load_scenario_text(
        """
name = "orca"
duration_limit_s = 60
[defaults]
planner = "orca"
max_speed_mps = 2
[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[40.0, 0.0]]
[[uav]]
id = 2
start = [40.0, 0.0]
goals = [[0.0, 0.0]]
planner = "potential-field"
"""
    )
    key = tmp_path / "fleet.key"
    write_keyfile(key, Keyring({1: new_key()}))
    plan = plan_run(scenario)
    for uav, planner in zip(plan.uavs, ("orca", "potential-field"), strict=True):
        doc = profile_document(
            plan.origin,
            uav,
            vehicle_url="udpin://127.0.0.1:20001",
            radio_url="udp-broadcast://127.255.255.255:20000",
            key_file=key,
            log_dir=tmp_path / "logs",
        )
        path = tmp_path / f"uav{uav.id}.toml"
        path.write_text(dump_toml(doc))
        profile = load_profile(path)
        assert profile.behaviour.planner == planner
        assert profile.behaviour_params() == uav.params
        assert profile.behaviour_params().max_speed_mps == 2.0


def test_ports_are_free_and_taken_ones_are_seen() -> None:
    ports = pick_ports(3)
    assert len(set(ports)) == 3 and all(port_free(p) for p in ports)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        s.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEPORT, 1)  # as the UDP radio binds
        s.bind(("", ports[0]))
        assert not port_free(ports[0])


async def test_child_reports_cpu_and_exit_code(tmp_path: Path) -> None:
    busy = "import time\nt = time.process_time()\nwhile time.process_time() - t < 0.3: pass\n"
    child = Child("busy", [sys.executable, "-c", busy + "print('done')"], output=tmp_path / "o")
    assert await child.wait(20.0) == 0
    assert child.cpu_s is not None and child.cpu_s >= 0.3
    assert child.last_output() == "done"
    assert not child.send_signal(signal.SIGTERM)  # gone: never signalled again


async def test_child_stop_escalates_to_sigkill(tmp_path: Path) -> None:
    stubborn = (
        "import signal, sys, time\nsignal.signal(signal.SIGTERM, signal.SIG_IGN)\n"
        "print('up', flush=True)\ntime.sleep(60)\n"
    )
    child = Child("stubborn", [sys.executable, "-c", stubborn], output=tmp_path / "o")
    for _ in range(200):
        if child.last_output() == "up":
            break
        await asyncio.sleep(0.05)
    assert child.running
    assert await child.stop(0.3) == -signal.SIGKILL


# -- CLI input checks ---------------------------------------------------------------------


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--param", "MPC_TKO_SPEED"], "NAME=VALUE"),
        (["--param", "NO_SUCH_PARAM=1"], "unknown parameter"),
        (["--seed", "-1"], "--seed"),
        (["--start-timeout", "0"], "--start-timeout"),
        (["--px4-build", "/nowhere"], "needs --autopilot px4"),
        (["--autopilot", "px4", "--px4-build", "/nowhere"], "/nowhere"),
    ],
)
def test_cli_rejects_bad_options(
    args: list[str], message: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sitl", str(CA2), "--out", str(tmp_path / "o"), *args]) == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "o").exists()


def test_cli_rejects_a_bad_scenario(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\nduration_limit_s = 10\n[[uav]]\nid = 1\nstart = [0, 0]\n')
    assert main(["sitl", str(bad), "--out", str(tmp_path / "o")]) == 2
    assert "goals" in capsys.readouterr().err


# -- ca2 through swarm-agent sitl -----------------------------------------------------------

AUTOPILOTS = [
    "sim",
    pytest.param(
        "px4",
        marks=[
            pytest.mark.px4,
            pytest.mark.skipif(
                px4_unavailable_reason() is not None, reason=str(px4_unavailable_reason())
            ),
        ],
    ),
]


@pytest_asyncio.fixture(scope="module", loop_scope="module", params=AUTOPILOTS)
async def ca2_run(
    request: pytest.FixtureRequest, tmp_path_factory: pytest.TempPathFactory
) -> dict[str, Any]:
    """ca2 (2 m/s, reaction distance 10 m) flown once by ``swarm-agent sitl``."""
    autopilot = str(request.param)
    out = tmp_path_factory.mktemp(f"ca2-{autopilot}")
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "swarm_agent",
        "sitl",
        str(CA2),
        "--out",
        str(out),
        "--autopilot",
        autopilot,
        "--fast",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        stdout, stderr = await asyncio.wait_for(proc.communicate(), 240.0)
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    assert proc.returncode == 0, stderr.decode()[-2000:]
    metrics = json.loads((out / "metrics.json").read_text())
    print(f"\nca2/{autopilot}: {stdout.decode().strip()}")
    return {"out": out, "metrics": metrics, "summary": json.loads(stdout.decode())}


def _flying_rows(out: Path) -> dict[int, np.ndarray]:
    """(t, north, east, vn, ve) rows of every UAV while FLYING, from trajectory.csv."""
    rows: dict[int, list[tuple[float, ...]]] = {}
    keys = ("t_s", "north_m", "east_m", "vn_mps", "ve_mps")
    with (out / "trajectory.csv").open() as fh:
        header = fh.readline().strip().split(",")
        col = {name: i for i, name in enumerate(header)}
        for line in fh:
            f = line.strip().split(",")
            if f[col["state"]] == "FLYING":
                rows.setdefault(int(f[col["uav"]]), []).append(
                    tuple(float(f[col[k]]) for k in keys)
                )
    return {u: np.asarray(v) for u, v in rows.items()}


def encounter_turns(
    rows: dict[int, np.ndarray], course_deg: dict[int, float], zone_m: float
) -> dict[int, tuple[float, float, float]]:
    """How each UAV turned while approaching the other: from the instant they came
    within ``zone_m`` (safety + reaction distance) to their closest approach, the mean
    heading change from its course (degrees, + = right), the same before the encounter
    (the heading's own wander, the autopilot estimate's noise) and the sideways
    displacement over the approach (metres, + = right)."""
    t = {u: r[:, 0] for u, r in rows.items()}
    common = np.intersect1d(t[1], t[2])
    at = {u: rows[u][np.isin(t[u], common)] for u in (1, 2)}
    d = np.hypot(*(at[1][:, 1:3] - at[2][:, 1:3]).T)
    inside = np.flatnonzero(d < zone_m)
    assert inside.size, "the UAVs never came within the reaction zone"
    i0 = inside[0]
    ic = i0 + int(np.argmin(d[i0:]))
    out = {}
    for u in (1, 2):
        r = at[u]
        c = math.radians(course_deg[u])
        right = np.array([-math.sin(c), math.cos(c)])
        heading = np.degrees(np.arctan2(r[:, 4], r[:, 3]))
        change = (heading - course_deg[u] + 180.0) % 360.0 - 180.0
        moving = np.hypot(r[:, 3], r[:, 4]) > 0.5
        before = change[:i0][moving[:i0]]
        wander = float(np.abs(before).mean()) if before.size else 0.0
        approach = change[i0 : ic + 1][moving[i0 : ic + 1]]
        mean = float(approach.mean()) if approach.size else 0.0
        out[u] = (mean, wander, float((r[ic, 1:3] - r[i0, 1:3]) @ right))
    return out


@pytest.mark.sitl
@pytest.mark.asyncio(loop_scope="module")
async def test_ca2_both_reach_the_goal_safely_turning_right(ca2_run: dict[str, Any]) -> None:
    m, out = ca2_run["metrics"], ca2_run["out"]
    assert m["all_reached"] is True, m["alarms"]
    assert m["alarms"] == {} and m["timed_out"] is False
    assert m["safety_violations"] == 0
    assert m["min_distance_m"] >= 5.0
    for u in m["uavs"]:
        assert u["reached_goal"] and u["mission_time_s"] > 20.0  # ideal: 20.86 s
    # Both turn right as they meet: UAV 1 flies north, UAV 2 south. Judged on the
    # heading change during the approach (PX4's position estimate may wander a metre or
    # two sideways over the flight, before any avoidance), against its wander before.
    turns = encounter_turns(_flying_rows(out), {1: 0.0, 2: 180.0}, zone_m=15.0)
    print(f"\nturns (mean change deg, wander before deg, sideways m): {turns}")
    for uav, (mean, wander, sideways) in turns.items():
        assert mean > max(15.0, 3.0 * wander), (uav, turns)
        assert sideways > 0.5, (uav, turns)
    for name in ("trajectories.png", "speed.png", "distance.png"):
        assert (out / name).stat().st_size > 0
    header = (out / "trajectory.csv").open().readline().strip().split(",")
    assert header[:8] == ["t_s", "uav", "north_m", "east_m", "down_m", "vn_mps", "ve_mps", "state"]


@pytest.mark.sitl
@pytest.mark.asyncio(loop_scope="module")
async def test_ca2_setpoint_stream_and_agent_cpu(ca2_run: dict[str, Any]) -> None:
    m = ca2_run["metrics"]
    print(f"\nsetpoint_stats: {m['setpoint_stats']}\nagent_cpu_s: {m['agent_cpu_s']}")
    assert set(m["agent_cpu_s"]) == {"1", "2"}
    assert all(cpu is not None and cpu > 0 for cpu in m["agent_cpu_s"].values())
    if m["autopilot"] == "px4":
        pytest.skip("PX4 does not show the setpoints it receives on its GCS link")
    for uav, st in m["setpoint_stats"].items():
        # The functional contract of the stream: >= 10 Hz, p99 interval <= 150 ms.
        assert st["rate_hz"] >= 10.0, (uav, st)
        assert st["interval_p99_ms"] <= 150.0, (uav, st)
        assert st["gaps"] == 0
        assert st["duration_s"] > 20.0  # the whole mission, not a burst
