"""The simulated autopilot: PX4 semantics of the pure core (time stepped by hand), the
setpoint frames, the CLI's input checks, and the MAVLink face with a real MAVSDK
client on loopback."""

from __future__ import annotations

import asyncio
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from netutil import free_udp_port

from swarm_agent.cli import main
from swarm_agent.core.geo import Origin
from swarm_agent.sim.px4_rules import BATTERY_DRAIN_AIR_PCT_S, BATTERY_DRAIN_IDLE_PCT_S
from swarm_agent.sitl.autopilot_sim import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_RESULT_ACCEPTED,
    MAV_RESULT_DENIED,
    MAV_RESULT_TEMPORARILY_REJECTED,
    MAV_RESULT_UNSUPPORTED,
    AutopilotCore,
    AutopilotSim,
    SimConfig,
    check_params,
)

NAN = math.nan
OFFBOARD = [1.0, 6.0, 0.0]
HOLD = [1.0, 4.0, 3.0]
POSCTL = [1.0, 3.0, 0.0]
FAST = {"MPC_TKO_SPEED": 3.0, "MPC_LAND_SPEED": 3.0}


class Clock:
    """Steps a core in 20 ms ticks."""

    def __init__(self, core: AutopilotCore) -> None:
        self.core = core
        self.t = 0.0
        self.events: list[str] = []
        core.step(0.0)

    def run(
        self,
        seconds: float,
        setpoint: tuple[float, float, float] | None = None,
        rate_hz: float = 10.0,
    ) -> None:
        next_sp = self.t
        for _ in range(round(seconds / 0.02)):
            self.t = round(self.t + 0.02, 6)
            if setpoint is not None and self.t >= next_sp - 1e-9:
                self.core.handle_setpoint(self.t, setpoint)
                next_sp += 1.0 / rate_hz
            self.events += self.core.step(self.t)

    def until(self, cond: Callable[[], bool], limit_s: float = 60.0, **kw: Any) -> None:
        start = self.t
        while not cond():
            assert self.t - start < limit_s, f"condition not met within {limit_s} s"
            self.run(0.1, **kw)


def airborne(alt: float = 5.0) -> tuple[AutopilotCore, Clock]:
    core = AutopilotCore((0.0, 0.0, 0.0), FAST, home_alt_amsl_m=400.0)
    clock = Clock(core)
    assert core.handle_command(0.0, MAV_CMD_COMPONENT_ARM_DISARM, [1.0])[0] == MAV_RESULT_ACCEPTED
    assert core.handle_command(0.0, MAV_CMD_NAV_TAKEOFF, [NAN] * 6 + [400.0 + alt])[0] == 0
    clock.until(lambda: core.mode == "HOLD")
    return core, clock


def test_takeoff_param7_is_amsl_and_ends_in_hold() -> None:
    core, clock = airborne(5.0)
    assert core.position_ned[2] == pytest.approx(-5.0, abs=0.25)
    assert "takeoff_done" in clock.events
    assert core.in_air and core.landed_state == "IN_AIR"


def test_takeoff_without_param7_uses_mis_takeoff_alt() -> None:
    core = AutopilotCore((0.0, 0.0, 0.0), {**FAST, "MIS_TAKEOFF_ALT": 3.0})
    clock = Clock(core)
    core.handle_command(0.0, MAV_CMD_COMPONENT_ARM_DISARM, [1.0])
    assert core.handle_command(0.0, MAV_CMD_NAV_TAKEOFF, [NAN] * 7)[0] == MAV_RESULT_ACCEPTED
    assert core.mode == "TAKEOFF" and core.landed_state == "TAKING_OFF"
    clock.until(lambda: core.mode == "HOLD")
    assert core.position_ned[2] == pytest.approx(-3.0, abs=0.25)


def test_takeoff_refused_when_disarmed_or_below_home() -> None:
    core = AutopilotCore((0.0, 0.0, 0.0), home_alt_amsl_m=400.0)
    result, reason = core.handle_command(0.0, MAV_CMD_NAV_TAKEOFF, [NAN] * 6 + [405.0])
    assert result == MAV_RESULT_DENIED and "not armed" in reason
    core.handle_command(0.0, MAV_CMD_COMPONENT_ARM_DISARM, [1.0])
    result, reason = core.handle_command(0.0, MAV_CMD_NAV_TAKEOFF, [NAN] * 6 + [399.0])
    assert result == MAV_RESULT_DENIED and "not above home" in reason


