"""Run one scenario in the built-in simulator: every UAV a full ``Agent`` (the same
code that flies a real UAV) on a simulated vehicle and radio, all on one event
loop in virtual time, plus a base station that sends START once all UAVs hover at
their starts. Writes SPEC §10's ``metrics.json``, ``trajectory.csv`` and figures."""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from swarm_agent.config.scenario import Scenario, load_scenario
from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.mission import MissionState
from swarm_agent.runtime.agent import Agent, AgentResult
from swarm_agent.runtime.base_station import BASE_STATION_ID, BaseStation
from swarm_agent.runtime.config import AgentConfig, LogSettings, SafetyLimits
from swarm_agent.sim.faults import FaultPlan
from swarm_agent.sim.metrics import UavOutcome, UavSpec, compute_metrics
from swarm_agent.sim.models import GpsParams, VehicleLimits
from swarm_agent.sim.outputs import write_run_outputs
from swarm_agent.sim.trajectory import Trajectory, TrajectoryRecorder
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.sim.world import SimWorld, VehicleSpec, WorldSample

#: Simulated wall clock = SIM_EPOCH_S + loop time (the wire needs Unix time after 2015).
SIM_EPOCH_S = 1_800_000_000.0
#: How long the landed/finished agents get to land after the duration limit.
SHUTDOWN_GRACE_S = 60.0


@dataclass
class SimRun:
    """Everything one simulated run produced."""

    scenario: Scenario
    seed: int
    trajectory: Trajectory
    results: list[AgentResult]
    metrics: dict[str, Any]
    timed_out: bool


def _keyring(seed: int) -> msg.Keyring:
    return msg.Keyring({1: hashlib.sha256(f"swarm-agent sim {seed}".encode()).digest()})


def _origin(scenario: Scenario) -> Origin:
    o = scenario.world.origin
    return Origin(float(o.lat_deg), float(o.lon_deg), float(o.alt_amsl_m))


