"""``replay.html``: self-contained, one frame per sample for short runs and at most
``MAX_FRAMES`` for long ones, the first frame holding every UAV where the trajectory
has it, violations marked; written by ``sim`` and flight reports, never by sweeps."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest

from swarm_agent.analysis.metrics import UavOutcome, UavSpec, compute_metrics
from swarm_agent.analysis.replay import MAX_FRAMES, figure, frame_indices, replay_html
from swarm_agent.analysis.trajectory import Trajectory, read_csv
from swarm_agent.cli import main
from swarm_agent.core.params import BehaviourParams

REPO = Path(__file__).resolve().parents[2]


def crossing(n_samples: int = 300, gap_m: float = 3.0) -> Trajectory:
    """Two UAVs passing ``gap_m`` apart at t = 15 s (10 Hz)."""
    t = np.round(np.arange(n_samples) * 0.1, 6)
    x = (t - 15.0)[:, None] * np.array([[1.0, -1.0]])
    north = x
    east = np.zeros_like(x) + np.array([[0.0, gap_m]])
    z = np.zeros_like(x)
    codes = np.ones((n_samples, 2), dtype=np.int16)
    codes[:20] = 0
    return Trajectory(t, (1, 2), north, east, z - 10, z, z, codes, ("AT_START", "FLYING"))


def metrics_of(traj: Trajectory) -> dict:
    return compute_metrics(
        traj,
        [UavSpec(u) for u in traj.uav_ids],
        [UavOutcome(u, True, 10.0) for u in traj.uav_ids],
        scenario="crossing",
        seed=3,
    )


def test_frame_indices_cover_the_run_and_are_capped() -> None:
    assert list(frame_indices(np.arange(5.0))) == [0, 1, 2, 3, 4]
    idx = frame_indices(np.arange(6001.0), 400)
    assert len(idx) <= 401 and idx[0] == 0 and idx[-1] == 6000
    assert len(set(np.diff(idx[:-1]).tolist())) == 1  # evenly spaced
    assert len(frame_indices(np.zeros(0))) == 0


def test_figure_first_frame_holds_every_uav_and_the_violation_is_marked() -> None:
    traj = crossing()
    m = metrics_of(traj)
    assert m["safety_violations"] == 1  # 3 m < 5 m
    fig = figure(traj, m, BehaviourParams(), {1: [(15.0, 0.0)], 2: [(-15.0, 3.0)]})
    by_name = {d.get("name"): d for d in fig["data"]}
    uavs = by_name["UAVs"]
    assert uavs["x"] == [0.0, 3.0] and uavs["y"] == [-15.0, 15.0]
    assert len(fig["frames"]) == traj.n_samples  # short run: every sample
    f = fig["frames"][150]
    assert float(f["name"]) == pytest.approx(15.0)
    i_uavs = fig["data"].index(uavs)
    assert f["data"][f["traces"].index(i_uavs)]["y"] == [0.0, 0.0]
    viol = by_name["violations (1)"]
    assert viol["x"] == [1.5] and viol["y"] == [0.0]
    assert "uav 1 – uav 2 3.00 m < 5 m at 15.0 s" in viol["text"][0]
    cursor = fig["data"][f["traces"][-1]]
    assert cursor["xaxis"] == "x2"  # the cursor is on the distance panel
    assert f["data"][-1]["x"] == [15.0, 15.0]
    steps = fig["layout"]["sliders"][0]["steps"]
    assert [s["label"] for s in steps] == [fr["name"] for fr in fig["frames"]]


def test_long_runs_are_downsampled() -> None:
    traj = crossing(n_samples=6000)
    fig = figure(traj, metrics_of(traj), BehaviourParams())
    assert len(fig["frames"]) <= MAX_FRAMES + 1


def test_the_page_is_self_contained() -> None:
    traj = crossing()
    page = replay_html(traj, metrics_of(traj), BehaviourParams())
    assert "<script src" not in page and not re.search(r"https?://[^\"' ]*\.js", page[-200_000:])
    assert "Plotly.newPlot" in page and len(page) > 3_000_000  # plotly.js embedded
    doc = page[page.index("const FIG = ") + 12 : page.index(";\nwindow.replayReady")]
    assert json.loads(doc)["layout"]["sliders"]


def test_sim_writes_replay_and_sweeps_do_not(tmp_path: Path) -> None:
    out = tmp_path / "sim"
    assert (
        main(["sim", str(REPO / "scenarios" / "ca2.toml"), "--out", str(out), "--no-figures"]) == 0
    )
    assert (out / "replay.html").is_file()
    traj = read_csv(out / "trajectory.csv")
    assert traj.n_uavs == 2
    assert (
        main(
            [
                "sim",
                str(REPO / "scenarios" / "ca2.toml"),
                "--out",
                str(tmp_path / "b"),
                "--no-replay",
            ]
        )
        == 0
    )
    assert not (tmp_path / "b" / "replay.html").exists()
    grid = tmp_path / "grid.toml"
    grid.write_text(f'name = "g"\n[[setup]]\nscenario = "{REPO / "scenarios" / "ca2.toml"}"\n')
    sweep = tmp_path / "sweep"
    rc = main(
        [
            "sweep",
            str(grid),
            "--out",
            str(sweep),
            "--repeat",
            "1",
            "--jobs",
            "1",
            "--keep-runs",
            "--no-progress",
        ]
    )
    assert rc == 0
    assert list(sweep.rglob("metrics.json")) and not list(sweep.rglob("replay.html"))
