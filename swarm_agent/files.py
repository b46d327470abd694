"""Files written atomically: a temporary file beside the target, then ``os.replace``, so a
reader never sees half a file."""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterable
from pathlib import Path


def atomic_write_text(path: Path, text: str | Iterable[str], *, mode: int | None = None) -> Path:
    """Write ``text`` (or its chunks) to ``path`` as UTF-8 atomically; ``mode`` sets the
    permission bits (else the temporary file's 0600 stays). Returns ``path``."""
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "w", encoding="utf-8", newline="") as fh:
            for chunk in [text] if isinstance(text, str) else text:
                fh.write(chunk)
        if mode is not None:
            os.chmod(tmp, mode)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path
