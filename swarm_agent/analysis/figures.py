"""Figures of one run in the dissertation's style (chapter 5, e.g. figures 5.2, 5.15, 5.20).

More in docs/modules.md."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from matplotlib.axes import Axes
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure

from swarm_agent.analysis.metrics import BoolArray, mission_mask, nearest_distances
from swarm_agent.analysis.trajectory import Trajectory
from swarm_agent.core.params import BehaviourParams

__all__ = [
    "GroupLayout",
    "new_figure",
    "plot_distance",
    "plot_speed",
    "plot_trajectories",
    "render_run",
    "render_summary",
    "save",
]

Goals = Mapping[int, Sequence[Sequence[float]]]

_DPI = 120


def new_figure(width_in: float = 6.4, height_in: float = 4.4) -> tuple[Figure, Axes]:
    """A figure with one axes on an Agg canvas."""
    fig = Figure(figsize=(width_in, height_in), dpi=_DPI, layout="constrained")
    FigureCanvasAgg(fig)
    ax = fig.add_subplot()
    ax.grid(True, alpha=0.3)
    return fig, ax


def save(fig: Figure, path: Path) -> Path:
    """Write a figure as PNG."""
    fig.savefig(path, format="png")
    return path


def _label(uav: int) -> str:
    return f"UAV$_{{{uav}}}$"


def _colour(k: int) -> str:
    return f"C{k % 10}"


def _legend(ax: Axes, n: int) -> None:
    if n <= 12:
        ax.legend(loc="best", fontsize="small")


def _masked(values: np.ndarray, mask: BoolArray) -> np.ndarray:
    return np.where(mask, values, np.nan)


def plot_trajectories(
    ax: Axes, traj: Trajectory, *, mask: BoolArray | None = None, goals: Goals | None = None
) -> None:
    """Top view of every UAV's track (east → x, north → y), start ○ and goal ×."""
    mask = mission_mask(traj) if mask is None else mask
    for k, uav in enumerate(traj.uav_ids):
        rows = np.flatnonzero(mask[:, k])
        if rows.size == 0:
            continue
        c = _colour(k)
        north = traj.north_m[rows, k]
        east = traj.east_m[rows, k]
        ax.plot(east, north, color=c, lw=1.2, label=_label(uav))
        ax.plot(east[0], north[0], "o", color=c, ms=6, mfc="none")
        ends = goals.get(uav) if goals is not None else None
        if ends:
            ge = [g[1] for g in ends]
            gn = [g[0] for g in ends]
            ax.plot(ge, gn, "x", color=c, ms=8, mew=2)
        else:
            ax.plot(east[-1], north[-1], "x", color=c, ms=8, mew=2)
    ax.set_xlabel("East [m]")
    ax.set_ylabel("North [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_title("Trajectories")
    _legend(ax, traj.n_uavs)


def plot_speed(ax: Axes, traj: Trajectory, *, mask: BoolArray | None = None) -> None:
    """Horizontal speed over time per UAV."""
    mask = mission_mask(traj) if mask is None else mask
    speed = _masked(traj.horizontal_speed(), mask)
    for k, uav in enumerate(traj.uav_ids):
        ax.plot(traj.t_s, speed[:, k], color=_colour(k), lw=1.2, label=_label(uav))
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("Velocity [m/s]")
    ax.set_ylim(bottom=0.0)
    ax.set_title("Horizontal velocity")
    _legend(ax, traj.n_uavs)


def plot_distance(
    ax: Axes,
    traj: Trajectory,
    params: BehaviourParams,
    *,
    flocks: bool = False,
    mask: BoolArray | None = None,
) -> None:
    """Distance to the closest UAV over time per UAV, with the zone limits drawn."""
    mask = mission_mask(traj) if mask is None else mask
    nearest = nearest_distances(traj, mask)
    for k, uav in enumerate(traj.uav_ids):
        ax.plot(traj.t_s, nearest[:, k], color=_colour(k), lw=1.2, label=_label(uav))
    limits: list[tuple[float, str, str, str]] = [
        (params.safety_distance_m, "safety distance", "red", "-"),
        (params.avoidance_radius_m, "reaction border", "darkorange", "--"),
    ]
    if flocks:
        limits += [
            (params.min_flock_distance_m, "min. flock distance", "purple", "-."),
            (params.desired_flock_distance_m, "desired flock distance", "green", ":"),
            (params.max_flock_distance_m, "max. flock distance", "olive", "--"),
        ]
    for y, name, colour, style in limits:
        ax.axhline(y, color=colour, ls=style, lw=1.0, label=f"{name} ({y:g} m)")
    ax.set_xlabel("Time [s]")
    ax.set_ylabel("Distance to the closest UAV [m]")
    ax.set_ylim(bottom=0.0)
    ax.set_title("Distance to the closest UAV")
    ax.legend(loc="best", fontsize="x-small")


def render_run(
    out_dir: str | Path,
    traj: Trajectory,
    metrics: Mapping[str, Any],
    params: BehaviourParams,
    *,
    goals: Goals | None = None,
    mask: BoolArray | None = None,
) -> list[Path]:
    """Write trajectories.png, speed.png and distance.png into ``out_dir``.

    ``params`` gives the limits drawn on the distance plot (the scenario's
    defaults); flock limits are drawn when ``metrics["flocks"]`` is not empty.
    ``goals`` maps a UAV id to its goals (north, east); without it the track's
    last point is marked.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    mask = mission_mask(traj) if mask is None else mask
    title = f"{metrics.get('scenario', '')} (seed {metrics.get('seed', '?')})"
    paths = []

    fig, ax = new_figure(5.6, 5.6)
    plot_trajectories(ax, traj, mask=mask, goals=goals)
    fig.suptitle(title, fontsize="medium")
    paths.append(save(fig, out / "trajectories.png"))

    fig, ax = new_figure()
    plot_speed(ax, traj, mask=mask)
    fig.suptitle(title, fontsize="medium")
    paths.append(save(fig, out / "speed.png"))

    fig, ax = new_figure()
    plot_distance(ax, traj, params, flocks=bool(metrics.get("flocks")), mask=mask)
    fig.suptitle(title, fontsize="medium")
    paths.append(save(fig, out / "distance.png"))
    return paths


# --------------------------------------------------------------------------- sweep summaries


class GroupLayout(Protocol):
    """How a group of setups is drawn (``swarm_agent.experiments.sweep.GroupStyle``)."""

    @property
    def name(self) -> str: ...
    @property
    def title(self) -> str: ...
    @property
    def x(self) -> str: ...
    @property
    def series(self) -> str: ...


_AXIS_LABELS = {
    "max_speed_mps": "Max. velocity [m/s]",
    "reaction_distance_m": "Reaction distance",
    "flock_range_m": "Flock range",
    "safety_distance_m": "Safety distance",
    "min_flock_distance_m": "Min. flock distance",
}


def _stat(entry: Mapping[str, Any], key: str) -> tuple[float, float]:
    stat = entry[key]
    mean = stat.get("mean")
    ci = stat.get("ci")
    return (np.nan if mean is None else float(mean)), (0.0 if ci is None else float(ci))


def _numeric_panel(
    ax: Axes,
    entries: Sequence[Mapping[str, Any]],
    layout: GroupLayout,
    key: str,
    ylabel: str,
) -> None:
    """Mean ± CI of ``key`` against ``layout.x``, one series per ``layout.series`` value."""
    series_vals = sorted(
        {e["params"].get(layout.series) for e in entries if layout.series} or {None},
        key=lambda v: (v is None, v),
    )
    xs_all = sorted({float(e["params"].get(layout.x, np.nan)) for e in entries})
    spacing = min(np.diff(xs_all)) if len(xs_all) > 1 else 1.0
    width = 0.12 * spacing
    for k, sv in enumerate(series_vals):
        members = [e for e in entries if not layout.series or e["params"].get(layout.series) == sv]
        members.sort(key=lambda e: float(e["params"].get(layout.x, np.nan)))
        xs = np.array([float(e["params"].get(layout.x, np.nan)) for e in members])
        ys, cis = zip(*(_stat(e, key) for e in members), strict=True) if members else ((), ())
        shift = (k - (len(series_vals) - 1) / 2) * width
        label = None
        if sv is not None:
            label = f"{_AXIS_LABELS.get(layout.series, layout.series)} {sv:g} m"
        ax.errorbar(
            xs + shift,
            ys,
            yerr=cis,
            fmt="o-",
            color=_colour(k),
            capsize=4,
            lw=1.0,
            ms=5,
            label=label,
        )
    ax.set_xticks(xs_all)
    ax.set_xlabel(_AXIS_LABELS.get(layout.x, layout.x))
    ax.set_ylabel(ylabel)
    if len(series_vals) > 1 or series_vals[0] is not None:
        ax.legend(loc="best", fontsize="small")


def _categorical_panel(
    ax: Axes, entries: Sequence[Mapping[str, Any]], key: str, ylabel: str, *, per_uav: bool
) -> None:
    """Bars with CI error bars: one group per setup, one bar per UAV (or one bar)."""
    names = [e["setup"] for e in entries]
    x = np.arange(len(entries))
    if per_uav:
        n_bars = max([len(e["per_uav"]) for e in entries] + [1])
        width = 0.8 / n_bars
        for b in range(n_bars):
            ids = [e["per_uav"][b]["id"] for e in entries if b < len(e["per_uav"])]
            ys, cis, xs = [], [], []
            for k, e in enumerate(entries):
                if b < len(e["per_uav"]):
                    mean, ci = _stat(e["per_uav"][b], key)
                    ys.append(mean)
                    cis.append(ci)
                    xs.append(x[k] + (b - (n_bars - 1) / 2) * width)
            ax.bar(
                xs,
                ys,
                width * 0.9,
                yerr=cis,
                capsize=3,
                color=_colour(b),
                label=_label(ids[0]) if n_bars <= 12 else None,
            )
        if n_bars > 1:
            ax.legend(loc="best", fontsize="small")
    else:
        stats = [_stat(e, key) for e in entries]
        ax.bar(x, [m for m, _ in stats], 0.6, yerr=[c for _, c in stats], capsize=4, color="C0")
    ax.set_xticks(x, names, rotation=20 if len(names) > 4 else 0)
    ax.set_ylabel(ylabel)


def _limit_lines(ax: Axes, entries: Sequence[Mapping[str, Any]], flocks: bool) -> None:
    safety = {e["params"].get("safety_distance_m") for e in entries} - {None}
    for v in sorted(safety):
        ax.axhline(float(v), color="red", lw=1.0, label=f"safety distance ({v:g} m)")
    if flocks:
        mins = {e["params"].get("min_flock_distance_m") for e in entries} - {None}
        for v in sorted(mins):
            ax.axhline(
                float(v), color="purple", ls="-.", lw=1.0, label=f"min. flock distance ({v:g} m)"
            )
    ax.legend(loc="best", fontsize="small")


def render_summary(
    out_dir: str | Path,
    summary: Sequence[Mapping[str, Any]],
    layouts: Mapping[str, GroupLayout],
) -> list[Path]:
    """Summary figures of a sweep, one set per group (figures 5.3, 5.7, 5.11, 5.17, 5.18, 5.23–25).

    ``fig_<group>_time_distance.png``: (a) mission time, (b) minimum distance, mean with
    95 % CI, against the group's x (speed) in series (reaction distance or flock range),
    or per setup and UAV for categorical groups; ``fig_<group>_flock_offset.png`` for
    groups with flocks: (a) flock offset from the desired distance, (b) its std.
    """
    out = Path(out_dir)
    paths: list[Path] = []
    groups: dict[str, list[Mapping[str, Any]]] = {}
    for e in summary:
        groups.setdefault(e["group"], []).append(e)
    for gname, entries in groups.items():
        layout = layouts[gname]
        title = layout.title or gname
        flocks = any(e.get("has_flocks") for e in entries)
        categorical = layout.x == "setup"

        fig = Figure(figsize=(11.0, 4.4), dpi=_DPI, layout="constrained")
        FigureCanvasAgg(fig)
        ax_t, ax_d = fig.subplots(1, 2)
        for ax in (ax_t, ax_d):
            ax.grid(True, alpha=0.3)
        if categorical:
            _categorical_panel(ax_t, entries, "mission_time_s", "Mission time [s]", per_uav=True)
            _categorical_panel(ax_d, entries, "min_distance_m", "Min. distance [m]", per_uav=True)
        else:
            _numeric_panel(ax_t, entries, layout, "mission_time_s", "Mission time [s]")
            _numeric_panel(ax_d, entries, layout, "min_distance_m", "Min. distance [m]")
        _limit_lines(ax_d, entries, flocks)
        ax_d.set_ylim(bottom=0.0)
        ax_t.set_ylim(bottom=0.0)
        ax_t.set_title("(a) Mission time")
        ax_d.set_title("(b) Minimum distance")
        fig.suptitle(f"{title} — mean and 95 % CI", fontsize="medium")
        paths.append(save(fig, out / f"fig_{gname}_time_distance.png"))

        if not flocks:
            continue
        fig = Figure(figsize=(11.0, 4.4), dpi=_DPI, layout="constrained")
        FigureCanvasAgg(fig)
        ax_o, ax_s = fig.subplots(1, 2)
        for ax in (ax_o, ax_s):
            ax.grid(True, alpha=0.3)
        if categorical:
            _categorical_panel(ax_o, entries, "flock_offset_mean_m", "Offset [m]", per_uav=False)
            _categorical_panel(
                ax_s, entries, "flock_offset_std_m", "Std. deviation [m]", per_uav=False
            )
        else:
            _numeric_panel(ax_o, entries, layout, "flock_offset_mean_m", "Offset [m]")
            _numeric_panel(ax_s, entries, layout, "flock_offset_std_m", "Std. deviation [m]")
        ax_o.axhline(0.0, color="black", lw=0.8)
        ax_s.set_ylim(bottom=0.0)
        ax_o.set_title("(a) Offset from the desired flock distance")
        ax_s.set_title("(b) Standard deviation of the flock distance")
        fig.suptitle(f"{title} — mean and 95 % CI", fontsize="medium")
        paths.append(save(fig, out / f"fig_{gname}_flock_offset.png"))
    return paths