def test_offboard_refused_without_a_stream() -> None:
    core, clock = airborne()
    sp = (10.0, 0.0, -5.0)
    result, reason = core.set_mode(clock.t, "OFFBOARD")
    assert result == MAV_RESULT_TEMPORARILY_REJECTED and "stream" in reason
    # A single setpoint is not a stream.
    core.handle_setpoint(clock.t, sp)
    assert core.handle_command(clock.t, MAV_CMD_DO_SET_MODE, OFFBOARD)[0] == (
        MAV_RESULT_TEMPORARILY_REJECTED
    )
    # 2 Hz is not more than 2 Hz.
    clock.run(1.6, setpoint=sp, rate_hz=2.0)
    assert core.set_mode(clock.t, "OFFBOARD")[0] == MAV_RESULT_TEMPORARILY_REJECTED
    assert core.mode == "HOLD"


def test_offboard_accepted_after_a_second_of_10_hz() -> None:
    core, clock = airborne()
    sp = (10.0, 0.0, -5.0)
    clock.run(0.5, setpoint=sp)
    assert core.set_mode(clock.t, "OFFBOARD")[0] == MAV_RESULT_TEMPORARILY_REJECTED
    clock.run(0.6, setpoint=sp)
    assert core.handle_command(clock.t, MAV_CMD_DO_SET_MODE, OFFBOARD)[0] == MAV_RESULT_ACCEPTED
    assert core.mode == "OFFBOARD"


def test_a_late_mode_report_shows_the_old_mode_for_the_delay() -> None:
    """``mode_report_delay_s``: the ack is at once, the heartbeat's mode comes late."""
    core = AutopilotCore((0.0, 0.0, 0.0), FAST, home_alt_amsl_m=400.0, mode_report_delay_s=1.5)
    clock = Clock(core)
    core.handle_command(0.0, MAV_CMD_COMPONENT_ARM_DISARM, [1.0])
    core.handle_command(0.0, MAV_CMD_NAV_TAKEOFF, [NAN] * 6 + [405.0])
    clock.until(lambda: core.mode == "HOLD")
    sp = (10.0, 0.0, -5.0)
    clock.run(2.0, setpoint=sp)
    assert core.reported_mode(clock.t) == "HOLD"
    accepted_s = clock.t
    assert core.handle_command(clock.t, MAV_CMD_DO_SET_MODE, OFFBOARD)[0] == MAV_RESULT_ACCEPTED
    assert core.mode == "OFFBOARD"
    shown: list[tuple[float, str]] = []
    for _ in range(100):  # 2 s in 20 ms steps, the reports read each step
        clock.run(0.02, setpoint=sp)
        shown.append((round(clock.t - accepted_s, 3), core.reported_mode(clock.t)))
    first_offboard = next(t for t, m in shown if m == "OFFBOARD")
    assert all(m == "HOLD" for t, m in shown if t < 1.5 - 0.021)
    assert first_offboard == pytest.approx(1.5, abs=0.021)
    # Without the delay the report is the mode itself.
    prompt = AutopilotCore((0.0, 0.0, 0.0))
    assert prompt.reported_mode(0.0) == prompt.mode
    with pytest.raises(ValueError, match="mode_report_delay_s"):
        AutopilotCore((0.0, 0.0, 0.0), mode_report_delay_s=-1.0)


def test_offboard_refused_when_disarmed() -> None:
    core = AutopilotCore((0.0, 0.0, 0.0))
    clock = Clock(core)
    clock.run(1.5, setpoint=(0.0, 0.0, -3.0))
    result, reason = core.set_mode(clock.t, "OFFBOARD")
    assert result == MAV_RESULT_TEMPORARILY_REJECTED and "not armed" in reason


def test_offboard_flies_to_setpoint_at_speed_limit_and_holds_when_stream_stops() -> None:
    core, clock = airborne()
    core.set_param("MPC_XY_VEL_MAX", 2.0)
    sp = (20.0, 0.0, -5.0)
    clock.run(1.2, setpoint=sp)
    assert core.set_mode(clock.t, "OFFBOARD")[0] == MAV_RESULT_ACCEPTED
    peak = 0.0
    for _ in range(40):
        clock.run(0.1, setpoint=sp)
        peak = max(peak, math.hypot(*core.velocity_ned[:2]))
    assert core.mode == "OFFBOARD"
    assert core.position_ned[0] > 3.0
    assert peak == pytest.approx(2.0, abs=0.1)
    # The agent stops streaming: still offboard until COM_OF_LOSS_T, then HOLD.
    clock.run(0.9)
    assert core.mode == "OFFBOARD"
    clock.run(0.2)
    assert core.mode == "HOLD"
    assert "offboard_lost" in clock.events
    clock.run(3.0)
    assert math.hypot(*core.velocity_ned[:2]) < 0.05


def test_loss_timeout_follows_com_of_loss_t() -> None:
    core, clock = airborne()
    core.set_param("COM_OF_LOSS_T", 0.5)
    clock.run(1.2, setpoint=(0.0, 5.0, -5.0))
    core.set_mode(clock.t, "OFFBOARD")
    clock.run(0.7)
    assert core.mode == "HOLD"


