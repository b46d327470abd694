"""Sweeps: grid files, the resumable run log, summaries, and the sweep/report verbs.

The single-run function (the simulator) is the outermost edge here: a deterministic
fake with the real signature returns plausible metrics.json documents computed from
the scenario file it is given.
"""

from __future__ import annotations

import csv
import json
import math
import tomllib
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import pytest

import swarm_agent.experiments.sweep.pool as sweep_pool
from swarm_agent.analysis.stats import mean_ci
from swarm_agent.cli import main
from swarm_agent.experiments.sweep import (
    RUN_COLUMNS,
    GridError,
    load_grid,
    read_runs,
    run_sweep,
    toml_dumps,
    write_report,
)

REPO = Path(__file__).resolve().parents[2]

SCENARIO = """\
name = "{name}"
duration_limit_s = 100

[defaults]
max_speed_mps = {v}
reaction_distance_m = {r}
safety_distance_m = 5.0

[world]
gps = "ideal"
packet_loss = "none"

[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[40.0, 0.0]]
flock = {flock}

[[uav]]
id = 2
start = [40.0, 0.0]
goals = [[0.0, 0.0]]
flock = {flock}
max_speed_mps = {v}
"""


def fake_runner(
    path: Path, seed: int, out_dir: Path | None = None, figures: bool = False
) -> dict[str, Any]:
    """Metrics that follow from the scenario: time = 40 m / speed + seed/10, etc."""
    data = tomllib.loads(Path(path).read_text())
    v = float(data["defaults"]["max_speed_mps"])
    r = float(data["defaults"]["reaction_distance_m"])
    flock = data["uav"][0]["flock"]
    if data["name"].startswith("boom") and seed == 1:
        raise RuntimeError("simulated crash")
    t = 40.0 / v + seed / 10.0
    d = 5.0 + r / 2.0 - seed / 100.0
    reached = not (data["name"].startswith("late") and seed == 0)
    if out_dir is not None:
        (out_dir / "metrics.json").write_text(json.dumps({"figures": figures}))
    return {
        "scenario": data["name"],
        "seed": seed,
        "all_reached": reached,
        "min_distance_m": d,
        "min_distance_other_m": None if flock else d,
        "min_distance_flock_m": d if flock else None,
        "safety_violations": 1 if d < 8.0 else 0,
        "uavs": [
            {
                "id": 1,
                "reached_goal": True,
                "mission_time_s": t,
                "min_distance_m": d,
                "path_length_m": 40.0,
            },
            {
                "id": 2,
                "reached_goal": reached,
                "mission_time_s": t + 1.0 if reached else None,
                "min_distance_m": d,
                "path_length_m": 41.0,
            },
        ],
        "flocks": (
            [{"flock": flock, "members": [1, 2], "offset_mean_m": -0.1 * seed, "offset_std_m": 1.0}]
            if flock
            else []
        ),
    }


def write_scenario(path: Path, name: str, v: float = 2.0, r: float = 10.0, flock: int = 0) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(SCENARIO.format(name=name, v=v, r=r, flock=flock))
    return path


@pytest.fixture
def scenes(tmp_path: Path) -> Path:
    for v in (1, 2):
        for r in (5, 10):
            write_scenario(
                tmp_path / "scen" / "ca2" / f"ca2_v{v}_r{r}.toml", f"ca2_v{v}_r{r}", v, r
            )
    write_scenario(tmp_path / "scen" / "fl2" / "fl2_v2_f5.toml", "fl2_v2_f5", 2, 10, flock=1)
    (tmp_path / "scen" / "grids").mkdir()
    return tmp_path / "scen"


def grid_file(scenes: Path, text: str) -> Path:
    path = scenes / "grids" / "g.toml"
    path.write_text(text)
    return path


# --------------------------------------------------------------------------- grid files


