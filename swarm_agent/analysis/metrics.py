"""Run metrics: ``metrics.json`` of SPEC §10 from a recorded trajectory.

More in docs/modules.md."""

from __future__ import annotations

import json
import math
from collections.abc import Collection, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import numpy.typing as npt

from swarm_agent.analysis.trajectory import Trajectory
from swarm_agent.core.landing import areas
from swarm_agent.core.params import BehaviourParams
from swarm_agent.files import atomic_write_text

__all__ = [
    "AIRBORNE_M",
    "MISSION_STATES",
    "UavOutcome",
    "UavSpec",
    "airborne_mask",
    "compute_metrics",
    "dynamic_flock_report",
    "landing_report",
    "mission_mask",
    "nearest_distances",
    "write_metrics",
]

#: States in which a UAV's samples count for distances (SPEC §7: the mission proper).
MISSION_STATES: frozenset[str] = frozenset({"FLYING", "AT_GOAL"})
#: Height above the ground from which a UAV counts as airborne for ``airborne``, m.
AIRBORNE_M = 0.2
#: Elements per vectorised chunk (time steps × pairs), bounding temporary memory.
_CHUNK_ELEMENTS = 1_000_000
#: Above this many UAVs, pairwise distances use one matrix product per instant.
_MANY_UAVS = 48

BoolArray = npt.NDArray[np.bool_]
FloatArray = npt.NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class UavSpec:
    """What the metrics need to know about one UAV of the scenario."""

    id: int
    flock: int = 0
    """Flock group; 0 flies alone."""
    safety_distance_m: float = 5.0
    reaction_distance_m: float = 10.0
    min_flock_distance_m: float = 2.0
    desired_flock_distance_m: float = 7.0
    max_flock_distance_m: float = 12.0

    @classmethod
    def from_params(cls, uav_id: int, flock: int, params: BehaviourParams) -> UavSpec:
        """The spec of a UAV flying with ``params``."""
        return cls(
            id=uav_id,
            flock=flock,
            safety_distance_m=params.safety_distance_m,
            reaction_distance_m=params.reaction_distance_m,
            min_flock_distance_m=params.min_flock_distance_m,
            desired_flock_distance_m=params.desired_flock_distance_m,
            max_flock_distance_m=params.max_flock_distance_m,
        )


@dataclass(frozen=True, slots=True)
class UavOutcome:
    """How one UAV's mission ended, as the runner saw it."""

    id: int
    reached_goal: bool
    mission_time_s: float | None = None
    """Time from START to reaching the last goal (SPEC §7); None if not reached."""


def mission_mask(traj: Trajectory, states: Collection[str] = MISSION_STATES) -> BoolArray:
    """(T, N) mask of the samples that count: state in ``states``, position finite."""
    finite = np.isfinite(traj.north_m) & np.isfinite(traj.east_m) & np.isfinite(traj.down_m)
    return traj.in_states(states) & finite


def airborne_mask(traj: Trajectory) -> BoolArray:
    """(T, N) mask of the samples at which a UAV is in the air: above ``AIRBORNE_M``
    over its start's ground, any state (take-off, hover, landing and ALARM included)."""
    finite = np.isfinite(traj.north_m) & np.isfinite(traj.east_m) & np.isfinite(traj.down_m)
    down = traj.down_m
    # The ground: each UAV's first recorded height (it starts on the ground).
    first = np.argmax(finite, axis=0)
    ground = down[first, np.arange(down.shape[1])] if down.size else np.zeros(0)
    with np.errstate(invalid="ignore"):
        return finite & (ground[None, :] - down > AIRBORNE_M)


def _check_mask(traj: Trajectory, mask: BoolArray | None) -> BoolArray:
    if mask is None:
        return mission_mask(traj)
    mask = np.asarray(mask, dtype=bool)
    if mask.shape != (traj.n_samples, traj.n_uavs):
        raise ValueError(f"mask: expected shape {(traj.n_samples, traj.n_uavs)}, got {mask.shape}")
    pos_ok = np.isfinite(traj.north_m) & np.isfinite(traj.east_m) & np.isfinite(traj.down_m)
    return mask & pos_ok


