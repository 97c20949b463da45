"""The PyVRP reference: valid plans, a bisection that keeps its cap, reproducible runs."""

from __future__ import annotations

import json
import shlex
from pathlib import Path

import numpy as np
import pytest

from bench.acceptance import CHECKS
from bench.cells import Cell, CellOptions, run_cell
from bench.cli import _CHECKS, build_parser
from bench.report import load_paper_rows
from gcs.cli import main
from planner.energy import closed_tour_length_m, route_energy_j
from planner.scenario_gen import paper_scenario
from planner.types import EnergyModel, PlanParams

pytest.importorskip("pyvrp")

# after the skip: PyVRP is optional
from bench.pyvrp_ref import (
    SCALE,
    CapRound,
    CapSearch,
    cap_search,
    pyvrp_plan,
    pyvrp_search,
    triple_costs,
)
from planner.fair import route_objective
from planner.solve import fair_distances, plan_from_tours

ROOT = Path(__file__).resolve().parents[2]


def _cities(m: int, seed: int = 3) -> np.ndarray:
    return np.random.default_rng(seed).random((m, 2)) * 5000.0


def _tour_cost(order: tuple[int, ...], xy: np.ndarray, energy: EnergyModel) -> int:
    """A tour's integer cost as the reference rounds it, computed here anew."""
    path = np.vstack([np.zeros(2), xy[list(order)], np.zeros(2)])
    legs = np.linalg.norm(np.diff(path, axis=0), axis=1)
    visits = [energy.measure_j] * len(order) + [0.0]  # the leg home measures nothing
    return int(
        sum(
            round(SCALE * (energy.move_j_per_m * d + v))
            for d, v in zip(legs, visits, strict=True)
        )
    )


def _small_sweep(
    name: str, methods: str, tmp_path: Path, *, seeds: int, at: str = "8x2"
) -> int:
    """``gcs bench acceptance NAME`` on a small grid, serially, 0.2 s limits,
    into ``tmp_path / "docs"``."""
    m, g = at.split("x")
    return main(["bench", "acceptance", name, "--scheduler", "serial",
                 "--no-progress", "--targets", m, "--groups", g,
                 "--seeds", str(seeds), "--methods", methods,
                 "--pyvrp-time-limit", "0.2", "--ortools-time-limit", "0.2",
                 "--fair-time-limit", "0.2",
                 "--journal", str(tmp_path / f"{name}.jsonl"),
                 "--docs", str(tmp_path / "docs")])  # fmt: skip


def test_the_plan_visits_every_target_once_with_the_planners_energies() -> None:
    scenario = paper_scenario(12, seed=0)
    params = PlanParams(n_uavs=6)
    p, elapsed = pyvrp_plan(scenario, params, seed=0, iterations=150)
    assert elapsed > 0.0
    assert len(p.tours) == 2
    assert sorted(i for t in p.tours for i in t.target_order) == list(range(12))
    assert len(p.routes) == 6
    for r in p.routes:
        assert tuple(t for t, _ in r.visits) == p.tours[r.group].target_order
        # every anchor of a target is measured by exactly one UAV of its group
        length = closed_tour_length_m(r.waypoints_enu)
        assert r.tour_length_m == pytest.approx(length)
        energy = route_energy_j(
            length, len(r.visits), params.energy, altitude_m=params.altitude_m
        )
        assert r.energy_j == pytest.approx(energy)
    for g in range(2):
        slots = sorted(a for r in p.routes if r.group == g for _, a in r.visits)
        assert slots == sorted(list(range(3)) * len(p.tours[g].target_order))
    assert p.max_energy_j == pytest.approx(max(r.energy_j for r in p.routes))
    assert p.max_energy_j >= p.best_lower_bound.energy_j - 1e-6


def test_every_round_keeps_its_cap_and_the_best_round_is_returned() -> None:
    xy, energy = _cities(25), EnergyModel()
    found = pyvrp_search(xy, 3, energy, seed=1, iterations=150)
    assert found.rounds[0].cap is None  # the first round has no cap
    assert len(found.rounds) >= 3
    uncapped = found.rounds[0].worst
    assert uncapped is not None
    best_so_far = uncapped
    for r in found.rounds[1:]:
        assert r.cap is not None
        assert found.lower_bound <= r.cap < best_so_far  # bisected below the best
        if r.worst is not None:
            assert r.worst <= r.cap
            best_so_far = min(best_so_far, r.worst)
    assert found.worst == best_so_far
    assert found.lower_bound <= found.worst
    # the routes are the ones whose cost was reported, recomputed from scratch
    assert sorted(i for t in found.tours for i in t.target_order) == list(range(25))
    costs = [_tour_cost(t.target_order, xy, energy) for t in found.tours]
    assert max(costs) == found.worst
    # capping gained something over PyVRP's plain min-total routes
    assert found.worst < uncapped