def test_setup_forms_and_defaults(scenes: Path) -> None:
    g = load_grid(
        grid_file(
            scenes,
            """
name = "t"
repeat = 4
[[setup]]
scenario = "../ca2/ca2_v2_r10.toml"
[[setup]]
scenarios = ["../ca2/ca2_v1_*.toml"]
group = "slow"
[[setup]]
scenario = "../fl2/fl2_v2_f5.toml"
name = "flock"
""",
        )
    )
    assert (g.name, g.repeat, g.seed_base) == ("t", 4, None)
    assert [s.name for s in g.setups] == ["ca2_v2_r10", "ca2_v1_r5", "ca2_v1_r10", "flock"]
    assert [s.group for s in g.setups] == ["ca2", "slow", "slow", "fl2"]
    assert g.setups[1].params["reaction_distance_m"] == 5.0
    assert g.setups[1].params["flock_range_m"] == 2.5
    assert (g.setups[3].n_uavs, g.setups[3].has_flocks) == (2, True)
    # Groups without a [[group]] table: one speed → one category per setup.
    assert g.groups["ca2"].x == "setup"
    assert (g.groups["slow"].x, g.groups["slow"].series) == ("setup", "")


def test_product_expands_and_names_setups(scenes: Path) -> None:
    g = load_grid(
        grid_file(
            scenes,
            """
[[product]]
scenario = "../ca2/ca2_v2_r10.toml"
name = "p_v{max_speed_mps:g}_r{reaction_distance_m:g}"
group = "p"
vary = { max_speed_mps = [1.0, 3.0], reaction_distance_m = [5.0, 15.0] }
overrides = { comm_period_s = 0.5 }
[[group]]
name = "p"
title = "Product"
x = "max_speed_mps"
series = "reaction_distance_m"
""",
        )
    )
    assert [s.name for s in g.setups] == ["p_v1_r5", "p_v1_r15", "p_v3_r5", "p_v3_r15"]
    assert g.setups[3].overrides == {
        "comm_period_s": 0.5,
        "max_speed_mps": 3.0,
        "reaction_distance_m": 15.0,
    }
    assert g.setups[3].params["max_speed_mps"] == 3.0
    assert g.groups["p"].title == "Product"


def test_default_group_style_uses_speed_and_the_varying_key(scenes: Path) -> None:
    g = load_grid(grid_file(scenes, '[[setup]]\nscenarios = ["../ca2/*.toml"]\n'))
    assert (g.groups["ca2"].x, g.groups["ca2"].series) == ("max_speed_mps", "reaction_distance_m")


OK_SETUP = '[[setup]]\nscenario = "../ca2/ca2_v1_r5.toml"\n'


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ('[[setup]]\nscenario = "../ca2/nope.toml"\n', "nope.toml: file not found"),
        ('[[setup]]\nscenario = "../ca2/ca2_v1_r5.toml"\ncolour = 1\n', "unknown key.*colour"),
        ("[[setup]]\n", "exactly one of scenario or scenarios"),
        ('[[setup]]\nscenarios = ["../zz/*.toml"]\n', "no scenario file matches"),
        (
            '[[setup]]\nscenario = "../ca2/ca2_v1_r5.toml"\n'
            '[[setup]]\nscenario = "../ca2/ca2_v1_r5.toml"\n',
            "duplicate setup name 'ca2_v1_r5'",
        ),
        (
            '[[product]]\nscenario = "../ca2/ca2_v1_r5.toml"\nname = "{speed}"\n'
            "vary = { max_speed_mps = [1] }\n",
            "name template",
        ),
        ('[[product]]\nscenario = "../ca2/ca2_v1_r5.toml"\nvary = { x = 3 }\n', "vary.x"),
        (
            '[[setup]]\nscenario = "../ca2/ca2_v1_r5.toml"\noverrides = { max_speed_mps = -1.0 }\n',
            "max_speed_mps",
        ),
        (OK_SETUP + '[[group]]\nname = "ca2"\nx = "colour"\n', "x = 'colour'"),
        (OK_SETUP + '[[group]]\ntitle = "t"\n', "name is required"),
        ("repeat = 0\n" + OK_SETUP, "repeat must be an integer"),
        ("seed_base = 1.5\n" + OK_SETUP, "seed_base must be an integer"),
        ("", "no setups"),
        ("name = [", "invalid TOML"),
    ],
)
def test_bad_grids_are_named(scenes: Path, text: str, message: str) -> None:
    with pytest.raises(GridError, match=message):
        load_grid(grid_file(scenes, text))


