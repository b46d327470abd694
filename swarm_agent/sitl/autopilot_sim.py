"""A simulated multicopter presented as a MAVLink autopilot, built on MAVSDK's own server
components, so that an agent using MAVSDK flies it exactly as it would fly PX4.

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import collections
import contextlib
import json
import math
from collections.abc import AsyncIterator, Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any

import numpy as np

from swarm_agent.core.geo import Origin
from swarm_agent.core.neighbours import Vec3
from swarm_agent.sim import px4_rules
from swarm_agent.sim.models import CommandRejected, Mode, VehicleArrayModel, VehicleLimits
from swarm_agent.sim.px4_rules import Px4Rules, TemporarilyRejected

# MAVLink constants used here (common.xml).
MAV_CMD_NAV_LAND = 21
MAV_CMD_NAV_TAKEOFF = 22
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_CMD_COMPONENT_ARM_DISARM = 400
HANDLED_COMMANDS = (
    MAV_CMD_NAV_LAND,
    MAV_CMD_NAV_TAKEOFF,
    MAV_CMD_DO_SET_MODE,
    MAV_CMD_DO_CHANGE_SPEED,
    MAV_CMD_COMPONENT_ARM_DISARM,
)
MAV_RESULT_ACCEPTED = 0
MAV_RESULT_TEMPORARILY_REJECTED = 1
MAV_RESULT_DENIED = 2
MAV_RESULT_UNSUPPORTED = 3
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_FRAME_LOCAL_NED = 1
MAV_FRAME_GLOBAL_INT = 5
MAV_FRAME_GLOBAL_RELATIVE_ALT_INT = 6
POSITION_IGNORED = 0b111
"""type_mask bits 0–2: x, y, z ignored."""
FORCE_DISARM_MAGIC = 21196.0

#: PX4 custom modes (main mode, sub mode) → PX4 mode name, for the modes accepted.
PX4_MODES: dict[tuple[int, int], str] = {
    (1, 0): "MANUAL",
    (2, 0): "ALTCTL",
    (3, 0): "POSCTL",
    (4, 2): "TAKEOFF",
    (4, 3): "HOLD",
    (4, 6): "LAND",
    (6, 0): "OFFBOARD",
}
PILOT_MODES = ("HOLD", "POSCTL", "ALTCTL", "MANUAL")
"""Modes flown as "stop and hold where you are"."""

#: PX4 parameters of the vehicle and the commands, with PX4's defaults; the rules'
#: own (``px4_rules.DEFAULT_PARAMS``) are served and obeyed too.
VEHICLE_PARAMS: dict[str, float] = {
    "MIS_TAKEOFF_ALT": 2.5,
    "MPC_XY_VEL_MAX": 12.0,
    "MPC_TKO_SPEED": 1.5,
    "MPC_LAND_SPEED": 0.7,
}
DEFAULT_PARAMS: dict[str, float] = {**VEHICLE_PARAMS, **px4_rules.DEFAULT_PARAMS}
STARTUP_ONLY_PARAMS = ("MPC_TKO_SPEED", "MPC_LAND_SPEED")
"""Read when the vehicle model is built; later changes are stored but not flown."""

PHYSICS_DT_S = 0.02
STATE_PERIOD_S = 0.1


def check_params(params: Mapping[str, float]) -> dict[str, float]:
    """DEFAULT_PARAMS updated with ``params``; ValueError naming an unknown or bad one."""
    vehicle = dict(VEHICLE_PARAMS)
    rules: dict[str, float] = {}
    for name, value in params.items():
        if name not in DEFAULT_PARAMS:
            raise ValueError(
                f"unknown parameter {name!r} (known: {', '.join(sorted(DEFAULT_PARAMS))})"
            )
        if name in px4_rules.DEFAULT_PARAMS:
            rules[name] = value
            continue
        if not math.isfinite(value) or value <= 0:
            raise ValueError(f"parameter {name}: must be a finite number > 0, got {value}")
        vehicle[name] = float(value)
    return {**vehicle, **px4_rules.check_params(rules)}


class AutopilotCore:
    """PX4's command and mode semantics over the vehicle model. Pure: time comes in."""

    def __init__(
        self,
        start_ned: Vec3,
        params: Mapping[str, float] | None = None,
        *,
        home_alt_amsl_m: float = 0.0,
        seed: int = 0,
        mode_report_delay_s: float = 0.0,
    ) -> None:
        if not (math.isfinite(mode_report_delay_s) and mode_report_delay_s >= 0):
            raise ValueError(f"mode_report_delay_s: must be >= 0, got {mode_report_delay_s}")
        self.params = check_params(params or {})
        self.mode_report_delay_s = mode_report_delay_s
        """How long after a mode change the heartbeat still reports the old mode."""
        self._mode_changes: collections.deque[tuple[float, str]] = collections.deque(maxlen=64)
        self.home_ned: Vec3 = start_ned
        self.home_alt_amsl_m = home_alt_amsl_m
        """Altitude of home above mean sea level (NAV_TAKEOFF's param7 is AMSL)."""
        limits = VehicleLimits(
            takeoff_speed_mps=self.params["MPC_TKO_SPEED"],
            land_speed_mps=self.params["MPC_LAND_SPEED"],
        )
        self.model = VehicleArrayModel([start_ned], limits, rng=np.random.default_rng(seed))
        self.px4 = Px4Rules(
            self.model, {k: v for k, v in self.params.items() if k in px4_rules.DEFAULT_PARAMS}
        )
        self._ground_down_m = float(start_ned[2])
        self._last_step_s: float | None = None
        self.setpoint_ned: Vec3 | None = None

    # -- state ------------------------------------------------------------------------
    @property
    def position_ned(self) -> Vec3:
        p = self.model.pos[0]
        return (float(p[0]), float(p[1]), float(p[2]))

    @property
    def velocity_ned(self) -> Vec3:
        v = self.model.vel[0]
        return (float(v[0]), float(v[1]), float(v[2]))

    @property
    def accel_ned(self) -> Vec3:
        a = self.model.acc[0]
        return (float(a[0]), float(a[1]), float(a[2]))

    @property
    def armed(self) -> bool:
        return bool(self.model.armed[0])

    @property
    def in_air(self) -> bool:
        return self.model.in_air_at(0)

    @property
    def battery_pct(self) -> float:
        return float(self.px4.battery_pct[0])

    @property
    def mode(self) -> str:
        """The PX4 mode name the heartbeat reports."""
        return self.px4.flight_mode(0)

    def reported_mode(self, now: float) -> str:
        """The mode the heartbeat reports at ``now``: ``mode`` as it was
        ``mode_report_delay_s`` ago (a change counts from the first call that sees it)."""
        mode = self.mode
        if self.mode_report_delay_s == 0.0:
            return mode
        changes = self._mode_changes
        if not changes or changes[-1][1] != mode:
            changes.append((now, mode))
        shown = changes[0][1]
        for t, m in changes:
            if t > now - self.mode_report_delay_s:
                break
            shown = m
        return shown

    @property
    def landed_state(self) -> str:
        """MAV_LANDED_STATE name: ON_GROUND, TAKING_OFF, IN_AIR or LANDING."""
        return self.px4.landed_state(0)

    # -- inputs -----------------------------------------------------------------------
    def set_param(self, name: str, value: float) -> None:
        self.params = check_params({**self.params, name: value})
        if name in px4_rules.DEFAULT_PARAMS:
            self.px4.set_param(name, value)
        elif name == "MPC_XY_VEL_MAX":
            self.model.cmd_speed[0] = value

    def handle_setpoint(self, now: float, position_ned: Vec3) -> None:
        """A position setpoint (mission NED) received at ``now``."""
        if not all(math.isfinite(c) for c in position_ned):
            return
        self.setpoint_ned = position_ned
        self.px4.setpoint(0, now, position_ned, self.params["MPC_XY_VEL_MAX"])

    def handle_command(self, now: float, command: int, p: Sequence[float]) -> tuple[int, str]:
        """Carry out COMMAND_LONG/INT ``command`` with params p1..p7 (NaN = unset).

        Returns (MAV_RESULT, reason).
        """
        p = [float("nan") if v is None else float(v) for v in p] + [float("nan")] * 7
        if command == MAV_CMD_COMPONENT_ARM_DISARM:
            return self._arm_disarm(now, p[0] == 1.0, p[1] == FORCE_DISARM_MAGIC)
        if command == MAV_CMD_NAV_TAKEOFF:
            if not math.isfinite(p[6]):
                return self._takeoff(now, self.params["MIS_TAKEOFF_ALT"])
            relative = p[6] - self.home_alt_amsl_m
            if relative <= 0:
                return MAV_RESULT_DENIED, f"takeoff altitude {p[6]:g} m AMSL is not above home"
            return self._takeoff(now, relative)
        if command == MAV_CMD_NAV_LAND:
            return self._do(lambda: self.px4.land(0, now))
        if command == MAV_CMD_DO_SET_MODE:
            if not math.isfinite(p[0]) or not int(p[0]) & MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
                return MAV_RESULT_UNSUPPORTED, "only PX4 custom modes are supported"
            main = int(p[1]) if math.isfinite(p[1]) else 0
            sub = int(p[2]) if math.isfinite(p[2]) else 0
            if main != 4:
                sub = 0
            name = PX4_MODES.get((main, sub))
            if name is None:
                return MAV_RESULT_UNSUPPORTED, f"mode main={main} sub={sub} not simulated"
            return self.set_mode(now, name)
        if command == MAV_CMD_DO_CHANGE_SPEED:
            return MAV_RESULT_UNSUPPORTED, "DO_CHANGE_SPEED not applied in offboard"
        return MAV_RESULT_UNSUPPORTED, f"command {command} not simulated"

    def set_mode(self, now: float, name: str) -> tuple[int, str]:
        if name == "OFFBOARD":
            return self._do(lambda: self.px4.start_offboard(0, now))
        if name == "LAND":
            return self._do(lambda: self.px4.land(0, now))
        if name == "TAKEOFF":
            return self._takeoff(now, self.params["MIS_TAKEOFF_ALT"])
        # A hold-like mode (HOLD, or a pilot's POSCTL/ALTCTL/MANUAL).
        return self._do(lambda: self.px4.hold(0, now, name))

    def _arm_disarm(self, now: float, arm: bool, force: bool) -> tuple[int, str]:
        if arm:
            if self.armed:
                return MAV_RESULT_ACCEPTED, "already armed"
            return self._do(lambda: self.px4.arm(0, now))
        if not self.armed:
            return MAV_RESULT_ACCEPTED, "already disarmed"
        if force and int(self.model.mode[0]) != Mode.GROUND:
            return MAV_RESULT_DENIED, "kill in flight is not simulated"
        return self._do(lambda: self.px4.disarm(0, now))

    def _takeoff(self, now: float, altitude_above_home_m: float) -> tuple[int, str]:
        return self._do(
            lambda: self.px4.takeoff(0, altitude_above_home_m - self._ground_down_m, now)
        )

    @staticmethod
    def _do(action: Callable[[], None]) -> tuple[int, str]:
        try:
            action()
        except TemporarilyRejected as exc:
            return MAV_RESULT_TEMPORARILY_REJECTED, str(exc)
        except CommandRejected as exc:
            return MAV_RESULT_DENIED, str(exc)
        return MAV_RESULT_ACCEPTED, "ok"

    # -- time -------------------------------------------------------------------------
    def step(self, now: float) -> list[str]:
        """Advance the physics and PX4's rules to ``now``; returns the events (mode
        changes, failsafes, auto-disarm)."""
        last = self._last_step_s
        if last is None:
            self._last_step_s = now
            return []
        dt = now - last
        if dt <= 0:
            return []
        self._last_step_s = now
        # Sub-steps keep the physics stable when the loop was late.
        n = max(1, math.ceil(dt / PHYSICS_DT_S - 1e-9))
        events: list[str] = []
        for k in range(1, n + 1):
            t = now if k == n else last + dt * k / n
            events += [name for _, name in self.px4.step(t, dt / n)]
        return events


