"""Generate the scenario files of SPEC §9 (and a few beyond it) under scenarios/.

    .venv/bin/python tools/gen_scenarios.py           # (re)write the files
    .venv/bin/python tools/gen_scenarios.py --check   # exit 1 if a file is missing or stale

Every file is validated with ``swarm_agent.config.load_scenario_text`` before it is
written. Geometry (metres, north/east from the origin):

- ca2: head-on, (0,0) ↔ (40,0).
- ca3: circle of radius 10 about the origin, UAVs at bearings 0°, 120°, 240°, each to
  the antipode (20 m through the centre).
- ca4: corners of a 20 m square centred on the origin, each to the opposite corner.
- fl2: starts 15 m apart laterally at (0, ±7.5), common goal (40, 0).
- fl3: starts in a line at (0, -10), (0, 0), (0, 10), common goal (40, 0).
- fca-a: flock of 2 at (0, ±3.5) (the desired distance 7 m apart) → (50, 0);
  one UAV (50, 0) → (0, 0).
- fca-b: flock of 3 in an equilateral triangle of side 7 m, front pair at (0, ±3.5),
  third at (-6.062, 0) → (50, 0); one UAV (50, 0) → (0, 0).
- fca-c: flock 1 at (0, ±3.5) → (50, 0); flock 2 at (50, ±3.5) → (0, 0).
- extra/circle8: 8 UAVs on a circle of radius 20, 45° apart, each to the antipode.
- extra/cross2x2: flock 1 at (-30, ±3.5) → (30, 0) and flock 2 at (±3.5, -30) → (0, 30),
  crossing at right angles over the origin.
- crowds/ (issue 11, dense traffic; every UAV within radio reach of the simulated base
  station at the origin, which sends START — the ``xbee`` model loses every frame
  beyond 100 m, so no start is farther than ``BASE_REACH_M``):
  - random<N>_a<A>_s<k>: N UAVs (10, 30, 50) with random starts and goals in a square
    centred on the origin of N·A m² (A m² per UAV: 1000, 333, 300), starts pairwise
    ≥ 15 m apart, goals pairwise ≥ 15 m apart, each path ≥ 30 m; layout seed k (1..3).
  - circle16_r40, circle32_r80, circle64_r80: N UAVs on a circle, each to the antipode.
  - cross3x3: two flocks of three (triangles of side 7 m) crossing at right angles.
  - flocks3x4_singles6: three flocks of four (squares of side 7 m) 35 m from the
    centre at 0°, 120°, 240°, each through the centre to the antipode, and six single
    UAVs on a 30 m circle between them, each to the antipode.
  - mixed_circle12, mixed_random18_s<k>: UAVs of different operators at 1, 2 and 3 m/s
    (in turn) in one sky, each with its speed's preset reaction distance (5/10/15 m).
  - goal_area6, goal_area4: UAVs from 40 m out, each on its goal's bearing, to goals
    6 m apart (a hexagon of side 6 m; a square of side 6 m). No goal is enclosed by
    others: a UAV hovering at each of them would leave a way in only 3 m from two.
- landing/ (issue 19, a shared landing: every UAV to the goal (0, 0), each setup once with
  ``landing = "goal"`` and once with ``landing = "pads"``):
  - flock<N>: one flock of 3, 5 or 8 from 40 m south (rows of up to three abreast, 7 m
    apart, the desired flock distance; rows 7 m apart).
  - two_flocks: a flock of 3 from 40 m south and a flock of 3 from 40 m east.
  - singles5: five single UAVs on a 40 m circle, 72 deg apart, one to the north.
- relay/random50_200m: 50 UAVs, random starts and goals (each set ≥ 15 m apart) in a
  200 m square centred on the base station — beyond the XBee model's 100 m reach from
  it, so START and LAND reach the far UAVs only through the command relay.
- baselines/: crowd-like setups for the planner comparison of issue #15 (see
  ``baseline_setups``): random traffic (starts and goals drawn in a square centred on
  the origin, all ≥ 15 m apart, one layout seed per file), a circle swap of 16 and mixed
  speeds (1, 2, 3 m/s in one sky, each UAV with its preset reaction distance).

Reaction distance presets 5/10/15 m for 1/2/3 m/s (SPEC §4) are used where the
setup does not vary the reaction distance itself. Duration limit: 4 × the ideal
time of the longest path at cruise speed + 30 s, rounded up to 10 s.
"""

