"""MavsdkVehicle against the simulated autopilot in its own process: real MAVLink over
UDP on loopback, real MAVSDK on both ends. Plus the pure helpers (URL translation,
reconnection policy)."""

from __future__ import annotations

import asyncio
import math
import sys
from collections.abc import AsyncIterator, Awaitable, Callable
from pathlib import Path

import pytest
from netutil import free_udp_port

from swarm_agent.core.geo import Origin
from swarm_agent.vehicles.base import Vehicle, VehicleError
from swarm_agent.vehicles.mavsdk_vehicle import (
    ConnectionUrlError,
    MavsdkVehicle,
    mavsdk_url,
    reconnect_delay,
)

ORIGIN = Origin(47.397742, 8.545594, 488.0)
ORIGIN_ARG = "47.397742,8.545594,488"
FAST = ["--param", "MPC_TKO_SPEED=3", "--param", "MPC_LAND_SPEED=3"]


# -- pure helpers -----------------------------------------------------------------------


@pytest.mark.parametrize(
    ("url", "expected"),
    [
        ("udp://:14540", "udpin://0.0.0.0:14540"),
        ("udp://127.0.0.1:14541", "udpin://127.0.0.1:14541"),
        ("udpin://0.0.0.0:14540", "udpin://0.0.0.0:14540"),
        ("udpout://10.0.0.2:14550", "udpout://10.0.0.2:14550"),
        ("tcp://127.0.0.1:5760", "tcpout://127.0.0.1:5760"),
        ("tcpin://0.0.0.0:5760", "tcpin://0.0.0.0:5760"),
        ("serial:///dev/ttyUSB0:57600", "serial:///dev/ttyUSB0:57600"),
        ("serial:///dev/ttyACM0?baud=921600", "serial:///dev/ttyACM0:921600"),
        # The fault options are the factory's: MAVSDK never sees them.
        ("udp://:14540?fault=stale_telemetry:at_s=1", "udpin://0.0.0.0:14540"),
        ("tcpout://10.0.0.2:5760?fault=task_raise:at_s=1&fault_seed=3", "tcpout://10.0.0.2:5760"),
        (
            "serial:///dev/ttyACM0?fault=task_raise:at_s=1&baud=921600",
            "serial:///dev/ttyACM0:921600",
        ),
    ],
)
def test_mavsdk_url(url: str, expected: str) -> None:
    assert mavsdk_url(url) == expected


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("sim://1", "unknown scheme"),
        ("udp://localhost", "port"),
        ("udpin://:99999", "port"),
        ("serial://", "device"),
        ("serial:///dev/ttyUSB0?baud=fast", "baud"),
        ("udp://:14540?colour=red", "unknown option 'colour' \\(known: fault, fault_seed\\)"),
        ("udpin://0.0.0.0:14540?baud=57600", "unknown option 'baud'"),
    ],
)
def test_mavsdk_url_rejects(url: str, message: str) -> None:
    with pytest.raises(ConnectionUrlError, match=message):
        mavsdk_url(url)
    with pytest.raises(ConnectionUrlError):
        MavsdkVehicle(url, ORIGIN)


def test_reconnect_delay_backs_off_caps_and_gives_up() -> None:
    err = VehicleError("no autopilot heard")
    delays = [reconnect_delay(a, err, base_s=0.5, cap_s=3.0, max_attempts=6) for a in range(6)]
    assert delays == [0.5, 1.0, 2.0, 3.0, 3.0, None]
    assert reconnect_delay(0, err, max_attempts=1) is None
    # A bad URL is never retried.
    assert reconnect_delay(0, ConnectionUrlError("bad")) is None
    assert reconnect_delay(0, ValueError("bad")) is None


def test_constructor_checks_its_arguments() -> None:
    with pytest.raises(ValueError, match="link_timeout_s"):
        MavsdkVehicle("udp://:14540", ORIGIN, link_timeout_s=0.0)
    with pytest.raises(ValueError, match="system_id"):
        MavsdkVehicle("udp://:14540", ORIGIN, system_id=0)
    assert isinstance(MavsdkVehicle("udp://:14540", ORIGIN), Vehicle)


