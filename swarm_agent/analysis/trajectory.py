"""Trajectory recording and the ``trajectory.csv`` file (SPEC §10).

More in docs/modules.md."""

from __future__ import annotations

import math
from collections.abc import Collection, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import numpy.typing as npt

from swarm_agent.files import atomic_write_text

__all__ = [
    "BASE_COLUMNS",
    "EXTRA_COLUMNS",
    "Trajectory",
    "TrajectoryRecorder",
    "read_csv",
    "resample",
    "write_csv",
]

FloatArray = npt.NDArray[np.float64]
IntArray = npt.NDArray[np.int64]

#: The SPEC §10 columns, in this order, first in every file.
BASE_COLUMNS: tuple[str, ...] = (
    "t_s",
    "uav",
    "north_m",
    "east_m",
    "down_m",
    "vn_mps",
    "ve_mps",
    "state",
)
#: Optional extra columns the simulator writes (any other numeric name is allowed too).
EXTRA_COLUMNS: tuple[str, ...] = ("speed_mps", "flock")
#: Extra columns written as integers.
_INT_COLUMNS = frozenset({"flock"})
#: printf formats of the known extra columns (others: ``%.6g``).
_EXTRA_FORMATS = {"speed_mps": "%.3f", "flock": "%d"}
_VALUE_COLUMNS = ("north_m", "east_m", "down_m", "vn_mps", "ve_mps")
#: Rows formatted per write chunk (bounds the memory of the text being built).
_CHUNK_ROWS = 200_000
#: ``resample`` does not interpolate across a gap between samples longer than this, s.
MAX_GAP_S = 1.0
#: Slack of ``resample``'s ends and gaps, s (an instant 1 ns off a sample is on it).
_RESAMPLE_SLACK_S = 1e-9


def resample(
    at: FloatArray, t: FloatArray, values: FloatArray, *, max_gap_s: float = MAX_GAP_S
) -> FloatArray:
    """One track's samples ``values`` (K, C) at increasing times ``t`` (K,), linearly
    interpolated at the instants ``at``: (len(at), C), NaN before the first sample,
    after the last and inside a gap between samples longer than ``max_gap_s``."""
    out = np.full((len(at), values.shape[1]), np.nan)
    if len(t) == 0:
        return out
    if len(t) == 1:
        out[np.abs(at - t[0]) <= _RESAMPLE_SLACK_S] = values[0]
        return out
    inside = (at >= t[0] - _RESAMPLE_SLACK_S) & (at <= t[-1] + _RESAMPLE_SLACK_S)
    hi = np.clip(np.searchsorted(t, at, side="left"), 1, len(t) - 1)
    ok = inside & (t[hi] - t[hi - 1] <= max_gap_s + _RESAMPLE_SLACK_S)
    for c in range(values.shape[1]):
        out[ok, c] = np.interp(at[ok], t, values[:, c])
    return out


