"""``swarm-agent keygen``: create, refuse to overwrite, rotate with --add."""

from __future__ import annotations

import stat
import subprocess
import sys
from pathlib import Path

import pytest

from swarm_agent.cli import main
from swarm_agent.runtime.keys import load_keyring


def test_creates_a_0600_key_file(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "fleet.key"
    assert main(["keygen", str(out)]) == 0
    assert stat.S_IMODE(out.stat().st_mode) == 0o600
    ring = load_keyring(out)
    assert list(ring) == [1] and ring.send_key_id == 1
    printed = capsys.readouterr().out
    assert "send key 1" in printed and ring.send_key.hex() not in printed


def test_key_id_option(tmp_path: Path) -> None:
    out = tmp_path / "fleet.key"
    assert main(["keygen", str(out), "--key-id", "42"]) == 0
    assert load_keyring(out).send_key_id == 42


def test_refuses_to_overwrite_without_force(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fleet.key"
    assert main(["keygen", str(out)]) == 0
    first = load_keyring(out)
    assert main(["keygen", str(out)]) == 2
    assert "already exists" in capsys.readouterr().err
    assert load_keyring(out) == first
    assert main(["keygen", str(out), "--force"]) == 0
    assert load_keyring(out) != first


def test_add_rotates(tmp_path: Path) -> None:
    out = tmp_path / "fleet.key"
    assert main(["keygen", str(out)]) == 0
    old = load_keyring(out)
    assert main(["keygen", str(out), "--add"]) == 0
    ring = load_keyring(out)
    assert list(ring) == [1, 2] and ring.send_key_id == 2
    assert ring.keys[1] == old.keys[1]
    assert main(["keygen", str(out), "--add", "--key-id", "9"]) == 0
    assert load_keyring(out).send_key_id == 9
    assert stat.S_IMODE(out.stat().st_mode) == 0o600


@pytest.mark.parametrize(
    ("argv", "error"),
    [
        (["--add"], "does not exist"),
        (["--key-id", "256"], "--key-id must be 0–255"),
        (["--key-id", "-1"], "--key-id must be 0–255"),
    ],
)
def test_bad_input_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], argv: list[str], error: str
) -> None:
    assert main(["keygen", str(tmp_path / "k"), *argv]) == 2
    assert error in capsys.readouterr().err


def test_add_existing_key_id_and_unsafe_file(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "fleet.key"
    assert main(["keygen", str(out)]) == 0
    assert main(["keygen", str(out), "--add", "--key-id", "1"]) == 2
    assert "key id 1 already exists" in capsys.readouterr().err
    out.chmod(0o644)
    assert main(["keygen", str(out), "--add"]) == 2
    assert "group/others" in capsys.readouterr().err


def test_missing_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["keygen", str(tmp_path / "no" / "such" / "k")]) == 2
    assert "cannot create key file" in capsys.readouterr().err


def test_entry_point_runs(tmp_path: Path) -> None:
    out = tmp_path / "fleet.key"
    r = subprocess.run(
        [sys.executable, "-m", "swarm_agent", "keygen", str(out)], capture_output=True, text=True
    )
    assert r.returncode == 0, r.stderr
    assert load_keyring(out).send_key_id == 1
