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


def test_a_sample_waits_while_its_vehicle_is_held_up_not_while_it_talks() -> None:
    """A simulator held up between a sample in the hold and its next report
    (a loaded machine): the gcs's clock runs on, but the sample waits for the
    report and takes the hold's waypoint. It used to be placed after 1 s by
    the report before the hold, 12 m short of it: off the hover. A vehicle
    that goes on sending without a position times out after max_wait_s as
    before, and one that falls silent after SILENT_WAIT_FACTOR times it."""
    from gcs.collect import SILENT_WAIT_FACTOR

    def approached() -> tuple[Collector, list[Sample]]:
        out: list[Sample] = []
        c = Collector(waypoints={(SYSID, 3): WP}, sink=out.append)
        c.on_message(SYSID, current(3), 0.0)
        c.on_message(SYSID, moving(position(9_000, -12.0), 12_000), 0.0)  # arriving
        c.on_message(SYSID, rssi(10_500), 0.01)  # in the hold
        return c, out

    held_up, out = approached()
    held_up.flush(1.5)  # nothing more from it for 1.5 s of the gcs's time
    assert out == []
    held_up.on_message(SYSID, position(11_000, 0.0), 1.6)  # in the hold
    held_up.flush(1.6)
    assert [(s.hover, s.target) for s in out] == [(True, "T1")]
    assert out[0].lat_deg == pytest.approx(WP.lat_deg, abs=1e-7)

    talking, out = approached()
    talking.on_message(SYSID, current(3), 1.01)  # it talks, but no position
    talking.flush(1.01)
    assert len(out) == 1

    silent, out = approached()
    silent.flush(0.01 + SILENT_WAIT_FACTOR * silent.max_wait_s - 0.01)
    assert out == []
    silent.flush(0.01 + SILENT_WAIT_FACTOR * silent.max_wait_s)
    assert len(out) == 1