def test_chapter5_grid_matches_the_scenario_files() -> None:
    g = load_grid(REPO / "scenarios" / "grids" / "chapter5.toml")
    counts: dict[str, int] = {}
    for s in g.setups:
        counts[s.group] = counts.get(s.group, 0) + 1
        assert s.scenario.is_file()
    assert counts == {
        "ca2": 9,
        "ca3": 6,
        "ca4": 6,
        "fl2": 9,
        "fl3": 9,
        "fca-a": 3,
        "fca-b": 3,
        "fca-c": 3,
    }
    assert g.repeat == 30
    assert {
        (s.params["max_speed_mps"], s.params["reaction_distance_m"])
        for s in g.setups
        if s.group == "ca2"
    } == {(v, r) for v in (1.0, 2.0, 3.0) for r in (5.0, 10.0, 15.0)}
    assert {
        (s.params["max_speed_mps"], s.params["flock_range_m"]) for s in g.setups if s.group == "fl3"
    } == {(v, f) for v in (1.0, 2.0, 3.0) for f in (2.5, 5.0, 7.5)}
    assert all(s.has_flocks for s in g.setups if s.group.startswith(("fl", "fca")))
    quick = load_grid(REPO / "scenarios" / "grids" / "quick.toml")
    assert 2 <= len(quick.setups) <= 3


def test_toml_dumps_round_trips_a_scenario() -> None:
    data = tomllib.loads(SCENARIO.format(name="x", v=2.5, r=10, flock=1))
    data["name"] = 'we"ird \\ ünïcode'
    data["world"]["packet_loss"] = 0.1
    data["uav"][0]["extra"] = {"a": [1, 2], "b": True}
    assert tomllib.loads(toml_dumps(data)) == data


# --------------------------------------------------------------------------- sweeps


