"""The simulated world and its handles: SimVehicle and SimRadio, in virtual time."""

from __future__ import annotations

import asyncio
import math
from collections.abc import Awaitable, Callable
from typing import TypeVar

import numpy as np
import pymap3d
import pytest

from swarm_agent.radios.base import Radio, RadioError
from swarm_agent.sim.vehicle import SimVehicle
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.sim.world import SimWorld, VehicleSpec, WorldSample, open_sim_vehicle
from swarm_agent.vehicles.base import Telemetry, Vehicle, VehicleError
from swarm_agent.vehicles.sim_url import parse_url as parse_sim_url

ORIGIN = (47.397742, 8.545594, 488.0)
T = TypeVar("T")


def in_world(world: SimWorld, body: Callable[[SimWorld], Awaitable[T]]) -> T:
    """Run ``body(world)`` in virtual time with the world's physics running."""

    async def main() -> T:
        physics = asyncio.create_task(world.run())
        try:
            return await body(world)
        finally:
            physics.cancel()

    return run_virtual(main())


async def start_offboard(
    vehicle: SimVehicle, goal: tuple[float, float, float], speed: float
) -> None:
    """Stream setpoints for 1.2 s at 10 Hz, then switch to OFFBOARD (PX4's rule)."""
    for _ in range(12):
        await vehicle.set_position_setpoint(goal, speed)
        await asyncio.sleep(0.1)
    await vehicle.start_offboard()


async def next_matching(
    vehicle: SimVehicle, pred: Callable[[Telemetry], bool], limit_s: float
) -> Telemetry:
    loop = asyncio.get_running_loop()
    deadline = loop.time() + limit_s
    async for snap in vehicle.telemetry():
        if pred(snap):
            return snap
        if loop.time() > deadline:
            break
    raise AssertionError("condition not met in time")


def test_handles_implement_the_protocols() -> None:
    world = SimWorld(2, ORIGIN, seed=0)
    assert isinstance(world.vehicle(0), Vehicle)
    assert isinstance(world.radio(1), Radio)
    assert world.vehicle(0) is world.vehicle(0)
    assert world.ids == (1, 2)
    assert world.index_of(2) == 1
    with pytest.raises(IndexError):
        world.vehicle(2)
    with pytest.raises(KeyError, match="no UAV with id 7"):
        world.index_of(7)


def test_vehicle_protocol_round_trip() -> None:
    world = SimWorld([VehicleSpec(id=5, start_ne=(3.0, 4.0))], ORIGIN, seed=1)

    async def body(world: SimWorld) -> list[tuple[str, float]]:
        loop = asyncio.get_running_loop()
        v = world.vehicle(0)
        log: list[tuple[str, float]] = []
        await v.connect()
        await v.wait_ready(timeout_s=5.0)
        first = await anext(v.telemetry())
        assert (
            first.flight_mode == "HOLD" and not first.armed and not first.in_air
        )  # PX4 boots in HOLD
        assert first.link_ok and first.battery_pct == 100.0
        assert math.hypot(first.position_ned[0] - 3.0, first.position_ned[1] - 4.0) < 5.0
        await v.arm()
        t0 = loop.time()
        await v.takeoff(10.0)
        log.append(("takeoff", loop.time() - t0))
        snap = v.snapshot()
        assert snap.flight_mode == "HOLD" and snap.in_air and snap.armed
        assert world.vehicles.pos[0, 2] == pytest.approx(-10.0, abs=0.2 + 3 * 0.5)

        goal = (23.0, 4.0, -10.0)
        await start_offboard(v, goal, 2.0)
        assert v.snapshot().flight_mode == "OFFBOARD"
        t0 = loop.time()
        telemetry = v.telemetry()
        async for snap in telemetry:
            await v.set_position_setpoint(goal, 2.0)
            if math.dist(snap.position_ned[:2], goal[:2]) < 1.0:
                break
            assert loop.time() - t0 < 30
        log.append(("offboard", loop.time() - t0))
        await v.hold()
        assert v.snapshot().flight_mode == "HOLD"
        with pytest.raises(VehicleError, match="disarm in flight"):
            await v.disarm()
        t0 = loop.time()
        await v.land()
        log.append(("land", loop.time() - t0))
        snap = v.snapshot()
        assert snap.flight_mode == "LAND" and not snap.in_air and snap.armed
        assert snap.battery_pct < 100.0
        await asyncio.sleep(2.1)  # PX4 disarms COM_DISARM_LAND (2 s) after landing
        assert not v.snapshot().armed
        await v.disarm()  # harmless
        await v.close()
        await v.close()  # idempotent
        with pytest.raises(VehicleError, match="closed"):
            await v.arm()
        return log

    log = dict(in_world(world, body))
    assert 7.0 < log["takeoff"] < 13.0
    assert 9.0 < log["offboard"] < 14.0  # 20 m at 2 m/s: ideal 10.9 s
    assert 10.0 < log["land"] < 14.0


