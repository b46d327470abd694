"""Parameter sweeps: many scenario runs in a process pool, with a resumable run log.

Grid file (TOML). Paths are relative to the grid file::

    name = "chapter5"
    repeat = 30                  # optional default for --repeat
    seed_base = 0                # optional default for --seed-base

    [[setup]]                    # one setup = one scenario file (+ overrides)
    scenario = "../ca2/ca2_v2_r10.toml"
    name = "ca2_v2_r10"          # optional; default: the scenario file's stem
    group = "ca2"                # optional; default: the scenario file's directory name
    overrides = { max_speed_mps = 2.0 }   # optional, see below

    [[setup]]                    # several files at once (glob patterns allowed);
    scenarios = ["../ca3/*.toml"]   # each becomes a setup named by its stem

    [[product]]                  # one setup per combination of the `vary` values
    scenario = "../ca2/ca2_v2_r10.toml"
    name = "ca2_v{max_speed_mps:g}_r{reaction_distance_m:g}"   # str.format template
    group = "ca2"
    vary = { max_speed_mps = [1, 2, 3], reaction_distance_m = [5, 10, 15] }
    overrides = { comm_period_s = 1.0 }   # optional, applied to every combination

    [[group]]                    # optional: how a group's summary figures look
    name = "ca2"
    title = "Collision avoidance with 2 UAVs"
    x = "max_speed_mps"          # a behaviour key, or "setup" (one category per setup)
    series = "reaction_distance_m"   # a behaviour key or "" (no series)

Overrides: a plain key (a behaviour key such as ``max_speed_mps``, or ``planner``, so
``vary = { planner = ["force-torque", "orca", "potential-field"] }`` compares the
planners on one scenario: scenarios/grids/baselines.toml) is set in the
scenario's ``[defaults]`` and in every ``[[uav]]`` table that sets it, so the whole
setup flies with that value; ``name`` and ``duration_limit_s`` are top-level keys; a
dotted key (``world.packet_loss``) is a path into the scenario. A setup with
overrides runs a derived scenario file written to ``OUT/scenarios/<setup>.toml``. In a
``name`` template the fields are the varied keys' last path components and ``stem``.

Without a ``[[group]]`` table a group is drawn against ``max_speed_mps`` when its
setups differ in speed (else one category per setup), in series of whichever of
``flock_range_m`` (groups with flocks) or ``reaction_distance_m`` varies.

Runs: every setup is flown with seeds ``seed_base … seed_base + repeat − 1`` (the
same seeds for every setup). Each finished run appends one row to ``OUT/runs.csv``
(``RUN_COLUMNS``) with one ``write`` of a whole line; a sweep started again on the
same ``OUT`` skips the (setup, seed) pairs already there, retries runs that failed
and drops a torn last line. ``OUT/sweep.json`` records the setups and groups;
``OUT/summary.csv``, ``OUT/summary.json`` and the ``OUT/fig_*.png`` summary figures
are rebuilt from ``runs.csv`` at the end (and by ``swarm-agent report``).

Summary per setup (mean and 95 % Student-t CI over runs): mission time (per run the
mean over its UAVs, only runs where every UAV reached its goal), minimum distance
(all, other, flock), flock offset mean and std (per run the mean over its flocks),
the share of runs with safety violations and of unfinished runs, and per UAV its
mission time and minimum distance. For crowds (issue 11) also: pairs under the safety
distance per run (``safety_pairs_per_run``; flock members under the minimum flock
distance: ``flock_pairs_per_run``) and their maximum over runs, the closest approach
over all runs (``closest_m``, ``closest_other_m``), the share of runs in which every UAV
reached its goal (``all_reached_share``), the mission time against the ideal
``d/v + v/a`` (``time_ratio``: per run the mean over the UAVs that arrived;
``time_ratio_max``: the worst UAV of any run), and the shared radio channel's busy share
and the share of frame copies lost to collisions. ``airborne_*``: the same pair counts
and closest approaches over every instant both UAVs are in the air (take-off, hovering
and landing included: ``metrics.json`` ``airborne``), the figures safety claims use.
"""

from __future__ import annotations

import csv
import glob
import io
import itertools
import json
import math
import os
import re
import tempfile
import time
import tomllib
import traceback
from collections.abc import Callable, Iterable, Mapping, Sequence
from concurrent.futures import Future, ProcessPoolExecutor, as_completed
from contextlib import ExitStack
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm_agent.config.toml_out import dump_toml
from swarm_agent.core.params import BEHAVIOUR_KEYS, BehaviourParams
from swarm_agent.sim.stats import mean_ci

__all__ = [
    "RUN_COLUMNS",
    "Grid",
    "GridError",
    "GroupStyle",
    "Runner",
    "Setup",
    "SweepResult",
    "default_group_style",
    "default_runner",
    "load_grid",
    "metrics_to_row",
    "read_runs",
    "run_sweep",
    "summarise",
    "toml_dumps",
    "write_report",
]

#: run_scenario_file(path, seed, out_dir, figures) -> metrics dict (SPEC §10).
Runner = Callable[[Path, int, "Path | None", bool], Mapping[str, Any]]

