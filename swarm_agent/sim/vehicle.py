"""The ``sim://`` vehicle: a ``Vehicle`` on one body of the simulated world, behaving like
a PX4 multicopter behind MAVSDK; the world is known only through ``SimBody`` below."""

from __future__ import annotations

import asyncio
import math
from collections.abc import AsyncIterator
from typing import Protocol

from swarm_agent.core.neighbours import Vec2, Vec3
from swarm_agent.sim.models import (
    CommandRejected,
    FloatArray,
    GpsArrayModel,
    Mode,
    VehicleArrayModel,
)
from swarm_agent.sim.px4_rules import Px4Rules
from swarm_agent.vehicles.base import Telemetry, VehicleError

#: Telemetry rate, Hz (MAVSDK's default position rate is similar).
TELEMETRY_HZ = 10.0


class SimBody(Protocol):
    """What a ``SimVehicle`` needs from its world (``swarm_agent.sim.world.SimWorld``)."""

    ids: tuple[int, ...]
    dt: float
    vehicles: VehicleArrayModel
    gps: GpsArrayModel
    px4: Px4Rules

    @property
    def battery(self) -> FloatArray: ...

    @property
    def running(self) -> bool: ...

    def link_ok(self, i: int) -> bool: ...

    def mode_change(self, i: int) -> asyncio.Future[None]: ...

    def wake(self, i: int) -> None: ...

    def flight_mode(self, i: int) -> str: ...

    def reported_row(self, i: int, now: float) -> tuple[list[float], list[float], list[float]]: ...

    async def run(self) -> None: ...


