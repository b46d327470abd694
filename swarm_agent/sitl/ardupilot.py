"""ArduCopter SITL as the autopilot of a SITL run: find a build, describe one
``arducopter`` process per UAV (no MAVProxy).

More in docs/modules.md."""

from __future__ import annotations

import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path

from swarm_agent.vehicles.ardupilot import ARDUCOPTER, stream_rate_params

ARDUPILOT_BUILD_ENV = "SWARM_AGENT_ARDUPILOT_BUILD"
"""Environment variable naming an ArduPilot tree with a SITL copter build."""
DEFAULT_BUILDS = (Path("~/ardupilot"),)
BINARY = Path("build/sitl/bin/arducopter")
COPTER_DEFAULTS = Path("Tools/autotest/default_params/copter.parm")
MAX_INSTANCES = 250
"""System ids K+1 stay below the ground-station range."""

#: Stream rates of SERIAL0 (MAV1, the agent's link: the agent asks for them too) and
#: SERIAL1 (MAV2, the observer's, which never asks).
SITL_PARAMS: dict[str, float] = {
    **stream_rate_params(1, ARDUCOPTER.stream_rates_hz),
    **stream_rate_params(2, ARDUCOPTER.stream_rates_hz),
}
FAST_PARAMS: dict[str, float] = {
    "WPNAV_SPEED_UP": 300.0,
    "WPNAV_SPEED_DN": 300.0,
    "LAND_SPEED": 150.0,
    "LAND_SPEED_HIGH": 300.0,
}
"""``--fast``: climb and descend at 3 m/s, touch down at 1.5 m/s (cm/s)."""


def find_ardupilot_build(explicit: Path | None = None) -> Path | None:
    """The ArduPilot tree to use: ``explicit``, else ``$SWARM_AGENT_ARDUPILOT_BUILD``,
    else a default that has the binary; None when there is none."""
    if explicit is not None:
        return explicit.expanduser()
    env = os.environ.get(ARDUPILOT_BUILD_ENV)
    if env:
        return Path(env).expanduser()
    for candidate in DEFAULT_BUILDS:
        path = candidate.expanduser()
        if (path / BINARY).is_file():
            return path
    return None


def ardupilot_build_problem(build: Path) -> str | None:
    """Why ``build`` cannot run ArduCopter SITL instances, or None when it can."""
    binary = build / BINARY
    if not build.is_dir():
        return f"ArduPilot build directory {build} does not exist"
    if not (binary.is_file() and os.access(binary, os.X_OK)):
        return f"no executable {binary} (build it: ./waf configure --board sitl && ./waf copter)"
    if not (build / COPTER_DEFAULTS).is_file():
        return f"ArduPilot tree {build} has no {COPTER_DEFAULTS}"
    return None


def ardupilot_unavailable_reason(explicit: Path | None = None) -> str | None:
    """None when a usable ArduCopter SITL build is found, else why not."""
    build = find_ardupilot_build(explicit)
    if build is None:
        where = ", ".join(str(p) for p in DEFAULT_BUILDS)
        return (
            f"ArduPilot SITL is not installed: set {ARDUPILOT_BUILD_ENV} or pass "
            f"--ardupilot-build (looked in {where})"
        )
    return ardupilot_build_problem(build)


@dataclass(frozen=True)
class ArduPilotInstance:
    """One ``arducopter`` SITL process: command line and parameter file."""

    index: int
    """Instance K (``-I K``): MAVLink system id K+1."""
    build: Path
    workdir: Path
    home: tuple[float, float, float]
    """Latitude, longitude (degrees) and altitude (m AMSL) of home = the UAV's start."""
    agent_port: int
    """UDP port the agent listens on (SERIAL0 sends there)."""
    observer_port: int
    """UDP port the run's observer listens on (SERIAL1 sends there)."""
    params: Mapping[str, float] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not 0 <= self.index < MAX_INSTANCES:
            raise ValueError(f"ArduPilot instance: index must be 0..{MAX_INSTANCES - 1}")
        if not all(math.isfinite(v) for v in self.home):
            raise ValueError(f"ArduPilot instance: home must be finite, got {self.home}")

    @property
    def sysid(self) -> int:
        return self.index + 1

    @property
    def vehicle_url(self) -> str:
        """Where the agent listens for this instance."""
        return f"udpin://127.0.0.1:{self.agent_port}"

    @property
    def params_file(self) -> Path:
        return self.workdir / "swarm.parm"

    def params_text(self) -> str:
        """``swarm.parm``: stream rates, then the run's own parameters."""
        lines = [f"{k} {v:g}" for k, v in {**SITL_PARAMS, **self.params}.items()]
        return "\n".join(lines) + "\n"

    def argv(self) -> list[str]:
        lat, lon, alt = self.home
        return [
            str(self.build / BINARY),
            "--model",
            "quad",
            "--home",
            f"{lat:.8f},{lon:.8f},{alt:.2f},0",
            "-I",
            str(self.index),
            "--sysid",
            str(self.sysid),
            "--defaults",
            f"{self.build / COPTER_DEFAULTS},{self.params_file}",
            "--serial0",
            f"udpclient:127.0.0.1:{self.agent_port}",
            "--serial1",
            f"udpclient:127.0.0.1:{self.observer_port}",
            "--serial2",
            "none",
        ]
