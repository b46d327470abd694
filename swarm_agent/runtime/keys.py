"""Fleet key files on disk: load with a permission check, write with mode 0600.

The format itself is ``core.messages.keyfile_bytes``/``parse_keyfile``; this module
adds only the file I/O.
"""

from __future__ import annotations

import os
import secrets
import stat
import tempfile
from pathlib import Path

from swarm_agent.core.messages import KEY_BYTES, Keyring, keyfile_bytes, parse_keyfile


class KeyFileError(Exception):
    """A key file that cannot be read, is unsafe, is malformed or cannot be written."""


def new_key() -> bytes:
    """A fresh random fleet key."""
    return secrets.token_bytes(KEY_BYTES)


def load_keyring(path: str | os.PathLike[str]) -> Keyring:
    """Read a key file; refuse one that group or others may read or write."""
    p = Path(path)
    try:
        fd = os.open(p, os.O_RDONLY)
    except FileNotFoundError:
        raise KeyFileError(
            f"key file {p} does not exist (create one: swarm-agent keygen {p})"
        ) from None
    except OSError as exc:
        raise KeyFileError(f"cannot open key file {p}: {exc.strerror}") from None
    try:
        st = os.fstat(fd)
        if not stat.S_ISREG(st.st_mode):
            raise KeyFileError(f"key file {p} is not a regular file")
        mode = stat.S_IMODE(st.st_mode)
        if mode & 0o077:
            raise KeyFileError(
                f"key file {p} is accessible by group/others (mode {mode:04o}); "
                f"it holds the fleet secret: run chmod 600 {p}"
            )
        with os.fdopen(fd, "rb", closefd=False) as f:
            data = f.read()
    finally:
        os.close(fd)
    try:
        return parse_keyfile(data.decode("ascii"))
    except UnicodeDecodeError:
        raise KeyFileError(f"key file {p} is not an ASCII text key file") from None
    except ValueError as exc:
        raise KeyFileError(f"key file {p}: {exc}") from None


def write_keyfile(
    path: str | os.PathLike[str], keyring: Keyring, *, overwrite: bool = False
) -> None:
    """Write ``keyring`` to ``path`` with mode 0600.

    Without ``overwrite`` an existing file is an error. With it the file is replaced
    atomically (a temporary file in the same directory, then rename), so a crash never
    leaves a half-written key file.
    """
    p = Path(path)
    data = keyfile_bytes(keyring)
    if not overwrite:
        try:
            fd = os.open(p, os.O_WRONLY | os.O_CREAT | os.O_EXCL, 0o600)
        except FileExistsError:
            raise KeyFileError(f"key file {p} already exists") from None
        except OSError as exc:
            raise KeyFileError(f"cannot create key file {p}: {exc.strerror}") from None
        _write_all(fd, data)
        return
    try:
        # mkstemp creates the file with mode 0600.
        fd, tmp = tempfile.mkstemp(dir=p.parent, prefix=f".{p.name}.", suffix=".tmp")
    except OSError as exc:
        raise KeyFileError(f"cannot write key file {p}: {exc.strerror}") from None
    try:
        _write_all(fd, data)
        os.replace(tmp, p)
    except OSError as exc:
        Path(tmp).unlink(missing_ok=True)
        raise KeyFileError(f"cannot write key file {p}: {exc.strerror}") from None


def _write_all(fd: int, data: bytes) -> None:
    """Write ``data`` to ``fd`` (made 0600 whatever the umask did), sync, close."""
    with os.fdopen(fd, "wb") as f:
        os.fchmod(f.fileno(), 0o600)
        f.write(data)
        f.flush()
        os.fsync(f.fileno())
