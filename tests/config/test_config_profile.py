"""Mission profiles: loading, defaults, and errors that name the file and the field."""

from __future__ import annotations

import math
import os
from pathlib import Path

import pytest
from pydantic import ValidationError

from swarm_agent.config import (
    ConfigError,
    GeoPoint,
    Profile,
    load_profile,
    load_profile_text,
    ned_to_geodetic,
)
from swarm_agent.core.params import BehaviourParams

ORIGIN = GeoPoint(lat_deg=50.685, lon_deg=10.938, alt_amsl_m=510.0)

SECTIONS = {
    "uav": "id = 1\n",
    "vehicle": 'url = "sim://?start=-10,-10"\n',
    "radio": 'url = "udp-broadcast://:47000"\n',
    "security": 'key_file = "fleet.key"\n',
    "mission": (
        "origin = { lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }\n"
        "goals = [[10.0, 10.0]]\n"
    ),
}


def profile_text(**changes: str | None) -> str:
    """A valid profile, with sections replaced (None drops one) or added."""
    sections: dict[str, str | None] = {**SECTIONS, **changes}
    return "".join(f"[{name}]\n{body}\n" for name, body in sections.items() if body is not None)


@pytest.fixture
def profile_dir(tmp_path: Path) -> Path:
    key = tmp_path / "fleet.key"
    key.write_bytes(os.urandom(32))
    key.chmod(0o600)
    return tmp_path


def write(directory: Path, text: str, name: str = "uav1.toml") -> Path:
    path = directory / name
    path.write_text(text, encoding="utf-8")
    return path


def error_of(directory: Path, text: str) -> ConfigError:
    path = write(directory, text)
    with pytest.raises(ConfigError) as info:
        load_profile(path)
    assert info.value.source == str(path)
    return info.value


def test_minimal_profile_loads_with_defaults(profile_dir: Path) -> None:
    profile = load_profile(write(profile_dir, profile_text()))
    assert isinstance(profile, Profile)
    assert (profile.id, profile.flock, profile.name) == (1, 0, "uav1")
    assert profile.vehicle.is_sim and profile.vehicle.sim_start == (-10.0, -10.0)
    assert profile.radio.url == "udp-broadcast://:47000"
    assert profile.mission.auto_start is False and profile.mission.land_at_end is True
    assert profile.safety.lost_link_action == "land"
    assert profile.safety.land_on_shutdown is True
    assert profile.logging.level == "info" and profile.logging.telemetry_hz == 5.0
    assert profile.behaviour_params() == BehaviourParams()
    assert profile.goals_ned() == [(10.0, 10.0)]
    assert profile.source == str(profile_dir / "uav1.toml")


def test_relative_paths_resolve_against_the_profile_directory(
    profile_dir: Path, tmp_path_factory: pytest.TempPathFactory, monkeypatch: pytest.MonkeyPatch
) -> None:
    path = write(profile_dir, profile_text(logging='dir = "logs/uav1"\n'))
    monkeypatch.chdir(tmp_path_factory.mktemp("elsewhere"))
    profile = load_profile(path)
    assert profile.key_file == profile_dir / "fleet.key"
    assert profile.logging.dir == profile_dir / "logs" / "uav1"


def test_default_log_directory_is_resolved_too(profile_dir: Path) -> None:
    profile = load_profile(write(profile_dir, profile_text()))
    assert profile.logging.dir == profile_dir / "logs"


def test_behaviour_keys_reach_behaviour_params(profile_dir: Path) -> None:
    text = profile_text(behaviour="max_speed_mps = 3\nreaction_distance_m = 15.0\n")
    params = load_profile(write(profile_dir, text)).behaviour_params()
    assert params.max_speed_mps == 3.0
    assert params.reaction_distance_m == 15.0
    assert params.flock_range == 7.5  # derived: half the reaction distance
    assert params.safety_distance_m == BehaviourParams().safety_distance_m


