"""Fleet files: defaults, per-host overrides, the deployed profile, and errors that name
the file and the field."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from swarm_agent.cli import main
from swarm_agent.config.errors import ConfigError
from swarm_agent.config.profile import load_profile
from swarm_agent.core.messages import Keyring
from swarm_agent.fleet.config import deployed_profile, load_fleet
from swarm_agent.runtime.keys import new_key, write_keyfile

PROFILE = """
[uav]
id = {uav_id}

[vehicle]
url = "sim://?start=0,0"

[radio]
url = "udp-broadcast://127.255.255.255:47000"

[security]
key_file = "../keys/other.key"

[mission]
origin = {{ lat_deg = 50.685, lon_deg = 10.938, alt_amsl_m = 510.0 }}
goals = [[10.0, 0.0], {{ lat_deg = 50.6851, lon_deg = 10.938 }}]
auto_start = true

[behaviour]
max_speed_mps = 2.5

[logging]
dir = "logs/uav{uav_id}"
"""


@pytest.fixture
def fleet_dir(tmp_path: Path) -> Path:
    (tmp_path / "keys").mkdir()
    write_keyfile(tmp_path / "keys" / "fleet.key", Keyring({1: new_key()}))
    write_keyfile(tmp_path / "keys" / "other.key", Keyring({2: new_key()}))
    (tmp_path / "profiles").mkdir()
    for i in (1, 2):
        (tmp_path / "profiles" / f"uav{i}.toml").write_text(PROFILE.format(uav_id=i))
    (tmp_path / "id_test").write_text("not really a key\n")
    return tmp_path


def fleet_text(extra_fleet: str = "", hosts: str = "") -> str:
    return f"""
[fleet]
key_file = "keys/fleet.key"
ssh_key = "id_test"
user = "swarm"
workdir = "~/swarm"
{extra_fleet}

[[host]]
name = "uav1"
address = "10.0.0.1"
profile = "profiles/uav1.toml"

[[host]]
name = "uav2"
address = "uav2.local"
port = 2222
user = "pi"
workdir = "/opt/swarm"
swarm_agent = "/opt/swarm/.venv/bin/swarm-agent"
profile = "profiles/uav2.toml"
{hosts}
"""


def write(d: Path, text: str) -> Path:
    path = d / "fleet.toml"
    path.write_text(text)
    return path


def errors(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load_fleet(path)
    return str(info.value)


def test_defaults_and_overrides(fleet_dir: Path) -> None:
    fleet = load_fleet(write(fleet_dir, fleet_text()))
    one, two = fleet.hosts
    assert (one.name, one.address, one.port, one.user) == ("uav1", "10.0.0.1", 22, "swarm")
    assert one.workdir == "~/swarm" and one.command == ("swarm-agent",)
    assert one.ssh_key == fleet_dir / "id_test"
    assert one.known_hosts is None  # ssh's default file
    assert (two.port, two.user, two.workdir) == (2222, "pi", "/opt/swarm")
    assert two.command == ("/opt/swarm/.venv/bin/swarm-agent",)
    assert (one.uav_id, two.uav_id) == (1, 2)
    assert one.log_name == "uav1.jsonl"
    assert fleet.key_bytes == (fleet_dir / "keys" / "fleet.key").read_bytes()
    assert [h.name for h in fleet.select(["uav2"])] == ["uav2"]
    with pytest.raises(ValueError, match="no host named 'uav9'"):
        fleet.select(["uav9"])


def test_deployed_profile_points_at_the_deployed_key_and_logs(fleet_dir: Path) -> None:
    profile = fleet_dir / "profiles" / "uav1.toml"
    text, uav_id = deployed_profile(profile, fleet_dir / "keys" / "fleet.key")
    assert uav_id == 1
    doc = tomllib.loads(text)
    original = tomllib.loads(profile.read_text())
    assert doc["security"] == {"key_file": "fleet.key"}
    assert doc["logging"] == {"dir": "logs"}
    for section in ("uav", "vehicle", "radio", "mission", "behaviour"):
        assert doc[section] == original[section]
    # It loads as a profile once the key sits beside it, as on the host.
    host = fleet_dir / "host"
    host.mkdir()
    (host / "profile.toml").write_text(text)
    write_keyfile(host / "fleet.key", Keyring({1: new_key()}))
    loaded = load_profile(host / "profile.toml")
    assert loaded.key_file == host / "fleet.key"
    assert loaded.logging.dir == host / "logs"


def test_known_hosts_path_or_false(fleet_dir: Path) -> None:
    (fleet_dir / "kh").write_text("")
    fleet = load_fleet(write(fleet_dir, fleet_text('known_hosts = "kh"')))
    assert fleet.hosts[0].known_hosts == fleet_dir / "kh"
    fleet = load_fleet(write(fleet_dir, fleet_text("known_hosts = false")))
    assert fleet.hosts[0].known_hosts is False
    msg = errors(write(fleet_dir, fleet_text("known_hosts = true")))
    assert "fleet.known_hosts: must be a path or false" in msg
    msg = errors(write(fleet_dir, fleet_text('known_hosts = "missing"')))
    assert "fleet.known_hosts: no such file" in msg


@pytest.mark.parametrize(
    ("extra", "expected"),
    [
        ('workdir = "swarm"', "fleet.workdir: must be an absolute path or start with ~/"),
        ('workdir = "~bob/x"', "fleet.workdir: must be an absolute path or start with ~/"),
        ('workdir = "/a\\nb"', "fleet.workdir: must not contain NUL or line breaks"),
        ('user = "root; rm -rf /"', "fleet.user: must be a user name"),
        ('user = "root\\n"', "fleet.user: must be a user name"),
        ("port = 0", "fleet.port: must be >= 1"),
        ("swarm_agent = []", "fleet.swarm_agent: must be a command"),
        ('swarm_agent = ["a\\nb"]', "fleet.swarm_agent: must be a command"),
        ("stop_timeout_s = -1", "fleet.stop_timeout_s: must be > 0"),
        ("colour = 1", "fleet.colour: unknown key"),
    ],
)
def test_bad_fleet_values_name_the_field(fleet_dir: Path, extra: str, expected: str) -> None:
    text = fleet_text().replace('workdir = "~/swarm"\n', "") if "workdir" in extra else fleet_text()
    if "user" in extra:
        text = text.replace('user = "swarm"\n', "")
    msg = errors(write(fleet_dir, text.replace("[fleet]\n", f"[fleet]\n{extra}\n")))
    assert msg.startswith(str(fleet_dir / "fleet.toml") + ": ")
    assert expected in msg, msg


def test_bad_hosts_name_the_host(fleet_dir: Path) -> None:
    msg = errors(
        write(
            fleet_dir,
            fleet_text(
                hosts="""
