"""The ``Vehicle`` for a real flight controller (PX4 or ArduCopter) — or ``swarm-agent
autopilot-sim`` — over MAVLink, through the MAVSDK 4.x native binding (``mavsdk.asyncio``).

More in docs/modules.md."""

from __future__ import annotations

import asyncio
import contextlib
import json
import logging
import math
from collections.abc import AsyncIterator, Awaitable, Callable
from dataclasses import dataclass
from typing import Any
from urllib.parse import parse_qsl, urlsplit, urlunsplit

from swarm_agent.core.geo import Origin
from swarm_agent.core.neighbours import Vec2, Vec3
from swarm_agent.core.params import BehaviourParams
from swarm_agent.vehicles.ardupilot import PX4, AutopilotDialect, choose_dialect
from swarm_agent.vehicles.base import FAULT_OPTIONS, Telemetry, VehicleError
from swarm_agent.vehicles.drivers import fault_options

log = logging.getLogger(__name__)

MAV_CMD_DO_SET_MODE = 176
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_CMD_DO_CHANGE_SPEED = 178
MAV_FRAME_GLOBAL_INT = 5
AUTOPILOT_COMPONENT_ID = 1
SETPOINT_TYPE_MASK = 0b1101_1111_1000
"""Ignore velocity (bits 3–5), acceleration (6–8), yaw (10) and yaw rate (11)."""
SETPOINT_TYPE_MASK_FF = 0b1101_1110_0000
"""Position with a horizontal velocity feed-forward: ignore vz (bit 5), acceleration,
yaw and yaw rate."""
SPEED_PARAM_TOLERANCE_MPS = 0.05
SPEED_PARAM_MIN_INTERVAL_S = 1.0
SETPOINT_FRESH_S = 0.5
"""start_offboard wants a setpoint sent at most this long ago."""
MODE_CONFIRM_S = 3.0
"""How long start_offboard waits for the heartbeat to report the new mode (1 Hz)."""
ACCEL_FILTER = 0.5
"""Weight of a new finite-difference sample in the acceleration estimate."""


class ConnectionUrlError(VehicleError):
    """The connection URL is malformed or names an unknown transport (never retried)."""


#: The URL schemes this driver opens (``open_url``): MAVSDK connection strings.
SCHEMES = ("udp", "udpin", "udpout", "tcp", "tcpin", "tcpout", "serial")


def mavsdk_url(url: str) -> str:
    """Our connection URL → the MAVSDK 4 form; ``ConnectionUrlError`` saying what is wrong.

    ``udp://[host]:port`` (listen) → ``udpin://host:port`` (0.0.0.0 when no host);
    ``tcp://host:port`` → ``tcpout://host:port``; ``serial:///dev/ttyX?baud=N`` →
    ``serial:///dev/ttyX:N``; ``udpin``, ``udpout``, ``tcpin``, ``tcpout`` and
    ``serial:///dev/ttyX:N`` pass unchanged. The fault options (``FAULT_OPTIONS``) are
    dropped (the factory wraps the vehicle in them); any other query option is an error.
    """
    parts = urlsplit(url)
    scheme = parts.scheme
    options = _options(url, parts.query, ("baud",) if scheme == "serial" else ())
    if scheme in ("udpin", "udpout", "tcpin", "tcpout"):
        _require_port(url, scheme, parts.netloc)
        return urlunsplit(parts._replace(query=""))
    if scheme == "udp":
        host, port = _require_port(url, scheme, parts.netloc)
        return f"udpin://{host or '0.0.0.0'}:{port}"
    if scheme == "tcp":
        host, port = _require_port(url, scheme, parts.netloc)
        return f"tcpout://{host or '127.0.0.1'}:{port}"
    if scheme == "serial":
        path = parts.path
        if not path:
            raise ConnectionUrlError(
                f"vehicle url {url!r}: needs a device, e.g. serial:///dev/ttyACM0:921600"
            )
        _, sep, rate = path.rpartition(":")
        if sep and not _positive(rate):
            raise ConnectionUrlError(
                f"vehicle url {url!r}: baud rate after ':' must be a positive integer"
            )
        baud = options.get("baud")
        if baud is not None:
            if not _positive(baud):
                raise ConnectionUrlError(
                    f"vehicle url {url!r}: baud rate must be a positive integer"
                )
            return f"serial://{path}:{baud}"
        return f"serial://{path}"
    raise ConnectionUrlError(
        f"vehicle url {url!r}: unknown scheme {scheme!r} (expected udp, udpin, udpout, "
        "tcp, tcpin, tcpout or serial)"
    )