def test_negative_speed_names_file_field_and_value(profile_dir: Path) -> None:
    err = error_of(profile_dir, profile_text(behaviour="max_speed_mps = -1\n"))
    assert str(err) == f"{profile_dir / 'uav1.toml'}: behaviour.max_speed_mps: must be > 0 (got -1)"
    assert [(i.field, i.message) for i in err.issues] == [
        ("behaviour.max_speed_mps", "must be > 0 (got -1)")
    ]


@pytest.mark.parametrize(
    ("behaviour", "field", "fragment"),
    [
        ("gps_hacc_m = -0.5", "behaviour.gps_hacc_m", "must be >= 0 (got -0.5)"),
        ("altitude_m = 0", "behaviour.altitude_m", "must be > 0 (got 0)"),
        ("comm_period_s = inf", "behaviour.comm_period_s", "finite"),
        ("max_speed_mps = '2.0'", "behaviour.max_speed_mps", 'must be a number (got "2.0")'),
        ("max_speed_mps = true", "behaviour.max_speed_mps", "must be a number (got true)"),
        (
            "neighbor_ttl_s = 0.5",
            "behaviour.neighbor_ttl_s",
            "must be >= comm_period_s = 1 (got 0.5)",
        ),
    ],
)
def test_bad_behaviour_values(profile_dir: Path, behaviour: str, field: str, fragment: str) -> None:
    err = error_of(profile_dir, profile_text(behaviour=behaviour + "\n"))
    assert len(err.issues) == 1
    assert err.issues[0].field == field
    assert fragment in err.issues[0].message


def test_unknown_keys_are_errors_with_a_hint(profile_dir: Path) -> None:
    text = profile_text(behaviour="max_sped_mps = 2.0\n", extra="x = 1\n")
    err = error_of(profile_dir, text)
    by_field = {i.field: i.message for i in err.issues}
    assert by_field["behaviour.max_sped_mps"] == "unknown key (did you mean 'max_speed_mps'?)"
    assert by_field["extra"].startswith("unknown key")


def test_missing_sections_are_named(profile_dir: Path) -> None:
    err = error_of(profile_dir, profile_text(radio=None, security=None))
    assert {(i.field, i.message) for i in err.issues} == {
        ("radio", "is required"),
        ("security", "is required"),
    }


@pytest.mark.parametrize(
    ("section", "url", "fragment"),
    [
        ("vehicle", "mavlink://:14540", "unknown scheme 'mavlink'"),
        ("vehicle", "udp:14540", "must be a URL like"),
        ("vehicle", "udp://127.0.0.1", "needs a port"),
        ("vehicle", "udp://:99999", "port must be 1..65535"),
        ("vehicle", "serial://", "needs a device"),
        ("vehicle", "serial:///dev/ttyACM0:fast", "baud rate"),
        ("vehicle", "sim://?start=1", "start must be two numbers"),
        ("vehicle", "sim://host", "sim:// takes options only"),
        ("vehicle", "sim://?speed=3", "unknown option 'speed'"),
        ("vehicle", "serial:///dev/ttyACM0?baud=fast", "baud rate must be a positive integer"),
        ("radio", "udp://:47000", "unknown scheme 'udp'"),
        ("radio", "udp-broadcast://", "a port is required"),
        ("radio", "udp-multicast://10.0.0.1:47000", "224.0.0.0/4"),
        ("radio", "xbee://", "names no serial port"),
        ("radio", "xbee:///dev/ttyUSB0?baud=fast", "baud must be a positive integer"),
        ("radio", "mem://", "expected mem://NAME"),
        ("radio", "udp-broadcast://:47000?colour=red", "unknown option 'colour'"),
        # Fault options are checked on load, before anything connects.
        ("vehicle", "sim://?fault=gps_glitch:at_s=1", "fault[0].jump_m: is required"),
        ("vehicle", "udp://:14540?fault=loss:p=0.3", "'loss' is not a vehicle fault"),
        ("vehicle", "udp://:14540?fault=stale_telemetry:at_s=-1", "fault[0].at_s: must be >= 0"),
        ("vehicle", "udp://:14540?faults=stale_telemetry:at_s=1", "unknown option 'faults'"),
        ("radio", "udp-broadcast://:47000?fault=jam:p=1", "unknown fault kind 'jam'"),
        ("radio", "udp-broadcast://:47000?fault=stale_telemetry:at_s=1", "not a radio fault"),
        ("radio", "udp-broadcast://:47000?loss=1.5", "fault[0].p: must be <= 1"),
    ],
)
def test_bad_urls_are_named(profile_dir: Path, section: str, url: str, fragment: str) -> None:
    err = error_of(profile_dir, profile_text(**{section: f'url = "{url}"\n'}))
    assert len(err.issues) == 1
    assert err.issues[0].field == f"{section}.url"
    assert fragment in err.issues[0].message
    assert url in err.issues[0].message


