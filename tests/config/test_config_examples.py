"""The shipped example profiles and scenario files load, and match SPEC §9."""

from __future__ import annotations

import itertools
import math
import os
import re
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from pydantic import BaseModel

from swarm_agent.config import Profile, Scenario, load_profile, load_scenario
from swarm_agent.config.errors import keys_at

ROOT = Path(__file__).resolve().parents[2]
# Fleet files (fleet*.toml) are not mission profiles; tests/fleet checks them.
PROFILES = sorted(p for p in (ROOT / "profiles").glob("*.toml") if not p.name.startswith("fleet"))
# Scenario files (tools/gen_scenarios.py); scenarios/grids/ holds sweep grids, another format.
SCENARIO_DIRS = ("ca2", "ca3", "ca4", "fl2", "fl3", "fca", "extra")
SCENARIOS = sorted(
    [*(ROOT / "scenarios").glob("*.toml")]
    + [p for d in SCENARIO_DIRS for p in (ROOT / "scenarios" / d).glob("*.toml")]
)


def _rel(path: Path) -> str:
    return str(path.relative_to(ROOT))


@pytest.fixture
def profile_copies(tmp_path: Path) -> Path:
    """The example profiles copied beside a fresh fleet key (keys are never committed)."""
    for path in PROFILES:
        shutil.copy(path, tmp_path / path.name)
    key = tmp_path / "fleet.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)
    return tmp_path


def test_examples_exist() -> None:
    assert {p.name for p in PROFILES} >= {"uav1.toml", "uav2.toml", "uav3.toml", "uav4.toml"}
    assert len(SCENARIOS) == 52


@pytest.mark.parametrize("name", [p.name for p in PROFILES])
def test_example_profile_loads(profile_copies: Path, name: str) -> None:
    profile = load_profile(profile_copies / name)
    assert profile.key_file == profile_copies / "fleet.key"
    assert profile.logging.dir.is_relative_to(profile_copies)


def test_ca4_profiles_fly_the_ca4_scenario(profile_copies: Path) -> None:
    scenario = load_scenario(ROOT / "scenarios" / "ca4.toml")
    for spec in scenario.uavs:
        profile = load_profile(profile_copies / f"uav{spec.id}.toml")
        assert (profile.id, profile.name) == (spec.id, f"uav{spec.id}")
        assert profile.vehicle.sim_start == spec.start
        assert profile.goals_ned() == spec.goals
        assert profile.radio.url == "udp-broadcast://:47000"
        params = profile.behaviour_params()
        assert params.max_speed_mps == scenario.params_for(spec).max_speed_mps
        assert params.reaction_distance_m == scenario.params_for(spec).reaction_distance_m


@pytest.mark.parametrize("path", SCENARIOS, ids=_rel)
def test_shipped_scenario_loads_without_warnings(path: Path) -> None:
    scenario = load_scenario(path)
    assert scenario.warnings == []
    if path.parent.name != "scenarios":
        assert scenario.name == path.stem
    for spec in scenario.uavs:
        scenario.params_for(spec)
    # Generous: at least twice the ideal time of the longest path at cruise speed.
    longest = max(_path(s.start, s.goals) for s in scenario.uavs)
    speed = scenario.params_for(scenario.uavs[0]).max_speed_mps
    assert scenario.duration_limit_s >= 2 * longest / speed + 30


def _path(start: tuple[float, float], goals: list[tuple[float, float]]) -> float:
    points = [start, *goals]
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


def _load(rel: str) -> Scenario:
    return load_scenario(ROOT / "scenarios" / rel)


def _grid(setup: str) -> dict[str, Scenario]:
    return {p.stem: load_scenario(p) for p in sorted((ROOT / "scenarios" / setup).glob("*.toml"))}


@pytest.mark.parametrize(
    ("setup", "reactions", "n", "path_m"),
    [("ca2", (5, 10, 15), 2, 40.0), ("ca3", (5, 10), 3, 20.0), ("ca4", (5, 10), 4, 28.284)],
)
def test_collision_avoidance_grids(
    setup: str, reactions: tuple[int, ...], n: int, path_m: float
) -> None:
    grid = _grid(setup)
    assert set(grid) == {f"{setup}_v{v}_r{r}" for v in (1, 2, 3) for r in reactions}
    for name, scenario in grid.items():
        v, r = (int(x) for x in re.findall(r"_v(\d+)_r(\d+)", name)[0])
        assert len(scenario.uavs) == n
        for spec in scenario.uavs:
            params = scenario.params_for(spec)
            assert (params.max_speed_mps, params.reaction_distance_m) == (v, r)
            assert params.safety_distance_m == 5.0 and params.comm_period_s == 1.0
            assert spec.flock == 0
            assert _path(spec.start, spec.goals) == pytest.approx(path_m, abs=0.01)
        # Each UAV flies through the centre of the formation to the opposite point.
        cn = sum(s.start[0] for s in scenario.uavs) / n
        ce = sum(s.start[1] for s in scenario.uavs) / n
        for spec in scenario.uavs:
            (gn, ge), (sn, se) = spec.goals[-1], spec.start
            assert math.hypot(gn - (2 * cn - sn), ge - (2 * ce - se)) < 0.01


