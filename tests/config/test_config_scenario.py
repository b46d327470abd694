"""Scenario files: the SPEC §10 format, merging of behaviour keys, errors and warnings."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import pytest

from swarm_agent.config import ConfigError, Scenario, load_scenario, load_scenario_text
from swarm_agent.config.scenario import DEFAULT_ORIGIN
from swarm_agent.core.params import BehaviourParams

# The example of SPEC §10, verbatim.
SPEC_EXAMPLE = """\
name = "ca2"
duration_limit_s = 180          # a run that has not finished by then is a failure

[defaults]                      # any behaviour key of a mission profile, for every UAV
max_speed_mps = 2.0
reaction_distance_m = 10.0
safety_distance_m = 5.0
comm_period_s = 1.0

[world]
gps = "measured"                # "ideal" | "measured" (the section 8 GPS model)
packet_loss = "xbee"            # "none" | "xbee" (distance model of section 8) | a probability 0..1

[[uav]]
id = 1
start = [0.0, 0.0]              # north, east in metres from the origin
goals = [[40.0, 0.0]]           # visited in order
flock = 0                       # 0 flies alone; UAVs sharing a non-zero number form a flock
# any behaviour key may also be set per UAV, overriding [defaults]
"""

HEAD = 'name = "t"\nduration_limit_s = 100\n'


def uav(
    uav_id: int | None, start: str = "[0.0, 0.0]", goals: str = "[[40.0, 0.0]]", **extra: object
) -> str:
    lines = ["[[uav]]"]
    if uav_id is not None:
        lines.append(f"id = {uav_id}")
    lines += [f"start = {start}", f"goals = {goals}"]
    lines += [f"{k} = {v}" for k, v in extra.items()]
    return "\n".join(lines) + "\n"


def two(**extra: Any) -> str:
    return HEAD + uav(1, **extra) + uav(2, start="[40.0, 0.0]", goals="[[0.0, 0.0]]")


def error_of(text: str) -> ConfigError:
    with pytest.raises(ConfigError) as info:
        load_scenario_text(text, "s.toml")
    return info.value


def issues(text: str) -> dict[str, str]:
    return {i.field: i.message for i in error_of(text).issues}


def test_spec_example_loads() -> None:
    scenario = load_scenario_text(SPEC_EXAMPLE, "ca2.toml")
    assert isinstance(scenario, Scenario)
    assert (scenario.name, scenario.duration_limit_s) == ("ca2", 180.0)
    assert (scenario.world.gps, scenario.world.packet_loss) == ("measured", "xbee")
    (spec,) = scenario.uavs
    assert (spec.id, spec.start, spec.goals, spec.flock) == (1, (0.0, 0.0), [(40.0, 0.0)], 0)
    assert scenario.params_for(spec) == BehaviourParams(
        max_speed_mps=2.0, reaction_distance_m=10.0, safety_distance_m=5.0, comm_period_s=1.0
    )
    assert scenario.warnings == []
    assert scenario.source == "ca2.toml"


def test_world_defaults_and_extensions() -> None:
    scenario = load_scenario_text(HEAD + uav(1), "s.toml")
    world = scenario.world
    assert (world.gps, world.packet_loss, world.latency_s, world.jitter_s) == (
        "ideal",
        "none",
        0,
        0,
    )
    assert world.wind_mps == (0.0, 0.0) and world.seed is None and world.origin == DEFAULT_ORIGIN
    text = (
        HEAD
        + "[world]\npacket_loss = 0.25\nlatency_s = 0.05\njitter_s = 0.02\nwind_mps = [1.0, -2]\n"
        + "gust_mps = 0.5\nseed = 7\norigin = { lat_deg = 47.0, lon_deg = 8.0, alt_amsl_m = 400 }\n"
        + uav(1)
    )
    world = load_scenario_text(text, "s.toml").world
    assert world.packet_loss == 0.25 and world.wind_mps == (1.0, -2.0) and world.seed == 7
    assert (world.latency_s, world.jitter_s, world.gust_mps) == (0.05, 0.02, 0.5)
    assert world.origin.lat_deg == 47.0


def test_gps_common_share_defaults_to_independent_errors_and_is_checked() -> None:
    assert load_scenario_text(HEAD + uav(1), "s.toml").world.gps_common_share == 0.0
    text = HEAD + '[world]\ngps = "measured"\ngps_common_share = 0.8\n' + uav(1)
    assert load_scenario_text(text, "s.toml").world.gps_common_share == 0.8
    bad = issues(HEAD + "[world]\ngps_common_share = 1.5\n" + uav(1))
    assert list(bad) == ["world.gps_common_share"]


def test_params_merge_defaults_and_overrides() -> None:
    text = (
        HEAD
        + "[defaults]\nmax_speed_mps = 2.0\nreaction_distance_m = 10.0\n"
        + uav(1, reaction_distance_m=15.0)
        + uav(2, start="[40.0, 0.0]", max_speed_mps=1)
    )
    scenario = load_scenario_text(text, "s.toml")
    p1, p2 = scenario.params_for(1), scenario.params_for(scenario.uavs[1])
    assert (p1.max_speed_mps, p1.reaction_distance_m, p1.flock_range) == (2.0, 15.0, 7.5)
    assert (p2.max_speed_mps, p2.reaction_distance_m, p2.flock_range) == (1.0, 10.0, 5.0)
    assert p1.safety_distance_m == BehaviourParams().safety_distance_m
    with pytest.raises(KeyError):
        scenario.params_for(9)


def test_unknown_keys_name_the_uav() -> None:
    text = (
        HEAD + "colour = 1\n[world]\nwindy = true\n" + uav(1) + uav(3, start="[40.0, 0.0]", speed=2)
    )
    assert issues(text) == {
        "colour": "unknown key",
        "world.windy": "unknown key (did you mean 'wind_mps'?)",
        "uav[1] (id 3).speed": "unknown key",
    }


def test_misspelt_behaviour_key_gets_a_hint() -> None:
    found = issues(HEAD + "[defaults]\nreaction_distnce_m = 5.0\n" + uav(1))
    assert found == {
        "defaults.reaction_distnce_m": "unknown key (did you mean 'reaction_distance_m'?)"
    }


def test_missing_goal() -> None:
    text = HEAD + uav(1) + "[[uav]]\nid = 3\nstart = [40.0, 0.0]\n"
    assert issues(text) == {"uav[1] (id 3).goals": "is required"}
    found = issues(HEAD + uav(2, goals="[]"))
    assert found == {"uav[0] (id 2).goals": "must have at least 1 item (got 0)"}


def test_uav_without_id_is_named_by_index() -> None:
    assert issues(HEAD + uav(None)) == {"uav[0].id": "is required"}


def test_no_uavs() -> None:
    assert issues(HEAD) == {"uav": "is required"}


def test_duplicate_ids() -> None:
    text = HEAD + uav(1) + uav(2, start="[20.0, 0.0]") + uav(1, start="[40.0, 0.0]")
    assert issues(text) == {"uav[2] (id 1).id": "duplicate id (also uav[0])"}


@pytest.mark.parametrize(
    ("text", "field", "message"),
    [
        (two(max_speed_mps=-1), "uav[0] (id 1).max_speed_mps", "must be > 0 (got -1)"),
        (two(flock=-1), "uav[0] (id 1).flock", "must be >= 0 (got -1)"),
        (
            two(start="[1.0, 2.0, 3.0]"),
            "uav[0] (id 1).start",
            "must be [north_m, east_m], two numbers (got [1, 2, 3])",
        ),
        (two(goals="[[1.0, 'a']]"), "uav[0] (id 1).goals[0][1]", 'must be a number (got "a")'),
        (
            two(neighbor_ttl_s=0.5),
            "uav[0] (id 1).neighbor_ttl_s",
            "must be >= comm_period_s = 1 (got 0.5)",
        ),
        (HEAD.replace("100", "-5") + uav(1), "duration_limit_s", "must be > 0 (got -5)"),
        (HEAD.replace('"t"', '""') + uav(1), "name", "must not be empty"),
        (
            HEAD + '[world]\ngps = "perfect"\n' + uav(1),
            "world.gps",
            "must be 'ideal' or 'measured' (got \"perfect\")",
        ),
        (
            HEAD + "[world]\npacket_loss = 1.5\n" + uav(1),
            "world.packet_loss",
            'must be "none", "xbee" or a probability 0..1 (got 1.5)',
        ),
        (
            HEAD + '[world]\npacket_loss = "wifi"\n' + uav(1),
            "world.packet_loss",
            'must be "none", "xbee" or a probability 0..1 (got "wifi")',
        ),
        (HEAD + "[world]\njitter_s = -0.1\n" + uav(1), "world.jitter_s", "must be >= 0 (got -0.1)"),
        (
            HEAD + "[defaults]\nsafety_distance_m = 0\n" + uav(1),
            "defaults.safety_distance_m",
            "must be > 0 (got 0)",
        ),
        (HEAD + uav(65536), "uav[0] (id 65536).id", "must be <= 65535 (got 65536)"),
    ],
)
def test_values_out_of_range(text: str, field: str, message: str) -> None:
    assert issues(text) == {field: message}


def test_error_lines_name_the_file() -> None:
    err = error_of(two(max_speed_mps=-1))
    assert str(err) == "s.toml: uav[0] (id 1).max_speed_mps: must be > 0 (got -1)"


def test_overlapping_starts_are_a_warning() -> None:
    text = HEAD + uav(1) + uav(2, start="[3.0, 0.0]") + uav(3, start="[0.0, 20.0]")
    scenario = load_scenario_text(text, "s.toml")
    assert scenario.warnings == [
        "s.toml: uav[0] (id 1) and uav[1] (id 2) start 3.00 m apart, inside the safety distance 5 m"
    ]


def test_overlap_uses_the_larger_safety_distance() -> None:
    text = HEAD + uav(1, safety_distance_m=8.0) + uav(2, start="[6.0, 0.0]")
    (warning,) = load_scenario_text(text, "s.toml").warnings
    assert "safety distance 8 m" in warning


def test_flock_members_use_the_minimum_flock_distance() -> None:
    close = HEAD + uav(1, flock=1) + uav(2, start="[0.0, 3.0]", flock=1)
    assert load_scenario_text(close, "s.toml").warnings == []
    too_close = HEAD + uav(1, flock=1) + uav(2, start="[0.0, 1.0]", flock=1)
    (warning,) = load_scenario_text(too_close, "s.toml").warnings
    assert "inside the minimum flock distance 2 m" in warning


def test_flock_with_different_goals_is_a_warning() -> None:
    text = HEAD + uav(1, flock=2) + uav(2, start="[0.0, 7.0]", goals="[[40.0, 7.0]]", flock=2)
    scenario = load_scenario_text(text, "s.toml")
    (warning,) = scenario.warnings
    assert "flock 2 (ids 1, 2)" in warning
    assert [s.id for s in scenario.flocks()[2]] == [1, 2]


def test_goal_at_the_start_is_a_warning() -> None:
    (warning,) = load_scenario_text(HEAD + uav(1, goals="[[0.5, 0.0]]"), "s.toml").warnings
    assert warning == "s.toml: uav[0] (id 1).goals[0]: is at the start already"


def test_load_scenario_file_errors(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"missing\.toml: no such file$"):
        load_scenario(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("name = \n", encoding="utf-8")
    with pytest.raises(ConfigError, match=r"bad\.toml: invalid TOML: .*line 1"):
        load_scenario(bad)
    good = tmp_path / "good.toml"
    good.write_text(SPEC_EXAMPLE, encoding="utf-8")
    assert load_scenario(good).source == str(good)
