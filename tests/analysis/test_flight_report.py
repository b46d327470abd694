"""Flight reports from agent logs: a simulated flight's logs give the simulator's
outputs back (through the real ``swarm-agent report`` process); logs written by the
real log writer test time alignment, gaps, killed agents and bad folders."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from swarm_agent.analysis.flight_report import (
    FlightReportError,
    build_trajectory,
    load_logs,
    read_uav_log,
    write_flight_report,
)
from swarm_agent.analysis.trajectory import read_csv
from swarm_agent.cli import main
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.params import BehaviourParams
from swarm_agent.experiments.runner import run_scenario
from swarm_agent.runtime.logs import AgentLog, JsonlSink

REPO = Path(__file__).resolve().parents[2]
FIGURES = ("trajectories.png", "speed.png", "distance.png")


@pytest.fixture(scope="module")
def sim_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, Any]]:
    d = tmp_path_factory.mktemp("ca2")
    metrics = run_scenario(load_scenario(REPO / "scenarios" / "ca2.toml"), 0, d, logs=True)
    return d, metrics


def test_report_of_simulated_logs_matches_the_simulator(
    sim_run: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    d, sim = sim_run
    out = tmp_path / "report"
    r = subprocess.run(
        [sys.executable, "-m", "swarm_agent", "report", str(d / "logs"), "--out", str(out)],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 0, r.stdout + r.stderr
    assert "all reached True" in r.stdout
    rep = json.loads((out / "metrics.json").read_text())
    assert [u["id"] for u in rep["uavs"]] == [u["id"] for u in sim["uavs"]] == [1, 2]
    assert sim["all_reached"] is True and rep["all_reached"] is True
    # Telemetry is GPS-based and 5 Hz, the simulator's trajectory true and 10 Hz.
    assert rep["min_distance_m"] == pytest.approx(sim["min_distance_m"], abs=1.5)
    assert rep["safety_violations"] == sim["safety_violations"]
    for mine, theirs in zip(rep["uavs"], sim["uavs"], strict=True):
        assert mine["mission_time_s"] == pytest.approx(theirs["mission_time_s"], abs=0.01)
        assert mine["path_length_m"] == pytest.approx(theirs["path_length_m"], rel=0.25)
    assert rep["final_states"] == {"1": "DONE", "2": "DONE"}
    assert rep["incomplete"] == [] and rep["source"] == "logs"
    assert rep["radio"]["frames_sent"] > 0
    for name in FIGURES:
        assert (out / name).stat().st_size > 1000

    # Same sample instants as the simulator (both 10 Hz from the first record) and
    # the positions within GPS noise of the true ones where both have a sample.
    mine_t, true_t = read_csv(out / "trajectory.csv"), read_csv(d / "trajectory.csv")
    assert mine_t.uav_ids == true_t.uav_ids
    common, ia, ib = np.intersect1d(
        np.round(mine_t.t_s, 3), np.round(true_t.t_s, 3), return_indices=True
    )
    assert len(common) > 0.9 * len(mine_t.t_s)
    err = np.hypot(mine_t.north_m[ia] - true_t.north_m[ib], mine_t.east_m[ia] - true_t.east_m[ib])
    flying = mine_t.states()[ia] == "FLYING"
    assert np.nanmedian(err[flying]) < 2.0
    # States come from the exact transitions: FLYING instants agree almost everywhere.
    agree = (mine_t.states()[ia] == "FLYING") == (true_t.states()[ib] == "FLYING")
    assert agree.mean() > 0.98


def test_report_verb_in_process_and_reruns(
    sim_run: tuple[Path, dict[str, Any]], tmp_path: Path
) -> None:
    d, _ = sim_run
    logs = tmp_path / "logs"
    logs.mkdir()
    for p in (d / "logs").glob("*.jsonl"):
        (logs / p.name).write_bytes(p.read_bytes())
    assert main(["report", str(logs), "--no-figures"]) == 0
    first = (logs / "metrics.json").read_text()
    assert not (logs / "distance.png").exists()
    # A second run over its own outputs gives the same report.
    assert main(["report", str(logs), "--no-figures"]) == 0
    assert (logs / "metrics.json").read_text() == first


def test_never_overwrites_a_simulator_run(
    sim_run: tuple[Path, dict[str, Any]], capsys: pytest.CaptureFixture[str]
) -> None:
    d, _ = sim_run
    before = (d / "metrics.json").read_text()
    assert main(["report", str(d)]) == 2
    assert "not a flight report" in capsys.readouterr().err
    assert (d / "metrics.json").read_text() == before


def test_folder_of_neither_kind_is_a_usage_error(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    (tmp_path / "notes.txt").write_text("hello\n")
    assert main(["report", str(tmp_path)]) == 2
    assert "no runs.csv (a sweep) and no *.jsonl" in capsys.readouterr().err


# --------------------------------------------------------------- logs by the real writer


class Clock:
    def __init__(self, t: float = 0.0) -> None:
        self.t = t

    def __call__(self) -> float:
        return self.t


def write_agent_log(
    path: Path,
    uav: int,
    *,
    wall_offset: float,
    east: float,
    telemetry_s: Sequence[float],
    stop: bool = True,
    goals: Sequence[tuple[float, float]] = ((10.0, 0.0),),
    params: BehaviourParams | None = None,
) -> None:
    """An agent's log as the agent writes it: start, PREPARING→FLYING at t=1,
    telemetry flying north at 1 m/s from t=1, AT_GOAL (and agent_stop) at the end."""
    clock = Clock()
    state = ["IDLE"]
    log = AgentLog(
        uav, lambda: state[0], clock, lambda: clock.t + wall_offset, JsonlSink(path, clock)
    )
    p = params or BehaviourParams()
    log.info("agent_start", flock=0, goals=[list(g) for g in goals], params=p.to_dict())

    def transition(new: str, **extra: Any) -> None:
        log.info(
            "state",
            old=state[0],
            new=new,
            goal_index=extra.get("goal_index", 0),
            **{k: v for k, v in extra.items() if k != "goal_index"},
        )
        state[0] = new

    transition("PREPARING")
    clock.t = 1.0
    transition("FLYING")
    for t in telemetry_s:
        clock.t = t
        north = max(0.0, t - 1.0)
        log.debug("telemetry", ned=[north, east, -10.0], vel=[1.0, 0.0, 0.0])
    if stop:
        transition("AT_GOAL", goal_index=len(goals), mission_time_s=clock.t - 1.0)
        log.info(
            "agent_stop",
            final_state="AT_GOAL",
            mission_time_s=clock.t - 1.0,
            alarm_reason=None,
            radio={"frames_sent": 3, "frames_received": 2},
        )
    log.close()


def ticks(a: float, b: float, hz: float = 5.0) -> list[float]:
    return [round(a + k / hz, 6) for k in range(round((b - a) * hz) + 1)]


def test_hosts_with_different_clocks_line_up_with_the_recorded_offset(tmp_path: Path) -> None:
    out = tmp_path / "collected"
    # Host b's wall clock runs 7.5 s ahead; its loop clock started elsewhere.
    write_agent_log(
        out / "a" / "uav1.jsonl", 1, wall_offset=1000.0, east=0.0, telemetry_s=ticks(1.0, 11.0)
    )
    write_agent_log(
        out / "b" / "uav2.jsonl", 2, wall_offset=1007.5, east=6.0, telemetry_s=ticks(1.0, 11.0)
    )
    manifest = {
        "fleet": "field/day1.toml",
        "hosts": [
            {"name": "a", "uav": 1, "log": "a/uav1.jsonl", "clock_offset_s": 0.0},
            {"name": "b", "uav": 2, "log": "b/uav2.jsonl", "clock_offset_s": 7.5},
        ],
    }
    (out / "fleet.json").write_text(json.dumps(manifest))
    rep = write_flight_report(out, figures=False)
    m = rep.metrics
    assert m["scenario"] == "day1"
    # Side by side, 6 m apart, all the way: the offset was taken off.
    assert m["min_distance_m"] == pytest.approx(6.0, abs=1e-6)
    assert m["all_reached"] and m["uavs"][0]["mission_time_s"] == pytest.approx(10.0)
    assert rep.trajectory.t_s[1] - rep.trajectory.t_s[0] == pytest.approx(0.1)

    # Without the offset the two tracks are 7.5 s apart in time.
    (out / "fleet.json").unlink()
    (out / "metrics.json").unlink()
    m2 = write_flight_report(out, figures=False).metrics
    assert m2["min_distance_m"] > 6.5


def test_interpolates_at_10_hz_and_leaves_gaps_and_edges_empty(tmp_path: Path) -> None:
    # Telemetry 1..4 s, then a 2 s gap (no link), then 6..8 s.
    write_agent_log(
        tmp_path / "uav1.jsonl",
        1,
        wall_offset=50.0,
        east=0.0,
        telemetry_s=ticks(1.0, 4.0) + ticks(6.0, 8.0),
    )
    write_agent_log(
        tmp_path / "uav2.jsonl", 2, wall_offset=50.0, east=3.0, telemetry_s=ticks(2.0, 8.0)
    )
    traj, epoch = build_trajectory(load_logs(tmp_path, []))
    assert epoch == pytest.approx(50.0)
    t = traj.t_s
    assert t[0] == pytest.approx(1.0) and t[-1] == pytest.approx(8.0)
    n1 = traj.north_m[:, traj.index(1)]
    at = {round(float(x), 1): k for k, x in enumerate(t)}
    assert n1[at[1.5]] == pytest.approx(0.5)  # between two 5 Hz samples: interpolated
    assert n1[at[3.7]] == pytest.approx(2.7)
    assert math.isnan(n1[at[5.0]])  # inside the gap
    n2 = traj.north_m[:, traj.index(2)]
    assert math.isnan(n2[at[1.5]])  # before its first telemetry
    states = traj.states()
    assert states[at[1.5], traj.index(1)] == "FLYING"
    assert states[at[7.9], traj.index(2)] == "FLYING"
    assert states[at[8.0], traj.index(2)] == "AT_GOAL"  # the transition at 8.0 s counts


def test_killed_agent_torn_line_and_restarted_sessions(tmp_path: Path) -> None:
    p = tmp_path / "uav3.jsonl"
    write_agent_log(p, 3, wall_offset=0.0, east=0.0, telemetry_s=ticks(1.0, 3.0))
    # The agent was restarted and then killed mid-flight, mid-line.
    write_agent_log(p, 3, wall_offset=100.0, east=0.0, telemetry_s=ticks(1.0, 5.0), stop=False)
    with p.open("a") as fh:
        fh.write('{"event":"telemetry","t":5.2,"ts":105.2,"ne')
    log = read_uav_log(p)
    assert log.final_state is None and not log.reached_goal
    assert log.start_s == pytest.approx(100.0)  # the last session
    assert len(log.time_s) == len(ticks(1.0, 5.0))
    text = " ".join(log.warnings)
    assert "2 agent sessions" in text and "unreadable line" in text and "no agent_stop" in text
    rep = write_flight_report(tmp_path, figures=False)
    assert rep.metrics["incomplete"] == [3] and rep.metrics["all_reached"] is False
    assert rep.metrics["final_states"] == {"3": None}
    assert rep.metrics["min_distance_m"] is None  # one UAV


def test_two_logs_of_one_uav_and_non_agent_logs(tmp_path: Path) -> None:
    write_agent_log(
        tmp_path / "a" / "uav1.jsonl", 1, wall_offset=0.0, east=0.0, telemetry_s=ticks(1.0, 2.0)
    )
    write_agent_log(
        tmp_path / "b" / "uav1.jsonl", 1, wall_offset=0.0, east=0.0, telemetry_s=ticks(1.0, 2.0)
    )
    with pytest.raises(FlightReportError, match="UAV 1 has two logs"):
        write_flight_report(tmp_path, figures=False)
    other = tmp_path / "other"
    other.mkdir()
    (other / "events.jsonl").write_text('{"hello": 1}\n')
    with pytest.raises(FlightReportError, match="no agent_start record"):
        write_flight_report(other, figures=False)


def test_bad_params_name_the_file(tmp_path: Path) -> None:
    p = tmp_path / "uav1.jsonl"
    write_agent_log(p, 1, wall_offset=0.0, east=0.0, telemetry_s=ticks(1.0, 2.0))
    lines = p.read_text().splitlines()
    start = json.loads(lines[0])
    start["params"]["max_speed_mps"] = -1.0
    p.write_text("\n".join([json.dumps(start), *lines[1:]]) + "\n")
    with pytest.raises(FlightReportError, match=r"uav1\.jsonl: agent_start params: max_speed"):
        read_uav_log(p)
