"""A vehicle's clock on the gcs's: fitted through jittered arrivals."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from gcs.vehicle_clock import BootClock


def test_before_the_fit_the_arrival_time_is_used() -> None:
    c = BootClock()
    assert c.boot_ms_now(5.0) is None
    c.observe(1000, 5.0)
    assert c.at(1000, 5.0) == 5.0
    assert c.boot_ms_now(6.0) == 1000.0  # no rate yet: the latest heard


@settings(max_examples=40, deadline=None)
@given(
    speedup=st.sampled_from([1.0, 20.0, 100.0]),
    seed=st.integers(0, 2**16),
)
def test_the_line_removes_arrival_jitter(speedup: float, seed: int) -> None:
    """Reports every 2 s of vehicle time arrive 0-10 ms late (wall): mapped
    back onto the gcs clock the error is far below the jitter, in vehicle
    time a fraction of what the arrival times alone would give at 100 x."""
    rng = np.random.default_rng(seed)
    c = BootClock()
    t0 = 1234.5
    boots = np.arange(0, 400_000, 2000)
    true_s = t0 + boots / 1000.0 / speedup
    arrived = true_s + rng.uniform(0.0, 0.010, len(boots))
    for b, r in zip(boots, arrived, strict=True):
        c.observe(int(b), float(r))
    mapped = np.array(
        [c.at(int(b), float(r)) for b, r in zip(boots, arrived, strict=True)]
    )
    # The line passes through the mean delay (5 ms); what is left is its spread.
    err = mapped - true_s - 0.005
    assert np.max(np.abs(err)) < 0.002
    # The vehicle's time now, predicted from its latest report.
    later = float(arrived[-1]) + 0.5 / speedup
    got = c.boot_ms_now(later)
    assert got is not None
    expected = boots[-1] + 500.0
    # Late by at most the latest report's delay (10 ms of wall time).
    assert expected - 10.0 * speedup - 1.0 <= got <= expected + 1.0


def test_a_clock_that_goes_back_starts_over() -> None:
    c = BootClock()
    for k in range(10):
        c.observe(1000 * k, 100.0 + k)
    assert c.at(5000, 0.0) == pytest.approx(105.0)
    c.observe(500, 200.0)  # rebooted
    assert c.at(500, 200.0) == 200.0  # not fitted again yet
    for k in range(1, 10):
        c.observe(500 + 1000 * k, 200.0 + 2.0 * k)  # now at half speed
    assert c.at(2500, 0.0) == pytest.approx(204.0)