def test_a_time_limited_search_keeps_the_cap_too() -> None:
    xy = _cities(15, seed=5)
    found = pyvrp_search(xy, 2, EnergyModel(), seed=0, time_limit_s=0.5)
    for r in found.rounds:
        if r.cap is not None and r.worst is not None:
            assert r.worst <= r.cap
    assert found.worst == min(r.worst for r in found.rounds if r.worst is not None)


def test_an_iteration_budget_is_reproducible_for_a_seed() -> None:
    xy = _cities(20, seed=7)
    a = pyvrp_search(xy, 3, EnergyModel(), seed=4, iterations=100)
    b = pyvrp_search(xy, 3, EnergyModel(), seed=4, iterations=100)
    assert a == b


def test_bad_budgets_and_records_are_refused() -> None:
    xy = _cities(4)
    with pytest.raises(ValueError, match="time_limit_s, iterations"):
        pyvrp_search(xy, 2, EnergyModel(), seed=0)
    with pytest.raises(ValueError, match="> 0"):
        pyvrp_search(xy, 2, EnergyModel(), seed=0, iterations=0)
    with pytest.raises(ValueError, match="exceeds its cap"):
        CapRound(cap=10, worst=11, iterations=1)
    with pytest.raises(ValueError, match="best feasible"):
        CapSearch(
            tours=(),
            worst=5,
            lower_bound=0,
            rounds=(CapRound(cap=None, worst=4, iterations=1),),
        )
    empty = pyvrp_search(np.zeros((0, 2)), 2, EnergyModel(), seed=0, iterations=1)
    assert [t.target_order for t in empty.tours] == [(), ()]


def test_a_pyvrp_cell_names_its_limit_and_the_other_keys_stay() -> None:
    options = CellOptions(pyvrp_time_limit_s=0.3)
    cell = Cell(n_targets=8, n_groups=2, seed=0, method="pyvrp", options=options)
    assert cell.key == "m=8|g=2|s=0|pyvrp|ort=2|fair=1|pyv=0.3"
    fair = Cell(n_targets=8, n_groups=2, seed=0, method="fair", options=options)
    assert fair.key == "m=8|g=2|s=0|fair|ort=2|fair=1"
    row = run_cell(cell)
    assert row["max_energy_j"] >= row["best_lower_bound_j"] - 1e-6
    with pytest.raises(ValueError, match="> 0"):
        CellOptions(pyvrp_time_limit_s=0.0)


def test_the_pyvrp30_preset_runs_and_renders(tmp_path: Path) -> None:
    grid = CHECKS["pyvrp30"]
    assert (grid.targets, grid.groups, grid.seeds) == ((60, 120), (4,), 10)
    assert grid.methods == ("pyvrp",)
    assert grid.options.pyvrp_time_limit_s == 30.0
    args = build_parser().parse_args(
        ["acceptance", "pyvrp30", *shlex.split(_CHECKS["pyvrp30"])]
    )
    assert args.pyvrp_time_limit == grid.options.pyvrp_time_limit_s
    assert "gcs bench acceptance pyvrp30 --fresh" in (ROOT / "Makefile").read_text(
        "utf-8"
    )

    docs = tmp_path / "docs"
    bad = [
        "bench",
        "acceptance",
        "pyvrp30",
        "--pyvrp-time-limit",
        "0",
        "--docs",
        str(docs),
    ]
    assert main(bad) == 2  # refused before anything runs
    assert not docs.exists()
    assert _small_sweep("pyvrp30", "fair,pyvrp", tmp_path, seeds=1) == 0
    rows = load_paper_rows(docs / "bench" / "pyvrp30.csv")
    assert [r["method"] for r in rows] == ["fair", "pyvrp"]
    meta = json.loads((docs / "bench" / "pyvrp30-meta.json").read_text("utf-8"))
    assert "--pyvrp-time-limit 0.2" in meta["command"]
    assert "--ortools-time-limit" not in meta["command"]
    md = (docs / "benchmarks.md").read_text(encoding="utf-8")
    assert "## The PyVRP reference" in md
    assert "PyVRP ref (0.2 s)" in md
    assert "### Sweep `pyvrp30`" in md
    # no ortools30 here: fair comes from this sweep, OR-Tools is left blank
    section = md.split("## The PyVRP reference", 1)[1]
    assert any(line.startswith("| 8 | 2 | 1 | ") for line in section.splitlines())


