"""The fault wrappers on their own: ``FaultyRadio`` over a real in-memory medium,
``FaultyVehicle`` over a simulated vehicle, the skewed clock and ``charge_time`` —
all in virtual time."""

from __future__ import annotations

import asyncio
import itertools
import struct

import pytest

from swarm_agent.config.scenario import (
    FaultBurst,
    FaultClockSkew,
    FaultDuplicate,
    FaultGpsGlitch,
    FaultLatency,
    FaultLoss,
    FaultReorder,
    FaultSilent,
    FaultSpec,
    FaultStaleTelemetry,
    FaultTaskRaise,
)
from swarm_agent.core.geo import Origin
from swarm_agent.experiments.faults import FaultPlan, FaultyRadio, InjectedFault, charge_time
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.sim.world import SimWorld, VehicleSpec

ORIGIN = Origin(50.685, 10.938, 510.0)
N_FRAMES = 2000


async def _exchange(
    faults: list[FaultSpec], n: int = N_FRAMES, period_s: float = 0.01, seed: int = 3
) -> tuple[list[tuple[int, float, float]], FaultPlan, FaultyRadio]:
    """Node 1 sends ``n`` numbered frames to node 2 (behind the faults); returns
    (number, sent at, received at) per received frame."""
    medium = MemoryMedium()
    plan = FaultPlan(faults, seed)
    plan.mission_start_s = 0.0
    tx = MemoryRadio(medium, 1)
    rx = plan.radio(2, MemoryRadio(medium, 2))
    assert isinstance(rx, FaultyRadio)
    await tx.open()
    await rx.open()
    loop = asyncio.get_running_loop()
    got: list[tuple[int, float, float]] = []

    async def receive() -> None:
        async for frame in rx.frames():
            k, sent = struct.unpack("<Id", frame)
            got.append((k, sent, loop.time()))

    task = asyncio.create_task(receive())
    for k in range(n):
        await tx.send(struct.pack("<Id", k, loop.time()))
        await asyncio.sleep(period_s)
    await asyncio.sleep(10.0)  # let delayed frames arrive
    await rx.close()
    await task
    return got, plan, rx


def test_no_faults_hands_back_the_same_objects() -> None:
    plan = FaultPlan([FaultLoss(kind="loss", p=0.5, uav=3)], 0)
    radio = MemoryRadio(MemoryMedium(), 1)
    world = SimWorld(1, (ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_amsl_m))
    vehicle = world.vehicle(0)

    def wall() -> float:
        return 0.0

    assert plan.radio(1, radio) is radio  # the fault is for UAV 3 only
    assert plan.radio(3, radio) is not radio
    assert plan.vehicle(1, vehicle) is vehicle
    assert plan.wall(1, wall) is wall


def test_uniform_loss_drops_the_share_asked_for() -> None:
    got, plan, rx = run_virtual(_exchange([FaultLoss(kind="loss", p=0.3)]))
    lost = N_FRAMES - len(got)
    assert plan.counts["loss_dropped"] == lost
    assert rx.stats.dropped_by_reason["fault_loss"] == lost
    # Binomial(2000, 0.3): σ ≈ 20.5 frames.
    assert abs(lost - 0.3 * N_FRAMES) < 5 * 20.5


def test_burst_loss_comes_in_runs() -> None:
    burst = FaultBurst(kind="burst", p_enter=0.05, p_exit=0.25)
    got, plan, _ = run_virtual(_exchange([burst]))
    received = {k for k, _, _ in got}
    runs: list[int] = []
    run = 0
    for k in range(N_FRAMES):
        if k in received:
            if run:
                runs.append(run)
            run = 0
        else:
            run += 1
    share = 1 - len(received) / N_FRAMES
    mean_run = sum(runs) / len(runs)
    # Stationary bad share p_enter/(p_enter+p_exit) = 1/6; mean burst 1/p_exit = 4 frames.
    assert 0.08 < share < 0.26
    assert mean_run > 2.5  # independent loss at that rate would give runs of ≈ 1.2
    assert plan.counts["burst_dropped"] == N_FRAMES - len(received)