class SimVehicle:
    """Vehicle ``index`` of a simulated world, behind the ``Vehicle`` protocol."""

    def __init__(self, world: SimBody, index: int, *, owns_world: bool = False) -> None:
        self._world = world
        self._i = index
        self._owns_world = owns_world
        self._physics: asyncio.Task[None] | None = None
        self._connected = False
        self._closed = False
        self._closed_event: asyncio.Event | None = None
        self.uav_id = world.ids[index]

    # -- helpers -----------------------------------------------------------------------
    def _name(self) -> str:
        return f"sim vehicle {self.uav_id}"

    def _check_link(self) -> None:
        if self._closed:
            raise VehicleError(f"{self._name()}: closed")
        if not self._connected:
            raise VehicleError(f"{self._name()}: not connected")
        if not self._world.link_ok(self._i):
            raise VehicleError(f"{self._name()}: link to the flight controller lost")

    def _check_running(self) -> None:
        if not self._world.running:
            raise VehicleError(f"{self._name()}: the simulated world is not running")

    def _now(self) -> float:
        """The autopilot's clock: the model time of the last physics step."""
        return self._world.vehicles.time_s

    def _event(self) -> asyncio.Event:
        if self._closed_event is None:
            self._closed_event = asyncio.Event()
            if self._closed:
                self._closed_event.set()
        return self._closed_event

    async def _next_mode(self) -> int:
        """The flight mode after it next changes (or the link dies, or the world stops)."""
        await self._world.mode_change(self._i)
        self._check_link()
        return int(self._world.vehicles.mode[self._i])

    @property
    def link_ok(self) -> bool:
        return self._world.link_ok(self._i) and not self._closed

    # -- Vehicle protocol ----------------------------------------------------------------
    async def connect(self) -> None:
        if self._closed:
            raise VehicleError(f"{self._name()}: closed")
        if not self._world.link_ok(self._i):
            raise VehicleError(f"{self._name()}: no link to the flight controller")
        if self._owns_world and self._physics is None:
            self._physics = asyncio.create_task(
                self._world.run(), name=f"sim-physics-{self.uav_id}"
            )
        self._connected = True

    async def wait_ready(self, timeout_s: float) -> None:
        self._check_link()
        loop = asyncio.get_running_loop()
        deadline = loop.time() + timeout_s
        while not bool(self._world.gps.has_fix[self._i]):
            if loop.time() >= deadline:
                raise VehicleError(
                    f"{self._name()}: not ready within {timeout_s} s (no GPS fix"
                    + ("" if self._world.running else "; the simulated world is not running")
                    + ")"
                )
            await asyncio.sleep(min(self._world.dt, max(deadline - loop.time(), 0.0)))
            self._check_link()

    async def arm(self) -> None:
        self._check_link()
        if not bool(self._world.gps.has_fix[self._i]):
            raise VehicleError(f"{self._name()}: arming refused, no GPS fix yet")
        self._world.px4.arm(self._i, self._now())

    async def takeoff(self, altitude_m: float) -> None:
        self._check_link()
        self._check_running()
        try:
            self._world.px4.takeoff(self._i, altitude_m, self._now())
        except CommandRejected as exc:
            raise VehicleError(f"{self._name()}: {exc}") from None
        while True:
            mode = await self._next_mode()
            if mode == Mode.HOLD:
                return
            if mode != Mode.TAKEOFF:
                raise VehicleError(
                    f"{self._name()}: take-off interrupted (now {self._world.flight_mode(self._i)})"
                )
            self._check_running()

    async def set_position_setpoint(
        self, position_ned: Vec3, speed_mps: float, velocity_ne: Vec2 = (0.0, 0.0)
    ) -> None:
        # The model flies the position itself (no P loop to feed forward): velocity ignored.
        self._check_link()
        try:
            self._world.px4.setpoint(self._i, self._now(), position_ned, speed_mps)
        except CommandRejected as exc:
            raise VehicleError(f"{self._name()}: {exc}") from None

    async def start_offboard(self) -> None:
        self._check_link()
        try:
            self._world.px4.start_offboard(self._i, self._now())
        except CommandRejected as exc:
            raise VehicleError(f"{self._name()}: {exc}") from None

    async def hold(self) -> None:
        self._check_link()
        self._world.px4.hold(self._i, self._now())

    async def land(self) -> None:
        self._check_link()
        if int(self._world.vehicles.mode[self._i]) == Mode.GROUND:
            return
        self._check_running()
        try:
            self._world.px4.land(self._i, self._now())
        except CommandRejected as exc:
            raise VehicleError(f"{self._name()}: {exc}") from None
        while True:
            mode = await self._next_mode()
            if mode == Mode.GROUND:
                return
            if mode != Mode.LAND:
                raise VehicleError(
                    f"{self._name()}: landing interrupted (now {self._world.flight_mode(self._i)})"
                )
            self._check_running()

    async def disarm(self) -> None:
        self._check_link()
        try:
            self._world.px4.disarm(self._i, self._now())
        except CommandRejected as exc:
            raise VehicleError(f"{self._name()}: {exc}") from None

    def snapshot(self) -> Telemetry:
        """What the flight controller reports now (needs a running loop and a GPS fix)."""
        world = self._world
        i = self._i
        now = asyncio.get_running_loop().time()
        pos, vel, (lat, lon, alt) = world.reported_row(i, now)
        model = world.vehicles
        acc = model.acc[i].tolist()
        return Telemetry(
            time_s=now,
            position_ned=(pos[0], pos[1], pos[2]),
            latitude_deg=lat,
            longitude_deg=lon,
            altitude_amsl_m=alt,
            velocity_ned=(vel[0], vel[1], vel[2]),
            accel_ned=(acc[0], acc[1], acc[2]),
            gps_hacc_m=float(world.gps.hacc[i]),
            armed=bool(model.armed[i]),
            in_air=model.in_air_at(i),
            battery_pct=float(world.battery[i]),
            flight_mode=world.flight_mode(i),
            link_ok=self.link_ok,
        )

    def telemetry(self) -> AsyncIterator[Telemetry]:
        return self._telemetry()

    async def _telemetry(self) -> AsyncIterator[Telemetry]:
        loop = asyncio.get_running_loop()
        period = 1.0 / TELEMETRY_HZ
        closed = self._event()
        # Every stream ticks on the same grid k·period, so the world computes the
        # reported positions of all vehicles once per tick.
        tick = math.floor(loop.time() / period)
        while not self._closed:
            if not self._world.link_ok(self._i):
                # A lost link: one last snapshot saying so, then silence until closed.
                if self._world.gps.has_fix[self._i]:
                    yield self.snapshot()
                await closed.wait()
                return
            if self._connected and self._world.gps.has_fix[self._i]:
                yield self.snapshot()
            # A slow consumer skips ticks rather than bursting to catch up.
            tick = max(tick + 1, math.floor(loop.time() / period) + 1)
            await asyncio.sleep(max(tick * period - loop.time(), 0.0))

    async def close(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._connected = False
        if self._closed_event is not None:
            self._closed_event.set()
        self._world.wake(self._i)
        task, self._physics = self._physics, None
        if task is not None:
            task.cancel()
            try:
                await task
            except asyncio.CancelledError:
                current = asyncio.current_task()
                if current is not None and current.cancelling():
                    raise