def test_unknown_scheme_lists_the_known_ones(profile_dir: Path) -> None:
    err = error_of(profile_dir, profile_text(radio='url = "bluetooth://x"\n'))
    for scheme in ("udp-broadcast://", "udp-multicast://", "xbee://", "mem://"):
        assert scheme in err.issues[0].message


@pytest.mark.parametrize(
    ("vehicle", "radio"),
    [
        ("sim://", "mem://fleet"),
        ("udp://:14540", "udp-broadcast://192.168.1.255:47000"),
        ("udpin://0.0.0.0:14540", "udp-multicast://239.255.0.1:47000"),
        ("tcp://127.0.0.1:5760", "xbee:///dev/ttyUSB0?baud=115200"),
        ("serial:///dev/ttyACM0:921600", "xbee:///dev/ttyUSB0"),
        (
            "udp://:14540?fault=gps_glitch:at_s=20,jump_m=8;stale_telemetry:at_s=40",
            "udp-broadcast://:47000?loss=0.3&latency=0.5",
        ),
        ("tcp://127.0.0.1:5760?fault=task_raise:at_s=5", "mem://x?fault=silent:at_s=3"),
    ],
)
def test_good_urls_are_accepted(profile_dir: Path, vehicle: str, radio: str) -> None:
    text = profile_text(vehicle=f'url = "{vehicle}"\n', radio=f'url = "{radio}"\n')
    profile = load_profile(write(profile_dir, text))
    assert (profile.vehicle.url, profile.radio.url) == (vehicle, radio)
    assert profile.vehicle.sim_start is None


def test_missing_goal_is_an_error(profile_dir: Path) -> None:
    mission = "origin = { lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }\n"
    err = error_of(profile_dir, profile_text(mission=mission))
    assert [(i.field, i.message) for i in err.issues] == [("mission.goals", "is required")]
    err = error_of(profile_dir, profile_text(mission=mission + "goals = []\n"))
    assert err.issues[0].field == "mission.goals"
    assert "at least 1 item" in err.issues[0].message


@pytest.mark.parametrize(
    ("goals", "field", "fragment"),
    [
        ("[[1.0]]", "mission.goals[0]", "must be [north_m, east_m]"),
        ("[[1.0, 2.0], 5]", "mission.goals[1]", "a goal is [north_m, east_m] or {lat_deg"),
        ("[[1.0, 'x']]", "mission.goals[0][1]", "must be a number"),
        ("[{ lat_deg = 95.0, lon_deg = 10.938 }]", "mission.goals[0].lat_deg", "<= 90 (got 95)"),
        ("[{ lat_deg = 50.685 }]", "mission.goals[0].lon_deg", "is required"),
        ("[{ lat_deg = 50.685, lon = 1.0 }]", "mission.goals[0].lon", "unknown key"),
    ],
)
def test_bad_goals_are_named(profile_dir: Path, goals: str, field: str, fragment: str) -> None:
    mission = (
        f"origin = {{ lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }}\ngoals = {goals}\n"
    )
    err = error_of(profile_dir, profile_text(mission=mission))
    fields = {i.field: i.message for i in err.issues}
    assert field in fields
    assert fragment in fields[field]