def test_telemetry_rate_and_geodetic_match_ned() -> None:
    world = SimWorld([VehicleSpec(id=1, start_ne=(100.0, -50.0))], ORIGIN, seed=2)

    async def body(world: SimWorld) -> list[Telemetry]:
        v = world.vehicle(0)
        await v.connect()
        await v.wait_ready(5.0)
        snaps = []
        async for snap in v.telemetry():
            snaps.append(snap)
            if len(snaps) == 21:
                break
        return snaps

    snaps = in_world(world, body)
    times = [s.time_s for s in snaps]
    # The first snapshot at once, then on the 10 Hz grid.
    assert np.allclose(np.diff(times[1:]), 0.1)
    assert all(abs(t * 10 - round(t * 10)) < 1e-9 for t in times[1:])
    for s in snaps:
        n, e, d = pymap3d.geodetic2ned(s.latitude_deg, s.longitude_deg, s.altitude_amsl_m, *ORIGIN)
        assert (n, e, d) == pytest.approx(s.position_ned, abs=1e-4)
        assert s.gps_hacc_m == 1.0
    # Measured GPS: the reported position wanders around the truth.
    assert 0.0 < math.dist(snaps[-1].position_ned, (100.0, -50.0, 0.0)) < 6.0


def test_commands_refused_like_px4() -> None:
    world = SimWorld(1, ORIGIN, seed=3, gps="ideal")

    async def body(world: SimWorld) -> None:
        v = world.vehicle(0)
        with pytest.raises(VehicleError, match="not connected"):
            await v.arm()
        await v.connect()
        await v.wait_ready(1.0)
        with pytest.raises(VehicleError, match="not armed"):
            await v.takeoff(10.0)
        await v.arm()
        with pytest.raises(VehicleError, match="altitude must be > 0"):
            await v.takeoff(-3.0)
        with pytest.raises(VehicleError, match="no position setpoint stream"):
            await v.start_offboard()
        with pytest.raises(VehicleError, match="setpoint speed"):
            await v.set_position_setpoint((0.0, 0.0, -10.0), -1.0)
        await v.land()  # on the ground already: returns at once
        await v.disarm()
        assert not world.vehicles.armed[0]
        await v.close()

    in_world(world, body)


def test_wait_ready_times_out_without_physics() -> None:
    world = SimWorld(1, ORIGIN, seed=3)

    async def main() -> None:
        v = world.vehicle(0)
        await v.connect()
        with pytest.raises(VehicleError, match=r"not ready within 2\.0 s.*not running"):
            await v.wait_ready(2.0)
        with pytest.raises(VehicleError, match="arming refused, no GPS fix"):
            await v.arm()

    run_virtual(main())


def test_kill_link_stops_telemetry_and_fails_commands() -> None:
    world = SimWorld(1, ORIGIN, seed=4)

    async def body(world: SimWorld) -> list[Telemetry]:
        v = world.vehicle(0)
        await v.connect()
        await v.wait_ready(5.0)
        await v.arm()
        await v.takeoff(5.0)
        await start_offboard(v, (0.0, 0.0, -5.0), 1.0)
        seen: list[Telemetry] = []

        async def collect() -> None:
            async for snap in v.telemetry():
                seen.append(snap)

        reader = asyncio.create_task(collect())
        await asyncio.sleep(1.0)
        world.kill_link(0)
        await asyncio.sleep(3.0)
        with pytest.raises(VehicleError, match="link to the flight controller lost"):
            await v.set_position_setpoint((0.0, 0.0, -5.0), 1.0)
        # The autopilot's offboard failsafe kicked in: it holds in the air.
        assert world.flight_mode(0) == "HOLD" and world.vehicles.in_air()[0]
        count = len(seen)
        await asyncio.sleep(2.0)
        assert len(seen) == count  # silence
        await v.close()
        await asyncio.wait_for(reader, 1.0)  # the stream ends on close
        return seen

    seen = in_world(world, body)
    assert seen[-1].link_ok is False
    assert all(s.link_ok for s in seen[:-1])
    assert 9 <= len(seen) <= 12