from __future__ import annotations

import argparse
import itertools
import math
import random
import sys
from dataclasses import dataclass, field
from pathlib import Path

from swarm_agent.config import ConfigError, load_scenario_text

ROOT = Path(__file__).resolve().parent.parent
OUT = ROOT / "scenarios"

SPEEDS = (1, 2, 3)
REACTION_PRESET = {1: 5.0, 2: 10.0, 3: 15.0}
FLOCK_RANGES = (2.5, 5.0, 7.5)
WORLD = {"gps": "measured", "packet_loss": "xbee"}

Point = tuple[float, float]


@dataclass
class Uav:
    id: int
    start: Point
    goals: list[Point]
    flock: int = 0
    params: dict[str, float] = field(default_factory=dict)
    """Behaviour keys of this UAV that override the setup's defaults."""


@dataclass
class Setup:
    path: str
    name: str
    description: str
    defaults: dict[str, float | str]
    uavs: list[Uav]
    world: dict[str, str] = field(default_factory=lambda: dict(WORLD))
    landing_s: float = 0.0
    """Extra duration for UAVs that land one after another at a shared goal area."""


def _value(x: float | str) -> str:
    return f'"{x}"' if isinstance(x, str) else _num(x)


def _num(x: float) -> str:
    x = round(x, 3) + 0.0  # also turns -0.0 into 0.0
    return f"{x:.1f}" if x == int(x) else repr(x)


def _point(p: Point) -> str:
    return f"[{_num(p[0])}, {_num(p[1])}]"


def _path_length(uav: Uav) -> float:
    points = [uav.start, *uav.goals]
    return sum(math.dist(a, b) for a, b in itertools.pairwise(points))


#: Goals 6 m apart cannot all be hovered over at once (the crowd guard keeps the safety
#: distance plus GPS 2σ): their UAVs land one after another, each ≈ 20 s (descent 10 s,
#: land detection, the next one's approach), so those scenarios get this much more per UAV.
SHARED_LANDING_S = 20.0


def duration_limit(uavs: list[Uav], speed: float) -> int:
    slowest = max(_path_length(u) / u.params.get("max_speed_mps", speed) for u in uavs)
    return int(math.ceil((4.0 * slowest + 30.0) / 10.0) * 10)


def render(setup: Setup) -> str:
    speed = float(setup.defaults["max_speed_mps"])
    lines = [
        "# Generated by tools/gen_scenarios.py: edit the generator, not this file.",
        f'name = "{setup.name}"',
        f'description = "{setup.description}"',
        f"duration_limit_s = {duration_limit(setup.uavs, speed) + math.ceil(setup.landing_s)}",
        "",
        "[defaults]",
        *(f"{k} = {_value(v)}" for k, v in setup.defaults.items()),
        "",
        "[world]",
        *(f'{k} = "{v}"' for k, v in setup.world.items()),
    ]
    for uav in setup.uavs:
        lines += [
            "",
            "[[uav]]",
            f"id = {uav.id}",
            f"start = {_point(uav.start)}",
            f"goals = [{', '.join(_point(g) for g in uav.goals)}]",
            f"flock = {uav.flock}",
            *(f"{k} = {_num(v)}" for k, v in uav.params.items()),
        ]
    return "\n".join(lines) + "\n"


# ---------------------------------------------------------------------------- geometry


def _circle(n: int, radius: float) -> list[Uav]:
    uavs = []
    for k in range(n):
        a = 2.0 * math.pi * k / n
        start = (radius * math.cos(a), radius * math.sin(a))
        uavs.append(Uav(k + 1, start, [(-start[0], -start[1])]))
    return uavs


def ca2() -> list[Uav]:
    return [Uav(1, (0.0, 0.0), [(40.0, 0.0)]), Uav(2, (40.0, 0.0), [(0.0, 0.0)])]


def ca3() -> list[Uav]:
    return _circle(3, 10.0)


def ca4() -> list[Uav]:
    corners = [(-10.0, -10.0), (-10.0, 10.0), (10.0, 10.0), (10.0, -10.0)]
    return [Uav(i + 1, c, [(-c[0], -c[1])]) for i, c in enumerate(corners)]