#: Columns of runs.csv, in order.
RUN_COLUMNS: tuple[str, ...] = (
    "setup",
    "group",
    "scenario",
    "seed",
    "status",
    "error",
    "all_reached",
    "min_distance_m",
    "min_distance_other_m",
    "min_distance_flock_m",
    "safety_violations",
    "mission_time_mean_s",
    "mission_time_max_s",
    "path_length_mean_m",
    "flock_offset_mean_m",
    "flock_offset_std_m",
    "max_speed_mps",
    "reaction_distance_m",
    "flock_range_m",
    "wall_s",
    "uavs_json",
    "flocks_json",
    # Issue 11 (appended, so older runs.csv files still read, with these cells empty):
    "safety_pairs",
    "flock_pairs",
    "time_ratio_mean",
    "time_ratio_max",
    "channel_busy_share",
    "lost_collision_share",
    # Distances over every instant both UAVs are airborne (metrics.json "airborne").
    "airborne_pairs",
    "airborne_min_m",
    "airborne_min_other_m",
)
#: Columns older versions wrote (a runs.csv whose header is RUN_COLUMNS cut after one of
#: these reads, the rest empty).
_OLD_RUN_COLUMNS = RUN_COLUMNS[: RUN_COLUMNS.index("flocks_json") + 1]
_OLD_HEADER_ENDS = ("flocks_json", "lost_collision_share")
_FLOAT_COLUMNS = frozenset(
    {
        "min_distance_m",
        "min_distance_other_m",
        "min_distance_flock_m",
        "mission_time_mean_s",
        "mission_time_max_s",
        "path_length_mean_m",
        "flock_offset_mean_m",
        "flock_offset_std_m",
        "max_speed_mps",
        "reaction_distance_m",
        "flock_range_m",
        "wall_s",
        "time_ratio_mean",
        "time_ratio_max",
        "channel_busy_share",
        "lost_collision_share",
        "airborne_min_m",
        "airborne_min_other_m",
    }
)
_INT_COLUMNS = frozenset(
    {"seed", "safety_violations", "safety_pairs", "flock_pairs", "airborne_pairs"}
)
_BOOL_COLUMNS = frozenset({"all_reached"})
_JSON_COLUMNS = frozenset({"uavs_json", "flocks_json"})
#: Scenario parameters recorded per setup (for the summary axes and limit lines).
_SETUP_PARAMS = (
    "max_speed_mps",
    "reaction_distance_m",
    "flock_range_m",
    "safety_distance_m",
    "min_flock_distance_m",
)
_TOP_LEVEL_SCENARIO_KEYS = frozenset({"name", "duration_limit_s"})
_NAME_RE = re.compile(r"^[A-Za-z0-9_.+-]+$")


class GridError(ValueError):
    """A grid file (or a scenario it names, or an output directory) is unusable."""


@dataclass(frozen=True)
class Setup:
    """One scenario configuration of a sweep, flown ``repeat`` times."""

    name: str
    group: str
    scenario: Path
    """The scenario file named in the grid (resolved)."""
    scenario_ref: str
    """The scenario file as written in the grid."""
    overrides: Mapping[str, Any] = field(default_factory=dict)
    params: Mapping[str, float] = field(default_factory=dict)
    """Effective scenario defaults of ``_SETUP_PARAMS`` (after overrides)."""
    n_uavs: int = 0
    has_flocks: bool = False

    def to_dict(self) -> dict[str, Any]:
        """JSON form (for sweep.json)."""
        return {
            "name": self.name,
            "group": self.group,
            "scenario": str(self.scenario),
            "scenario_ref": self.scenario_ref,
            "overrides": dict(self.overrides),
            "params": dict(self.params),
            "n_uavs": self.n_uavs,
            "has_flocks": self.has_flocks,
        }

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> Setup:
        """Inverse of ``to_dict``."""
        return cls(
            name=str(data["name"]),
            group=str(data["group"]),
            scenario=Path(data["scenario"]),
            scenario_ref=str(data.get("scenario_ref", data["scenario"])),
            overrides=dict(data.get("overrides", {})),
            params={k: float(v) for k, v in dict(data.get("params", {})).items()},
            n_uavs=int(data.get("n_uavs", 0)),
            has_flocks=bool(data.get("has_flocks", False)),
        )


@dataclass(frozen=True)
class GroupStyle:
    """How the summary figures of a group of setups are drawn."""

    name: str
    title: str = ""
    x: str = "max_speed_mps"
    """A behaviour key, or ``"setup"`` for one category per setup."""
    series: str = ""
    """A behaviour key whose values give one series each, or "" for one series."""

    def to_dict(self) -> dict[str, str]:
        """JSON form (for sweep.json)."""
        return {"name": self.name, "title": self.title, "x": self.x, "series": self.series}


@dataclass(frozen=True)
class Grid:
    """A parsed grid file."""

    name: str
    path: Path
    setups: tuple[Setup, ...]
    groups: Mapping[str, GroupStyle]
    repeat: int | None = None
    seed_base: int | None = None


@dataclass(frozen=True)
class SweepResult:
    """What a sweep did."""

    out_dir: Path
    ran: int
    """Runs executed now."""
    skipped: int
    """Runs already in runs.csv (resumed)."""
    failed: int
    """Runs executed now that raised."""
    summary: list[dict[str, Any]]


# --------------------------------------------------------------------------- grid


def _load_toml(path: Path, what: str) -> dict[str, Any]:
    try:
        with path.open("rb") as fh:
            return tomllib.load(fh)
    except FileNotFoundError:
        raise GridError(f"{what} {path}: file not found") from None
    except IsADirectoryError:
        raise GridError(f"{what} {path}: is a directory, not a file") from None
    except OSError as exc:
        raise GridError(f"{what} {path}: cannot read: {exc.strerror}") from None
    except UnicodeDecodeError:
        raise GridError(f"{what} {path}: not a UTF-8 text file") from None
    except tomllib.TOMLDecodeError as exc:
        raise GridError(f"{what} {path}: invalid TOML: {exc}") from None


