"""Mission profiles: one TOML file per UAV, validated on load (see profiles/README.md).

More in docs/modules.md."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Annotated, Any, Literal

import pymap3d
from pydantic import (
    BeforeValidator,
    Discriminator,
    Field,
    PrivateAttr,
    Tag,
    ValidationError,
    ValidationInfo,
    field_validator,
)
from pydantic_core import PydanticCustomError

from swarm_agent.config.errors import (
    ConfigError,
    Issue,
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
    Flag,
    GeoPoint,
    Integer,
    NedPoint,
    Number,
)
from swarm_agent.core.params import BehaviourParams


class GeoGoal(ConfigModel):
    """A goal given as latitude/longitude (flown at the profile's altitude)."""

    lat_deg: Annotated[Number, Field(ge=-90.0, le=90.0)]
    lon_deg: Annotated[Number, Field(ge=-180.0, le=180.0)]


def _goal_kind(value: Any) -> str | None:
    if isinstance(value, dict | GeoGoal):
        return "geo"
    if isinstance(value, list | tuple):
        return "ned"
    return None


#: Tags pydantic inserts into error locations for the goal union; not document keys.
GOAL_TAGS = ("ned", "geo")

Goal = Annotated[
    Annotated[NedPoint, Tag("ned")] | Annotated[GeoGoal, Tag("geo")],
    Discriminator(
        _goal_kind,
        custom_error_type="config_goal",
        custom_error_message="a goal is [north_m, east_m] or {lat_deg = ..., lon_deg = ...}",
    ),
]


# ---------------------------------------------------------------------------- URLs


def _not_a_url(url: str, example: str) -> PydanticCustomError:
    return PydanticCustomError(
        "config_url",
        "must be a URL like {example} (got {got})",
        {"example": example, "got": show(url)},
    )


def check_vehicle_url(url: str) -> str:
    """Validate a vehicle URL by asking its driver (``vehicles.drivers.check_vehicle_url``)."""
    if "://" not in url:
        raise _not_a_url(url, "udp://:14540")
    from swarm_agent.vehicles.base import VehicleError
    from swarm_agent.vehicles.drivers import check_vehicle_url as driver_check

    try:
        return driver_check(url)
    except (ValueError, VehicleError) as exc:
        raise PydanticCustomError("config_url", "{why}", {"why": str(exc)}) from None


def check_radio_url(url: str) -> str:
    """Validate a radio URL by asking its driver (``radios.drivers.check_radio_url``)."""
    if "://" not in url:
        raise _not_a_url(url, "udp-broadcast://:47000")
    from swarm_agent.radios.base import RadioError
    from swarm_agent.radios.drivers import check_radio_url as driver_check

    try:
        return driver_check(url)
    except (ValueError, RadioError) as exc:
        raise PydanticCustomError("config_url", "{why}", {"why": str(exc)}) from None


# ---------------------------------------------------------------------------- sections


def _if_str(check: Callable[[str], str]) -> Callable[[Any], Any]:
    # Non-strings fall through to pydantic's own "must be a string".
    return lambda value: check(value) if isinstance(value, str) else value


def _resolve(value: Path, info: ValidationInfo) -> Path:
    base = (info.context or {}).get("base_dir")
    path = value.expanduser()
    if not path.is_absolute():
        path = Path(base or ".") / path
    return path.absolute()


class UavSection(ConfigModel):
    """Identity."""

    id: Annotated[Integer, Field(ge=1, le=MAX_UAV_ID)]
    """UAV id, unique in the fleet (1..65535); the sender id of its messages."""
    flock: Annotated[Integer, Field(ge=0, le=MAX_FLOCK)] = 0
    """Flock group: 0 flies alone; UAVs sharing a non-zero number form a flock."""
    name: Annotated[str, Field(min_length=1)] | None = None
    """Name for logs and figures (default ``uav<id>``)."""


class VehicleSection(ConfigModel):
    """How to reach the flight controller."""

    url: Annotated[str, BeforeValidator(_if_str(check_vehicle_url))]
    """``sim://[?start=N,E]``, ``udp://:14540``, ``tcp://HOST:PORT`` or
    ``serial:///dev/ttyACM0:921600`` (MAVSDK connection strings); any may add the vehicle
    faults ``?fault=KIND:KEY=VALUE,...`` (profiles/README.md)."""
    autopilot: Literal["auto", "px4", "ardupilot"] = "auto"
    """The flight controller's firmware: ``auto`` takes it from the heartbeat (ArduPilot
    → ArduCopter in GUIDED, else PX4 offboard); ignored for ``sim://``."""

    @property
    def is_sim(self) -> bool:
        """True for the built-in simulated vehicle."""
        return self.url.startswith("sim://")

    @property
    def sim_start(self) -> tuple[float, float] | None:
        """Start position ``(north_m, east_m)`` of a ``sim://?start=N,E`` vehicle, if given."""
        if not self.is_sim:
            return None
        from swarm_agent.vehicles.sim_url import given_start

        return given_start(self.url)


class RadioSection(ConfigModel):
    """The radio that carries FLOCAM and service messages."""

    url: Annotated[str, BeforeValidator(_if_str(check_radio_url))]
    """``udp-broadcast://[ADDR]:PORT``, ``udp-multicast://GROUP:PORT``,
    ``xbee:///dev/ttyUSB0?baud=115200`` or ``mem://NAME`` (in-process, tests)."""


class SecuritySection(ConfigModel):
    """Message authentication."""

    key_file: Path
    """Fleet key file (``swarm-agent keygen FILE``); relative to the profile's directory."""

    @field_validator("key_file")
    @classmethod
    def _exists(cls, value: Path, info: ValidationInfo) -> Path:
        path = _resolve(value, info)
        if not path.exists():
            raise PydanticCustomError(
                "config_key_file",
                "no such file: {path} (create one with: swarm-agent keygen {path})",
                {"path": str(path)},
            )
        if not path.is_file():
            raise PydanticCustomError(
                "config_key_file", "not a regular file: {path}", {"path": str(path)}
            )
        return path


class MissionSection(ConfigModel):
    """Where the mission is and where to fly."""

    origin: GeoPoint
    """Mission origin: NED positions are metres from here."""
    goals: Annotated[list[Goal], Field(min_length=1)]
    """Goals visited in order: ``[north_m, east_m]`` or ``{lat_deg, lon_deg}``."""
    auto_start: Flag = False
    """Start flying when at the start position, without waiting for START."""
    land_at_end: Flag = True
    """Land at the last goal (false: hover there until LAND)."""


class SafetySection(ConfigModel):
    """Limits whose violation sends the mission to ALARM (land where it is)."""

    geofence_radius_m: Annotated[Number, Field(gt=0)] = 200.0
    """Horizontal distance from the origin the UAV may not leave, m."""
    min_altitude_m: Annotated[Number, Field(ge=0)] = 2.0
    """Lowest altitude above the origin while flying the mission, m."""
    max_altitude_m: Annotated[Number, Field(gt=0)] = 120.0
    """Highest altitude above the origin, m."""
    battery_floor_pct: Annotated[Number, Field(ge=0, le=100)] = 20.0
    """Battery remaining below which the UAV lands, percent."""
    telemetry_stale_s: Annotated[Number, Field(gt=0)] = 1.0
    """Telemetry older than this counts as a lost flight-controller link, s."""
    link_grace_s: Annotated[Number, Field(gt=0)] = 1.0
    """A flight-controller link silent (no position) this long is lost (ALARM); a
    shorter gap is ridden out and logged, s."""
    lost_link_action: Literal["land", "hold"] = "land"
    """What to do when the radio stops working: land, or hold position."""
    land_on_shutdown: Flag = True
    """Land when the agent is stopped (Ctrl-C, SIGTERM) while airborne."""

    @field_validator("land_on_shutdown")
    @classmethod
    def _only_landing(cls, value: bool) -> bool:
        # Leaving a UAV hovering under no one's control is not offered (yet): say so
        # rather than accept a setting the agent would not honour.
        if not value:
            raise PydanticCustomError(
                "config_unsupported",
                "false is not supported: a stopped agent always lands its UAV",
                {},
            )
        return value

    ready_timeout_s: Annotated[Number, Field(gt=0)] = 60.0
    """How long to wait for the vehicle to be ready (GPS fix, home) before giving up, s."""
    alarm_beacon_s: Annotated[Number, Field(ge=0)] | None = None
    """After an ALARM, keep broadcasting the last known position until the UAV is known
    to be on the ground — at most this long, s, if set (0: stop at once)."""
    goal_blocked_s: Annotated[Number, Field(gt=0)] = 20.0
    """A goal that a UAV of another flock has kept occupied (within the safety distance
    of it, not moving) this long counts as blocked: the UAV reports ``goal_blocked``, s."""
    goal_blocked_action: Literal["hold", "land"] = "hold"
    """What a UAV whose goal is blocked does: hold where it is (and go on when the goal
    is free again), or land."""


class LoggingSection(ConfigModel):
    """Logs: JSON lines to a file, readable console output."""

    dir: Path = Field(default=Path("logs"), validate_default=True)
    """Log directory; relative to the profile's directory."""
    level: Literal["debug", "info", "warning", "error"] = "info"
    """Lowest level written."""
    telemetry_hz: Annotated[Number, Field(gt=0, le=100)] = 5.0
    """Rate of telemetry records in the log, Hz."""
    console: Flag = True
    """Also print readable log lines on the console."""

    @field_validator("dir")
    @classmethod
    def _resolve_dir(cls, value: Path, info: ValidationInfo) -> Path:
        return _resolve(value, info)


class Profile(ConfigModel):
    """One UAV's mission profile."""

    uav: UavSection
    vehicle: VehicleSection
    radio: RadioSection
    security: SecuritySection
    mission: MissionSection
    behaviour: BehaviourKeys = BehaviourKeys()
    safety: SafetySection = SafetySection()
    # Validated from an empty table so that the log directory resolves like a given one.
    logging: LoggingSection = Field(default_factory=dict, validate_default=True)

    _source: str = PrivateAttr(default="<profile>")

    @property
    def source(self) -> str:
        """The file (or name) the profile was loaded from."""
        return self._source

    @property
    def id(self) -> int:
        return self.uav.id

    @property
    def flock(self) -> int:
        return self.uav.flock

    @property
    def name(self) -> str:
        return self.uav.name or f"uav{self.uav.id}"

    @property
    def key_file(self) -> Path:
        """Absolute path of the fleet key file."""
        return self.security.key_file

    def behaviour_params(self) -> BehaviourParams:
        """The behaviour keys of this profile, defaults filled in."""
        return BehaviourParams(**self.behaviour.behaviour_overrides())

    def goals_ned(self, origin: GeoPoint | None = None) -> list[tuple[float, float]]:
        """The goals as ``(north_m, east_m)`` from ``origin`` (default: the mission origin)."""
        own = self.mission.origin
        target = origin or own
        out = []
        for goal in self.mission.goals:
            if isinstance(goal, GeoGoal):
                out.append(geodetic_to_ned(goal.lat_deg, goal.lon_deg, target))
            elif target == own:
                out.append((float(goal[0]), float(goal[1])))
            else:
                lat, lon = ned_to_geodetic(goal[0], goal[1], own)
                out.append(geodetic_to_ned(lat, lon, target))
        return out


def geodetic_to_ned(lat_deg: float, lon_deg: float, origin: GeoPoint) -> tuple[float, float]:
    """``(north_m, east_m)`` of a point at the origin's altitude, seen from ``origin``."""
    n, e, _ = pymap3d.geodetic2ned(
        lat_deg, lon_deg, origin.alt_amsl_m, origin.lat_deg, origin.lon_deg, origin.alt_amsl_m
    )
    return float(n), float(e)


def ned_to_geodetic(north_m: float, east_m: float, origin: GeoPoint) -> tuple[float, float]:
    """``(lat_deg, lon_deg)`` of a horizontal NED point from ``origin``."""
    lat, lon, _ = pymap3d.ned2geodetic(
        north_m, east_m, 0.0, origin.lat_deg, origin.lon_deg, origin.alt_amsl_m
    )
    return float(lat), float(lon)


# ---------------------------------------------------------------------------- loading


def _check_profile(profile: Profile) -> list[Issue]:
    """Checks across fields (each field is already valid on its own)."""
    issues: list[Issue] = []
    safety = profile.safety
    params = profile.behaviour_params()
    if safety.max_altitude_m <= safety.min_altitude_m:
        issues.append(
            Issue(
                "safety.max_altitude_m",
                f"must be > safety.min_altitude_m = {show(safety.min_altitude_m)}"
                f" (got {show(safety.max_altitude_m)})",
            )
        )
    elif not safety.min_altitude_m <= params.altitude_m <= safety.max_altitude_m:
        set_here = profile.behaviour.altitude_m is not None
        issues.append(
            Issue(
                "behaviour.altitude_m",
                f"{show(params.altitude_m)} m{'' if set_here else ' (the default)'} is outside"
                f" the safety altitude band [{show(safety.min_altitude_m)},"
                f" {show(safety.max_altitude_m)}] m",
            )
        )
    if params.ttl_s < params.comm_period_s:
        issues.append(
            Issue(
                "behaviour.neighbor_ttl_s",
                f"must be >= comm_period_s = {show(params.comm_period_s)}"
                f" (got {show(params.ttl_s)}), or every neighbour expires between messages",
            )
        )
    radius = safety.geofence_radius_m
    for i, (n, e) in enumerate(profile.goals_ned()):
        distance = math.hypot(n, e)
        if distance > radius:
            issues.append(
                Issue(
                    f"mission.goals[{i}]",
                    f"is {distance:.1f} m from the origin, outside"
                    f" safety.geofence_radius_m = {show(radius)}",
                )
            )
    start = profile.vehicle.sim_start
    if start is not None and math.hypot(*start) > radius:
        issues.append(
            Issue(
                "vehicle.url",
                f"sim start is {math.hypot(*start):.1f} m from the origin, outside"
                f" safety.geofence_radius_m = {show(radius)}",
            )
        )
    return issues


def profile_from_document(
    document: dict[str, Any], source: str, base_dir: Path | str | None = None
) -> Profile:
    """Validate a parsed profile document; relative paths resolve against ``base_dir``."""
    try:
        profile = Profile.model_validate(document, context={"base_dir": base_dir})
    except ValidationError as exc:
        raise from_validation_error(source, exc, model=Profile, drop=GOAL_TAGS) from None
    issues = _check_profile(profile)
    if issues:
        raise ConfigError(source, issues)
    profile._source = source
    return profile


def load_profile(path: Path | str) -> Profile:
    """Read and validate a profile file; raises ``ConfigError``."""
    source, document = read_toml_file(path)
    return profile_from_document(document, source, Path(path).parent)


def load_profile_text(text: str, source_name: str, base_dir: Path | str | None = None) -> Profile:
    """Validate profile TOML given as text (relative paths resolve against ``base_dir``)."""
    return profile_from_document(parse_toml(text, source_name), source_name, base_dir)
