"""Fault modes by vehicle URL (``?fault=KIND:K=V;...``): every driver checks them, the
factory puts the driver's vehicle behind the fault wrapper, and a real agent flying a
faulty ``sim://`` vehicle (virtual time) sees what the fault says."""

from __future__ import annotations

import asyncio
from types import SimpleNamespace

import pytest

from swarm_agent.core.geo import Origin
from swarm_agent.core.messages import Keyring
from swarm_agent.core.mission import Mission, MissionEvent, MissionState
from swarm_agent.core.params import BehaviourParams
from swarm_agent.experiments.faults import FaultyVehicle
from swarm_agent.radios.mem import MemoryMedium, MemoryRadio
from swarm_agent.runtime.agent import Agent
from swarm_agent.runtime.config import AgentConfig
from swarm_agent.sim.vehicle import SimVehicle
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.vehicles.base import Telemetry, VehicleError
from swarm_agent.vehicles.drivers import check_vehicle_url, fault_options
from swarm_agent.vehicles.factory import open_vehicle
from swarm_agent.vehicles.mavsdk_vehicle import MavsdkVehicle

ORIGIN = Origin(50.685, 10.938, 510.0)
PARAMS = BehaviourParams(max_speed_mps=2.0, altitude_m=3.0)


@pytest.mark.parametrize(
    ("url", "text", "seed"),
    [
        ("sim://?start=1,2", "", 0),
        ("sim://?start=1,2&fault=stale_telemetry:at_s=3", "stale_telemetry:at_s=3", 0),
        (
            "udp://:14540?fault=gps_glitch:at_s=2,jump_m=5;task_raise:at_s=9&fault_seed=4",
            "gps_glitch:at_s=2,jump_m=5;task_raise:at_s=9",
            4,
        ),
        ("serial:///dev/ttyACM0?baud=57600&fault=task_raise:at_s=1", "task_raise:at_s=1", 0),
    ],
)
def test_fault_options_pass_the_drivers_check(url: str, text: str, seed: int) -> None:
    assert check_vehicle_url(url) == url
    assert fault_options(url) == (text, seed)


@pytest.mark.parametrize(
    ("url", "error", "message"),
    [
        (
            "sim://?fault=loss:p=0.3",
            ValueError,
            "fault[0].kind: 'loss' is not a vehicle fault (on a vehicle URL: gps_glitch, "
            "stale_telemetry, task_raise)",
        ),
        ("udp://:14540?fault=starve:block_s=1,every_s=2", ValueError, "'starve' is not a vehicle"),
        ("sim://?fault=glitch:at_s=1", ValueError, "fault[0].kind: unknown fault kind 'glitch'"),
        ("sim://?fault=gps_glitch:at_s=1", ValueError, "fault[0].jump_m: is required"),
        ("tcp://127.0.0.1:5760?fault=stale_telemetry", ValueError, "fault[0].at_s: is required"),
        ("sim://?fault=gps_glitch:at_s=1,jump_m=-2", ValueError, "fault[0].jump_m: must be > 0"),
        ("sim://?fault=stale_telemetry:at_s=1,uav=2", ValueError, "fault[0].uav: not a key"),
        ("sim://?fault=task_raise:at_s=1,task=radio", ValueError, "fault[0].task"),
        ("sim://?fault=stale_telemetry:at_s=1;loss:p=1", ValueError, "fault[1].kind: 'loss'"),
        ("sim://?fault=stale_telemetry:at_s", ValueError, "fault[0]: expected KEY=VALUE"),
        ("sim://?fault=", ValueError, "fault= is empty"),
        ("udp://:14540?fault_seed=2", ValueError, "fault_seed= without fault="),
        ("sim://?fault=task_raise:at_s=1&fault_seed=x", ValueError, "fault_seed='x'"),
        ("sim://?fault=task_raise:at_s=1&fault=task_raise:at_s=2", ValueError, "given twice"),
        # A misspelt option on a MAVSDK URL is not silently dropped.
        ("udp://:14540?faults=stale_telemetry:at_s=1", VehicleError, "unknown option 'faults'"),
        ("sim://?faults=stale_telemetry:at_s=1", ValueError, "unknown option 'faults'"),
    ],
)
def test_bad_fault_options_name_the_url_and_the_field(
    url: str, error: type[Exception], message: str
) -> None:
    for attempt in (check_vehicle_url, lambda u: open_vehicle(u, ORIGIN, PARAMS)):
        with pytest.raises(error) as info:
            attempt(url)
        assert message in str(info.value) and f"vehicle url {url!r}" in str(info.value)


def test_the_factory_wraps_the_drivers_vehicle_for_its_uav() -> None:
    assert isinstance(open_vehicle("sim://?start=1,2", ORIGIN, PARAMS), SimVehicle)
    sim = open_vehicle("sim://?fault=stale_telemetry:at_s=2", ORIGIN, PARAMS, uav_id=6)
    assert isinstance(sim, FaultyVehicle) and isinstance(sim.inner, SimVehicle)
    assert sim.uav_id == 6 and [f.uav for f in sim.plan.faults] == [6]  # type: ignore[union-attr]
    mav = open_vehicle(
        "udpin://0.0.0.0:14540?fault=gps_glitch:at_s=1,jump_m=3&fault_seed=2", ORIGIN, PARAMS
    )
    assert isinstance(mav, FaultyVehicle) and isinstance(mav.inner, MavsdkVehicle)
    assert mav.plan.seed == 2
    assert mav.inner._mavsdk_url == "udpin://0.0.0.0:14540"  # MAVSDK never sees the faults


