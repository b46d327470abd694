"""Run one scenario in the built-in simulator: every UAV a full ``Agent`` (the same
code that flies a real UAV) on a simulated vehicle and radio, all on one event
loop in virtual time, plus a base station that sends START once all UAVs hover at
their starts. Writes SPEC §10's ``metrics.json``, ``trajectory.csv`` and figures."""

from __future__ import annotations

import asyncio
import contextlib
import hashlib
import itertools
import math
from collections.abc import Callable, Coroutine, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from swarm_agent.analysis.metrics import (
    UavOutcome,
    UavSpec,
    compute_metrics,
    dynamic_flock_report,
    landing_report,
)
from swarm_agent.analysis.outputs import write_run_outputs
from swarm_agent.analysis.trajectory import Trajectory, TrajectoryRecorder
from swarm_agent.config.plan import RunPlan, plan_run
from swarm_agent.config.scenario import Scenario, load_scenario
from swarm_agent.core import messages as msg
from swarm_agent.core.geo import Origin
from swarm_agent.core.landing import area_radius_m
from swarm_agent.core.mission import MissionState
from swarm_agent.experiments.faults import FaultPlan
from swarm_agent.radios.base import Radio
from swarm_agent.runtime.agent import Agent, AgentResult
from swarm_agent.runtime.base_station import BASE_STATION_ID, BaseStation
from swarm_agent.runtime.config import AgentConfig, LogSettings, SafetyLimits
from swarm_agent.sim.models import GpsParams, VehicleLimits
from swarm_agent.sim.vloop import run_virtual
from swarm_agent.sim.world import SimWorld, VehicleSpec, WorldSample

#: Simulated wall clock = SIM_EPOCH_S + loop time (the wire needs Unix time after 2015).
SIM_EPOCH_S = 1_800_000_000.0
#: A coroutine run beside the flight on the base station's radio: (radio, keyring,
#: wall clock, origin) — ``sim --web``'s live page listens there.
Observer = Callable[[Radio, msg.Keyring, Callable[[], float], Origin], Coroutine[Any, Any, None]]
#: How long the landed/finished agents get to land after the duration limit.
SHUTDOWN_GRACE_S = 60.0
#: Spawn key of the agents' boot-time stream (apart from ``SimWorld``'s streams).
BOOT_STREAM = 11
#: With the shared channel, UAVs are switched on within this many comm periods.
BOOT_SPREAD_PERIODS = 1.0
BOOT_GRID_S = 0.1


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


