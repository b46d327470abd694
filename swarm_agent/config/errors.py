"""Configuration errors, and turning TOML and pydantic failures into them.

``ConfigError`` names the file, the dotted field path and what is wrong, one line per
problem: ``profiles/uav1.toml: behaviour.max_speed_mps: must be > 0 (got -1)``.
"""

from __future__ import annotations

import difflib
import math
import tomllib
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, get_args

from pydantic import BaseModel, ValidationError

#: A location inside a configuration document: keys and list indices.
Loc = tuple[str | int, ...]


@dataclass(frozen=True, slots=True)
class Issue:
    """One problem in a configuration file."""

    field: str
    """Dotted path of the bad field (``behaviour.max_speed_mps``); empty for the whole file."""
    message: str
    """What is wrong, for a person (``must be > 0 (got -1)``)."""

    def render(self, source: str) -> str:
        """``source: field: message`` (or ``source: message`` for the whole file)."""
        if self.field:
            return f"{source}: {self.field}: {self.message}"
        return f"{source}: {self.message}"


class ConfigError(Exception):
    """A configuration file that cannot be used; ``str()`` is one line per problem.

    Command-line verbs report it and exit with code 2 before connecting anything.
    """

    def __init__(self, source: str, issues: Sequence[Issue]) -> None:
        if not issues:
            raise ValueError("ConfigError needs at least one issue")
        self.source = source
        self.issues: tuple[Issue, ...] = tuple(issues)
        super().__init__(str(self))

    def __str__(self) -> str:
        return "\n".join(issue.render(self.source) for issue in self.issues)

    @classmethod
    def single(cls, source: str, field: str, message: str) -> ConfigError:
        """A ``ConfigError`` with one issue."""
        return cls(source, [Issue(field, message)])


def read_toml_file(path: Path | str) -> tuple[str, dict[str, Any]]:
    """Read and parse a TOML file; returns ``(source name, document)``.

    Raises ``ConfigError`` for a missing, unreadable or malformed file.
    """
    source = str(path)
    p = Path(path)
    try:
        raw = p.read_bytes()
    except FileNotFoundError:
        raise ConfigError.single(source, "", "no such file") from None
    except IsADirectoryError:
        raise ConfigError.single(source, "", "is a directory, not a TOML file") from None
    except PermissionError:
        raise ConfigError.single(source, "", "cannot read: permission denied") from None
    except OSError as exc:
        raise ConfigError.single(source, "", f"cannot read: {exc.strerror or exc}") from None
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError.single(
            source, "", f"not UTF-8 text (bad byte at offset {exc.start})"
        ) from None
    return source, parse_toml(text, source)


def parse_toml(text: str, source: str) -> dict[str, Any]:
    """Parse TOML text, raising ``ConfigError`` with the parser's line and column."""
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError.single(source, "", f"invalid TOML: {exc}") from None


def show(value: Any) -> str:
    """A value as a person would write it in TOML (short)."""
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        if math.isfinite(value) and value.is_integer() and abs(value) < 1e15:
            return str(int(value))
        return repr(value)
    if isinstance(value, int):
        return str(value)
    if isinstance(value, str):
        return '"' + value.replace("\\", "\\\\").replace('"', '\\"') + '"'
    if isinstance(value, Mapping):
        return "a table"
    if isinstance(value, list | tuple):
        text = "[" + ", ".join(show(v) for v in value) + "]"
        return text if len(text) <= 60 else text[:57] + "...]"
    return repr(value)


def _models_in(annotation: Any) -> list[type[BaseModel]]:
    """The pydantic models an annotation can hold (through lists, unions, Annotated)."""
    if isinstance(annotation, type) and issubclass(annotation, BaseModel):
        return [annotation]
    out: list[type[BaseModel]] = []
    for arg in get_args(annotation):
        out += _models_in(arg)
    return out


def keys_at(model: type[BaseModel], loc: Loc) -> set[str]:
    """The keys a document may hold at ``loc`` (a table inside ``model``)."""
    models = [model]
    for part in loc:
        if isinstance(part, int):
            continue
        nested: list[type[BaseModel]] = []
        for m in models:
            field = m.model_fields.get(part)
            if field is not None:
                nested += _models_in(field.annotation)
        models = nested
    return {name for m in models for name in m.model_fields}


