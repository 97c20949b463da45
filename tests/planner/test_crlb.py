"""The radio model's covariance, the Cramér-Rao bound, and the matched estimator."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from planner.crlb import (
    PAYLOAD_RSSI_HZ,
    Crlb,
    RadioModel,
    circle_radii_m,
    circle_radius_m,
    crlb,
    crlb_many,
    hover_covariance_db2,
    information_matrix,
    mean_rssi_dbm,
    plan_crlb,
)
from planner.errors import InvalidScenarioError
from planner.localize import (
    COVERAGE_1SIGMA,
    Hover,
    LocalizeParams,
    error_radius_m,
    locate,
)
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


def _brute_force_crlb(
    plan: Plan, model: RadioModel, i: int, range_m: float, cap: int
) -> Crlb:
    """Target ``i``'s bound from its own hovers and the ``cap`` nearest usable
    other hovers within ``range_m``, found by looking at every hover."""
    anchors = np.array(plan.anchors_enu)
    x = plan.targets_enu[i]
    others = [a for t, row in enumerate(anchors) if t != i for a in row]
    others.sort(key=lambda a: float(np.linalg.norm(a - x)))
    near = [a for a in others if np.linalg.norm(a - x) <= range_m]
    usable = [
        a
        for a in near
        if model.usable_mean(float(mean_rssi_dbm(x, a[None, :], model.path_loss)[0]))
    ][:cap]
    recv = np.vstack([anchors[i], *usable]) if usable else anchors[i]
    n = max(1, math.floor(plan.params.hover_s * PAYLOAD_RSSI_HZ + 1e-9))
    return crlb(x, recv, np.full(len(recv), float(n)), model)


def _brute_force_bound(
    plan: Plan, model: RadioModel, i: int, range_m: float, cap: int
) -> float:
    return _brute_force_crlb(plan, model, i, range_m, cap).error_m


def test_plan_crlb_takes_the_nearest_usable_hovers_up_to_the_cap(
    small_plan: Plan, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The chunked nearest search equals looking at every hover; the cap keeps
    the nearest ones (a cap of 2 here, 48 in use)."""
    import planner.crlb as mod

    model = preset_model("realistic")
    full = plan_crlb(small_plan, model, range_m=1000.0)
    for i in range(len(full)):
        one = _brute_force_crlb(small_plan, model, i, 1000.0, 10_000)
        # the targets with as many receivers are bounded together, as crlb does
        assert full[i].error_m == pytest.approx(one.error_m, rel=1e-9)
        assert np.allclose(full[i].covariance_xy_m2, one.covariance_xy_m2, rtol=1e-9)
    monkeypatch.setattr(mod, "MAX_FOREIGN_HOVERS", 2)
    capped = plan_crlb(small_plan, model, range_m=1000.0)
    for i in range(len(capped)):
        assert capped[i].error_m == pytest.approx(
            _brute_force_bound(small_plan, model, i, 1000.0, 2), rel=1e-9
        )
    assert any(c.error_m > f.error_m * 1.001 for c, f in zip(capped, full, strict=True))


def _nearest_reference(
    targets: np.ndarray, hovers: np.ndarray, per: int, range_m: float, k: int
) -> list[list[int]]:
    """Every hover's distance, sorted by (distance, index) in Python."""
    out = []
    for i, t in enumerate(targets):
        d = np.linalg.norm(hovers - t[None, :], axis=1)
        ranked = sorted(
            (float(d[j]), j)
            for j in range(len(hovers))
            if not i * per <= j < (i + 1) * per
        )
        out.append([j for dj, j in ranked[:k] if dj <= range_m])
    return out


