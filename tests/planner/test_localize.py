"""planner.localize: eq. 1 inversion, eq. 2 trilateration, error estimate, statuses.

The forward model here is written out in the tests (not imported from
planner.localize or sitl), so an error in the inversion cannot cancel itself.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from planner.localize import (
    COVERAGE_1SIGMA,
    Hover,
    LocalizeParams,
    average_hover,
    closed_form_enu,
    error_radius_m,
    geometry_problem,
    locate,
    pooled_sigma_db,
    rssi_to_range_m,
)
from planner.types import PathLossModel

RADIO = PathLossModel(p0_dbm=-40.0, d0_m=1.0, exponent=2.0)


def forward_dbm(
    distance_m: float | np.ndarray, radio: PathLossModel = RADIO
) -> np.ndarray:
    """Eq. 1 written independently: P0 - 10 λ log10(d / d0)."""
    return radio.p0_dbm - 20.0 * (radio.exponent / 2.0) * np.log10(
        np.asarray(distance_m) / radio.d0_m
    )


def hovers_for(
    target: np.ndarray,
    anchors: np.ndarray,
    *,
    sigma_db: float = 0.0,
    samples: int = 10,
    rng: np.random.Generator | None = None,
    radio: PathLossModel = RADIO,
) -> list[Hover]:
    out = []
    for k, a in enumerate(anchors):
        d = float(np.linalg.norm(a - target))
        p = np.full(samples, forward_dbm(d, radio))
        if sigma_db > 0:
            assert rng is not None
            p = p + rng.normal(0.0, sigma_db, samples)
        out.append(
            Hover(
                sysid=k + 1,
                anchor=k,
                receivers_enu=np.tile(a, (samples, 1)),
                rssi_dbm=p,
            )
        )
    return out


def triangle(
    centre: np.ndarray, radius_m: float, rot: float, alt_m: float
) -> np.ndarray:
    return np.array(
        [
            [
                centre[0] + radius_m * math.cos(rot + 2 * math.pi * k / 3),
                centre[1] + radius_m * math.sin(rot + 2 * math.pi * k / 3),
                alt_m,
            ]
            for k in range(3)
        ]
    )


def test_range_inverts_eq1() -> None:
    assert rssi_to_range_m(-40.0, RADIO) == pytest.approx(1.0)
    assert rssi_to_range_m(-80.0, RADIO) == pytest.approx(100.0)
    radio = PathLossModel(p0_dbm=-30.0, d0_m=2.0, exponent=3.0)
    assert rssi_to_range_m(forward_dbm(250.0, radio), radio) == pytest.approx(250.0)


def test_hover_is_averaged_in_dbm_not_in_range() -> None:
    h = Hover(
        sysid=1,
        anchor=0,
        receivers_enu=np.zeros((2, 3)),
        rssi_dbm=np.array([-70.0, -90.0]),
    )
    r = average_hover(h, RADIO)
    assert r.rssi_dbm == pytest.approx(-80.0)
    assert r.range_m == pytest.approx(100.0)  # not mean(31.6, 316) = 174
    assert r.samples == 2
    assert r.spread_db == pytest.approx(math.sqrt(200.0))


coords = st.floats(-2000, 2000)


@given(
    tx=coords,
    ty=coords,
    tz=st.floats(-20, 30),
    radius=st.floats(30, 400),
    rot=st.floats(0, 2 * math.pi),
    dx=st.floats(-0.4, 0.4),
    dy=st.floats(-0.4, 0.4),
    alt=st.floats(40, 200),
    dz=st.lists(st.floats(-3, 3), min_size=3, max_size=3),
    known_height=st.booleans(),
)
def test_noise_free_trilateration_returns_the_target(
    tx: float,
    ty: float,
    tz: float,
    radius: float,
    rot: float,
    dx: float,
    dy: float,
    alt: float,
    dz: list[float],
    known_height: bool,
) -> None:
    target = np.array([tx, ty, tz])
    # Anchors well spread around (not necessarily centred on) the target, at
    # flight altitude with a few metres of height difference.
    centre = target[:2] + radius * np.array([dx, dy])
    anchors = triangle(centre, radius, rot, tz + alt)
    anchors[:, 2] += np.array(dz)
    fix = locate(
        hovers_for(target, anchors, samples=3),
        params=LocalizeParams(radio=RADIO, sigma_db=0.0),
        ground_z_m=tz if known_height else None,
    )
    assert fix.status == "ok"
    assert fix.position_enu is not None
    assert np.linalg.norm(fix.position_enu - target) < 1e-6
    assert fix.error_m == 0.0
    assert fix.residual_m < 1e-6
    assert fix.samples == 9


def test_closed_form_keeps_the_root_below_the_uavs() -> None:
    target = np.array([10.0, -5.0, 0.0])
    anchors = triangle(np.zeros(2), 100.0, 0.3, 100.0)
    d = np.linalg.norm(anchors - target, axis=1)
    root = closed_form_enu(anchors, d)
    assert np.allclose(root, target, atol=1e-6)  # not the mirror at z = 200
    mirror = target.copy()
    mirror[2] = 200.0
    assert np.allclose(np.linalg.norm(anchors - mirror, axis=1), d)


def test_error_radius_is_the_68_percent_circle() -> None:
    # Circular: r = sigma * sqrt(-2 ln(1 - 0.6827)) = 1.515 sigma.
    assert error_radius_m(np.eye(2) * 4.0) == pytest.approx(
        2.0 * math.sqrt(-2 * math.log(1 - COVERAGE_1SIGMA)), rel=1e-6
    )
    # Very elongated: tends to the 1-D 1-sigma interval.
    assert error_radius_m(np.diag([9.0, 1e-12])) == pytest.approx(3.0, rel=1e-3)
    assert error_radius_m(np.zeros((2, 2))) == 0.0
    # Monte Carlo on an ellipse.
    rng = np.random.default_rng(5)
    cov = np.array([[9.0, 2.0], [2.0, 1.5]])
    r = error_radius_m(cov)
    e = rng.multivariate_normal([0, 0], cov, size=200_000)
    assert np.mean(np.hypot(e[:, 0], e[:, 1]) <= r) == pytest.approx(
        COVERAGE_1SIGMA, abs=0.005
    )


@pytest.mark.parametrize("known_height", [True, False])
def test_error_estimate_is_calibrated_under_shadowing(known_height: bool) -> None:
    """sigma = 3 dB per sample, 10 samples per hover: the reported 1-sigma
    horizontal error covers the actual error for about 68 % of targets."""
    rng = np.random.default_rng(20261214)
    n_targets = 400
    covered = 0
    for _ in range(n_targets):
        target = np.array([*rng.uniform(-30, 30, 2), 0.0])
        anchors = triangle(np.zeros(2), 100.0, rng.uniform(0, 2 * math.pi), 100.0)
        fix = locate(
            hovers_for(target, anchors, sigma_db=3.0, rng=rng),
            params=LocalizeParams(radio=RADIO, sigma_db=3.0),
            ground_z_m=0.0 if known_height else None,
        )
        assert fix.status == "ok"
        assert fix.position_enu is not None
        err = float(np.hypot(*(fix.position_enu[:2] - target[:2])))
        covered += err <= fix.error_m
    # Binomial sd at n = 400 is 0.023; allow about 3 sd.
    assert covered / n_targets == pytest.approx(COVERAGE_1SIGMA, abs=0.07)


def test_sigma_is_estimated_from_the_scatter_inside_hovers() -> None:
    rng = np.random.default_rng(3)
    hovers = []
    for _ in range(100):
        target = np.array([*rng.uniform(-30, 30, 2), 0.0])
        hovers += hovers_for(
            target, triangle(np.zeros(2), 100.0, 0.0, 100.0), sigma_db=2.0, rng=rng
        )
    est = pooled_sigma_db(hovers)
    assert est is not None
    assert est == pytest.approx(2.0, rel=0.05)
    single = Hover(
        sysid=1, anchor=0, receivers_enu=np.zeros((1, 3)), rssi_dbm=np.array([-60.0])
    )
    assert pooled_sigma_db([single]) is None


def test_unknown_sigma_gives_a_fix_without_an_error_estimate() -> None:
    target = np.array([5.0, 5.0, 0.0])
    hovers = hovers_for(target, triangle(np.zeros(2), 100.0, 0.0, 100.0), samples=1)
    fix = locate(hovers, params=LocalizeParams(radio=RADIO), ground_z_m=0.0)
    assert fix.status == "ok"
    assert math.isnan(fix.error_m)
    assert fix.covariance_enu_m2 is None


def test_fewer_than_three_anchors_is_too_few() -> None:
    target = np.zeros(3)
    hovers = hovers_for(target, triangle(np.zeros(2), 100.0, 0.0, 100.0))
    fix = locate(hovers[:2], params=LocalizeParams(sigma_db=0.0))
    assert fix.status == "too-few-measurements"
    assert fix.position_enu is None
    assert fix.samples == 20
    # two hovers at the same anchor are still one anchor
    same = [hovers[0], hovers[1]]
    same[1] = Hover(
        sysid=2, anchor=0, receivers_enu=hovers[1].receivers_enu,
        rssi_dbm=hovers[1].rssi_dbm,
    )  # fmt: skip
    assert locate([*same, hovers[0]]).status == "too-few-measurements"
    assert locate([]).status == "too-few-measurements"


def test_anchors_on_a_line_are_degenerate() -> None:
    target = np.array([0.0, 30.0, 0.0])
    anchors = np.array([[-100.0, 0, 100], [0.0, 0, 100], [100.0, 0, 100]])
    fix = locate(hovers_for(target, anchors), params=LocalizeParams(sigma_db=1.0))
    assert fix.status == "degenerate-geometry"
    assert fix.position_enu is None


def test_target_in_the_uavs_plane_is_degenerate_when_solving_height() -> None:
    target = np.array([0.0, 0.0, 100.0])
    anchors = triangle(np.zeros(2), 100.0, 0.0, 100.0)
    fix = locate(hovers_for(target, anchors), params=LocalizeParams(sigma_db=1.0))
    assert fix.status == "degenerate-geometry"


def test_geometry_problem_before_a_flight_agrees_with_locate_after_it() -> None:
    """What gcs plan refuses (planner.solve.check_geometry) is what locate
    would call degenerate: the same two tests."""
    target = np.array([0.0, 30.0, 0.0])
    line = np.array([[-100.0, 0, 100], [0.0, 0, 100], [100.0, 0, 100]])
    assert geometry_problem(line, target) == "the measurement positions are on a line"
    on_target = np.tile(np.array([0.0, 30.0, 100.0]), (3, 1))
    assert geometry_problem(on_target, target) is not None
    good = triangle(np.zeros(2), 100.0, 0.0, 100.0)
    assert geometry_problem(good, target) is None
    assert locate(hovers_for(target, good), params=LocalizeParams()).status == "ok"
    # in the UAVs' plane: fine with the height known, not when solving for it
    level = np.array([0.0, 0.0, 100.0])
    assert geometry_problem(good, level) is None
    assert "unresolved" in str(geometry_problem(good, level, height_known=False))
    # far outside a 2 m triangle: a direction is unresolved
    tiny = triangle(np.array([4000.0, 0.0]), 2.0, 0.0, 100.0)
    assert "unresolved" in str(geometry_problem(tiny, np.zeros(3)))


def test_repeated_hovers_are_merged() -> None:
    target = np.array([3.0, -4.0, 0.0])
    hovers = hovers_for(target, triangle(np.zeros(2), 80.0, 1.0, 90.0))
    fix = locate([*hovers, hovers[0]], params=LocalizeParams(sigma_db=0.0))
    assert fix.status == "ok"
    assert len(fix.hovers) == 3
    assert fix.samples == 40


def test_results_are_frozen_and_read_only() -> None:
    target = np.array([3.0, -4.0, 0.0])
    fix = locate(hovers_for(target, triangle(np.zeros(2), 80.0, 1.0, 90.0)))
    assert fix.position_enu is not None
    with pytest.raises(ValueError, match="read-only"):
        fix.position_enu[0] = 1.0
    with pytest.raises(AttributeError):
        fix.status = "ok"  # type: ignore[misc]


def test_geotags_dragged_at_the_hover_edges_do_not_move_the_fix() -> None:
    """A GCS interpolating between a fix inside the hover and one on the leg
    tags the first or last sample metres away; the median ignores them."""
    target = np.array([12.0, -7.0, 0.0])
    hovers = hovers_for(target, triangle(np.zeros(2), 100.0, 0.4, 100.0))
    dragged = []
    for h in hovers:
        recv = np.array(h.receivers_enu)
        recv[0] += [-1.7, -1.2, 0.0]
        recv[-1] += [2.0, 0.0, 0.0]
        dragged.append(
            Hover(
                sysid=h.sysid, anchor=h.anchor, receivers_enu=recv, rssi_dbm=h.rssi_dbm
            )
        )
    fix = locate(dragged, params=LocalizeParams(sigma_db=0.0), ground_z_m=0.0)
    assert fix.position_enu is not None
    assert np.linalg.norm(fix.position_enu - target) < 1e-6