def _options(url: str, query: str, known: tuple[str, ...]) -> dict[str, str]:
    """The query options in ``known``; the fault options skipped, any other an error."""
    options: dict[str, str] = {}
    for key, value in parse_qsl(query, keep_blank_values=True):
        if key in known:
            options[key] = value
        elif key not in FAULT_OPTIONS:
            raise ConnectionUrlError(
                f"vehicle url {url!r}: unknown option {key!r} (known: "
                + ", ".join((*known, *FAULT_OPTIONS))
                + ")"
            )
    return options


def _positive(text: str) -> bool:
    return text.isdigit() and int(text) > 0


def _require_port(url: str, scheme: str, netloc: str) -> tuple[str, int]:
    host, sep, port = netloc.rpartition(":")
    if not sep or not port or "]" in port:
        raise ConnectionUrlError(f"vehicle url {url!r}: needs a port, e.g. {scheme}://:14540")
    if not port.isdigit() or not 0 < int(port) < 65536:
        raise ConnectionUrlError(f"vehicle url {url!r}: port must be 1..65535")
    return host, int(port)


def parse_url(url: str) -> str:
    """The MAVSDK form of ``url`` (``mavsdk_url``), its fault options checked
    (``drivers.fault_options``): this driver's URL check."""
    form = mavsdk_url(url)
    fault_options(url)
    return form


def open_url(
    url: str, origin: Origin, params: BehaviourParams, *, autopilot: str = "auto"
) -> MavsdkVehicle:
    """A MAVLink vehicle behind ``url`` (not yet connected); ``params`` are not needed."""
    return MavsdkVehicle(url, origin, autopilot=autopilot)


def reconnect_delay(
    attempt: int,
    exc: BaseException,
    *,
    base_s: float = 0.5,
    cap_s: float = 8.0,
    max_attempts: int = 6,
) -> float | None:
    """Seconds to wait before connection attempt ``attempt + 1`` after ``exc``; None = give up.

    Exponential backoff ``base_s·2^attempt`` capped at ``cap_s``; no retry for a bad URL
    (retrying cannot fix it) or after ``max_attempts`` attempts (attempts count from 0).
    """
    if isinstance(exc, ConnectionUrlError | ValueError):
        return None
    if attempt + 1 >= max_attempts:
        return None
    return float(min(cap_s, base_s * 2.0 ** max(attempt, 0)))


@dataclass(slots=True)
class _State:
    """Latest values from the telemetry streams (written by the stream tasks)."""

    position_ned: Vec3 | None = None
    latitude_deg: float = math.nan
    longitude_deg: float = math.nan
    altitude_amsl_m: float = math.nan
    position_rx_s: float = -math.inf
    velocity_ned: Vec3 = (0.0, 0.0, 0.0)
    velocity_rx_s: float | None = None
    accel_ned: Vec3 = (0.0, 0.0, 0.0)
    gps_hacc_m: float = math.nan
    armed: bool = False
    in_air: bool = False
    battery_pct: float = math.nan
    flight_mode: str = "UNKNOWN"
    mode_report_s: float | None = None
    connected: bool = False
    global_position_ok: bool = False
    home_position_ok: bool = False
    home_ned: Vec3 | None = None