def test_latency_and_jitter_delay_every_frame_within_bounds() -> None:
    got, plan, _ = run_virtual(
        _exchange([FaultLatency(kind="latency", mean_s=2.0, jitter_s=0.5)], n=300)
    )
    delays = [r - s for _, s, r in got]
    assert len(got) == 300 and plan.counts["delayed"] == 300
    assert min(delays) >= 1.5 - 1e-9 and max(delays) <= 2.5 + 1e-9
    assert max(delays) - min(delays) > 0.5  # jitter really varies
    order = [k for k, _, _ in got]
    assert order != sorted(order)  # jitter larger than the send period reorders


def test_duplicates_arrive_twice() -> None:
    got, plan, _ = run_virtual(_exchange([FaultDuplicate(kind="duplicate", p=1.0)], n=200))
    assert len(got) == 400 and plan.counts["duplicated"] == 200
    assert sorted(k for k, _, _ in got) == sorted(list(range(200)) * 2)


def test_reordered_frames_are_overtaken_but_arrive() -> None:
    got, plan, _ = run_virtual(_exchange([FaultReorder(kind="reorder", p=0.3, delay_s=0.5)], n=500))
    order = [k for k, _, _ in got]
    assert sorted(order) == list(range(500))
    late = sum(1 for a, b in itertools.pairwise(order) if b < a)
    assert late > 50 and plan.counts["reordered"] > 100


def test_silent_transmitter_sends_nothing_after_its_time() -> None:
    async def scenario() -> tuple[int, int, FaultPlan]:
        medium = MemoryMedium()
        plan = FaultPlan([FaultSilent(kind="silent", uav=1, at_s=1.05)], 0)
        plan.mission_start_s = asyncio.get_running_loop().time()
        tx = plan.radio(1, MemoryRadio(medium, 1))
        rx = MemoryRadio(medium, 2)
        await tx.open()
        await rx.open()
        for k in range(20):
            await tx.send(bytes([k]))
            await asyncio.sleep(0.1)
        assert tx.healthy  # a silent transmitter does not know it is silent
        return rx.stats.frames_received, tx.stats.dropped_by_reason["fault_silent"], plan

    heard, silenced, plan = run_virtual(scenario())
    assert heard == 11 and silenced == 9  # sent at 0.0 … 1.0 s, then silent
    assert plan.activated_s == [pytest.approx(1.05)]


def test_a_fault_window_needs_the_mission_start() -> None:
    plan = FaultPlan([FaultSilent(kind="silent", uav=1, at_s=1.0, duration_s=2.0)], 0)
    assert plan.window(0) is None and not plan.active(0, 100.0)
    plan.mission_start_s = 10.0
    assert plan.window(0) == (11.0, 13.0)
    assert [plan.active(0, t) for t in (10.9, 11.0, 12.9, 13.0)] == [False, True, True, False]


def test_clock_skew_offsets_the_wall_clock_only_for_its_uav() -> None:
    plan = FaultPlan([FaultClockSkew(kind="clock_skew", uav=2, offset_s=0.5)], 0)

    async def read() -> tuple[float, float]:
        def wall() -> float:
            return 1000.0

        return plan.wall(1, wall)(), plan.wall(2, wall)()

    assert run_virtual(read()) == (1000.0, 1000.5)


def test_charge_time_blocks_the_loop_in_virtual_time() -> None:
    async def scenario() -> tuple[float, list[float]]:
        loop = asyncio.get_running_loop()
        fired: list[float] = []
        loop.call_later(0.1, lambda: fired.append(loop.time()))
        t0 = loop.time()
        charge_time(0.3)  # nothing runs meanwhile: the 0.1 s timer fires late
        elapsed = loop.time() - t0
        await asyncio.sleep(0)
        return elapsed, fired

    elapsed, fired = run_virtual(scenario())
    assert elapsed == pytest.approx(0.3)
    assert fired == [pytest.approx(0.3)]
    with pytest.raises(ValueError, match="seconds"):
        run_virtual(_charge_negative())