def fl2() -> list[Uav]:
    goal = (40.0, 0.0)
    return [Uav(1, (0.0, -7.5), [goal], 1), Uav(2, (0.0, 7.5), [goal], 1)]


def fl3() -> list[Uav]:
    goal = (40.0, 0.0)
    return [Uav(i + 1, (0.0, e), [goal], 1) for i, e in enumerate((-10.0, 0.0, 10.0))]


def _flock_pair(first_id: int, north: float, goal: Point, flock: int) -> list[Uav]:
    return [
        Uav(first_id, (north, -3.5), [goal], flock),
        Uav(first_id + 1, (north, 3.5), [goal], flock),
    ]


def fca_a() -> list[Uav]:
    return [*_flock_pair(1, 0.0, (50.0, 0.0), 1), Uav(3, (50.0, 0.0), [(0.0, 0.0)])]


def fca_b() -> list[Uav]:
    third = Uav(3, (-7.0 * math.sqrt(3.0) / 2.0, 0.0), [(50.0, 0.0)], 1)
    return [*_flock_pair(1, 0.0, (50.0, 0.0), 1), third, Uav(4, (50.0, 0.0), [(0.0, 0.0)])]


def fca_c() -> list[Uav]:
    return [*_flock_pair(1, 0.0, (50.0, 0.0), 1), *_flock_pair(3, 50.0, (0.0, 0.0), 2)]


def cross2x2() -> list[Uav]:
    return [
        Uav(1, (-30.0, -3.5), [(30.0, 0.0)], 1),
        Uav(2, (-30.0, 3.5), [(30.0, 0.0)], 1),
        Uav(3, (-3.5, -30.0), [(0.0, 30.0)], 2),
        Uav(4, (3.5, -30.0), [(0.0, 30.0)], 2),
    ]


# ---------------------------------------------------------------------------- crowds (issue 11)

#: The simulated base station sits at the origin; no UAV starts farther than this from
#: it, so that its START reaches every UAV (``xbee`` loss: 10 % to 60 m, then rising to
#: 100 % at 100 m; START is repeated every 0.5 s until every UAV flies).
BASE_REACH_M = 90.0
#: Random traffic: starts pairwise and goals pairwise at least this far apart.
CROWD_SPACING_M = 15.0
#: Random traffic: no UAV's goal closer than this to its start.
CROWD_MIN_PATH_M = 30.0
#: Random traffic: (UAVs, m² per UAV); three layouts of each.
CROWD_RANDOM = ((10, 1000.0), (30, 1000.0 / 3.0), (50, 300.0))
CROWD_LAYOUTS = (1, 2, 3)


def _spread_points(
    rng: random.Random, n: int, side: float, avoid: list[Point] | None = None
) -> list[Point]:
    """``n`` points uniform in the square of ``side`` about the origin, pairwise at least
    ``CROWD_SPACING_M`` apart (random sequential addition); point k at least
    ``CROWD_MIN_PATH_M`` from ``avoid[k]`` if given. Restarts when it jams."""
    half = side / 2.0
    for _ in range(200):
        out: list[Point] = []
        tries = 0
        while len(out) < n and tries < 20_000:
            tries += 1
            p = (rng.uniform(-half, half), rng.uniform(-half, half))
            if any(math.dist(p, q) < CROWD_SPACING_M for q in out):
                continue
            if avoid is not None and math.dist(p, avoid[len(out)]) < CROWD_MIN_PATH_M:
                continue
            out.append(p)
        if len(out) == n:
            return out
    raise RuntimeError(f"cannot place {n} points {CROWD_SPACING_M} m apart in {side} m")


def random_traffic(n: int, area_per_uav_m2: float, layout: int) -> list[Uav]:
    """N UAVs, random starts and goals in a square of ``n · area_per_uav_m2``."""
    side = math.sqrt(n * area_per_uav_m2)
    rng = random.Random(f"swarm-agent crowds random {n} {area_per_uav_m2:g} {layout}")
    starts = _spread_points(rng, n, side)
    goals = _spread_points(rng, n, side, avoid=starts)
    return [Uav(k + 1, starts[k], [goals[k]]) for k in range(n)]


def _rotate(p: Point, bearing_rad: float) -> Point:
    c, s = math.cos(bearing_rad), math.sin(bearing_rad)
    return (c * p[0] - s * p[1], s * p[0] + c * p[1])


