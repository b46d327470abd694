"""Faults in a SITL run of ca2 (real processes, MAVLink and UDP on loopback): an
autopilot process killed mid-flight sends its agent to ALARM; an agent killed
mid-flight leaves its autopilot holding on its own; either way the other UAV finishes
its mission without coming near."""

from __future__ import annotations

import asyncio
import json
import signal
from pathlib import Path

import numpy as np
import pytest
from sitl_flights import CA2, SAFETY_M, flying, min_true_distance, passed_each_other

from swarm_agent.config.scenario import load_scenario
from swarm_agent.sitl.ardupilot import ardupilot_unavailable_reason
from swarm_agent.sitl.harness import FC_PREFIX, SitlHarness, SitlOptions
from swarm_agent.sitl.px4 import px4_unavailable_reason

AUTOPILOTS = [
    "sim",
    pytest.param(
        "px4",
        marks=[
            pytest.mark.px4,
            pytest.mark.skipif(
                px4_unavailable_reason() is not None, reason=str(px4_unavailable_reason())
            ),
        ],
    ),
]
#: A killed autopilot is ALARM on every autopilot; a killed agent differs (ArduCopter
#: holds its last target in GUIDED: tests/sitl/test_ardupilot.py).
KILLED_AUTOPILOT = [
    *AUTOPILOTS,
    pytest.param(
        "ardupilot",
        marks=[
            pytest.mark.ardupilot,
            pytest.mark.skipif(
                ardupilot_unavailable_reason() is not None,
                reason=str(ardupilot_unavailable_reason()),
            ),
        ],
    ),
]


def harness(autopilot: str, out: Path) -> SitlHarness:
    options = SitlOptions(autopilot=autopilot, fast=True, figures=False)  # type: ignore[arg-type]
    return SitlHarness(load_scenario(CA2), out, options)


@pytest.mark.sitl
@pytest.mark.parametrize("autopilot", KILLED_AUTOPILOT)
async def test_killed_autopilot_sends_its_agent_to_alarm(autopilot: str, tmp_path: Path) -> None:
    async with harness(autopilot, tmp_path) as h:
        await h.launch()
        await h.start_mission()

        # After the encounter, far from UAV 2's goal (UAV 1's start): UAV 1's beacon goes on
        # saying it is there, widened by how far it may have gone, for the rest of the run,
        # and a goal within the widened risk zone (safety + reaction + uncertainty, ≈ 20 m)
        # of a hovering UAV is never free (the planner orbits it). ArduCopter: EKF ≈ 40 s.
        assert await h.wait_for(lambda: passed_each_other(h, both_flying=True), 60.0), h.states()
        killed_s = asyncio.get_running_loop().time()
        h.kill_autopilot(1)
        assert await h.wait_for(lambda: h.states()[1] == "ALARM", 15.0), h.states()
        reason = h.slot(1).agent_track.alarm_reason or ""
        assert "link" in reason or "telemetry" in reason, reason
        alarm_s = next(t for t, st in h.slot(1).agent_track.transitions if st == "ALARM")
        print(f"\n{autopilot}: ALARM {alarm_s - killed_s:.2f} s after the kill: {reason}")
        assert flying(h, 2)
        run = await h.finish()
    m = run.metrics
    assert m["final_states"] == {"1": "ALARM", "2": "DONE"}
    assert m["exit_codes"]["1"]["agent"] == 1  # the agent ran and failed
    assert m["exit_codes"]["1"]["autopilot"] == -9
    assert "2" not in m["alarms"]
    uav2 = next(u for u in m["uavs"] if u["id"] == 2)
    assert uav2["reached_goal"] and uav2["mission_time_s"] > 20.0
    assert min_true_distance(run.trajectory) >= SAFETY_M