def test_ca3_is_a_circle_of_radius_10() -> None:
    scenario = _load("ca3/ca3_v2_r10.toml")
    for spec in scenario.uavs:
        assert math.hypot(*spec.start) == pytest.approx(10.0, abs=0.01)
    a, b, c = (s.start for s in scenario.uavs)
    assert math.dist(a, b) == pytest.approx(math.dist(b, c), abs=0.01)


@pytest.mark.parametrize(("setup", "n"), [("fl2", 2), ("fl3", 3)])
def test_flocking_grids(setup: str, n: int) -> None:
    grid = _grid(setup)
    ranges = {2.5: "2.5", 5.0: "5", 7.5: "7.5"}
    assert set(grid) == {f"{setup}_v{v}_f{f}" for v in (1, 2, 3) for f in ranges.values()}
    preset = {1: 5.0, 2: 10.0, 3: 15.0}
    for name, scenario in grid.items():
        members = scenario.flocks()
        assert list(members) == [1] and len(members[1]) == n
        assert len({s.goals[-1] for s in scenario.uavs}) == 1
        for spec in scenario.uavs:
            params = scenario.params_for(spec)
            assert name.endswith(f"_v{params.max_speed_mps:g}_f{ranges[params.flock_range]}")
            assert params.reaction_distance_m == preset[int(params.max_speed_mps)]
            assert params.min_flock_distance_m == 2.0


@pytest.mark.parametrize(
    ("setup", "flock_sizes", "singles"),
    [("fca-a", [2], 1), ("fca-b", [3], 1), ("fca-c", [2, 2], 0)],
)
def test_flock_collision_avoidance(setup: str, flock_sizes: list[int], singles: int) -> None:
    scenario = _load(f"fca/{setup}_v2_r10_f5.toml")
    flocks = scenario.flocks()
    assert sorted(len(m) for m in flocks.values()) == flock_sizes
    assert sum(1 for s in scenario.uavs if s.flock == 0) == singles
    for spec in scenario.uavs:
        params = scenario.params_for(spec)
        assert (params.max_speed_mps, params.reaction_distance_m, params.flock_range) == (2, 10, 5)
        assert params.desired_flock_distance_m == 7.0 and params.max_flock_distance_m == 12.0
    # Head-on: the groups' goals point at each other.
    goals = {s.goals[-1] for s in scenario.uavs}
    assert goals == {(50.0, 0.0), (0.0, 0.0)}


def test_convenience_copies_match_the_grid() -> None:
    for setup in ("ca2", "ca4"):
        top, grid = _load(f"{setup}.toml"), _load(f"{setup}/{setup}_v2_r10.toml")
        assert top.name == setup
        assert top.uavs == grid.uavs and top.defaults == grid.defaults


def test_generated_files_are_current() -> None:
    result = subprocess.run(
        [sys.executable, str(ROOT / "tools" / "gen_scenarios.py"), "--check"],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, result.stderr


def test_generator_check_detects_missing_files(tmp_path: Path) -> None:
    result = subprocess.run(
        [
            sys.executable,
            str(ROOT / "tools" / "gen_scenarios.py"),
            "--check",
            "--out",
            str(tmp_path),
        ],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 1
    assert "ca2/ca2_v1_r5.toml" in result.stderr


def _documented_keys(model: type[BaseModel], loc: tuple[str, ...] = ()) -> set[str]:
    out: set[str] = set()
    for key in keys_at(model, loc):
        out |= {key} | _documented_keys(model, (*loc, key))
    return out


@pytest.mark.parametrize("model", [Profile, Scenario])
def test_readme_documents_every_key(model: type[BaseModel]) -> None:
    readme = (ROOT / "profiles" / "README.md").read_text(encoding="utf-8")
    missing = sorted(
        k for k in _documented_keys(model) if f"`{k}`" not in readme and f"`[{k}]`" not in readme
    )
    assert missing == []