def cross3x3() -> list[Uav]:
    """Two flocks of three (triangles of side 7 m, front pair abreast) crossing at 90°."""
    back = -30.0 - 7.0 * math.sqrt(3.0) / 2.0
    flock1 = [(-30.0, -3.5), (-30.0, 3.5), (back, 0.0)]  # flies north
    uavs = [Uav(k + 1, p, [(30.0, 0.0)], 1) for k, p in enumerate(flock1)]
    uavs += [Uav(k + 4, (p[1], p[0]), [(0.0, 30.0)], 2) for k, p in enumerate(flock1)]
    return uavs  # the second flies east


def flocks3x4_singles6() -> list[Uav]:
    """Three flocks of four (squares of side 7 m) 35 m out at 0°, 120°, 240°, each
    through the centre to the antipode; six singles on a 30 m circle every 60° from 30°
    (between the flocks' paths), each to the antipode."""
    uavs: list[Uav] = []
    square = [(-3.5, -3.5), (-3.5, 3.5), (3.5, -3.5), (3.5, 3.5)]
    for f in range(3):
        a = math.radians(120.0 * f)
        centre = (35.0 * math.cos(a), 35.0 * math.sin(a))
        goal = (-centre[0], -centre[1])
        for corner in square:
            c = _rotate(corner, a)
            uavs.append(Uav(len(uavs) + 1, (centre[0] + c[0], centre[1] + c[1]), [goal], f + 1))
    for k in range(6):
        a = math.radians(30.0 + 60.0 * k)
        start = (30.0 * math.cos(a), 30.0 * math.sin(a))
        uavs.append(Uav(len(uavs) + 1, start, [(-start[0], -start[1])]))
    return uavs


def _operator(uav: Uav, k: int) -> Uav:
    """UAV number ``k`` of the mixed sky flies at 1, 2, 3 m/s in turn, with its preset."""
    v = SPEEDS[k % len(SPEEDS)]
    uav.params = {"max_speed_mps": float(v), "reaction_distance_m": REACTION_PRESET[v]}
    return uav


def mixed_circle12() -> list[Uav]:
    return [_operator(u, k) for k, u in enumerate(_circle(12, 40.0))]


def mixed_random18(layout: int) -> list[Uav]:
    return [_operator(u, k) for k, u in enumerate(random_traffic(18, 10000.0 / 18, layout))]


def goal_area(goals: list[Point]) -> list[Uav]:
    """One UAV per goal, each from 40 m out on its goal's bearing from the centre: they
    converge on the area, every goal reachable from outside (none enclosed by others,
    whose hovering UAVs would block the way in at 3 m)."""
    uavs = []
    for k, g in enumerate(goals):
        a = math.atan2(g[1], g[0])
        uavs.append(Uav(k + 1, (40.0 * math.cos(a), 40.0 * math.sin(a)), [g]))
    return uavs


def _ring(n: int, spacing: float) -> list[Point]:
    """``n`` points on a circle, neighbours ``spacing`` apart."""
    radius = spacing / (2.0 * math.sin(math.pi / n))
    return [
        (radius * math.cos(2.0 * math.pi * k / n), radius * math.sin(2.0 * math.pi * k / n))
        for k in range(n)
    ]


