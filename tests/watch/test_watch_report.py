"""A flight reported from the ground: the simulated base station's radio is watched
(``listen`` into a ``WatchLog``, exactly what ``base watch --log`` does), and
``swarm-agent report LOG`` rebuilds trajectory, metrics, figures and replay that agree
with the simulator's own."""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from swarm_agent.analysis.trajectory import read_csv
from swarm_agent.cli import main
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.geo import Origin
from swarm_agent.core.messages import Keyring
from swarm_agent.experiments.runner import run_scenario
from swarm_agent.radios.base import Radio
from swarm_agent.watch.listen import WatchLog, listen, start_record
from swarm_agent.watch.report import is_watch_log
from swarm_agent.watch.view import SwarmView

REPO = Path(__file__).resolve().parents[2]


def watched_run(tmp_path: Path, scenario: str = "ca4.toml") -> tuple[dict, Path]:
    sc = load_scenario(REPO / "scenarios" / scenario)
    p = sc.params_for(sc.uavs[0])
    log = WatchLog(tmp_path / "watch.jsonl")

    async def observer(
        radio: Radio, keyring: Keyring, wall: Callable[[], float], origin: Origin
    ) -> None:
        view = SwarmView(
            origin,
            safety_distance_m=p.safety_distance_m,
            min_flock_distance_m=p.min_flock_distance_m,
            comm_period_s=p.comm_period_s,
        )
        log.write(start_record(view, wall()))
        await listen(radio, keyring, view, wall=wall, log=log)

    metrics = run_scenario(sc, 1, tmp_path / "sim", observer=observer)
    log.close()
    return metrics, log.path


def test_report_of_a_watch_log_agrees_with_the_simulator(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim, log = watched_run(tmp_path)
    assert is_watch_log(log)
    records = [json.loads(line) for line in log.read_text().splitlines()]
    assert records[0]["event"] == "watch_start"
    heard = {r["uav"] for r in records if r["event"] == "flocam"}
    assert heard == {1, 2, 3, 4}

    out = tmp_path / "ground"
    assert main(["report", str(log), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "all reached True" in text
    for name in ("trajectory.csv", "metrics.json", "trajectories.png", "distance.png"):
        assert (out / name).is_file(), name
    assert (out / "replay.html").stat().st_size > 1_000_000  # plotly.js is inside
    m = json.loads((out / "metrics.json").read_text())
    assert m["source"] == "watch" and m["all_reached"] is True
    # Broadcast positions are GPS-based, 1 Hz, interpolated: close to the truth, not equal.
    assert m["min_distance_m"] == pytest.approx(sim["min_distance_m"], abs=2.0)
    assert m["safety_violations"] == sim["safety_violations"] == 0
    by_id = {u["id"]: u for u in sim["uavs"]}
    for u in m["uavs"]:
        # FLYING as heard at 1 Hz; the agent excludes its offboard warm-up.
        assert u["mission_time_s"] == pytest.approx(by_id[u["id"]]["mission_time_s"], abs=2.5)
        assert u["path_length_m"] == pytest.approx(by_id[u["id"]]["path_length_m"], rel=0.15)
    traj = read_csv(out / "trajectory.csv")
    assert traj.uav_ids == (1, 2, 3, 4) and "FLYING" in traj.state_names


def test_report_finds_a_lone_watch_log_in_a_folder_and_refuses_other_files(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    _, log = watched_run(tmp_path, "ca2.toml")
    folder = tmp_path / "flight"
    folder.mkdir()
    log.rename(folder / "watch.jsonl")
    assert main(["report", str(folder), "--no-figures", "--no-replay"]) == 0
    assert (folder / "metrics.json").is_file() and not (folder / "replay.html").exists()
    other = tmp_path / "other.jsonl"
    other.write_text('{"event": "agent_start"}\n')
    assert main(["report", str(other)]) == 2
    assert "not a directory, and not a base watch log" in capsys.readouterr().err
