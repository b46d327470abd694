"""The baseline planners on the full agent (issue #15): the same scenario file flies
with each planner (real agents, simulated vehicles, GPS and radio); the potential field
deadlocks head-on where the force/torque planner does not; ``planner`` is validated in
scenarios and profiles and can be a sweep axis."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any

import pytest

from swarm_agent.config.errors import ConfigError
from swarm_agent.config.scenario import load_scenario_text
from swarm_agent.core.params import PLANNER_NAMES
from swarm_agent.experiments.runner import run_scenario
from swarm_agent.experiments.sweep import load_grid, toml_dumps

REPO = Path(__file__).resolve().parents[2]


def _with_planner(path: Path, planner: str, uav2: str | None = None, **world: Any) -> str:
    with path.open("rb") as fh:
        doc = tomllib.load(fh)
    doc["defaults"]["planner"] = planner
    if uav2 is not None:
        doc["uav"][1]["planner"] = uav2
    doc["world"].update(world)
    return toml_dumps(doc)


@pytest.mark.parametrize("planner", PLANNER_NAMES)
def test_the_same_scenario_file_flies_with_each_planner(planner: str, tmp_path: Path) -> None:
    scenario = load_scenario_text(_with_planner(REPO / "scenarios" / "ca4.toml", planner))
    assert all(scenario.params_for(u).planner == planner for u in scenario.uavs)
    metrics = run_scenario(scenario, 3, tmp_path)
    assert (tmp_path / "metrics.json").is_file() and (tmp_path / "trajectory.csv").is_file()
    assert metrics["alarms"] == [] or metrics["alarms"] == {}
    assert len(metrics["uavs"]) == 4
    if planner != "potential-field":
        assert metrics["all_reached"], metrics
        assert metrics["min_distance_m"] > 1.0


def test_potential_field_deadlocks_head_on_where_force_torque_does_not() -> None:
    ca2 = REPO / "scenarios" / "ca2.toml"
    ideal = {"gps": "ideal", "packet_loss": "none"}
    pf = run_scenario(load_scenario_text(_with_planner(ca2, "potential-field", **ideal)), 0)
    ft = run_scenario(load_scenario_text(_with_planner(ca2, "force-torque", **ideal)), 0)
    assert ft["all_reached"] and not ft["timed_out"]
    assert pf["timed_out"] and not pf["all_reached"]
    assert pf["min_distance_m"] > 5.0  # stuck, face to face, outside the safety distance


def test_a_bad_planner_is_named_with_the_allowed_values() -> None:
    text = _with_planner(REPO / "scenarios" / "ca2.toml", "orca", uav2="rvo2")
    with pytest.raises(ConfigError) as err:
        load_scenario_text(text, "x.toml")
    message = str(err.value)
    assert "planner" in message and "uav[1]" in message
    assert '"force-torque", "orca", "potential-field"' in message and '"rvo2"' in message
    # A UAV's own planner overrides [defaults].
    ok = load_scenario_text(
        _with_planner(REPO / "scenarios" / "ca2.toml", "orca", "potential-field")
    )
    assert [ok.params_for(u).planner for u in ok.uavs] == ["orca", "potential-field"]


def test_profile_behaviour_planner_is_validated(tmp_path: Path) -> None:
    from swarm_agent.config.profile import load_profile_text

    key = tmp_path / "fleet.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)

    src = (REPO / "profiles" / "uav1.toml").read_text()
    assert "[behaviour]" in src
    good = src.replace("[behaviour]", '[behaviour]\nplanner = "orca"', 1)
    profile = load_profile_text(good, "good.toml", tmp_path)
    assert profile.behaviour_params().planner == "orca"
    assert load_profile_text(src, "plain.toml", tmp_path).behaviour_params().planner == (
        "force-torque"
    )
    for value, why in (('"apf"', '"apf"'), ("3", "string")):
        bad = src.replace("[behaviour]", f"[behaviour]\nplanner = {value}", 1)
        with pytest.raises(ConfigError, match=r"behaviour\.planner") as err:
            load_profile_text(bad, "bad.toml", tmp_path)
        assert why in str(err.value)


def test_planner_is_a_sweep_axis(tmp_path: Path) -> None:
    grid = tmp_path / "g.toml"
    grid.write_text(
        f"""
name = "g"
[[product]]
scenario = "{REPO / "scenarios" / "ca2.toml"}"
name = "ca2_{{planner}}"
vary = {{ planner = ["force-torque", "orca", "potential-field"] }}
"""
    )
    g = load_grid(grid)
    assert [s.name for s in g.setups] == ["ca2_force-torque", "ca2_orca", "ca2_potential-field"]
    assert [s.overrides["planner"] for s in g.setups] == list(PLANNER_NAMES)
    grid.write_text(grid.read_text().replace('"orca"', '"rvo"'))
    with pytest.raises(ValueError, match="planner"):
        load_grid(grid)


@pytest.mark.slow
def test_the_baselines_grid_and_its_report(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    import importlib.util

    from swarm_agent.experiments.sweep import run_sweep

    grid = load_grid(REPO / "scenarios" / "grids" / "baselines.toml")
    names = [s.name for s in grid.setups]
    assert len(names) == 9 * 3 * 2 + 5 * 3
    for planner in PLANNER_NAMES:
        assert f"ca4_v3_r10_{planner}" in names and f"ca2_v2_r10_{planner}_ideal" in names
        assert f"circle16_v2_r10_{planner}" in names
    ideal = [s for s in grid.setups if s.name.endswith("_ideal")]
    assert all(s.overrides["world.gps"] == "ideal" for s in ideal) and len(ideal) == 27

    # One real run per planner of the 2 m/s head-on with ideal information, then the report.
    out = tmp_path / "sweep"
    run_sweep(grid, out, repeat=1, jobs=1, progress=False, only=r"^ca2_v2_r10_.*_ideal$")
    spec = importlib.util.spec_from_file_location(
        "baselines_report", REPO / "tools" / "baselines_report.py"
    )
    assert spec is not None and spec.loader is not None
    report = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(report)
    assert report.main([str(out), "--per-setup"]) == 0
    text = capsys.readouterr().out
    rows = [line for line in text.splitlines() if line.startswith("| ca, ideal |")]
    assert [r.split("|")[2].strip() for r in rows] == list(PLANNER_NAMES)
    pf = next(r for r in rows if "potential-field" in r)
    assert pf.split("|")[7].strip() == "0%" and pf.split("|")[8].strip() == "1"  # deadlocked
    ft = next(r for r in rows if "force-torque" in r)
    assert ft.split("|")[7].strip() == "100%"
    assert (out / "baselines.png").stat().st_size > 10_000
