"""planner.calibration: the phase fit recovers a known constant-power truth."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.calibration import (
    Calibration,
    FlightRecord,
    TelemetrySample,
    fit_energy_model,
    segment_flight,
)
from planner.energy import route_energy_j
from planner.errors import InvalidScenarioError
from planner.types import EnergyModel
from tests.flight_synth import Truth, record

PLAN_A = [(400.0, 0.0), (400.0, 300.0), (-200.0, 500.0)]
PLAN_B = [(-700.0, -100.0), (-900.0, 600.0), (0.0, 900.0), (600.0, 800.0), (300, 50)]


def _fit(*flights: FlightRecord, hover_s: float = 2.0) -> Calibration:
    return fit_energy_model(flights, hover_s=hover_s, prior=EnergyModel())


def test_fit_recovers_the_constants_of_a_constant_power_flight() -> None:
    truth = Truth()
    cal = _fit(record(truth, PLAN_A))
    m = cal.model
    assert m.move_j_per_m == pytest.approx(truth.move_j_per_m, rel=1e-9)
    assert m.measure_j == pytest.approx(truth.hover_w * 2.0, rel=1e-9)
    assert m.vertical_j_per_m == pytest.approx(truth.vertical_j_per_m(100.0), rel=1e-9)
    assert m.budget_j == pytest.approx(truth.capacity_j, rel=1e-9)
    assert cal.budget_source == "remaining %"
    assert cal.hover_power_w == pytest.approx(truth.hover_w)
    assert cal.stop_overhead_j == pytest.approx(0.0, abs=1e-6)
    (v,) = cal.vehicles
    assert v.measured_j == pytest.approx(truth.energy_j(np.array(PLAN_A), 2.0, 100.0))
    assert abs(v.error_pct) < 1e-6
    assert cal.residual_rms_j < 1e-6


def test_a_second_plan_is_predicted_within_1_percent() -> None:
    truth = Truth()
    cal = _fit(record(truth, PLAN_A))
    wp = np.array(PLAN_B)
    flown = record(truth, PLAN_B)
    predicted = route_energy_j(
        flown.planned_length_m, len(PLAN_B), cal.model, altitude_m=100.0
    )
    assert predicted == pytest.approx(truth.energy_j(wp, 2.0, 100.0), rel=0.01)
    # the paper's model misses most of it: the reason for calibrating
    paper = route_energy_j(flown.planned_length_m, 5, EnergyModel(), altitude_m=100.0)
    assert paper < 0.6 * truth.energy_j(wp, 2.0, 100.0)


def test_every_joule_goes_to_a_phase() -> None:
    truth = Truth()
    flight = record(truth, PLAN_B)
    ph = segment_flight(flight)
    s = flight.samples
    assert ph.total_j == pytest.approx(s[-1].energy_consumed_j - s[0].energy_consumed_j)
    assert ph.hovers == 5
    assert ph.hold_s == pytest.approx(10.0)
    assert ph.still_s == pytest.approx(10.0)
    assert ph.vertical_m == pytest.approx(200.0)
    assert ph.travel_m + ph.hover_m + ph.vertical_horizontal_m == pytest.approx(
        flight.planned_length_m
    )


def test_e_p_is_normalised_to_the_plans_hover_time() -> None:
    truth = Truth()
    cal = _fit(record(truth, PLAN_A, hold_s=6.0), hover_s=2.0)
    assert cal.model.measure_j == pytest.approx(truth.hover_w * 2.0, rel=1e-9)
    assert cal.hover_s == 2.0


def test_flights_and_vehicles_are_pooled() -> None:
    truth = Truth()
    cal = _fit(record(truth, PLAN_A, sysid=1), record(truth, PLAN_B, sysid=2))
    assert [v.sysid for v in cal.vehicles] == [1, 2]
    assert cal.model.move_j_per_m == pytest.approx(truth.move_j_per_m)
    assert cal.max_abs_error_pct < 1e-6


def test_without_battery_readings_the_prior_budget_is_kept() -> None:
    cal = _fit(record(Truth(), PLAN_A, remaining=False))
    assert cal.model.budget_j == EnergyModel().budget_j
    assert any("e_eta kept" in n for n in cal.notes)


def test_a_capacity_from_the_log_wins_over_remaining_percent() -> None:
    flight = dataclasses.replace(record(Truth(), PLAN_A), capacity_j=123_000.0)
    cal = _fit(flight)
    assert cal.model.budget_j == 123_000.0
    assert cal.budget_source == "capacity parameter"


def test_planned_and_predicted_energy_per_vehicle() -> None:
    truth = Truth()
    flight = dataclasses.replace(record(truth, PLAN_A), planned_energy_j=13_900.0)
    (v,) = _fit(flight).vehicles
    assert v.planned_j == 13_900.0
    assert v.planned_error_pct == pytest.approx(
        100 * (13_900.0 - v.measured_j) / v.measured_j
    )


def _grounded(flight: FlightRecord) -> FlightRecord:
    samples = tuple(
        dataclasses.replace(s, relative_alt_m=min(s.relative_alt_m, 0.5))
        for s in flight.samples
    )
    return dataclasses.replace(flight, samples=samples)


def test_a_flight_that_never_took_off_is_refused_by_name() -> None:
    with pytest.raises(InvalidScenarioError, match="synthetic sysid 1: never took off"):
        _fit(_grounded(record(Truth(), PLAN_A)))


def test_a_log_that_ends_in_the_air_is_refused() -> None:
    flight = record(Truth(), PLAN_A)
    cut = dataclasses.replace(
        flight, samples=flight.samples[: len(flight.samples) // 2]
    )
    with pytest.raises(InvalidScenarioError, match="before the landing"):
        _fit(cut)


def test_a_flight_that_never_left_the_takeoff_item_is_refused() -> None:
    flight = record(Truth(), PLAN_A)
    stuck = tuple(dataclasses.replace(s, seq=1) for s in flight.samples)
    with pytest.raises(InvalidScenarioError, match="never went past the takeoff"):
        _fit(dataclasses.replace(flight, samples=stuck))


def test_records_validate_themselves() -> None:
    flight = record(Truth(), PLAN_A)
    with pytest.raises(InvalidScenarioError, match="times go backwards"):
        dataclasses.replace(flight, samples=flight.samples[::-1])
    with pytest.raises(InvalidScenarioError, match="hold times"):
        dataclasses.replace(flight, holds_s=(2.0,))
    with pytest.raises(InvalidScenarioError, match="remaining"):
        TelemetrySample(
            time_s=0, energy_consumed_j=0, east_m=0, north_m=0, relative_alt_m=0,
            remaining_pct=120,
        )  # fmt: skip
    with pytest.raises(InvalidScenarioError, match="no flights"):
        _fit()


@given(
    cruise_w=st.floats(100, 800),
    hover_w=st.floats(100, 800),
    speed=st.floats(3, 20),
    climb=st.floats(0.5, 5),
    altitude=st.floats(20, 150),
    hold=st.floats(0.5, 10),
    xy=st.lists(
        st.tuples(st.floats(-1500, 1500), st.floats(-1500, 1500)),
        min_size=1,
        max_size=4,
    ),
)
def test_the_fit_is_exact_for_noise_free_constant_power_flights(
    cruise_w: float,
    hover_w: float,
    speed: float,
    climb: float,
    altitude: float,
    hold: float,
    xy: list[tuple[float, float]],
) -> None:
    # keep the legs well apart from home and each other: a waypoint inside
    # another's hover radius is a hover there, not travel
    pts = [(x, y) for x, y in xy if np.hypot(x, y) > 50]
    pts = [
        p
        for i, p in enumerate(pts)
        if all(np.hypot(p[0] - q[0], p[1] - q[1]) > 50 for q in pts[:i])
    ]
    if not pts:
        pts = [(300.0, 0.0)]
    truth = Truth(
        cruise_w=cruise_w, hover_w=hover_w, speed_m_s=speed, climb_m_s=climb,
        descent_m_s=climb, capacity_j=1e9,
    )  # fmt: skip
    flight = record(truth, pts, altitude_m=altitude, hold_s=hold, dt_s=1.0)
    cal = _fit(flight, hover_s=hold)
    assert cal.model.move_j_per_m == pytest.approx(truth.move_j_per_m, rel=1e-6)
    assert cal.model.measure_j == pytest.approx(hover_w * hold, rel=1e-6)
    assert cal.model.vertical_j_per_m == pytest.approx(
        truth.vertical_j_per_m(altitude), rel=1e-6
    )
    assert abs(cal.vehicles[0].error_pct) < 1e-6