def test_sweep_writes_runs_and_summary(scenes: Path, tmp_path: Path) -> None:
    grid = load_grid(
        grid_file(scenes, '[[setup]]\nscenarios = ["../ca2/*.toml", "../fl2/*.toml"]\n')
    )
    out = tmp_path / "out"
    res = run_sweep(grid, out, repeat=3, seed_base=10, jobs=1, runner=fake_runner, progress=False)
    assert (res.ran, res.skipped, res.failed) == (15, 0, 0)
    header = next(csv.reader((out / "runs.csv").open()))
    assert tuple(header) == RUN_COLUMNS
    rows = read_runs(out / "runs.csv")
    assert len(rows) == 15
    assert {(r["setup"], r["seed"]) for r in rows} == {
        (s.name, seed) for s in grid.setups for seed in (10, 11, 12)
    }
    row = next(r for r in rows if r["setup"] == "ca2_v2_r10" and r["seed"] == 11)
    assert row["status"] == "ok" and row["all_reached"] is True
    assert row["mission_time_mean_s"] == pytest.approx(20.0 + 1.1 + 0.5)
    assert row["mission_time_max_s"] == pytest.approx(22.1)
    assert row["min_distance_m"] == pytest.approx(9.89)
    assert row["path_length_mean_m"] == pytest.approx(40.5)
    assert (row["max_speed_mps"], row["reaction_distance_m"], row["flock_range_m"]) == (
        2.0,
        10.0,
        5.0,
    )
    assert row["uavs_json"][1]["mission_time_s"] == pytest.approx(22.1)

    summary = {s["setup"]: s for s in json.loads((out / "summary.json").read_text())["setups"]}
    assert list(summary) == [s.name for s in grid.setups]
    s = summary["ca2_v2_r10"]
    expected = mean_ci([20.0 + seed / 10 + 0.5 for seed in (10, 11, 12)])
    assert s["runs"] == 3 and s["errors"] == 0
    assert s["mission_time_s"]["mean"] == pytest.approx(expected.mean)
    assert s["mission_time_s"]["ci"] == pytest.approx(expected.half_width)
    assert s["min_distance_m"]["mean"] == pytest.approx(9.89)
    assert s["violation_share"] == 0.0
    assert summary["ca2_v1_r5"]["violation_share"] == 1.0
    fl = summary["fl2_v2_f5"]
    assert fl["has_flocks"] is True
    assert fl["flock_offset_mean_m"]["mean"] == pytest.approx(-1.1)
    assert fl["min_distance_other_m"]["n"] == 0
    assert [u["id"] for u in s["per_uav"]] == [1, 2]
    assert expected.mean is not None
    assert s["per_uav"][1]["mission_time_s"]["mean"] == pytest.approx(expected.mean + 0.5)

    summary_csv = list(csv.DictReader((out / "summary.csv").open()))
    assert [r["setup"] for r in summary_csv] == list(summary)
    assert float(summary_csv[0]["mission_time_s_mean"]) == pytest.approx(
        summary["ca2_v1_r5"]["mission_time_s"]["mean"]
    )
    figs = sorted(p.name for p in out.glob("fig_*.png"))
    assert figs == [
        "fig_ca2_time_distance.png",
        "fig_fl2_flock_offset.png",
        "fig_fl2_time_distance.png",
    ]
    meta = json.loads((out / "sweep.json").read_text())
    assert (meta["repeat"], meta["seed_base"]) == (3, 10)


def test_unfinished_runs_are_counted_and_kept_out_of_mission_time(
    scenes: Path, tmp_path: Path
) -> None:
    write_scenario(scenes / "ca2" / "late.toml", "late", 2, 10)
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenario = "../ca2/late.toml"\n'))
    run_sweep(grid, tmp_path / "o", repeat=4, jobs=1, runner=fake_runner, progress=False)
    (s,) = json.loads((tmp_path / "o" / "summary.json").read_text())["setups"]
    assert s["unfinished_share"] == 0.25
    assert s["mission_time_s"]["n"] == 3


def test_failed_runs_are_recorded_and_retried_on_resume(scenes: Path, tmp_path: Path) -> None:
    write_scenario(scenes / "ca2" / "boom.toml", "boom", 2, 10)
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenario = "../ca2/boom.toml"\n'))
    out = tmp_path / "o"
    res = run_sweep(grid, out, repeat=3, jobs=1, runner=fake_runner, progress=False)
    assert (res.ran, res.failed) == (3, 1)
    bad = [r for r in read_runs(out / "runs.csv") if r["status"] == "error"]
    assert [(r["seed"], r["error"]) for r in bad] == [(1, "RuntimeError: simulated crash")]
    assert res.summary[0]["errors"] == 1 and res.summary[0]["runs"] == 2

    calls: list[int] = []

    def counting(path: Path, seed: int, out_dir: Path | None, figures: bool) -> Mapping[str, Any]:
        calls.append(seed)
        return fake_runner(path, seed + 100, out_dir, figures)

    res = run_sweep(grid, out, repeat=3, jobs=1, runner=counting, progress=False)
    assert calls == [1]
    assert (res.ran, res.skipped, res.failed) == (1, 2, 0)
    rows = read_runs(out / "runs.csv")
    assert sorted(r["seed"] for r in rows) == [0, 1, 2]
    assert all(r["status"] == "ok" for r in rows)


