"""Tests for ``swarm-agent distances``, run as a real process."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from swarm_agent.cli.distances import distance_table_text


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "swarm_agent", "distances", *args],
        capture_output=True,
        text=True,
        timeout=60,
    )


def test_json_output() -> None:
    r = run_cli("--max-speed", "2", "--json")
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["max_speed_mps"] == 2.0
    assert out["braking_distance_m"] == pytest.approx(5.570, abs=0.005)
    assert out["reaction_distance_m"] == pytest.approx(11.570, abs=0.005)
    assert out["preset_reaction_distance_m"] == 10.0
    assert out["flock_range_m"] == 5.0
    assert out["desired_flock_distance_m"] == 7.0
    assert out["max_flock_distance_m"] == 12.0
    for key in ("accel_mps2", "jerk_mps3", "comm_period_s", "gps_hacc_m", "min_flock_distance_m"):
        assert key in out


def test_json_output_without_preset_and_custom_inputs() -> None:
    r = run_cli(
        "--max-speed",
        "2.5",
        "--accel",
        "3",
        "--jerk",
        "5",
        "--comm-period",
        "0.5",
        "--gps-hacc",
        "0.5",
        "--min-flock-distance",
        "1.5",
        "--json",
    )
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["preset_reaction_distance_m"] is None
    assert out["flock_basis"] == "computed"
    assert out["jerk_mps3"] == 5.0
    assert out["next_message_distance_m"] == pytest.approx(2.5)
    assert out["gps_hacc_2sigma_m"] == pytest.approx(1.0)
    assert out["flock_range_m"] == pytest.approx(out["reaction_distance_m"] / 2)
    assert out["desired_flock_distance_m"] == pytest.approx(1.5 + out["flock_range_m"])


def test_text_output() -> None:
    r = run_cli("--max-speed", "3")
    assert r.returncode == 0, r.stderr
    assert "reaction distance" in r.stdout
    assert "11.033" in r.stdout  # braking at 6 m/s
    assert "15.000" in r.stdout  # the preset
    assert "17.000" in r.stdout  # max flock distance


@pytest.mark.parametrize(
    ("args", "option"),
    [
        (["--max-speed", "0"], "--max-speed"),
        (["--max-speed", "-1"], "--max-speed"),
        (["--max-speed", "nan"], "--max-speed"),
        (["--max-speed", "2", "--jerk", "0"], "--jerk"),
        (["--max-speed", "2", "--accel", "-1"], "--accel"),
        (["--max-speed", "2", "--comm-period", "0"], "--comm-period"),
        (["--max-speed", "2", "--gps-hacc", "-1"], "--gps-hacc"),
        (["--max-speed", "2", "--min-flock-distance", "0"], "--min-flock-distance"),
        (["--max-speed", "fast"], "--max-speed"),
        ([], "--max-speed"),
    ],
)
def test_bad_arguments_exit_2_naming_the_option(args: list[str], option: str) -> None:
    r = run_cli(*args)
    assert r.returncode == 2
    assert option in r.stderr
    assert r.stdout == ""


def test_distance_table_text() -> None:
    text = distance_table_text()
    lines = text.splitlines()
    rows = [line.split() for line in lines if line.strip()[:3] in ("1.0", "2.0", "3.0")]
    assert [row[0] for row in rows] == ["1.0", "2.0", "3.0"]
    # speed, v_rel, brake, reaction, preset, range, desired, max
    assert [row[2] for row in rows] == ["1.855", "5.570", "11.033"]
    assert [row[4] for row in rows] == ["5.0", "10.0", "15.0"]
    assert [row[5:] for row in rows] == [
        ["2.50", "4.50", "7.00"],
        ["5.00", "7.00", "12.00"],
        ["7.50", "9.50", "17.00"],
    ]