def test_pilot_mode_change_leaves_offboard_and_shows_its_name() -> None:
    core, clock = airborne()
    clock.run(1.2, setpoint=(10.0, 0.0, -5.0))
    core.set_mode(clock.t, "OFFBOARD")
    assert core.handle_command(clock.t, MAV_CMD_DO_SET_MODE, POSCTL)[0] == MAV_RESULT_ACCEPTED
    clock.run(0.5, setpoint=(10.0, 0.0, -5.0))
    assert core.mode == "POSCTL"
    assert core.handle_command(clock.t, MAV_CMD_DO_SET_MODE, HOLD)[0] == MAV_RESULT_ACCEPTED
    assert core.mode == "HOLD"


def test_unsupported_modes_and_commands() -> None:
    core = AutopilotCore((0.0, 0.0, 0.0))
    # AUTO.MISSION, and a non-custom mode request.
    assert core.handle_command(0.0, MAV_CMD_DO_SET_MODE, [1.0, 4.0, 4.0])[0] == 3
    assert core.handle_command(0.0, MAV_CMD_DO_SET_MODE, [0.0, 6.0, 0.0])[0] == 3
    assert core.handle_command(0.0, MAV_CMD_DO_CHANGE_SPEED, [1.0, 2.0])[0] == (
        MAV_RESULT_UNSUPPORTED
    )


def test_land_then_auto_disarm() -> None:
    core, clock = airborne(3.0)
    assert core.handle_command(clock.t, MAV_CMD_COMPONENT_ARM_DISARM, [0.0])[0] == (
        MAV_RESULT_DENIED
    )
    assert core.handle_command(clock.t, MAV_CMD_NAV_LAND, [])[0] == MAV_RESULT_ACCEPTED
    assert core.mode == "LAND" and core.landed_state == "LANDING"
    clock.until(lambda: core.landed_state == "ON_GROUND")
    assert core.position_ned[2] == pytest.approx(0.0, abs=1e-6)
    assert core.armed and core.mode == "LAND"
    clock.run(2.1)
    assert not core.armed
    assert "auto_disarm_landed" in clock.events
    # Land on the ground is refused; disarming again is harmless.
    assert core.handle_command(clock.t, MAV_CMD_NAV_LAND, [])[0] == MAV_RESULT_DENIED
    assert core.handle_command(clock.t, MAV_CMD_COMPONENT_ARM_DISARM, [0.0])[0] == 0


def test_preflight_auto_disarm() -> None:
    core = AutopilotCore((0.0, 0.0, 0.0), {"COM_DISARM_PRFLT": 1.0})
    clock = Clock(core)
    core.handle_command(0.0, MAV_CMD_COMPONENT_ARM_DISARM, [1.0])
    clock.run(0.9)
    assert core.armed
    clock.run(0.2)
    assert not core.armed and "auto_disarm_preflight" in clock.events


def test_battery_drains_only_when_armed_and_most_in_the_air() -> None:
    core = AutopilotCore((0.0, 0.0, 0.0), FAST)
    clock = Clock(core)
    clock.run(2.0)
    assert core.battery_pct == 100.0
    core.handle_command(clock.t, MAV_CMD_COMPONENT_ARM_DISARM, [1.0])
    clock.run(2.0)
    assert core.battery_pct == pytest.approx(100.0 - 2.0 * BATTERY_DRAIN_IDLE_PCT_S)
    core.handle_command(clock.t, MAV_CMD_NAV_TAKEOFF, [NAN] * 7)
    clock.until(lambda: core.mode == "HOLD")
    before = core.battery_pct
    clock.run(6.0)
    assert before - core.battery_pct == pytest.approx(6.0 * BATTERY_DRAIN_AIR_PCT_S)


def test_check_params_names_the_bad_one() -> None:
    assert check_params({"MPC_XY_VEL_MAX": 3})["MPC_XY_VEL_MAX"] == 3.0
    with pytest.raises(ValueError, match="MPC_FOO"):
        check_params({"MPC_FOO": 1.0})
    with pytest.raises(ValueError, match="COM_OF_LOSS_T"):
        check_params({"COM_OF_LOSS_T": -1.0})
    with pytest.raises(ValueError, match="sysid"):
        SimConfig(connect="udpout://127.0.0.1:1", sysid=0, origin=Origin(47.0, 8.0, 400.0))