@pytest.mark.sitl
@pytest.mark.parametrize("autopilot", AUTOPILOTS)
async def test_killed_agent_leaves_its_uav_holding_and_the_other_flies_on(
    autopilot: str, tmp_path: Path
) -> None:
    loop = asyncio.get_running_loop()
    async with harness(autopilot, tmp_path) as h:
        await h.launch()
        await h.start_mission()

        # Kill after the encounter: a UAV whose agent is gone stops broadcasting, and
        # nobody can avoid what it cannot hear (non-cooperative traffic is out of scope).
        assert await h.wait_for(lambda: passed_each_other(h), 60.0), h.states()
        killed_s = loop.time()
        h.kill_agent(1)
        truth = h.slot(1).truth

        def left_offboard() -> bool:
            # Fresh truth after the kill (plus COM_OF_LOSS_T) that no longer says OFFBOARD.
            return bool(truth.t) and truth.t[-1] > killed_s + 1.5 and truth.modes[-1] != "OFFBOARD"

        assert await h.wait_for(left_offboard, 10.0), truth.modes[-5:]
        assert truth.modes[-1] in ("HOLD", "LAND"), truth.modes[-1]
        if autopilot == "sim":
            assert any(e == "offboard_lost" and t > killed_s for t, e, _ in truth.events)
        assert flying(h, 2) or h.states()[2] in ("AT_GOAL", "LANDING", "DONE")
        run = await h.finish()
    m = run.metrics
    assert m["final_states"]["2"] == "DONE"
    assert m["exit_codes"]["1"]["agent"] == -9
    assert "2" not in m["alarms"]
    uav2 = next(u for u in m["uavs"] if u["id"] == 2)
    assert uav2["reached_goal"]
    # UAV 1 after its agent died: the autopilot's own mode, hovering where it was.
    traj = run.trajectory
    states = traj.states()[:, traj.index(1)]
    orphan = np.asarray([str(s).startswith(FC_PREFIX) for s in states])
    assert orphan.sum() > 20, set(states)
    held = np.asarray([s == FC_PREFIX + "HOLD" for s in states])
    names, counts = np.unique(states.astype(str), return_counts=True)
    print(f"\nUAV 1 states: {dict(zip(names.tolist(), counts.tolist(), strict=True))}")
    if autopilot == "sim" or held.sum() > 40:
        assert held.sum() > 40
        # Once stopped it stays: judged on the autopilot's own records (the trajectory
        # interpolates across gaps in them, which a loaded machine makes).
        hold = np.asarray(
            [
                v
                for t, v, mode in zip(truth.t, truth.values, truth.modes, strict=True)
                if mode == "HOLD" and t > killed_s
            ]
        )
        stopped = np.flatnonzero(np.hypot(hold[:, 3], hold[:, 4]) < 0.2)
        assert stopped.size, hold[:, 3:]
        assert len(hold) - stopped[0] > 20
        assert np.ptp(hold[stopped[0] :, 0]) < 1.0
        assert (traj.down_m[held, 0] < -3.0).all()  # still in the air: it holds
    assert min_true_distance(traj) >= SAFETY_M


@pytest.mark.sitl
async def test_a_short_link_gap_is_ridden_out_and_a_long_one_is_an_alarm(tmp_path: Path) -> None:
    """The built-in autopilot process stopped (SIGSTOP) and continued (SIGCONT): a gap
    shorter than ``safety.link_grace_s`` (1 s) is logged and the mission goes on; a
    longer one is a lost link (ALARM), about the grace after the autopilot fell silent."""
    loop = asyncio.get_running_loop()
    async with harness("sim", tmp_path) as h:
        await h.launch()
        await h.start_mission()

        def under_way() -> bool:
            p = h.position(1)
            return p is not None and p[0] > 2.0 and flying(h, 1) and flying(h, 2)

        assert await h.wait_for(under_way, 30.0), h.states()
        h.kill_autopilot(1, signal.SIGSTOP)
        await asyncio.sleep(0.5)
        h.kill_autopilot(1, signal.SIGCONT)
        await asyncio.sleep(3.0)
        assert flying(h, 1), h.states()  # resumed: still on its mission
        stopped_s = loop.time()
        h.kill_autopilot(1, signal.SIGSTOP)
        assert await h.wait_for(lambda: h.states()[1] == "ALARM", 10.0), h.states()
        h.kill_autopilot(1, signal.SIGCONT)  # so that it can land
        alarm_s = next(t for t, s in h.slot(1).agent_track.transitions if s == "ALARM")
        reason = h.slot(1).agent_track.alarm_reason or ""
        run = await h.finish()
    assert "link_grace_s" in reason, reason
    # The agent's loop clock is the same monotonic clock as ours.
    assert 0.9 <= alarm_s - stopped_s <= 2.0, alarm_s - stopped_s
    records = [json.loads(x) for x in (tmp_path / "logs" / "uav1.jsonl").read_text().splitlines()]
    gaps = [r["gap_s"] for r in records if r.get("event") == "vehicle_link_gap"]
    assert gaps and 0.4 <= gaps[0] <= 1.0, gaps
    m = run.metrics
    assert m["final_states"]["2"] == "DONE"
    assert min_true_distance(run.trajectory) >= SAFETY_M
