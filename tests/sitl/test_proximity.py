"""sitl.proximity: the simulator's closest approach, from the truth."""

from __future__ import annotations

import pytest

from planner.geo import LocalFrame
from planner.types import GeoPoint
from sitl.proximity import TruthSeparation

HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def test_two_vehicles_from_different_homes_passing_between_ticks() -> None:
    """Vehicle 2's home is 100 m east of vehicle 1's; both at 50 m, flying
    towards each other on lines 4 m apart: they pass between two ticks, at the
    true minimum, in the first home's frame."""
    frame = LocalFrame(HOME)
    lat, lon, _ = frame.to_geodetic([100.0, 0.0, 0.0])
    east = GeoPoint(lat_deg=float(lat), lon_deg=float(lon), alt_m=HOME.alt_m)
    sep = TruthSeparation({1: HOME, 2: east})
    for k in range(11):
        t = float(k)
        sep.observe(
            t, {1: (10.0 * t - 5.0, 0.0, 50.0), 2: (-10.0 * t + 5.0, 4.0, 50.0)}
        )
    closest = sep.closest
    assert closest is not None
    assert closest.sysids == (1, 2)
    assert closest.distance_m == pytest.approx(4.0, abs=0.01)
    assert closest.sim_s == pytest.approx(5.5, abs=0.01)
    e, n, u = frame.to_enu([closest.lat_deg, closest.lon_deg, closest.alt_m])
    assert (e, n, u) == pytest.approx((50.0, 2.0, 50.0), abs=0.05)
    assert closest.text().startswith(
        "closest approach: sysid 1 and 2 4.0 m apart at sim t=5.5 s over "
    )


def test_on_the_ground_nothing_counts() -> None:
    sep = TruthSeparation({1: HOME, 2: HOME, 3: HOME})
    for k in range(5):
        sep.observe(
            float(k), {1: (0.0, 0.0, 0.0), 2: (0.0, 0.0, 1.9), 3: (1.0, 0.0, 30.0)}
        )
    assert sep.closest is None
    sep.observe(5.0, {1: (0.0, 0.0, 3.0), 2: (0.0, 0.0, 3.0), 3: (1.0, 0.0, 30.0)})
    sep.observe(6.0, {1: (0.0, 0.0, 5.0), 2: (0.0, 0.0, 5.0), 3: (1.0, 0.0, 30.0)})
    assert sep.closest is not None
    assert sep.closest.sysids == (1, 2)
    assert sep.closest.distance_m == 0.0
