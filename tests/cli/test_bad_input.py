"""Every verb refuses bad input: bad arguments, missing files, unreadable files (a
directory where a file belongs, or bytes that are not what they should be — the tests
run as root, so chmod 000 would not stop a read) → exit code 2, a clear message on
stderr naming what is wrong, no traceback, and nothing started or written."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import pytest

from swarm_agent.cli import VERBS, main

ROOT = Path(__file__).resolve().parents[2]
CA2 = str(ROOT / "scenarios" / "ca2.toml")
QUICK = str(ROOT / "scenarios" / "grids" / "quick.toml")
UAV1 = ROOT / "profiles" / "uav1.toml"


@pytest.fixture
def here(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Path:
    """A working directory with a zoo of bad inputs."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "adir").mkdir()
    (tmp_path / "afile").write_text("just text\n")
    (tmp_path / "bad.toml").write_text('name = "x"\n[[[\n')
    (tmp_path / "binary.toml").write_bytes(b"\xff\xfe\x00garbage")
    (tmp_path / "badfault.toml").write_text(
        'name = "x"\nduration_limit_s = 10\n[[uav]]\nid = 1\nstart = [0, 0]\n'
        'goals = [[10, 0]]\n[[fault]]\nkind = "lozz"\n'
    )
    (tmp_path / "grid_bad_scenario.toml").write_text('[[setup]]\nscenario = "badfault.toml"\n')
    (tmp_path / "grid_dir_scenario.toml").write_text('[[setup]]\nscenario = "adir"\n')
    (tmp_path / "grid_binary_scenario.toml").write_text('[[setup]]\nscenario = "binary.toml"\n')
    key = tmp_path / "short.key"
    key.write_text("swarm-agent-keys v1\nsend 1\n1 abcd\n")
    key.chmod(0o600)
    open_key = tmp_path / "open.key"
    open_key.write_text("swarm-agent-keys v1\n1 " + "00" * 32 + "\n")
    open_key.chmod(0o644)
    assert main(["keygen", str(tmp_path / "good.key")]) == 0
    profile = UAV1.read_text().replace('key_file = "fleet.key"', 'key_file = "missing.key"')
    (tmp_path / "profile_missing_key.toml").write_text(profile)
    profile = UAV1.read_text().replace('key_file = "fleet.key"', 'key_file = "good.key"')
    for name, url in (
        ("vehicle_fault", "sim://?start=-10,-10&fault=gps_glitch:at_s=1"),
        ("vehicle_radio_fault", "sim://?start=-10,-10&fault=loss:p=0.5"),
    ):
        (tmp_path / f"profile_{name}.toml").write_text(
            profile.replace('url = "sim://?start=-10,-10"', f'url = "{url}"')
        )
    return tmp_path


def _available(verb: str) -> bool:
    return importlib.util.find_spec(VERBS[verb]) is not None


