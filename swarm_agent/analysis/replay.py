"""``replay.html``: one self-contained page (plotly.js embedded, so it opens offline)
animating a run, with the swarm's closest distance over time below it.

More in docs/modules.md."""

from __future__ import annotations

import html
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import numpy.typing as npt

from swarm_agent.analysis.metrics import mission_mask, nearest_distances
from swarm_agent.analysis.trajectory import Trajectory
from swarm_agent.core.params import BehaviourParams
from swarm_agent.files import atomic_write_text

#: At most this many animation frames.
MAX_FRAMES = 400
#: At most this many points per UAV in the static path lines.
MAX_PATH_POINTS = 600
#: Seconds of trail behind each UAV in the animation, and its points.
TRAIL_S = 8.0
TRAIL_POINTS = 8
#: At most this many trail points over all frames and UAVs (big swarms: shorter trails).
TRAIL_BUDGET = 200_000
#: At most this many violations are marked (the closest ones).
MAX_MARKED_VIOLATIONS = 200
#: Above this many UAVs the markers carry no id labels (hover shows them).
LABEL_UAVS = 30
#: Milliseconds per frame when playing.
FRAME_MS = 100

STATE_COLOURS: dict[str, str] = {
    "IDLE": "#9e9e9e",
    "PREPARING": "#4fc3f7",
    "AT_START": "#0288d1",
    "FLYING": "#2e7d32",
    "AT_GOAL": "#1565c0",
    "LANDING": "#8e24aa",
    "DONE": "#757575",
    "ALARM": "#d50000",
    "": "#bdbdbd",
}

FloatArray = npt.NDArray[np.float64]


def frame_indices(t_s: FloatArray, max_frames: int = MAX_FRAMES) -> npt.NDArray[np.intp]:
    """Sample indices of the animation frames: evenly spaced, the last sample included."""
    n = len(t_s)
    if n == 0:
        return np.zeros(0, dtype=np.intp)
    step = max(1, math.ceil(n / max_frames))
    idx = np.arange(0, n, step, dtype=np.intp)
    if idx[-1] != n - 1:
        idx = np.append(idx, n - 1)
    return idx


def _r(a: npt.ArrayLike, nd: int = 2) -> list[Any]:
    """A list for JSON: rounded, NaN → null."""
    arr = np.round(np.asarray(a, dtype=float), nd)
    out: list[Any] = arr.tolist()
    if np.isnan(arr).any():
        out = [None if (isinstance(v, float) and math.isnan(v)) else v for v in out]
    return out


def _paths(traj: Trajectory) -> dict[str, Any]:
    """All paths as one grey line (NaN-separated per UAV)."""
    step = max(1, math.ceil(traj.n_samples / MAX_PATH_POINTS))
    xs: list[Any] = []
    ys: list[Any] = []
    for k in range(traj.n_uavs):
        xs += [*_r(traj.east_m[::step, k], 2), None]
        ys += [*_r(traj.north_m[::step, k], 2), None]
    return {
        "type": "scatter",
        "mode": "lines",
        "x": xs,
        "y": ys,
        "name": "paths",
        "line": {"color": "rgba(120,144,156,0.45)", "width": 1},
        "hoverinfo": "skip",
        "xaxis": "x",
        "yaxis": "y",
    }


def write_replay(
    path: Path,
    traj: Trajectory,
    metrics: Mapping[str, Any],
    params: BehaviourParams,
    goals: Mapping[int, Sequence[Sequence[float]]] | None = None,
    *,
    max_frames: int = MAX_FRAMES,
) -> Path:
    """Write ``replay.html`` for ``traj`` (atomically); returns ``path``."""
    page = replay_html(traj, metrics, params, goals, max_frames=max_frames)
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_text(path, page, mode=0o644)


def figure(
    traj: Trajectory,
    metrics: Mapping[str, Any],
    params: BehaviourParams,
    goals: Mapping[int, Sequence[Sequence[float]]] | None = None,
    *,
    max_frames: int = MAX_FRAMES,
) -> dict[str, Any]:
    """The plotly figure (``data``, ``layout``, ``frames``) as plain JSON."""
    t = traj.t_s
    mask = mission_mask(traj)
    closest = _closest_distance(traj, mask)
    finite = closest[np.isfinite(closest)]
    y_max = float(max(finite.max() if finite.size else 0.0, params.avoidance_radius_m) * 1.1)
    frames_at = frame_indices(t, max_frames)
    motion = _Motion.of(traj, len(frames_at), y_max)
    data = _static_traces(traj, metrics, goals, mask, closest)
    first_moving = len(data)
    data += _moving_traces(motion, int(frames_at[0]) if len(frames_at) else 0)
    frames = _frames(motion, frames_at, first_moving)
    layout = _layout(
        _title(traj, metrics), t, y_max, _shapes(metrics, params), [f["name"] for f in frames]
    )
    return {"data": data, "layout": layout, "frames": frames}


