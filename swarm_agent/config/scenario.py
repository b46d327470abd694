"""Scenario files: one TOML file describes a whole simulated mission (SPEC §10).

```toml
name = "ca2"
duration_limit_s = 180
[defaults]          # behaviour keys for every UAV
[world]             # gps, packet_loss (+ extensions below)
[[uav]]             # id, start, goals, flock, any behaviour key (overrides [defaults])
```

Extensions beyond SPEC §10 (all optional): top-level ``description``; in ``[world]``
``latency_s`` and ``jitter_s`` (radio delivery delay: fixed part and uniform random
extra, s), ``wind_mps = [north, east]`` (steady wind, m/s), ``gust_mps`` (gust
amplitude, m/s), ``seed`` (run seed when ``--seed`` is not given) and ``origin``
(the geodetic origin the simulated GPS and the wire format use).

``load_scenario`` validates and raises ``ConfigError`` naming the file, the UAV
(``uav[2] (id 3).goals``) and the field. Things that are legal but probably not
meant (UAVs starting inside each other's safety distance, flock members with
different goals) go to ``Scenario.warnings``. May import pydantic, the standard
library, ``swarm_agent.core.params`` and ``swarm_agent.config``.
"""

from __future__ import annotations

import itertools
import math
from pathlib import Path
from typing import Annotated, Any, Literal

from pydantic import BeforeValidator, Field, PrivateAttr, ValidationError
from pydantic_core import PydanticCustomError

from swarm_agent.config.errors import (
    ConfigError,
    Issue,
    Loc,
    from_validation_error,
    parse_toml,
    read_toml_file,
    show,
)
from swarm_agent.config.profile import (
    MAX_FLOCK,
    MAX_UAV_ID,
    BehaviourKeys,
    ConfigModel,
    GeoPoint,
    Integer,
    NedPoint,
    Number,
)
from swarm_agent.core.params import BehaviourParams

#: Origin used when a scenario gives none: a field near Ilmenau, Thuringia.
DEFAULT_ORIGIN = GeoPoint(lat_deg=50.6850, lon_deg=10.9380, alt_amsl_m=510.0)


def _packet_loss(value: Any) -> Any:
    ok = value in ("none", "xbee") or (
        isinstance(value, int | float)
        and not isinstance(value, bool)
        and math.isfinite(value)
        and 0.0 <= value <= 1.0
    )
    if not ok:
        raise PydanticCustomError(
            "config_packet_loss",
            'must be "none", "xbee" or a probability 0..1 (got {got})',
            {"got": show(value)},
        )
    return float(value) if isinstance(value, int | float) else value


class World(ConfigModel):
    """The simulated world: GPS model, radio channel, wind."""

    gps: Literal["ideal", "measured"] = "ideal"
    """``ideal``: exact positions; ``measured``: the SPEC §8 GPS model."""
    packet_loss: Annotated[Literal["none", "xbee"] | float, BeforeValidator(_packet_loss)] = "none"
    """``none``, ``xbee`` (the SPEC §8 distance model) or a fixed probability 0..1."""
    latency_s: Annotated[Number, Field(ge=0)] = 0.0
    """Fixed radio delivery delay, s."""
    jitter_s: Annotated[Number, Field(ge=0)] = 0.0
    """Uniform random extra delivery delay, 0..jitter_s, s."""
    wind_mps: NedPoint = (0.0, 0.0)
    """Steady wind ``[north, east]``, m/s."""
    gust_mps: Annotated[Number, Field(ge=0)] = 0.0
    """Gust amplitude on top of the steady wind, m/s."""
    seed: Annotated[Integer, Field(ge=0)] | None = None
    """Run seed used when the command line gives none."""
    origin: GeoPoint = DEFAULT_ORIGIN
    """Geodetic origin of the NED frame (simulated GPS fixes and the wire format)."""


class UavSpec(BehaviourKeys):
    """One ``[[uav]]``: identity, start, goals, flock, behaviour overrides."""

    id: Annotated[Integer, Field(ge=1, le=MAX_UAV_ID)]
    """UAV id, unique in the scenario (1..255)."""
    start: NedPoint
    """Start ``[north_m, east_m]`` from the origin."""
    goals: Annotated[list[NedPoint], Field(min_length=1)]
    """Goals ``[[north_m, east_m], ...]``, visited in order."""
    flock: Annotated[Integer, Field(ge=0, le=MAX_FLOCK)] = 0
    """0 flies alone; UAVs sharing a non-zero number form a flock."""