def test_origin_latitude_out_of_range(profile_dir: Path) -> None:
    mission = (
        "origin = { lat_deg = -91, lon_deg = 10.9, alt_amsl_m = 510.0 }\ngoals = [[1.0, 1.0]]\n"
    )
    err = error_of(profile_dir, profile_text(mission=mission))
    assert [(i.field, i.message) for i in err.issues] == [
        ("mission.origin.lat_deg", "must be >= -90 (got -91)")
    ]


def test_goal_outside_the_geofence(profile_dir: Path) -> None:
    text = profile_text(safety="geofence_radius_m = 50.0\n")
    text = text.replace("goals = [[10.0, 10.0]]", "goals = [[10.0, 10.0], [60.0, 0.0]]")
    err = error_of(profile_dir, text)
    assert [i.field for i in err.issues] == ["mission.goals[1]"]
    assert "60.0 m from the origin" in err.issues[0].message


def test_a_faulty_sim_url_keeps_its_start(profile_dir: Path) -> None:
    url = "sim://?start=3,-4&fault=stale_telemetry:at_s=2&fault_seed=1"
    profile = load_profile(write(profile_dir, profile_text(vehicle=f'url = "{url}"\n')))
    assert profile.vehicle.url == url and profile.vehicle.sim_start == (3.0, -4.0)


def test_sim_start_outside_the_geofence(profile_dir: Path) -> None:
    text = profile_text(vehicle='url = "sim://?start=0,500"\n')
    err = error_of(profile_dir, text)
    assert [i.field for i in err.issues] == ["vehicle.url"]


def test_altitude_band(profile_dir: Path) -> None:
    err = error_of(
        profile_dir, profile_text(safety="min_altitude_m = 20.0\nmax_altitude_m = 10.0\n")
    )
    assert [i.field for i in err.issues] == ["safety.max_altitude_m"]
    err = error_of(profile_dir, profile_text(safety="max_altitude_m = 8.0\n"))
    assert [i.field for i in err.issues] == ["behaviour.altitude_m"]
    assert "(the default)" in err.issues[0].message


def test_safety_values_out_of_range(profile_dir: Path) -> None:
    text = profile_text(
        safety='battery_floor_pct = 120\nlost_link_action = "rtl"\ntelemetry_stale_s = 0\n'
    )
    fields = {i.field: i.message for i in error_of(profile_dir, text).issues}
    assert fields == {
        "safety.battery_floor_pct": "must be <= 100 (got 120)",
        "safety.lost_link_action": "must be 'land' or 'hold' (got \"rtl\")",
        "safety.telemetry_stale_s": "must be > 0 (got 0)",
    }


def test_identity_values(profile_dir: Path) -> None:
    fields = {
        i.field: i.message
        for i in error_of(profile_dir, profile_text(uav="id = 0\nflock = 1.5\n")).issues
    }
    assert fields == {"uav.id": "must be >= 1 (got 0)", "uav.flock": "must be an integer (got 1.5)"}


def test_missing_key_file(profile_dir: Path) -> None:
    err = error_of(profile_dir, profile_text(security='key_file = "nope.key"\n'))
    assert err.issues[0].field == "security.key_file"
    assert str(profile_dir / "nope.key") in err.issues[0].message
    assert "swarm-agent keygen" in err.issues[0].message


def test_key_file_that_is_a_directory(profile_dir: Path) -> None:
    (profile_dir / "keys").mkdir()
    err = error_of(profile_dir, profile_text(security='key_file = "keys"\n'))
    assert "not a regular file" in err.issues[0].message


def test_bad_toml_names_the_file_and_line(profile_dir: Path) -> None:
    err = error_of(profile_dir, profile_text() + "[behaviour\nmax_speed_mps = 2\n")
    assert len(err.issues) == 1 and err.issues[0].field == ""
    assert str(err).startswith(f"{profile_dir / 'uav1.toml'}: invalid TOML: ")
    assert "line" in str(err)


