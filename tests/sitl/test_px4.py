"""PX4 SITL support: finding a build (and saying clearly why there is none), the SIH
instance's command line and environment, and the MAVLink observer that records the
trajectory of a PX4 run — tested against the simulated autopilot, which speaks the
same MAVLink. The flights themselves against PX4 are the ``px4`` cases of
test_harness.py and test_sitl_faults.py (skipped, with the reason, without a build)."""

from __future__ import annotations

import asyncio
import contextlib
import json
import sys
from pathlib import Path

import pytest

from swarm_agent.cli import main
from swarm_agent.config.scenario import load_scenario
from swarm_agent.core.geo import Origin
from swarm_agent.sitl.harness import (
    Child,
    SitlError,
    SitlHarness,
    SitlOptions,
    TruthTrack,
    pick_ports,
)
from swarm_agent.sitl.px4 import (
    PX4_BUILD_ENV,
    MavlinkObserver,
    Px4Instance,
    autopilot_faults,
    find_px4_build,
    px4_unavailable_reason,
    sih_home_env,
)

ROOT = Path(__file__).resolve().parents[2]
CA2 = ROOT / "scenarios" / "ca2.toml"
ORIGIN = Origin(50.685, 10.938, 510.0)


def fake_build(root: Path, *, airframe: bool = True) -> Path:
    build = root / "build" / "px4_sitl_default"
    (build / "bin").mkdir(parents=True)
    px4 = build / "bin" / "px4"
    px4.write_text("#!/bin/sh\nexit 0\n")
    px4.chmod(0o755)
    airframes = build / "etc" / "init.d-posix" / "airframes"
    airframes.mkdir(parents=True)
    if airframe:
        (airframes / "10040_sihsim_quadx").write_text("# SIH\n")
    return build


