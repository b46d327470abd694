"""Scenario files: one TOML file describes a whole simulated mission (SPEC §10).

More in docs/modules.md."""

from __future__ import annotations

import difflib
import itertools
import math
import re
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
from swarm_agent.config.fields import (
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
    gps_common_share: Annotated[Number, Field(ge=0.0, le=1.0)] = 0.0
    """``measured`` only: the share of the GPS error's variance all receivers have in
    common (UAVs side by side see the same sky); 0, the default: independent errors."""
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
    radio_channel: Literal["shared", "off"] | None = None
    """``shared``: one 802.15.4 channel (airtime, CSMA-CA, collisions; ``swarm_agent.sim.
    channel``) on top of the loss model; ``off``: the loss model alone; none: shared
    for ``packet_loss = "xbee"``, off otherwise."""
    setpoint_hz: Annotated[Number, Field(ge=10, le=100)] | None = None
    """Rate of the agents' offboard setpoint stream in the simulator; none: the planner's
    rate (10 Hz by default), at least 10 Hz. The simulated autopilot latches the latest
    setpoint and the planner renews it once per tick, so a faster stream would change
    nothing but the cost. (A profile's agent streams at 20 Hz, for margin over PX4's
    2 Hz minimum on a real, lossy MAVLink link.)"""


Probability = Annotated[Number, Field(ge=0.0, le=1.0)]
Seconds = Annotated[Number, Field(ge=0.0)]
PositiveSeconds = Annotated[Number, Field(gt=0.0)]
UavId = Annotated[Integer, Field(ge=1, le=MAX_UAV_ID)]


class _Fault(ConfigModel):
    """Fields every fault has."""

    at_s: Seconds | None = None
    """Start, s after the mission start; none: from the beginning of the run."""


class _Windowed(_Fault):
    duration_s: PositiveSeconds | None = None
    """How long it lasts, s; none: to the end of the run."""


class _RadioFault(_Windowed):
    uav: UavId | None = None
    """The UAV whose receiver suffers; none: every UAV."""


class FaultLoss(_RadioFault):
    """Every received frame copy is lost with probability ``p`` (on top of the world)."""

    kind: Literal["loss"]
    p: Probability


class FaultBurst(_RadioFault):
    """Gilbert-Elliott burst loss: a good and a bad state, switched per received frame."""

    kind: Literal["burst"]
    p_enter: Probability
    """Good → bad transition probability per frame."""
    p_exit: Annotated[Number, Field(gt=0.0, le=1.0)]
    """Bad → good transition probability per frame (mean burst = 1/p_exit frames)."""
    loss_bad: Probability = 1.0
    """Loss probability in the bad state."""
    loss_good: Probability = 0.0
    """Loss probability in the good state."""


class FaultLatency(_RadioFault):
    """Each received frame is delayed by ``mean_s ± jitter_s`` (uniform, clipped at 0)."""

    kind: Literal["latency"]
    mean_s: Seconds
    jitter_s: Seconds = 0.0


class FaultDuplicate(_RadioFault):
    """With probability ``p`` a received frame arrives twice (``delay_s`` apart)."""

    kind: Literal["duplicate"]
    p: Probability
    delay_s: Seconds = 0.0


class FaultReorder(_RadioFault):
    """With probability ``p`` a received frame is held back ``delay_s`` (later ones overtake)."""

    kind: Literal["reorder"]
    p: Probability
    delay_s: PositiveSeconds


class FaultSilent(_Windowed):
    """The UAV's transmitter goes quiet (frames vanish, the radio looks healthy)."""

    kind: Literal["silent"]
    uav: UavId
    at_s: Seconds


class FaultRadioDead(_Fault):
    """The UAV's radio dies visibly (``healthy`` False: neither sends nor receives)."""

    kind: Literal["radio_dead"]
    uav: UavId
    at_s: Seconds


class FaultGpsGlitch(_Fault):
    """The UAV's position estimate (telemetry and the autopilot's frame) jumps."""

    kind: Literal["gps_glitch"]
    uav: UavId
    at_s: Seconds
    jump_m: Annotated[Number, Field(gt=0.0)]
    duration_s: PositiveSeconds = 3.0
    bearing_deg: Number | None = None
    """Direction of the jump (0 north, 90 east); none: drawn from the run's seed."""


class FaultClockSkew(_Fault):
    """The UAV's wall clock (wire timestamps, freshness checks) is off by ``offset_s``."""

    kind: Literal["clock_skew"]
    uav: UavId
    offset_s: Number


class FaultStaleTelemetry(_Windowed):
    """Telemetry stops reaching the agent while the vehicle flies on."""

    kind: Literal["stale_telemetry"]
    uav: UavId
    at_s: Seconds


class FaultLinkDrop(_Fault):
    """The flight-controller link is lost for good (``SimWorld.kill_link``)."""

    kind: Literal["link_drop"]
    uav: UavId
    at_s: Seconds
    failsafe: Literal["land", "hold"] = "land"
    """What the autopilot does once offboard setpoints stop: PX4's offboard-loss
    action (``COM_OBL_RC_ACT``) set to Land, or the simulator's plain HOLD."""


class FaultTaskRaise(_Fault):
    """One of the agent's coroutines raises: its vehicle calls fail with an exception."""

    kind: Literal["task_raise"]
    uav: UavId
    at_s: Seconds
    task: Literal["setpoints", "telemetry"] = "setpoints"


class FaultStarve(_Windowed):
    """The event loop is blocked ``block_s`` every ``every_s`` (a slow planner).

    The simulator runs every agent on one loop, so all of them are starved.
    """

    kind: Literal["starve"]
    block_s: PositiveSeconds
    every_s: PositiveSeconds


FaultSpec = Annotated[
    FaultLoss
    | FaultBurst
    | FaultLatency
    | FaultDuplicate
    | FaultReorder
    | FaultSilent
    | FaultRadioDead
    | FaultGpsGlitch
    | FaultClockSkew
    | FaultStaleTelemetry
    | FaultLinkDrop
    | FaultTaskRaise
    | FaultStarve,
    Field(discriminator="kind"),
]
"""One ``[[fault]]`` table."""

FAULT_KINDS: tuple[str, ...] = (
    "loss",
    "burst",
    "latency",
    "duplicate",
    "reorder",
    "silent",
    "radio_dead",
    "gps_glitch",
    "clock_skew",
    "stale_telemetry",
    "link_drop",
    "task_raise",
    "starve",
)


class UavSpec(BehaviourKeys):
    """One ``[[uav]]``: identity, start, goals, flock, behaviour overrides."""

    id: Annotated[Integer, Field(ge=1, le=MAX_UAV_ID)]
    """UAV id, unique in the scenario (1..65535)."""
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
    fault: list[FaultSpec] = Field(default_factory=list)
    """Injected faults (``[[fault]]`` tables, ``swarm_agent.experiments.faults``)."""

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
    for k, fault in enumerate(scenario.fault):
        target = getattr(fault, "uav", None)
        if target is not None and target not in first:
            issues.append(Issue(f"fault[{k}].uav", f"no UAV with id {target} in this scenario"))
        if isinstance(fault, FaultStarve) and fault.block_s >= fault.every_s:
            issues.append(
                Issue(
                    f"fault[{k}].block_s",
                    f"must be < every_s = {show(fault.every_s)} (got {show(fault.block_s)})",
                )
            )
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


def _check_fault_kinds(document: dict[str, Any], source: str) -> None:
    """Name a missing or unknown ``kind`` precisely (pydantic's tag errors do not)."""
    faults = document.get("fault")
    if not isinstance(faults, list):
        return
    issues = []
    for k, table in enumerate(faults):
        if not isinstance(table, dict):
            continue
        kind = table.get("kind")
        known = ", ".join(f'"{x}"' for x in FAULT_KINDS)
        if kind is None:
            issues.append(Issue(f"fault[{k}].kind", f"is required (one of {known})"))
        elif kind not in FAULT_KINDS:
            close = difflib.get_close_matches(str(kind), FAULT_KINDS, n=1, cutoff=0.6)
            hint = f"; did you mean {close[0]!r}?" if close else f" (one of {known})"
            issues.append(Issue(f"fault[{k}].kind", f"unknown fault kind {show(kind)}{hint}"))
    if issues:
        raise ConfigError(source, issues)


_FAULT_MODELS: dict[str, type[ConfigModel]] = {
    m.model_fields["kind"].annotation.__args__[0]: m  # type: ignore[union-attr]
    for m in (
        FaultLoss,
        FaultBurst,
        FaultLatency,
        FaultDuplicate,
        FaultReorder,
        FaultSilent,
        FaultRadioDead,
        FaultGpsGlitch,
        FaultClockSkew,
        FaultStaleTelemetry,
        FaultLinkDrop,
        FaultTaskRaise,
        FaultStarve,
    )
}
_FAULT_FIELD = re.compile(r"^fault\[(\d+)\]\.([A-Za-z0-9_]+)$")


def _fault_hint(issue: Issue, document: dict[str, Any]) -> Issue:
    """An unknown key in a ``[[fault]]``: list the keys of that kind, not of all kinds."""
    m = _FAULT_FIELD.match(issue.field)
    if m is None or not issue.message.startswith("unknown key"):
        return issue
    k, key = int(m.group(1)), m.group(2)
    try:
        model = _FAULT_MODELS[document["fault"][k]["kind"]]
    except (KeyError, IndexError, TypeError):
        return issue
    keys = sorted(set(model.model_fields) - {"kind"})
    close = difflib.get_close_matches(key, keys, n=1, cutoff=0.6)
    hint = f"did you mean {close[0]!r}? " if close else ""
    kind = document["fault"][k]["kind"]
    return Issue(issue.field, f"unknown key for kind {show(kind)} ({hint}keys: {', '.join(keys)})")


def scenario_from_document(document: dict[str, Any], source: str) -> Scenario:
    """Validate a parsed scenario document."""
    _check_fault_kinds(document, source)
    try:
        scenario = Scenario.model_validate(document)
    except ValidationError as exc:
        error = from_validation_error(
            source, exc, model=Scenario, label=_uav_label(document), drop=FAULT_KINDS
        )
        raise ConfigError(source, [_fault_hint(i, document) for i in error.issues]) from None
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