def _closest_distance(traj: Trajectory, mask: npt.NDArray[np.bool_]) -> FloatArray:
    """The swarm's closest distance at each sample (NaN where no pair is on a mission)."""
    nearest = nearest_distances(traj, mask)
    have = np.isfinite(nearest).any(axis=1)
    closest = np.full(len(traj.t_s), np.nan)
    closest[have] = np.nanmin(nearest[have], axis=1)
    return closest


class _Marks(NamedTuple):
    """The marked violations: midpoint (east, north), time, distance and hover text."""

    x: list[float]
    y: list[float]
    t: list[float]
    d: list[float]
    text: list[str]


def _violation_marks(
    traj: Trajectory, metrics: Mapping[str, Any], mask: npt.NDArray[np.bool_]
) -> _Marks:
    """Where and when each (of the closest) violating pairs came closest."""
    marks = _Marks([], [], [], [], [])
    t = traj.t_s
    marked = sorted(
        metrics.get("violations", []) or [], key=lambda v: float(v.get("min_distance_m", 0.0))
    )[:MAX_MARKED_VIOLATIONS]
    for v in marked:
        try:
            a, b = (traj.index(int(u)) for u in v["uavs"])
        except (KeyError, ValueError, TypeError):
            continue
        both = mask[:, a] & mask[:, b]
        if not both.any():
            continue
        dn = traj.north_m[:, a] - traj.north_m[:, b]
        de = traj.east_m[:, a] - traj.east_m[:, b]
        dd = traj.down_m[:, a] - traj.down_m[:, b]
        d = np.where(both, np.sqrt(dn * dn + de * de + dd * dd), np.inf)
        k = int(np.argmin(d))
        marks.x.append(float((traj.east_m[k, a] + traj.east_m[k, b]) / 2))
        marks.y.append(float((traj.north_m[k, a] + traj.north_m[k, b]) / 2))
        marks.t.append(float(t[k]))
        marks.d.append(float(d[k]))
        marks.text.append(
            f"{v.get('kind', 'violation')}: uav {v['uavs'][0]} – uav {v['uavs'][1]} "
            f"{d[k]:.2f} m < {float(v.get('limit_m', math.nan)):g} m at {t[k]:.1f} s"
        )
    return marks


def _static_traces(
    traj: Trajectory,
    metrics: Mapping[str, Any],
    goals: Mapping[int, Sequence[Sequence[float]]] | None,
    mask: npt.NDArray[np.bool_],
    closest: FloatArray,
) -> list[dict[str, Any]]:
    """The traces no frame changes: paths, goals, violations, legend, distance curve."""
    marks = _violation_marks(traj, metrics, mask)
    return [
        _paths(traj),
        _goal_trace(goals),
        {
            "type": "scatter",
            "mode": "markers",
            "x": _r(marks.x),
            "y": _r(marks.y),
            "text": marks.text,
            "name": f"violations ({len(metrics.get('violations', []) or [])})",
            "marker": {
                "symbol": "circle-open",
                "size": 22,
                "color": "#d50000",
                "line": {"width": 3},
            },
            "hoverinfo": "text",
        },
        *_state_legend(traj),
        *_distance_traces(traj.t_s, closest, marks),
    ]


def _goal_trace(goals: Mapping[int, Sequence[Sequence[float]]] | None) -> dict[str, Any]:
    """Every UAV's goals as crosses on the map."""
    gx: list[float] = []
    gy: list[float] = []
    gtext: list[str] = []
    for uid, gl in (goals or {}).items():
        for g in gl:
            gx.append(float(g[1]))
            gy.append(float(g[0]))
            gtext.append(f"goal of uav {uid}")
    return {
        "type": "scatter",
        "mode": "markers",
        "x": _r(gx),
        "y": _r(gy),
        "text": gtext,
        "name": "goals",
        "marker": {"symbol": "x-thin-open", "size": 9, "color": "#37474f"},
        "hoverinfo": "text",
    }