async def simulate(
    scenario: Scenario,
    seed: int,
    *,
    log_dir: Path | None = None,
    sample_hz: float = 10.0,
    observer: Observer | None = None,
    base_commands: Sequence[tuple[float, msg.Command]] = (),
) -> SimRun:
    """Fly ``scenario`` once; must run on an event loop (virtual or real time).

    ``base_commands``: (seconds after the mission start, command) pairs the simulated
    base station broadcasts (to all, once each, as ``swarm-agent base`` does three
    times), e.g. ``[(20.0, Command.LAND)]``."""
    loop = asyncio.get_running_loop()
    plan = plan_run(scenario)
    origin = plan.origin
    uavs = plan.uavs
    world, base_index = _world(scenario, plan, seed, sample_hz)
    keyring = _keyring(seed)
    # Injected faults (scenario [[fault]] tables): wrappers of radio, vehicle and clock.
    faults = FaultPlan(scenario.fault, seed, world=world, origin=origin)

    def wall() -> float:
        return SIM_EPOCH_S + loop.time()

    agents = _agents(scenario, plan, world, faults, keyring, wall, log_dir)
    uav_ids = [u.id for u in uavs]
    recorder = TrajectoryRecorder(uav_ids, extra_columns=("speed_mps",), period_s=1.0 / sample_hz)
    n = len(uav_ids)

    def on_sample(s: WorldSample) -> None:
        pos, vel = s.position_ned[:n], s.velocity_ned[:n]
        recorder.record(
            world.model_time(s.time_s),  # from 0 in real time too (--realtime)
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

    # With the shared channel, UAVs are switched on up to one comm period apart (real
    # ones never boot in the same millisecond): their broadcast timers, which keep the
    # phase of the first GPS fix, would otherwise all fall within the first 0.3 s of
    # every period. Its own random stream, so nothing else changes.
    boot = np.zeros(len(agents))
    if world.channel is not None:
        boot_rng = np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(BOOT_STREAM,)))
        boot = BOOT_SPREAD_PERIODS * boot_rng.uniform(
            0.0, [a.cfg.params.comm_period_s for a in agents]
        )
        # On the planner's 0.1 s grid: the agents' timers then still fall on common
        # instants, which the virtual loop serves in one pass (the broadcasts spread
        # anyway, by the GPS receivers' first fixes and the host jitter).
        boot = np.round(boot / BOOT_GRID_S) * BOOT_GRID_S
        # The whole UAV is switched on then, its GPS receiver with it.
        world.gps.next_fix[: len(agents)] += boot

    async def booted(agent: Agent, delay: float) -> AgentResult:
        if delay > 0:
            await asyncio.sleep(delay)
        return await agent.run()

    async def commander() -> None:
        """The scripted commands, timed from the first UAV's START."""
        while not any(a.mission.state is MissionState.FLYING for a in agents):  # noqa: ASYNC110
            await asyncio.sleep(0.1)
        t0 = loop.time()
        for at_s, command in sorted(base_commands, key=lambda c: c[0]):
            await asyncio.sleep(max(0.0, t0 + at_s - loop.time()))
            await base.radio.send(base.service_frame(command))

    async with asyncio.TaskGroup() as tg:
        world_task = tg.create_task(world.run(), name="world")
        command_task = tg.create_task(commander(), name="base-commands") if base_commands else None
        tasks = [
            tg.create_task(booted(a, float(d)), name=f"agent{a.cfg.uav_id}")
            for a, d in zip(agents, boot, strict=True)
        ]
        start_task = tg.create_task(starter(), name="base-start")
        fault_task = tg.create_task(faults.run(agents), name="faults")
        watch_task = (
            tg.create_task(observer(base.radio, keyring, wall, origin), name="observer")
            if observer is not None
            else None
        )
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
        if command_task is not None:
            command_task.cancel()
        fault_task.cancel()
        world_task.cancel()
        if watch_task is not None:
            watch_task.cancel()
    with contextlib.suppress(Exception):
        await base.radio.close()

    results = [
        t.result() if not t.cancelled() else a.result_so_far()
        for t, a in zip(tasks, agents, strict=True)
    ]
    traj = recorder.trajectory()
    metrics = _metrics(scenario, seed, plan, world, faults, traj, results, timed_out)
    return SimRun(scenario, seed, traj, results, metrics, timed_out)