def test_resume_skips_done_runs_and_drops_a_torn_line(scenes: Path, tmp_path: Path) -> None:
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenarios = ["../ca2/ca2_v1_*.toml"]\n'))
    out = tmp_path / "o"
    run_sweep(grid, out, repeat=2, jobs=1, runner=fake_runner, progress=False)
    text = (out / "runs.csv").read_text()
    lines = text.splitlines(keepends=True)
    # Simulate a crash mid-append: the last row is cut in half.
    (out / "runs.csv").write_text("".join(lines[:-1]) + lines[-1][:20])
    assert len(read_runs(out / "runs.csv")) == 3

    calls: list[tuple[str, int]] = []

    def counting(path: Path, seed: int, out_dir: Path | None, figures: bool) -> Mapping[str, Any]:
        calls.append((Path(path).stem, seed))
        return fake_runner(path, seed, out_dir, figures)

    res = run_sweep(grid, out, repeat=3, jobs=1, runner=counting, progress=False)
    lost = (lines[-1].split(",")[0], int(lines[-1].split(",")[3]))
    assert sorted(calls) == sorted([lost, ("ca2_v1_r5", 2), ("ca2_v1_r10", 2)])
    assert (res.ran, res.skipped) == (3, 3)
    rows = read_runs(out / "runs.csv")
    assert len(rows) == 6 and len({(r["setup"], r["seed"]) for r in rows}) == 6
    assert (out / "runs.csv").read_text().endswith("\n")


def test_overrides_run_a_derived_scenario(scenes: Path, tmp_path: Path) -> None:
    grid = load_grid(
        grid_file(
            scenes,
            '[[product]]\nscenario = "../ca2/ca2_v2_r10.toml"\n'
            'vary = { max_speed_mps = [4.0], "world.packet_loss" = [0.25] }\n',
        )
    )
    (setup,) = grid.setups
    assert setup.name == "ca2_v2_r10_max_speed_mps4.0_packet_loss0.25"
    out = tmp_path / "o"
    run_sweep(grid, out, repeat=1, jobs=1, runner=fake_runner, progress=False)
    derived = tomllib.loads((out / "scenarios" / f"{setup.name}.toml").read_text())
    assert derived["defaults"]["max_speed_mps"] == 4.0
    assert derived["uav"][1]["max_speed_mps"] == 4.0  # the per-UAV value is overridden too
    assert "max_speed_mps" not in derived["uav"][0]
    assert derived["world"]["packet_loss"] == 0.25
    (row,) = read_runs(out / "runs.csv")
    assert row["mission_time_mean_s"] == pytest.approx(10.5)  # 40 m at 4 m/s (+0.5)


def test_keep_runs_gives_each_run_a_directory(scenes: Path, tmp_path: Path) -> None:
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenario = "../ca2/ca2_v1_r5.toml"\n'))
    out = tmp_path / "o"
    run_sweep(
        grid,
        out,
        repeat=2,
        jobs=1,
        runner=fake_runner,
        keep_runs=True,
        figures=True,
        progress=False,
    )
    for seed in (0, 1):
        doc = json.loads((out / "runs" / "ca2_v1_r5" / f"seed_{seed}" / "metrics.json").read_text())
        assert doc == {"figures": True}


def test_process_pool_runs_every_task(scenes: Path, tmp_path: Path) -> None:
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenarios = ["../ca2/ca2_v2_*.toml"]\n'))
    out = tmp_path / "o"
    res = run_sweep(grid, out, repeat=2, jobs=2, runner=fake_runner, progress=False)
    assert (res.ran, res.failed) == (4, 0)
    rows = read_runs(out / "runs.csv")
    assert sorted((r["setup"], r["seed"]) for r in rows) == [
        ("ca2_v2_r10", 0),
        ("ca2_v2_r10", 1),
        ("ca2_v2_r5", 0),
        ("ca2_v2_r5", 1),
    ]
    assert all(r["wall_s"] >= 0 for r in rows)


