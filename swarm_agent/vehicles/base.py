"""The vehicle interface every flight-controller adapter implements."""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Protocol, runtime_checkable

from swarm_agent.core.neighbours import Vec2, Vec3

#: Query options any vehicle URL may carry, whatever its driver: the faults to wrap the
#: vehicle in (``drivers.fault_options`` reads them; each driver skips them).
FAULT_OPTIONS = ("fault", "fault_seed")


class VehicleError(Exception):
    """A command the vehicle refused or could not carry out, or a lost link."""


@dataclass(frozen=True, slots=True)
class Telemetry:
    """One snapshot of what the flight controller reports.

    ``time_s`` is the agent's monotonic clock (``loop.time()``) when the snapshot
    was taken; positions are NED metres from the mission origin.
    """

    time_s: float
    position_ned: Vec3
    latitude_deg: float
    longitude_deg: float
    altitude_amsl_m: float
    velocity_ned: Vec3
    accel_ned: Vec3
    gps_hacc_m: float
    armed: bool
    in_air: bool
    battery_pct: float
    """Remaining battery, 0–100."""
    flight_mode: str
    """"OFFBOARD", "HOLD", "TAKEOFF", "LAND", "MANUAL", ... (PX4-style names)."""
    link_ok: bool
    """False when the link to the flight controller is known to be lost."""
    link_silent_s: float = 0.0
    """How long the flight controller has been silent (no position) when the snapshot
    was taken, s; 0 where the vehicle cannot tell (the simulator's link is up or down)."""
    mode_report_s: float | None = None
    """When the autopilot's last mode report (HEARTBEAT) arrived, on the same clock as
    ``time_s``; None where the vehicle cannot tell (the simulator's mode is current)."""


@runtime_checkable
class Vehicle(Protocol):
    """A flight controller the agent can command.

    All methods raise ``VehicleError`` when the vehicle refuses or the link is lost.
    ``set_position_setpoint`` is cheap and non-blocking in effect: the agent calls it
    at the setpoint rate (≥ 10 Hz) with the latest waypoint.
    """

    async def connect(self) -> None:
        """Open the link to the flight controller."""

    async def wait_ready(self, timeout_s: float) -> None:
        """Wait until the vehicle has a global position and home and is armable."""

    async def arm(self) -> None: ...

    async def takeoff(self, altitude_m: float) -> None:
        """Climb to ``altitude_m`` above the origin; returns when there (hovering)."""

    async def set_position_setpoint(
        self, position_ned: Vec3, speed_mps: float, velocity_ne: Vec2 = (0.0, 0.0)
    ) -> None:
        """Fly towards ``position_ned`` at no more than ``speed_mps``; ``velocity_ne`` is a
        horizontal velocity feed-forward (``core.feedforward``) for an autopilot that
        flies the position with a P loop (PX4); others may ignore it."""

    async def start_offboard(self) -> None:
        """Enter offboard mode; setpoints must already be streaming."""

    async def hold(self) -> None:
        """Stop and hold the current position (leaves offboard)."""

    async def land(self) -> None:
        """Land where it is; returns once landed."""

    async def disarm(self) -> None: ...

    def telemetry(self) -> AsyncIterator[Telemetry]:
        """Telemetry snapshots at ≥ 5 Hz until the vehicle is closed."""
        ...

    async def close(self) -> None: ...