class Scenario(ConfigModel):
    """A whole simulated mission."""

    name: Annotated[str, Field(min_length=1)]
    """Name of the setup (reported in metrics.json)."""
    description: str = ""
    """Free text for people."""
    duration_limit_s: Annotated[Number, Field(gt=0)]
    """A run that has not finished by then is a failure, s of simulated time."""
    defaults: BehaviourKeys = BehaviourKeys()
    """Behaviour keys for every UAV."""
    world: World = World()
    uav: Annotated[list[UavSpec], Field(min_length=1)]
    """The UAVs (``[[uav]]`` tables)."""

    _source: str = PrivateAttr(default="<scenario>")
    _warnings: list[str] = PrivateAttr(default_factory=list)

    @property
    def source(self) -> str:
        """The file (or name) the scenario was loaded from."""
        return self._source

    @property
    def warnings(self) -> list[str]:
        """Legal but suspicious things, each ``file: what``."""
        return list(self._warnings)

    @property
    def uavs(self) -> list[UavSpec]:
        return self.uav

    def uav_by_id(self, uav_id: int) -> UavSpec:
        for spec in self.uav:
            if spec.id == uav_id:
                return spec
        raise KeyError(f"no UAV with id {uav_id} in scenario {self.name!r}")

    def params_for(self, uav: UavSpec | int) -> BehaviourParams:
        """``[defaults]`` merged with this UAV's overrides, SPEC defaults filled in."""
        spec = self.uav_by_id(uav) if isinstance(uav, int) else uav
        merged = self.defaults.behaviour_overrides() | spec.behaviour_overrides()
        return BehaviourParams(**merged)

    def flocks(self) -> dict[int, list[UavSpec]]:
        """Flock number → members (flock 0, flying alone, left out)."""
        out: dict[int, list[UavSpec]] = {}
        for spec in self.uav:
            if spec.flock:
                out.setdefault(spec.flock, []).append(spec)
        return out


def _uav_label(document: dict[str, Any]) -> Any:
    uavs = document.get("uav")

    def label(loc: Loc) -> str | None:
        if len(loc) == 2 and loc[0] == "uav" and isinstance(loc[1], int):
            i = loc[1]
            uav_id = None
            if isinstance(uavs, list) and i < len(uavs) and isinstance(uavs[i], dict):
                uav_id = uavs[i].get("id")
            if isinstance(uav_id, int) and not isinstance(uav_id, bool):
                return f"uav[{i}] (id {uav_id})"
            return f"uav[{i}]"
        return None

    return label


def _name(i: int, spec: UavSpec) -> str:
    return f"uav[{i}] (id {spec.id})"


def _check_scenario(scenario: Scenario) -> tuple[list[Issue], list[str]]:
    """Checks across UAVs; returns errors and warnings."""
    issues: list[Issue] = []
    warnings: list[str] = []
    first: dict[int, int] = {}
    for i, spec in enumerate(scenario.uav):
        if spec.id in first:
            j = first[spec.id]
            issues.append(Issue(f"{_name(i, spec)}.id", f"duplicate id (also uav[{j}])"))
        else:
            first[spec.id] = i
    params: list[BehaviourParams] = []
    for i, spec in enumerate(scenario.uav):
        # Each key was checked alone; this catches combinations.
        try:
            p = scenario.params_for(spec)
        except ValueError as exc:
            issues.append(Issue(_name(i, spec), str(exc)))
            continue
        params.append(p)
        if p.ttl_s < p.comm_period_s:
            issues.append(
                Issue(
                    f"{_name(i, spec)}.neighbor_ttl_s",
                    f"must be >= comm_period_s = {show(p.comm_period_s)} (got {show(p.ttl_s)})",
                )
            )
        if math.dist(spec.start, spec.goals[0]) <= p.goal_tolerance_m:
            warnings.append(f"{_name(i, spec)}.goals[0]: is at the start already")
    if issues:
        return issues, warnings
    indexed = list(enumerate(scenario.uav))
    for (i, a), (j, b) in itertools.combinations(indexed, 2):
        distance = math.dist(a.start, b.start)
        same_flock = a.flock != 0 and a.flock == b.flock
        if same_flock:
            limit = max(params[i].min_flock_distance_m, params[j].min_flock_distance_m)
            what = "minimum flock distance"
        else:
            limit = max(params[i].safety_distance_m, params[j].safety_distance_m)
            what = "safety distance"
        if distance < limit:
            warnings.append(
                f"{_name(i, a)} and {_name(j, b)} start {distance:.2f} m apart,"
                f" inside the {what} {show(limit)} m"
            )
    for flock, members in scenario.flocks().items():
        goals = {tuple(m.goals[-1]) for m in members}
        if len(members) > 1 and len(goals) > 1:
            ids = ", ".join(str(m.id) for m in members)
            warnings.append(
                f"flock {flock} (ids {ids}): members have different last goals;"
                " flock members normally share a goal"
            )
    return issues, warnings


def scenario_from_document(document: dict[str, Any], source: str) -> Scenario:
    """Validate a parsed scenario document."""
    try:
        scenario = Scenario.model_validate(document)
    except ValidationError as exc:
        raise from_validation_error(
            source, exc, model=Scenario, label=_uav_label(document)
        ) from None
    issues, warnings = _check_scenario(scenario)
    if issues:
        raise ConfigError(source, issues)
    scenario._source = source
    scenario._warnings = [f"{source}: {w}" for w in warnings]
    return scenario


def load_scenario(path: Path | str) -> Scenario:
    """Read and validate a scenario file; raises ``ConfigError``."""
    source, document = read_toml_file(path)
    return scenario_from_document(document, source)


def load_scenario_text(text: str, source_name: str = "<scenario>") -> Scenario:
    """Validate scenario TOML given as text."""
    return scenario_from_document(parse_toml(text, source_name), source_name)
