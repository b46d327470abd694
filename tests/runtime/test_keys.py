"""Key files on disk: permissions, errors naming the file, atomic rewrite."""

from __future__ import annotations

import os
import stat
from pathlib import Path

import pytest

from swarm_agent.core.messages import Keyring, keyfile_bytes
from swarm_agent.runtime.keys import KeyFileError, load_keyring, new_key, write_keyfile

K1 = bytes(range(32))
K2 = bytes(range(1, 33))


def mode(p: Path) -> int:
    return stat.S_IMODE(p.stat().st_mode)


def test_write_then_load(tmp_path: Path) -> None:
    p = tmp_path / "fleet.key"
    ring = Keyring({1: K1})
    write_keyfile(p, ring)
    assert mode(p) == 0o600
    assert load_keyring(p) == ring


def test_write_ignores_a_permissive_umask(tmp_path: Path) -> None:
    old = os.umask(0)
    try:
        write_keyfile(tmp_path / "a.key", Keyring({1: K1}))
        write_keyfile(tmp_path / "a.key", Keyring({1: K2}), overwrite=True)
    finally:
        os.umask(old)
    assert mode(tmp_path / "a.key") == 0o600


def test_write_refuses_to_overwrite(tmp_path: Path) -> None:
    p = tmp_path / "fleet.key"
    write_keyfile(p, Keyring({1: K1}))
    with pytest.raises(KeyFileError, match=f"{p} already exists"):
        write_keyfile(p, Keyring({1: K2}))
    assert load_keyring(p).send_key == K1


def test_rotation_rewrite(tmp_path: Path) -> None:
    p = tmp_path / "fleet.key"
    write_keyfile(p, Keyring({1: K1}))
    p.chmod(0o644)  # even a file that was too open ends up 0600 after a rewrite
    rotated = Keyring({1: K1}).with_key(2, K2)
    write_keyfile(p, rotated, overwrite=True)
    assert mode(p) == 0o600
    got = load_keyring(p)
    assert got.send_key_id == 2 and set(got.keys) == {1, 2}
    assert [f.name for f in tmp_path.iterdir()] == ["fleet.key"]  # no temp file left


@pytest.mark.parametrize("bad_mode", [0o640, 0o604, 0o660, 0o606])
def test_load_refuses_group_or_other_access(tmp_path: Path, bad_mode: int) -> None:
    p = tmp_path / "fleet.key"
    write_keyfile(p, Keyring({1: K1}))
    p.chmod(bad_mode)
    with pytest.raises(KeyFileError, match=rf"{p} is accessible by group/others .*chmod 600"):
        load_keyring(p)


def test_load_accepts_owner_read_only(tmp_path: Path) -> None:
    p = tmp_path / "fleet.key"
    write_keyfile(p, Keyring({1: K1}))
    p.chmod(0o400)
    assert load_keyring(p) == Keyring({1: K1})


def test_load_missing_file_names_it(tmp_path: Path) -> None:
    p = tmp_path / "nope.key"
    with pytest.raises(KeyFileError, match=f"{p} does not exist.*keygen"):
        load_keyring(p)


def test_load_directory_is_refused(tmp_path: Path) -> None:
    with pytest.raises(KeyFileError, match="not a regular file"):
        load_keyring(tmp_path)


def test_load_malformed_names_file_and_line(tmp_path: Path) -> None:
    p = tmp_path / "fleet.key"
    fd = os.open(p, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, keyfile_bytes(Keyring({1: K1})) + b"2 xyz\n")
    os.close(fd)
    with pytest.raises(KeyFileError, match=f"{p}: line 5: key 2 is not hexadecimal"):
        load_keyring(p)


def test_load_binary_garbage(tmp_path: Path) -> None:
    p = tmp_path / "fleet.key"
    fd = os.open(p, os.O_WRONLY | os.O_CREAT, 0o600)
    os.write(fd, b"\xff\xfe\x00")
    os.close(fd)
    with pytest.raises(KeyFileError, match="not an ASCII text key file"):
        load_keyring(p)


def test_new_key_is_random_32_bytes() -> None:
    a, b = new_key(), new_key()
    assert len(a) == 32 and a != b
