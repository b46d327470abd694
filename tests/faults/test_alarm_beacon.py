"""After an ALARM a UAV that may still be airborne keeps broadcasting its last known
position, so that the others can still avoid it (a lost flight-controller link with an
autopilot failsafe that *holds* used to leave it hovering, silent, in their way)."""

from __future__ import annotations

from fault_scenarios import ca2

from swarm_agent.config import load_scenario_text
from swarm_agent.core.mission import MissionState
from swarm_agent.sim.runner import simulate
from swarm_agent.sim.vloop import run_virtual

HOLD = '[[fault]]\nkind = "link_drop"\nuav = 1\nat_s = 5.0\nfailsafe = "hold"\n'


def test_a_uav_hovering_after_a_lost_link_keeps_broadcasting() -> None:
    scenario = load_scenario_text(ca2(HOLD, limit_s=60.0), "beacon")
    run = run_virtual(simulate(scenario, 0))
    r1, r2 = run.results
    assert r1.final_state is MissionState.ALARM and "link" in (r1.alarm_reason or "")
    alarm_s = run.metrics["faults"]["mission_start_s"] + 5.0
    # It broadcast once per comm period until the run's end (the duration limit shuts
    # the agents down), not only until the ALARM. (With the shared radio channel the
    # UAVs are switched on up to one comm period apart: one frame fewer at most.)
    limit = scenario.duration_limit_s
    assert r1.radio_stats["frames_sent"] >= 0.9 * (limit - 10.0) - 1
    assert r1.radio_stats["frames_sent"] > alarm_s + 20
    # And the other UAV kept hearing it: its last report of UAV 1 is recent.
    assert r2.radio_stats["accepted"]["flocam"] >= 0.8 * r1.radio_stats["frames_sent"]