# ------------------------------------------------------------------------------------
# MAVLink face
# ------------------------------------------------------------------------------------


@dataclass(frozen=True, slots=True)
class SimConfig:
    """What ``swarm-agent autopilot-sim`` is told."""

    connect: str
    """MAVSDK connection URL the autopilot talks on, e.g. ``udpout://127.0.0.1:14540``."""
    sysid: int
    origin: Origin
    start_ne: tuple[float, float] = (0.0, 0.0)
    truth_log: Path | None = None
    params: Mapping[str, float] = field(default_factory=dict)
    gps_hacc_m: float = 0.7
    """Horizontal accuracy reported in GPS_RAW_INT (the position itself is exact)."""
    seed: int = 0
    mode_report_delay_s: float = 0.0
    """Report a new flight mode in the heartbeat this late (an autopilot that acks a
    mode switch before its heartbeats show it)."""

    def __post_init__(self) -> None:
        if not 1 <= self.sysid <= 254:
            raise ValueError(f"sysid: must be within 1..254, got {self.sysid}")
        if not all(math.isfinite(c) for c in self.start_ne):
            raise ValueError(f"start: must be finite, got {self.start_ne}")
        if not (math.isfinite(self.gps_hacc_m) and self.gps_hacc_m >= 0):
            raise ValueError(f"gps_hacc_m: must be >= 0, got {self.gps_hacc_m}")
        if not (math.isfinite(self.mode_report_delay_s) and self.mode_report_delay_s >= 0):
            raise ValueError(f"mode_report_delay_s: must be >= 0, got {self.mode_report_delay_s}")
        check_params(self.params)


