"""The paper-style generator writes scenarios `gcs plan` accepts."""

from __future__ import annotations

import numpy as np
import pytest

from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.localize import geometry_problem
from planner.scenario_gen import paper_scenario
from planner.solve import check_geometry
from planner.types import PlanParams


@pytest.mark.parametrize(("n_targets", "seed"), [(60, 0), (60, 4), (120, 4), (1000, 5)])
def test_every_generated_target_can_be_located(n_targets: int, seed: int) -> None:
    """These seeds drew a thin triangle (two positions 0.6 m apart at 60/0)."""
    scenario = paper_scenario(n_targets, seed=seed, locatable=True)
    check_geometry(scenario, PlanParams(n_uavs=12))  # raises on a bad triangle
    frame = LocalFrame(scenario.home)
    alt_m = PlanParams().altitude_m
    for t in scenario.targets:
        ll = np.array([[a.lat_deg, a.lon_deg, 0.0] for a in t.anchors])
        xy = frame.to_enu(ll)[:, :2]
        centre = frame.to_enu(
            np.array([[t.position.lat_deg, t.position.lon_deg, 0.0]])
        )[0, :2]
        receivers = np.column_stack([xy, np.full(3, alt_m)])
        assert geometry_problem(receivers, np.append(centre, 0.0)) is None, t.name


def test_the_benchmarks_draws_are_the_papers_as_they_come() -> None:
    """Without ``locatable`` nothing is redrawn (60 targets, seed 0, keeps its
    thin triangle), so the published benchmark numbers stay reproducible."""
    raw = paper_scenario(60, seed=0)
    fixed = paper_scenario(60, seed=0, locatable=True)
    moved = [t.name for t, u in zip(raw.targets, fixed.targets, strict=True) if t != u]
    assert moved == ["T47"]
    with pytest.raises(InvalidScenarioError, match="T47"):
        check_geometry(raw, PlanParams(n_uavs=12))


def test_a_redraw_leaves_the_other_targets_where_they_were(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Redraws come from the target's own stream: only that target moves."""
    import planner.scenario_gen as gen

    monkeypatch.setattr(gen, "_degenerate", lambda _a, _c: False)
    plain = gen.paper_scenario(12, seed=3, locatable=True)
    calls = iter(range(1000))
    # The 4th check is target 3's first: call it degenerate once.
    monkeypatch.setattr(gen, "_degenerate", lambda _a, _c: next(calls) == 3)
    redrawn = gen.paper_scenario(12, seed=3, locatable=True)
    moved = [
        t.name for t, u in zip(plain.targets, redrawn.targets, strict=True) if t != u
    ]
    assert moved == [plain.targets[3].name]
    assert redrawn.targets[3].position == plain.targets[3].position
