"""``[[fault]]`` tables in scenario files and the compact fault option: every kind
parses, and bad input is refused with the field named."""

from __future__ import annotations

from pathlib import Path

import pytest

from swarm_agent.config import ConfigError, load_scenario, load_scenario_text
from swarm_agent.config.fault_option import parse_fault_option
from swarm_agent.config.scenario import FAULT_KINDS, FaultBurst, FaultLoss, FaultStarve
from swarm_agent.experiments.sweep import load_grid

ROOT = Path(__file__).resolve().parents[2]
BASE = """\
name = "t"
duration_limit_s = 100
[[uav]]
id = 1
start = [0.0, 0.0]
goals = [[20.0, 0.0]]
[[uav]]
id = 2
start = [20.0, 0.0]
goals = [[0.0, 0.0]]
"""

ONE_OF_EACH = {
    "loss": "p = 0.3",
    "burst": "p_enter = 0.1\np_exit = 0.5",
    "latency": "mean_s = 2.0\njitter_s = 1.0",
    "duplicate": "p = 0.5",
    "reorder": "p = 0.3\ndelay_s = 1.5",
    "silent": "uav = 2\nat_s = 20",
    "radio_dead": "uav = 2\nat_s = 20",
    "gps_glitch": "uav = 1\nat_s = 15\njump_m = 5\nduration_s = 3",
    "clock_skew": "uav = 2\noffset_s = 0.5",
    "stale_telemetry": "uav = 1\nat_s = 20",
    "link_drop": "uav = 1\nat_s = 20",
    "task_raise": "uav = 1\nat_s = 20",
    "starve": "block_s = 0.3\nevery_s = 1.0",
}


def _with(fault: str) -> str:
    return BASE + "[[fault]]\n" + fault + "\n"


def _error(text: str) -> str:
    with pytest.raises(ConfigError) as info:
        load_scenario_text(text, "s.toml")
    return str(info.value)


def test_every_kind_is_covered_here() -> None:
    assert set(ONE_OF_EACH) == set(FAULT_KINDS)


@pytest.mark.parametrize("kind", FAULT_KINDS)
def test_each_kind_parses(kind: str) -> None:
    scenario = load_scenario_text(_with(f'kind = "{kind}"\n{ONE_OF_EACH[kind]}'))
    assert [f.kind for f in scenario.fault] == [kind]


def test_fields_and_defaults() -> None:
    s = load_scenario_text(_with('kind = "burst"\np_enter = 0.1\np_exit = 0.5\nuav = 2'))
    (f,) = s.fault
    assert isinstance(f, FaultBurst)
    assert (f.uav, f.loss_bad, f.loss_good, f.at_s, f.duration_s) == (2, 1.0, 0.0, None, None)


def test_no_faults_by_default() -> None:
    assert load_scenario_text(BASE).fault == []


@pytest.mark.parametrize(
    ("fault", "expected"),
    [
        (
            'kind = "los"\np = 0.1',
            "fault[0].kind: unknown fault kind \"los\"; did you mean 'loss'?",
        ),
        ('kind = "banana"', 'fault[0].kind: unknown fault kind "banana" (one of "loss"'),
        ("p = 0.1", "fault[0].kind: is required"),
        ('kind = "loss"\nq = 0.1\np = 0.1', 'fault[0].q: unknown key for kind "loss"'),
        ('kind = "loss"\npp = 0.1\np = 0.1', "did you mean 'p'?"),
        ('kind = "loss"', "fault[0].p: is required"),
        ('kind = "loss"\np = 1.5', "fault[0].p: must be <= 1 (got 1.5)"),
        ('kind = "loss"\np = "lots"', "fault[0].p: must be a number"),
        ('kind = "silent"\nuav = 2', "fault[0].at_s: is required"),
        ('kind = "silent"\nat_s = 2', "fault[0].uav: is required"),
        ('kind = "silent"\nuav = 7\nat_s = 2', "fault[0].uav: no UAV with id 7"),
        (
            'kind = "link_drop"\nuav = 1\nat_s = 2\nduration_s = 3',
            "fault[0].duration_s: unknown key",
        ),
        ('kind = "link_drop"\nuav = 1\nat_s = 2\nfailsafe = "pray"', "fault[0].failsafe: must be"),
        ('kind = "starve"\nblock_s = 2\nevery_s = 1', "fault[0].block_s: must be < every_s = 1"),
        ('kind = "latency"\nmean_s = -1', "fault[0].mean_s: must be >= 0"),
        ('kind = "gps_glitch"\nuav = 1\nat_s = 1\njump_m = 0', "fault[0].jump_m: must be > 0"),
    ],
)
def test_bad_faults_name_the_field(fault: str, expected: str) -> None:
    message = _error(_with(fault))
    assert message.startswith("s.toml: fault[0]")
    assert expected in message


def test_second_fault_is_named_by_index() -> None:
    text = BASE + '[[fault]]\nkind = "loss"\np = 0.1\n[[fault]]\nkind = "loss"\np = 2\n'
    assert "fault[1].p: must be <= 1" in _error(text)


def test_fault_must_be_an_array_of_tables() -> None:
    assert "fault: must be a list" in _error("fault = 3\n" + BASE)


def test_option_syntax() -> None:
    specs = parse_fault_option("loss:p=0.3; starve:block_s=0.2,every_s=1 ;")
    assert isinstance(specs[0], FaultLoss) and specs[0].p == 0.3
    assert isinstance(specs[1], FaultStarve) and specs[1].every_s == 1.0
    assert parse_fault_option("") == []


@pytest.mark.parametrize(
    ("text", "expected"),
    [
        ("lossy:p=0.3", "fault[0].kind: unknown fault kind 'lossy'"),
        ("loss:p", "fault[0]: expected KEY=VALUE, got 'p'"),
        ("loss:p=2", "fault[0].p: must be <= 1 (got 2)"),
        ("loss:p=0.1;loss:p=x", "fault[1].p: must be a number"),
        ("loss:p=0.1,z=1", "fault[0].z: unknown key"),
    ],
)
def test_option_errors(text: str, expected: str) -> None:
    with pytest.raises(ValueError, match="fault option") as info:
        parse_fault_option(text)
    assert expected in str(info.value)


def test_shipped_fault_scenarios_and_grid_load() -> None:
    files = sorted((ROOT / "scenarios" / "faults").glob("*.toml"))
    assert len(files) >= 15
    kinds = {f.kind for path in files for f in load_scenario(path).fault}
    assert kinds == set(FAULT_KINDS)
    grid = load_grid(ROOT / "scenarios" / "grids" / "faults.toml")
    assert {s.name for s in grid.setups} == {p.stem for p in files}
