"""Self-organised landing in the simulator (issue #19): a flock of five lands at one goal
with ``landing = "pads"``, none under the safety distance of another while airborne."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_agent.config import ConfigError, load_scenario, load_scenario_text
from swarm_agent.experiments.runner import run_scenario

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]


def test_a_flock_of_five_lands_on_five_pads_apart() -> None:
    sc = load_scenario(REPO / "scenarios" / "landing" / "flock5_pads.toml")
    assert all(sc.params_for(u).landing == "pads" for u in sc.uavs)
    m = run_scenario(sc, seed=0)
    air = m["airborne"]
    assert air["safety_violations"] == 0, air["violations"]
    assert m["all_reached"]
    (area,) = m["landing_areas"]
    assert area["uavs"] == [1, 2, 3, 4, 5]
    assert area["all_landed"] and area["landed"] == 5
    # From the first arrival on, no two airborne closer than the safety distance.
    assert area["pairs_under_safety"] == 0, area
    assert area["min_distance_m"] >= 5.0
    assert m["landing_time_s"] == area["landing_time_s"] > 0.0


def test_landing_names_its_allowed_values() -> None:
    text = (REPO / "scenarios" / "landing" / "flock3_pads.toml").read_text()
    with pytest.raises(ConfigError) as err:
        load_scenario_text(text.replace('landing = "pads"', 'landing = "ring"'), "x.toml")
    message = str(err.value)
    assert "landing" in message and '"goal", "pads"' in message and '"ring"' in message
    one = text.replace("id = 2\n", 'id = 2\nlanding = "goal"\n', 1)
    sc = load_scenario_text(one, "y.toml")
    assert [sc.params_for(u).landing for u in sc.uavs] == ["pads", "goal", "pads"]
