"""What a SITL run is asked to do (``SitlOptions``) and how it fails (``SitlError``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

FAST_AUTOPILOT_PARAMS: dict[str, float] = {"MPC_TKO_SPEED": 3.0, "MPC_LAND_SPEED": 3.0}
"""``--fast``: climb and descend at 3 m/s (the mission itself is flown unchanged)."""


class SitlError(Exception):
    """The run could not be set up or carried out (not a bad scenario: that is ConfigError)."""


@dataclass(frozen=True)
class SitlOptions:
    """How to run a scenario in SITL."""

    autopilot: Literal["sim", "px4", "ardupilot"] = "sim"
    px4_build: Path | None = None
    """PX4 build directory (``--autopilot px4``); None: search (see ``sitl.px4``)."""
    ardupilot_build: Path | None = None
    """ArduPilot tree (``--autopilot ardupilot``); None: search (see ``sitl.ardupilot``)."""
    autopilot_params: Mapping[str, float] = field(default_factory=dict)
    """PX4 parameters for every autopilot (``autopilot-sim --param`` or ``PX4_PARAM_*``)."""
    fast: bool = False
    """Fast take-off and landing (``FAST_AUTOPILOT_PARAMS``) to save wall time."""
    seed: int = 0
    """Recorded in metrics.json (a SITL run is not reproducible to the bit anyway)."""
    figures: bool = True
    start_timeout_s: float = 120.0
    """How long the agents may take to reach AT_START (connect, arm, take off)."""
    landing_grace_s: float = 60.0
    """After the duration limit and LAND, how long the agents get to land and exit."""
    stop_grace_s: float = 10.0
    """After SIGTERM, how long a process gets before SIGKILL."""

    def autopilot_param_set(self) -> dict[str, float]:
        fast = FAST_AUTOPILOT_PARAMS
        if self.autopilot == "ardupilot":
            from swarm_agent.sitl.ardupilot import FAST_PARAMS as fast
        return {**(fast if self.fast else {}), **self.autopilot_params}
