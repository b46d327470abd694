"""From the recorded logs to figures and a trajectory: the setpoint stream's statistics,
the agents' states over time and the run resampled to common 10 Hz instants."""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from swarm_agent.sitl.harness.logs import AgentTrack, TruthTrack
from swarm_agent.sitl.harness.options import SitlError

SAMPLE_PERIOD_S = 0.1
"""Trajectory sampling period (10 Hz, as ``swarm-agent sim``)."""
FC_PREFIX = "FC_"
"""``state`` prefix for a UAV whose agent died: the autopilot's flight mode follows."""


def setpoint_stats(times: Sequence[float], gap_s: float = 1.0) -> dict[str, Any]:
    """Rate and interval statistics of a setpoint stream (receive times in seconds).

    ``rate_hz`` is over the whole stream (first to last setpoint); the percentiles are
    of the intervals between consecutive setpoints; ``gaps`` counts intervals longer
    than ``gap_s`` (PX4's offboard-loss timeout: a gap that long loses offboard).
    """
    t = np.asarray(sorted(times), dtype=float)
    if len(t) < 2:
        return {"count": len(t), "duration_s": 0.0, "rate_hz": None, "gaps": 0}
    dt = np.diff(t)
    duration = float(t[-1] - t[0])
    return {
        "count": len(t),
        "duration_s": round(duration, 3),
        "rate_hz": round((len(t) - 1) / duration, 2) if duration > 0 else None,
        "interval_p50_ms": round(float(np.percentile(dt, 50)) * 1000, 1),
        "interval_p99_ms": round(float(np.percentile(dt, 99)) * 1000, 1),
        "interval_max_ms": round(float(dt.max()) * 1000, 1),
        "gaps": int((dt > gap_s).sum()),
    }


def state_at(
    grid: np.ndarray,
    transitions: Sequence[tuple[float, str]],
    initial: str = "IDLE",
) -> list[str]:
    """The state at each grid time, from (time, new state) transitions (a step function)."""
    if not transitions:
        return [initial] * len(grid)
    ts = np.asarray([t for t, _ in transitions], dtype=float)
    names = [s for _, s in transitions]
    idx = np.searchsorted(ts, grid, side="right") - 1
    return [names[i] if i >= 0 else initial for i in idx]


def build_trajectory(
    uav_ids: Sequence[int],
    truth: Mapping[int, TruthTrack],
    agents: Mapping[int, AgentTrack],
    agent_death_s: Mapping[int, float | None],
    *,
    period_s: float = SAMPLE_PERIOD_S,
    t0: float | None = None,
) -> Any:
    """The run as a ``Trajectory`` on common instants ``t0 + k·period_s``.

    Positions and velocities are interpolated linearly between the truth samples
    (``analysis.trajectory.resample``: NaN outside a UAV's truth log and inside a gap in it
    longer than ``resample``'s ``MAX_GAP_S``). ``state`` is the agent's state at that instant;
    after ``agent_death_s[uav]`` (the agent died without finishing) it is ``FC_`` +
    the autopilot's flight mode. ``t_s`` counts from ``t0`` (default: the first truth
    sample of any UAV).
    """
    from swarm_agent.analysis.trajectory import Trajectory, resample

    starts = [truth[u].t[0] for u in uav_ids if truth[u].t]
    ends = [truth[u].t[-1] for u in uav_ids if truth[u].t]
    if not starts:
        raise SitlError("no autopilot recorded any state: nothing to make a trajectory of")
    origin_t = min(starts) if t0 is None else t0
    k = math.floor((max(ends) - origin_t) / period_s + 1e-9)
    grid = np.asarray(origin_t + period_s * np.arange(max(k, 0) + 1), dtype=np.float64)
    n_t, n = len(grid), len(uav_ids)
    cols = {c: np.full((n_t, n), np.nan) for c in ("n", "e", "d", "vn", "ve")}
    states: list[list[str]] = []
    for j, u in enumerate(uav_ids):
        tr = truth[u]
        agent_states = state_at(grid, agents[u].transitions if u in agents else [])
        if tr.t:
            t = np.asarray(tr.t, dtype=np.float64)
            vals = np.asarray(tr.values, dtype=np.float64)
            inside = (grid >= t[0]) & (grid <= t[-1])
            at = resample(grid, t, vals)
            for c, name in enumerate(("n", "e", "d", "vn", "ve")):
                cols[name][:, j] = at[:, c]
            mode_idx = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
            death = agent_death_s.get(u)
            if death is not None:
                for r in np.flatnonzero((grid >= death) & inside):
                    agent_states[r] = FC_PREFIX + tr.modes[mode_idx[r]]
        states.append(agent_states)
    state_names: list[str] = []
    index: dict[str, int] = {}
    codes = np.zeros((n_t, n), dtype=np.int16)
    for j in range(n):
        for i, s in enumerate(states[j]):
            if s not in index:
                index[s] = len(state_names)
                state_names.append(s)
            codes[i, j] = index[s]
    return Trajectory.from_columns(np.round(grid - origin_t, 6), uav_ids, cols, codes, state_names)