def crowd_setups() -> list[Setup]:
    out: list[Setup] = []
    base = _ca_defaults(2, 10.0)

    def add(
        name: str,
        text: str,
        uavs: list[Uav],
        defaults: dict[str, float] = base,
        landing_s: float = 0.0,
    ) -> None:
        reach = max(math.hypot(*u.start) for u in uavs)
        if reach > BASE_REACH_M:
            raise RuntimeError(f"{name}: a start {reach:.1f} m from the base station")
        out.append(
            Setup(f"crowds/{name}.toml", name, text, dict(defaults), uavs, landing_s=landing_s)
        )

    for n, area in CROWD_RANDOM:
        side = math.sqrt(n * area)
        for layout in CROWD_LAYOUTS:
            add(
                f"random{n}_a{area:.0f}_s{layout}",
                f"{n} UAVs, random starts and goals (each set >= 15 m apart) in a "
                f"{side:.1f} m square ({area:.0f} m2 per UAV), layout {layout}; 2 m/s, "
                "reaction 10 m",
                random_traffic(n, area, layout),
            )
    for n, radius in ((16, 40.0), (32, 80.0), (64, 80.0)):
        add(
            f"circle{n}_r{radius:.0f}",
            f"{n} UAVs on a {radius:.0f} m circle, each to the antipode; 2 m/s, reaction 10 m",
            _circle(n, radius),
        )
    flocks = _flock_defaults(2, 10.0, 5.0)
    add(
        "cross3x3",
        "2 flocks of 3 crossing at right angles; 2 m/s, reaction 10 m, flock range 5 m",
        cross3x3(),
        flocks,
    )
    add(
        "flocks3x4_singles6",
        "3 flocks of 4 crossing at 120 deg and 6 single UAVs across the middle; 2 m/s, "
        "reaction 10 m, flock range 5 m",
        flocks3x4_singles6(),
        flocks,
    )
    add(
        "mixed_circle12",
        "12 UAVs of different operators on a 40 m circle at 1, 2, 3 m/s in turn, each to "
        "the antipode, reaction distance 5/10/15 m by speed",
        mixed_circle12(),
    )
    for layout in (1, 2):
        add(
            f"mixed_random18_s{layout}",
            "18 UAVs of different operators at 1, 2, 3 m/s in turn, random starts and "
            f"goals in a 100 m square, reaction distance 5/10/15 m by speed, layout {layout}",
            mixed_random18(layout),
        )
    add(
        "goal_area6",
        "6 UAVs from a 40 m circle to goals 6 m apart (a hexagon of side 6 m), each from "
        "its goal's side; 2 m/s, reaction 10 m",
        goal_area(_ring(6, 6.0)),
        landing_s=SHARED_LANDING_S * 6,
    )
    add(
        "goal_area4",
        "4 UAVs from a 40 m circle to the corners of a 6 m square, each from its corner's "
        "side; 2 m/s, reaction 10 m",
        goal_area([(-3.0, -3.0), (-3.0, 3.0), (3.0, 3.0), (3.0, -3.0)]),
        landing_s=SHARED_LANDING_S * 4,
    )
    return out


# ---------------------------------------------------------------------------- the grid


def _scatter(rng: random.Random, n: int, half: float, min_sep: float) -> list[Point]:
    points: list[Point] = []
    while len(points) < n:
        p = (round(rng.uniform(-half, half), 1), round(rng.uniform(-half, half), 1))
        if all(math.dist(p, q) >= min_sep for q in points):
            points.append(p)
    return points


def relay_traffic(n: int, side: float, seed: int, min_sep: float = 15.0) -> list[Uav]:
    """``n`` UAVs with random starts and goals in a square of ``side`` metres centred on
    the origin; starts ≥ ``min_sep`` apart, goals too (reproducible for ``seed``)."""
    rng = random.Random(seed)
    starts = _scatter(rng, n, side / 2.0, min_sep)
    goals = _scatter(rng, n, side / 2.0, min_sep)
    return [Uav(k + 1, s, [g]) for k, (s, g) in enumerate(zip(starts, goals, strict=True))]


def _ca_defaults(v: int, r: float) -> dict[str, float]:
    return {
        "max_speed_mps": float(v),
        "reaction_distance_m": r,
        "safety_distance_m": 5.0,
        "comm_period_s": 1.0,
    }


def _flock_defaults(v: int, r: float, fr: float) -> dict[str, float]:
    return {**_ca_defaults(v, r), "min_flock_distance_m": 2.0, "flock_range_m": fr}


def _fr(fr: float) -> str:
    return _num(fr).removesuffix(".0")


