"""Mission origin and geodetic ↔ NED conversion (SPEC §1)."""

from __future__ import annotations

import math

import pytest
from hypothesis import given
from hypothesis import strategies as st

from swarm_agent.core.geo import Origin

ZURICH = Origin(47.3977419, 8.5455938, 488.0)


def test_origin_maps_to_zero() -> None:
    assert ZURICH.to_ned(47.3977419, 8.5455938, 488.0) == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)


def test_axes_point_north_east_down() -> None:
    n, e, d = ZURICH.to_ned(47.3977419 + 0.001, 8.5455938, 488.0)
    # One millidegree of latitude is about 111 m; east and down nearly unchanged.
    assert 110.0 < n < 112.0 and abs(e) < 1e-6 and abs(d) < 0.01
    n, e, d = ZURICH.to_ned(47.3977419, 8.5455938 + 0.001, 488.0)
    # Longitude degrees shrink with cos(latitude).
    assert e == pytest.approx(111.2 * math.cos(math.radians(47.3977419)), rel=0.01)
    assert abs(n) < 0.01
    _, _, d = ZURICH.to_ned(47.3977419, 8.5455938, 498.0)
    assert d == pytest.approx(-10.0, abs=1e-6)


def test_to_geodetic_returns_floats() -> None:
    lat, lon, alt = ZURICH.to_geodetic(40.0, 0.0, -10.0)
    assert all(type(v) is float for v in (lat, lon, alt))
    assert alt == pytest.approx(498.0, abs=1e-3)


@given(
    st.floats(-5000, 5000),
    st.floats(-5000, 5000),
    st.floats(-500, 100),
    st.floats(-80, 80),
    st.floats(-179.9, 179.9),
)
def test_round_trip(n: float, e: float, d: float, lat0: float, lon0: float) -> None:
    o = Origin(lat0, lon0, 100.0)
    back = o.to_ned(*o.to_geodetic(n, e, d))
    assert back == pytest.approx((n, e, d), abs=1e-6)


def test_two_origins_agree_on_distance() -> None:
    """UAVs of different operators (different origins) see the same separation."""
    other = Origin(47.3990, 8.5470, 500.0)
    a = ZURICH.to_geodetic(10.0, 20.0, -15.0)
    b = ZURICH.to_geodetic(-30.0, 5.0, -15.0)
    pa, pb = other.to_ned(*a), other.to_ned(*b)
    assert math.dist(pa, pb) == pytest.approx(math.dist((10, 20, -15), (-30, 5, -15)), abs=1e-3)


def test_antimeridian_longitude_is_wrapped() -> None:
    o = Origin(0.0, 179.9999, 0.0)
    _, lon, _ = o.to_geodetic(0.0, 100.0, 0.0)
    assert -180.0 <= lon <= 180.0 and lon < 0


@pytest.mark.parametrize(
    ("args", "text"),
    [
        ((91.0, 0.0, 0.0), "latitude"),
        ((0.0, 180.5, 0.0), "longitude"),
        ((0.0, 0.0, float("nan")), "altitude"),
    ],
)
def test_bad_origin_is_refused(args: tuple[float, float, float], text: str) -> None:
    with pytest.raises(ValueError, match=f"origin: {text}"):
        Origin(*args)


def test_bad_point_is_refused() -> None:
    with pytest.raises(ValueError, match="point: latitude"):
        ZURICH.to_ned(float("nan"), 0.0, 0.0)
    with pytest.raises(ValueError, match="finite"):
        ZURICH.to_geodetic(float("inf"), 0.0, 0.0)