async def test_commands_before_connect_raise() -> None:
    vehicle = MavsdkVehicle("udp://:14540", ORIGIN)
    with pytest.raises(VehicleError, match="not connected"):
        await vehicle.arm()
    with pytest.raises(VehicleError, match="not connected"):
        await vehicle.wait_ready(0.1)
    with pytest.raises(ValueError, match="speed"):
        await vehicle.set_position_setpoint((0.0, 0.0, -5.0), 0.0)
    with pytest.raises(ValueError, match="finite"):
        await vehicle.set_position_setpoint((math.nan, 0.0, -5.0), 1.0)


# -- against the simulated autopilot ---------------------------------------------------


StartSim = Callable[..., Awaitable[tuple[asyncio.subprocess.Process, MavsdkVehicle]]]


@pytest.fixture
async def start_sim(tmp_path: Path) -> AsyncIterator[StartSim]:
    """Start ``swarm-agent autopilot-sim`` in a process and a connected vehicle for it."""
    procs: list[asyncio.subprocess.Process] = []
    vehicles: list[MavsdkVehicle] = []

    async def start(
        *extra: str, sysid: int = 1, start: str = "0,0"
    ) -> tuple[asyncio.subprocess.Process, MavsdkVehicle]:
        port = free_udp_port()
        err = (tmp_path / f"sim-{port}.err").open("wb")
        proc = await asyncio.create_subprocess_exec(
            sys.executable,
            "-m",
            "swarm_agent",
            "autopilot-sim",
            "--connect",
            f"udpout://127.0.0.1:{port}",
            "--sysid",
            str(sysid),
            "--origin",
            ORIGIN_ARG,
            "--start",
            start,
            "--truth-log",
            str(tmp_path / f"truth-{port}.jsonl"),
            *FAST,
            *extra,
            stdout=asyncio.subprocess.DEVNULL,
            stderr=err,
        )
        err.close()
        procs.append(proc)
        vehicle = MavsdkVehicle(f"udp://127.0.0.1:{port}", ORIGIN, connect_timeout_s=10.0)
        vehicles.append(vehicle)
        await vehicle.connect()
        await vehicle.wait_ready(10.0)
        return proc, vehicle

    yield start
    for vehicle in vehicles:
        await vehicle.close()
    for proc in procs:
        if proc.returncode is None:
            proc.kill()
        await proc.wait()


async def wait_until(cond: Callable[[], bool], timeout_s: float, what: str) -> None:
    for _ in range(round(timeout_s / 0.05)):
        if cond():
            return
        await asyncio.sleep(0.05)
    assert cond(), f"{what}: not within {timeout_s} s"


class Streamer:
    """The agent's setpoint loop: one setpoint every 0.1 s until stopped."""

    def __init__(self, vehicle: MavsdkVehicle, target: tuple[float, float, float], speed: float):
        self.vehicle, self.target, self.speed = vehicle, target, speed
        self.task: asyncio.Task[None] | None = None

    async def _run(self) -> None:
        while True:
            await self.vehicle.set_position_setpoint(self.target, self.speed)
            await asyncio.sleep(0.1)

    def start(self) -> None:
        self.task = asyncio.create_task(self._run())

    async def stop(self) -> None:
        assert self.task is not None
        self.task.cancel()
        with pytest.raises(asyncio.CancelledError):
            await self.task