# (verb arguments, what stderr must say, paths that must not exist afterwards)
CASES: list[tuple[list[str], str, list[str]]] = [
    (["run"], "required: --profile", []),
    (["run", "--profile", "missing.toml"], "missing.toml: no such file", []),
    (["run", "--profile", "adir"], "adir: is a directory", []),
    (["run", "--profile", "bad.toml"], "bad.toml: invalid TOML", []),
    (["run", "--profile", "binary.toml"], "binary.toml: not UTF-8", []),
    (["run", "--profile", "afile"], "invalid TOML", []),
    (["run", "--profile", "profile_missing_key.toml"], "missing.key", []),
    (["run", "--profile", "profile_vehicle_fault.toml"], "fault[0].jump_m: is required", []),
    (
        ["run", "--profile", "profile_vehicle_radio_fault.toml"],
        "vehicle.url: vehicle url 'sim://?start=-10,-10&fault=loss:p=0.5': fault[0].kind: "
        "'loss' is not a vehicle fault (on a vehicle URL: gps_glitch, stale_telemetry, "
        "task_raise)",
        [],
    ),
    (["sim", CA2], "required: --out", []),
    (["sim", "--out", "o"], "required: scenario", ["o"]),
    (["sim", "missing.toml", "--out", "o"], "missing.toml: no such file", ["o"]),
    (["sim", "adir", "--out", "o"], "adir: is a directory", ["o"]),
    (["sim", "bad.toml", "--out", "o"], "bad.toml: invalid TOML", ["o"]),
    (["sim", "binary.toml", "--out", "o"], "not UTF-8", ["o"]),
    (["sim", "badfault.toml", "--out", "o"], 'fault[0].kind: unknown fault kind "lozz"', ["o"]),
    (["sim", CA2, "--out", "o", "--seed", "-1"], "--seed must be >= 0", ["o"]),
    (["sim", CA2, "--out", "o", "--seed", "x"], "invalid int value", ["o"]),
    (["sim", CA2, "--out", "afile"], "afile: exists and is not a directory", []),
    (["sweep", "missing.toml", "--out", "o"], "missing.toml: file not found", ["o"]),
    (["sweep", "bad.toml", "--out", "o"], "invalid TOML", ["o"]),
    (["sweep", "badfault.toml", "--out", "o"], "unknown key(s)", ["o"]),
    (["sweep", QUICK, "--out", "o", "--repeat", "0"], "--repeat must be ≥ 1", ["o"]),
    (["sweep", QUICK, "--out", "o", "--jobs", "0"], "--jobs must be ≥ 1", ["o"]),
    (["sweep", QUICK, "--out", "o", "--figures"], "--figures needs --keep-runs", ["o"]),
    (["sweep", QUICK, "--out", "o", "--only", "("], "bad regular expression", ["o"]),
    (["report", "missing"], "missing: not a directory", []),
    (["report", "afile"], "afile: not a directory", []),
    (["report", "adir"], "runs.csv", []),
    (["sitl", "missing.toml", "--out", "o"], "missing.toml: no such file", ["o"]),
    (["sitl", "bad.toml", "--out", "o"], "invalid TOML", ["o"]),
    (["sitl", "badfault.toml", "--out", "o"], "unknown fault kind", ["o"]),
    (["sitl", CA2, "--out", "o", "--seed", "-1"], "--seed must be >= 0", ["o"]),
    (["sitl", CA2, "--out", "o", "--param", "X"], "--param: expected NAME=VALUE", ["o"]),
    (["sitl", CA2, "--out", "o", "--start-timeout", "0"], "--start-timeout must be > 0", ["o"]),
    (
        ["sitl", CA2, "--out", "o", "--autopilot", "px4", "--px4-build", "adir"],
        "no executable adir/bin/px4",
        ["o"],
    ),
    (["sitl", CA2, "--out", "o", "--autopilot", "ardu"], "invalid choice: 'ardu'", ["o"]),
    (["autopilot-sim", "--connect", "udpout://127.0.0.1:9"], "required: --origin", []),
    (
        ["autopilot-sim", "--connect", "udpout://127.0.0.1:9", "--origin", "a,b,c"],
        "--origin: expected 3 comma-separated numbers",
        [],
    ),
    (
        ["autopilot-sim", "--connect", "udpout://127.0.0.1:9", "--origin", "95,8,500"],
        "latitude must be within",
        [],
    ),
    (
        [
            "autopilot-sim",
            "--connect",
            "udpout://127.0.0.1:9",
            "--origin",
            "47,8,500",
            "--start",
            "1",
        ],
        "--start: expected 2 comma-separated numbers",
        [],
    ),
    (
        [
            "autopilot-sim",
            "--connect",
            "udpout://127.0.0.1:9",
            "--origin",
            "47,8,500",
            "--sysid",
            "0",
        ],
        "sysid: must be within 1..254",
        [],
    ),
    (
        [
            "autopilot-sim",
            "--connect",
            "udpout://127.0.0.1:9",
            "--origin",
            "47,8,500",
            "--param",
            "X",
        ],
        "--param: expected NAME=VALUE",
        [],
    ),
    (["base", "start", "--radio", "udp-broadcast://:47000"], "required: --key", []),
    (
        ["base", "fly", "--radio", "udp-broadcast://:47000", "--key", "good.key"],
        "invalid choice",
        [],
    ),
    (
        ["base", "start", "--radio", "udp-broadcast://:47000", "--key", "missing.key"],
        "key file missing.key does not exist",
        [],
    ),
    (
        ["base", "start", "--radio", "udp-broadcast://:47000", "--key", "adir"],
        "key file adir is not a regular file",
        [],
    ),
    (
        ["base", "start", "--radio", "udp-broadcast://:47000", "--key", "short.key"],
        "short.key: line 3: key 1 has 2 bytes",
        [],
    ),
    (
        ["base", "start", "--radio", "udp-broadcast://:47000", "--key", "open.key"],
        "accessible by group/others",
        [],
    ),
    (["base", "start", "--radio", "bogus://x", "--key", "good.key"], "unknown scheme 'bogus'", []),
    (
        [
            "base",
            "start",
            "--radio",
            "udp-broadcast://:47000",
            "--key",
            "good.key",
            "--repeat",
            "0",
        ],
        "--repeat must be >= 1",
        [],
    ),
    (
        [
            *["base", "start", "--radio", "udp-broadcast://:47000", "--key", "good.key"],
            "--expect",
            "1,x",
        ],
        "--expect: 'x' is not a UAV id",
        [],
    ),
    (
        [
            *["base", "land", "--radio", "udp-broadcast://:47000", "--key", "good.key"],
            "--expect",
            "4-2",
        ],
        "must be UAV ids 1..65535, low to high",
        [],
    ),
    (
        [
            *["base", "stop", "--radio", "udp-broadcast://:47000", "--key", "good.key"],
            "--target",
            "3",
            "--expect",
            "1",
        ],
        "--expect names UAVs other than --target 3",
        [],
    ),
    (
        ["base", "land", "--radio", "udp-broadcast://:47000", "--key", "good.key", "--hops", "300"],
        "--hops must be 0..255",
        [],
    ),
    (
        [
            "base",
            "land",
            "--radio",
            "udp-broadcast://:47000?fault=starve:block_s=1,every_s=2",
            "--key",
            "good.key",
        ],
        "'starve' is not a radio fault",
        [],
    ),
    (["fleet", "check", "missing.toml"], "missing.toml: no such file", []),
    (["fleet", "check", "adir"], "adir: is a directory", []),
    (["fleet", "check", "bad.toml"], "invalid TOML", []),
    (["fleet", "explode", "afile"], "invalid choice: 'explode'", []),
    (["distances"], "required: --max-speed", []),
    (["distances", "--max-speed", "-1"], "--max-speed: must be > 0", []),
    (["distances", "--max-speed", "abc"], "invalid float value: 'abc'", []),
    (["distances", "--max-speed", "2", "--accel", "0"], "--accel: must be > 0", []),
    (["keygen", "k1", "--key-id", "300"], "--key-id must be 0–255", ["k1"]),
    (["keygen", "nodir/sub/key"], "nodir/sub/key", ["nodir"]),
    (["keygen", "adir"], "adir already exists", []),
    (["keygen", "--add", "missing.key"], "key file missing.key does not exist", ["missing.key"]),
    (["keygen", "--add", "short.key"], "key 1 has 2 bytes", []),
    (["demo", "--scenario", "missing.toml", "--out", "o"], "missing.toml: no such file", ["o"]),
    (["demo", "--scenario", "bad.toml", "--out", "o"], "invalid TOML", ["o"]),
    (["demo", "--scenario", "badfault.toml", "--out", "o"], "unknown fault kind", ["o"]),
    (["demo", "--seed", "x"], "invalid int value", ["out"]),
    (["frobnicate"], "invalid choice: 'frobnicate'", []),
    ([], "VERB", []),
    # Sweep grids: a directory, a non-UTF-8 file or a bad scenario named by a grid, and
    # --out naming a file, are refused before any run starts.
    (["sweep", "adir", "--out", "o"], "adir", ["o"]),
    (["sweep", QUICK, "--out", "afile"], "afile", []),
    (
        ["sweep", "grid_bad_scenario.toml", "--out", "o", "--jobs", "1", "--no-progress"],
        "unknown fault kind",
        ["o"],
    ),
    (
        ["sweep", "grid_dir_scenario.toml", "--out", "o", "--jobs", "1", "--no-progress"],
        "adir",
        ["o"],
    ),
    (
        ["sweep", "grid_binary_scenario.toml", "--out", "o", "--jobs", "1", "--no-progress"],
        "UTF-8",
        ["o"],
    ),
]


