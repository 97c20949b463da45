"""Shared test helpers: build scenarios from ENU points, check plan invariants."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from planner.geo import LocalFrame
from planner.types import GeoPoint, Plan, Scenario, Target

HOME = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def scenario_from_xy(xy: np.ndarray, anchors: np.ndarray | None = None) -> Scenario:
    frame = LocalFrame(HOME)
    geo = frame.to_geodetic(np.column_stack([xy, np.zeros(len(xy))]))
    targets = []
    for i, (lat, lon, _) in enumerate(geo):
        given: tuple[GeoPoint, ...] = ()
        if anchors is not None:
            a = frame.to_geodetic(np.column_stack([anchors[i], np.zeros(3)]))
            given = tuple(GeoPoint(lat_deg=p[0], lon_deg=p[1]) for p in a)
        targets.append(
            Target(
                name=f"T{i}",
                beacon=i + 1,
                position=GeoPoint(lat_deg=lat, lon_deg=lon),
                anchors=given,
            )
        )
    return Scenario(home=HOME, targets=tuple(targets))


def check_plan(p: Plan) -> None:
    """Every target measured exactly three times, by three distinct vehicles of
    one group, at three distinct anchors; a group's vehicles share the group's
    target sequence; waypoints are the visited anchors at flight altitude;
    energies equal an independent recomputation (eqs. 3-5); the maximum is at
    least every lower bound the plan reports."""
    m = len(p.scenario.targets)
    n = p.params.n_uavs
    assert sorted(r.sysid for r in p.routes) == list(range(1, n + 1))
    by_target: dict[int, list[tuple[int, int, int]]] = {i: [] for i in range(m)}
    for r in p.routes:
        assert r.sysid == 3 * r.group + r.slot + 1
        for t, a in r.visits:
            by_target[t].append((r.sysid, r.group, a))
    for t, measurements in by_target.items():
        # exactly three times, by three distinct vehicles of one group, at
        # three distinct anchors
        assert len(measurements) == 3, t
        assert len({s for s, _, _ in measurements}) == 3
        assert len({g for _, g, _ in measurements}) == 1
        assert sorted(a for _, _, a in measurements) == [0, 1, 2]
    tours = {g.group: g.target_order for g in p.tours}
    assert len(tours) == p.params.n_groups
    assert sorted(i for order in tours.values() for i in order) == list(range(m))
    for r in p.routes:
        # a group's three vehicles follow the group's target sequence
        assert tuple(t for t, _ in r.visits) == tours[r.group]
        # waypoints are the visited anchors, at flight altitude
        for (t, a), wp in zip(r.visits, r.waypoints_enu, strict=True):
            assert np.allclose(wp[:2], p.anchors_enu[t, a, :2])
            assert wp[2] == p.params.altitude_m
        # energy, recomputed independently: closed tour from and to home
        pts = [
            (0.0, 0.0),
            *((float(w[0]), float(w[1])) for w in r.waypoints_enu),
            (0.0, 0.0),
        ]
        length = sum(
            ((x1 - x0) ** 2 + (y1 - y0) ** 2) ** 0.5
            for (x0, y0), (x1, y1) in itertools.pairwise(pts)
        )
        e = p.params.energy
        assert r.tour_length_m == pytest.approx(length, rel=1e-9, abs=1e-6)
        assert r.energy_j == pytest.approx(
            e.move_j_per_m * length + e.measure_j * len(r.visits), rel=1e-9, abs=1e-6
        )
    for b in p.lower_bounds:
        assert p.max_energy_j >= b.energy_j - 1e-6, b.name