def _state_legend(traj: Trajectory) -> list[dict[str, Any]]:
    """Legend entries for the state colours the run shows (the markers take many colours)."""
    present = {traj.state_names[int(c)] for c in np.unique(traj.state_codes)}
    return [
        {
            "type": "scatter",
            "mode": "markers",
            "x": [None],
            "y": [None],
            "name": name,
            "marker": {"color": colour, "size": 10},
            "legendgroup": "states",
        }
        for name, colour in STATE_COLOURS.items()
        if name and name in present
    ]


def _distance_traces(t: FloatArray, closest: FloatArray, marks: _Marks) -> list[dict[str, Any]]:
    """The distance panel: the closest distance over time and the violations on it."""
    return [
        {
            "type": "scatter",
            "mode": "lines",
            "x": _r(t, 2),
            "y": _r(closest, 2),
            "name": "closest distance",
            "line": {"color": "#37474f", "width": 1.5},
            "xaxis": "x2",
            "yaxis": "y2",
            "hovertemplate": "%{x:.1f} s: %{y:.2f} m<extra>closest</extra>",
        },
        {
            "type": "scatter",
            "mode": "markers",
            "x": _r(marks.t),
            "y": _r(marks.d),
            "text": marks.text,
            "name": "violations",
            "showlegend": False,
            "marker": {"symbol": "x", "size": 10, "color": "#d50000"},
            "xaxis": "x2",
            "yaxis": "y2",
            "hoverinfo": "text",
        },
    ]