def _fly(vehicle: FaultyVehicle, until_s: float) -> list[Telemetry]:
    """The telemetry the agent would get from ``vehicle``, parked on the ground, with a
    mission that starts at loop time 1."""

    async def scenario() -> list[Telemetry]:
        loop = asyncio.get_running_loop()
        mission = Mission(goals=((10.0, 0.0),))
        vehicle.plan.attach([SimpleNamespace(mission=mission)])  # type: ignore[list-item]
        got: list[Telemetry] = []
        await vehicle.connect()
        try:
            async for t in vehicle.telemetry():
                if loop.time() >= 1.0 and mission.state is MissionState.IDLE:
                    for ev in (MissionEvent.PREPARE, MissionEvent.READY, MissionEvent.START):
                        mission.handle(ev, 1.0)
                got.append(t)
                if loop.time() >= until_s:
                    return got
        finally:
            await vehicle.close()
        raise AssertionError("telemetry ended")

    return run_virtual(scenario())


def test_a_gps_glitch_by_url_shifts_the_reported_position_in_its_window() -> None:
    url = (
        "sim://?start=3,4&gps=ideal&fault=gps_glitch:at_s=0.5,jump_m=5,bearing_deg=90,duration_s=1"
    )
    vehicle = open_vehicle(url, ORIGIN, PARAMS)
    assert isinstance(vehicle, FaultyVehicle)
    telem = _fly(vehicle, until_s=3.0)
    before = [t for t in telem if t.time_s < 1.5]
    during = [t for t in telem if 1.5 <= t.time_s < 2.5]
    after = [t for t in telem if t.time_s >= 2.5]
    assert len(before) >= 3 and len(during) >= 3 and len(after) >= 2
    for t in before + after:
        assert t.position_ned[:2] == pytest.approx((3.0, 4.0), abs=1e-6)
    for t in during:  # 5 m east, in NED and in latitude/longitude alike
        assert t.position_ned[:2] == pytest.approx((3.0, 9.0), abs=1e-6)
        n, e, _ = ORIGIN.to_ned(t.latitude_deg, t.longitude_deg, t.altitude_amsl_m)
        assert (n, e) == pytest.approx((3.0, 9.0), abs=1e-3)
    assert vehicle.plan.activated_s == [1.5]


def test_stale_telemetry_by_url_stops_the_snapshots_at_at_s() -> None:
    url = "sim://?gps=ideal&fault=stale_telemetry:at_s=0.5,duration_s=1"
    vehicle = open_vehicle(url, ORIGIN, PARAMS)
    assert isinstance(vehicle, FaultyVehicle)
    times = [t.time_s for t in _fly(vehicle, until_s=3.0)]
    assert times and max(t for t in times if t < 2.5) < 1.5  # a gap from at_s ...
    assert min(t for t in times if t >= 1.5) == pytest.approx(2.5, abs=0.11)  # ... of 1 s
    assert vehicle.plan.counts["stale_dropped"] >= 8


def test_a_real_agent_on_a_stale_vehicle_url_alarms_and_lands() -> None:
    """The agent flies its mission on the faulty vehicle as on any other; 1 s into the
    mission its telemetry stops, ``telemetry_stale_s`` later it raises the ALARM and
    lands; once the fault's window ends it sees its UAV on the ground and stops."""
    cfg = AgentConfig(
        uav_id=5, origin=ORIGIN, goals_ne=((60.0, 0.0),), params=PARAMS, auto_start=True
    )
    url = "sim://?gps=ideal&fault=stale_telemetry:at_s=1,duration_s=8"
    vehicle = open_vehicle(url, ORIGIN, PARAMS, uav_id=5)
    assert isinstance(vehicle, FaultyVehicle)
    agent = Agent(cfg, vehicle, MemoryRadio(MemoryMedium(), 5), Keyring({1: bytes(32)}))
    vehicle.plan.attach([agent])  # as ``swarm-agent run`` does
    inner = vehicle.inner
    assert isinstance(inner, SimVehicle)

    async def scenario() -> tuple[bool, float]:
        await agent.run()
        return inner.snapshot().in_air, asyncio.get_running_loop().time()

    in_air, end_s = run_virtual(scenario())
    history = {t.new: t for t in agent.mission.history}
    flying_s = history[MissionState.FLYING].time_s
    alarm = history[MissionState.ALARM]
    assert alarm.reason.startswith("telemetry stale")
    assert alarm.time_s - flying_s == pytest.approx(1.0 + cfg.safety.telemetry_stale_s, abs=0.25)
    assert agent.mission.state is MissionState.ALARM and not in_air  # landed
    assert end_s >= flying_s + 9.0  # the beacon lasted until telemetry came back
    assert vehicle.plan.counts["stale_dropped"] > 0
