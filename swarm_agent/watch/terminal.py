"""The terminal view of ``base watch``: a ``rich`` table of every UAV heard, the closest
pair and any pair under its limit. May import ``rich`` and ``swarm_agent.watch``."""

from __future__ import annotations

import time

from rich.console import Group, RenderableType
from rich.table import Table
from rich.text import Text

from swarm_agent.watch.view import Snapshot

_STATE_STYLE = {
    "FLYING": "bold green",
    "AT_START": "cyan",
    "PREPARING": "cyan",
    "AT_GOAL": "blue",
    "LANDING": "magenta",
    "DONE": "dim",
    "ALARM": "bold white on red",
}


def _m(x: float | None, fmt: str = "{:.1f}") -> str:
    return "–" if x is None else fmt.format(x)


def render(snap: Snapshot, *, title: str = "swarm-agent base watch") -> RenderableType:
    """The whole screen for one snapshot."""
    clock = time.strftime("%H:%M:%S", time.localtime(snap.time_s))
    origin = (
        "origin: none yet"
        if snap.origin is None
        else f"origin {snap.origin[0]:.6f}, {snap.origin[1]:.6f}, {snap.origin[2]:.1f} m "
        f"({snap.origin_source})"
    )
    head = Text(f"{title}  {clock}  {len(snap.rows)} UAV(s)  {origin}", style="bold")
    t = Table(expand=False, header_style="bold", pad_edge=False)
    for col, justify in (
        ("UAV", "right"),
        ("flock", "right"),
        ("state", "left"),
        ("north m", "right"),
        ("east m", "right"),
        ("alt m", "right"),
        ("speed m/s", "right"),
        ("closest", "right"),
        ("dist m", "right"),
        ("age s", "right"),
        ("loss", "right"),
        ("GPS m", "right"),
        ("alerts", "left"),
    ):
        t.add_column(col, justify=justify)  # type: ignore[arg-type]
    close_ids = {u for p in snap.too_close for u in (p.a, p.b)}
    for r in snap.rows:
        style = "bold red" if r.id in close_ids or r.state == "ALARM" else None
        t.add_row(
            str(r.id),
            str(r.flock),
            Text(r.state, style=_STATE_STYLE.get(r.state, "")),
            f"{r.north_m:.1f}",
            f"{r.east_m:.1f}",
            f"{-r.down_m:.1f}",
            f"{r.speed_mps:.1f}",
            "–" if r.closest_id is None else str(r.closest_id),
            _m(r.closest_m),
            f"{r.age_s:.1f}",
            "–" if r.loss is None else f"{100 * r.loss:.0f} %",
            f"{r.gps_hacc_m:.1f}",
            Text(", ".join(r.alerts), style="red" if r.alerts else ""),
            style=style,
        )
    lines: list[RenderableType] = [head, t]
    if snap.closest is not None:
        c = snap.closest
        lines.append(
            Text(
                f"closest pair: uav {c.a} – uav {c.b}  {c.distance_m:.1f} m "
                f"(limit {c.limit_m:g} m)",
                style="bold red" if c.violating else "bold",
            )
        )
    for p in snap.too_close:
        lines.append(
            Text(
                f"UNDER THE LIMIT: uav {p.a} – uav {p.b}  {p.distance_m:.1f} m < {p.limit_m:g} m",
                style="bold white on red",
            )
        )
    rejected = sum(snap.rejected.values())
    foot = f"frames accepted {snap.accepted}, rejected {rejected}"
    if rejected:
        foot += " (" + ", ".join(f"{k} {v}" for k, v in sorted(snap.rejected.items())) + ")"
    if snap.commands:
        when, cmd, target = snap.commands[-1]
        foot += (
            f"; last command heard: {cmd} to {target or 'all'} at "
            f"{time.strftime('%H:%M:%S', time.localtime(when))}"
        )
    lines.append(Text(foot + ".  Listening only; Ctrl-C quits.", style="dim"))
    return Group(*lines)
