"""The geometry chooser for an accuracy (planner.accuracy): the predicted errors,
the layers, the energy proxy, the choice and its invariants."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from planner.accuracy import (
    AccuracyChoice,
    AccuracyShortfall,
    AccuracyTarget,
    EnergyProxy,
    Geometry,
    GeometryGrid,
    Layers,
    choose_geometry,
    errors_m,
    hover_samples,
    target_error_m,
)
from planner.crlb import RadioModel, crlb
from planner.errors import InvalidScenarioError
from planner.separation import SafetyParams, layer_altitudes_m
from planner.solve import plan as solve
from planner.types import Plan, PlanParams, Scenario
from planner.world import preset_model

REALISTIC = preset_model("realistic")


def _target(name: str, x: float, y: float, z: float = 0.0) -> AccuracyTarget:
    return AccuracyTarget(name=name, position_enu=np.array([x, y, z]))


def _flat_energy(g: Geometry) -> float:
    """A proxy that grows with each axis (hover most)."""
    return 1000.0 * g.hover_s + 2.0 * g.anchor_radius_m + 3.0 * g.altitude_m


SMALL_GRID = GeometryGrid(
    radii_m=(30.0, 60.0, 100.0, 200.0),
    altitudes_m=(40.0, 80.0),
    hovers_s=(1.0, 2.0, 6.0, 20.0),
)


# -- the predicted error -------------------------------------------------------


def test_target_error_is_the_crlb_of_the_own_triangle() -> None:
    t = _target("T", 120.0, -40.0, 3.0)
    ang = np.radians([0.0, 120.0, 240.0])
    recv = np.column_stack(
        [120 + 80 * np.cos(ang), -40 + 80 * np.sin(ang), np.full(3, 60.0)]
    )
    want = crlb(t.position_enu, recv, np.full(3, 10.0), REALISTIC).error_m
    assert target_error_m(t, 80.0, (60.0,) * 3, 10, REALISTIC) == pytest.approx(
        want, rel=1e-12
    )


def test_triangle_bound_ignores_orientation_and_which_corner_is_high() -> None:
    # Why the chooser needs one triangle per height multiset (module docstring).
    x = np.array([0.0, 0.0, 0.0])
    z = np.array([40.0, 50.0, 60.0])
    values = []
    for theta in (0.0, 0.3, 1.1):
        ang = theta + np.radians([0.0, 120.0, 240.0])
        xy = np.column_stack([70 * np.cos(ang), 70 * np.sin(ang)])
        for order in ((0, 1, 2), (2, 0, 1), (1, 0, 2)):
            recv = np.column_stack([xy, z[list(order)]])
            values.append(crlb(x, recv, np.full(3, 10.0), REALISTIC).error_m)
    assert max(values) == pytest.approx(min(values), rel=1e-9)


def test_given_anchors_take_the_worst_assignment_of_heights() -> None:
    xy = np.array([[50.0, 0.0], [-20.0, 60.0], [-30.0, -200.0]])
    t = AccuracyTarget(name="G", position_enu=np.zeros(3), anchors_xy=xy)
    z = (40.0, 70.0, 100.0)
    each = [
        crlb(
            np.zeros(3), np.column_stack([xy, np.array(p)]), np.full(3, 10.0), REALISTIC
        ).error_m
        for p in ((40, 70, 100), (40, 100, 70), (70, 40, 100), (70, 100, 40),
                  (100, 40, 70), (100, 70, 40))
    ]  # fmt: skip
    assert target_error_m(t, 10.0, z, 10, REALISTIC) == pytest.approx(
        max(each), rel=1e-12
    )
    assert max(each) > min(each) * 1.01  # the assignment matters for a skew set


def test_batched_errors_equal_the_single_ones() -> None:
    targets = [
        _target("A", 0.0, 0.0),
        _target("B", 500.0, 300.0, -0.4),
        AccuracyTarget(
            name="C",
            position_enu=np.array([10.0, 10.0, 0.0]),
            anchors_xy=np.array([[60.0, 10.0], [10.0, 90.0], [-60.0, -30.0]]),
        ),
    ]
    z = (40.0, 50.0, 60.0)
    got = errors_m(targets, 70.0, z, 7, REALISTIC, range_m=1000.0)
    want = [target_error_m(t, 70.0, z, 7, REALISTIC, range_m=1000.0) for t in targets]
    assert got == pytest.approx(want, rel=1e-12)


def test_unheard_hovers_make_the_error_infinite() -> None:
    t = _target("T", 0.0, 0.0)
    assert target_error_m(t, 300.0, (100.0,) * 3, 10, REALISTIC, range_m=200.0) == (
        math.inf
    )
    deaf = replace(REALISTIC, sensitivity_dbm=-60.0)  # -40 - 20 log10(d) < -57
    assert target_error_m(t, 100.0, (100.0,) * 3, 10, deaf) == math.inf


def test_correlated_shadowing_caps_what_a_longer_hover_buys() -> None:
    t = _target("T", 0.0, 0.0)
    z = (100.0,) * 3
    corr = [target_error_m(t, 100.0, z, n, REALISTIC) for n in (10, 100, 1000)]
    iid = RadioModel(shadowing_db=1.0, fading_db=2.0)
    free = [target_error_m(t, 100.0, z, n, iid) for n in (10, 100, 1000)]
    assert free[2] == pytest.approx(free[0] / 10, rel=1e-6)  # 1 / sqrt(n)
    assert corr[2] > 0.8 * corr[0]  # the shared shadowing does not average
    assert corr[0] > corr[1] > corr[2]  # but more samples never hurt


def test_best_radius_grows_with_the_altitude() -> None:
    t = _target("T", 0.0, 0.0)
    radii = np.arange(10.0, 301.0, 10.0)
    best = []
    for h in (30.0, 60.0, 120.0):
        e = [target_error_m(t, r, (h,) * 3, 10, REALISTIC) for r in radii]
        k = int(np.argmin(e))
        assert 0 < k < len(radii) - 1  # an interior optimum
        best.append(radii[k])
    assert best[0] < best[1] < best[2]


def test_hover_samples_counts_as_the_plan_bound() -> None:
    assert hover_samples(2.0) == 10
    assert hover_samples(0.1) == 1
    assert hover_samples(1.0, 3.0) == 3


# -- layers and energy ---------------------------------------------------------


@pytest.fixture(scope="module")
def small_plan(small: Scenario) -> Plan:
    return solve(small, PlanParams(n_uavs=6, method="tdca"), seed=0)


@pytest.mark.parametrize("ceiling", [60.0, 120.0, 200.0])
def test_layers_are_the_separation_layers(small_plan: Plan, ceiling: float) -> None:
    safety = SafetyParams(ceiling_m=ceiling)
    layers = Layers(n_uavs=6, min_separation_m=10.0, ceiling_m=ceiling)
    p = replace(small_plan, params=replace(small_plan.params, altitude_m=40.0))
    launch = {r.sysid: (0.0, 0.0, 0.0) for r in p.routes}
    assert layers.altitudes_m(40.0) == layer_altitudes_m(p, safety, launch)
    assert layers.max_altitude_m == ceiling - 5.0


def test_group_heights_hold_each_groups_three_layers() -> None:
    layers = Layers(
        n_uavs=6, min_separation_m=10.0, ceiling_m=75.0, launch_heights_m={4: 2.0}
    )
    # room 70 - 30 = 40 m: five layers 30..70; sysid 4 launches 2 m up: 4 layers
    assert layers.altitudes_m(30.0) == {1: 30, 2: 40, 3: 50, 4: 60, 5: 70, 6: 30}
    assert layers.group_heights_m(30.0) == ((30, 40, 50), (62.0, 70, 30))


def test_energy_proxy_reprices_the_reference_plan(small_plan: Plan) -> None:
    proxy = EnergyProxy.from_plan(small_plan, climb_j_per_m=0.0)
    p = small_plan.params
    base = Geometry(
        anchor_radius_m=p.anchor_radius_m, altitude_m=p.altitude_m, hover_s=p.hover_s
    )
    assert proxy.max_energy_j(base) == pytest.approx(small_plan.max_energy_j, rel=1e-9)
    longer = replace(base, hover_s=3 * p.hover_s)
    visits = max(len(r.visits) for r in small_plan.routes)
    assert proxy.max_energy_j(longer) > proxy.max_energy_j(base)
    assert proxy.max_energy_j(longer) <= proxy.max_energy_j(base) + (
        2 * p.energy.measure_j * visits + 1e-6
    )
    assert proxy.measure_j_at(4.0) == pytest.approx(p.energy.measure_j * 2)
    climbing = EnergyProxy.from_plan(small_plan, climb_j_per_m=40.0)
    assert climbing.max_energy_j(base) == pytest.approx(
        proxy.max_energy_j(base) + 40.0 * 2 * p.altitude_m
    )


# -- the choice ----------------------------------------------------------------


def test_the_cheapest_geometry_that_meets_the_accuracy_wins() -> None:
    targets = [_target("A", 0.0, 0.0), _target("B", 400.0, 0.0)]
    result = choose_geometry(
        targets, SMALL_GRID, 25.0, model=REALISTIC, energy_j=_flat_energy
    )
    assert isinstance(result, AccuracyChoice)
    assert result.worst_error_m <= 25.0
    assert result.energy_j == _flat_energy(result.geometry)
    # brute force over the grid: no cheaper candidate meets it
    for r in SMALL_GRID.radii_m:
        for h in SMALL_GRID.altitudes_m:
            for t in SMALL_GRID.hovers_s:
                g = Geometry(anchor_radius_m=r, altitude_m=h, hover_s=t)
                e = target_error_m(targets[0], r, (h,) * 3, hover_samples(t), REALISTIC)
                if e <= 25.0:
                    assert _flat_energy(g) >= result.energy_j


def test_a_longer_hover_only_when_the_short_one_misses() -> None:
    targets = [_target("A", 0.0, 0.0)]
    grid = GeometryGrid(radii_m=(80.0,), altitudes_m=(80.0,), hovers_s=(1.0, 2.0, 30.0))
    errs = [
        target_error_m(targets[0], 80.0, (80.0,) * 3, n, REALISTIC)
        for n in (5, 10, 150)
    ]
    for a, hover in ((errs[0] + 0.01, 1.0), (errs[1] + 0.001, 2.0), (errs[2], 30.0)):
        got = choose_geometry(targets, grid, a, model=REALISTIC, energy_j=_flat_energy)
        assert isinstance(got, AccuracyChoice)
        assert got.geometry.hover_s == hover


def test_an_impossible_accuracy_names_the_targets_and_their_best() -> None:
    far = AccuracyTarget(
        name="FAR",
        position_enu=np.zeros(3),
        anchors_xy=np.array([[900.0, 0.0], [950.0, 40.0], [920.0, -60.0]]),
    )
    targets = [_target("NEAR", 0.0, 0.0), far]
    result = choose_geometry(
        targets, SMALL_GRID, 20.0, model=REALISTIC, energy_j=_flat_energy
    )
    assert isinstance(result, AccuracyShortfall)
    assert [t.name for t in result.targets] == ["FAR"]
    best = result.targets[0]
    assert best.best_error_m > 20.0
    assert best.geometry.hover_s == SMALL_GRID.hovers_s[-1]
    text = result.message("CRLB")
    assert "FAR" in text
    assert f"{best.best_error_m:.1f} m at best" in text
    assert "--anchor-radius" in text
    assert "nothing written" in text


def test_layers_make_a_low_altitude_less_attractive() -> None:
    targets = [_target("A", 0.0, 0.0)]
    grid = GeometryGrid(radii_m=(40.0,), altitudes_m=(30.0,), hovers_s=(2.0,))
    flat = target_error_m(targets[0], 40.0, (30.0,) * 3, 10, REALISTIC)
    layers = Layers(n_uavs=12, min_separation_m=10.0, ceiling_m=120.0)
    got = choose_geometry(
        targets, grid, 100.0, model=REALISTIC, energy_j=_flat_energy, layers=layers
    )
    assert isinstance(got, AccuracyChoice)
    assert got.worst_error_m > 2 * flat  # a group measures from 90-110 m


def test_bad_inputs_are_refused() -> None:
    with pytest.raises(InvalidScenarioError, match="accuracy"):
        choose_geometry([_target("A", 0, 0)], SMALL_GRID, 0.0, model=REALISTIC,
                        energy_j=_flat_energy)  # fmt: skip
    with pytest.raises(InvalidScenarioError, match="increasing"):
        GeometryGrid(radii_m=(2.0, 1.0), altitudes_m=(1.0,), hovers_s=(1.0,))
    with pytest.raises(InvalidScenarioError, match="no altitude"):
        GeometryGrid.around(
            radius_m=None, altitude_m=None, hover_s=None, min_altitude_m=90.0,
            max_altitude_m=80.0,
            base=Geometry(anchor_radius_m=100, altitude_m=100, hover_s=2),
        )  # fmt: skip


def test_grid_fixes_the_given_axes_and_spans_the_altitudes() -> None:
    base = Geometry(anchor_radius_m=85.0, altitude_m=100.0, hover_s=2.5)
    g = GeometryGrid.around(radius_m=None, altitude_m=None, hover_s=2.5,
                            min_altitude_m=33.0, max_altitude_m=115.0, base=base)  # fmt: skip
    assert g.hovers_s == (2.5,)
    assert 85.0 in g.radii_m
    assert g.altitudes_m[0] == 33.0
    assert g.altitudes_m[-1] == 115.0
    assert {40.0, 100.0, 110.0} <= set(g.altitudes_m)


# -- invariants ----------------------------------------------------------------

_targets = st.lists(
    st.tuples(st.floats(-2000, 2000), st.floats(-2000, 2000), st.floats(-5, 20)),
    min_size=1,
    max_size=4,
).map(lambda pts: [_target(f"T{i}", x, y, z) for i, (x, y, z) in enumerate(pts)])
_layers = st.sampled_from(
    [None, Layers(n_uavs=6, min_separation_m=10.0, ceiling_m=120.0)]
)


def _errors_under(t: AccuracyTarget, g: Geometry, layers: Layers | None) -> float:
    """The bound the choice promises, recomputed with :func:`planner.crlb.crlb`."""
    triples = [(g.altitude_m,) * 3]
    if layers is not None:
        triples += list(layers.group_heights_m(g.altitude_m))
    n = hover_samples(g.hover_s)
    return max(
        target_error_m(t, g.anchor_radius_m, z, n, REALISTIC, range_m=1000.0)
        for z in triples
    )


@settings(max_examples=25, deadline=None)
@given(targets=_targets, accuracy=st.floats(5.0, 80.0), layers=_layers)
def test_the_choice_meets_the_accuracy_for_every_target(
    targets: list[AccuracyTarget], accuracy: float, layers: Layers | None
) -> None:
    got = choose_geometry(targets, SMALL_GRID, accuracy, model=REALISTIC,
                          energy_j=_flat_energy, layers=layers, range_m=1000.0)  # fmt: skip
    if isinstance(got, AccuracyChoice):
        for t, e in zip(targets, got.errors_m, strict=True):
            assert _errors_under(t, got.geometry, layers) == pytest.approx(e, rel=1e-9)
            assert e <= accuracy
    else:
        assert got.targets  # names who cannot meet it with the joint geometry
        assert got.joint_error_m > accuracy
        assert max(s.error_m for s in got.targets) == got.joint_error_m
        for s in got.targets:
            assert s.error_m > accuracy
            assert s.best_error_m <= s.error_m
            assert _errors_under(
                next(t for t in targets if t.name == s.name), s.geometry, layers
            ) == pytest.approx(s.best_error_m, rel=1e-9)


@settings(max_examples=25, deadline=None)
@given(
    targets=_targets,
    a=st.floats(5.0, 80.0),
    b=st.floats(5.0, 80.0),
    layers=_layers,
)
def test_a_tighter_accuracy_never_costs_less(
    targets: list[AccuracyTarget], a: float, b: float, layers: Layers | None
) -> None:
    tight, loose = sorted((a, b))
    kw = {
        "model": REALISTIC,
        "energy_j": _flat_energy,
        "layers": layers,
        "range_m": 1000.0,
    }
    t = choose_geometry(targets, SMALL_GRID, tight, **kw)  # type: ignore[arg-type]
    lo = choose_geometry(targets, SMALL_GRID, loose, **kw)  # type: ignore[arg-type]
    if isinstance(t, AccuracyChoice):
        assert isinstance(lo, AccuracyChoice)  # what meets tight meets loose
        assert t.energy_j >= lo.energy_j
        assert t.worst_error_m <= tight
    if isinstance(lo, AccuracyShortfall):
        assert isinstance(t, AccuracyShortfall)


@settings(max_examples=15, deadline=None)
@given(targets=_targets, layers=_layers)
def test_an_accuracy_below_the_best_names_the_targets(
    targets: list[AccuracyTarget], layers: Layers | None
) -> None:
    best = min(
        max(
            _errors_under(
                t, Geometry(anchor_radius_m=r, altitude_m=h, hover_s=20.0), layers
            )
            for t in targets
        )
        for r in SMALL_GRID.radii_m
        for h in SMALL_GRID.altitudes_m
    )
    got = choose_geometry(targets, SMALL_GRID, best * 0.999, model=REALISTIC,
                          energy_j=_flat_energy, layers=layers, range_m=1000.0)  # fmt: skip
    assert isinstance(got, AccuracyShortfall)
    names = {t.name for t in targets}
    assert got.targets
    assert {s.name for s in got.targets} <= names
    assert got.joint_error_m == pytest.approx(best, rel=1e-9)


def test_given_anchors_do_not_move_with_the_radius(with_anchors: Scenario) -> None:
    p = solve(with_anchors, PlanParams(n_uavs=6, method="tdca"), seed=0)
    proxy = EnergyProxy.from_plan(p, climb_j_per_m=0.0)
    base = Geometry(anchor_radius_m=100.0, altitude_m=100.0, hover_s=2.0)
    assert proxy.max_energy_j(base) == pytest.approx(p.max_energy_j, rel=1e-9)
    wide = replace(base, anchor_radius_m=300.0)
    assert proxy.max_energy_j(wide) == proxy.max_energy_j(base)
    # and the chooser gives them only the hover and the altitude
    targets = [
        AccuracyTarget(
            name=t.name,
            position_enu=p.targets_enu[i],
            anchors_xy=p.anchors_enu[i][:, :2],
        )
        for i, t in enumerate(with_anchors.targets[:3])
    ]
    a = errors_m(targets, 30.0, (100.0,) * 3, 10, REALISTIC)
    b = errors_m(targets, 300.0, (100.0,) * 3, 10, REALISTIC)
    assert np.array_equal(a, b)


def test_a_given_altitude_is_kept_outside_the_search_limits() -> None:
    base = Geometry(anchor_radius_m=100.0, altitude_m=20.0, hover_s=2.0)
    g = GeometryGrid.around(radius_m=None, altitude_m=20.0, hover_s=None,
                            min_altitude_m=30.0, max_altitude_m=115.0, base=base)  # fmt: skip
    assert g.altitudes_m == (20.0,)


def test_real_proxy_a_tighter_accuracy_costs_at_least_as_much(
    small_plan: Plan,
) -> None:
    proxy = EnergyProxy.from_plan(small_plan, climb_j_per_m=41.2)
    layers = Layers(n_uavs=6, min_separation_m=10.0, ceiling_m=120.0)
    targets = [
        AccuracyTarget(name=t.name, position_enu=small_plan.targets_enu[i])
        for i, t in enumerate(small_plan.scenario.targets)
    ]
    grid = GeometryGrid(radii_m=(40.0, 80.0, 120.0), altitudes_m=(40.0, 70.0, 100.0),
                        hovers_s=(1.0, 2.0, 6.0, 20.0))  # fmt: skip
    energies = []
    for a in (60.0, 40.0, 32.0, 28.0, 26.0):
        got = choose_geometry(
            targets,
            grid,
            a,
            model=REALISTIC,
            energy_j=lambda g: proxy.max_energy_j(g, layers.altitudes_m(g.altitude_m)),
            layers=layers,
            range_m=1000.0,
        )
        if isinstance(got, AccuracyShortfall):
            break
        assert got.worst_error_m <= a
        energies.append(got.energy_j)
    assert len(energies) >= 3
    assert energies == sorted(energies)