def test_setpoint_frames_convert_to_mission_ned() -> None:
    origin = Origin(47.0, 8.0, 400.0)
    sim = AutopilotSim(
        SimConfig(connect="udpout://127.0.0.1:1", sysid=2, origin=origin, start_ne=(10.0, -5.0))
    )
    lat, lon, alt = origin.to_geodetic(12.0, 3.0, -6.0)
    g = {"lat_int": round(lat * 1e7), "lon_int": round(lon * 1e7), "type_mask": 0}
    ned = sim._setpoint_ned(
        "SET_POSITION_TARGET_GLOBAL_INT", {**g, "alt": alt, "coordinate_frame": 5}
    )
    assert ned == pytest.approx((12.0, 3.0, -6.0), abs=0.02)
    ned = sim._setpoint_ned(
        "SET_POSITION_TARGET_GLOBAL_INT", {**g, "alt": 6.0, "coordinate_frame": 6}
    )
    assert ned == pytest.approx((12.0, 3.0, -6.0), abs=0.02)
    local = {"x": 1.0, "y": 2.0, "z": -3.0, "coordinate_frame": 1, "type_mask": 0}
    ned = sim._setpoint_ned("SET_POSITION_TARGET_LOCAL_NED", local)
    assert ned == pytest.approx((11.0, -3.0, -3.0))
    # Velocity-only setpoints and unknown frames are not position setpoints.
    assert sim._setpoint_ned("SET_POSITION_TARGET_LOCAL_NED", {**local, "type_mask": 7}) is None
    assert (
        sim._setpoint_ned("SET_POSITION_TARGET_LOCAL_NED", {**local, "coordinate_frame": 8}) is None
    )


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["--origin", "47,8"], "--origin"),
        (["--origin", "47,8,400", "--start", "a,b"], "--start"),
        (["--origin", "47,8,400", "--param", "MPC_XY_VEL_MAX"], "--param"),
        (["--origin", "47,8,400", "--param", "NOPE=1"], "NOPE"),
        (["--origin", "95,8,400"], "latitude"),
        (["--origin", "47,8,400", "--sysid", "300"], "sysid"),
    ],
)
def test_cli_rejects_bad_input(
    args: list[str], message: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["autopilot-sim", "--connect", "udpout://127.0.0.1:9", *args]) == 2
    assert message in capsys.readouterr().err


@pytest.mark.sitl
async def test_mavlink_face_serves_a_mavsdk_client_and_logs_truth(tmp_path: Path) -> None:
    from swarm_agent.vehicles.mavsdk_vehicle import MavsdkVehicle

    port = free_udp_port()
    origin = Origin(47.397742, 8.545594, 488.0)
    log = tmp_path / "truth.jsonl"
    sim = AutopilotSim(
        SimConfig(
            connect=f"udpout://127.0.0.1:{port}",
            sysid=5,
            origin=origin,
            start_ne=(3.0, 4.0),
            truth_log=log,
        )
    )
    stop = asyncio.Event()
    task = asyncio.create_task(sim.run(stop))
    vehicle = MavsdkVehicle(f"udpin://127.0.0.1:{port}", origin, connect_timeout_s=5.0)
    try:
        await vehicle.connect()
        await vehicle.wait_ready(5.0)
        snap = vehicle.snapshot()
        assert snap.position_ned == pytest.approx((3.0, 4.0, 0.0), abs=0.03)
        assert snap.gps_hacc_m == pytest.approx(0.7, abs=0.01)
        assert snap.battery_pct == pytest.approx(100.0, abs=1.0)
        assert not snap.armed and not snap.in_air
        await vehicle.arm()
        for _ in range(15):
            await vehicle.set_position_setpoint((3.0, 4.0, -2.0), 1.0)
            await asyncio.sleep(0.02)
        # The vehicle's speed limit reached the autopilot's parameter.
        await vehicle._apply_speed_limit(force=True)
        assert sim.core.params["MPC_XY_VEL_MAX"] == 1.0
        await vehicle.disarm()
    finally:
        await vehicle.close()
        stop.set()
        await asyncio.wait_for(task, 5.0)
    records = [json.loads(line) for line in log.read_text().splitlines()]
    kinds = {r["kind"] for r in records}
    assert kinds >= {"state", "setpoint", "command"}
    setpoints = [r for r in records if r["kind"] == "setpoint"]
    assert len(setpoints) >= 12
    assert setpoints[0]["down_m"] == pytest.approx(-2.0, abs=0.01)
    assert setpoints[0]["north_m"] == pytest.approx(3.0, abs=0.02)
    state = next(r for r in records if r["kind"] == "state")
    assert {
        "t_s",
        "north_m",
        "east_m",
        "down_m",
        "vn_mps",
        "ve_mps",
        "mode",
        "armed",
    } <= state.keys()
    arms = [r for r in records if r["kind"] == "command" and r["command"] == 400]
    assert [r["result"] for r in arms] == [0, 0]
