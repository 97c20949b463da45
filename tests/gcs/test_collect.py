"""gcs.collect.Collector: geotagging at the edges of a hold (the rest of its
tests are with the flight's in tests/gcs/test_flight.py and the delivery's in
tests/gcs/test_delivery.py)."""

from __future__ import annotations

import pytest

from gcs.collect import Collector
from gcs.journal import Sample
from tests.gcs.test_delivery import moving
from tests.gcs.test_flight import DEG_PER_M, SYSID, WP, current, position, rssi


def test_a_sample_after_the_vehicle_left_the_hold_is_not_the_holds() -> None:
    """The stationary report in the hold is within the hold time (2 s) of the
    sample, but the reports between them show the vehicle had left."""
    out: list[Sample] = []
    c = Collector(waypoints={(SYSID, 3): WP}, sink=out.append)
    c.on_message(SYSID, current(3), 0.0)
    c.on_message(SYSID, position(10_000, 0.0), 0.0)  # holding at the waypoint
    c.on_message(SYSID, current(4), 0.0)
    c.on_message(SYSID, moving(position(11_000, 10.0), 1000), 0.0)
    c.on_message(SYSID, rssi(11_500), 0.0)
    c.on_message(SYSID, moving(position(12_000, 20.0), 1000), 0.0)
    c.on_message(SYSID, rssi(9_900, beacon=2), 0.0)  # in the hold: still the hold's
    c.flush(0.1)
    after, held = sorted(out, key=lambda s: -s.time_boot_ms)
    assert (after.seq, after.hover, after.target) == (4, False, None)
    assert (after.lat_deg - WP.lat_deg) / DEG_PER_M == pytest.approx(15.0, abs=0.01)
    assert (held.seq, held.hover, held.target) == (3, True, "T1")
    assert held.lat_deg == pytest.approx(WP.lat_deg, abs=1e-7)
