"""Trajectory recording / trajectory.csv and the metrics.json of SPEC §10."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

import swarm_agent.analysis.metrics as metrics_mod
from swarm_agent.analysis.metrics import (
    UavOutcome,
    UavSpec,
    compute_metrics,
    mission_mask,
    nearest_distances,
    write_metrics,
)
from swarm_agent.analysis.trajectory import (
    BASE_COLUMNS,
    Trajectory,
    TrajectoryRecorder,
    read_csv,
    write_csv,
)
from swarm_agent.core.params import BehaviourParams

DT = 0.1


def record(
    positions: np.ndarray,
    states: list[list[str]],
    ids: list[int] | None = None,
    extra: tuple[str, ...] = (),
) -> Trajectory:
    """A trajectory from (T, N, 2) horizontal positions at 10 m altitude."""
    t_len, n = positions.shape[:2]
    ids = ids or list(range(1, n + 1))
    rec = TrajectoryRecorder(ids, extra_columns=extra)
    vel = np.gradient(positions, DT, axis=0) if t_len > 1 else np.zeros_like(positions)
    for k in range(t_len):
        cols = {name: np.full(n, 1.0 + k / 1000.0) for name in extra}
        rec.record(
            k * DT,
            north_m=positions[k, :, 0],
            east_m=positions[k, :, 1],
            down_m=np.full(n, -10.0),
            vn_mps=vel[k, :, 0],
            ve_mps=vel[k, :, 1],
            state=states[k],
            **cols,
        )
    return rec.trajectory()


def head_on(lateral_m: float = 4.0, t_len: int = 201) -> tuple[np.ndarray, list[list[str]]]:
    """Two UAVs 40 m apart fly head-on at 2 m/s, offset sideways by ±lateral_m/2."""
    pos = np.zeros((t_len, 2, 2))
    for k in range(t_len):
        x = min(40.0, 2.0 * k * DT)
        pos[k, 0] = (x, lateral_m / 2)
        pos[k, 1] = (40.0 - x, -lateral_m / 2)
    states = [["FLYING", "FLYING"] for _ in range(t_len)]
    return pos, states


# --------------------------------------------------------------------------- trajectory


def test_csv_has_the_spec_columns_first_and_round_trips(tmp_path: Path) -> None:
    pos, states = head_on()
    states[0] = ["PREPARING", "AT_START"]
    traj = record(pos, states, ids=[7, 3], extra=("speed_mps", "flock"))
    path = write_csv(tmp_path / "trajectory.csv", traj)
    header = path.read_text().splitlines()[0].split(",")
    assert tuple(header[: len(BASE_COLUMNS)]) == BASE_COLUMNS
    assert header[len(BASE_COLUMNS) :] == ["speed_mps", "flock"]
    first = path.read_text().splitlines()[1].split(",")
    assert first[:2] == ["0.000", "7"]
    assert first[7] == "PREPARING"
    assert first[8:] == ["1.000", "1"]  # speed in m/s to the mm/s, flock as an integer

    back = read_csv(path)
    assert back.uav_ids == (7, 3)
    np.testing.assert_allclose(back.t_s, traj.t_s, atol=5e-4)
    np.testing.assert_allclose(back.north_m, traj.north_m, atol=5e-4)
    np.testing.assert_allclose(back.east_m, traj.east_m, atol=5e-4)
    np.testing.assert_allclose(back.down_m, traj.down_m, atol=5e-4)
    np.testing.assert_allclose(back.vn_mps, traj.vn_mps, atol=5e-4)
    assert (back.states() == traj.states()).all()
    assert set(back.extra) == {"speed_mps", "flock"}
    assert [p.name for p in tmp_path.iterdir()] == ["trajectory.csv"]  # no temp file left


def test_csv_write_is_atomic_replace(tmp_path: Path) -> None:
    path = tmp_path / "trajectory.csv"
    path.write_text("old contents\n")
    pos, states = head_on(t_len=3)
    write_csv(path, record(pos, states))
    assert path.read_text().startswith("t_s,uav,north_m")
    assert len(path.read_text().splitlines()) == 1 + 3 * 2


def test_read_csv_fills_missing_samples_and_names_bad_headers(tmp_path: Path) -> None:
    path = tmp_path / "t.csv"
    path.write_text(
        "t_s,uav,north_m,east_m,down_m,vn_mps,ve_mps,state\n"
        "0.0,1,0,0,-10,0,0,FLYING\n"
        "0.0,2,5,0,-10,0,0,FLYING\n"
        "0.2,1,1,0,-10,0,0,FLYING\n"
    )
    traj = read_csv(path)
    assert traj.uav_ids == (1, 2)
    assert math.isnan(traj.north_m[1, 1])
    assert traj.states()[1, 1] == ""
    assert not mission_mask(traj)[1, 1]

    bad = tmp_path / "bad.csv"
    bad.write_text("t_s,uav,north_m,east_m,down_m,vn_mps,state\n0,1,0,0,0,0,FLYING\n")
    with pytest.raises(ValueError, match="ve_mps"):
        read_csv(bad)


def test_recorder_checks_its_input() -> None:
    with pytest.raises(ValueError, match="period_s"):
        TrajectoryRecorder([1], period_s=0.5)  # below the 5 Hz of SPEC §10
    with pytest.raises(ValueError, match="duplicate"):
        TrajectoryRecorder([1, 1])
    rec = TrajectoryRecorder([1, 2])
    kw: dict[str, Any] = dict(
        north_m=[0, 0], east_m=[0, 0], down_m=[0, 0], vn_mps=[0, 0], ve_mps=[0, 0]
    )
    with pytest.raises(ValueError, match="north_m"):
        rec.record(0.0, **{**kw, "north_m": [0.0]}, state=["FLYING", "FLYING"])
    rec.record(0.0, **kw, state=["FLYING", "FLYING"])
    with pytest.raises(ValueError, match="increasing"):
        rec.record(0.0, **kw, state=["FLYING", "FLYING"])
    with pytest.raises(ValueError, match="state"):
        rec.record(0.1, **kw, state=["FLY,ING", "FLYING"])


def test_recorder_due_follows_the_period() -> None:
    rec = TrajectoryRecorder([1], period_s=0.2)
    assert rec.due(0.0)
    kw: dict[str, Any] = dict(
        north_m=[0], east_m=[0], down_m=[0], vn_mps=[0], ve_mps=[0], state=["FLYING"]
    )
    rec.record(0.0, **kw)
    assert not rec.due(0.1)
    assert rec.due(0.2 - 1e-12)


def test_recorder_grows_past_its_initial_capacity() -> None:
    rec = TrajectoryRecorder([1, 2, 3])
    for k in range(1000):
        v = [float(k)] * 3
        rec.record(k * 0.1, north_m=v, east_m=v, down_m=v, vn_mps=v, ve_mps=v, state=["A"] * 3)
    traj = rec.trajectory()
    assert traj.north_m.shape == (1000, 3)
    assert traj.north_m[999, 2] == 999.0
    assert traj.north_m[0, 0] == 0.0


# --------------------------------------------------------------------------- metrics


def specs(n: int, flocks: list[int] | None = None, **kw: float) -> list[UavSpec]:
    flocks = flocks or [0] * n
    return [UavSpec(id=k + 1, flock=flocks[k], **kw) for k in range(n)]


def reached(n: int, t: float = 20.0) -> list[UavOutcome]:
    return [UavOutcome(id=k + 1, reached_goal=True, mission_time_s=t) for k in range(n)]


def test_head_on_pass_metrics() -> None:
    pos, states = head_on(lateral_m=8.0)
    m = compute_metrics(record(pos, states), specs(2), reached(2), scenario="ca2", seed=3)
    assert m["scenario"] == "ca2" and m["seed"] == 3
    assert m["all_reached"] is True
    assert m["min_distance_m"] == pytest.approx(8.0)
    assert m["min_distance_other_m"] == pytest.approx(8.0)
    assert m["min_distance_flock_m"] is None
    assert m["safety_violations"] == 0
    assert m["flocks"] == []
    assert [u["id"] for u in m["uavs"]] == [1, 2]
    for u in m["uavs"]:
        assert u["min_distance_m"] == pytest.approx(8.0)
        assert u["path_length_m"] == pytest.approx(40.0)
        assert u["mission_time_s"] == 20.0
    json.dumps(m, allow_nan=False)


def test_ground_samples_do_not_count() -> None:
    pos, states = head_on(lateral_m=8.0)
    # Before the mission both stand 1 m apart on the ground (taking off, hovering).
    pre = np.array([[[0.0, 0.0], [1.0, 0.0]]] * 5)
    pos = np.concatenate([pre, pos])
    states = [["PREPARING", "AT_START"]] * 5 + states + [["DONE", "DONE"]]
    pos = np.concatenate([pos, [[[20.0, 0.0], [20.0, 0.5]]]])
    m = compute_metrics(record(pos, states), specs(2), reached(2), scenario="s", seed=0)
    assert m["min_distance_m"] == pytest.approx(8.0)
    assert m["uavs"][0]["path_length_m"] == pytest.approx(40.0)
    assert m["safety_violations"] == 0


def test_path_length_is_the_horizontal_path_while_flying() -> None:
    # One UAV: climbs 10 m (PREPARING), hovers (AT_START), flies 30 m north while
    # climbing another 5 m (FLYING), then lands at the goal (AT_GOAL): only the 30 m count.
    rec = TrajectoryRecorder([1])
    rows: list[tuple[float, float, float, str]] = []
    rows += [(0.0, 0.0, -k, "PREPARING") for k in range(11)]
    rows += [(0.0, 0.0, -10.0, "AT_START")] * 3
    rows += [(3.0 * k, 0.0, -10.0 - 0.5 * k, "FLYING") for k in range(11)]
    rows += [(30.0, 0.0, -15.0 + 1.5 * k, "AT_GOAL") for k in range(11)]
    for k, (n, e, d, st) in enumerate(rows):
        rec.record(
            k * DT, north_m=[n], east_m=[e], down_m=[d], vn_mps=[0.0], ve_mps=[0.0], state=[st]
        )
    out = [UavOutcome(id=1, reached_goal=True, mission_time_s=10.0)]
    m = compute_metrics(rec.trajectory(), specs(1), out, scenario="s", seed=0)
    assert m["uavs"][0]["path_length_m"] == pytest.approx(30.0)


def test_custom_mask_replaces_the_state_filter() -> None:
    pos, states = head_on(lateral_m=8.0)
    traj = record(pos, states)
    mask = np.ones((traj.n_samples, 2), dtype=bool)
    mask[90:111] = False  # hide the closest approach
    m = compute_metrics(traj, specs(2), reached(2), scenario="s", seed=0, mask=mask)
    assert m["min_distance_m"] > 8.5
    with pytest.raises(ValueError, match="mask"):
        compute_metrics(traj, specs(2), reached(2), scenario="s", seed=0, mask=mask[:5])


def test_violations_count_pairs_not_samples() -> None:
    pos, states = head_on(lateral_m=3.0)  # 3 m < 5 m safety distance for ~1 s
    pos = np.concatenate([pos, np.full((pos.shape[0], 1, 2), 100.0)], axis=1)
    states = [[*s, "FLYING"] for s in states]
    m = compute_metrics(record(pos, states), specs(3), reached(3), scenario="s", seed=0)
    assert m["safety_violations"] == 1
    assert m["violations"] == [
        {"uavs": [1, 2], "kind": "safety", "min_distance_m": pytest.approx(3.0), "limit_m": 5.0}
    ]
    assert m["uavs"][2]["min_distance_m"] == pytest.approx(math.hypot(60.0, 98.5), rel=1e-9)


def test_pair_limit_is_the_larger_safety_distance() -> None:
    pos, states = head_on(lateral_m=6.0)
    s = [UavSpec(1, safety_distance_m=5.0), UavSpec(2, safety_distance_m=7.0)]
    m = compute_metrics(record(pos, states), s, reached(2), scenario="s", seed=0)
    assert m["safety_violations"] == 1
    assert m["violations"][0]["limit_m"] == 7.0


def flock_pair(gaps: list[float]) -> tuple[np.ndarray, list[list[str]]]:
    """Two members side by side, flying north, with the given lateral gap per sample."""
    pos = np.zeros((len(gaps), 2, 2))
    for k, g in enumerate(gaps):
        pos[k, 0] = (k * 0.2, -g / 2)
        pos[k, 1] = (k * 0.2, g / 2)
    return pos, [["FLYING", "FLYING"] for _ in gaps]


def test_flock_offset_counts_from_the_first_join() -> None:
    # d_desired 7 m, d_max 12 m (defaults): samples at 20 m and 15 m are before joining.
    gaps = [20.0, 15.0, 11.0, 8.0, 6.0, 6.0, 13.0, 7.0]
    pos, states = flock_pair(gaps)
    m = compute_metrics(record(pos, states), specs(2, [1, 1]), reached(2), scenario="s", seed=0)
    counted = np.array(gaps[2:]) - 7.0  # after joining, even when drifting beyond d_max again
    (flock,) = m["flocks"]
    assert flock["flock"] == 1 and flock["members"] == [1, 2]
    assert flock["samples"] == 2 * len(counted)
    assert flock["offset_mean_m"] == pytest.approx(counted.mean())
    assert flock["offset_std_m"] == pytest.approx(counted.std())
    assert m["min_distance_flock_m"] == pytest.approx(6.0)
    assert m["min_distance_other_m"] is None
    # 6 m is below the 5 m + … safety distance of strangers, but fine inside a flock.
    assert m["safety_violations"] == 0


def test_flock_offset_uses_the_closest_member() -> None:
    # Three members in a line, 7 m apart: the middle one's closest is 7 m away, the
    # outer ones' closest is the middle one (7 m) — all offsets 0, not 14 − 7.
    t_len = 5
    pos = np.zeros((t_len, 3, 2))
    for k in range(t_len):
        pos[k] = [(k, -7.0), (k, 0.0), (k, 7.0)]
    states = [["FLYING"] * 3 for _ in range(t_len)]
    m = compute_metrics(record(pos, states), specs(3, [2, 2, 2]), reached(3), scenario="s", seed=0)
    assert m["flocks"][0]["offset_mean_m"] == pytest.approx(0.0, abs=1e-12)
    assert m["flocks"][0]["offset_std_m"] == pytest.approx(0.0, abs=1e-12)


def test_flock_members_too_close_are_a_violation() -> None:
    pos, states = flock_pair([8.0, 5.0, 1.5, 4.0])
    m = compute_metrics(record(pos, states), specs(2, [1, 1]), reached(2), scenario="s", seed=0)
    assert m["safety_violations"] == 1
    assert m["violations"][0]["kind"] == "flock"
    assert m["violations"][0]["limit_m"] == 2.0


def test_never_joined_and_lonely_flocks_have_no_offset() -> None:
    pos, states = flock_pair([30.0, 25.0, 20.0])
    pos = np.concatenate([pos, np.zeros((3, 1, 2))], axis=1)
    states = [[*s, "FLYING"] for s in states]
    m = compute_metrics(record(pos, states), specs(3, [1, 1, 5]), reached(3), scenario="s", seed=0)
    assert m["flocks"] == [
        {"flock": 1, "members": [1, 2], "offset_mean_m": None, "offset_std_m": None, "samples": 0},
        {"flock": 5, "members": [3], "offset_mean_m": None, "offset_std_m": None, "samples": 0},
    ]


def test_unfinished_missions() -> None:
    pos, states = head_on()
    outcomes = [UavOutcome(1, True, 21.0), UavOutcome(2, False, 99.0)]
    m = compute_metrics(record(pos, states), specs(2), outcomes, scenario="s", seed=0)
    assert m["all_reached"] is False
    assert [u["mission_time_s"] for u in m["uavs"]] == [21.0, None]
    assert [u["reached_goal"] for u in m["uavs"]] == [True, False]


def test_single_uav_has_no_distances() -> None:
    pos = np.zeros((4, 1, 2))
    m = compute_metrics(record(pos, [["FLYING"]] * 4), specs(1), reached(1), scenario="s", seed=0)
    assert m["min_distance_m"] is None
    assert m["min_distance_other_m"] is None
    assert m["uavs"][0]["min_distance_m"] is None


def test_specs_and_outcomes_must_match_the_trajectory() -> None:
    pos, states = head_on(t_len=3)
    traj = record(pos, states)
    with pytest.raises(ValueError, match="uav_specs"):
        compute_metrics(traj, specs(3), reached(2), scenario="s", seed=0)
    with pytest.raises(ValueError, match="outcomes"):
        compute_metrics(traj, specs(2), reached(1), scenario="s", seed=0)
    with pytest.raises(ValueError, match="duplicate"):
        compute_metrics(traj, specs(2) + specs(1), reached(2), scenario="s", seed=0)


def test_spec_from_params() -> None:
    p = BehaviourParams(safety_distance_m=4.0, reaction_distance_m=10.0, flock_range_m=2.5)
    s = UavSpec.from_params(5, 2, p)
    assert (s.id, s.flock, s.safety_distance_m) == (5, 2, 4.0)
    assert (s.desired_flock_distance_m, s.max_flock_distance_m) == (4.5, 7.0)


def random_swarm(n: int, t_len: int, seed: int) -> Trajectory:
    rng = np.random.default_rng(seed)
    pos = np.cumsum(rng.normal(0.0, 0.5, size=(t_len, n, 2)), axis=0) + rng.uniform(
        0, 60, size=(1, n, 2)
    )
    states = [
        [("FLYING" if rng.random() > 0.1 else "AT_START") for _ in range(n)] for _ in range(t_len)
    ]
    return record(pos, states)


def brute_nearest(traj: Trajectory) -> np.ndarray:
    mask = mission_mask(traj)
    pos = traj.positions()
    out = np.full((traj.n_samples, traj.n_uavs), np.nan)
    for t in range(traj.n_samples):
        for a in range(traj.n_uavs):
            ds = [
                float(np.linalg.norm(pos[t, a] - pos[t, b]))
                for b in range(traj.n_uavs)
                if b != a and mask[t, a] and mask[t, b]
            ]
            if ds:
                out[t, a] = min(ds)
    return out


@pytest.mark.parametrize("many", [False, True])
def test_nearest_distances_match_brute_force(many: bool, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(metrics_mod, "_MANY_UAVS", 2 if many else 1000)
    traj = random_swarm(6, 30, seed=1)
    np.testing.assert_allclose(nearest_distances(traj), brute_nearest(traj), atol=1e-9)


def test_many_uav_path_agrees_with_the_exact_path(monkeypatch: pytest.MonkeyPatch) -> None:
    traj = random_swarm(30, 40, seed=2)
    flocks = [k % 4 for k in range(30)]
    args = (traj, specs(30, flocks), reached(30))
    monkeypatch.setattr(metrics_mod, "_MANY_UAVS", 1000)
    exact = compute_metrics(*args, scenario="s", seed=0)
    monkeypatch.setattr(metrics_mod, "_MANY_UAVS", 2)
    fast = compute_metrics(*args, scenario="s", seed=0)
    assert fast["safety_violations"] == exact["safety_violations"] > 0
    for key in ("min_distance_m", "min_distance_other_m", "min_distance_flock_m"):
        assert fast[key] == pytest.approx(exact[key], abs=1e-9)
    for a, b in zip(fast["uavs"], exact["uavs"], strict=True):
        assert a["min_distance_m"] == pytest.approx(b["min_distance_m"], abs=1e-9)
    assert exact["min_distance_m"] == pytest.approx(np.nanmin(brute_nearest(traj)), abs=1e-12)


def test_write_metrics_is_atomic_json(tmp_path: Path) -> None:
    pos, states = head_on()
    m = compute_metrics(record(pos, states), specs(2), reached(2), scenario="ca2", seed=1)
    path = write_metrics(tmp_path / "metrics.json", m)
    assert json.loads(path.read_text()) == json.loads(json.dumps(m))
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
    with pytest.raises(ValueError):
        write_metrics(tmp_path / "metrics.json", {"x": float("nan")})
    assert json.loads(path.read_text())["scenario"] == "ca2"  # the old file survives
    assert [p.name for p in tmp_path.iterdir()] == ["metrics.json"]