@pytest.mark.sitl
async def test_full_flight(start_sim: StartSim) -> None:
    _, vehicle = await start_sim(start="2,1")
    snap = vehicle.snapshot()
    assert snap.link_ok and not snap.armed and not snap.in_air
    assert snap.position_ned == pytest.approx((2.0, 1.0, 0.0), abs=0.03)
    telemetry = vehicle.telemetry()
    first = await anext(telemetry)
    assert first.link_ok and math.isfinite(first.latitude_deg)

    await vehicle.arm()
    await wait_until(lambda: vehicle.snapshot().armed, 3.0, "armed shows in telemetry")
    await vehicle.takeoff(5.0)
    snap = vehicle.snapshot()
    assert -snap.position_ned[2] == pytest.approx(5.0, abs=0.5)
    assert snap.in_air

    streamer = Streamer(vehicle, (12.0, 1.0, -5.0), 2.0)
    streamer.start()
    await asyncio.sleep(1.2)
    await vehicle.start_offboard()
    await wait_until(
        lambda: vehicle.snapshot().flight_mode == "OFFBOARD", 3.0, "mode OFFBOARD shows"
    )
    await wait_until(lambda: vehicle.snapshot().position_ned[0] > 6.0, 10.0, "flies north")
    snap = vehicle.snapshot()
    assert abs(snap.position_ned[1] - 1.0) < 0.3
    assert snap.velocity_ned[0] > 0.5
    assert math.hypot(*snap.velocity_ned[:2]) < 2.3  # the speed limit reached the autopilot
    samples = [await anext(telemetry) for _ in range(3)]
    assert all(s.flight_mode == "OFFBOARD" and s.link_ok for s in samples)
    assert samples[0].time_s < samples[1].time_s < samples[2].time_s

    # The agent stops streaming: the autopilot leaves offboard by itself.
    await streamer.stop()
    await wait_until(lambda: vehicle.snapshot().flight_mode == "HOLD", 4.0, "offboard lost")

    await vehicle.land()
    snap = vehicle.snapshot()
    assert not snap.in_air
    assert snap.position_ned[2] == pytest.approx(0.0, abs=0.1)
    await vehicle.disarm()
    await wait_until(lambda: not vehicle.snapshot().armed, 3.0, "disarmed")
    await telemetry.aclose()


@pytest.mark.sitl
async def test_offboard_refused_without_setpoint_stream(start_sim: StartSim) -> None:
    _, vehicle = await start_sim()
    await vehicle.arm()
    await vehicle.hold()
    await wait_until(lambda: vehicle.snapshot().flight_mode == "HOLD", 3.0, "HOLD shows")
    # Without any setpoint the vehicle does not even ask.
    with pytest.raises(VehicleError, match="stream position setpoints first"):
        await vehicle.start_offboard()
    # One setpoint is not a stream: the autopilot refuses.
    await vehicle.set_position_setpoint((0.0, 0.0, -3.0), 1.0)
    with pytest.raises(VehicleError, match="refused by the autopilot"):
        await vehicle.start_offboard()
    assert vehicle.snapshot().flight_mode != "OFFBOARD"
    # Commands the autopilot refuses raise too: disarmed, no takeoff.
    await vehicle.disarm()
    await wait_until(lambda: not vehicle.snapshot().armed, 3.0, "disarmed")
    with pytest.raises(VehicleError, match="takeoff refused"):
        await vehicle.takeoff(3.0)


@pytest.mark.sitl
async def test_killed_autopilot_means_link_lost(start_sim: StartSim) -> None:
    proc, vehicle = await start_sim()
    assert vehicle.snapshot().link_ok
    proc.kill()
    await proc.wait()
    await wait_until(lambda: not vehicle.snapshot().link_ok, 5.0, "link lost")
    with pytest.raises(VehicleError, match="link to the autopilot lost"):
        await vehicle.arm()
    with pytest.raises(VehicleError, match="link to the autopilot lost"):
        await vehicle.set_position_setpoint((0.0, 0.0, -3.0), 1.0)


@pytest.mark.sitl
async def test_connect_gives_up_when_nobody_answers() -> None:
    port = free_udp_port()
    vehicle = MavsdkVehicle(
        f"udp://127.0.0.1:{port}", ORIGIN, connect_timeout_s=0.3, max_connect_attempts=2
    )
    with pytest.raises(VehicleError, match="no autopilot heard"):
        await vehicle.connect()
    await vehicle.close()