def test_only_filters_setups(scenes: Path, tmp_path: Path) -> None:
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenarios = ["../ca2/*.toml"]\n'))
    res = run_sweep(
        grid, tmp_path / "o", repeat=1, jobs=1, runner=fake_runner, progress=False, only="_r10$"
    )
    assert [s["setup"] for s in res.summary] == ["ca2_v1_r10", "ca2_v2_r10"]
    with pytest.raises(GridError, match="no setup name matches"):
        run_sweep(grid, tmp_path / "o", repeat=1, jobs=1, runner=fake_runner, only="zzz")


def test_runs_csv_of_another_version_is_refused(scenes: Path, tmp_path: Path) -> None:
    out = tmp_path / "o"
    out.mkdir()
    (out / "runs.csv").write_text("setup,seed\nx,1\n")
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenario = "../ca2/ca2_v1_r5.toml"\n'))
    with pytest.raises(GridError, match="use a new output directory"):
        run_sweep(grid, out, repeat=1, jobs=1, runner=fake_runner, progress=False)


# --------------------------------------------------------------------------- verbs


def test_sweep_and_report_verbs(
    scenes: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setattr(sweep_pool, "default_runner", fake_runner)
    grid = grid_file(scenes, '[[setup]]\nscenarios = ["../ca2/ca2_v1_*.toml"]\n')
    out = tmp_path / "o"
    argv = ["sweep", str(grid), "--out", str(out), "--repeat", "2", "--jobs", "1", "--no-progress"]
    assert main(argv) == 0
    assert "4 run(s) done, 0 already there, 0 failed" in capsys.readouterr().out
    assert main(argv) == 0
    assert "0 run(s) done, 4 already there" in capsys.readouterr().out

    (out / "summary.csv").unlink()
    for p in out.glob("fig_*.png"):
        p.unlink()
    assert main(["report", str(out)]) == 0
    text = capsys.readouterr().out
    assert "ca2_v1_r5" in text and "ca2_v1_r10" in text
    assert (out / "summary.csv").exists()
    assert list(out.glob("fig_*.png"))


def test_sweep_verb_exit_codes(
    scenes: Path,
    tmp_path: Path,
    monkeypatch: pytest.MonkeyPatch,
    capsys: pytest.CaptureFixture[str],
) -> None:
    monkeypatch.setattr(sweep_pool, "default_runner", fake_runner)
    write_scenario(scenes / "ca2" / "boom.toml", "boom", 2, 10)
    grid = grid_file(scenes, '[[setup]]\nscenario = "../ca2/boom.toml"\n')
    argv = ["sweep", str(grid), "--out", str(tmp_path / "o"), "--repeat", "2", "--jobs", "1"]
    assert main([*argv, "--no-progress"]) == 1
    assert "1 run(s) failed" in capsys.readouterr().err

    bad = grid_file(scenes, '[[setup]]\nscenario = "../ca2/missing.toml"\n')
    assert main(["sweep", str(bad), "--out", str(tmp_path / "p")]) == 2
    assert "missing.toml: file not found" in capsys.readouterr().err
    assert main(["sweep", str(grid), "--out", str(tmp_path / "p"), "--repeat", "0"]) == 2
    assert main(["report", str(tmp_path / "nowhere")]) == 2
    (tmp_path / "empty").mkdir()
    assert main(["report", str(tmp_path / "empty")]) == 2
    assert "no runs.csv" in capsys.readouterr().err


def test_report_without_sweep_json_uses_runs_csv(scenes: Path, tmp_path: Path) -> None:
    grid = load_grid(grid_file(scenes, '[[setup]]\nscenarios = ["../ca2/*.toml"]\n'))
    out = tmp_path / "o"
    run_sweep(grid, out, repeat=2, jobs=1, runner=fake_runner, progress=False)
    (out / "sweep.json").unlink()
    summary = write_report(out)
    assert {s["setup"] for s in summary} == {s.name for s in grid.setups}
    assert all(not math.isnan(s["mission_time_s"]["mean"]) for s in summary)
    assert (out / "fig_ca2_time_distance.png").exists()
