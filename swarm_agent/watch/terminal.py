"""The terminal view of ``base watch``: the closest pair and any pair under its limit on
top, then one line per UAV heard. Lines are formatted to fixed widths and styled as
``rich`` Text (a rich Table measures every cell: ≈ 3 ms a row, too slow for 100 UAVs
at 4 Hz)."""

from __future__ import annotations

import time

from rich.console import Group, RenderableType
from rich.text import Text

from swarm_agent.watch.view import Snapshot, UavRow

_STATE_STYLE = {
    "FLYING": "bold green",
    "AT_START": "cyan",
    "PREPARING": "cyan",
    "AT_GOAL": "blue",
    "LANDING": "magenta",
    "DONE": "dim",
    "ALARM": "bold white on red",
}
#: (title, width) of the columns; the state and the alerts are styled on their own.
COLUMNS: tuple[tuple[str, int], ...] = (
    ("UAV", 5),
    ("flock", 5),
    ("state", 10),
    ("north m", 8),
    ("east m", 8),
    ("alt m", 6),
    ("speed m/s", 9),
    ("closest", 7),
    ("dist m", 7),
    ("age s", 6),
    ("loss", 5),
    ("GPS m", 6),
)


def _header() -> Text:
    parts = [f"{t:<{w}}" if t == "state" else f"{t:>{w}}" for t, w in COLUMNS]
    return Text(" ".join(parts) + "  alerts", style="bold underline")


def _line(r: UavRow, highlight: bool) -> Text:
    def num(x: float | None, w: int, fmt: str = "{:.1f}") -> str:
        text = "–" if x is None else fmt.format(x)
        return f"{'0.0' if text == '-0.0' else text:>{w}}"

    w = dict(COLUMNS)
    line = Text(style="bold red" if highlight else "")
    line.append(f"{r.id:>{w['UAV']}} {r.flock:>{w['flock']}} ")
    line.append(f"{r.state:<{w['state']}}", style=_STATE_STYLE.get(r.state, ""))
    line.append(
        " "
        + " ".join(
            (
                num(r.north_m, w["north m"]),
                num(r.east_m, w["east m"]),
                num(-r.down_m, w["alt m"]),
                num(r.speed_mps, w["speed m/s"]),
                f"{'–' if r.closest_id is None else r.closest_id:>{w['closest']}}",
                num(r.closest_m, w["dist m"]),
                num(r.age_s, w["age s"]),
                num(None if r.loss is None else 100 * r.loss, w["loss"] - 1, "{:.0f}")
                + ("%" if r.loss is not None else " "),
                num(r.gps_hacc_m, w["GPS m"]),
            )
        )
    )
    if r.alerts:
        line.append("  " + ", ".join(r.alerts), style="red")
    return line


#: At most this many pairs under their limit are listed (the closest first).
MAX_PAIRS = 5


def render(
    snap: Snapshot, *, title: str = "swarm-agent base watch", height: int | None = None
) -> RenderableType:
    """The whole screen for one snapshot. When the UAVs do not fit ``height`` lines (the
    terminal's) those with alerts are shown first and the rest are summed up."""
    clock = time.strftime("%H:%M:%S", time.localtime(snap.time_s))
    origin = (
        "origin: none yet"
        if snap.origin is None
        else f"origin {snap.origin[0]:.6f}, {snap.origin[1]:.6f}, {snap.origin[2]:.1f} m "
        f"({snap.origin_source})"
    )
    lines: list[RenderableType] = [
        Text(f"{title}  {clock}  {len(snap.rows)} UAV(s)  {origin}", style="bold")
    ]
    if snap.closest is not None:
        c = snap.closest
        lines.append(
            Text(
                f"closest pair: uav {c.a} – uav {c.b}  {c.distance_m:.1f} m "
                f"(limit {c.limit_m:g} m)",
                style="bold red" if c.violating else "bold",
            )
        )
    for p in snap.too_close[:MAX_PAIRS]:
        lines.append(
            Text(
                f"UNDER THE LIMIT: uav {p.a} – uav {p.b}  {p.distance_m:.1f} m < {p.limit_m:g} m",
                style="bold white on red",
            )
        )
    if len(snap.too_close) > MAX_PAIRS:
        more = len(snap.too_close) - MAX_PAIRS
        lines.append(Text(f"… and {more} more pair(s) under the limit", style="bold red"))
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
    lines.append(_header())
    close_ids = {u for p in snap.too_close for u in (p.a, p.b)}
    rows = list(snap.rows)
    hidden: list[UavRow] = []
    max_rows = None if height is None else height - len(lines) - 1
    if max_rows is not None and len(rows) > max(1, max_rows):
        keep = max(1, max_rows - 1)
        rows.sort(key=lambda r: (not r.alerts, r.id))
        rows, hidden = sorted(rows[:keep], key=lambda r: r.id), rows[keep:]
    for r in rows:
        lines.append(_line(r, r.id in close_ids or r.state == "ALARM"))
    if hidden:
        quiet = all(not r.alerts for r in hidden)
        lines.append(
            Text(
                f"… and {len(hidden)} more UAV(s){' without alerts' if quiet else ''} "
                "(a taller terminal shows them; the web page shows all)",
                style="dim",
            )
        )
    return Group(*lines)
