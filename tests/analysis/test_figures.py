"""Run figures and sweep summary figures render to real PNG files."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swarm_agent.analysis.figures import (
    new_figure,
    plot_distance,
    plot_speed,
    plot_trajectories,
    render_run,
    render_summary,
)
from swarm_agent.analysis.metrics import UavOutcome, UavSpec, compute_metrics
from swarm_agent.analysis.trajectory import Trajectory, TrajectoryRecorder
from swarm_agent.core.params import BehaviourParams
from swarm_agent.experiments.sweep import GroupStyle

PNG = b"\x89PNG\r\n\x1a\n"


def crossing(flock: bool = False) -> Trajectory:
    """Two UAVs head-on, swerving right; take-off samples first."""
    rec = TrajectoryRecorder([1, 2])
    for k in range(-5, 220):
        t = k * 0.1
        x = min(40.0, max(0.0, 2.0 * t))
        side = 3.0 * np.exp(-(((x - 20.0) / 6.0) ** 2))
        state = "AT_START" if k < 0 else ("FLYING" if x < 40.0 else "AT_GOAL")
        rec.record(
            t + 0.5,
            north_m=[x, 40.0 - x],
            east_m=[side, -side] if not flock else [side, 5.0 + side],
            down_m=[-10.0, -10.0],
            vn_mps=[2.0, -2.0],
            ve_mps=[0.0, 0.0],
            state=[state, state],
        )
    return rec.trajectory()


def test_render_run_writes_three_pngs(tmp_path: Path) -> None:
    traj = crossing()
    m = compute_metrics(
        traj,
        [UavSpec(1), UavSpec(2)],
        [UavOutcome(1, True, 20.0), UavOutcome(2, True, 20.0)],
        scenario="ca2",
        seed=4,
    )
    paths = render_run(
        tmp_path / "run", traj, m, BehaviourParams(), goals={1: [(40.0, 0.0)], 2: [(0.0, 0.0)]}
    )
    assert [p.name for p in paths] == ["trajectories.png", "speed.png", "distance.png"]
    for p in paths:
        assert p.read_bytes()[:8] == PNG
        assert p.stat().st_size > 10_000


def test_trajectories_are_a_top_view_with_equal_aspect() -> None:
    traj = crossing()
    _, ax = new_figure()
    plot_trajectories(ax, traj, goals={1: [(40.0, 0.0)], 2: [(0.0, 0.0)]})
    assert ax.get_xlabel().startswith("East") and ax.get_ylabel().startswith("North")
    assert ax.get_aspect() == 1.0
    track = ax.get_lines()[0]
    # east on x, north on y: UAV 1 flies north, so its y runs from 0 to 40.
    north = np.asarray(track.get_ydata(), dtype=float)
    assert north[0] == 0.0 and north[-1] == 40.0
    assert (
        np.max(np.asarray(track.get_xdata(), dtype=float)) > 2.9
    )  # swerves right (east) on its way north


def test_speed_and_distance_plots_skip_ground_samples() -> None:
    traj = crossing()
    _, ax = new_figure()
    plot_speed(ax, traj)
    y = np.asarray(ax.get_lines()[0].get_ydata(), dtype=float)
    assert np.isnan(y[:5]).all() and np.isfinite(y[5:]).all()

    _, ax = new_figure()
    plot_distance(ax, traj, BehaviourParams())
    y = np.asarray(ax.get_lines()[0].get_ydata(), dtype=float)
    assert np.isnan(y[:5]).all()
    assert np.nanmin(y) == np.float64(6.0)


def _hlines(ax: Any) -> dict[str, float]:
    return {
        str(line.get_label()).split(" (")[0]: float(line.get_ydata()[0])
        for line in ax.get_lines()
        if len(set(line.get_ydata())) == 1 and not str(line.get_label()).startswith("UAV")
    }


def test_distance_plot_draws_the_zone_limits() -> None:
    params = BehaviourParams(safety_distance_m=5.0, reaction_distance_m=10.0)
    _, ax = new_figure()
    plot_distance(ax, crossing(), params)
    assert _hlines(ax) == {"safety distance": 5.0, "reaction border": 15.0}

    _, ax = new_figure()
    plot_distance(ax, crossing(flock=True), params.replace(flock_range_m=5.0), flocks=True)
    assert _hlines(ax) == {
        "safety distance": 5.0,
        "reaction border": 15.0,
        "min. flock distance": 2.0,
        "desired flock distance": 7.0,
        "max. flock distance": 12.0,
    }


def _stat(mean: float | None, ci: float | None = 0.5) -> dict[str, Any]:
    return {"n": 30, "mean": mean, "ci": ci, "low": None, "high": None, "std": None}


def _entry(name: str, group: str, v: float, r: float, f: float, flocks: bool) -> dict[str, Any]:
    return {
        "setup": name,
        "group": group,
        "params": {
            "max_speed_mps": v,
            "reaction_distance_m": r,
            "flock_range_m": f,
            "safety_distance_m": 5.0,
            "min_flock_distance_m": 2.0,
        },
        "has_flocks": flocks,
        "mission_time_s": _stat(40.0 / v),
        "min_distance_m": _stat(5.0 + r / 2),
        "flock_offset_mean_m": _stat(-0.5 if flocks else None),
        "flock_offset_std_m": _stat(1.0 if flocks else None, None),
        "per_uav": [
            {"id": 1, "mission_time_s": _stat(40.0 / v), "min_distance_m": _stat(8.0)},
            {"id": 2, "mission_time_s": _stat(41.0 / v), "min_distance_m": _stat(8.5)},
        ],
    }


def test_render_summary_writes_one_set_per_group(tmp_path: Path) -> None:
    summary = [
        _entry(f"ca2_v{v}_r{r}", "ca2", v, r, r / 2, False) for v in (1, 2, 3) for r in (5, 10)
    ]
    summary += [_entry(f"fl2_v{v}_f{f}", "fl2", v, 10, f, True) for v in (1, 3) for f in (2.5, 5)]
    summary += [_entry(f"fca-a_v{v}", "fca-a", v, 10, 5, True) for v in (1, 2)]
    summary.append({**_entry("empty", "fca-a", 3, 10, 5, True), "mission_time_s": _stat(None)})
    layouts = {
        "ca2": GroupStyle("ca2", "CA 2", "max_speed_mps", "reaction_distance_m"),
        "fl2": GroupStyle("fl2", "", "max_speed_mps", "flock_range_m"),
        "fca-a": GroupStyle("fca-a", "", "setup", ""),
    }
    paths = render_summary(tmp_path, summary, layouts)
    assert sorted(p.name for p in paths) == [
        "fig_ca2_time_distance.png",
        "fig_fca-a_flock_offset.png",
        "fig_fca-a_time_distance.png",
        "fig_fl2_flock_offset.png",
        "fig_fl2_time_distance.png",
    ]
    for p in paths:
        assert p.read_bytes()[:8] == PNG