@dataclass(frozen=True, eq=False)
class Trajectory:
    """Time-aligned samples of N UAVs at T instants.

    Value arrays have shape ``(T, N)``; column ``k`` belongs to ``uav_ids[k]``. A
    UAV with no sample at some instant (only possible in a file read from disk) has
    NaN values and the empty state name there.
    """

    t_s: FloatArray
    """Sample times, shape (T,), increasing."""
    uav_ids: tuple[int, ...]
    north_m: FloatArray
    east_m: FloatArray
    down_m: FloatArray
    vn_mps: FloatArray
    ve_mps: FloatArray
    state_codes: npt.NDArray[np.int16]
    """Indices into ``state_names``, shape (T, N)."""
    state_names: tuple[str, ...]
    extra: Mapping[str, FloatArray] = field(default_factory=dict)
    """Extra columns by name, each (T, N)."""

    @classmethod
    def from_columns(
        cls,
        t_s: FloatArray,
        uav_ids: Sequence[int],
        cols: Mapping[str, FloatArray],
        state_codes: npt.NDArray[np.int16],
        state_names: Sequence[str],
    ) -> Trajectory:
        """From ``(T, N)`` columns keyed ``n, e, d, vn, ve`` (resampled logs), with the
        horizontal speed as the ``speed_mps`` extra column, as ``swarm-agent sim`` writes."""
        return cls(
            t_s=t_s,
            uav_ids=tuple(uav_ids),
            north_m=cols["n"],
            east_m=cols["e"],
            down_m=cols["d"],
            vn_mps=cols["vn"],
            ve_mps=cols["ve"],
            state_codes=state_codes,
            state_names=tuple(state_names),
            extra={"speed_mps": np.hypot(cols["vn"], cols["ve"])},
        )

    def __post_init__(self) -> None:
        shape = (len(self.t_s), len(self.uav_ids))
        for name in (*_VALUE_COLUMNS, "state_codes"):
            arr = getattr(self, name)
            if arr.shape != shape:
                raise ValueError(f"{name}: expected shape {shape}, got {arr.shape}")
        for name, arr in self.extra.items():
            if arr.shape != shape:
                raise ValueError(f"extra column {name}: expected shape {shape}, got {arr.shape}")
        if len(set(self.uav_ids)) != len(self.uav_ids):
            raise ValueError(f"uav_ids: duplicate ids in {self.uav_ids}")

    @property
    def n_samples(self) -> int:
        """Number of sample instants T."""
        return len(self.t_s)

    @property
    def n_uavs(self) -> int:
        """Number of UAVs N."""
        return len(self.uav_ids)

    def index(self, uav: int) -> int:
        """Column of UAV ``uav``."""
        try:
            return self.uav_ids.index(uav)
        except ValueError:
            raise KeyError(f"UAV {uav} is not in this trajectory {self.uav_ids}") from None

    def positions(self) -> FloatArray:
        """Positions as one (T, N, 3) array (north, east, down)."""
        return np.stack([self.north_m, self.east_m, self.down_m], axis=-1)

    def horizontal_speed(self) -> FloatArray:
        """Horizontal ground speed, (T, N): the ``speed_mps`` column if recorded."""
        if "speed_mps" in self.extra:
            return self.extra["speed_mps"]
        return np.hypot(self.vn_mps, self.ve_mps)

    def states(self) -> npt.NDArray[np.object_]:
        """State names as a (T, N) object array."""
        return np.asarray(self.state_names, dtype=object)[self.state_codes]

    def in_states(self, names: Collection[str]) -> npt.NDArray[np.bool_]:
        """Boolean (T, N) mask: the UAV's state is one of ``names``."""
        wanted = [i for i, s in enumerate(self.state_names) if s in names]
        return np.isin(self.state_codes, wanted)