def test_radio_delivery_latency_and_own_frames() -> None:
    world = SimWorld(3, ORIGIN, seed=5, packet_loss="none")

    async def body(world: SimWorld) -> dict[int, list[tuple[float, bytes]]]:
        loop = asyncio.get_running_loop()
        radios = [world.radio(i) for i in range(3)]
        got: dict[int, list[tuple[float, bytes]]] = {0: [], 1: [], 2: []}

        async def listen(i: int) -> None:
            async for frame in radios[i].frames():
                got[i].append((loop.time(), frame))

        for r in radios:
            await r.open()
            assert r.healthy
        tasks = [asyncio.create_task(listen(i)) for i in range(3)]
        t_send = loop.time()
        await radios[0].send(b"from-0")
        await radios[1].send(b"from-1")
        await asyncio.sleep(0.1)
        with pytest.raises(RadioError, match="101 bytes exceeds max_frame_bytes 100"):
            await radios[2].send(bytes(101))
        await radios[2].send(bytes(100))
        await asyncio.sleep(0.1)
        for r in radios:
            await r.close()
        await asyncio.gather(*tasks)
        for i in range(3):
            got[i] = [(t - t_send, f) for t, f in got[i]]
        assert radios[2].stats.send_failures == 1
        assert radios[0].stats.frames_sent == 1 and radios[0].stats.frames_received == 2
        with pytest.raises(RadioError, match="not open"):
            await radios[0].send(b"x")
        return got

    got = in_world(world, body)
    # Frames of different senders sent together may arrive in either order (jitter).
    assert sorted(f for _, f in got[0]) == sorted([b"from-1", bytes(100)])
    assert sorted(f for _, f in got[1]) == sorted([b"from-0", bytes(100)])
    assert sorted(f for _, f in got[2]) == sorted([b"from-0", b"from-1"])
    first_latencies = [t for i in range(3) for t, f in got[i] if f != bytes(100)]
    assert all(0.004 <= t <= 0.006 for t in first_latencies)
    assert world.medium_stats.frames == 3 and world.medium_stats.delivered == 6


def test_radio_loss_uses_true_distance() -> None:
    specs = [
        VehicleSpec(id=1, start_ne=(0.0, 0.0)),
        VehicleSpec(id=2, start_ne=(5.0, 0.0)),
        VehicleSpec(id=3, start_ne=(40.0, 0.0)),
        VehicleSpec(id=4, start_ne=(150.0, 0.0)),
    ]
    world = SimWorld(specs, ORIGIN, seed=6, packet_loss="xbee")

    async def body(world: SimWorld) -> list[int]:
        radios = [world.radio(i) for i in range(4)]
        for r in radios:
            await r.open()
        for _ in range(1000):
            await radios[0].send(b"hello")
            await asyncio.sleep(0.01)
        await asyncio.sleep(0.1)
        return [r.stats.frames_received for r in radios]

    received = in_world(world, body)
    assert received[0] == 0  # never its own
    assert received[1] == 1000  # 5 m: no loss
    assert 870 <= received[2] <= 930  # 40 m: about 10 % lost
    assert received[3] == 0  # beyond the range
    assert world.medium_stats.lost == 1000 - received[2] + 1000


def test_dead_or_closed_radio_hears_nothing() -> None:
    world = SimWorld(3, ORIGIN, seed=7)

    async def body(world: SimWorld) -> list[int]:
        radios = [world.radio(i) for i in range(3)]
        await radios[0].open()
        await radios[1].open()
        # radio 2 never opened
        world.kill_radio(1)
        assert not radios[1].healthy
        with pytest.raises(RadioError, match="radio lost"):
            await radios[1].send(b"x")
        await radios[0].send(b"y")
        await asyncio.sleep(0.1)
        return [r.stats.frames_received for r in radios]

    assert in_world(world, body) == [0, 0, 0]


def test_ground_truth_samples_and_listeners() -> None:
    world = SimWorld(2, ORIGIN, seed=8, sample_hz=5.0)
    heard: list[WorldSample] = []
    world.add_listener(heard.append)

    async def body(world: SimWorld) -> None:
        await asyncio.sleep(2.01)

    in_world(world, body)
    # One at the start, then every 0.2 s.
    assert len(world.history) == len(heard) == 11
    assert np.allclose([s.time_s for s in world.history], np.arange(11) * 0.2)
    rows = list(world.history[-1].rows())
    assert rows[1][1] == 2 and rows[1][2] == (0.0, 10.0, 0.0) and rows[1][4] == "HOLD"