def _check_keys(table: Mapping[str, Any], allowed: Iterable[str], where: str) -> None:
    unknown = sorted(set(table) - set(allowed))
    if unknown:
        raise GridError(
            f"{where}: unknown key(s) {', '.join(unknown)} (allowed: {', '.join(sorted(allowed))})"
        )


def _apply_overrides(scenario: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
    """A deep copy of ``scenario`` with ``overrides`` applied (semantics in the module doc)."""
    data: dict[str, Any] = json.loads(json.dumps(scenario))
    for key, value in overrides.items():
        if "." in key:
            *path, last = key.split(".")
            node = data
            for part in path:
                child = node.setdefault(part, {})
                if not isinstance(child, dict):
                    raise GridError(f"override {key}: {part} is not a table in the scenario")
                node = child
            node[last] = value
        elif key in _TOP_LEVEL_SCENARIO_KEYS:
            data[key] = value
        else:
            data.setdefault("defaults", {})[key] = value
            for uav in data.get("uav", []):
                if isinstance(uav, dict) and key in uav:
                    uav[key] = value
    return data


def _scenario_facts(data: Mapping[str, Any], where: str) -> tuple[dict[str, float], int, bool]:
    defaults = data.get("defaults", {})
    if not isinstance(defaults, dict):
        raise GridError(f"{where}: [defaults] must be a table")
    known = {k: v for k, v in defaults.items() if k in BEHAVIOUR_KEYS}
    try:
        params = BehaviourParams(**known)
    except (TypeError, ValueError) as exc:
        raise GridError(f"{where}: [defaults]: {exc}") from None
    facts = {
        "max_speed_mps": params.max_speed_mps,
        "reaction_distance_m": params.reaction_distance_m,
        "flock_range_m": params.flock_range,
        "safety_distance_m": params.safety_distance_m,
        "min_flock_distance_m": params.min_flock_distance_m,
    }
    uavs = data.get("uav", [])
    if not isinstance(uavs, list):
        raise GridError(f"{where}: uav must be an array of tables ([[uav]])")
    has_flocks = any(isinstance(u, dict) and u.get("flock", 0) not in (0, None) for u in uavs)
    return facts, len(uavs), has_flocks


def _make_setup(
    scenario_path: Path,
    ref: str,
    name: str | None,
    group: str | None,
    overrides: Mapping[str, Any],
    where: str,
) -> Setup:
    data = _load_toml(scenario_path, f"{where}: scenario")
    effective = _apply_overrides(data, overrides)
    # Validate the scenario as it will run, so that a bad one stops the sweep before it starts.
    from swarm_agent.config.errors import ConfigError
    from swarm_agent.config.scenario import load_scenario_text

    try:
        load_scenario_text(toml_dumps(effective), str(scenario_path))
    except ConfigError as exc:
        raise GridError(f"{where}: {exc}") from None
    facts, n_uavs, has_flocks = _scenario_facts(effective, f"{where}: scenario {scenario_path}")
    setup_name = name if name is not None else scenario_path.stem
    if not _NAME_RE.match(setup_name):
        raise GridError(
            f"{where}: setup name {setup_name!r} may only hold letters, digits and _ . + -"
        )
    return Setup(
        name=setup_name,
        group=group if group else scenario_path.parent.name,
        scenario=scenario_path,
        scenario_ref=ref,
        overrides=dict(overrides),
        params=facts,
        n_uavs=n_uavs,
        has_flocks=has_flocks,
    )


def _resolve(base: Path, ref: Any, where: str) -> Path:
    if not isinstance(ref, str) or not ref:
        raise GridError(f"{where}: scenario must be a non-empty string (a path), got {ref!r}")
    return (base / ref).resolve()


def _table(value: Any, where: str) -> dict[str, Any]:
    if not isinstance(value, dict):
        raise GridError(f"{where}: must be a table, got {value!r}")
    return value


def _opt_str(table: Mapping[str, Any], key: str, where: str) -> str | None:
    value = table.get(key)
    if value is not None and not isinstance(value, str):
        raise GridError(f"{where}: {key} must be a string, got {value!r}")
    return value


def _natural_key(text: str) -> list[Any]:
    """Sort key putting ``v1_r5`` before ``v1_r10`` (numbers compared as numbers)."""
    parts = re.split(r"(\d+(?:\.\d+)?)", text)
    return [(0, float(p), "") if k % 2 else (1, 0.0, p) for k, p in enumerate(parts)]


def load_grid(path: str | Path) -> Grid:
    """Parse and check a grid file; every scenario it names is read (and must exist)."""
    path = Path(path).resolve()
    data = _load_toml(path, "grid")
    _check_keys(
        data, ("name", "description", "repeat", "seed_base", "setup", "product", "group"), str(path)
    )
    base = path.parent
    setups: list[Setup] = []
    for k, raw in enumerate(data.get("setup", [])):
        where = f"{path}: setup #{k + 1}"
        table = _table(raw, where)
        _check_keys(table, ("scenario", "scenarios", "name", "group", "overrides"), where)
        overrides = _table(table.get("overrides", {}), f"{where}: overrides")
        group = _opt_str(table, "group", where)
        if ("scenario" in table) == ("scenarios" in table):
            raise GridError(f"{where}: give exactly one of scenario or scenarios")
        if "scenario" in table:
            ref = table["scenario"]
            scen = _resolve(base, ref, where)
            name = _opt_str(table, "name", where)
            setups.append(_make_setup(scen, ref, name, group, overrides, where))
            continue
        if "name" in table:
            raise GridError(f"{where}: name is not allowed with scenarios (names are the stems)")
        refs = table["scenarios"]
        if not isinstance(refs, list) or not refs:
            raise GridError(f"{where}: scenarios must be a non-empty list of paths")
        for ref in refs:
            pattern = str(_resolve(base, ref, where))
            matches = (
                sorted(glob.glob(pattern), key=_natural_key)
                if glob.has_magic(pattern)
                else [pattern]
            )
            if not matches:
                raise GridError(f"{where}: no scenario file matches {ref!r}")
            for m in matches:
                rel = os.path.relpath(m, base)
                setups.append(_make_setup(Path(m), rel, None, group, overrides, where))
    for k, raw in enumerate(data.get("product", [])):
        where = f"{path}: product #{k + 1}"
        table = _table(raw, where)
        _check_keys(table, ("scenario", "name", "group", "vary", "overrides"), where)
        ref = table.get("scenario")
        scen = _resolve(base, ref, where)
        vary = _table(table.get("vary"), f"{where}: vary")
        if not vary:
            raise GridError(f"{where}: vary must name at least one key")
        for key, values in vary.items():
            if not isinstance(values, list) or not values:
                raise GridError(f"{where}: vary.{key} must be a non-empty list")
        fixed = _table(table.get("overrides", {}), f"{where}: overrides")
        template = _opt_str(table, "name", where)
        keys = list(vary)
        for combo in itertools.product(*(vary[key] for key in keys)):
            overrides = {**fixed, **dict(zip(keys, combo, strict=True))}
            fields = {key.split(".")[-1]: v for key, v in zip(keys, combo, strict=True)}
            if template is None:
                name = scen.stem + "".join(f"_{f}{v}" for f, v in fields.items())
            else:
                try:
                    name = template.format(stem=scen.stem, **fields)
                except (KeyError, IndexError, ValueError) as exc:
                    raise GridError(f"{where}: name template {template!r}: {exc!r}") from None
            setups.append(
                _make_setup(scen, str(ref), name, _opt_str(table, "group", where), overrides, where)
            )
    if not setups:
        raise GridError(f"{path}: no setups (add [[setup]] or [[product]] tables)")
    seen: set[str] = set()
    for s in setups:
        if s.name in seen:
            raise GridError(f"{path}: duplicate setup name {s.name!r}")
        seen.add(s.name)

    styles: dict[str, GroupStyle] = {}
    for k, raw in enumerate(data.get("group", [])):
        where = f"{path}: group #{k + 1}"
        table = _table(raw, where)
        _check_keys(table, ("name", "title", "x", "series"), where)
        gname = _opt_str(table, "name", where)
        if not gname:
            raise GridError(f"{where}: name is required")
        x = _opt_str(table, "x", where) or "max_speed_mps"
        series = _opt_str(table, "series", where) or ""
        for key, value in (("x", x), ("series", series)):
            if value and value != "setup" and value not in _SETUP_PARAMS:
                allowed = ", ".join(_SETUP_PARAMS)
                raise GridError(f"{where}: {key} = {value!r}: expected 'setup' or one of {allowed}")
        styles[gname] = GroupStyle(gname, _opt_str(table, "title", where) or "", x, series)
    for gname in dict.fromkeys(s.group for s in setups):
        if gname not in styles:
            styles[gname] = default_group_style(gname, [s for s in setups if s.group == gname])

    repeat: int | None = data.get("repeat")
    seed_base: int | None = data.get("seed_base")
    for key, number, low in (("repeat", repeat, 1), ("seed_base", seed_base, 0)):
        if number is not None and (
            not isinstance(number, int) or isinstance(number, bool) or number < low
        ):
            raise GridError(f"{path}: {key} must be an integer ≥ {low}, got {number!r}")
    name = data.get("name", path.stem)
    return Grid(str(name), path, tuple(setups), styles, repeat, seed_base)


def default_group_style(name: str, setups: Sequence[Setup]) -> GroupStyle:
    """The figure layout used for a group without a ``[[group]]`` table."""

    def varies(key: str) -> bool:
        return len({s.params.get(key) for s in setups}) > 1

    x = "max_speed_mps" if varies("max_speed_mps") else "setup"
    series = ""
    flocky = any(s.has_flocks for s in setups)
    order = ("flock_range_m", "reaction_distance_m") if flocky else ("reaction_distance_m",)
    if x != "setup":
        series = next((k for k in order if varies(k)), "")
    return GroupStyle(name=name, x=x, series=series)


# --------------------------------------------------------------------------- TOML out

#: Derived scenario files are written with the project's one TOML writer.
toml_dumps = dump_toml


# --------------------------------------------------------------------------- files


def _atomic_write(path: Path, text: str) -> None:
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _encode(column: str, value: Any) -> str:
    if column in _JSON_COLUMNS:
        return json.dumps(value if value is not None else [], separators=(",", ":"))
    if value is None:
        return ""
    if column in _BOOL_COLUMNS:
        return "true" if value else "false"
    if column in _FLOAT_COLUMNS:
        return repr(float(value))
    return str(value)


def _decode(column: str, text: str) -> Any:
    if column in _JSON_COLUMNS:
        return json.loads(text) if text else []
    if text == "":
        return None
    if column in _BOOL_COLUMNS:
        return text == "true"
    if column in _FLOAT_COLUMNS:
        return float(text)
    if column in _INT_COLUMNS:
        return int(text)
    return text


def _csv_line(row: Mapping[str, Any]) -> str:
    buf = io.StringIO()
    csv.writer(buf, lineterminator="\n").writerow([_encode(c, row.get(c)) for c in RUN_COLUMNS])
    return buf.getvalue()


def read_runs(path: str | Path) -> list[dict[str, Any]]:
    """The rows of a runs.csv, typed (a torn last line is ignored)."""
    path = Path(path)
    text = path.read_text(encoding="utf-8")
    if text and not text.endswith("\n"):
        text = text[: text.rfind("\n") + 1]  # an interrupted append: drop the partial row
    reader = csv.reader(io.StringIO(text))
    header = next(reader, None)
    if header is None:
        return []
    old_format = (
        bool(header)
        and header[-1] in _OLD_HEADER_ENDS
        and tuple(header) == (RUN_COLUMNS[: len(header)])
    )
    if tuple(header) != RUN_COLUMNS and not old_format:
        raise GridError(
            f"{path}: columns {header} differ from this version's {list(RUN_COLUMNS)}; "
            "use a new output directory"
        )
    rows = []
    for lineno, cells in enumerate(reader, start=2):
        if old_format and len(cells) == len(header):
            cells = cells + [""] * (len(RUN_COLUMNS) - len(cells))
        if len(cells) != len(RUN_COLUMNS):
            raise GridError(f"{path}:{lineno}: expected {len(RUN_COLUMNS)} cells, got {len(cells)}")
        try:
            rows.append({c: _decode(c, v) for c, v in zip(RUN_COLUMNS, cells, strict=True)})
        except (ValueError, json.JSONDecodeError) as exc:
            raise GridError(f"{path}:{lineno}: bad value: {exc}") from None
    return rows


# --------------------------------------------------------------------------- running


def default_runner(
    path: Path, seed: int, out_dir: Path | None = None, figures: bool = False
) -> Mapping[str, Any]:
    """The built-in simulator's single-run entry point (imported on first use)."""
    from swarm_agent.sim.runner import run_scenario_file

    result: Mapping[str, Any] = run_scenario_file(path, seed, out_dir=out_dir, figures=figures)
    return result


def _mean(values: Iterable[float | None]) -> float | None:
    xs = [float(v) for v in values if v is not None and math.isfinite(float(v))]
    return math.fsum(xs) / len(xs) if xs else None


def metrics_to_row(metrics: Mapping[str, Any]) -> dict[str, Any]:
    """The metric cells of a runs.csv row from a metrics.json document."""
    uavs = list(metrics.get("uavs", []))
    flocks = list(metrics.get("flocks", []))
    times = [u.get("mission_time_s") for u in uavs]
    finite_times = [float(t) for t in times if t is not None]
    ratios = [
        float(u["mission_time_s"]) / float(u["ideal_time_s"])
        for u in uavs
        if u.get("mission_time_s") is not None and u.get("ideal_time_s")
    ]
    kinds = [v.get("kind") for v in metrics.get("violations", [])]
    radio = metrics.get("radio") or {}
    copies = (radio.get("delivered") or 0) + (radio.get("lost_collision") or 0)
    air = metrics.get("airborne") or {}
    return {
        "airborne_pairs": air.get("safety_violations"),
        "airborne_min_m": air.get("min_distance_m"),
        "airborne_min_other_m": air.get("min_distance_other_m"),
        "safety_pairs": sum(1 for k in kinds if k == "safety"),
        "flock_pairs": sum(1 for k in kinds if k == "flock"),
        "time_ratio_mean": _mean(ratios),
        "time_ratio_max": max(ratios) if ratios else None,
        "channel_busy_share": radio.get("channel_busy_share"),
        "lost_collision_share": (
            radio["lost_collision"] / copies if "lost_collision" in radio and copies else None
        ),
        "all_reached": bool(metrics["all_reached"]),
        "min_distance_m": metrics.get("min_distance_m"),
        "min_distance_other_m": metrics.get("min_distance_other_m"),
        "min_distance_flock_m": metrics.get("min_distance_flock_m"),
        "safety_violations": int(metrics.get("safety_violations", 0)),
        "mission_time_mean_s": _mean(finite_times),
        "mission_time_max_s": max(finite_times) if finite_times else None,
        "path_length_mean_m": _mean(u.get("path_length_m") for u in uavs),
        "flock_offset_mean_m": _mean(f.get("offset_mean_m") for f in flocks),
        "flock_offset_std_m": _mean(f.get("offset_std_m") for f in flocks),
        "uavs_json": [
            {
                "id": u["id"],
                "reached_goal": bool(u.get("reached_goal")),
                "mission_time_s": u.get("mission_time_s"),
                "min_distance_m": u.get("min_distance_m"),
            }
            for u in uavs
        ],
        "flocks_json": [
            {
                "flock": f["flock"],
                "members": list(f.get("members", [])),
                "offset_mean_m": f.get("offset_mean_m"),
                "offset_std_m": f.get("offset_std_m"),
            }
            for f in flocks
        ],
    }


@dataclass(frozen=True)
class _Task:
    setup: str
    group: str
    scenario_ref: str
    path: Path
    seed: int
    params: Mapping[str, float]
    run_dir: Path | None
    figures: bool
    runner: Runner


def _execute(task: _Task) -> dict[str, Any]:
    """Run one (setup, seed); never raises — a failure becomes a row with status error."""
    row: dict[str, Any] = {
        "setup": task.setup,
        "group": task.group,
        "scenario": task.scenario_ref,
        "seed": task.seed,
        "max_speed_mps": task.params.get("max_speed_mps"),
        "reaction_distance_m": task.params.get("reaction_distance_m"),
        "flock_range_m": task.params.get("flock_range_m"),
    }
    # Wall time of the worker is bookkeeping of the tool, not part of any simulation.
    start = time.perf_counter()
    try:
        if task.run_dir is not None:
            task.run_dir.mkdir(parents=True, exist_ok=True)
        metrics = task.runner(task.path, task.seed, task.run_dir, task.figures)
        row.update(metrics_to_row(metrics))
        row["status"] = "ok"
    except Exception as exc:
        last = traceback.format_exception_only(type(exc), exc)[-1].strip()
        row.update(status="error", error=last[:500])
    row["wall_s"] = round(time.perf_counter() - start, 4)
    return row


def _progress(enabled: bool) -> Any:
    from rich.console import Console
    from rich.progress import (
        BarColumn,
        MofNCompleteColumn,
        Progress,
        TextColumn,
        TimeElapsedColumn,
        TimeRemainingColumn,
    )

    return Progress(
        TextColumn("[bold]{task.description}"),
        BarColumn(),
        MofNCompleteColumn(),
        TextColumn("{task.fields[failed]} failed"),
        TimeElapsedColumn(),
        TimeRemainingColumn(),
        console=Console(stderr=True),
        disable=not enabled,
    )


def run_sweep(
    grid: Grid,
    out_dir: str | Path,
    *,
    repeat: int | None = None,
    seed_base: int | None = None,
    jobs: int | None = None,
    runner: Runner | None = None,
    keep_runs: bool = False,
    figures: bool = False,
    progress: bool = True,
    only: str | None = None,
    cluster: str | None = None,
    batch: int | None = None,
    cluster_timeout_s: float = 10.0,
) -> SweepResult:
    """Fly every setup of ``grid`` ``repeat`` times; resumable; writes OUT/runs.csv etc.

    ``jobs`` worker processes (default: all cores); with ``jobs == 1`` runs in this
    process (then ``runner`` need not be picklable). ``keep_runs`` gives each run its
    own ``OUT/runs/<setup>/seed_<n>/`` for the runner's files (``figures`` asks it for
    PNGs). ``only`` is a regular expression that setup names must match. ``cluster``
    (``tcp://HOST:PORT`` or ``local``) flies the runs on a Dask cluster instead, in
    batches of ``batch`` runs (see ``swarm_agent.sim.sweep_cluster``); the cluster is
    reached before anything is written, so a bad address changes nothing.
    """
    out = Path(out_dir)
    repeat = repeat if repeat is not None else (grid.repeat or 30)
    seed_base = seed_base if seed_base is not None else (grid.seed_base or 0)
    if repeat < 1:
        raise GridError(f"repeat must be ≥ 1, got {repeat}")
    jobs = jobs or os.cpu_count() or 1
    runner = runner or default_runner
    setups = list(grid.setups)
    if only is not None:
        try:
            pattern = re.compile(only)
        except re.error as exc:
            raise GridError(f"only: bad regular expression {only!r}: {exc}") from None
        setups = [s for s in setups if pattern.search(s.name)]
        if not setups:
            raise GridError(f"only: no setup name matches {only!r}")
    with ExitStack() as stack:
        client = None
        if cluster is not None:
            from swarm_agent.sim import sweep_cluster

            if batch is not None and batch < 1:
                raise GridError(f"batch must be ≥ 1, got {batch}")
            try:
                client = stack.enter_context(
                    sweep_cluster.open_client(cluster, workers=jobs, timeout_s=cluster_timeout_s)
                )
            except sweep_cluster.ClusterError as exc:
                raise GridError(str(exc)) from None
        return _sweep(
            grid,
            out,
            setups,
            repeat,
            seed_base,
            jobs,
            runner,
            keep_runs,
            figures,
            progress,
            client,
            batch,
        )


def _sweep(
    grid: Grid,
    out: Path,
    setups: Sequence[Setup],
    repeat: int,
    seed_base: int,
    jobs: int,
    runner: Runner,
    keep_runs: bool,
    figures: bool,
    progress: bool,
    client: Any,
    batch: int | None,
) -> SweepResult:
    out.mkdir(parents=True, exist_ok=True)
    _atomic_write(
        out / "sweep.json",
        json.dumps(
            {
                "grid": str(grid.path),
                "name": grid.name,
                "repeat": repeat,
                "seed_base": seed_base,
                "setups": [s.to_dict() for s in grid.setups],
                "groups": [g.to_dict() for g in grid.groups.values()],
            },
            indent=2,
        )
        + "\n",
    )

    runs_csv = out / "runs.csv"
    done: set[tuple[str, int]] = set()
    if runs_csv.exists():
        old = read_runs(runs_csv)
        kept = [r for r in old if r["status"] == "ok"]
        done = {(r["setup"], r["seed"]) for r in kept}
        # Drop failed rows (they are retried) and any torn line, atomically.
        _atomic_write(runs_csv, _csv_header() + "".join(_csv_line(r) for r in kept))
    else:
        _atomic_write(runs_csv, _csv_header())

    tasks = []
    for s in setups:
        path = s.scenario
        if s.overrides:
            scen_dir = out / "scenarios"
            scen_dir.mkdir(exist_ok=True)
            path = scen_dir / f"{s.name}.toml"
            derived = _apply_overrides(_load_toml(s.scenario, "scenario"), s.overrides)
            _atomic_write(path, toml_dumps(derived))
        for k in range(repeat):
            seed = seed_base + k
            if (s.name, seed) in done:
                continue
            run_dir = out / "runs" / s.name / f"seed_{seed}" if keep_runs else None
            tasks.append(
                _Task(
                    s.name, s.group, s.scenario_ref, path, seed, s.params, run_dir, figures, runner
                )
            )
    # Seed-major: an interrupted sweep has every setup at about the same repetition count.
    tasks.sort(key=lambda t: t.seed)
    skipped = len(setups) * repeat - len(tasks)

    failed = 0
    fd = os.open(runs_csv, os.O_WRONLY | os.O_APPEND)
    try:

        def record(row: dict[str, Any]) -> None:
            nonlocal failed
            failed += row["status"] != "ok"
            # One write of a whole line: an interruption leaves at most a torn last line.
            os.write(fd, _csv_line(row).encode("utf-8"))

        if client is not None:
            from swarm_agent.sim import sweep_cluster

            with _progress(progress) as bar:
                tid = bar.add_task(grid.name, total=len(tasks), failed=0)
                sweep_cluster.run_batches(
                    client,
                    tasks,
                    batch or sweep_cluster.DEFAULT_BATCH,
                    record,
                    lambda n: bar.update(tid, advance=n, failed=failed),
                )
        elif jobs == 1 or len(tasks) <= 1:
            with _progress(progress) as bar:
                tid = bar.add_task(grid.name, total=len(tasks), failed=0)
                for task in tasks:
                    record(_execute(task))
                    bar.update(tid, advance=1, failed=failed)
        else:
            pool = ProcessPoolExecutor(max_workers=min(jobs, len(tasks)))
            try:
                # Submit (and so start the workers) before the progress bar's thread exists.
                futures: list[Future[dict[str, Any]]] = [pool.submit(_execute, t) for t in tasks]
                with _progress(progress) as bar:
                    tid = bar.add_task(grid.name, total=len(tasks), failed=0)
                    for fut in as_completed(futures):
                        record(fut.result())
                        bar.update(tid, advance=1, failed=failed)
            finally:
                pool.shutdown(wait=True, cancel_futures=True)
    finally:
        os.close(fd)

    summary = write_report(out)
    return SweepResult(out, len(tasks), skipped, failed, summary)


def _csv_header() -> str:
    return ",".join(RUN_COLUMNS) + "\n"


# --------------------------------------------------------------------------- summary


def _ci(values: Iterable[float | None]) -> dict[str, float | int | None]:
    return mean_ci(values).to_dict()


def _known(values: Iterable[float | None]) -> list[float]:
    return [float(v) for v in values if v is not None and math.isfinite(float(v))]


def _min(values: Iterable[float | None]) -> float | None:
    xs = _known(values)
    return min(xs) if xs else None


def _max(values: Iterable[float | None]) -> float | None:
    xs = _known(values)
    return max(xs) if xs else None


def summarise(
    rows: Sequence[Mapping[str, Any]], setups: Sequence[Setup] = ()
) -> list[dict[str, Any]]:
    """Per-setup statistics of the ok rows (setups in ``setups`` order, then the others)."""
    by_setup: dict[str, list[Mapping[str, Any]]] = {}
    for r in rows:
        by_setup.setdefault(r["setup"], []).append(r)
    info = {s.name: s for s in setups}
    order = [s.name for s in setups if s.name in by_setup] + [n for n in by_setup if n not in info]
    out = []
    for name in order:
        all_rows = by_setup[name]
        ok = [r for r in all_rows if r["status"] == "ok"]
        first = all_rows[0]
        s = info.get(name)
        params = dict(s.params) if s else {}
        for key in ("max_speed_mps", "reaction_distance_m", "flock_range_m"):
            if key not in params and first.get(key) is not None:
                params[key] = first[key]
        finished = [r for r in ok if r["all_reached"]]
        per_uav: dict[int, dict[str, list[float | None]]] = {}
        for r in ok:
            for u in r["uavs_json"]:
                d = per_uav.setdefault(int(u["id"]), {"t": [], "d": []})
                d["t"].append(u.get("mission_time_s"))
                d["d"].append(u.get("min_distance_m"))
        n_ok = len(ok)
        out.append(
            {
                "setup": name,
                "group": s.group if s else first["group"],
                "scenario": s.scenario_ref if s else first["scenario"],
                "params": params,
                "has_flocks": s.has_flocks if s else any(r["flocks_json"] for r in ok),
                "runs": n_ok,
                "errors": len(all_rows) - n_ok,
                "mission_time_s": _ci(r["mission_time_mean_s"] for r in finished),
                "min_distance_m": _ci(r["min_distance_m"] for r in ok),
                "min_distance_other_m": _ci(r["min_distance_other_m"] for r in ok),
                "min_distance_flock_m": _ci(r["min_distance_flock_m"] for r in ok),
                "flock_offset_mean_m": _ci(r["flock_offset_mean_m"] for r in ok),
                "flock_offset_std_m": _ci(r["flock_offset_std_m"] for r in ok),
                "violation_share": _share_with(ok, "safety_violations"),
                "unfinished_share": (n_ok - len(finished)) / n_ok if n_ok else None,
                "all_reached_share": len(finished) / n_ok if n_ok else None,
                "safety_pairs_per_run": _ci(r["safety_pairs"] for r in ok),
                "flock_pairs_per_run": _ci(r["flock_pairs"] for r in ok),
                "safety_pairs_max": _max(r["safety_pairs"] for r in ok),
                "closest_m": _min(r["min_distance_m"] for r in ok),
                "closest_other_m": _min(r["min_distance_other_m"] for r in ok),
                "time_ratio": _ci(r["time_ratio_mean"] for r in ok),
                "time_ratio_max": _max(r["time_ratio_max"] for r in ok),
                "airborne_pairs_per_run": _ci(r["airborne_pairs"] for r in ok),
                "airborne_pairs_max": _max(r["airborne_pairs"] for r in ok),
                "airborne_violation_share": _share_with(ok, "airborne_pairs"),
                "airborne_closest_m": _min(r["airborne_min_m"] for r in ok),
                "airborne_closest_other_m": _min(r["airborne_min_other_m"] for r in ok),
                "channel_busy_share": _ci(r["channel_busy_share"] for r in ok),
                "lost_collision_share": _ci(r["lost_collision_share"] for r in ok),
                "per_uav": [
                    {"id": uid, "mission_time_s": _ci(v["t"]), "min_distance_m": _ci(v["d"])}
                    for uid, v in sorted(per_uav.items())
                ],
            }
        )
    return out


def _share_with(rows: Sequence[Mapping[str, Any]], count: str) -> float | None:
    """Share of ``rows`` whose ``count`` column is above 0 (None without rows)."""
    return sum(1 for r in rows if (r[count] or 0) > 0) / len(rows) if rows else None


_SUMMARY_STATS = (
    "mission_time_s",
    "min_distance_m",
    "min_distance_other_m",
    "min_distance_flock_m",
    "flock_offset_mean_m",
    "flock_offset_std_m",
    "safety_pairs_per_run",
    "flock_pairs_per_run",
    "time_ratio",
    "channel_busy_share",
    "lost_collision_share",
    "airborne_pairs_per_run",
)
#: Single numbers per setup in summary.csv, after the statistics.
_SUMMARY_VALUES = (
    "violation_share",
    "unfinished_share",
    "all_reached_share",
    "safety_pairs_max",
    "closest_m",
    "closest_other_m",
    "time_ratio_max",
    "airborne_pairs_max",
    "airborne_violation_share",
    "airborne_closest_m",
    "airborne_closest_other_m",
)


def _summary_csv(summary: Sequence[Mapping[str, Any]]) -> str:
    cols = ["setup", "group", "scenario", *_SETUP_PARAMS[:3], "runs", "errors"]
    for stat in _SUMMARY_STATS:
        cols += [f"{stat}_mean", f"{stat}_ci", f"{stat}_n"]
    cols += list(_SUMMARY_VALUES)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(cols)
    for s in summary:
        cells: list[Any] = [s["setup"], s["group"], s["scenario"]]
        cells += [s["params"].get(k) for k in _SETUP_PARAMS[:3]]
        cells += [s["runs"], s["errors"]]
        for stat in _SUMMARY_STATS:
            cells += [s[stat]["mean"], s[stat]["ci"], s[stat]["n"]]
        cells += [s[k] for k in _SUMMARY_VALUES]
        w.writerow(["" if c is None else (repr(c) if isinstance(c, float) else c) for c in cells])
    return buf.getvalue()


def write_report(out_dir: str | Path) -> list[dict[str, Any]]:
    """Rebuild summary.csv, summary.json and the summary figures from OUT/runs.csv."""
    out = Path(out_dir)
    runs_csv = out / "runs.csv"
    if not runs_csv.exists():
        raise GridError(f"{out}: no runs.csv (not a sweep output directory?)")
    rows = read_runs(runs_csv)
    setups: list[Setup] = []
    styles: dict[str, GroupStyle] = {}
    meta_path = out / "sweep.json"
    if meta_path.exists():
        try:
            meta = json.loads(meta_path.read_text(encoding="utf-8"))
            setups = [Setup.from_dict(d) for d in meta.get("setups", [])]
            styles = {g["name"]: GroupStyle(**g) for g in meta.get("groups", [])}
        except (json.JSONDecodeError, KeyError, TypeError, ValueError) as exc:
            raise GridError(f"{meta_path}: unreadable: {exc}") from None
    summary = summarise(rows, setups)
    for s in summary:
        if s["group"] not in styles:
            members = [
                Setup(
                    x["setup"],
                    x["group"],
                    Path(x["scenario"]),
                    x["scenario"],
                    params=x["params"],
                    has_flocks=x["has_flocks"],
                )
                for x in summary
                if x["group"] == s["group"]
            ]
            styles[s["group"]] = default_group_style(s["group"], members)
    _atomic_write(out / "summary.csv", _summary_csv(summary))
    _atomic_write(
        out / "summary.json", json.dumps({"setups": summary}, indent=2, allow_nan=False) + "\n"
    )
    from swarm_agent.sim.figures import render_summary

    for old in out.glob("fig_*.png"):
        old.unlink()
    render_summary(out, summary, styles)
    return summary