def _world(scenario: Scenario, plan: RunPlan, seed: int, sample_hz: float) -> tuple[SimWorld, int]:
    """The simulated world of ``plan``'s UAVs plus the base station's radio (its index)."""
    origin = plan.origin
    uavs = plan.uavs
    params = {u.id: u.params for u in plan.uavs}
    specs = [
        VehicleSpec(
            id=u.id,
            start_ne=u.start_ne,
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
        radio_channel=w.radio_channel,
        gps_params=GpsParams(common_share=float(w.gps_common_share)),
        **radio_timing,
    )
    return world, base_index


def _agents(
    scenario: Scenario,
    plan: RunPlan,
    world: SimWorld,
    faults: FaultPlan,
    keyring: msg.Keyring,
    wall: Callable[[], float],
    log_dir: Path | None,
) -> list[Agent]:
    """One agent per UAV of ``plan`` on its simulated vehicle and radio (faults wrapped)."""
    origin = plan.origin
    w = scenario.world
    agents: list[Agent] = []
    for k, u in enumerate(plan.uavs):
        p = u.params
        cfg = AgentConfig(
            uav_id=u.id,
            origin=origin,
            goals_ne=u.goals_ne,
            params=p,
            flock=u.flock,
            safety=SafetyLimits(
                geofence_radius_m=u.geofence_radius_m,
                min_altitude_m=u.min_altitude_m,
                max_altitude_m=u.max_altitude_m,
            ),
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
    return agents


def _metrics(
    scenario: Scenario,
    seed: int,
    plan: RunPlan,
    world: SimWorld,
    faults: FaultPlan,
    traj: Trajectory,
    results: Sequence[AgentResult],
    timed_out: bool,
) -> dict[str, Any]:
    """The run's ``metrics.json`` document: distances, outcomes and the extras the
    scenario asks for (landing, dynamic flocks, faults), the radio's counts."""
    uavs = plan.uavs
    params = {u.id: u.params for u in plan.uavs}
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
    for u, row in zip(uavs, metrics["uavs"], strict=True):
        row["ideal_time_s"] = round(ideal_time_s(u.start_ne, u.goals_ne, u.params), 4)
    metrics["timed_out"] = timed_out
    if scenario.defaults.landing is not None or any(u.landing is not None for u in scenario.uavs):
        # Only where the scenario names a landing (issue #19): other runs stay as they were.
        metrics.update(
            landing_report(
                traj,
                {u.id: u.goals_ne[-1] for u in uavs},
                max(area_radius_m(u.params) for u in uavs),
                max(u.params.safety_distance_m for u in uavs),
            )
        )
    if any(r.flock_time_s is not None for r in results):
        # Dynamic flocks (issue #19): pairs flying together are held to the flock distance.
        mt = world.model_time
        mates = {r.uav_id: [(o, mt(a), mt(b)) for o, a, b in r.mate_intervals] for r in results}
        metrics.update(
            dynamic_flock_report(
                traj, uav_specs, mates, {r.uav_id: r.flock_time_s or 0.0 for r in results}
            )
        )
        metrics["dynamic_flocks"]["spans"] = {
            str(r.uav_id): [
                [f, round(mt(a), 3), None if b is None else round(mt(b), 3)]
                for f, a, b in r.flock_spans
            ]
            for r in results
        }
    metrics["alarms"] = {str(r.uav_id): r.alarm_reason for r in results if r.alarm_reason}
    metrics["goal_blocked"] = {
        str(r.uav_id): round(r.goal_blocked_s, 3) for r in results if r.goal_blocked_s is not None
    }
    metrics["radio"] = {
        "frames": world.medium_stats.frames,
        "delivered": world.medium_stats.delivered,
        "lost": world.medium_stats.lost,
        "rejected": _sum_counts(r.radio_stats.get("rejected", {}) for r in results),
        "channel": "shared" if world.channel is not None else "off",
        "relayed": sum(int(r.radio_stats.get("relayed", 0)) for r in results),
    }
    if world.channel is not None:
        metrics["radio"].update(world.channel.stats.report(world.vehicles.time_s))
    if scenario.fault:
        metrics["faults"] = faults.report(traj, uav_specs, outcomes)
    metrics["simulated_s"] = round(float(traj.t_s[-1]) if len(traj.t_s) else 0.0, 3)
    return metrics


def ideal_time_s(start: Any, goals: Any, params: Any) -> float:
    """The dissertation's ideal mission time ``d/v + v/a``: ``d`` the straight legs from
    the start through the goals, ``v`` the UAV's max speed, ``a`` its max acceleration."""
    points = [(float(start[0]), float(start[1]))] + [(float(g[0]), float(g[1])) for g in goals]
    d = sum(math.dist(a, b) for a, b in itertools.pairwise(points))
    v, a = float(params.max_speed_mps), float(params.max_accel_mps2)
    return d / v + v / a


def _sum_counts(dicts: Any) -> dict[str, int]:
    out: dict[str, int] = {}
    for d in dicts:
        for k, v in d.items():
            if v:
                out[k] = out.get(k, 0) + int(v)
    return out


def write_outputs(run: SimRun, out_dir: Path, *, figures: bool, replay: bool = False) -> None:
    """metrics.json, trajectory.csv and (optionally) the figures and replay into ``out_dir``."""
    write_run_outputs(
        out_dir, run.trajectory, run.metrics, run.scenario, figures=figures, replay=replay
    )


def run_scenario(
    scenario: Scenario,
    seed: int,
    out_dir: Path | None = None,
    figures: bool = False,
    *,
    realtime: bool = False,
    logs: bool = False,
    replay: bool = False,
    observer: Observer | None = None,
) -> dict[str, Any]:
    """Simulate ``scenario`` with ``seed``; write the outputs if ``out_dir``; return metrics.

    ``observer`` runs beside the flight with the base station's radio (``sim --web``)."""
    log_dir = out_dir / "logs" if (out_dir is not None and logs) else None
    run = run_virtual(
        simulate(scenario, seed, log_dir=log_dir, observer=observer), realtime=realtime
    )
    if out_dir is not None:
        write_outputs(run, out_dir, figures=figures, replay=replay)
    return run.metrics


def run_scenario_file(
    path: str | Path, seed: int, out_dir: Path | None = None, figures: bool = False
) -> dict[str, Any]:
    """The sweep's entry point: load, simulate, (write), return the metrics dict."""
    return run_scenario(load_scenario(path), seed, out_dir, figures)