class TrajectoryRecorder:
    """Collects time-aligned samples of a fixed set of UAVs.

    Call ``record`` once per sample instant with one value per UAV (in ``uav_ids``
    order). ``due(t)`` tells when the next sample is due for a ``period_s`` sampling
    rate (default 10 Hz; SPEC §10 asks for at least 5 Hz).
    """

    def __init__(
        self,
        uav_ids: Sequence[int],
        *,
        extra_columns: Sequence[str] = (),
        period_s: float = 0.1,
    ) -> None:
        ids = tuple(int(u) for u in uav_ids)
        if not ids:
            raise ValueError("uav_ids: at least one UAV is needed")
        if len(set(ids)) != len(ids):
            raise ValueError(f"uav_ids: duplicate ids in {ids}")
        if not 0.0 < period_s <= 0.2:
            raise ValueError(f"period_s: must be in (0, 0.2] (≥ 5 Hz), got {period_s!r}")
        clash = set(extra_columns) & set(BASE_COLUMNS)
        if clash or len(set(extra_columns)) != len(extra_columns):
            raise ValueError(f"extra_columns: duplicate or reserved names in {extra_columns}")
        self.uav_ids = ids
        self.extra_columns = tuple(extra_columns)
        self.period_s = period_s
        n = len(ids)
        self._n = 0
        self._cap = 256
        self._t = np.empty(self._cap)
        self._values = {c: np.empty((self._cap, n)) for c in (*_VALUE_COLUMNS, *extra_columns)}
        self._codes = np.empty((self._cap, n), dtype=np.int16)
        self._state_index: dict[str, int] = {}
        self._next_due = -math.inf

    def __len__(self) -> int:
        return self._n

    def due(self, t_s: float) -> bool:
        """True when a sample is due at ``t_s`` (tolerant to float round-off)."""
        return t_s >= self._next_due - 1e-9

    def record(
        self,
        t_s: float,
        *,
        north_m: Iterable[float],
        east_m: Iterable[float],
        down_m: Iterable[float],
        vn_mps: Iterable[float],
        ve_mps: Iterable[float],
        state: Iterable[str],
        **extra: Iterable[float],
    ) -> None:
        """Append one sample instant: one value per UAV for every column."""
        if self._n and t_s <= self._t[self._n - 1]:
            raise ValueError(
                f"t_s: samples must be recorded in increasing time order "
                f"({t_s} after {self._t[self._n - 1]})"
            )
        if set(extra) != set(self.extra_columns):
            raise ValueError(
                f"extra columns: expected {sorted(self.extra_columns)}, got {sorted(extra)}"
            )
        if self._n == self._cap:
            self._grow()
        n = len(self.uav_ids)
        row = self._n
        given = {
            "north_m": north_m,
            "east_m": east_m,
            "down_m": down_m,
            "vn_mps": vn_mps,
            "ve_mps": ve_mps,
            **extra,
        }
        for name, values in given.items():
            arr = np.asarray(values if isinstance(values, np.ndarray) else list(values), float)
            if arr.shape != (n,):
                raise ValueError(f"{name}: expected {n} values (one per UAV), got {arr.shape}")
            self._values[name][row] = arr
        states = list(state)
        if len(states) != n:
            raise ValueError(f"state: expected {n} values (one per UAV), got {len(states)}")
        codes = self._codes[row]
        for k, s in enumerate(states):
            code = self._state_index.get(s)
            if code is None:
                if not s or "," in s or "\n" in s or s != s.strip():
                    raise ValueError(f"state: invalid state name {s!r}")
                code = self._state_index[s] = len(self._state_index)
            codes[k] = code
        self._t[row] = t_s
        self._n += 1
        self._next_due = t_s + self.period_s

    def _grow(self) -> None:
        self._cap *= 2
        self._t = np.resize(self._t, self._cap)
        for name, arr in self._values.items():
            grown = np.empty((self._cap, arr.shape[1]))
            grown[: self._n] = arr[: self._n]
            self._values[name] = grown
        codes = np.empty((self._cap, self._codes.shape[1]), dtype=np.int16)
        codes[: self._n] = self._codes[: self._n]
        self._codes = codes

    def trajectory(self) -> Trajectory:
        """The samples so far as a Trajectory (copies)."""
        n = self._n
        v = {name: arr[:n].copy() for name, arr in self._values.items()}
        return Trajectory(
            t_s=self._t[:n].copy(),
            uav_ids=self.uav_ids,
            north_m=v["north_m"],
            east_m=v["east_m"],
            down_m=v["down_m"],
            vn_mps=v["vn_mps"],
            ve_mps=v["ve_mps"],
            state_codes=self._codes[:n].copy(),
            state_names=tuple(self._state_index),
            extra={c: v[c] for c in self.extra_columns},
        )

    def write_csv(self, path: str | Path) -> Path:
        """Write ``trajectory.csv`` atomically; returns the path."""
        return write_csv(path, self.trajectory())