def setups() -> list[Setup]:
    out: list[Setup] = []
    ca = {
        "ca2": (ca2, (5.0, 10.0, 15.0), "2 UAVs head-on, 40 m apart, each to the other's start"),
        "ca3": (ca3, (5.0, 10.0), "3 UAVs on a 10 m circle, 120 deg apart, each to the antipode"),
        "ca4": (ca4, (5.0, 10.0), "4 UAVs on the corners of a 20 m square, each to the opposite"),
    }
    for setup, (geometry, reactions, text) in ca.items():
        for v in SPEEDS:
            for r in reactions:
                name = f"{setup}_v{v}_r{_fr(r)}"
                desc = f"{text}; {v} m/s, reaction distance {_fr(r)} m"
                out.append(
                    Setup(f"{setup}/{name}.toml", name, desc, _ca_defaults(v, r), geometry())
                )
    fl = {
        "fl2": (fl2, "2 UAVs start 15 m apart, join and fly to a common goal 40 m ahead"),
        "fl3": (fl3, "3 UAVs start in a line 10 m apart, join and fly to a common goal 40 m ahead"),
    }
    for setup, (geometry, text) in fl.items():
        for v in SPEEDS:
            for fr in FLOCK_RANGES:
                name = f"{setup}_v{v}_f{_fr(fr)}"
                desc = f"{text}; {v} m/s, flock range {_fr(fr)} m"
                defaults = _flock_defaults(v, REACTION_PRESET[v], fr)
                out.append(Setup(f"{setup}/{name}.toml", name, desc, defaults, geometry()))
    fca = {
        "fca-a": (fca_a, "flock of 2 vs 1 UAV head-on"),
        "fca-b": (fca_b, "flock of 3 vs 1 UAV head-on"),
        "fca-c": (fca_c, "2 flocks of 2 head-on"),
    }
    # SPEC §9 evaluates at 2 m/s, flock range 5 m; the dissertation (5.4.4) also flies
    # 1 m/s with range 2.5 m and 3 m/s with range 5 m, all at reaction distance 10 m.
    for setup, (geometry, text) in fca.items():
        for v, fr in ((1, 2.5), (2, 5.0), (3, 5.0)):
            name = f"{setup}_v{v}_r10_f{_fr(fr)}"
            desc = f"{text}; {v} m/s, reaction distance 10 m, flock range {_fr(fr)} m"
            defaults = _flock_defaults(v, 10.0, fr)
            out.append(Setup(f"fca/{name}.toml", name, desc, defaults, geometry()))
    out.append(
        Setup(
            "extra/circle8_v2_r10.toml",
            "circle8_v2_r10",
            "8 UAVs on a 20 m circle, 45 deg apart, each to the antipode; 2 m/s, reaction 10 m",
            _ca_defaults(2, 10.0),
            _circle(8, 20.0),
        )
    )
    out.append(
        Setup(
            "extra/cross2x2_v2_r10_f5.toml",
            "cross2x2_v2_r10_f5",
            "2 flocks of 2 crossing at right angles; 2 m/s, reaction 10 m, flock range 5 m",
            _flock_defaults(2, 10.0, 5.0),
            cross2x2(),
        )
    )
    out.append(
        Setup(
            "relay/random50_200m_v2_r10_s1.toml",
            "random50_200m_v2_r10_s1",
            "50 UAVs, random starts and goals in a 200 m square around the base station "
            "(seed 1); 2 m/s, reaction 10 m",
            _ca_defaults(2, 10.0),
            relay_traffic(50, 200.0, seed=1),
        )
    )
    # Convenience copies at 2 m/s and 10 m (the demo flies scenarios/ca4.toml).
    for setup, geometry in (("ca2", ca2), ("ca4", ca4)):
        text = ca[setup][2]
        desc = f"{text}; 2 m/s, reaction distance 10 m"
        out.append(Setup(f"{setup}.toml", setup, desc, _ca_defaults(2, 10.0), geometry()))
    out.extend(baseline_setups())
    return out + crowd_setups() + landing_setups() + highway_setups()


# ---------------------------------------------------------------------------- landing (issue 19)


def _flock_rows(n: int, back_m: float, flock: int, first_id: int, bearing_deg: float) -> list[Uav]:
    """A flock of ``n`` in rows of up to three abreast, 7 m apart, the front row
    ``back_m`` from the goal (0, 0) on ``bearing_deg``, flying to the goal."""
    offsets: list[Point] = []
    row = 0
    while len(offsets) < n:
        k = min(3, n - len(offsets))
        for j in range(k):
            offsets.append((-back_m - 7.0 * row, 7.0 * (j - (k - 1) / 2.0)))
        row += 1
    a = math.radians(bearing_deg + 180.0)  # offsets are south of the goal (bearing 180)
    return [Uav(first_id + i, _rotate(o, a), [(0.0, 0.0)], flock) for i, o in enumerate(offsets)]


