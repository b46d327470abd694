"""A small TOML writer for the documents ``tomllib`` reads (deployed profiles).

More in docs/modules.md."""

from __future__ import annotations

import json
import math
import re
import tomllib
from collections.abc import Mapping, Sequence
from typing import Any

_BARE_KEY = re.compile(r"[A-Za-z0-9_-]+")


class TomlWriteError(ValueError):
    """A document this writer cannot represent."""


def dump_toml(document: Mapping[str, Any], *, header: str = "") -> str:
    """``document`` as TOML text; ``header`` lines become leading comments.

    Raises ``TomlWriteError`` for values TOML (or this writer) cannot hold.
    """
    lines = [f"# {line}".rstrip() for line in header.splitlines()]
    _table(lines, (), document)
    text = "\n".join(lines).lstrip("\n") + "\n"
    if not _same(tomllib.loads(text), _plain(document)):
        raise TomlWriteError("internal error: the written TOML does not read back the same")
    return text


def _plain(value: Any) -> Any:
    """The document with tuples as lists, as ``tomllib`` would give it back."""
    if isinstance(value, Mapping):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_plain(v) for v in value]
    return value


def _same(a: Any, b: Any) -> bool:
    """Equal documents, NaN equal to NaN (and keeping int apart from float)."""
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k]) for k in a)
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b):
        return True
    return type(a) is type(b) and bool(a == b)


def _key(key: object) -> str:
    if not isinstance(key, str):
        raise TomlWriteError(f"TOML keys must be strings, got {key!r}")
    return key if _BARE_KEY.fullmatch(key) else _string(key)


def _string(text: str) -> str:
    # JSON escapes are valid TOML basic-string escapes; TOML also forbids a raw DEL.
    return json.dumps(text, ensure_ascii=False).replace("\x7f", "\\u007f")


def _is_table(value: Any) -> bool:
    return isinstance(value, Mapping)


def _table(lines: list[str], path: tuple[str, ...], table: Mapping[str, Any]) -> None:
    scalars = [(k, v) for k, v in table.items() if not _is_table(v)]
    tables = [(k, v) for k, v in table.items() if _is_table(v)]
    if path and (scalars or not tables):
        lines.append("")
        lines.append("[" + ".".join(_key(p) for p in path) + "]")
    for k, v in scalars:
        where = ".".join((*path, k))
        lines.append(f"{_key(k)} = {_value(v, where)}")
    for k, v in tables:
        _table(lines, (*path, k), v)


def _value(value: Any, where: str) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int):
        return str(value)
    if isinstance(value, float):
        if math.isnan(value):
            return "nan"
        if math.isinf(value):
            return "inf" if value > 0 else "-inf"
        return repr(value)
    if isinstance(value, str):
        return _string(value)
    if isinstance(value, Mapping):
        items = ", ".join(f"{_key(k)} = {_value(v, f'{where}.{k}')}" for k, v in value.items())
        return "{ " + items + " }" if items else "{}"
    if isinstance(value, Sequence):
        return "[" + ", ".join(_value(v, f"{where}[{i}]") for i, v in enumerate(value)) + "]"
    raise TomlWriteError(f"{where}: cannot write a {type(value).__name__} as TOML")
