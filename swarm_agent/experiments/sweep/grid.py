"""The grid file of a sweep (format: docs/modules.md) read into
setups and group styles."""

from __future__ import annotations

import glob
import itertools
import json
import os
import re
import tomllib
from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from swarm_agent.config.toml_out import dump_toml
from swarm_agent.core.params import BEHAVIOUR_KEYS, BehaviourParams

#: Scenario parameters recorded per setup (for the summary axes and limit lines).
SETUP_PARAMS = (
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
    """Effective scenario defaults of ``SETUP_PARAMS`` (after overrides)."""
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


# --------------------------------------------------------------------------- grid


def load_toml(path: Path, what: str) -> dict[str, Any]:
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


def apply_overrides(scenario: dict[str, Any], overrides: Mapping[str, Any]) -> dict[str, Any]:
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
    data = load_toml(scenario_path, f"{where}: scenario")
    effective = apply_overrides(data, overrides)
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
    data = load_toml(path, "grid")
    _check_keys(
        data, ("name", "description", "repeat", "seed_base", "setup", "product", "group"), str(path)
    )
    base = path.parent
    setups = _listed_setups(data, base, path) + _product_setups(data, base, path)
    if not setups:
        raise GridError(f"{path}: no setups (add [[setup]] or [[product]] tables)")
    seen: set[str] = set()
    for s in setups:
        if s.name in seen:
            raise GridError(f"{path}: duplicate setup name {s.name!r}")
        seen.add(s.name)

    styles = _group_styles(data, setups, path)
    repeat: int | None = data.get("repeat")
    seed_base: int | None = data.get("seed_base")
    for key, number, low in (("repeat", repeat, 1), ("seed_base", seed_base, 0)):
        if number is not None and (
            not isinstance(number, int) or isinstance(number, bool) or number < low
        ):
            raise GridError(f"{path}: {key} must be an integer ≥ {low}, got {number!r}")
    name = data.get("name", path.stem)
    return Grid(str(name), path, tuple(setups), styles, repeat, seed_base)


def _listed_setups(data: Mapping[str, Any], base: Path, path: Path) -> list[Setup]:
    """The ``[[setup]]`` tables: one scenario each, or a list of paths and patterns."""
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
    return setups


def _product_setups(data: Mapping[str, Any], base: Path, path: Path) -> list[Setup]:
    """The ``[[product]]`` tables: one scenario under every combination of ``vary``."""
    setups: list[Setup] = []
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
    return setups


def _group_styles(
    data: Mapping[str, Any], setups: Sequence[Setup], path: Path
) -> dict[str, GroupStyle]:
    """The ``[[group]]`` tables, and a default style for every other group of ``setups``."""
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
            if value and value != "setup" and value not in SETUP_PARAMS:
                allowed = ", ".join(SETUP_PARAMS)
                raise GridError(f"{where}: {key} = {value!r}: expected 'setup' or one of {allowed}")
        styles[gname] = GroupStyle(gname, _opt_str(table, "title", where) or "", x, series)
    for gname in dict.fromkeys(s.group for s in setups):
        if gname not in styles:
            styles[gname] = default_group_style(gname, [s for s in setups if s.group == gname])

    return styles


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