class MavsdkVehicle:
    """A MAVLink flight controller behind the ``Vehicle`` protocol (see module docstring)."""

    def __init__(
        self,
        url: str,
        origin: Origin,
        *,
        system_id: int | None = None,
        connect_timeout_s: float = 10.0,
        link_timeout_s: float = 2.0,
        takeoff_tolerance_m: float = 0.5,
        speed_limit: bool = True,
        autopilot: str = "auto",
        telemetry_rate_hz: float = 10.0,
        max_connect_attempts: int = 3,
        velocity_feedforward: bool = True,
    ) -> None:
        self.url = url
        self._mavsdk_url = mavsdk_url(url)
        self.origin = origin
        if system_id is not None and not 1 <= system_id <= 255:
            raise ValueError(f"system_id: must be within 1..255, got {system_id}")
        for name, value in (
            ("connect_timeout_s", connect_timeout_s),
            ("link_timeout_s", link_timeout_s),
            ("takeoff_tolerance_m", takeoff_tolerance_m),
            ("telemetry_rate_hz", telemetry_rate_hz),
        ):
            if not math.isfinite(value) or value <= 0:
                raise ValueError(f"{name}: must be a finite number > 0, got {value}")
        self.system_id = system_id
        choose_dialect(autopilot, "UNKNOWN")  # ValueError now for a bad setting
        self.autopilot = autopilot
        self.dialect: AutopilotDialect = PX4
        """The autopilot family, known once connected."""
        self.connect_timeout_s = connect_timeout_s
        self.link_timeout_s = link_timeout_s
        self.takeoff_tolerance_m = takeoff_tolerance_m
        self.speed_limit = speed_limit
        self.velocity_feedforward = velocity_feedforward
        self.telemetry_period_s = 1.0 / telemetry_rate_hz
        self.max_connect_attempts = max_connect_attempts
        self._state = _State()
        self._mavsdk: Any = None
        self._system: Any = None
        self._telemetry: Any = None
        self._action: Any = None
        self._param: Any = None
        self._direct: Any = None
        self._tasks: list[asyncio.Task[None]] = []
        self._failure: BaseException | None = None
        self._closed = False
        self._target_sysid = 0
        self._t0 = 0.0
        self._setpoint_sent_s = -math.inf
        self._speed_wanted: float | None = None
        self._speed_applied: float | None = None
        self._speed_set_s = -math.inf
        self._speed_event = asyncio.Event()
        self._speed_lock = asyncio.Lock()
        self._first_position = asyncio.Event()

    # -- connection -------------------------------------------------------------------
    async def connect(self) -> None:
        """Open the link and find the autopilot, retrying per ``reconnect_delay``."""
        if self._mavsdk is not None:
            return
        attempt = 0
        while True:
            try:
                await self._connect_once()
                return
            except VehicleError as exc:
                delay = reconnect_delay(attempt, exc, max_attempts=self.max_connect_attempts)
                if delay is None:
                    raise
                log.warning("vehicle %s: %s; retrying in %.1f s", self.url, exc, delay)
                await asyncio.sleep(delay)
                attempt += 1

    async def _connect_once(self) -> None:
        from mavsdk.asyncio import ComponentType, Configuration, Mavsdk
        from mavsdk.asyncio.plugins.action import ActionAsync
        from mavsdk.asyncio.plugins.mavlink_direct import MavlinkDirectAsync
        from mavsdk.asyncio.plugins.param import ParamAsync
        from mavsdk.asyncio.plugins.telemetry import TelemetryAsync
        from mavsdk.exceptions import MavsdkError

        loop = asyncio.get_running_loop()
        mavsdk = Mavsdk(Configuration.create_with_component_type(ComponentType.COMPANION_COMPUTER))
        try:
            try:
                await mavsdk.add_any_connection(self._mavsdk_url)
            except MavsdkError as exc:
                if "URL_INVALID" in str(exc):
                    raise ConnectionUrlError(f"vehicle url {self.url!r}: {exc}") from exc
                raise VehicleError(f"vehicle url {self.url!r}: {exc}") from exc
            system = await self._find_system(mavsdk)
        except BaseException:
            mavsdk.destroy()
            raise
        self._mavsdk = mavsdk
        self._system = system
        self._target_sysid = await system.get_system_id()
        detected = getattr(await system.autopilot_type(), "name", "UNKNOWN")
        self.dialect = choose_dialect(self.autopilot, str(detected))
        log.info("vehicle %s: autopilot %s (heartbeat: %s)", self.url, self.dialect.name, detected)
        self._telemetry = TelemetryAsync(system)
        self._action = ActionAsync(system)
        self._param = ParamAsync(system)
        self._direct = MavlinkDirectAsync(system)
        self._t0 = loop.time()
        self._state.connected = True
        for stream_id, rate_hz in self.dialect.stream_rates_hz.items():
            await self._request_stream(stream_id, rate_hz)
        for rate_setter in (
            self._telemetry.set_rate_position,
            self._telemetry.set_rate_velocity_ned,
        ):
            with contextlib.suppress(MavsdkError):
                await asyncio.wait_for(rate_setter(1.0 / self.telemetry_period_s), 2.0)
        tel = self._telemetry
        self._spawn("position", tel.subscribe_position, self._on_position)
        self._spawn("velocity", tel.subscribe_velocity_ned, self._on_velocity)
        self._spawn("raw_gps", tel.subscribe_raw_gps, self._on_raw_gps)
        self._spawn("armed", tel.subscribe_armed, self._on_armed)
        self._spawn("in_air", tel.subscribe_in_air, self._on_in_air)
        self._spawn("battery", tel.subscribe_battery, self._on_battery)
        self._spawn("flight_mode", tel.subscribe_flight_mode, self._on_flight_mode)
        self._spawn("health", tel.subscribe_health, self._on_health)
        self._spawn("home", tel.subscribe_home, self._on_home)
        self._spawn("connection", system.is_connected_state, self._on_connected)
        # The heartbeat carries the mode: its timing gives the mode watch its grace.
        self._spawn(
            "heartbeat", lambda: self._direct.subscribe_message("HEARTBEAT"), self._on_heartbeat
        )
        if self.speed_limit:
            self._tasks.append(
                asyncio.create_task(self._speed_limit_writer(), name="vehicle-speed-limit")
            )

    async def _find_system(self, mavsdk: Any) -> Any:
        loop = asyncio.get_running_loop()
        deadline = loop.time() + self.connect_timeout_s
        if self.system_id is None:
            system = await mavsdk.first_autopilot(timeout_s=self.connect_timeout_s)
            if system is None:
                raise VehicleError(
                    f"vehicle url {self.url!r}: no autopilot heard within "
                    f"{self.connect_timeout_s:g} s"
                )
            return system
        while loop.time() < deadline:
            for system in await mavsdk.get_systems():
                if await system.get_system_id() == self.system_id and await system.has_autopilot():
                    return system
            await asyncio.sleep(0.1)
        raise VehicleError(
            f"vehicle url {self.url!r}: no autopilot with system id {self.system_id} "
            f"within {self.connect_timeout_s:g} s"
        )

    def _spawn(
        self,
        name: str,
        stream: Callable[[], AsyncIterator[Any]],
        handler: Callable[[Any], None],
    ) -> None:
        async def consume() -> None:
            async for item in stream():
                handler(item)

        task = asyncio.create_task(consume(), name=f"vehicle-{name}")
        task.add_done_callback(self._task_done)
        self._tasks.append(task)

    def _task_done(self, task: asyncio.Task[None]) -> None:
        if task.cancelled() or self._failure is not None:
            return
        exc = task.exception()
        if exc is not None:
            log.error("vehicle %s: %s stopped: %r", self.url, task.get_name(), exc)
            self._failure = exc

    async def close(self) -> None:
        self._closed = True
        for task in self._tasks:
            task.cancel()
        for task in self._tasks:
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await task
        self._tasks.clear()
        if self._mavsdk is not None:
            self._mavsdk.destroy()
            self._mavsdk = None

    # -- telemetry streams ------------------------------------------------------------
    def _now(self) -> float:
        return asyncio.get_running_loop().time()

    def _on_position(self, p: Any) -> None:
        lat, lon, alt = float(p.latitude_deg), float(p.longitude_deg), float(p.absolute_altitude_m)
        if not all(math.isfinite(v) for v in (lat, lon, alt)) or (lat == 0.0 and lon == 0.0):
            return  # ArduPilot reports 0°, 0° until it has a position
        s = self._state
        s.latitude_deg, s.longitude_deg, s.altitude_amsl_m = lat, lon, alt
        s.position_ned = self.origin.to_ned(lat, lon, alt)
        s.position_rx_s = self._now()
        self._first_position.set()

    def _on_velocity(self, v: Any) -> None:
        s = self._state
        now = self._now()
        vel = (float(v.north_m_s), float(v.east_m_s), float(v.down_m_s))
        if s.velocity_rx_s is not None:
            dt = now - s.velocity_rx_s
            if dt < 0.02:
                # Two samples of one burst: keep the older time base, do not differentiate.
                s.velocity_ned = vel
                return
            raw = tuple((new - old) / dt for new, old in zip(vel, s.velocity_ned, strict=True))
            s.accel_ned = tuple(  # type: ignore[assignment]
                a + ACCEL_FILTER * (r - a) for a, r in zip(s.accel_ned, raw, strict=True)
            )
        s.velocity_ned = vel
        s.velocity_rx_s = now

    def _on_raw_gps(self, g: Any) -> None:
        hacc = float(g.horizontal_uncertainty_m)
        if not (math.isfinite(hacc) and hacc > 0):
            # No accuracy field: HDOP times a 1 m range error is the usual stand-in.
            hacc = float(g.hdop) if math.isfinite(float(g.hdop)) and g.hdop > 0 else math.nan
        self._state.gps_hacc_m = hacc

    def _on_armed(self, armed: Any) -> None:
        self._state.armed = bool(armed)

    def _on_in_air(self, in_air: Any) -> None:
        self._state.in_air = bool(in_air)

    def _on_battery(self, b: Any) -> None:
        self._state.battery_pct = float(b.remaining_percent)

    def _on_flight_mode(self, mode: Any) -> None:
        self._state.flight_mode = str(getattr(mode, "name", mode))

    def _on_heartbeat(self, m: Any) -> None:
        if int(m.system_id) == self._target_sysid and int(m.component_id) == AUTOPILOT_COMPONENT_ID:
            self._state.mode_report_s = self._now()

    def _on_health(self, h: Any) -> None:
        self._state.global_position_ok = bool(h.is_global_position_ok)
        self._state.home_position_ok = bool(h.is_home_position_ok)

    def _on_home(self, h: Any) -> None:
        lat, lon, alt = float(h.latitude_deg), float(h.longitude_deg), float(h.absolute_altitude_m)
        if all(math.isfinite(v) for v in (lat, lon, alt)):
            self._state.home_ned = self.origin.to_ned(lat, lon, alt)

    def _on_connected(self, connected: Any) -> None:
        self._state.connected = bool(connected)
        if not connected:
            log.warning("vehicle %s: autopilot disconnected (heartbeats timed out)", self.url)

    # -- link health ------------------------------------------------------------------
    def link_ok(self) -> bool:
        s = self._state
        return (
            self._mavsdk is not None
            and self._failure is None
            and s.connected
            and self._now() - s.position_rx_s <= self.link_timeout_s
        )

    def _require_link(self, what: str) -> None:
        if self._mavsdk is None:
            raise VehicleError(f"{what}: not connected (call connect() first)")
        if self._failure is not None:
            raise VehicleError(f"{what}: telemetry failed: {self._failure!r}")
        s = self._state
        if not s.connected:
            raise VehicleError(f"{what}: link to the autopilot lost (no heartbeat)")
        age = self._now() - s.position_rx_s
        if age > self.link_timeout_s:
            raise VehicleError(f"{what}: link to the autopilot lost (no position for {age:.1f} s)")

    def snapshot(self) -> Telemetry:
        """The latest state as one ``Telemetry`` (position NaN until the first fix)."""
        s = self._state
        pos = s.position_ned or (math.nan, math.nan, math.nan)
        return Telemetry(
            time_s=self._now(),
            position_ned=pos,
            latitude_deg=s.latitude_deg,
            longitude_deg=s.longitude_deg,
            altitude_amsl_m=s.altitude_amsl_m,
            velocity_ned=s.velocity_ned,
            accel_ned=s.accel_ned,
            gps_hacc_m=s.gps_hacc_m,
            armed=s.armed,
            in_air=s.in_air,
            battery_pct=s.battery_pct,
            flight_mode=s.flight_mode,
            link_ok=self.link_ok(),
            link_silent_s=max(0.0, self._now() - s.position_rx_s),
            mode_report_s=s.mode_report_s,
        )

    async def telemetry(self) -> AsyncIterator[Telemetry]:
        """Snapshots at ``telemetry_rate_hz`` from the first position fix until closed."""
        await self._first_position.wait()
        while not self._closed:
            yield self.snapshot()
            await asyncio.sleep(self.telemetry_period_s)

    async def _wait_for(self, what: str, timeout_s: float, done: Callable[[], bool]) -> None:
        """Poll ``done`` until true; VehicleError on timeout or a lost link."""
        deadline = self._now() + timeout_s
        while not done():
            self._require_link(what)
            if self._now() > deadline:
                raise VehicleError(f"{what}: not done within {timeout_s:g} s")
            await asyncio.sleep(0.05)

    # -- commands ---------------------------------------------------------------------
    async def wait_ready(self, timeout_s: float) -> None:
        if self._mavsdk is None:
            raise VehicleError("wait_ready: not connected (call connect() first)")
        s = self._state
        deadline = self._now() + timeout_s
        # The health flags can say "home ok" before the HOME_POSITION itself has come
        # (an autopilot up for a while when the agent connects): take-off needs it.
        while not (
            s.global_position_ok
            and s.home_position_ok
            and s.position_ned is not None
            and s.home_ned is not None
        ):
            if self._now() > deadline:
                raise VehicleError(
                    f"wait_ready: not ready within {timeout_s:g} s (global position ok: "
                    f"{s.global_position_ok}, home ok: {s.home_position_ok}, "
                    f"position received: {s.position_ned is not None}, "
                    f"home received: {s.home_ned is not None})"
                )
            await asyncio.sleep(0.05)

    async def _command(self, what: str, call: Callable[[], Awaitable[Any]]) -> None:
        from mavsdk.exceptions import MavsdkError

        self._require_link(what)
        try:
            await call()
        except MavsdkError as exc:
            result = getattr(getattr(exc, "result", None), "name", None) or str(exc)
            raise VehicleError(f"{what} refused by the autopilot: {result}") from exc

    async def arm(self) -> None:
        if self.dialect.mode_before_arm:
            # ArduCopter takes off only in GUIDED, and arms there without a throttle stick.
            await self._set_mode("arm", self.dialect.offboard_custom_mode)
        await self._command("arm", lambda: self._action.arm())

    async def disarm(self) -> None:
        await self._command("disarm", lambda: self._action.disarm())

    async def hold(self) -> None:
        await self._command("hold", lambda: self._action.hold())

    async def takeoff(self, altitude_m: float) -> None:
        if not (math.isfinite(altitude_m) and altitude_m > 0):
            raise ValueError(f"takeoff altitude must be a finite number > 0 m, got {altitude_m}")
        self._require_link("takeoff")
        home = self._state.home_ned
        if home is None:
            raise VehicleError("takeoff: no home position yet (call wait_ready first)")
        # The autopilot climbs relative to home; the mission altitude is above the origin.
        relative_m = altitude_m + home[2]
        if relative_m < 1.0:
            raise VehicleError(
                f"takeoff: {altitude_m:g} m above the origin is only {relative_m:.2f} m "
                "above home (need ≥ 1 m)"
            )
        await self._command("takeoff", lambda: self._action.set_takeoff_altitude(float(relative_m)))
        await self._command("takeoff", lambda: self._action.takeoff())

        def there() -> bool:
            p = self._state.position_ned
            return p is not None and abs(-p[2] - altitude_m) <= self.takeoff_tolerance_m

        await self._wait_for("takeoff", relative_m / 0.5 + 20.0, there)

    async def land(self) -> None:
        await self._command("land", lambda: self._action.land())
        p = self._state.position_ned
        home_d = self._state.home_ned[2] if self._state.home_ned else 0.0
        height = max(0.0, home_d - p[2]) if p is not None else 10.0
        await self._wait_for("land", height / 0.3 + 20.0, lambda: not self._state.in_air)

    async def set_position_setpoint(
        self, position_ned: Vec3, speed_mps: float, velocity_ne: Vec2 = (0.0, 0.0)
    ) -> None:
        from mavsdk.exceptions import MavsdkError
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        if len(position_ned) != 3 or not all(math.isfinite(c) for c in position_ned):
            raise ValueError(f"setpoint must be 3 finite numbers (NED), got {position_ned!r}")
        if not (math.isfinite(speed_mps) and speed_mps > 0):
            raise ValueError(f"setpoint speed must be a finite number > 0 m/s, got {speed_mps}")
        if len(velocity_ne) != 2 or not all(math.isfinite(c) for c in velocity_ne):
            raise ValueError(f"feed-forward must be 2 finite numbers (NE), got {velocity_ne!r}")
        self._require_link("setpoint")
        ff = self.velocity_feedforward and self.dialect.velocity_feedforward
        vn, ve = velocity_ne if ff else (0.0, 0.0)
        lat, lon, alt = self.origin.to_geodetic(*position_ned)
        now = self._now()
        fields = {
            "time_boot_ms": int((now - self._t0) * 1000) & 0xFFFFFFFF,
            "target_system": self._target_sysid,
            "target_component": AUTOPILOT_COMPONENT_ID,
            "coordinate_frame": MAV_FRAME_GLOBAL_INT,
            "type_mask": SETPOINT_TYPE_MASK_FF if ff else SETPOINT_TYPE_MASK,
            "lat_int": round(lat * 1e7),
            "lon_int": round(lon * 1e7),
            "alt": alt,
            "vx": vn,
            "vy": ve,
            "vz": 0.0,
            "afx": 0.0,
            "afy": 0.0,
            "afz": 0.0,
            "yaw": 0.0,
            "yaw_rate": 0.0,
        }
        message = MavlinkMessage(
            message_name="SET_POSITION_TARGET_GLOBAL_INT",
            target_system_id=self._target_sysid,
            target_component_id=AUTOPILOT_COMPONENT_ID,
            fields_json=json.dumps(fields),
        )
        try:
            await self._direct.send_message(message)
        except MavsdkError as exc:
            raise VehicleError(f"setpoint: could not send: {exc}") from exc
        self._setpoint_sent_s = now
        self._speed_wanted = float(speed_mps)
        self._speed_event.set()

    async def start_offboard(self) -> None:
        self._require_link("start_offboard")
        if self._now() - self._setpoint_sent_s > SETPOINT_FRESH_S:
            raise VehicleError(
                "start_offboard: stream position setpoints first (set_position_setpoint "
                "at ≥ 10 Hz for about a second)"
            )
        if self.speed_limit:
            await self._apply_speed_limit(force=True)
        await self._set_mode("start_offboard", self.dialect.offboard_custom_mode)
        if self.dialect.name == "ardupilot":
            # ArduCopter drops position targets outside GUIDED: see it reported first
            # (MAVSDK reports GUIDED as OFFBOARD).
            await self._wait_for(
                "start_offboard (GUIDED)",
                MODE_CONFIRM_S,
                lambda: self._state.flight_mode == "OFFBOARD",
            )
            if self.speed_limit and self._speed_applied is not None:
                await self._change_speed(self._speed_applied)

    async def _set_mode(self, what: str, custom_mode: int) -> None:
        """MAV_CMD_DO_SET_MODE to the autopilot's ``custom_mode``; VehicleError unless ACCEPTED."""
        base_mode = MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
        if self._state.armed:
            base_mode |= MAV_MODE_FLAG_SAFETY_ARMED
        result = await self._command_long(what, MAV_CMD_DO_SET_MODE, base_mode, custom_mode)
        if result != 0:
            raise VehicleError(
                f"{what}: mode change refused by the autopilot (MAV_RESULT {result})"
            )

    async def _command_long(self, what: str, command: int, *params: float) -> int | None:
        """Send COMMAND_LONG ``command`` with ``params`` (param1 first) and wait for the ACK;
        its MAV_RESULT."""
        from mavsdk.exceptions import MavsdkError
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        self._require_link(what)
        values = [float(v) for v in params] + [0.0] * (7 - len(params))
        fields: dict[str, float | int] = {
            "target_system": self._target_sysid,
            "target_component": AUTOPILOT_COMPONENT_ID,
            "command": command,
            "confirmation": 0,
        }
        fields.update({f"param{k + 1}": v for k, v in enumerate(values)})
        try:
            ack = await self._direct.send_command(
                MavlinkMessage(
                    message_name="COMMAND_LONG",
                    target_system_id=self._target_sysid,
                    target_component_id=AUTOPILOT_COMPONENT_ID,
                    fields_json=json.dumps(fields),
                )
            )
        except MavsdkError as exc:
            raise VehicleError(f"{what}: no answer from the autopilot: {exc}") from exc
        result = json.loads(ack.fields_json or "{}").get("result")
        return int(result) if isinstance(result, int | float) else None

    async def _request_stream(self, stream_id: int, rate_hz: float) -> None:
        """REQUEST_DATA_STREAM on this link (ArduPilot: sets its ``MAVn_*`` rate for it)."""
        from mavsdk.exceptions import MavsdkError
        from mavsdk.plugins.mavlink_direct import MavlinkMessage

        fields = {
            "target_system": self._target_sysid,
            "target_component": AUTOPILOT_COMPONENT_ID,
            "req_stream_id": stream_id,
            "req_message_rate": max(1, round(rate_hz)),
            "start_stop": 1,
        }
        try:
            await self._direct.send_message(
                MavlinkMessage(
                    message_name="REQUEST_DATA_STREAM",
                    target_system_id=self._target_sysid,
                    target_component_id=AUTOPILOT_COMPONENT_ID,
                    fields_json=json.dumps(fields),
                )
            )
        except MavsdkError as exc:
            raise VehicleError(f"vehicle url {self.url!r}: stream request failed: {exc}") from exc

    async def _change_speed(self, speed_mps: float) -> None:
        """MAV_CMD_DO_CHANGE_SPEED: ArduCopter's running GUIDED controller takes the new
        limit at once (it reads WPNAV_SPEED only when it starts)."""
        from swarm_agent.vehicles.ardupilot import SPEED_TYPE_GROUNDSPEED

        result = await self._command_long(
            "speed limit", MAV_CMD_DO_CHANGE_SPEED, SPEED_TYPE_GROUNDSPEED, speed_mps, -1.0
        )
        if result != 0:
            raise VehicleError(
                f"speed limit: DO_CHANGE_SPEED {speed_mps:g} refused (MAV_RESULT {result})"
            )

    # -- speed limit ------------------------------------------------------------------
    async def _speed_limit_writer(self) -> None:
        while True:
            await self._speed_event.wait()
            self._speed_event.clear()
            wait = self._speed_set_s + SPEED_PARAM_MIN_INTERVAL_S - self._now()
            if wait > 0:
                await asyncio.sleep(wait)
            try:
                await self._apply_speed_limit(force=False)
            except VehicleError as exc:
                # Not fatal: the autopilot keeps its previous limit. Try again later.
                log.warning("vehicle %s: %s", self.url, exc)
                self._speed_set_s = self._now()

    async def _apply_speed_limit(self, *, force: bool) -> None:
        from mavsdk.exceptions import MavsdkError

        async with self._speed_lock:
            want = self._speed_wanted
            if want is None or not self.speed_limit:
                return
            applied = self._speed_applied
            if applied is not None and abs(want - applied) < SPEED_PARAM_TOLERANCE_MPS:
                return
            if not force and self._now() - self._speed_set_s < SPEED_PARAM_MIN_INTERVAL_S:
                self._speed_event.set()
                return
            self._speed_set_s = self._now()
            d = self.dialect
            try:
                await self._param.set_param_float(d.speed_param, d.speed_param_value(want))
            except MavsdkError as exc:
                raise VehicleError(
                    f"could not set the speed limit {d.speed_param}="
                    f"{d.speed_param_value(want):g}: {exc}"
                ) from exc
            if d.change_speed_command and self._state.flight_mode == "OFFBOARD":
                await self._change_speed(want)
            self._speed_applied = want