def _describe(error: Mapping[str, Any], known_keys: Iterable[str]) -> str:
    kind = error["type"]
    ctx: Mapping[str, Any] = error.get("ctx") or {}
    got = error.get("input")
    if kind == "missing":
        return "is required"
    if kind == "extra_forbidden":
        key = str(error["loc"][-1]) if error["loc"] else ""
        close = difflib.get_close_matches(key, list(known_keys), n=1, cutoff=0.6)
        hint = f" (did you mean {close[0]!r}?)" if close else ""
        return f"unknown key{hint}"
    bounds = {
        "greater_than": (">", "gt"),
        "greater_than_equal": (">=", "ge"),
        "less_than": ("<", "lt"),
        "less_than_equal": ("<=", "le"),
    }
    if kind in bounds:
        op, key = bounds[kind]
        return f"must be {op} {show(ctx.get(key))} (got {show(got)})"
    if kind == "finite_number":
        return f"must be a finite number (got {show(got)})"
    if kind in ("float_type", "float_parsing"):
        return f"must be a number (got {show(got)})"
    if kind in ("int_type", "int_parsing", "int_from_float"):
        return f"must be an integer (got {show(got)})"
    if kind in ("bool_type", "bool_parsing"):
        return f"must be true or false (got {show(got)})"
    if kind == "string_type":
        return f"must be a string (got {show(got)})"
    if kind == "string_too_short":
        return "must not be empty"
    if kind == "literal_error":
        return f"must be {ctx.get('expected')} (got {show(got)})"
    if kind == "too_short":
        n = ctx.get("min_length")
        return (
            f"must have at least {n} item{'s' if n != 1 else ''} (got {ctx.get('actual_length')})"
        )
    if kind == "too_long":
        return f"must have at most {ctx.get('max_length')} items (got {ctx.get('actual_length')})"
    if kind in ("model_type", "dict_type", "model_attributes_type"):
        return f"must be a table (got {show(got)})"
    if kind in ("list_type", "tuple_type"):
        return f"must be a list (got {show(got)})"
    if kind == "value_error":
        return str(error["msg"]).removeprefix("Value error, ")
    if kind == "assertion_error":
        return str(error["msg"]).removeprefix("Assertion failed, ")
    msg = str(error["msg"])
    if kind.startswith(("union_tag", "config_")) or "input" not in error:
        return msg
    return f"{msg} (got {show(got)})"


def format_loc(loc: Loc, label: Callable[[Loc], str | None] | None = None) -> str:
    """``("uav", 2, "goals", 0)`` → ``uav[2].goals[0]``, or with ``label`` a custom prefix.

    ``label(prefix)`` may return a replacement text for a leading part of the location
    (the scenario loader names a UAV by index and id: ``uav[2] (id 3)``).
    """
    out = ""
    start = 0
    if label is not None:
        for n in range(len(loc), 0, -1):
            text = label(loc[:n])
            if text is not None:
                out, start = text, n
                break
    for part in loc[start:]:
        if isinstance(part, int):
            out += f"[{part}]"
        else:
            out += f".{part}" if out else part
    return out


def from_validation_error(
    source: str,
    exc: ValidationError,
    *,
    model: type[BaseModel] | None = None,
    drop: Iterable[str] = (),
    label: Callable[[Loc], str | None] | None = None,
) -> ConfigError:
    """Turn a pydantic ``ValidationError`` into a ``ConfigError``.

    ``model`` (the validated model) feeds "did you mean" hints for unknown keys;
    ``drop`` lists location parts that are pydantic's union tags, not document keys.
    """
    dropped = set(drop)
    issues = []
    seen: set[tuple[str, str]] = set()
    for error in exc.errors(include_url=False):
        raw: Loc = tuple(error["loc"])
        # A union tag follows the list index of the item it tags.
        loc: Loc = tuple(
            p
            for i, p in enumerate(raw)
            if not (isinstance(p, str) and p in dropped and i > 0 and isinstance(raw[i - 1], int))
        )
        keys = keys_at(model, loc[:-1]) if model is not None and loc else set()
        issue = (format_loc(loc, label), _describe(error, sorted(keys)))
        if issue not in seen:
            seen.add(issue)
            issues.append(Issue(*issue))
    return ConfigError(source, issues)