def _sq_dist_matrix(p: FloatArray, valid: BoolArray) -> FloatArray:
    """(N, N) squared distances at one instant; inf on the diagonal and for invalid UAVs.

    Uses ‖a‖² + ‖b‖² − 2a·b (one matrix product) on positions centred on their mean,
    which keeps the round-off far below a millimetre for kilometre-sized scenes.
    """
    q = np.where(valid[:, None], p, 0.0)
    if valid.any():
        q = q - q[valid].mean(axis=0)
    sq = np.einsum("ij,ij->i", q, q)
    d2 = sq[:, None] + sq[None, :] - 2.0 * (q @ q.T)
    np.maximum(d2, 0.0, out=d2)
    ok = valid[:, None] & valid[None, :]
    np.fill_diagonal(ok, False)
    d2[~ok] = np.inf
    return d2


def nearest_distances(traj: Trajectory, mask: BoolArray | None = None) -> FloatArray:
    """(T, N) distance of each UAV to its closest other UAV; NaN where not defined."""
    mask = _check_mask(traj, mask)
    pos = traj.positions()
    t_len, n = traj.n_samples, traj.n_uavs
    out = np.full((t_len, n), np.nan)
    if n < 2:
        return out
    if n > _MANY_UAVS:
        for t in range(t_len):
            m = np.sqrt(_sq_dist_matrix(pos[t], mask[t]).min(axis=1))
            out[t] = np.where(np.isfinite(m), m, np.nan)
        return out
    i, j = np.triu_indices(n, 1)
    step = max(1, _CHUNK_ELEMENTS // len(i))
    for a in range(0, t_len, step):
        b = min(t_len, a + step)
        d = _pair_distances(pos[a:b], mask[a:b], i, j)
        best = np.full((b - a, n), np.inf)
        # Few UAVs here, so a loop over the pairs is cheap and keeps memory flat.
        for k in range(len(i)):
            np.minimum(best[:, i[k]], d[:, k], out=best[:, i[k]])
            np.minimum(best[:, j[k]], d[:, k], out=best[:, j[k]])
        out[a:b] = np.where(np.isfinite(best), best, np.nan)
    return out


def _pair_distances(
    pos: FloatArray, mask: BoolArray, i: npt.NDArray[np.intp], j: npt.NDArray[np.intp]
) -> FloatArray:
    """(T, P) distance of each pair (i[k], j[k]); inf where one of the two does not count."""
    d = np.linalg.norm(pos[:, i] - pos[:, j], axis=-1)
    ok = mask[:, i] & mask[:, j]
    return np.where(ok, d, np.inf)


def _pair_minima(
    pos: FloatArray, mask: BoolArray, i: npt.NDArray[np.intp], j: npt.NDArray[np.intp]
) -> FloatArray:
    """Minimum over time of the distance of each pair (i[k], j[k]); inf if never compared.

    ``i, j`` must be ``np.triu_indices(N, 1)``. Few UAVs: exact differences, vectorised
    over pairs and time. Many UAVs: one matrix product per instant (see
    ``_sq_dist_matrix``), since gathering N²/2 pair differences would dominate.
    """
    t_len, n = pos.shape[0], pos.shape[1]
    if len(i) == 0:
        return np.full(0, np.inf)
    if n > _MANY_UAVS:
        best2 = np.full((n, n), np.inf)
        for t in range(t_len):
            np.minimum(best2, _sq_dist_matrix(pos[t], mask[t]), out=best2)
        result: FloatArray = np.sqrt(best2[i, j])
        return result
    best = np.full(len(i), np.inf)
    step = max(1, _CHUNK_ELEMENTS // len(i))
    for a in range(0, t_len, step):
        b = min(t_len, a + step)
        np.minimum(best, _pair_distances(pos[a:b], mask[a:b], i, j).min(axis=0), out=best)
    return best


#: The state whose samples make up ``path_length_m`` (the mission path).
PATH_STATE = "FLYING"


def _path_lengths(pos: FloatArray, mask: BoolArray) -> FloatArray:
    """Horizontal path per UAV over consecutive samples that are both in ``mask``."""
    if pos.shape[0] < 2:
        return np.zeros(pos.shape[1])
    horizontal = np.where(mask[..., None], pos[..., :2], 0.0)
    seg = np.linalg.norm(np.diff(horizontal, axis=0), axis=-1)
    both = mask[1:] & mask[:-1]
    return np.where(both, seg, 0.0).sum(axis=0)


def _flock_offsets(
    pos: FloatArray, mask: BoolArray, cols: Sequence[int], specs: Sequence[UavSpec]
) -> FloatArray:
    """The counted offsets (flattened) of one flock; see the module docstring."""
    sub = pos[:, cols]
    m_mask = mask[:, cols]
    t_len, m = m_mask.shape
    nearest = np.full((t_len, m), np.inf)
    step = max(1, _CHUNK_ELEMENTS // max(1, m * m))
    eye = np.eye(m, dtype=bool)
    for a in range(0, t_len, step):
        b = min(t_len, a + step)
        p = np.where(m_mask[a:b, :, None], sub[a:b], 0.0)
        d = np.linalg.norm(p[:, :, None, :] - p[:, None, :, :], axis=-1)
        ok = m_mask[a:b, :, None] & m_mask[a:b, None, :] & ~eye
        nearest[a:b] = np.where(ok, d, np.inf).min(axis=2)
    d_max = np.array([s.max_flock_distance_m for s in specs])
    d_des = np.array([s.desired_flock_distance_m for s in specs])
    joined_now = nearest < d_max
    joined = np.logical_or.accumulate(joined_now, axis=0)
    counted = joined & np.isfinite(nearest) & m_mask
    return (nearest - d_des)[counted]


def _opt(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def compute_metrics(
    traj: Trajectory,
    uav_specs: Sequence[UavSpec],
    outcomes: Sequence[UavOutcome],
    *,
    scenario: str,
    seed: int,
    mask: BoolArray | None = None,
) -> dict[str, Any]:
    """The ``metrics.json`` document of one run (SPEC §10; definitions in the module doc).

    ``uav_specs`` and ``outcomes`` must cover exactly the trajectory's UAVs (any
    order). ``mask`` replaces the default state-based mission mask.
    """
    ids = traj.uav_ids
    spec_by_id = _by_id(uav_specs, "uav_specs")
    outcome_by_id = _by_id(outcomes, "outcomes")
    for name, table in (("uav_specs", spec_by_id), ("outcomes", outcome_by_id)):
        if set(table) != set(ids):
            raise ValueError(
                f"{name}: ids {sorted(table)} do not match the trajectory's UAVs {sorted(ids)}"
            )
    specs = [spec_by_id[u] for u in ids]
    mask = _check_mask(traj, mask)
    pos = traj.positions()
    n = len(ids)

    i, j = np.triu_indices(n, 1)
    flock = np.array([s.flock for s in specs], dtype=np.int64)
    same_flock = (flock[i] == flock[j]) & (flock[i] != 0)
    safety = np.array([s.safety_distance_m for s in specs])
    min_flock = np.array([s.min_flock_distance_m for s in specs])
    limit = np.where(
        same_flock, np.maximum(min_flock[i], min_flock[j]), np.maximum(safety[i], safety[j])
    )
    pair_min = _pair_minima(pos, mask, i, j)

    uav_min = np.full(n, np.inf)
    np.minimum.at(uav_min, i, pair_min)
    np.minimum.at(uav_min, j, pair_min)
    lengths = _path_lengths(pos, mask & traj.in_states((PATH_STATE,)))

    def pairs_under(minima: FloatArray) -> list[dict[str, Any]]:
        """The pairs whose closest approach in ``minima`` is under their limit."""
        return [
            {
                "uavs": [ids[i[k]], ids[j[k]]],
                "kind": "flock" if same_flock[k] else "safety",
                "min_distance_m": float(minima[k]),
                "limit_m": float(limit[k]),
            }
            for k in np.flatnonzero(minima < limit)
        ]

    violations = pairs_under(pair_min)

    uavs = []
    for col, u in enumerate(ids):
        out = outcome_by_id[u]
        reached = bool(out.reached_goal)
        t = out.mission_time_s
        uavs.append(
            {
                "id": u,
                "reached_goal": reached,
                "mission_time_s": float(t) if reached and t is not None else None,
                "min_distance_m": _opt(uav_min[col]),
                "path_length_m": float(lengths[col]),
            }
        )

    flocks = []
    for f in sorted({int(x) for x in flock if x != 0}):
        cols = [int(c) for c in np.flatnonzero(flock == f)]
        offsets = _flock_offsets(pos, mask, cols, [specs[c] for c in cols])
        flocks.append(
            {
                "flock": f,
                "members": [ids[c] for c in cols],
                "offset_mean_m": float(offsets.mean()) if offsets.size else None,
                "offset_std_m": float(offsets.std()) if offsets.size else None,
                "samples": int(offsets.size),
            }
        )

    air = airborne_mask(traj)
    air_min = _pair_minima(pos, air, i, j)
    air_violations = pairs_under(air_min)
    airborne = {
        "min_distance_m": _opt(air_min.min()) if air_min.size else None,
        "min_distance_other_m": (_opt(air_min[~same_flock].min()) if np.any(~same_flock) else None),
        "safety_violations": len(air_violations),
        "violations": air_violations,
    }

    return {
        "scenario": scenario,
        "seed": int(seed),
        "all_reached": all(u["reached_goal"] for u in uavs),
        "min_distance_m": _opt(pair_min.min()) if pair_min.size else None,
        "min_distance_other_m": _opt(pair_min[~same_flock].min()) if np.any(~same_flock) else None,
        "min_distance_flock_m": _opt(pair_min[same_flock].min()) if np.any(same_flock) else None,
        "safety_violations": len(violations),
        "violations": violations,
        "uavs": uavs,
        "flocks": flocks,
        "airborne": airborne,
    }


def dynamic_flock_report(
    traj: Trajectory,
    uav_specs: Sequence[UavSpec],
    mates: Mapping[int, Sequence[tuple[int, float, float]]],
    flock_time_s: Mapping[int, float],
) -> dict[str, Any]:
    """The distance counts of a run with dynamic flocks (issue #19), replacing
    ``compute_metrics``'s: a pair is held to the minimum flock distance at the instants
    either UAV flew with the other under the flock rules (``mates``: per UAV, (other,
    from, to) in trajectory time), to the safety distance at every other instant.
    Also ``dynamic_flocks``: time in a flock per UAV and the pairs that flew together."""
    ids = traj.uav_ids
    spec_by_id = _by_id(uav_specs, "uav_specs")
    specs = [spec_by_id[u] for u in ids]
    col = {u: c for c, u in enumerate(ids)}
    n = len(ids)
    i, j = np.triu_indices(n, 1)
    k_of = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(i, j, strict=True))}
    t = traj.t_s
    together = np.zeros((len(t), len(i)), dtype=bool)
    flock = np.array([s.flock for s in specs], dtype=np.int64)
    together[:, (flock[i] == flock[j]) & (flock[i] != 0)] = True  # fixed flocks, as ever
    flown: set[tuple[int, int]] = set()
    for u, intervals in mates.items():
        for other, t0, t1 in intervals:
            if other not in col or u not in col or other == u:
                continue
            a, b = sorted((col[u], col[other]))
            together[(t >= t0) & (t <= t1), k_of[(a, b)]] = True
            flown.add((ids[a], ids[b]))
    safety = np.maximum(
        np.array([s.safety_distance_m for s in specs])[i],
        np.array([s.safety_distance_m for s in specs])[j],
    )
    min_flock = np.maximum(
        np.array([s.min_flock_distance_m for s in specs])[i],
        np.array([s.min_flock_distance_m for s in specs])[j],
    )

    pos = traj.positions()

    def counts(mask: BoolArray) -> dict[str, Any]:
        d = _pair_distances(pos, mask, i, j)
        apart = np.where(together, np.inf, d).min(axis=0) if len(t) else np.full(len(i), np.inf)
        close = np.where(together, d, np.inf).min(axis=0) if len(t) else np.full(len(i), np.inf)
        out = []
        for k in range(len(i)):
            for kind, m, lim in (
                ("safety", apart[k], safety[k]),
                ("flock", close[k], min_flock[k]),
            ):
                if m < lim:
                    out.append(
                        {
                            "uavs": [ids[i[k]], ids[j[k]]],
                            "kind": kind,
                            "min_distance_m": float(m),
                            "limit_m": float(lim),
                        }
                    )
        return {
            "min_distance_m": _opt(min(apart.min(), close.min())) if apart.size else None,
            "min_distance_other_m": _opt(apart.min()) if apart.size else None,
            "min_distance_flock_m": _opt(close.min()) if close.size else None,
            "safety_violations": len(out),
            "violations": out,
        }

    mission = counts(_check_mask(traj, None))
    del mission["min_distance_m"]  # compute_metrics' own stands (the same pairs, the same mask)
    air = counts(airborne_mask(traj))
    times = [float(flock_time_s.get(u, 0.0)) for u in ids]
    return {
        **mission,
        "airborne": air,
        "dynamic_flocks": {
            "flock_time_s": {str(u): round(x, 3) for u, x in zip(ids, times, strict=True)},
            "flock_time_mean_s": round(sum(times) / len(times), 3) if times else None,
            "pairs_flown_together": sorted([list(p) for p in flown]),
            "mates": {
                str(u): [[o, round(a, 3), round(b, 3)] for o, a, b in intervals]
                for u, intervals in sorted(mates.items())
            },
        },
    }


#: States from which a UAV has arrived at its last goal (``landing_report``).
ARRIVED_STATES: frozenset[str] = frozenset({"AT_GOAL", "LANDING", "DONE"})


def landing_report(
    traj: Trajectory,
    goals: Mapping[int, tuple[float, float]],
    radius_m: float,
    safety_distance_m: float,
) -> dict[str, Any]:
    """``landing_time_s`` and ``landing_areas`` of ``metrics.json`` (issue #19).

    A landing area: the UAVs whose final goals (``goals``, id → north/east) lie within
    ``radius_m`` of the goal of its lowest id (``core.landing.areas``; areas of two or
    more). Per area, ``landing_time_s`` runs from the first sample at which one of its
    UAVs has arrived (AT_GOAL, LANDING or DONE) to its last UAV's touch-down (the first
    sample after its arrival at which it is no longer airborne, ``airborne_mask``); None
    when one of them never touched down. ``pairs_under_safety`` counts the pairs of the
    area (flock members too) that came closer than ``safety_distance_m`` while both were
    airborne and one of them had arrived (hovering over its goal or pad, or landing),
    ``min_distance_m`` the closest of them (None if there was no such instant). The
    top-level ``landing_time_s`` is the longest of the areas' (None if any is None, or
    there is no area).
    """
    t = traj.t_s
    arrived = traj.in_states(ARRIVED_STATES)
    air = airborne_mask(traj)
    pos = traj.positions()
    col = {u: c for c, u in enumerate(traj.uav_ids)}

    def first(mask: BoolArray) -> int | None:
        hits = np.flatnonzero(mask)
        return int(hits[0]) if hits.size else None

    rows: list[dict[str, Any]] = []
    for centre, members in areas({u: goals[u] for u in traj.uav_ids}, radius_m):
        cols = [col[u] for u in members]
        arrivals: list[float] = []
        downs: list[float] = []
        for c in cols:
            k = first(arrived[:, c])
            if k is None:
                continue
            arrivals.append(float(t[k]))
            k_down = first(~air[k:, c])
            if k_down is not None:
                downs.append(float(t[k + k_down]))
        all_landed = len(downs) == len(cols)
        t0 = min(arrivals) if arrivals else None
        t1 = max(downs) if all_landed else None
        i, j = np.triu_indices(len(cols), 1)
        ci, cj = np.asarray(cols)[i], np.asarray(cols)[j]
        d = _pair_distances(pos, air, ci, cj)
        d = np.where(arrived[:, ci] | arrived[:, cj], d, np.inf)
        minima = d.min(axis=0) if d.size else np.full(0, np.inf)
        rows.append(
            {
                "centre_ne": [float(centre[0]), float(centre[1])],
                "uavs": list(members),
                "first_arrival_s": t0,
                "last_touchdown_s": t1,
                "landed": len(downs),
                "all_landed": all_landed,
                "landing_time_s": (
                    round(t1 - t0, 3) if t0 is not None and t1 is not None else None
                ),
                "pairs_under_safety": int(np.count_nonzero(minima < safety_distance_m)),
                "min_distance_m": _opt(minima.min()) if minima.size else None,
            }
        )
    times = [r["landing_time_s"] for r in rows]
    worst = max(times) if times and all(x is not None for x in times) else None
    return {"landing_time_s": worst, "landing_areas": rows}


_Item = TypeVar("_Item", UavSpec, UavOutcome)


def _by_id(items: Sequence[_Item], name: str) -> dict[int, _Item]:
    out: dict[int, _Item] = {}
    for item in items:
        if item.id in out:
            raise ValueError(f"{name}: duplicate UAV id {item.id}")
        out[item.id] = item
    return out


def write_metrics(path: str | Path, metrics: Mapping[str, Any]) -> Path:
    """Write ``metrics.json`` atomically (temp file in the same dir + ``os.replace``)."""
    path = Path(path)
    text = json.dumps(metrics, indent=2, allow_nan=False) + "\n"
    return atomic_write_text(path, text)
