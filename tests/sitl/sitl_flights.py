"""What the SITL flight tests share: the ca2 scenario, the safety distance, the closest
approach over a run's trajectory and whether a UAV is in its mission."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from swarm_agent.sitl.harness import SitlHarness

CA2 = Path(__file__).resolve().parents[2] / "scenarios" / "ca2.toml"
SAFETY_M = 5.0


def min_true_distance(traj: Any) -> float:
    """Closest approach of UAVs 1 and 2 over every instant both were recorded (any state)."""
    p = traj.positions()
    d = np.linalg.norm(p[:, 0] - p[:, 1], axis=-1)
    d = d[np.isfinite(d)]
    assert d.size > 100
    return float(d.min())


def flying(h: SitlHarness, uav: int) -> bool:
    return h.states()[uav] == "FLYING"