@pytest.fixture
def no_px4(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A HOME without PX4 and no SWARM_AGENT_PX4_BUILD."""
    home = tmp_path / "home"
    home.mkdir()
    monkeypatch.setenv("HOME", str(home))
    monkeypatch.delenv(PX4_BUILD_ENV, raising=False)
    return home


def test_no_build_is_reported_with_where_it_looked(no_px4: Path) -> None:
    assert find_px4_build() is None
    reason = px4_unavailable_reason()
    assert reason is not None and "not installed" in reason and PX4_BUILD_ENV in reason


def test_build_found_in_home_then_env_then_explicit(
    no_px4: Path, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    home_build = fake_build(no_px4 / "PX4-Autopilot")
    assert find_px4_build() == home_build
    assert px4_unavailable_reason() is None
    other = fake_build(tmp_path / "other")
    monkeypatch.setenv(PX4_BUILD_ENV, str(other))
    assert find_px4_build() == other
    explicit = tmp_path / "explicit"
    assert find_px4_build(explicit) == explicit


def test_unusable_builds_say_why(no_px4: Path, tmp_path: Path) -> None:
    empty = tmp_path / "empty"
    empty.mkdir()
    assert "no executable" in str(px4_unavailable_reason(empty))
    assert "does not exist" in str(px4_unavailable_reason(tmp_path / "missing"))
    old = fake_build(tmp_path / "old", airframe=False)
    assert "no SIH airframe" in str(px4_unavailable_reason(old))


def test_cli_without_px4_exits_2_saying_why(
    no_px4: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["sitl", str(CA2), "--out", str(tmp_path / "o"), "--autopilot", "px4"]) == 2
    err = capsys.readouterr().err
    assert "PX4 SITL is not installed" in err
    assert not (tmp_path / "o").exists()


async def test_harness_without_px4_raises_before_starting_anything(
    no_px4: Path, tmp_path: Path
) -> None:
    options = SitlOptions(autopilot="px4")
    async with SitlHarness(load_scenario(CA2), tmp_path / "o", options) as h:
        with pytest.raises(SitlError, match="not installed"):
            await h.launch()
        assert h.slots == []


def test_sih_home_units_follow_the_build(tmp_path: Path) -> None:
    build = fake_build(tmp_path)
    # No metadata: PX4 <= 1.16, INT32 in 1e-7 degrees.
    env = sih_home_env(build, 50.685, 10.938, 510.0)
    assert env == {
        "PX4_HOME_LAT": "506850000",
        "PX4_HOME_LON": "109380000",
        "PX4_HOME_ALT": "510.00",
    }
    (build / "parameters.xml").write_text(
        '<parameters><group name="SIH">'
        '<parameter name="SIH_LOC_LAT0" type="FLOAT"><default>47.397742</default></parameter>'
        "</group></parameters>"
    )
    env = sih_home_env(build, 50.685, 10.938, 510.0)
    assert env["PX4_HOME_LAT"] == "50.6850000" and env["PX4_HOME_LON"] == "10.9380000"
    # PX4 main writes other attributes between name and type.
    (build / "parameters.xml").write_text(
        '<parameters><group name="SIH">'
        '<parameter name="SIH_LOC_LAT0" default="47.397742" type="FLOAT"></parameter>'
        "</group></parameters>"
    )
    assert sih_home_env(build, 50.685, 10.938, 510.0)["PX4_HOME_LAT"] == "50.6850000"
    (build / "parameters.xml").unlink()
    (build / "parameters.json").write_text(
        json.dumps({"parameters": [{"name": "SIH_LOC_LAT0", "type": "Int32"}]})
    )
    assert sih_home_env(build, 50.685, 10.938, 510.0)["PX4_HOME_LAT"] == "506850000"


def test_px4_instance_command_line_ports_and_environment(tmp_path: Path) -> None:
    build = fake_build(tmp_path)
    inst = Px4Instance(2, build, tmp_path / "w", (50.6851, 10.9381, 510.0), {"MPC_XY_VEL_MAX": 3})
    assert inst.sysid == 3 and inst.api_port == 14542
    assert inst.vehicle_url == "udpin://0.0.0.0:14542"
    assert inst.argv() == [str(build / "bin" / "px4"), "-i", "2", "-d", str(build / "etc")]
    env = inst.env({"PATH": "/bin", "PX4_SIM_MODEL": "gz_x500", "PX4_GZ_WORLD": "w"})
    assert env["PATH"] == "/bin" and "PX4_GZ_WORLD" not in env
    assert env["PX4_SIM_MODEL"] == "sihsim_quadx" and env["PX4_SYS_AUTOSTART"] == "10040"
    assert env["PX4_HOME_LAT"] == "506851000"
    assert env["PX4_PARAM_COM_OF_LOSS_T"] == "1" and env["PX4_PARAM_NAV_DLL_ACT"] == "0"
    assert env["PX4_PARAM_MPC_XY_VEL_MAX"] == "3"
    with pytest.raises(ValueError, match="index"):
        Px4Instance(10, build, tmp_path, (0.0, 0.0, 0.0))


@pytest.mark.sitl
async def test_observer_records_an_autopilot_heard_over_mavlink(tmp_path: Path) -> None:
    (port,) = pick_ports(1)
    ap = Child(
        "autopilot",
        [
            sys.executable,
            "-m",
            "swarm_agent",
            "autopilot-sim",
            "--connect",
            f"udpout://127.0.0.1:{port}",
            "--sysid",
            "3",
            f"--origin={ORIGIN.lat_deg},{ORIGIN.lon_deg},{ORIGIN.alt_amsl_m}",
            "--start=5,-2",
        ],
        output=tmp_path / "ap.out",
    )
    path = tmp_path / "truth" / "uav9.jsonl"
    observer = MavlinkObserver(f"udpin://127.0.0.1:{port}", ORIGIN, {3: path}, rate_hz=20.0)
    task = asyncio.create_task(observer.run())
    try:
        records: list[dict[str, object]] = []
        for _ in range(300):
            await asyncio.sleep(0.05)
            if path.exists():
                records = [json.loads(line) for line in path.read_text().splitlines()]
                # The mode travels in the 1 Hz heartbeat.
                if len(records) >= 5 and records[-1]["mode"] != "UNKNOWN":
                    break
        assert len(records) >= 5, ap.last_output()
        r = records[-1]
        assert r["kind"] == "state" and r["sysid"] == 3
        assert r["north_m"] == pytest.approx(5.0, abs=0.05)
        assert r["east_m"] == pytest.approx(-2.0, abs=0.05)
        assert r["down_m"] == pytest.approx(0.0, abs=0.1)
        assert r["armed"] is False and r["in_air"] is False
        assert r["mode"] == "HOLD"
        times = [float(x["t_s"]) for x in records]  # type: ignore[arg-type]
        assert times == sorted(times) and abs(times[-1] - asyncio.get_running_loop().time()) < 2
        assert observer.seen == {3}
    finally:
        task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await task
        await ap.stop(3.0)


def test_autopilot_faults_are_px4s_own_failures_not_its_chatter() -> None:
    """What a PX4 instance that lost its simulated sensors says (STATUSTEXT, console),
    and what every healthy run says too (pre-arm checks, speed clamps)."""
    track = TruthTrack()
    for t, severity, text in [
        (1.0, "CRITICAL", "Preflight Fail: heading estimate not stable"),
        (2.0, "INFO", "Armed by external command"),
        (3.0, "CRITICAL", "Cruise speed has been constrained by max speed"),
        (20.0, "EMERGENCY", "Accel #0 fail: TIMEOUT!"),
        (20.5, "CRITICAL", "Baro #0 failed: TIMEOUT!"),
        (21.0, "CRITICAL", "Failsafe activated: switching to Land"),
        (22.0, "WARNING", "Local position estimate invalid"),
    ]:
        track.feed({"t_s": t, "kind": "statustext", "severity": severity, "text": text})
    console = [
        "INFO  [commander] Takeoff detected",
        "ERROR [param] Parameter UXRCE_DDS_DOM_ID not found.",
        "WARN  [health_and_arming_checks] Preflight Fail: ekf2 missing data",
        "WARN  [commander] Failsafe: blind land",
    ]
    faults = autopilot_faults(track.texts, console)
    assert [f["text"] for f in faults] == [
        "Accel #0 fail: TIMEOUT!",
        "Baro #0 failed: TIMEOUT!",
        "Local position estimate invalid",
        "[commander] Failsafe: blind land",
    ]
    assert faults[0]["t_s"] == 20.0 and faults[0]["severity"] == "EMERGENCY"
    assert faults[-1]["t_s"] is None and faults[-1]["severity"] == "console WARN"
    assert autopilot_faults(track.texts[:3], console[:3]) == []
