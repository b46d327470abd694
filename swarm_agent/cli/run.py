"""``swarm-agent run --profile P.toml``: fly one UAV.

The profile and the key file are checked completely before anything connects, so a
bad profile never arms a motor (exit code 2)."""

from __future__ import annotations

import argparse
import asyncio
import signal
import time
from pathlib import Path
from typing import TYPE_CHECKING

from swarm_agent.cli import UsageError

if TYPE_CHECKING:
    from swarm_agent.core.messages import Keyring
    from swarm_agent.radios.base import Radio
    from swarm_agent.runtime.agent import AgentResult
    from swarm_agent.runtime.config import AgentConfig
    from swarm_agent.vehicles.base import Vehicle


def register(sub: argparse._SubParsersAction[argparse.ArgumentParser]) -> None:
    p = sub.add_parser("run", help="fly one UAV with a mission profile")
    p.add_argument("--profile", type=Path, required=True, help="mission profile (TOML)")
    p.add_argument("--log-dir", type=Path, help="override the profile's log directory")
    p.add_argument("--auto-start", action="store_true", help="start without waiting for START")
    p.add_argument("--quiet", action="store_true", help="no console output")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from dataclasses import replace

    from swarm_agent.config.errors import ConfigError
    from swarm_agent.config.profile import load_profile
    from swarm_agent.radios.factory import open_radio
    from swarm_agent.runtime.config import agent_config_from_profile
    from swarm_agent.runtime.keys import KeyFileError, load_keyring
    from swarm_agent.vehicles.factory import open_vehicle

    try:
        profile = load_profile(args.profile)
        keyring = load_keyring(profile.key_file)
        cfg = agent_config_from_profile(profile)
        if args.log_dir is not None:
            cfg = replace(cfg, logging=replace(cfg.logging, dir=args.log_dir))
        if args.auto_start:
            cfg = replace(cfg, auto_start=True)
        if args.quiet:
            cfg = replace(cfg, logging=replace(cfg.logging, console=False))
        vehicle = open_vehicle(
            profile.vehicle.url,
            cfg.origin,
            cfg.params,
            autopilot=profile.vehicle.autopilot,
            uav_id=cfg.uav_id,
        )
        radio = open_radio(profile.radio.url, node_id=cfg.uav_id)
    except (ConfigError, KeyFileError, ValueError) as exc:
        raise UsageError(str(exc)) from None
    if args.quiet and not profile.vehicle.is_sim:
        from swarm_agent.vehicles.mavsdk_log import quiet_mavsdk

        quiet_mavsdk("warn")
    result = asyncio.run(_fly(cfg, vehicle, radio, keyring))
    print(
        f"uav {result.uav_id}: {result.final_state.name}, goals {result.reached_goals}/"
        f"{result.goals}, mission time {result.mission_time_s:.2f} s"
        + (f", alarm: {result.alarm_reason}" if result.alarm_reason else "")
    )
    return 0 if result.reached_goal and result.alarm_reason is None else 1


async def _fly(cfg: AgentConfig, vehicle: Vehicle, radio: Radio, keyring: Keyring) -> AgentResult:
    from swarm_agent.runtime.agent import Agent

    agent = Agent(cfg, vehicle, radio, keyring, wall=time.time)
    for faulty in (radio, vehicle):
        plan = getattr(faulty, "plan", None)  # a radio or vehicle URL with fault options
        if plan is not None:
            plan.attach([agent])  # their at_s counts from this agent's mission start
    loop = asyncio.get_running_loop()
    for sig in (signal.SIGINT, signal.SIGTERM):
        loop.add_signal_handler(sig, agent.request_shutdown, f"signal {sig.name}")
    return await agent.run()