def _variants(
    folder: str,
    shapes: list[tuple[str, str, list[Uav]]],
    defaults: dict[str, float],
    key: str,
    values: tuple[str, ...],
    landing_s_per_uav: float = 0.0,
) -> list[Setup]:
    """Each shape once per value of the behaviour key ``key`` (2 m/s, reaction 10 m,
    flock range 5 m), as ``folder/<shape>_<value>.toml``."""
    out: list[Setup] = []
    for name, text, uavs in shapes:
        for value in values:
            full = f"{name}_{value}"
            out.append(
                Setup(
                    f"{folder}/{full}.toml",
                    full,
                    f"{text}, {key} = {value}; 2 m/s, reaction 10 m, flock range 5 m",
                    {**defaults, key: value},
                    uavs,
                    landing_s=landing_s_per_uav * len(uavs),
                )
            )
    return out


def landing_setups() -> list[Setup]:
    flocks = _flock_defaults(2, 10.0, 5.0)
    shapes: list[tuple[str, str, list[Uav]]] = [
        (
            f"flock{n}",
            f"a flock of {n} from 40 m south to one goal",
            _flock_rows(n, 40.0, 1, 1, 180.0),
        )
        for n in (3, 5, 8)
    ]
    shapes.append(
        (
            "two_flocks",
            "a flock of 3 from 40 m south and a flock of 3 from 40 m east to one goal",
            _flock_rows(3, 40.0, 1, 1, 180.0) + _flock_rows(3, 40.0, 2, 4, 90.0),
        )
    )
    shapes.append(
        (
            "singles5",
            "5 single UAVs from a 40 m circle, 72 deg apart, to one goal at its centre",
            [
                Uav(
                    k + 1,
                    (40.0 * math.cos(2 * math.pi * k / 5), 40.0 * math.sin(2 * math.pi * k / 5)),
                    [(0.0, 0.0)],
                )
                for k in range(5)
            ],
        )
    )
    return _variants("landing", shapes, flocks, "landing", ("goal", "pads"), SHARED_LANDING_S)


# ---------------------------------------------------------------------------- highway (issue 19)


def _highway(n: int, fan_m: float, back_m: float = 60.0, ahead_m: float = 70.0) -> list[Uav]:
    """``n`` UAVs from a staggered column around (0, −``back_m``), 8–9 m apart, east to
    goals ``fan_m`` apart across (north) at ``ahead_m``: their ways share the first
    stretch, then fan out."""
    starts = [(3.0 * ((k % 3) - 1), -back_m - 8.0 * k) for k in range(n)]
    goals = [(fan_m * (k - (n - 1) / 2.0), ahead_m) for k in range(n)]
    order = sorted(range(n), key=lambda k: starts[k][0])  # no way crosses another at the start
    return [Uav(k + 1, starts[k], [goals[order.index(k)]]) for k in range(n)]


def _merge4() -> list[Uav]:
    """Two pairs from two directions (south-west, north-west) to a corridor along the
    east axis: each UAV's first goal is a point on the corridor's centre line, 10 m
    apart in the order they come in, its second goal 100–130 m on, 15 m apart across
    (all within the base station's radio reach at the origin)."""
    starts = [(-45.0, -55.0), (-55.0, -70.0), (45.0, -60.0), (55.0, -75.0)]
    entries = [(0.0, 0.0), (0.0, -20.0), (0.0, -10.0), (0.0, -30.0)]
    goals = [(-22.5, 100.0), (-7.5, 100.0), (7.5, 100.0), (22.5, 100.0)]
    return [Uav(k + 1, starts[k], [entries[k], goals[k]]) for k in range(4)]


def highway_setups() -> list[Setup]:
    """Dynamic flocks (issue 19, point 1): UAVs whose ways share a corridor, each setup
    with ``flocking = "fixed"`` (every UAV alone, the seed's behaviour) and "dynamic"."""
    base = _flock_defaults(2, 10.0, 5.0)
    shapes: list[tuple[str, str, list[Uav]]] = [
        ("fan3", "3 UAVs in a column fanning out to goals 15 m apart", _highway(3, 15.0)),
        ("fan5", "5 UAVs in a column fanning out to goals 12 m apart", _highway(5, 12.0)),
        (
            "column8",
            "8 UAVs in a column to goals 6 m apart (more than one flock may hold)",
            _highway(8, 6.0),
        ),
        (
            "fan4_cross2",
            "4 UAVs in a column fanning out to goals 15 m apart, 2 crossing their corridor",
            [
                *_highway(4, 15.0),
                Uav(5, (-60.0, 10.0), [(60.0, 10.0)]),
                Uav(6, (60.0, 40.0), [(-60.0, 40.0)]),
            ],
        ),
    ]
    shapes.append(
        (
            "merge4",
            "2 UAVs from the south-west and 2 from the north-west onto one corridor (a waypoint "
            "each at its entry), then fanning out to goals 15 m apart",
            _merge4(),
        )
    )
    return _variants("highway", shapes, base, "flocking", ("fixed", "dynamic"))


