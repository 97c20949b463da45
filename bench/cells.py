"""One grid cell of a sweep: a paper-style scenario, a method, a seed -> one result row.

A cell is ``(n_targets, n_groups, seed, method)``; grids that share a point
(e.g. 60 targets, 4 groups in both paper sweeps) share its cells. The scenario is
:func:`planner.scenario_gen.paper_scenario` with that seed (5 km square, home
at the south-west corner, three anchors uniform in a 100 m disk around each
target: the paper's Table 2 setup), planned with the same seed, so every
method sees the same scenarios and anchors.

Methods are the planner's (:data:`planner.types.METHODS`, e.g. ``tdca``,
``tdca-rand``, ``aga``, ``aga-rand``, ``aco``, ``aco-rand``, ``fair`` once it
exists) plus the references ``ortools`` (:mod:`bench.ortools_ref`), ``pyvrp`` and
``pyvrp-triples`` (:mod:`bench.pyvrp_ref`: on the centroids, and on
``fair``'s own distances with ``fair``'s allocation). ``fair`` runs under its
wall-time limit (``fair_time_limit_s``), like ``gcs plan``.

The result row holds the energies (max, mean, min over all N vehicles), the
lower bounds, whether the battery e_eta is exceeded, and the wall time of the
method, measured in the worker (for ``fair`` the whole
:func:`planner.solve.plan` call, start and bounds included; its search
rounds and why the search stopped are in the row too), and the worker's peak
memory so far (``peak_rss_mib``). Everything except the ``time_s`` and
``peak_rss_mib`` columns (and the time-limited methods' results) is a pure
function of the cell.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from typing import Any

from planner.routing import split_method
from planner.scenario_gen import paper_scenario
from planner.solve import over_budget, plan, plan_from_tours
from planner.stop import time_limit_stop
from planner.types import METHODS, Plan, PlanParams

__all__ = [
    "NONDETERMINISTIC",
    "Cell",
    "CellOptions",
    "family",
    "known_methods",
    "run_cell",
    "run_family",
]

REFERENCE = "ortools"
PYVRP = "pyvrp"
PYVRP_TRIPLES = "pyvrp-triples"
PYVRPS = {PYVRP: "centroids", PYVRP_TRIPLES: "triples"}
"""The PyVRP references and what each routes on (:func:`bench.pyvrp_ref.pyvrp_plan`)."""
NONDETERMINISTIC = frozenset({"ortools", "fair", *PYVRPS})
"""Methods whose result depends on a wall-time limit."""

Row = dict[str, Any]


def known_methods() -> tuple[str, ...]:
    """The planner's methods plus the OR-Tools and PyVRP references."""
    return (*METHODS, REFERENCE, *PYVRPS)


@dataclass(frozen=True, slots=True, kw_only=True)
class CellOptions:
    """Settings shared by every cell of a sweep (part of each cell's key).

    ``ortools_time_limit_s`` is the OR-Tools search limit for a 60-target
    scenario; it scales linearly with the target count (at least 1 s), since
    guided local search needs more time on larger instances. With
    ``ortools_scaled=False`` it is the limit at every target count (the acceptance sweeps'
    "OR-Tools given 30 s").
    ``fair_time_limit_s`` is the ``fair`` method's wall-time limit; with
    ``fair_clock="cpu"`` it counts the worker process's CPU seconds instead
    (``time.process_time``): what the limit would buy on an unloaded machine,
    so a machine shared with other work still gives comparable curves.
    ``pyvrp_time_limit_s`` is the PyVRP references' wall seconds per plan, at
    every target count.
    """

    ortools_time_limit_s: float = 2.0
    fair_time_limit_s: float = 1.0
    ortools_scaled: bool = True
    fair_clock: str = "wall"
    pyvrp_time_limit_s: float = 2.0

    def __post_init__(self) -> None:
        limits = (self.ortools_time_limit_s, self.fair_time_limit_s)
        if not (min(limits) > 0 and self.pyvrp_time_limit_s > 0):
            raise ValueError(f"time limits must be > 0 s: {self}")
        if self.fair_clock not in ("wall", "cpu"):
            raise ValueError(f"fair_clock {self.fair_clock!r}: 'wall' or 'cpu'")

    def ortools_limit_for(self, n_targets: int) -> float:
        """OR-Tools' search seconds for a scenario of ``n_targets``."""
        if not self.ortools_scaled:
            return self.ortools_time_limit_s
        return max(1.0, self.ortools_time_limit_s * n_targets / 60.0)


@dataclass(frozen=True, slots=True, kw_only=True)
class Cell:
    """One ``(scenario, method, seed)`` point of a sweep grid."""

    n_targets: int
    n_groups: int
    seed: int
    method: str
    options: CellOptions = field(default_factory=CellOptions)

    def __post_init__(self) -> None:
        if self.method not in known_methods():
            raise ValueError(
                f"unknown method {self.method!r}; choose from {known_methods()}"
            )
        if self.n_targets < 1 or self.n_groups < 1 or self.seed < 0:
            raise ValueError(f"bad cell {self}")

    @property
    def key(self) -> str:
        """A stable identifier: the journal's resume key."""
        o = self.options
        # a fixed OR-Tools limit is marked; scaled keys stay as they always were
        fixed = "" if o.ortools_scaled else "|ort-fixed"
        fixed += "|cpu" if o.fair_clock == "cpu" else ""
        # only a PyVRP cell names its limit: the other methods' keys stay as they were
        fixed += f"|pyv={o.pyvrp_time_limit_s:g}" if self.method in PYVRPS else ""
        return (
            f"m={self.n_targets}|g={self.n_groups}|s={self.seed}|"
            f"{self.method}|ort={o.ortools_time_limit_s:g}|fair={o.fair_time_limit_s:g}"
            f"{fixed}"
        )


