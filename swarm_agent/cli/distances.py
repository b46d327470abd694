"""``swarm-agent distances``: the reaction and flock distance calculator (SPEC §4).

More in docs/modules.md."""

from __future__ import annotations

import argparse
import json
from typing import Any

from swarm_agent.cli import UsageError
from swarm_agent.core.distances import DistanceBreakdown, DistanceInputError, breakdown

#: Evaluation speeds of the dissertation (chapter 5), m/s.
EVALUATION_SPEEDS_MPS: tuple[float, ...] = (1.0, 2.0, 3.0)

# breakdown() parameter → command-line option, so errors name what the user typed.
_OPTIONS: dict[str, str] = {
    "max_speed_mps": "--max-speed",
    "accel_mps2": "--accel",
    "jerk_mps3": "--jerk",
    "comm_period_s": "--comm-period",
    "gps_hacc_m": "--gps-hacc",
    "min_flock_distance_m": "--min-flock-distance",
}


def register(subparsers: Any) -> None:
    """Add the ``distances`` verb."""
    p = subparsers.add_parser(
        "distances",
        help="reaction and flock distances for a max speed",
        description="Reaction distance (4.12) and flock distances (4.39) for a max speed.",
    )
    p.add_argument("--max-speed", type=float, required=True, help="max speed, m/s")
    p.add_argument("--accel", type=float, default=2.29, help="acceleration limit, m/s² (2.29)")
    p.add_argument("--jerk", type=float, default=2.09, help="jerk limit, m/s³ (2.09)")
    p.add_argument("--comm-period", type=float, default=1.0, help="broadcast period, s (1.0)")
    p.add_argument(
        "--gps-hacc", type=float, default=1.0, help="GPS horizontal accuracy 1σ, m (1.0)"
    )
    p.add_argument(
        "--min-flock-distance", type=float, default=2.0, help="minimum flock distance, m (2.0)"
    )
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """Compute and print the breakdown; UsageError naming the option on bad values."""
    try:
        b = breakdown(
            max_speed_mps=args.max_speed,
            accel_mps2=args.accel,
            jerk_mps3=args.jerk,
            comm_period_s=args.comm_period,
            gps_hacc_m=args.gps_hacc,
            min_flock_distance_m=args.min_flock_distance,
        )
    except DistanceInputError as exc:
        option = _OPTIONS.get(exc.field, exc.field)
        raise UsageError(f"{option}: {exc.reason}") from exc
    if args.json:
        print(json.dumps(b.to_dict(), indent=2))
    else:
        print(breakdown_text(b))
    return 0


def breakdown_text(b: DistanceBreakdown) -> str:
    """A readable, multi-line account of one breakdown."""
    preset = (
        f"{b.preset_reaction_distance_m:.3f} m (evaluation preset)"
        if b.preset_reaction_distance_m is not None
        else "none (presets exist for 1, 2, 3 m/s only)"
    )
    lines = [
        f"max speed                    {b.max_speed_mps:8.3f} m/s",
        f"relative speed (2 × max)     {b.relative_speed_mps:8.3f} m/s",
        f"  limits: accel {b.accel_mps2:g} m/s², jerk {b.jerk_mps3:g} m/s³, "
        f"comm period {b.comm_period_s:g} s, GPS 1σ {b.gps_hacc_m:g} m",
        f"braking at relative speed    {b.braking_distance_m:8.3f} m",
        f"until the next message       {b.next_message_distance_m:8.3f} m",
        f"GPS inaccuracy (2σ)          {b.gps_hacc_2sigma_m:8.3f} m",
        f"reaction distance (4.12)     {b.reaction_distance_m:8.3f} m",
        f"preset reaction distance     {preset}",
        f"flock distances (from the {b.flock_basis} reaction distance):",
        f"  minimum                    {b.min_flock_distance_m:8.3f} m",
        f"  flock range                {b.flock_range_m:8.3f} m",
        f"  desired                    {b.desired_flock_distance_m:8.3f} m",
        f"  maximum                    {b.max_flock_distance_m:8.3f} m",
        f"braking at max speed         {b.own_braking_distance_m:8.3f} m",
    ]
    return "\n".join(lines)


def distance_table_text() -> str:
    """The distance table for the evaluation speeds 1, 2, 3 m/s with the default limits."""
    header = (
        f"{'speed':>7} {'v_rel':>7} {'brake':>7} {'reaction':>9} {'preset':>7} "
        f"{'range':>7} {'desired':>8} {'max':>7}"
    )
    units = f"{'m/s':>7} {'m/s':>7} {'m':>7} {'m':>9} {'m':>7} {'m':>7} {'m':>8} {'m':>7}"
    rows = [header, units]
    for v in EVALUATION_SPEEDS_MPS:
        b = breakdown(v)
        preset = b.preset_reaction_distance_m
        rows.append(
            f"{b.max_speed_mps:7.1f} {b.relative_speed_mps:7.1f} {b.braking_distance_m:7.3f} "
            f"{b.reaction_distance_m:9.3f} {'-' if preset is None else f'{preset:.1f}':>7} "
            f"{b.flock_range_m:7.2f} {b.desired_flock_distance_m:8.2f} "
            f"{b.max_flock_distance_m:7.2f}"
        )
    rows.append(
        "reaction = braking(v_rel) + v_rel × comm period + 2 × GPS 1σ; "
        "flock distances from the preset."
    )
    return "\n".join(rows)