# ---------------------------------------------------------------------------- baselines


def _baseline_points(rng: random.Random, n: int, side: float, gap: float) -> list[Point]:
    """``n`` points uniform in a ``side`` square centred on the origin, all ≥ ``gap`` apart."""
    points: list[Point] = []
    while len(points) < n:
        p = (rng.uniform(-side / 2, side / 2), rng.uniform(-side / 2, side / 2))
        if all(math.dist(p, q) >= gap for q in points):
            points.append(p)
    return points


def baseline_traffic(n: int, side: float, layout_seed: int, gap: float = 15.0) -> list[Uav]:
    """Starts and goals drawn in the square, every start ≥ gap from every other start,
    every goal from every other goal, and each goal ≥ 2·gap from its own start."""
    rng = random.Random(layout_seed)
    while True:
        starts = _baseline_points(rng, n, side, gap)
        goals = _baseline_points(rng, n, side, gap)
        if all(math.dist(s, g) >= 2 * gap for s, g in zip(starts, goals, strict=True)):
            return [Uav(i + 1, s, [g]) for i, (s, g) in enumerate(zip(starts, goals, strict=True))]


def mixed_speeds(n: int, side: float, layout_seed: int) -> list[Uav]:
    """Random traffic where UAV k flies at 1, 2 or 3 m/s (k mod 3) with its preset reaction."""
    uavs = baseline_traffic(n, side, layout_seed)
    for k, u in enumerate(uavs):
        v = SPEEDS[k % 3]
        u.params = {"max_speed_mps": float(v), "reaction_distance_m": REACTION_PRESET[v]}
    return uavs


def baseline_setups() -> list[Setup]:
    """Crowd-like setups for the planner comparison (scenarios/grids/baselines.toml)."""
    d2 = _ca_defaults(2, 10.0)
    out = [
        Setup(
            f"baselines/random{n}_s{seed}.toml",
            f"random{n}_s{seed}",
            f"{n} UAVs, random starts and goals in a {side:g} m square (all >= 15 m apart,"
            f" layout seed {seed}); 2 m/s, reaction 10 m",
            d2,
            baseline_traffic(n, side, seed),
        )
        for n, side, seed in ((10, 70.0, 1), (10, 70.0, 2), (20, 90.0, 1))
    ]
    out.append(
        Setup(
            "baselines/circle16_v2_r10.toml",
            "circle16_v2_r10",
            "16 UAVs on a 30 m circle, each to the antipode; 2 m/s, reaction 10 m",
            d2,
            _circle(16, 30.0),
        )
    )
    out.append(
        Setup(
            "baselines/mixed12_s1.toml",
            "mixed12_s1",
            "12 UAVs, random starts and goals in an 80 m square, at 1, 2 and 3 m/s (reaction"
            " 5, 10, 15 m)",
            {**d2, "max_speed_mps": 1.0, "reaction_distance_m": 5.0},
            mixed_speeds(12, 80.0, 1),
        )
    )
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only check the files are current")
    parser.add_argument("--out", type=Path, default=OUT, help="scenario directory")
    args = parser.parse_args(argv)
    stale: list[str] = []
    for setup in setups():
        text = render(setup)
        try:
            scenario = load_scenario_text(text, setup.path)
        except ConfigError as exc:
            print(f"generated an invalid scenario:\n{exc}", file=sys.stderr)
            return 1
        for warning in scenario.warnings:
            print(f"warning: {warning}", file=sys.stderr)
        target = args.out / setup.path
        current = target.read_text(encoding="utf-8") if target.exists() else None
        if current == text:
            continue
        if args.check:
            stale.append(setup.path)
            continue
        target.parent.mkdir(parents=True, exist_ok=True)
        target.write_text(text, encoding="utf-8")
        print(f"wrote {target.relative_to(ROOT) if target.is_relative_to(ROOT) else target}")
    if stale:
        print("stale or missing (run tools/gen_scenarios.py):", *stale, sep="\n  ", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
