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


def passed_each_other(h: SitlHarness, *, both_flying: bool = False) -> bool:
    """After ca2's encounter: UAV 1 (northbound) more than 10 m north of UAV 2 and still in
    its mission (and UAV 2 too, with ``both_flying``)."""
    p1, p2 = h.position(1), h.position(2)
    return (
        p1 is not None
        and p2 is not None
        and p1[0] - p2[0] > 10.0
        and flying(h, 1)
        and (not both_flying or flying(h, 2))
    )