async def simulate(
    scenario: Scenario, seed: int, *, log_dir: Path | None = None, sample_hz: float = 10.0
) -> SimRun:
    """Fly ``scenario`` once; must run on an event loop (virtual or real time)."""
    loop = asyncio.get_running_loop()
    origin = _origin(scenario)
    uavs = scenario.uavs
    params = {u.id: scenario.params_for(u) for u in uavs}
    specs = [
        VehicleSpec(
            id=u.id,
            start_ne=(float(u.start[0]), float(u.start[1])),
            gps_hacc_m=params[u.id].gps_hacc_m,
            limits=VehicleLimits(
                max_accel_mps2=params[u.id].max_accel_mps2, jerk_mps3=params[u.id].jerk_mps3
            ),
        )
        for u in uavs
    ]
    # The base station is one more radio in the world, at the origin, that never flies.
    base_index = len(specs)
    specs.append(VehicleSpec(id=BASE_STATION_ID, start_ne=(0.0, 0.0)))
    w = scenario.world
    radio_timing: dict[str, Any] = {}
    if w.latency_s:
        radio_timing["radio_latency_s"] = float(w.latency_s)
    if w.jitter_s:
        radio_timing["radio_jitter_s"] = float(w.jitter_s)
    world = SimWorld(
        specs,
        (origin.lat_deg, origin.lon_deg, origin.alt_amsl_m),
        seed,
        gps=w.gps,
        packet_loss=w.packet_loss,
        sample_hz=sample_hz,
        keep_history=False,
        wind_ne_mps=(float(w.wind_mps[0]), float(w.wind_mps[1])),
        gust_std_mps=float(w.gust_mps),
        gps_params=GpsParams(common_share=float(w.gps_common_share)),
        **radio_timing,
    )
    keyring = _keyring(seed)
    # Injected faults (scenario [[fault]] tables): wrappers of radio, vehicle and clock.
    faults = FaultPlan(scenario.fault, seed, world=world, origin=origin)

    def wall() -> float:
        return SIM_EPOCH_S + loop.time()

    agents: list[Agent] = []
    for k, u in enumerate(uavs):
        p = params[u.id]
        cfg = AgentConfig(
            uav_id=u.id,
            origin=origin,
            goals_ne=tuple((float(g[0]), float(g[1])) for g in u.goals),
            params=p,
            flock=u.flock,
            safety=SafetyLimits(geofence_radius_m=10_000.0, max_altitude_m=p.altitude_m + 50.0),
            logging=LogSettings(dir=log_dir, console=False),
            setpoint_hz=(
                float(w.setpoint_hz)
                if w.setpoint_hz is not None
                else max(10.0, 1.0 / p.planner_period_s)
            ),
        )
        vehicle = faults.vehicle(u.id, world.vehicle(k))
        radio = faults.radio(u.id, world.radio(k))
        agents.append(Agent(cfg, vehicle, radio, keyring, wall=faults.wall(u.id, wall)))

    uav_ids = [u.id for u in uavs]
    recorder = TrajectoryRecorder(uav_ids, extra_columns=("speed_mps",), period_s=1.0 / sample_hz)
    n = len(uav_ids)

    def on_sample(s: WorldSample) -> None:
        pos, vel = s.position_ned[:n], s.velocity_ned[:n]
        recorder.record(
            s.time_s,
            north_m=pos[:, 0],
            east_m=pos[:, 1],
            down_m=pos[:, 2],
            vn_mps=vel[:, 0],
            ve_mps=vel[:, 1],
            state=[a.mission.state.name for a in agents],
            speed_mps=(vel[:, 0] ** 2 + vel[:, 1] ** 2) ** 0.5,
        )

    world.add_listener(on_sample)
    base = BaseStation(world.radio(base_index), keyring, wall=wall)
    timed_out = False

    async def starter() -> None:
        """START once every UAV hovers at its start; repeat for UAVs that missed it."""
        await base.radio.open()
        waiting = (MissionState.IDLE, MissionState.PREPARING)
        while True:
            states = [a.mission.state for a in agents]
            if not any(s in waiting for s in states):
                if not any(s is MissionState.AT_START for s in states):
                    return
                await base.radio.send(base.service_frame(msg.Command.START))
            await asyncio.sleep(0.5)

    async with asyncio.TaskGroup() as tg:
        world_task = tg.create_task(world.run(), name="world")
        tasks = [tg.create_task(a.run(), name=f"agent{a.cfg.uav_id}") for a in agents]
        start_task = tg.create_task(starter(), name="base-start")
        fault_task = tg.create_task(faults.run(agents), name="faults")
        _, pending = await asyncio.wait(tasks, timeout=scenario.duration_limit_s)
        if pending:
            timed_out = True
            for a in agents:
                if a.mission.state is not MissionState.DONE:
                    # Lands a flying UAV; ends the beacon of one in ALARM.
                    a.request_shutdown("scenario duration limit reached")
            _, still = await asyncio.wait(pending, timeout=SHUTDOWN_GRACE_S)
            for t in still:
                t.cancel()
        await faults.settle(SHUTDOWN_GRACE_S)
        start_task.cancel()
        fault_task.cancel()
        world_task.cancel()
    with contextlib.suppress(Exception):
        await base.radio.close()

    results = [
        t.result() if not t.cancelled() else a.result_so_far()
        for t, a in zip(tasks, agents, strict=True)
    ]
    traj = recorder.trajectory()
    outcomes = [
        UavOutcome(
            id=r.uav_id,
            reached_goal=r.reached_goal,
            mission_time_s=r.mission_time_s if r.reached_goal else None,
        )
        for r in results
    ]
    uav_specs = [UavSpec.from_params(u.id, u.flock, params[u.id]) for u in uavs]
    metrics = compute_metrics(traj, uav_specs, outcomes, scenario=scenario.name, seed=seed)
    metrics["timed_out"] = timed_out
    metrics["alarms"] = {str(r.uav_id): r.alarm_reason for r in results if r.alarm_reason}
    metrics["radio"] = {
        "frames": world.medium_stats.frames,
        "delivered": world.medium_stats.delivered,
        "lost": world.medium_stats.lost,
        "rejected": _sum_counts(r.radio_stats.get("rejected", {}) for r in results),
    }
    if scenario.fault:
        metrics["faults"] = faults.report(traj, uav_specs, outcomes)
    metrics["simulated_s"] = round(float(traj.t_s[-1]) if len(traj.t_s) else 0.0, 3)
    return SimRun(scenario, seed, traj, results, metrics, timed_out)


def _sum_counts(dicts: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for d in dicts:
        for k, v in d.items():
            if v:
                out[k] = out.get(k, 0) + int(v)
    return out


def write_outputs(run: SimRun, out_dir: Path, *, figures: bool) -> None:
    """metrics.json, trajectory.csv and (optionally) the figures into ``out_dir``."""
    write_run_outputs(out_dir, run.trajectory, run.metrics, run.scenario, figures=figures)


def run_scenario(
    scenario: Scenario,
    seed: int,
    out_dir: Path | None = None,
    figures: bool = False,
    *,
    realtime: bool = False,
    logs: bool = False,
) -> dict[str, Any]:
    """Simulate ``scenario`` with ``seed``; write the outputs if ``out_dir``; return metrics."""
    log_dir = out_dir / "logs" if (out_dir is not None and logs) else None
    run = run_virtual(simulate(scenario, seed, log_dir=log_dir), realtime=realtime)
    if out_dir is not None:
        write_outputs(run, out_dir, figures=figures)
    return run.metrics


def run_scenario_file(
    path: str | Path, seed: int, out_dir: Path | None = None, figures: bool = False
) -> dict[str, Any]:
    """The sweep's entry point: load, simulate, (write), return the metrics dict."""
    return run_scenario(load_scenario(path), seed, out_dir, figures)