@dataclass(frozen=True)
class _Motion:
    """What each frame moves: the UAV markers, their trails and the time cursor."""

    traj: Trajectory
    codes: npt.NDArray[np.int_]
    """State numbers (indices into ``STATE_COLOURS``), shape (T, N)."""
    trail_step: int
    trail_points: int
    cursor_top: float

    @classmethod
    def of(cls, traj: Trajectory, n_frames: int, cursor_top: float) -> _Motion:
        """The motion of ``traj`` over ``n_frames`` frames, trails sized to the budget."""
        t = traj.t_s
        n = traj.n_uavs
        period = float(np.median(np.diff(t))) if len(t) > 1 else 0.1
        trail_step = max(1, round(TRAIL_S / TRAIL_POINTS / period))
        # Trails cost points × UAVs × frames: shorten them for big swarms.
        trail_points = max(2, min(TRAIL_POINTS, TRAIL_BUDGET // max(1, n * n_frames)))
        # Marker colours are state numbers on a stepped colour scale: one digit per UAV
        # and frame, where colour strings would dominate the file.
        order = list(STATE_COLOURS)
        lut = np.array([order.index(str(x)) if str(x) in order else 0 for x in traj.state_names])
        codes = lut[traj.state_codes] if n else np.zeros((len(t), 0), dtype=int)
        return cls(traj, codes, trail_step, trail_points, cursor_top)

    def uavs(self, k: int) -> dict[str, Any]:
        """The UAV markers at sample ``k``."""
        return {
            "x": _r(self.traj.east_m[k]),
            "y": _r(self.traj.north_m[k]),
            "marker": {"color": self.codes[k].tolist()},
        }

    def trail(self, k: int) -> dict[str, Any]:
        """The trails (NaN-separated per UAV) ending at sample ``k``."""
        lo = max(0, k - self.trail_step * self.trail_points)
        sl = slice(lo, k + 1, self.trail_step)
        xs: list[Any] = []
        ys: list[Any] = []
        if k > lo:
            ex, ny = self.traj.east_m[sl], self.traj.north_m[sl]
            for j in range(self.traj.n_uavs):
                xs += [*_r(ex[:, j]), None]
                ys += [*_r(ny[:, j]), None]
        return {"x": xs, "y": ys}

    def cursor(self, k: int) -> dict[str, Any]:
        """The distance panel's time cursor at sample ``k``."""
        tk = float(self.traj.t_s[k])
        return {"x": [tk, tk], "y": [0, self.cursor_top]}


def _colour_scale() -> list[list[Any]]:
    """A stepped plotly colour scale: state number ``j`` → ``STATE_COLOURS``' j-th colour."""
    m = len(STATE_COLOURS)
    scale: list[list[Any]] = []
    for j, colour in enumerate(STATE_COLOURS.values()):
        scale += [[j / m, colour], [(j + 1) / m, colour]]
    return scale


def _moving_traces(motion: _Motion, k0: int) -> list[dict[str, Any]]:
    """The trails, UAV markers and time cursor as they stand at sample ``k0``."""
    traj = motion.traj
    any_samples = len(traj.t_s) > 0
    labels = traj.n_uavs <= LABEL_UAVS
    trails = {
        "type": "scatter",
        "mode": "lines",
        "name": "trails",
        "showlegend": False,
        "line": {"color": "rgba(38,50,56,0.5)", "width": 2},
        "hoverinfo": "skip",
        **(motion.trail(k0) if any_samples else {"x": [], "y": []}),
    }
    first: dict[str, Any] = (
        motion.uavs(k0) if any_samples else {"x": [], "y": [], "marker": {"color": []}}
    )
    uavs: dict[str, Any] = {
        "type": "scatter",
        "mode": "markers+text" if labels else "markers",
        "name": "UAVs",
        "uid": "uavs",
        "x": first["x"],
        "y": first["y"],
        "customdata": [str(u) for u in traj.uav_ids],
        "marker": {
            "size": 11 if labels else 7,
            "color": first["marker"]["color"],
            "colorscale": _colour_scale(),
            "cmin": 0,
            "cmax": len(STATE_COLOURS),
            "showscale": False,
        },
        "hovertemplate": "uav %{customdata}<br>%{y:.1f} N, %{x:.1f} E<extra></extra>",
        "showlegend": False,
    }
    if labels:
        uavs["texttemplate"] = "%{customdata}"
        uavs["textposition"] = "top right"
    cursor = {
        "type": "scatter",
        "mode": "lines",
        **(motion.cursor(k0) if any_samples else {"x": [0.0, 0.0], "y": [0, motion.cursor_top]}),
        "name": "now",
        "showlegend": False,
        "line": {"color": "#ff6f00", "width": 2},
        "xaxis": "x2",
        "yaxis": "y2",
        "hoverinfo": "skip",
    }
    return [trails, uavs, cursor]


def _frames(
    motion: _Motion, frames_at: npt.NDArray[np.intp], first_moving: int
) -> list[dict[str, Any]]:
    """One animation frame per sample of ``frames_at``, named by its time, updating the
    three moving traces (at ``first_moving`` and on in ``data``)."""
    t = motion.traj.t_s
    return [
        {
            "name": f"{t[k]:.1f}",
            "traces": [first_moving, first_moving + 1, first_moving + 2],
            "data": [motion.trail(k), motion.uavs(k), motion.cursor(k)],
        }
        for k in (int(i) for i in frames_at)
    ]


def _shapes(metrics: Mapping[str, Any], params: BehaviourParams) -> list[dict[str, Any]]:
    """The distance panel's limit lines: safety distance, and the flock distance if any."""
    lines = [(params.safety_distance_m, "#d50000", "solid")]
    if metrics.get("flocks"):
        lines.append((params.min_flock_distance_m, "#8e24aa", "dashdot"))
    return [
        {
            "type": "line",
            "xref": "x2 domain",
            "yref": "y2",
            "x0": 0,
            "x1": 1,
            "y0": y,
            "y1": y,
            "line": {"color": colour, "width": 1, "dash": dash},
        }
        for y, colour, dash in lines
    ]


def _title(traj: Trajectory, metrics: Mapping[str, Any]) -> str:
    """The figure's title: scenario, seed, swarm size, duration and safety outcome."""
    t = traj.t_s
    title = f"{metrics.get('scenario', '')}"
    if metrics.get("seed") is not None:
        title += f" (seed {metrics['seed']})"
    title += (
        f" — {traj.n_uavs} UAVs, {float(t[-1]) if len(t) else 0:.0f} s; min distance "
        f"{_fmt(metrics.get('min_distance_m'))} m; safety violations "
        f"{metrics.get('safety_violations', 0)}"
    )
    return title


def _layout(
    title: str,
    t: FloatArray,
    y_max: float,
    shapes: list[dict[str, Any]],
    frame_names: list[str],
) -> dict[str, Any]:
    """The map above the distance panel, with the play controls between them."""
    return {
        "title": {"text": html.escape(title), "font": {"size": 14}},
        "height": 860,
        "margin": {"l": 60, "r": 150, "t": 50, "b": 40},
        "xaxis": {"title": {"text": "East [m]"}, "domain": [0, 1], "anchor": "y"},
        "yaxis": {
            "title": {"text": "North [m]"},
            "domain": [0.4, 1.0],
            "scaleanchor": "x",
            "scaleratio": 1,
            "anchor": "x",
        },
        "xaxis2": {
            "title": {"text": "Time [s]"},
            "domain": [0, 1],
            "anchor": "y2",
            "range": [float(t[0]) if len(t) else 0, float(t[-1]) if len(t) else 1],
        },
        "yaxis2": {
            "title": {"text": "closest distance [m]"},
            "domain": [0.0, 0.24],
            "anchor": "x2",
            "range": [0, y_max],
        },
        "shapes": shapes,
        "legend": {"x": 1.02, "y": 1.0, "xanchor": "left"},
        "hovermode": "closest",
        **_controls(frame_names),
    }


def _at_once() -> dict[str, Any]:
    """Animation options that jump to a frame at once (the slider, pause)."""
    return {"frame": {"duration": 0, "redraw": False}, "transition": {"duration": 0}}


def _controls(frame_names: list[str]) -> dict[str, Any]:
    """The layout's play/pause buttons and time slider (one step per frame)."""
    play = {
        "frame": {"duration": FRAME_MS, "redraw": False},
        "transition": {"duration": 0},
        "fromcurrent": True,
        "mode": "immediate",
    }
    return {
        "updatemenus": [
            {
                "type": "buttons",
                "direction": "left",
                "x": 0,
                "y": 0.36,
                "xanchor": "left",
                "yanchor": "top",
                "pad": {"t": 0, "r": 10},
                "buttons": [
                    {"label": "▶ play", "method": "animate", "args": [None, play]},
                    {
                        "label": "❚❚ pause",
                        "method": "animate",
                        "args": [[None], {**_at_once(), "mode": "immediate"}],
                    },
                ],
            }
        ],
        "sliders": [
            {
                "active": 0,
                "x": 0.2,
                "len": 0.8,
                "y": 0.36,
                "yanchor": "top",
                "pad": {"t": 0},
                "currentvalue": {"prefix": "t = ", "suffix": " s"},
                "transition": {"duration": 0},
                "steps": [
                    {
                        "label": name,
                        "method": "animate",
                        "args": [[name], {"mode": "immediate", **_at_once()}],
                    }
                    for name in frame_names
                ],
            }
        ],
    }


def _fmt(x: Any) -> str:
    return "n/a" if not isinstance(x, int | float) else f"{x:.2f}"


def replay_html(
    traj: Trajectory,
    metrics: Mapping[str, Any],
    params: BehaviourParams,
    goals: Mapping[int, Sequence[Sequence[float]]] | None = None,
    *,
    max_frames: int = MAX_FRAMES,
) -> str:
    """The whole page, plotly.js included."""
    from plotly.offline import get_plotlyjs

    fig = figure(traj, metrics, params, goals, max_frames=max_frames)
    # "</" inside a <script> would end it; JSON never needs it unescaped.
    doc = json.dumps(fig, separators=(",", ":"), allow_nan=False).replace("</", "<\\/")
    title = html.escape(str(metrics.get("scenario", "replay")))
    return (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f'<title>{title} — swarm-agent replay</title><link rel="icon" href="data:,">'
        "<style>body{font-family:system-ui,sans-serif;margin:0 8px}</style></head><body>\n"
        f"<script>{get_plotlyjs()}</script>\n"
        '<div id="replay" style="width:100%;max-width:1100px;margin:auto"></div>\n'
        "<script>\n"
        f"const FIG = {doc};\n"
        "window.replayReady = Plotly.newPlot('replay', FIG.data, FIG.layout,"
        " {responsive: true, displaylogo: false})"
        ".then(gd => Plotly.addFrames(gd, FIG.frames)).then(() => {\n"
        # replay.html#t=12.5 opens at that instant (the nearest frame).
        "  const m = /t=([0-9.]+)/.exec(location.hash);\n"
        "  if (m && FIG.frames.length) {\n"
        "    const t = Number(m[1]);\n"
        "    const f = FIG.frames.reduce((a, b) =>"
        " Math.abs(b.name - t) < Math.abs(a.name - t) ? b : a);\n"
        "    return Plotly.animate('replay', [f.name], {mode: 'immediate',"
        " frame: {duration: 0, redraw: false}, transition: {duration: 0}});\n"
        "  }\n"
        "}).then(() => { window.replayLoaded = true; });\n"
        "</script>\n</body></html>\n"
    )