async def _charge_negative() -> None:
    charge_time(-1.0)


# ----------------------------------------------------------------- vehicle faults


async def _fly_vehicle(faults: list[FaultSpec], seconds: float = 3.0) -> dict[str, object]:
    """One simulated vehicle behind ``faults`` (mission start at t = 0): collect what
    its telemetry says and where its setpoints end up."""
    world = SimWorld(
        [VehicleSpec(id=1)],
        (ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_amsl_m),
        0,
        gps="ideal",
        keep_history=False,
    )
    plan = FaultPlan(faults, 0, world=world, origin=ORIGIN)
    plan.mission_start_s = 0.0
    vehicle = plan.vehicle(1, world.vehicle(0))
    physics = asyncio.create_task(world.run())
    out: dict[str, object] = {"telemetry": [], "error": None}
    try:
        await vehicle.connect()
        await vehicle.wait_ready(5.0)
        loop = asyncio.get_running_loop()

        async def listen() -> None:
            async for t in vehicle.telemetry():
                out["telemetry"].append(t)  # type: ignore[attr-defined]

        task = asyncio.create_task(listen())
        try:
            while loop.time() < seconds:
                await asyncio.sleep(0.1)
                await vehicle.set_position_setpoint((10.0, 0.0, -5.0), 2.0)
                out["setpoint"] = tuple(world.vehicles.cmd_setpoint[0])
        except InjectedFault as exc:
            out["error"] = exc
        await asyncio.sleep(0.2)
        out["listen_error"] = task.exception() if task.done() else None
        task.cancel()
    finally:
        await vehicle.close()
        physics.cancel()
    out["plan"] = plan
    return out


def test_gps_glitch_shifts_telemetry_and_setpoints_consistently() -> None:
    glitch = FaultGpsGlitch(
        kind="gps_glitch", uav=1, at_s=1.0, jump_m=5.0, duration_s=1.0, bearing_deg=90.0
    )
    out = run_virtual(_fly_vehicle([glitch], seconds=1.6))
    telem = out["telemetry"]
    assert isinstance(telem, list)
    during = [t for t in telem if 1.0 <= t.time_s < 2.0]
    before = [t for t in telem if t.time_s < 1.0]
    assert during and before
    for t in during:
        # 5 m east, in NED and in latitude/longitude alike.
        assert t.position_ned[1] == pytest.approx(5.0, abs=1e-6)
        n, e, _ = ORIGIN.to_ned(t.latitude_deg, t.longitude_deg, t.altitude_amsl_m)
        assert (n, e) == pytest.approx(t.position_ned[:2], abs=1e-3)
    assert all(abs(t.position_ned[1]) < 1e-6 for t in before)
    # The autopilot's frame is shifted too: the agent's setpoint comes back 5 m west.
    assert out["setpoint"] == pytest.approx((10.0, -5.0, -5.0))


def test_stale_telemetry_stops_snapshots_but_not_the_vehicle() -> None:
    stale = FaultStaleTelemetry(kind="stale_telemetry", uav=1, at_s=1.0)
    out = run_virtual(_fly_vehicle([stale], seconds=3.0))
    telem = out["telemetry"]
    assert isinstance(telem, list) and telem
    assert max(t.time_s for t in telem) < 1.0
    plan = out["plan"]
    assert isinstance(plan, FaultPlan) and plan.counts["stale_dropped"] >= 15
    assert out["setpoint"] == pytest.approx((10.0, 0.0, -5.0))  # commands still go through


@pytest.mark.parametrize("task", ["setpoints", "telemetry"])
def test_task_raise_makes_the_named_call_raise(task: str) -> None:
    fault = FaultTaskRaise(kind="task_raise", uav=1, at_s=1.0, task=task)  # type: ignore[arg-type]
    out = run_virtual(_fly_vehicle([fault], seconds=2.0))
    if task == "setpoints":
        assert isinstance(out["error"], InjectedFault)
    else:
        assert out["error"] is None
        assert isinstance(out["listen_error"], InjectedFault)