def fly_small_world(seed: int) -> list[WorldSample]:
    specs = [VehicleSpec(id=k + 1, start_ne=(0.0, 8.0 * k)) for k in range(3)]
    world = SimWorld(specs, ORIGIN, seed=seed, packet_loss="xbee", gust_std_mps=0.5)

    async def body(world: SimWorld) -> None:
        async def one(i: int) -> None:
            v, r = world.vehicle(i), world.radio(i)
            await v.connect()
            await r.open()
            await v.wait_ready(5.0)
            await v.arm()
            await v.takeoff(5.0 + i)
            tick = 0
            async for snap in v.telemetry():
                await v.set_position_setpoint((30.0, 8.0 * i, -5.0 - i), 2.0 + 0.5 * i)
                if snap.flight_mode != "OFFBOARD" and tick >= 12:
                    await v.start_offboard()
                tick += 1
                await r.send(f"{i}:{snap.position_ned[0]:.3f}".encode())
                if snap.position_ned[0] > 20.0:
                    break
            await v.land()

        await asyncio.gather(*(one(i) for i in range(3)))

    in_world(world, body)
    return world.history


def test_same_seed_same_run() -> None:
    a = fly_small_world(11)
    b = fly_small_world(11)
    c = fly_small_world(12)
    assert len(a) == len(b) > 100
    for sa, sb in zip(a, b, strict=True):
        assert sa.time_s == sb.time_s
        assert np.array_equal(sa.position_ned, sb.position_ned)
        assert np.array_equal(sa.velocity_ned, sb.velocity_ned)
        assert sa.flight_modes == sb.flight_modes
    assert not all(
        np.array_equal(sa.position_ned, sc.position_ned) for sa, sc in zip(a, c, strict=False)
    )


def test_bad_world_arguments_are_named() -> None:
    with pytest.raises(ValueError, match="duplicate UAV ids"):
        SimWorld([VehicleSpec(id=1), VehicleSpec(id=1)], ORIGIN)
    with pytest.raises(ValueError, match="origin"):
        SimWorld(1, (95.0, 0.0, 0.0))
    with pytest.raises(ValueError, match="gps"):
        SimWorld(1, ORIGIN, gps="great")
    with pytest.raises(ValueError, match="packet_loss"):
        SimWorld(1, ORIGIN, packet_loss=2.0)
    with pytest.raises(ValueError, match="vehicles"):
        SimWorld(0, ORIGIN)
    with pytest.raises(ValueError, match="COM_LOW_BAT_ACT"):
        SimWorld(1, ORIGIN, px4_params={"COM_LOW_BAT_ACT": 3})


# -- sim:// standalone ------------------------------------------------------------------------


def test_sim_url_options() -> None:
    assert parse_sim_url("sim://") == {"start": (0.0, 0.0), "seed": 0, "gps": "measured", "id": 1}
    opts = parse_sim_url("sim://?start=12.5,-3&seed=9&gps=ideal&id=4")
    assert opts == {"start": (12.5, -3.0), "seed": 9, "gps": "ideal", "id": 4}


@pytest.mark.parametrize(
    ("url", "message"),
    [
        ("udp://:14540", "not a sim:// URL"),
        ("sim://?start=1", "start=NORTH,EAST"),
        ("sim://?start=a,b", "start='a' is not a number"),
        ("sim://?seed=x", "seed='x' is not an integer"),
        ("sim://?gps=great", "gps='great'"),
        ("sim://?speed=3", "unknown option 'speed'"),
    ],
)
def test_bad_sim_urls_are_named(url: str, message: str) -> None:
    with pytest.raises(ValueError, match=message):
        parse_sim_url(url)


def test_standalone_sim_vehicle_owns_its_physics() -> None:
    async def main() -> tuple[float, float, int]:
        v = open_sim_vehicle("sim://?start=10,20&seed=3&gps=ideal", ORIGIN, {"jerk_mps3": 5.0})
        assert isinstance(v, Vehicle)
        await v.connect()
        await v.wait_ready(2.0)
        await v.arm()
        await v.takeoff(3.0)
        snap = v.snapshot()
        await v.land()
        await v.close()
        # The physics task is gone: nothing left on the loop but this task.
        others = [t for t in asyncio.all_tasks() if t is not asyncio.current_task()]
        return snap.position_ned[0], snap.position_ned[2], len(others)

    north, down, others = run_virtual(main())
    assert north == pytest.approx(10.0, abs=1e-6)
    assert down == pytest.approx(-3.0, abs=0.2)
    assert others == 0