@settings(max_examples=60, deadline=None)
@example(m=2, k=5, range_m=math.inf, grid=False, seed=0)  # more asked than there are
@given(
    m=st.integers(1, 40),
    k=st.integers(1, 30),
    range_m=st.sampled_from([5.0, 20.0, 60.0, 1e9, math.inf]),
    grid=st.booleans(),
    seed=st.integers(0, 2**16),
)
def test_the_tree_and_the_chunks_find_the_same_nearest_hovers(
    m: int, k: int, range_m: float, grid: bool, seed: int
) -> None:
    """Both ways of finding a target's nearest hovers give the reference's
    answer, near ties included: on a grid many hovers are equally far and
    the lower index comes first (10 000 targets take the tree; without its
    slack, ties at its last place are decided against every hover)."""
    import planner.crlb as mod

    rng = np.random.default_rng(seed)
    per = 3
    if grid:  # integer points: exact ties everywhere
        targets = rng.integers(0, 6, (m, 3)).astype(float) * 10.0
        hovers = rng.integers(0, 6, (m * per, 3)).astype(float) * 10.0
    else:
        targets = rng.random((m, 3)) * 100.0
        hovers = np.repeat(targets, per, axis=0) + rng.normal(0, 5, (m * per, 3))
    want = _nearest_reference(targets, hovers, per, range_m, k)
    chunks = mod._nearest_hovers(targets, hovers, per, range_m, k)
    tree = mod._nearest_hovers(targets, hovers, per, range_m, k, tree_from_pairs=0)
    assert [c.tolist() for c in chunks] == want
    assert [t.tolist() for t in tree] == want
    # No slack: a tie at the last place is common, and decided exactly.
    slack, mod._TREE_SLACK = mod._TREE_SLACK, 0
    try:
        tight = mod._nearest_hovers(targets, hovers, per, range_m, k, tree_from_pairs=0)
    finally:
        mod._TREE_SLACK = slack
    assert [t.tolist() for t in tight] == want


def test_plan_crlb_puts_each_hover_at_its_vehicles_height(small_plan: Plan) -> None:
    model = preset_model("realistic")
    flat = plan_crlb(small_plan, model)
    alt = small_plan.params.altitude_m
    at_alt = plan_crlb(small_plan, model, heights_m=dict.fromkeys(range(1, 7), alt))
    assert [b.error_m for b in at_alt] == [b.error_m for b in flat]
    higher = plan_crlb(small_plan, model, heights_m=dict.fromkeys(range(1, 7), 3 * alt))
    assert all(h.error_m > f.error_m for h, f in zip(higher, flat, strict=True))
    # the heights are taken per vehicle: slot 0 of group 0 alone moves
    one = {s: alt for s in range(1, 7)} | {1: 2 * alt}
    moved = plan_crlb(small_plan, model, heights_m=one)
    group0 = {t for r in small_plan.routes if r.sysid == 1 for t, _ in r.visits}
    for i, (m, f) in enumerate(zip(moved, flat, strict=True)):
        assert (m.error_m != f.error_m) == (i in group0)


@settings(max_examples=40, deadline=None)
@given(
    a=st.floats(1e-6, 1e6),
    ratio=st.floats(1e-12, 1.0),
    angle=st.floats(0.0, math.pi),
)
def test_circle_radius_matches_the_localizer_and_the_batch(
    a: float, ratio: float, angle: float
) -> None:
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    cov = rot @ np.diag([a, a * ratio]) @ rot.T
    r = circle_radius_m(cov)
    assert r == pytest.approx(error_radius_m(cov), rel=1e-9)
    assert circle_radii_m(np.stack([cov, 4 * cov]))[0] == r
    assert circle_radii_m(np.stack([cov, 4 * cov]))[1] == pytest.approx(2 * r, rel=1e-9)
    assert circle_radii_m(np.zeros((1, 2, 2)))[0] == 0.0


def test_crlb_many_equals_crlb_target_by_target() -> None:
    rng = np.random.default_rng(5)
    x = rng.normal(size=(30, 3)) * 60
    a = x[:, None, :] + rng.normal(size=(30, 3, 3)) * 90
    a[:, :, 2] = rng.uniform(20, 120, (30, 3))
    a[0] = [[0, 0, 50], [10, 0, 50], [20, 0, 50]]  # on one line: unresolved
    n = np.array([10.0, 4.0, 7.0])
    models = (preset_model("realistic"), RadioModel(shadowing_db=3.0),
              RadioModel(shadowing_db=2.0, shadowing_corr_m=50.0, fading_db=1.0))  # fmt: skip
    for model in models:
        want = [crlb(x[i], a[i], n, model).error_m for i in range(30)]
        assert crlb_many(x, a, n, model) == pytest.approx(want, rel=1e-12)
    assert np.all(crlb_many(x, a, n, preset_model("exact")) == 0.0)