def test_missing_file_and_directory(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nowhere\.toml: no such file$"):
        load_profile(tmp_path / "nowhere.toml")
    with pytest.raises(ConfigError, match="is a directory"):
        load_profile(tmp_path)


def test_not_utf8(tmp_path: Path) -> None:
    path = tmp_path / "uav1.toml"
    path.write_bytes(b"[uav]\nname = '\xff'\n")
    with pytest.raises(ConfigError, match="not UTF-8"):
        load_profile(path)


def test_all_problems_reported_at_once(profile_dir: Path) -> None:
    text = profile_text(uav="id = -3\n", behaviour="max_speed_mps = 0\n", radio='url = "x://y"\n')
    err = error_of(profile_dir, text)
    assert {i.field for i in err.issues} == {"uav.id", "behaviour.max_speed_mps", "radio.url"}
    assert len(str(err).splitlines()) == 3


@pytest.mark.parametrize(
    ("north", "east"), [(0.0, 0.0), (40.0, 0.0), (-25.5, 13.25), (120.0, -80.0)]
)
def test_latlon_goal_round_trip(profile_dir: Path, north: float, east: float) -> None:
    lat, lon = ned_to_geodetic(north, east, ORIGIN)
    mission = (
        "origin = { lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }\n"
        f"goals = [{{ lat_deg = {lat!r}, lon_deg = {lon!r} }}, [{north!r}, {east!r}]]\n"
    )
    profile = load_profile(write(profile_dir, profile_text(mission=mission)))
    (n_geo, e_geo), (n_ned, e_ned) = profile.goals_ned()
    assert math.hypot(n_geo - north, e_geo - east) < 1e-6
    assert (n_ned, e_ned) == (north, east)


def test_goals_seen_from_another_origin(profile_dir: Path) -> None:
    profile = load_profile(write(profile_dir, profile_text()))
    lat, lon = ned_to_geodetic(100.0, 0.0, ORIGIN)
    other = GeoPoint(lat_deg=lat, lon_deg=lon, alt_amsl_m=ORIGIN.alt_amsl_m)
    ((n, e),) = profile.goals_ned(other)
    assert math.hypot(n - (10.0 - 100.0), e - 10.0) < 0.01
    # Sanity of the conversion itself: 100 m north is about 0.0009 degrees of latitude.
    assert lat - ORIGIN.lat_deg == pytest.approx(100.0 / 111_200.0, rel=0.01)


def test_load_profile_text(profile_dir: Path) -> None:
    profile = load_profile_text(profile_text(), "inline.toml", base_dir=profile_dir)
    assert profile.source == "inline.toml"
    assert profile.key_file == profile_dir / "fleet.key"
    with pytest.raises(ConfigError, match=r"^inline\.toml: behaviour\.max_speed_mps: "):
        load_profile_text(
            profile_text(behaviour="max_speed_mps = -2\n"), "inline.toml", base_dir=profile_dir
        )


def test_profile_is_frozen(profile_dir: Path) -> None:
    profile = load_profile(write(profile_dir, profile_text()))
    with pytest.raises(ValidationError, match="frozen"):
        profile.uav.id = 2


def test_a_setting_the_agent_would_not_honour_is_refused(profile_dir: Path) -> None:
    err = error_of(profile_dir, profile_text(safety="land_on_shutdown = false\n"))
    assert [i.field for i in err.issues] == ["safety.land_on_shutdown"]
    assert "not supported" in str(err)
    assert load_profile(write(profile_dir, profile_text(safety="land_on_shutdown = true\n")))


def test_landing_key_reaches_behaviour_params_and_names_the_allowed_values(
    profile_dir: Path,
) -> None:
    assert load_profile(write(profile_dir, profile_text())).behaviour_params().landing == "goal"
    text = profile_text(behaviour='landing = "pads"\n')
    assert load_profile(write(profile_dir, text)).behaviour_params().landing == "pads"
    err = error_of(profile_dir, profile_text(behaviour='landing = "spiral"\n'))
    assert [i.field for i in err.issues] == ["behaviour.landing"]
    assert '"goal", "pads"' in err.issues[0].message and '"spiral"' in err.issues[0].message