def test_on_fairs_distances_the_routes_cost_what_fair_scores() -> None:
    scenario, params = paper_scenario(20, seed=2), PlanParams(n_uavs=9)
    d = fair_distances(scenario, params, seed=2)
    assert isinstance(d, np.ndarray)
    cost = triple_costs(d, params.energy)
    assert cost.shape == (21, 21)
    assert cost[0, 0] == 0
    found = cap_search(cost, 3, seed=0, iterations=150)
    orders = [t.target_order for t in found.tours]
    assert sorted(i for o in orders for i in o) == list(range(20))
    # the integer max is fair's own (max, sum) objective, to the rounding
    worst, _ = route_objective(d, params.energy, orders)
    assert found.worst / SCALE == pytest.approx(worst, abs=0.5 * 22 / SCALE)
    with pytest.raises(ValueError, match="square"):
        cap_search(np.zeros((3, 4), dtype=np.int64), 2, seed=0, iterations=1)


def test_the_triples_plan_is_fairs_allocation_of_its_tours() -> None:
    scenario, params = paper_scenario(15, seed=1), PlanParams(n_uavs=6)
    p, elapsed = pyvrp_plan(scenario, params, seed=1, iterations=100, on="triples")
    assert elapsed > 0.0
    assert p.params.method == "fair"
    assert sorted(i for t in p.tours for i in t.target_order) == list(range(15))
    # the same tours through fair's exact allocation and finishing phase
    again = plan_from_tours(scenario, p.params, p.tours, seed=1)
    assert again.max_energy_j <= p.max_energy_j + 1e-6
    greedy, _ = pyvrp_plan(scenario, params, seed=1, iterations=100)
    assert greedy.params.method == "tdca"
    with pytest.raises(ValueError, match="on='grid'"):
        pyvrp_plan(scenario, params, seed=1, iterations=1, on="grid")


def test_a_triples_cell_names_its_limit_and_bestknown_renders(tmp_path: Path) -> None:
    options = CellOptions(pyvrp_time_limit_s=0.3)
    cell = Cell(
        n_targets=8, n_groups=2, seed=0, method="pyvrp-triples", options=options
    )
    assert cell.key == "m=8|g=2|s=0|pyvrp-triples|ort=2|fair=1|pyv=0.3"
    grid = CHECKS["bestknown"]
    assert (grid.targets, grid.groups, grid.seeds) == ((60, 120), (4,), 10)
    assert grid.methods == ("pyvrp-triples",)
    assert grid.options.pyvrp_time_limit_s == 120.0
    assert "gcs bench acceptance bestknown --fresh" in (ROOT / "Makefile").read_text(
        "utf-8"
    )
    docs = tmp_path / "docs"
    assert _small_sweep("bestknown", "fair,pyvrp-triples", tmp_path, seeds=2) == 0
    rows = load_paper_rows(docs / "bench" / "bestknown.csv")
    by = {(r["method"], int(r["seed"])): float(r["max_energy_j"]) for r in rows}
    meta = json.loads((docs / "bench" / "bestknown-meta.json").read_text("utf-8"))
    assert "--pyvrp-time-limit 0.2" in meta["command"]
    md = (docs / "benchmarks.md").read_text(encoding="utf-8")
    section = md.split("## How far from the best known plans", 1)[1]
    row = next(
        line for line in section.splitlines() if line.startswith("| 8 | 2 | 2 | ")
    )
    cells = [c.strip() for c in row.strip("|").split("|")]
    best = [min(by["fair", s], by["pyvrp-triples", s]) for s in (0, 1)]
    assert float(cells[5]) == pytest.approx(sum(best) / 2 / 1e3, abs=0.05)
    fair_best = sum(by["fair", s] <= best[s] for s in (0, 1))
    assert cells[8] == str(fair_best)


def test_the_60_target_criterion_names_the_best_known_plans(tmp_path: Path) -> None:
    from bench.report import scale_criteria

    assert _small_sweep("ortools30", "fair", tmp_path, seeds=1, at="60x4") == 0
    assert _small_sweep("bestknown", "pyvrp-triples", tmp_path, seeds=1, at="60x4") == 0
    bench = tmp_path / "docs" / "bench"
    fair = load_paper_rows(bench / "ortools30.csv")[0]["max_energy_j"]
    tri = load_paper_rows(bench / "bestknown.csv")[0]["max_energy_j"]
    best = min(float(fair), float(tri)) / 1e3
    (line,) = [
        c for c in scale_criteria(bench) if c.what.startswith("M=60, N'=4: fair below")
    ]
    assert f"best known plans {best:.1f} kJ" in line.detail
    above = 100.0 * (float(fair) / 1e3 / best - 1.0)
    assert f"fair {above:.1f} % above them" in line.detail
