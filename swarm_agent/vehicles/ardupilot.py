"""What differs between the autopilots the MAVSDK vehicle flies — PX4 and ArduCopter —
as plain data and pure functions: which autopilot a link leads to, the custom mode that
is "offboard", the speed-limit parameter and its unit, and the telemetry ArduCopter
must be asked for.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Literal

AutopilotSetting = Literal["auto", "px4", "ardupilot"]
"""``vehicle.autopilot`` in the profile: detect from the heartbeat, or say which."""
AUTOPILOT_SETTINGS: tuple[AutopilotSetting, ...] = ("auto", "px4", "ardupilot")

COPTER_MODE_GUIDED = 4
COPTER_MODE_BRAKE = 17
PX4_MAIN_MODE_OFFBOARD = 6
SPEED_TYPE_GROUNDSPEED = 1
"""MAV_CMD_DO_CHANGE_SPEED param1."""

MAV_DATA_STREAM_EXTENDED_STATUS = 2
MAV_DATA_STREAM_POSITION = 6
MAV_DATA_STREAM_EXTRA1 = 10
MAV_DATA_STREAM_EXTRA2 = 11
MAV_DATA_STREAM_EXTRA3 = 12


@dataclass(frozen=True, slots=True)
class AutopilotDialect:
    """How the MAVSDK vehicle speaks to one autopilot family."""

    name: Literal["px4", "ardupilot"]
    offboard_custom_mode: int
    """MAV_CMD_DO_SET_MODE param2 for the mode that follows SET_POSITION_TARGET_*
    (PX4: main mode OFFBOARD; ArduCopter: GUIDED)."""
    speed_param: str
    """The parameter that caps the horizontal speed of position control."""
    speed_param_per_mps: float
    """Parameter units per m/s (PX4 m/s: 1; ArduCopter cm/s: 100)."""
    change_speed_command: bool
    """Also send MAV_CMD_DO_CHANGE_SPEED: ArduCopter's GUIDED reads ``WPNAV_SPEED`` only
    when its position controller starts, so a new limit needs the command as well."""
    mode_before_arm: bool
    """Enter the offboard mode before arming (ArduCopter arms and takes off in GUIDED)."""
    velocity_feedforward: bool
    """Send the agent's velocity feed-forward with each position setpoint (PX4 adds it
    to its position loop's output; ArduCopter's GUIDED holds ``WPNAV_SPEED`` without it:
    1.96–1.99 m/s measured at 2)."""
    stream_rates_hz: Mapping[int, float] = field(default_factory=dict)
    """REQUEST_DATA_STREAM rates to ask for on connect (ArduCopter sends no telemetry on
    a link until asked: its ``MAVn_*`` stream rates default to 0)."""

    def speed_param_value(self, speed_mps: float) -> float:
        return speed_mps * self.speed_param_per_mps


PX4 = AutopilotDialect(
    name="px4",
    offboard_custom_mode=PX4_MAIN_MODE_OFFBOARD,
    speed_param="MPC_XY_VEL_MAX",
    speed_param_per_mps=1.0,
    change_speed_command=False,
    mode_before_arm=False,
    velocity_feedforward=True,
)

ARDUCOPTER = AutopilotDialect(
    name="ardupilot",
    offboard_custom_mode=COPTER_MODE_GUIDED,
    speed_param="WPNAV_SPEED",
    speed_param_per_mps=100.0,
    change_speed_command=True,
    mode_before_arm=True,
    velocity_feedforward=False,
    stream_rates_hz={
        MAV_DATA_STREAM_EXTENDED_STATUS: 2.0,  # SYS_STATUS, GPS_RAW_INT, EXTENDED_SYS_STATE
        MAV_DATA_STREAM_POSITION: 10.0,  # GLOBAL_POSITION_INT, LOCAL_POSITION_NED
        MAV_DATA_STREAM_EXTRA1: 4.0,  # ATTITUDE
        MAV_DATA_STREAM_EXTRA2: 4.0,  # VFR_HUD
        MAV_DATA_STREAM_EXTRA3: 2.0,  # BATTERY_STATUS, EKF status, home on request
    },
)

#: MAVSDK's ``Autopilot`` enum names → our dialects.
_DETECTED = {"PX4": PX4, "ARDUPILOT": ARDUCOPTER}


def choose_dialect(setting: str, detected: str) -> AutopilotDialect:
    """The dialect for ``vehicle.autopilot = setting`` on a link whose heartbeat MAVSDK
    reports as ``detected`` (``PX4``, ``ARDUPILOT``, ``UNKNOWN``, ``GENERIC``).

    ``auto`` follows the heartbeat and takes PX4 when the autopilot is neither (as the
    vehicle always did, e.g. ``swarm-agent autopilot-sim``); an explicit setting wins.
    ValueError for an unknown setting.
    """
    if setting == "px4":
        return PX4
    if setting == "ardupilot":
        return ARDUCOPTER
    if setting == "auto":
        return _DETECTED.get(detected.upper(), PX4)
    raise ValueError(
        f"vehicle.autopilot: expected one of {', '.join(AUTOPILOT_SETTINGS)}, got {setting!r}"
    )


def stream_rate_params(link: int, rates_hz: Mapping[int, float]) -> dict[str, float]:
    """ArduPilot's ``MAV{link}_*`` stream-rate parameters (``SR{link-1}_*`` before 4.7)
    for the given REQUEST_DATA_STREAM rates: a defaults-file form of the same request,
    so that a link that never asks (a ground station's view) still gets telemetry."""
    if not 1 <= link <= 10:
        raise ValueError(f"MAVLink link number must be 1..10, got {link}")
    names = {
        MAV_DATA_STREAM_EXTENDED_STATUS: "EXT_STAT",
        MAV_DATA_STREAM_POSITION: "POSITION",
        MAV_DATA_STREAM_EXTRA1: "EXTRA1",
        MAV_DATA_STREAM_EXTRA2: "EXTRA2",
        MAV_DATA_STREAM_EXTRA3: "EXTRA3",
    }
    return {f"MAV{link}_{names[s]}": float(r) for s, r in rates_hz.items()}