[[host]]
name = "../evil"
address = "10.0.0.3"
profile = "profiles/uav1.toml"

[[host]]
name = "uav1"
address = "$(reboot)"
profile = "nope.toml"
"""
            ),
        )
    )
    assert "host[2] (../evil).name: must be letters, digits" in msg
    assert "host[3] (uav1).address: must be a host name or an IP address" in msg


def test_duplicates_missing_files_and_bad_profiles(fleet_dir: Path) -> None:
    (fleet_dir / "profiles" / "bad.toml").write_text(
        PROFILE.format(uav_id=3).replace("max_speed_mps = 2.5", "max_speed_mps = -1")
    )
    hosts = """
[[host]]
name = "uav1"
address = "10.0.0.3"
profile = "profiles/uav1.toml"

[[host]]
name = "uav4"
address = "10.0.0.4"
profile = "profiles/bad.toml"
ssh_key = "missing_key"

[[host]]
name = "uav5"
address = "10.0.0.5"
profile = "profiles/none.toml"
"""
    msg = errors(write(fleet_dir, fleet_text(hosts=hosts)))
    assert "host[2] (uav1).name: duplicate: also host[0]" in msg
    assert "host[2] (uav1).profile: UAV id 1 is also host uav1's" in msg
    assert "host[3] (uav4).ssh_key: no such file" in msg
    assert "host[3] (uav4).profile: " in msg and "behaviour.max_speed_mps: must be > 0" in msg
    assert "host[4] (uav5).profile: " in msg and "none.toml: no such file" in msg


def test_an_unsafe_or_missing_fleet_key_is_refused(fleet_dir: Path) -> None:
    (fleet_dir / "keys" / "fleet.key").chmod(0o644)
    msg = errors(write(fleet_dir, fleet_text()))
    assert "fleet.key_file: key file" in msg and "chmod 600" in msg
    msg = errors(write(fleet_dir, fleet_text().replace("keys/fleet.key", "keys/gone.key")))
    assert "fleet.key_file: key file" in msg and "does not exist" in msg


def test_cli_exits_2_on_a_bad_fleet_file(
    fleet_dir: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = write(fleet_dir, fleet_text("port = 70000"))
    assert main(["fleet", "check", str(path)]) == 2
    err = capsys.readouterr().err
    assert "fleet.port: must be <= 65535" in err
    assert main(["fleet", "check", str(fleet_dir / "absent.toml")]) == 2
    assert "absent.toml: no such file" in capsys.readouterr().err


def test_the_example_fleet_file_is_valid(tmp_path: Path) -> None:
    profiles = Path(__file__).resolve().parents[2] / "profiles"
    for i in (1, 2, 3, 4):
        (tmp_path / f"uav{i}.toml").write_text((profiles / f"uav{i}.toml").read_text())
    write_keyfile(tmp_path / "fleet.key", Keyring({1: new_key()}))
    (tmp_path / "id").write_text("")
    (tmp_path / "kh").write_text("")
    text = (profiles / "fleet.example.toml").read_text()
    # The example names the user's own ssh files; stand-ins here.
    text = text.replace('"~/.ssh/id_ed25519"', '"id"').replace('"~/.ssh/known_hosts"', '"kh"')
    fleet = load_fleet(write(tmp_path, text))
    assert [h.uav_id for h in fleet.hosts] == [1, 2, 3, 4]
    assert fleet.hosts[2].user == "pi" and fleet.hosts[2].workdir == "/home/pi/swarm"
    assert fleet.hosts[0].command == ("/opt/swarm/.venv/bin/swarm-agent",)
