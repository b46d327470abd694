"""ArduCopter over MAVSDK: the autopilot dialects, finding an ArduPilot SITL build (and
saying why there is none), the ``arducopter`` command line — then, against a real
ArduCopter SITL build (skipped, with the reason, without one): ca2 at 2 m/s on two
instances, a killed agent (its ArduCopter holds at the last target, or with the GCS
failsafe leaves GUIDED). A killed ArduCopter (its agent → ALARM) is in test_sitl_faults.py."""

from __future__ import annotations

import asyncio
import json
import sys
from pathlib import Path

import numpy as np
import pytest
from sitl_flights import CA2, SAFETY_M, flying, min_true_distance, passed_each_other

from swarm_agent.cli import main
from swarm_agent.config.profile import load_profile_text
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.geo import Origin
from swarm_agent.sitl.ardupilot import (
    ARDUPILOT_BUILD_ENV,
    BINARY,
    COPTER_DEFAULTS,
    ArduPilotInstance,
    ardupilot_unavailable_reason,
    find_ardupilot_build,
)
from swarm_agent.sitl.harness import FC_PREFIX, SitlError, SitlHarness, SitlOptions
from swarm_agent.vehicles.ardupilot import (
    ARDUCOPTER,
    PX4,
    choose_dialect,
    stream_rate_params,
)
from swarm_agent.vehicles.mavsdk_vehicle import MavsdkVehicle

ORIGIN = Origin(50.685, 10.938, 510.0)

# -- dialects ------------------------------------------------------------------------------


def test_the_heartbeat_picks_the_dialect_unless_the_profile_says() -> None:
    assert choose_dialect("auto", "ARDUPILOT") is ARDUCOPTER
    assert choose_dialect("auto", "PX4") is PX4
    # autopilot-sim says GENERIC; an unknown heartbeat keeps the PX4 behaviour.
    assert choose_dialect("auto", "GENERIC") is PX4
    assert choose_dialect("auto", "UNKNOWN") is PX4
    assert choose_dialect("ardupilot", "PX4") is ARDUCOPTER
    assert choose_dialect("px4", "ARDUPILOT") is PX4
    with pytest.raises(ValueError, match=r"vehicle\.autopilot"):
        choose_dialect("inav", "UNKNOWN")
    with pytest.raises(ValueError, match=r"vehicle\.autopilot"):
        MavsdkVehicle("udp://:14540", ORIGIN, autopilot="inav")


def test_arducopter_is_guided_with_wpnav_speed_in_cm_per_s() -> None:
    assert ARDUCOPTER.offboard_custom_mode == 4 and PX4.offboard_custom_mode == 6
    assert ARDUCOPTER.speed_param == "WPNAV_SPEED"
    assert ARDUCOPTER.speed_param_value(2.0) == pytest.approx(200.0)
    assert PX4.speed_param_value(2.0) == pytest.approx(2.0)
    assert ARDUCOPTER.mode_before_arm and not PX4.mode_before_arm
    assert ARDUCOPTER.change_speed_command and not PX4.change_speed_command
    params = stream_rate_params(1, ARDUCOPTER.stream_rates_hz)
    assert params["MAV1_POSITION"] == 10.0 and params["MAV1_EXT_STAT"] == 2.0
    assert set(stream_rate_params(2, {6: 5.0})) == {"MAV2_POSITION"}
    with pytest.raises(ValueError, match="link"):
        stream_rate_params(0, {})


def test_profile_takes_the_autopilot_and_names_a_bad_one(tmp_path: Path) -> None:
    key = tmp_path / "fleet.key"
    key.write_text("")
    base = (
        '[uav]\nid = 1\n[radio]\nurl = "udp-broadcast://127.255.255.255:47000"\n'
        f'[security]\nkey_file = "{key}"\n'
        "[mission]\norigin = {lat_deg = 50.0, lon_deg = 10.0, alt_amsl_m = 500.0}\n"
        "goals = [[10.0, 0.0]]\n"
    )
    default = load_profile_text(base + '[vehicle]\nurl = "udp://:14540"\n', "p.toml", tmp_path)
    assert default.vehicle.autopilot == "auto"
    ap = load_profile_text(
        base + '[vehicle]\nurl = "udp://:14540"\nautopilot = "ardupilot"\n', "p.toml", tmp_path
    )
    assert ap.vehicle.autopilot == "ardupilot"
    with pytest.raises(Exception, match=r"vehicle\.autopilot"):
        load_profile_text(
            base + '[vehicle]\nurl = "udp://:14540"\nautopilot = "inav"\n', "p.toml", tmp_path
        )