def _run(argv: list[str], capsys: pytest.CaptureFixture[str]) -> tuple[int, str]:
    try:
        code = main(argv)
    except SystemExit as exc:  # argparse
        code = exc.code if isinstance(exc.code, int) else 2
    return code, capsys.readouterr().err


def _check(
    here: Path,
    argv: list[str],
    expected: str,
    absent: list[str],
    capsys: pytest.CaptureFixture[str],
) -> None:
    if argv and argv[0] in VERBS and not _available(argv[0]):
        pytest.skip(f"verb {argv[0]} is not in this build")
    before = sorted(p.name for p in here.iterdir())
    code, err = _run(argv, capsys)
    assert code == 2, err
    assert expected in err
    assert "Traceback" not in err
    for name in absent:
        assert not (here / name).exists(), f"{name} was created"
    assert sorted(p.name for p in here.iterdir()) == before, "something was written"


@pytest.mark.parametrize(("argv", "expected", "absent"), CASES, ids=[" ".join(c[0]) for c in CASES])
def test_bad_input_exits_2_with_a_message(
    here: Path,
    argv: list[str],
    expected: str,
    absent: list[str],
    capsys: pytest.CaptureFixture[str],
) -> None:
    _check(here, argv, expected, absent, capsys)


def test_every_verb_has_a_bad_input_case() -> None:
    covered = {c[0][0] for c in CASES if c[0]}
    assert set(VERBS) <= covered
