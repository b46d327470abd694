"""The TOML writer for deployed profiles reads back as the same document."""

from __future__ import annotations

import datetime
import math
import tomllib
from pathlib import Path
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.config.toml_out import TomlWriteError, dump_toml

PROFILES = Path(__file__).resolve().parents[2] / "profiles"


@pytest.mark.parametrize("name", ["uav1.toml", "field_uav1.toml"])
def test_shipped_profiles_round_trip(name: str) -> None:
    doc = tomllib.loads((PROFILES / name).read_text())
    text = dump_toml(doc, header="generated\nsecond line")
    assert text.startswith("# generated\n# second line\n")
    assert tomllib.loads(text) == doc


def test_awkward_strings_keys_and_nesting() -> None:
    doc: dict[str, Any] = {
        "top": 'a "quoted" \\ back\nslash\ttab \x7f del \x01 ctl ünïcode ☃',
        "a b": {"key.with.dots": 1, "": -0.5, "nested": {"deep": [1, 2, [3, 4]]}},
        "empty": {},
        "list": [{"lat_deg": 1.0, "x": "y"}, [0.0, 1e-300], []],
        "flags": {"on": True, "off": False, "big": 2**62, "neg": -1.5e300},
    }
    assert tomllib.loads(dump_toml(doc)) == doc


def test_special_floats() -> None:
    text = dump_toml({"a": math.inf, "b": -math.inf, "c": math.nan})
    back = tomllib.loads(text)
    assert back["a"] == math.inf and back["b"] == -math.inf and math.isnan(back["c"])


def test_unsupported_values_are_refused() -> None:
    with pytest.raises(TomlWriteError, match=r"x\.when: cannot write a datetime"):
        dump_toml({"x": {"when": datetime.datetime(2024, 1, 1)}})
    with pytest.raises(TomlWriteError, match="cannot write a NoneType"):
        dump_toml({"x": None})


scalars = (
    st.booleans()
    | st.integers(min_value=-(2**63), max_value=2**63 - 1)
    | st.floats(allow_nan=False)
    | st.text(st.characters(codec="utf-8"))
)
keys = st.text(st.characters(codec="utf-8"), max_size=8)
values = st.recursive(
    scalars,
    lambda inner: st.lists(inner, max_size=3) | st.dictionaries(keys, inner, max_size=3),
    max_leaves=12,
)


@given(st.dictionaries(keys, values, max_size=5))
def test_any_document_round_trips(doc: dict[str, Any]) -> None:
    assert tomllib.loads(dump_toml(doc)) == doc
