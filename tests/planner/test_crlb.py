"""The radio model's covariance, the Cramér-Rao bound, and the matched estimator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.crlb import (
    RadioModel,
    crlb,
    hover_covariance_db2,
    information_matrix,
    mean_rssi_dbm,
    plan_crlb,
)
from planner.errors import InvalidScenarioError
from planner.localize import COVERAGE_1SIGMA, Hover, LocalizeParams, locate
from planner.solve import plan as solve
from planner.types import PathLossModel, Plan, PlanParams, Scenario
from planner.world import preset_model

ANG = np.radians([90.0, 210.0, 330.0])
TRIANGLE = np.stack([100 * np.cos(ANG), 100 * np.sin(ANG), np.full(3, 100.0)], 1)
N10 = np.full(3, 10.0)


def test_covariance_iid_is_diagonal_and_averages() -> None:
    m = RadioModel(shadowing_db=3.0, fading_db=1.0, quantization_db=1.0)
    c = hover_covariance_db2(TRIANGLE, N10, m)
    assert np.allclose(c, np.diag(np.full(3, (9.0 + 1.0) / 10 + 1 / 12)))


def test_covariance_correlated_does_not_average_the_shadowing() -> None:
    m = RadioModel(shadowing_db=2.0, shadowing_corr_m=30.0, fading_db=1.0)
    a = np.array([[0.0, 0, 100], [30.0, 0, 100], [0.0, 300, 100]])
    c = hover_covariance_db2(a, N10, m)
    assert c[0, 0] == pytest.approx(4.0 + 0.1, abs=1e-5)
    assert c[0, 1] == pytest.approx(4.0 * math.exp(-1.0))
    assert c[0, 2] == pytest.approx(4.0 * math.exp(-10.0))
    assert np.all(np.linalg.eigvalsh(c) > 0)


def test_bound_scales_with_the_noise_and_is_zero_without() -> None:
    x = np.array([10.0, -5.0, 0.0])
    one = crlb(x, TRIANGLE, N10, RadioModel(fading_db=1.0))
    two = crlb(x, TRIANGLE, N10, RadioModel(fading_db=2.0))
    assert two.error_m == pytest.approx(2 * one.error_m, rel=1e-9)
    assert crlb(x, TRIANGLE, N10, RadioModel()).error_m == 0.0
    with pytest.raises(InvalidScenarioError):
        information_matrix(x, TRIANGLE, N10, RadioModel())


def test_correlated_shadowing_is_not_beaten_by_more_samples() -> None:
    """With shadowing that belongs to the place, 100x the samples per hover
    gains little; i.i.d. shadowing would shrink the bound 10x."""
    x = np.array([0.0, 0.0, 0.0])
    corr = RadioModel(shadowing_db=2.0, shadowing_corr_m=30.0, fading_db=2.0)
    iid = replace(corr, shadowing_corr_m=None)
    few, many = N10, N10 * 100
    assert crlb(x, TRIANGLE, many, corr).error_m > 0.9 * crlb(
        x, TRIANGLE, few, corr
    ).error_m * math.sqrt(4 / (4 + 0.4))
    assert crlb(x, TRIANGLE, many, iid).error_m == pytest.approx(
        crlb(x, TRIANGLE, few, iid).error_m / 10, rel=1e-6
    )


def test_two_hovers_at_one_place_count_as_one_for_the_shadowing() -> None:
    x = np.array([5.0, 5.0, 0.0])
    m = RadioModel(shadowing_db=2.0, shadowing_corr_m=30.0)
    doubled = np.vstack([TRIANGLE, TRIANGLE[:1]])
    a = crlb(x, TRIANGLE, N10, m)
    b = crlb(x, doubled, np.full(4, 10.0), m)
    assert b.rms_m == pytest.approx(a.rms_m, rel=1e-3)


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.tuples(st.floats(-150, 150), st.floats(-150, 150), st.floats(30.0, 120.0)),
        min_size=1,
        max_size=4,
    ),
    st.sampled_from(["realistic", "exact"]),
)
def test_more_positions_never_raise_the_bound(
    extra: list[tuple[float, float, float]], preset: str
) -> None:
    model = preset_model(preset)
    if preset == "exact":
        model = replace(model, fading_db=2.0, shadowing_db=1.0)
    x = np.array([12.0, -7.0, 0.0])
    base = crlb(x, TRIANGLE, N10, model)
    more = np.vstack([TRIANGLE, np.array(extra)])
    bigger = crlb(x, more, np.full(more.shape[0], 10.0), model)
    assert bigger.rms_m <= base.rms_m * (1 + 1e-6)


def test_unknown_p0_costs_accuracy_unless_the_geometry_resolves_it() -> None:
    x = np.array([20.0, 10.0, 0.0])
    known = RadioModel(fading_db=2.0)
    unknown = replace(known, p0_sigma_db=3.0)
    assert crlb(x, TRIANGLE, N10, unknown).rms_m > crlb(x, TRIANGLE, N10, known).rms_m
    # Many positions at different distances: the P0 prior hardly matters.
    rng = np.random.default_rng(1)
    ring = np.column_stack([rng.uniform(-250, 250, (12, 2)), np.full(12, 100.0)])
    n = np.full(12, 10.0)
    assert crlb(x, ring, n, unknown).rms_m < 1.2 * crlb(x, ring, n, known).rms_m


def _hovers(
    x: np.ndarray,
    a: np.ndarray,
    rng: np.random.Generator,
    model: RadioModel,
    *,
    p0_dev: float = 0.0,
    n: int = 10,
    shadow: np.ndarray | None = None,
) -> list[Hover]:
    mu = mean_rssi_dbm(x, a, model.path_loss) + p0_dev
    if shadow is not None:
        mu = mu + shadow
    return [
        Hover(
            sysid=1 + k,
            anchor=k,
            receivers_enu=np.tile(a[k], (n, 1)),
            rssi_dbm=mu[k] + rng.normal(0.0, model.fading_db, n),
        )
        for k in range(a.shape[0])
    ]


@pytest.mark.slow
def test_matched_estimator_reaches_the_bound_and_covers_68_percent() -> None:
    """Synthetic data drawn from the estimator's own model (correlated
    shadowing, fading, P0 and exponent deviations): over 400 targets the RMSE
    is within 10 % of the RMS bound and the claimed 1-sigma covers 68 +- 5 %."""
    model = RadioModel(
        shadowing_db=0.4,
        shadowing_corr_m=30.0,
        fading_db=1.5,
        p0_sigma_db=0.5,
        exponent_sigma=0.01,
    )
    rng = np.random.default_rng(5)
    err2, bound2, covered = [], [], []
    for _ in range(400):
        th = rng.uniform(0, 2 * math.pi)
        x = np.array([30 * math.cos(th), 30 * math.sin(th), 0.0])
        c = hover_covariance_db2(TRIANGLE, N10, replace(model, fading_db=0.0))
        shadow = rng.multivariate_normal(np.zeros(3), c)
        p0_dev = rng.normal(0, model.p0_sigma_db)
        dl = rng.normal(0, model.exponent_sigma)
        d = np.linalg.norm(TRIANGLE - x, axis=1)
        hs = _hovers(
            x,
            TRIANGLE,
            rng,
            model,
            p0_dev=p0_dev,
            shadow=shadow - 10 * dl * np.log10(d),
        )
        fix = locate(hs, params=LocalizeParams(model=model), ground_z_m=0.0)
        assert fix.status == "ok"
        assert fix.position_enu is not None
        e = float(np.hypot(*(fix.position_enu[:2] - x[:2])))
        err2.append(e * e)
        bound2.append(crlb(x, TRIANGLE, N10, model).rms_m ** 2)
        covered.append(e <= fix.error_m)
    ratio = math.sqrt(np.mean(err2) / np.mean(bound2))
    assert ratio == pytest.approx(1.0, abs=0.1)
    assert float(np.mean(covered)) == pytest.approx(COVERAGE_1SIGMA, abs=0.05)


def test_p0_offset_is_estimated_when_the_positions_allow() -> None:
    """Eight positions at different distances and exact data with the beacon
    3 dB hotter than nominal: the fix finds the offset and the position."""
    x = np.array([15.0, -20.0, 0.0])
    a = np.array(
        [
            [80, 0, 100], [-60, 70, 60], [-50, -90, 120], [150, 120, 100],
            [-200, 30, 80], [10, -180, 100], [40, 40, 40], [-20, 250, 110],
        ],
        dtype=float,
    )  # fmt: skip
    model = RadioModel(fading_db=1e-6, p0_sigma_db=10.0)
    hs = _hovers(x, a, np.random.default_rng(0), model, p0_dev=3.0)
    fix = locate(hs, params=LocalizeParams(model=model), ground_z_m=0.0)
    assert fix.status == "ok"
    assert fix.position_enu is not None
    assert fix.p0_offset_db == pytest.approx(3.0, abs=1e-3)
    assert np.allclose(fix.position_enu, x, atol=1e-3)
    # Ignoring the offset (the nominal model) misplaces it.
    plain = locate(hs, params=LocalizeParams(model=replace(model, p0_sigma_db=0.0)))
    assert plain.position_enu is not None
    assert float(np.hypot(*(plain.position_enu[:2] - x[:2]))) > 5.0


def test_matched_estimator_is_exact_on_noise_free_samples() -> None:
    model = preset_model("realistic")
    x = np.array([25.0, -10.0, 0.0])
    hs = _hovers(x, TRIANGLE, np.random.default_rng(0), replace(model, fading_db=0.0))
    fix = locate(hs, params=LocalizeParams(model=model), ground_z_m=0.0)
    assert fix.position_enu is not None
    assert np.allclose(fix.position_enu, x, atol=0.5)
    assert math.isfinite(fix.error_m)
    assert fix.error_m > 0


@pytest.fixture(scope="module")
def small_plan(small: Scenario) -> Plan:
    return solve(small, PlanParams(n_uavs=6), seed=0)


def test_plan_crlb_gives_one_bound_per_target(small_plan: Plan) -> None:
    bounds = plan_crlb(small_plan, preset_model("realistic"))
    assert len(bounds) == len(small_plan.scenario.targets)
    assert all(0 < b.error_m < 200 for b in bounds)
    exact = plan_crlb(small_plan, preset_model("exact"))
    assert all(b.error_m == 0.0 for b in exact)


def test_model_validates_itself() -> None:
    with pytest.raises(InvalidScenarioError):
        RadioModel(shadowing_db=-1.0)
    with pytest.raises(InvalidScenarioError):
        RadioModel(shadowing_corr_m=0.0)
    assert RadioModel(path_loss=PathLossModel(exponent=3.0)).nuisance == ()
    assert RadioModel(p0_sigma_db=1.0, exponent_sigma=0.1).nuisance == (
        "p0",
        "exponent",
    )


def test_plan_crlb_with_range_counts_the_other_hovers(small_plan: Plan) -> None:
    model = preset_model("realistic")
    own = plan_crlb(small_plan, model)
    near = plan_crlb(small_plan, model, range_m=1000.0)
    assert all(b.rms_m <= a.rms_m * (1 + 1e-9) for a, b in zip(own, near, strict=True))
    assert any(b.rms_m < 0.95 * a.rms_m for a, b in zip(own, near, strict=True))
    # A floor above every hover's mean: back to the own three.
    deaf = replace(model, sensitivity_dbm=-40.0)
    same = zip(
        plan_crlb(small_plan, deaf, range_m=1000.0),
        plan_crlb(small_plan, deaf),
        strict=True,
    )
    assert all(a.rms_m == b.rms_m for a, b in same)