# -- finding a build -----------------------------------------------------------------------


def fake_build(root: Path) -> Path:
    build = root / "ardupilot"
    binary = build / BINARY
    binary.parent.mkdir(parents=True)
    binary.write_text("#!/bin/sh\nexit 0\n")
    binary.chmod(0o755)
    (build / COPTER_DEFAULTS).parent.mkdir(parents=True)
    (build / COPTER_DEFAULTS).write_text("FRAME_CLASS 1\n")
    return build


@pytest.fixture
def no_ardupilot(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A HOME without ArduPilot and no SWARM_AGENT_ARDUPILOT_BUILD."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.delenv(ARDUPILOT_BUILD_ENV, raising=False)
    return home


def test_no_build_is_reported_with_where_it_looked(no_ardupilot: Path) -> None:
    assert find_ardupilot_build() is None
    reason = ardupilot_unavailable_reason()
    assert reason is not None and "not installed" in reason and ARDUPILOT_BUILD_ENV in reason


def test_build_found_in_home_then_env_then_explicit(
    no_ardupilot: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home_build = fake_build(no_ardupilot)
    assert find_ardupilot_build() == home_build
    assert ardupilot_unavailable_reason() is None
    other = fake_build(tmp_path / "other")
    monkeypatch.setenv(ARDUPILOT_BUILD_ENV, str(other))
    assert find_ardupilot_build() == other
    assert find_ardupilot_build(tmp_path / "x") == tmp_path / "x"


def test_unusable_builds_say_why(no_ardupilot: Path, tmp_path: Path) -> None:
    assert "does not exist" in str(ardupilot_unavailable_reason(tmp_path / "missing"))
    (tmp_path / "empty").mkdir()
    assert "waf copter" in str(ardupilot_unavailable_reason(tmp_path / "empty"))
    build = fake_build(tmp_path / "nodefaults")
    (build / COPTER_DEFAULTS).unlink()
    assert "copter.parm" in str(ardupilot_unavailable_reason(build))


def test_cli_without_ardupilot_exits_2_saying_why(
    no_ardupilot: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "o"
    assert main(["sitl", str(CA2), "--out", str(out), "--autopilot", "ardupilot"]) == 2
    assert "ArduPilot SITL is not installed" in capsys.readouterr().err
    assert main(["sitl", str(CA2), "--out", str(out), "--ardupilot-build", "/x"]) == 2
    assert "needs --autopilot ardupilot" in capsys.readouterr().err
    assert not out.exists()


async def test_harness_without_ardupilot_raises_before_starting_anything(
    no_ardupilot: Path, tmp_path: Path
) -> None:
    options = SitlOptions(autopilot="ardupilot")
    async with SitlHarness(load_scenario(CA2), tmp_path / "o", options) as h:
        with pytest.raises(SitlError, match="not installed"):
            await h.launch()
        assert h.slots == []


def test_instance_command_line_and_parameters(tmp_path: Path) -> None:
    build = fake_build(tmp_path)
    inst = ArduPilotInstance(
        2,
        build,
        tmp_path / "w",
        (50.6851, 10.9381, 510.0),
        agent_port=23000,
        observer_port=23005,
        params={"FS_GCS_ENABLE": 7},
    )
    assert inst.sysid == 3 and inst.vehicle_url == "udpin://127.0.0.1:23000"
    argv = inst.argv()
    assert argv[0] == str(build / BINARY)
    opt = {argv[i]: argv[i + 1] for i in range(1, len(argv) - 1, 2)}
    assert opt["--model"] == "quad" and opt["-I"] == "2" and opt["--sysid"] == "3"
    assert opt["--home"] == "50.68510000,10.93810000,510.00,0"
    assert opt["--serial0"] == "udpclient:127.0.0.1:23000"
    assert opt["--serial1"] == "udpclient:127.0.0.1:23005"
    assert opt["--defaults"] == f"{build / COPTER_DEFAULTS},{tmp_path / 'w' / 'swarm.parm'}"
    text = inst.params_text().splitlines()
    assert "MAV1_POSITION 10" in text and "MAV2_POSITION 10" in text
    assert text[-1] == "FS_GCS_ENABLE 7"
    with pytest.raises(ValueError, match="index"):
        ArduPilotInstance(-1, build, tmp_path, (0.0, 0.0, 0.0), agent_port=1, observer_port=2)


# -- flights against ArduCopter SITL -------------------------------------------------------

NO_BUILD = ardupilot_unavailable_reason()
needs_build = pytest.mark.skipif(NO_BUILD is not None, reason=str(NO_BUILD))


def harness(out: Path, **params: float) -> SitlHarness:
    options = SitlOptions(autopilot="ardupilot", fast=True, figures=False, autopilot_params=params)
    return SitlHarness(load_scenario(CA2), out, options)


@pytest.mark.sitl
@pytest.mark.ardupilot
@needs_build
async def test_ca2_on_two_arducopters_reaches_the_goals_turning_right(tmp_path: Path) -> None:
    proc = await asyncio.create_subprocess_exec(
        sys.executable,
        "-m",
        "swarm_agent",
        "sitl",
        str(CA2),
        "--out",
        str(tmp_path),
        "--autopilot",
        "ardupilot",
        "--fast",
        stdout=asyncio.subprocess.PIPE,
        stderr=asyncio.subprocess.PIPE,
    )
    try:
        stdout, stderr = await asyncio.wait_for(proc.communicate(), 400.0)
    finally:
        if proc.returncode is None:
            proc.kill()
            await proc.wait()
    assert proc.returncode == 0, stderr.decode()[-2000:]
    print(f"\nca2/ardupilot: {stdout.decode().strip()}")
    m = json.loads((tmp_path / "metrics.json").read_text())
    assert m["autopilot"] == "ardupilot"
    assert m["all_reached"] is True, m["alarms"]
    assert m["alarms"] == {} and m["timed_out"] is False
    assert m["safety_violations"] == 0
    assert m["min_distance_m"] >= SAFETY_M
    for u in m["uavs"]:
        assert u["reached_goal"] and u["mission_time_s"] > 20.0  # ideal: 20.86 s
    # Both turn right: UAV 1 flies north (right = east), UAV 2 south (right = west).
    rows: dict[int, list[tuple[float, float]]] = {}
    with (tmp_path / "trajectory.csv").open() as fh:
        col = {name: i for i, name in enumerate(fh.readline().strip().split(","))}
        for line in fh:
            f = line.strip().split(",")
            if f[col["state"]] == "FLYING":
                rows.setdefault(int(f[col["uav"]]), []).append(
                    (float(f[col["north_m"]]), float(f[col["east_m"]]))
                )
    east1, east2 = np.asarray(rows[1])[:, 1], np.asarray(rows[2])[:, 1]
    assert east1.max() > 1.0 and east1.min() > -1.0
    assert east2.min() < -1.0 and east2.max() < 1.0
    # The autopilot itself reported its flight (GUIDED shows as OFFBOARD in MAVSDK).
    truth = [json.loads(x) for x in (tmp_path / "truth" / "uav1.jsonl").read_text().splitlines()]
    states = [r for r in truth if r.get("kind") == "state"]  # beside statustext records
    assert any(r["mode"] == "OFFBOARD" and r["down_m"] < -3.0 for r in states)


@pytest.mark.sitl
@pytest.mark.ardupilot
@needs_build
async def test_killed_agent_leaves_its_arducopter_holding_at_the_last_target(
    tmp_path: Path,
) -> None:
    """ArduCopter holds a GUIDED position target for ever (GUID_TIMEOUT covers velocity
    and acceleration targets only): the UAV whose agent died stops at its last setpoint
    and hovers there, still in GUIDED, while the other one finishes its mission."""
    loop = asyncio.get_running_loop()
    async with harness(tmp_path) as h:
        await h.launch()
        await h.start_mission()

        assert await h.wait_for(lambda: passed_each_other(h), 60.0), h.states()
        killed_s = loop.time()
        h.kill_agent(1)
        truth = h.slot(1).truth
        # Well past any failsafe timeout ArduCopter could have (FS_GCS_TIMEOUT ≥ 2 s).
        assert await h.wait_for(lambda: bool(truth.t) and truth.t[-1] > killed_s + 8.0, 30.0)
        assert flying(h, 2) or h.states()[2] in ("AT_GOAL", "LANDING", "DONE")
        run = await h.finish()
    m = run.metrics
    assert m["final_states"]["2"] == "DONE"
    assert m["exit_codes"]["1"]["agent"] == -9
    assert "2" not in m["alarms"]
    assert next(u for u in m["uavs"] if u["id"] == 2)["reached_goal"]
    after = [
        (t, v, mode)
        for t, v, mode in zip(truth.t, truth.values, truth.modes, strict=True)
        if t > killed_s + 1.0
    ]
    assert len(after) > 50
    assert {mode for _, _, mode in after} == {"OFFBOARD"}  # GUIDED all along
    values = np.asarray([v for _, v, _ in after])
    stopped = np.flatnonzero(np.hypot(values[:, 3], values[:, 4]) < 0.2)
    assert stopped.size and len(values) - stopped[0] > 30, values[:, 3:]
    held = values[stopped[0] :]
    at_kill = np.asarray([v for t, v in zip(truth.t, truth.values, strict=True) if t <= killed_s])
    print(
        f"\nstopped {np.hypot(*(held[0, :2] - at_kill[-1, :2])):.2f} m beyond the kill point, "
        f"held within {max(np.ptp(held[:, 0]), np.ptp(held[:, 1])):.2f} m for "
        f"{after[-1][0] - after[stopped[0]][0]:.0f} s"
    )
    assert np.ptp(held[:, 0]) < 1.0 and np.ptp(held[:, 1]) < 1.0
    assert (held[:, 2] < -3.0).all()  # in the air: it holds, it does not land
    traj = run.trajectory
    states = traj.states()[:, traj.index(1)]
    assert sum(str(s) == FC_PREFIX + "OFFBOARD" for s in states) > 50, set(states)
    assert min_true_distance(traj) >= SAFETY_M


@pytest.mark.sitl
@pytest.mark.ardupilot
@needs_build
async def test_killed_agent_with_the_gcs_failsafe_leaves_guided(tmp_path: Path) -> None:
    """The alternative to the hold: ArduCopter's GCS failsafe on the agent's heartbeat
    (FS_GCS_ENABLE=7 brake or land, FS_GCS_TIMEOUT=2, MAV_GCS_SYSID=1: MAVSDK's companion
    system id). When the agent dies the vehicle leaves GUIDED and stops."""
    loop = asyncio.get_running_loop()
    gcs = {"FS_GCS_ENABLE": 7.0, "FS_GCS_TIMEOUT": 2.0, "MAV_GCS_SYSID": 1.0}
    async with harness(tmp_path, **gcs) as h:
        await h.launch()
        await h.start_mission()

        assert await h.wait_for(lambda: passed_each_other(h), 60.0), h.states()
        killed_s = loop.time()
        h.kill_agent(1)
        truth = h.slot(1).truth
        assert await h.wait_for(lambda: bool(truth.t) and truth.t[-1] > killed_s + 10.0, 30.0)
        run = await h.finish()
    m = run.metrics
    assert m["final_states"]["2"] == "DONE"
    assert next(u for u in m["uavs"] if u["id"] == 2)["reached_goal"]
    after = [
        (t, v, mode)
        for t, v, mode in zip(truth.t, truth.values, truth.modes, strict=True)
        if t > killed_s
    ]
    left = next(((t, mode) for t, _, mode in after if mode != "OFFBOARD"), None)
    assert left is not None, {mode for _, _, mode in after}
    values = np.asarray([v for _, v, _ in after])
    stopped = np.flatnonzero(np.hypot(values[:, 3], values[:, 4]) < 0.2)
    assert stopped.size
    at_kill = np.asarray([v for t, v in zip(truth.t, truth.values, strict=True) if t <= killed_s])
    print(
        f"\nGCS failsafe: left GUIDED for {left[1]} {left[0] - killed_s:.2f} s after the kill; "
        f"stopped {np.hypot(*(values[stopped[0], :2] - at_kill[-1, :2])):.2f} m beyond it, "
        f"{after[stopped[0]][0] - killed_s:.2f} s after it"
    )
    assert left[0] - killed_s <= gcs["FS_GCS_TIMEOUT"] + 3.0
    assert min_true_distance(run.trajectory) >= SAFETY_M
