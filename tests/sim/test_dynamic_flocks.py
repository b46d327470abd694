"""Dynamic flocks in the simulator (issue #19): UAVs on a shared corridor join, leave at
their forks, do not join a UAV that only crosses, and keep their flock under loss."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from swarm_agent.config import load_scenario, load_scenario_text
from swarm_agent.experiments.runner import simulate
from swarm_agent.sim.vloop import run_virtual

pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[2]
HIGHWAY = REPO / "scenarios" / "highway"


def test_a_column_joins_leaves_at_its_forks_and_the_crossing_uavs_stay_alone() -> None:
    sc = load_scenario(HIGHWAY / "fan4_cross2_dynamic.toml")
    run = run_virtual(simulate(sc, 0))
    m = run.metrics
    dyn = m["dynamic_flocks"]
    assert m["all_reached"]
    assert m["airborne"]["safety_violations"] == 0, m["airborne"]["violations"]
    # The column flies as a flock for a good part of its way...
    together = {tuple(p) for p in dyn["pairs_flown_together"]}
    assert (1, 2) in together or (2, 3) in together
    assert sum(dyn["flock_time_s"][str(u)] > 20.0 for u in (1, 2, 3, 4)) >= 2
    # ... the two that only cross its corridor never join it, nor each other.
    assert dyn["flock_time_s"]["5"] == dyn["flock_time_s"]["6"] == 0.0
    assert not any(5 in p or 6 in p for p in together)
    # Each member leaves at its fork: where its flock intervals end it is still short of
    # its goal by more than the flock's arrival radius, and it flies on alone from there.
    traj = run.trajectory
    params = sc.params_for(sc.uavs[0])
    for u in sc.uavs[:4]:
        spans = dyn["spans"][str(u.id)]
        if not spans:
            continue
        end = spans[-1][2]
        k = int(np.searchsorted(traj.t_s, end))
        col = traj.uav_ids.index(u.id)
        where = (float(traj.north_m[k, col]), float(traj.east_m[k, col]))
        assert math.dist(where, tuple(u.goals[-1])) > params.max_flock_distance_m, (u.id, end)


def test_the_fixed_behaviour_forms_no_flock() -> None:
    sc = load_scenario(HIGHWAY / "fan3_fixed.toml")
    run = run_virtual(simulate(sc, 0))
    assert "dynamic_flocks" not in run.metrics
    assert all(r.flock_time_s is None for r in run.results)


def test_membership_survives_30_percent_message_loss() -> None:
    text = (HIGHWAY / "fan3_dynamic.toml").read_text()
    text = text.replace('packet_loss = "xbee"', "packet_loss = 0.3")
    sc = load_scenario_text(text, "fan3_loss30.toml")
    m = run_virtual(simulate(sc, 1)).metrics
    dyn = m["dynamic_flocks"]
    assert m["all_reached"]
    assert m["airborne"]["safety_violations"] == 0, m["airborne"]["violations"]
    assert all(dyn["flock_time_s"][str(u)] > 25.0 for u in (1, 2, 3)), dyn["flock_time_s"]
    # No flapping: each UAV joined once or twice, not once per lost message.
    for u, spans in dyn["spans"].items():
        assert 1 <= len(spans) <= 2, (u, spans)