def write_csv(path: str | Path, traj: Trajectory) -> Path:
    """Write a trajectory as CSV atomically (temp file in the same dir + ``os.replace``)."""
    path = Path(path)
    extras = tuple(traj.extra)
    header = ",".join((*BASE_COLUMNS, *extras)) + "\n"
    fmt = "%.3f,%d,%.3f,%.3f,%.3f,%.3f,%.3f,%s"
    for name in extras:
        fmt += "," + _EXTRA_FORMATS.get(name, "%.6g")
    n = traj.n_uavs
    names = np.asarray(traj.state_names or ("",), dtype=object)
    ids = np.asarray(traj.uav_ids, dtype=np.int64)
    steps_per_chunk = max(1, _CHUNK_ROWS // max(n, 1))

    def chunks() -> Iterable[str]:
        yield header
        for a in range(0, traj.n_samples, steps_per_chunk):
            b = min(traj.n_samples, a + steps_per_chunk)
            m = b - a
            cols: list[Sequence[object]] = [
                np.repeat(traj.t_s[a:b], n).tolist(),
                np.tile(ids, m).tolist(),
            ]
            for name in _VALUE_COLUMNS:
                cols.append(getattr(traj, name)[a:b].ravel().tolist())
            cols.append(names[traj.state_codes[a:b].ravel()].tolist())
            for name in extras:
                vals = traj.extra[name][a:b].ravel()
                if name in _INT_COLUMNS:
                    cols.append(np.nan_to_num(vals).astype(np.int64).tolist())
                else:
                    cols.append(vals.tolist())
            yield "".join([fmt % row + "\n" for row in zip(*cols, strict=True)])

    atomic_write_text(path, chunks())
    return path


def read_csv(path: str | Path) -> Trajectory:
    """Read a ``trajectory.csv`` (any row order; missing samples become NaN / empty state)."""
    path = Path(path)
    with path.open(encoding="utf-8") as fh:
        header_line = fh.readline()
    header = [h.strip() for h in header_line.strip().split(",")]
    missing = [c for c in BASE_COLUMNS if c not in header]
    if missing:
        raise ValueError(f"{path}: missing column(s) {', '.join(missing)} in header {header}")
    if len(set(header)) != len(header):
        raise ValueError(f"{path}: duplicate column names in header {header}")
    col = {name: i for i, name in enumerate(header)}
    numeric = [c for c in header if c != "state"]
    try:
        data = np.loadtxt(
            path,
            delimiter=",",
            skiprows=1,
            usecols=[col[c] for c in numeric],
            ndmin=2,
            dtype=np.float64,
        )
        state_col = np.loadtxt(
            path, delimiter=",", skiprows=1, usecols=[col["state"]], dtype=str, ndmin=1
        )
    except ValueError as exc:
        raise ValueError(f"{path}: malformed trajectory CSV: {exc}") from None
    values = {c: data[:, i] for i, c in enumerate(numeric)} if data.size else {}
    if not values:
        empty = np.empty((0, 0))
        return Trajectory(
            t_s=np.empty(0),
            uav_ids=(),
            north_m=empty,
            east_m=empty,
            down_m=empty,
            vn_mps=empty,
            ve_mps=empty,
            state_codes=np.empty((0, 0), dtype=np.int16),
            state_names=(),
        )
    uav_raw = values["uav"]
    if not np.all(uav_raw == np.round(uav_raw)):
        raise ValueError(f"{path}: column uav must hold integer ids")
    times, t_idx = np.unique(values["t_s"], return_inverse=True)
    ids, u_idx = np.unique(uav_raw.astype(np.int64), return_inverse=True)
    if len(np.unique(t_idx * len(ids) + u_idx)) != len(t_idx):
        raise ValueError(f"{path}: more than one row for the same (t_s, uav)")
    # Keep the order in which UAVs first appear (the recorder's order), not sorted order.
    first_seen = np.argsort(np.unique(u_idx, return_index=True)[1])
    rank = np.empty_like(first_seen)
    rank[first_seen] = np.arange(len(first_seen))
    u_idx = rank[u_idx]
    ids = ids[first_seen]
    shape = (len(times), len(ids))

    def pivot(v: FloatArray) -> FloatArray:
        out = np.full(shape, np.nan)
        out[t_idx, u_idx] = v
        return out

    state_names_arr, s_idx = np.unique(state_col, return_inverse=True)
    state_names = [*(str(s) for s in state_names_arr)]
    codes = np.full(shape, len(state_names), dtype=np.int16)
    codes[t_idx, u_idx] = s_idx
    if np.any(codes == len(state_names)):
        state_names.append("")
    extras = [c for c in numeric if c not in BASE_COLUMNS]
    return Trajectory(
        t_s=times,
        uav_ids=tuple(int(i) for i in ids),
        north_m=pivot(values["north_m"]),
        east_m=pivot(values["east_m"]),
        down_m=pivot(values["down_m"]),
        vn_mps=pivot(values["vn_mps"]),
        ve_mps=pivot(values["ve_mps"]),
        state_codes=codes,
        state_names=tuple(state_names),
        extra={c: pivot(values[c]) for c in extras},
    )
