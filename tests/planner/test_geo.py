"""LocalFrame against an independent oracle (pymap3d) and round trips."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.geo import LocalFrame
from planner.types import GeoPoint

ORIGIN = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def test_origin_maps_to_zero() -> None:
    f = LocalFrame(ORIGIN)
    assert np.allclose(
        f.to_enu([ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m]), 0, atol=1e-9
    )


@given(
    lat=st.floats(-80, 80),
    lon=st.floats(-179, 179),
    az=st.floats(0, 2 * np.pi),
    dist=st.floats(0, 50_000),
    up=st.floats(-100, 300),
)
def test_round_trip_under_a_millimetre_at_50_km(
    lat: float, lon: float, az: float, dist: float, up: float
) -> None:
    f = LocalFrame(GeoPoint(lat_deg=lat, lon_deg=lon, alt_m=100.0))
    enu = np.array([dist * np.sin(az), dist * np.cos(az), up])
    back = f.to_enu(f.to_geodetic(enu))
    assert np.linalg.norm(back - enu) < 1e-3


@given(
    dlat=st.floats(-0.45, 0.45),
    dlon=st.floats(-0.6, 0.6),
    h=st.floats(0, 1000),
)
def test_agrees_with_pymap3d(dlat: float, dlon: float, h: float) -> None:
    f = LocalFrame(ORIGIN)
    lat, lon = ORIGIN.lat_deg + dlat, ORIGIN.lon_deg + dlon
    ours = f.to_enu([lat, lon, h])
    theirs = pymap3d.geodetic2enu(
        lat, lon, h, ORIGIN.lat_deg, ORIGIN.lon_deg, ORIGIN.alt_m
    )
    assert np.allclose(ours, theirs, atol=1e-3)


def test_known_distances() -> None:
    # +0.001 deg latitude at 47.4 N is 111.19 m north; +0.001 deg lon is 75.49 m east.
    f = LocalFrame(ORIGIN)
    north = f.to_enu([ORIGIN.lat_deg + 0.001, ORIGIN.lon_deg, ORIGIN.alt_m])
    east = f.to_enu([ORIGIN.lat_deg, ORIGIN.lon_deg + 0.001, ORIGIN.alt_m])
    assert north[1] == pytest.approx(111.19, abs=0.01)
    assert east[0] == pytest.approx(75.49, abs=0.01)


def test_vectorised_and_inputs_untouched() -> None:
    f = LocalFrame(ORIGIN)
    pts = np.array([[47.40, 8.55, 500.0], [47.41, 8.56, 490.0]])
    copy = pts.copy()
    out = f.to_enu(pts)
    assert out.shape == (2, 3)
    assert np.array_equal(pts, copy)
    assert np.allclose(f.to_geodetic(out), pts, atol=1e-9)