async def _subscription(
    subscribe: Callable[[Callable[[Any, Any], None]], Any],
    unsubscribe: Callable[[Any], None],
) -> AsyncIterator[Any]:
    """A MAVSDK callback subscription (callbacks on MAVSDK's thread) as an async iterator."""
    loop = asyncio.get_running_loop()
    queue: asyncio.Queue[Any] = asyncio.Queue()

    def callback(data: Any, _user_data: Any) -> None:
        loop.call_soon_threadsafe(queue.put_nowait, data)

    handle = subscribe(callback)
    try:
        while True:
            yield await queue.get()
    finally:
        unsubscribe(handle)


class AutopilotSim:
    """Runs one ``AutopilotCore`` behind a MAVSDK autopilot server component."""

    def __init__(self, config: SimConfig) -> None:
        self.config = config
        self.origin = config.origin
        n, e = config.start_ne
        self.home_geodetic = self.origin.to_geodetic(n, e, 0.0)
        self.core = AutopilotCore(
            (n, e, 0.0),
            config.params,
            home_alt_amsl_m=self.home_geodetic[2],
            seed=config.seed,
            mode_report_delay_s=config.mode_report_delay_s,
        )
        self._log: IO[str] | None = None
        self._applied: tuple[str, bool] | None = None
        self._sc: Any = None
        self._direct: Any = None
        self.ready = asyncio.Event()
        """Set once the MAVLink side is up (for in-process users)."""

    async def run(self, stop: asyncio.Event | None = None) -> None:
        """Serve until ``stop`` is set (or forever); cleans up on cancellation."""
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.plugins.mavlink_direct_server import MavlinkDirectServer
        from mavsdk.plugins.param_server import ParamServer
        from mavsdk.plugins.telemetry_server import TelemetryServer

        cfg = Configuration.create_with_component_type(ComponentType.AUTOPILOT)
        cfg.system_id = self.config.sysid
        mavsdk = Mavsdk(cfg)
        try:
            await mavsdk.add_any_connection(self.config.connect)
            self._sc = await mavsdk.server_component()
            telemetry = TelemetryServer(self._sc)
            self._direct = MavlinkDirectServer(self._sc)
            params = ParamServer(self._sc)
            for name, value in self.core.params.items():
                params.provide_param_float(name, value)
            self._apply_mode()
            if self.config.truth_log is not None:
                self._log = self.config.truth_log.open("w", encoding="utf-8")
            async with asyncio.TaskGroup() as tg:
                tasks = [
                    tg.create_task(self._commands(command), name=f"command-{command}")
                    for command in HANDLED_COMMANDS
                ]
                tasks += [
                    tg.create_task(self._setpoints(name), name=name)
                    for name in ("SET_POSITION_TARGET_GLOBAL_INT", "SET_POSITION_TARGET_LOCAL_NED")
                ]
                tasks.append(tg.create_task(self._param_changes(params), name="params"))
                tasks.append(tg.create_task(self._physics(telemetry), name="physics"))
                self.ready.set()
                await (
                    stop.wait() if stop is not None else asyncio.get_running_loop().create_future()
                )
                for task in tasks:
                    task.cancel()
        finally:
            if self._log is not None:
                self._log.close()
                self._log = None
            mavsdk.destroy()

    # -- MAVLink plumbing -------------------------------------------------------------
    def _apply_mode(self) -> None:
        """Write armed flag and PX4 custom mode into the heartbeat, if they changed."""
        from mavsdk.plugins.action_server import ActionServer, FlightMode

        now = asyncio.get_running_loop().time()
        state = (self.core.reported_mode(now), self.core.armed)
        if state == self._applied:
            return
        # Short-lived on purpose: see the module docstring.
        action = ActionServer(self._sc)
        try:
            action.set_flight_mode_internal(FlightMode[_ACTION_SERVER_MODE[state[0]]])
            action.set_armed_state(state[1])
        finally:
            action.destroy()
        self._applied = state

    def _send_ack(self, to_sys: int, to_comp: int, command: int, result: int) -> None:
        from mavsdk.plugins.mavlink_direct_server import MavlinkMessage

        fields = {
            "command": command,
            "result": result,
            "progress": 255,
            "result_param2": 0,
            "target_system": to_sys,
            "target_component": to_comp,
        }
        self._direct.send_message(
            MavlinkMessage(
                message_name="COMMAND_ACK",
                system_id=self.config.sysid,
                component_id=1,
                target_system_id=to_sys,
                target_component_id=to_comp,
                fields_json=json.dumps(fields),
            )
        )

    def _addressed_to_me(self, msg: Any) -> bool:
        return int(msg.target_system_id) in (0, self.config.sysid)

    async def _commands(self, command: int) -> None:
        direct = self._direct
        async for msg in _subscription(
            lambda cb: direct.subscribe_command(command, cb), direct.unsubscribe_command
        ):
            if not self._addressed_to_me(msg):
                continue
            fields = json.loads(msg.fields_json)
            p = [fields.get(f"param{i}") for i in range(1, 8)]
            if msg.message_name == "COMMAND_INT":
                # x, y, z stand in for param5..7 in COMMAND_INT.
                p[4], p[5], p[6] = fields.get("x"), fields.get("y"), fields.get("z")
            now = asyncio.get_running_loop().time()
            result, reason = self.core.handle_command(now, command, p)
            self._apply_mode()
            self._write(
                now,
                kind="command",
                command=command,
                params=[v if v is None or math.isfinite(v) else None for v in p],
                result=result,
                reason=reason,
            )
            self._send_ack(int(msg.system_id), int(msg.component_id), command, result)

    async def _setpoints(self, message_name: str) -> None:
        direct = self._direct
        async for msg in _subscription(
            lambda cb: direct.subscribe_message(message_name, cb), direct.unsubscribe_message
        ):
            if not self._addressed_to_me(msg):
                continue
            now = asyncio.get_running_loop().time()
            ned = self._setpoint_ned(message_name, json.loads(msg.fields_json))
            if ned is None:
                continue
            self.core.handle_setpoint(now, ned)
            self._write(
                now,
                kind="setpoint",
                north_m=ned[0],
                east_m=ned[1],
                down_m=ned[2],
                sender=int(msg.system_id),
            )

    def _setpoint_ned(self, message_name: str, f: Mapping[str, Any]) -> Vec3 | None:
        """Mission-NED position of a setpoint message, None when unusable."""
        if int(f.get("type_mask", 0)) & POSITION_IGNORED:
            return None
        frame = int(f.get("coordinate_frame", -1))
        try:
            if message_name == "SET_POSITION_TARGET_LOCAL_NED":
                if frame != MAV_FRAME_LOCAL_NED:
                    return None
                h = self.core.home_ned
                return (h[0] + float(f["x"]), h[1] + float(f["y"]), h[2] + float(f["z"]))
            lat = int(f["lat_int"]) * 1e-7
            lon = int(f["lon_int"]) * 1e-7
            alt = float(f["alt"])
            if frame == MAV_FRAME_GLOBAL_RELATIVE_ALT_INT:
                alt += self.home_geodetic[2]
            elif frame != MAV_FRAME_GLOBAL_INT:
                return None
            return self.origin.to_ned(lat, lon, alt)
        except (KeyError, TypeError, ValueError):
            return None

    async def _param_changes(self, params: Any) -> None:
        async for p in _subscription(
            params.subscribe_changed_param_float, params.unsubscribe_changed_param_float
        ):
            with contextlib.suppress(ValueError):
                self.core.set_param(str(p.name), float(p.value))

    async def _physics(self, telemetry: Any) -> None:
        loop = asyncio.get_running_loop()
        next_tick = loop.time()
        next_publish = next_tick
        while True:
            now = loop.time()
            for event in self.core.step(now):
                self._write(now, kind="event", event=event, mode=self.core.mode)
            self._apply_mode()
            if now >= next_publish:
                self._publish(telemetry)
                self._write_state(now)
                next_publish += STATE_PERIOD_S
                if next_publish < now:
                    next_publish = now + STATE_PERIOD_S
            next_tick += PHYSICS_DT_S
            await asyncio.sleep(max(0.0, next_tick - loop.time()))

    def _publish(self, telemetry: Any) -> None:
        from mavsdk.plugins.telemetry_server import (
            Battery,
            FixType,
            GpsInfo,
            Heading,
            LandedState,
            Position,
            PositionNed,
            PositionVelocityNed,
            RawGps,
            VelocityNed,
            VtolState,
        )

        core = self.core
        n, e, d = core.position_ned
        vn, ve, vd = core.velocity_ned
        lat, lon, alt = self.origin.to_geodetic(n, e, d)
        home_alt = self.home_geodetic[2]
        heading = math.degrees(math.atan2(ve, vn)) % 360.0 if math.hypot(vn, ve) > 0.3 else 0.0
        battery = Battery(
            voltage_v=12.6 * (0.8 + 0.2 * core.battery_pct / 100.0),
            remaining_percent=core.battery_pct / 100.0,  # MAVSDK wants 0..1 here
        )
        telemetry.publish_position(
            Position(lat, lon, alt, alt - home_alt), VelocityNed(vn, ve, vd), Heading(heading)
        )
        h = core.home_ned
        telemetry.publish_position_velocity_ned(
            PositionVelocityNed(PositionNed(n - h[0], e - h[1], d - h[2]), VelocityNed(vn, ve, vd))
        )
        telemetry.publish_home(
            Position(self.home_geodetic[0], self.home_geodetic[1], home_alt, 0.0)
        )
        telemetry.publish_sys_status(battery, True, True, True, True, True)
        telemetry.publish_battery(battery)
        telemetry.publish_extended_sys_state(VtolState.MC, LandedState[core.landed_state])
        hacc = self.config.gps_hacc_m
        telemetry.publish_raw_gps(
            RawGps(
                timestamp_us=0,
                latitude_deg=lat,
                longitude_deg=lon,
                absolute_altitude_m=alt,
                hdop=max(hacc, 0.01),
                vdop=max(hacc, 0.01) * 1.5,
                velocity_m_s=math.hypot(vn, ve),
                cog_deg=heading,
                altitude_ellipsoid_m=alt,
                horizontal_uncertainty_m=hacc,
                vertical_uncertainty_m=hacc * 1.5,
                velocity_uncertainty_m_s=0.2,
                heading_uncertainty_deg=0.0,
                yaw_deg=0.0,
            ),
            GpsInfo(num_satellites=14, fix_type=FixType.FIX_3D),
        )

    # -- truth log --------------------------------------------------------------------
    def _write_state(self, now: float) -> None:
        core = self.core
        n, e, d = core.position_ned
        vn, ve, vd = core.velocity_ned
        self._write(
            now,
            kind="state",
            north_m=n,
            east_m=e,
            down_m=d,
            vn_mps=vn,
            ve_mps=ve,
            vd_mps=vd,
            mode=core.mode,
            armed=core.armed,
            in_air=core.in_air,
        )

    def _write(self, now: float, **record: Any) -> None:
        if self._log is None:
            return
        line = {"t_s": round(now, 4), "sysid": self.config.sysid, **record}
        for key, value in line.items():
            if isinstance(value, float):
                line[key] = round(value, 4)
        self._log.write(json.dumps(line) + "\n")
        self._log.flush()


#: PX4 mode name → mavsdk.plugins.action_server.FlightMode member name.
_ACTION_SERVER_MODE: dict[str, str] = {
    "TAKEOFF": "TAKEOFF",
    "HOLD": "HOLD",
    "LAND": "LAND",
    "OFFBOARD": "OFFBOARD",
    "MANUAL": "MANUAL",
    "ALTCTL": "ALTCTL",
    "POSCTL": "POSCTL",
}