def _solve(cell: Cell) -> tuple[Plan, float]:
    scenario = paper_scenario(cell.n_targets, seed=cell.seed)
    n_uavs = 3 * cell.n_groups
    if cell.method == REFERENCE:
        from bench.ortools_ref import ortools_plan

        return ortools_plan(
            scenario,
            PlanParams(n_uavs=n_uavs, method="tdca"),
            seed=cell.seed,
            time_limit_s=cell.options.ortools_limit_for(cell.n_targets),
        )
    if cell.method in PYVRPS:
        from bench.pyvrp_ref import pyvrp_plan

        return pyvrp_plan(
            scenario,
            PlanParams(n_uavs=n_uavs),
            seed=cell.seed,
            time_limit_s=cell.options.pyvrp_time_limit_s,
            on=PYVRPS[cell.method],
        )
    params = PlanParams(n_uavs=n_uavs, method=cell.method)  # type: ignore[arg-type]
    started = time.perf_counter()
    if cell.method == "fair":
        limit = cell.options.fair_time_limit_s
        params = PlanParams(n_uavs=n_uavs, method="fair", time_limit_s=limit)
        clock = (
            time.process_time if cell.options.fair_clock == "cpu" else time.monotonic
        )
        p = plan(scenario, params, seed=cell.seed, stop=time_limit_stop(params, clock))
    else:
        p = plan(scenario, params, seed=cell.seed)
    return p, time.perf_counter() - started


def _peak_rss_mib() -> float | None:
    """The worker's peak resident memory so far (MiB): an upper bound of the cell's."""
    try:
        import resource
    except ImportError:  # not on every platform
        return None
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def _row(cell: Cell, p: Plan, elapsed: float) -> Row:
    bounds = {b.name: b.energy_j for b in p.lower_bounds}
    return {
        "key": cell.key,
        "n_targets": cell.n_targets,
        "n_groups": cell.n_groups,
        "seed": cell.seed,
        "method": cell.method,
        "max_energy_j": p.max_energy_j,
        "mean_energy_j": p.mean_energy_j,
        "min_energy_j": p.min_energy_j,
        "best_lower_bound_j": p.best_lower_bound.energy_j,
        "best_lower_bound": p.best_lower_bound.name,
        "lower_bounds_j": bounds,
        "vehicles_over_budget": len(over_budget(p)),
        "exceeds_battery": p.max_energy_j > p.params.energy.budget_j,
        "time_s": elapsed,
        "search_rounds": p.search.rounds if p.search is not None else None,
        "stopped_by": p.search.stopped_by if p.search is not None else None,
        "peak_rss_mib": _peak_rss_mib(),
        "options": asdict(cell.options),
    }


def run_cell(cell: Cell) -> Row:
    """Plan one cell and return its result row (a flat JSON-able dict)."""
    p, elapsed = _solve(cell)
    return _row(cell, p, elapsed)


def family(cell: Cell) -> tuple[Any, ...]:
    """Cells with equal families share their routes: ``<r>`` and ``<r>-rand``.

    ``fair`` and the references are families of their own.
    """
    if cell.method in NONDETERMINISTIC:
        return (cell.key,)
    routing, _ = split_method(cell.method)
    return (cell.n_targets, cell.n_groups, cell.seed, routing, cell.options)


def run_family(cells: Sequence[Cell]) -> list[Row]:
    """Rows of cells of one :func:`family`, routing once.

    The first -MinMax (or else the first) cell is planned with
    :func:`planner.solve.plan`; the others reuse its group tours through
    :func:`planner.solve.plan_from_tours`, which gives the very plan
    :func:`planner.solve.plan` would (same seed streams). A reusing cell's time
    is the routing cell's time plus its own allocation time: what it would take
    alone, up to that cell's allocation.
    """
    if len({family(c) for c in cells}) > 1:
        raise ValueError("run_family needs cells of one family")
    if len(cells) == 1 or cells[0].method in NONDETERMINISTIC:
        return [run_cell(c) for c in cells]
    first = next((c for c in cells if not split_method(c.method)[1]), cells[0])
    p0, t0 = _solve(first)
    rows: dict[str, Row] = {first.key: _row(first, p0, t0)}
    scenario = p0.scenario
    for c in cells:
        if c.key in rows:
            continue
        params = PlanParams(n_uavs=3 * c.n_groups, method=c.method)  # type: ignore[arg-type]
        started = time.perf_counter()
        p = plan_from_tours(scenario, params, p0.tours, seed=c.seed)
        rows[c.key] = _row(c, p, t0 + time.perf_counter() - started)
    return [rows[c.key] for c in cells]
