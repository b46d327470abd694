"""Self-organised landing (issue #19): pads around a shared goal and who takes which."""

from __future__ import annotations

import itertools
import math
import random

import pytest

from swarm_agent.core.landing import (
    MAX_RINGS,
    PAD_SPACING_SHARE,
    AreaMemory,
    area_radius_m,
    areas,
    assign,
    pad_spacing_m,
    pads,
)
from swarm_agent.core.params import BehaviourParams

P = BehaviourParams()


@pytest.mark.parametrize("safety", [1.0, 2.5, 5.0, 8.0])
def test_pads_are_at_least_the_safety_distance_apart(safety: float) -> None:
    p = BehaviourParams(safety_distance_m=safety)
    field = pads((12.0, -3.0), p)
    assert field[0] == (12.0, -3.0)
    assert len(field) == 1 + sum(6 * k for k in range(1, MAX_RINGS + 1))
    closest = min(math.dist(a, b) for a, b in itertools.combinations(field, 2))
    assert PAD_SPACING_SHARE >= 1.0
    assert closest >= safety - 1e-9
    assert closest == pytest.approx(pad_spacing_m(p))


def test_the_first_ring_starts_north_and_turns_clockwise() -> None:
    ring = pads((0.0, 0.0), P)[1:7]
    assert ring[0] == pytest.approx((10.0, 0.0))
    assert ring[1][1] > 0.0  # then towards the east
    assert all(math.hypot(*q) == pytest.approx(10.0) for q in ring)


def test_the_same_assignment_from_any_order_of_known_ids() -> None:
    goal = (30.0, 40.0)
    ids = [4, 9, 2, 7, 5]
    # Each UAV's own view: its id and goal, the others as heard (goals re-decoded a hair off).
    results = {}
    for order in itertools.permutations(ids):
        for me in ids:
            known = {i: (goal[0] + 1e-7 * i, goal[1]) for i in order if i != me}
            a = assign(me, goal, known, P)
            results.setdefault(me, set()).add((round(a.pad[0], 5), round(a.pad[1], 5)))
            assert a.members == (2, 4, 5, 7, 9)
    assert all(len(v) == 1 for v in results.values())
    got = {me: next(iter(v)) for me, v in results.items()}
    assert got[2] == goal  # the lowest id takes the centre
    assert len(set(got.values())) == len(ids)  # distinct pads
    # Every UAV also computes the others' pads as they do themselves.
    view = assign(9, goal, {i: goal for i in ids}, P).pads_by_id
    assert {i: (round(q[0], 5), round(q[1], 5)) for i, q in view.items()} == got


def test_only_uavs_announcing_the_same_area_count() -> None:
    goal = (0.0, 0.0)
    far = (area_radius_m(P) + 5.0, 0.0)
    a = assign(3, goal, {1: far, 2: (2.0, 1.0)}, P)
    assert a.members == (2, 3)
    assert a.centre == (2.0, 1.0)  # the lowest id of the area names its centre
    alone = assign(5, far, {1: goal, 2: (2.0, 1.0)}, P)
    assert alone.members == (5,) and alone.pad == far


def test_a_known_id_keeps_its_pad_after_loss_and_a_late_learner_agrees() -> None:
    goal = (10.0, 10.0)
    radius = area_radius_m(P)
    mem = AreaMemory()
    mem.update([(1, goal), (2, goal), (4, goal)], goal, radius)
    before = assign(3, goal, mem.goals, P)
    # UAV 1 lands and falls silent, 2 is lost for a while: nothing heard of them.
    for _ in range(10):
        mem.update([(4, goal)], goal, radius)
    after = assign(3, goal, mem.goals, P)
    assert after == before
    # A UAV that learns of the others in another order, later, derives the same.
    late = AreaMemory()
    rng = random.Random(1)
    heard = [(4, goal), (2, goal), (1, goal), (3, goal)]
    for _ in range(3):
        rng.shuffle(heard)
        late.update(heard[:2], goal, radius)
    late.update(heard, goal, radius)
    assert (
        assign(5, goal, late.goals, P).pads_by_id
        == assign(5, goal, mem.goals | {3: goal}, P).pads_by_id
    )
    assert assign(5, goal, late.goals, P).pads_by_id[3] == before.pad


def test_more_uavs_than_pads_share_a_pad_behind_a_lower_id() -> None:
    goal = (0.0, 0.0)
    a = assign(9, goal, {i: goal for i in range(1, 9)}, P, rings=1)  # 7 pads, 9 UAVs
    assert a.rank == 8 and a.pad_index == 1 and a.shared_with == 2
    assert a.pad == a.pads_by_id[2]
    assert assign(1, goal, {i: goal for i in range(2, 10)}, P, rings=1).shared_with is None


def test_metric_areas_group_by_the_lowest_id() -> None:
    goals = {5: (0.0, 0.0), 2: (3.0, 0.0), 7: (100.0, 0.0), 8: (101.0, 0.0), 9: (-50.0, 0.0)}
    assert areas(goals, area_radius_m(P)) == [((3.0, 0.0), (2, 5)), ((100.0, 0.0), (7, 8))]


def test_landing_must_be_a_known_name() -> None:
    assert BehaviourParams().landing == "goal"
    with pytest.raises(ValueError, match="'goal', 'pads'"):
        BehaviourParams(landing="ring")
