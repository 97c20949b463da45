"""The one orchestrator: ``plan(scenario, params, seed=...) -> Plan``.

Flow: project to local ENU around home (:class:`planner.geo.LocalFrame`) ->
anchors (given, random, or a circle per target) -> centroids -> Subproblem 1
(:func:`planner.tdca.tdca`) -> per group, circle anchors oriented
(:func:`planner.anchors.best_orientation`) -> Subproblem 2 (two-step greedy,
or random for ``tdca-rand``) -> energies (eqs. 3-5) -> lower bounds.

Randomness comes from independent streams of ``seed`` (anchor placement,
allocation, routing), so every method sees the same anchors for a seed.
Methods are ``<routing>`` or ``<routing>-rand`` (:mod:`planner.routing`).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.allocate import (
    allocation_lengths_m,
    greedy,
    local_adjustment,
    random_allocation,
)
from planner.anchors import best_orientation, circle_anchors, random_anchors
from planner.bounds import FREE_BOUND_S, bound_costs_s, lower_bounds
from planner.energy import route_energy_j, sortie_j
from planner.errors import (
    InfeasiblePlanError,
    InvalidScenarioError,
    OverBudget,
    Unreachable,
)
from planner.exact_allocation import exact_allocation
from planner.fair import (
    GRANULAR_FROM,
    Distances,
    FairResult,
    fair_routes,
    route_objective,
    triple_matrix,
)
from planner.geo import LocalFrame
from planner.localize import geometry_problem
from planner.rebalance import rebalance
from planner.routing import ROUTING, split_method
from planner.stop import Deadline, StopCriterion, TimeLimit
from planner.tdca import tdca_within
from planner.types import (
    RADIO_RANGE_M,
    FloatArray,
    GroupTour,
    LowerBound,
    Plan,
    PlanParams,
    Scenario,
    SearchInfo,
    VehicleRoute,
)

__all__ = [
    "MAX_GROUPS",
    "GroupSearch",
    "check_geometry",
    "check_reachable",
    "fair_distances",
    "over_budget",
    "plan",
    "plan_from_tours",
    "search_feasible_groups",
    "smallest_feasible_groups",
]

IntArray = npt.NDArray[np.int64]

_ANCHOR_STREAM = 0
_ALLOCATION_STREAM = 1
_ROUTING_STREAM = 2
_SAME_POINT_M = 0.01
"""Two given anchors closer than this (1 cm) are named as one point."""
_CHRISTOFIDES_LIMIT = 40
"""``fair``'s start: subtrees up to this size get Alg. 2 (Christofides), so on
paper-sized scenarios the start is exactly TDCA-MinMax; larger ones get
:func:`planner.tours.quick_tour` (Christofides' matching is cubic: seconds at
a few hundred targets, while the quick tour is shorter on average)."""
_SWEEP_FROM = GRANULAR_FROM
"""From this many targets ``fair`` starts from the better of TDCA and the
sweep (:func:`_sweep_tours`) on the search's own objective (route costs on
the triple distances, (max, sum)); below it from TDCA, as the paper's
comparison asks. Measured with ``scripts/compare_starts.py`` (each start
forced, the whole plan given CPU seconds): 1 000 targets / 10 groups, 10 s,
seeds 0-4: 257.0 kJ from TDCA against 251.2 from the sweep (its start 25-43 %
lower; both run their 100 rounds, from the sweep in 5.5-7.2 s); 120 / 4,
1 s, seeds 0-9: 209.2 against 209.3 kJ. At 10 000 / 40 and / 85 (8 s, seed
0 of ``paper_scenario(10000, locatable=True)``, before the faster granular
search): 412.5 against 351.0 and 252.0 against 245.9 kJ."""
_TDCA_START_S_PER_TARGET = 5e-3
"""From :data:`_SWEEP_FROM` targets, TDCA is tried as a start only when the
time left covers this per target (5 s at 1 000 targets, 50 s at 10 000);
short of it the sweep starts alone, and the time TDCA's start would take
(a third to half a second at 1 000 targets) goes to the search's first
descent."""
_START_SHARE = 0.5
"""Under a :class:`planner.stop.TimeLimit`, ``fair``'s start may use this
share of the time left: Alg. 1 is cut (the sweep start, :func:`_sweep_tours`,
takes over) or its remaining subtrees get the numpy Christofides, and the
start's Alg. 4 is skipped for the groups it reaches after the share."""
_SEARCH_SETUP_S_PER_TARGET = 1.2e-4
"""The search starts only when the time left covers this per target: its
set-up before the first poll (neighbour lists, route-first split, the first
scores) took 0.5-0.6 s of CPU at 10 000 targets on the development machine,
twice that for load."""
_FINISH_S_PER_TARGET = 1.2e-4
"""What follows a search, estimated per target: Alg. 3 + 4 of every group
and the routes took about 1.2 s of CPU at 10 000 targets (``fair`` adds
:data:`_FINISHING_S_PER_TARGET`)."""
_FINISHING_S_PER_TARGET = 8e-4
"""``fair``'s exact allocation and finishing phase after its search, estimated
per target: 25 ms at 60 targets, 60-120 ms at 120, 0.65 s at 1 000 and 3.6 s
at 10 000 (seed 0) on the development machine; the search's rounds after
its first leave this much more of the limit (:func:`_reserve_s`,
:func:`_rounds_leave_finishing`)."""
_RESERVE_SHARE = 0.25
"""The search stops early by the estimated cost of what follows it (the
allocation, and with circle anchors the bounds, which need the chosen
orientations), at most this share of the limit (:func:`_reserve_s`)."""
_REBALANCE_EVALUATIONS = 200
"""``fair``'s finishing phase (:mod:`planner.rebalance`) scores at most this
many neighbourhoods, so it is reproducible without ``stop``; on paper-style
scenarios (60 and 120 targets, 4 groups) it reaches a local optimum within
40, in about 6 ms and 20 ms."""


def _project(
    scenario: Scenario,
) -> tuple[LocalFrame, FloatArray, list[FloatArray | None]]:
    frame = LocalFrame(scenario.home)
    h0 = scenario.home.alt_m
    targets = frame.to_enu(
        np.array(
            [
                [t.position.lat_deg, t.position.lon_deg, h0 + t.position.alt_m]
                for t in scenario.targets
            ],
            dtype=np.float64,
        ).reshape(-1, 3)
    )
    given: list[FloatArray | None] = []
    for t in scenario.targets:
        if t.anchors:
            pts = np.array([[a.lat_deg, a.lon_deg, h0 + a.alt_m] for a in t.anchors])
            given.append(frame.to_enu(pts)[:, :2])
        else:
            given.append(None)
    return frame, targets.reshape(-1, 3), given


def _unreachable(scenario: Scenario, params: PlanParams) -> tuple[Unreachable, ...]:
    """The targets whose nearest possible measurement position is out of reach."""
    _, targets, given = _project(scenario)
    e = params.energy
    spare_j = e.budget_j - e.measure_j - sortie_j(e, params.altitude_m)
    reach_m = max(spare_j / (2.0 * e.move_j_per_m), 0.0)
    out: list[Unreachable] = []
    for t, c, g in zip(scenario.targets, targets, given, strict=True):
        if g is None:
            d = max(float(np.linalg.norm(c[:2])) - params.anchor_radius_m, 0.0)
            line = t.line
        else:
            dists = np.linalg.norm(g, axis=1)
            far = int(np.argmax(dists))
            d = float(dists[far])
            line = t.anchor_lines[far] if t.anchor_lines else t.line
        need = route_energy_j(2.0 * d, 1, e, altitude_m=params.altitude_m)
        if need > e.budget_j:
            out.append(
                Unreachable(
                    target=t.name, line=line, distance_m=d, need_j=need, reach_m=reach_m
                )
            )
    return tuple(out)


def check_reachable(
    scenario: Scenario, params: PlanParams, *, source: str | None = None
) -> None:
    """Refuse targets no vehicle could ever reach and return from on one battery.

    A target with given anchors needs each anchor within reach
    (``2 e_mo |a| + e_p + sortie <= e_eta``, the sortie's climb and descent
    from :func:`planner.energy.sortie_j`); a target whose anchors the planner
    places needs its nearest possible anchor, ``|c| - r`` away, within reach.

    No group count can help such a target, so this is the infeasible case
    found before any plan is made: exit 1 in the CLI, like a plan over the
    battery, and ``--allow-infeasible`` plans anyway.

    Raises
    ------
    InfeasiblePlanError
        With ``unreachable`` (every such target, its distance and the
        battery's reach) and no ``over_budget``; the message starts with
        ``source:LINE:`` of the first one and says what would fit.
    """
    far = _unreachable(scenario, params)
    if not far:
        return
    e = params.energy
    vertical = sortie_j(e, params.altitude_m)
    reach_km = far[0].reach_m / 1000
    battery = f"the battery holds {e.budget_j / 1000:.1f} kJ"
    climb = (
        f" (climb and descent included: {vertical / 1000:.1f} kJ)" if vertical else ""
    )

    def where(u: Unreachable) -> str:
        return f"target {u.target} is {u.distance_m / 1000:.1f} km from home"

    worst = max(far, key=lambda u: u.need_j)
    within = len(scenario.targets) - len(far)
    if len(far) == 1:
        u = far[0]
        what = (
            f"{where(u)}: a round trip needs {u.need_j / 1000:.1f} kJ{climb} but "
            f"{battery}, enough for {reach_km:.1f} km"
        )
        remove = f"remove {u.target}"
    else:
        shown = ", ".join(
            where(u) + (f" (line {u.line})" if u.line is not None else "")
            for u in far[:4]
        ) + (f" and {len(far) - 4} more" if len(far) > 4 else "")
        what = (
            f"{len(far)} targets are beyond the battery's reach: {shown}; "
            f"{battery}, enough for {reach_km:.1f} km, and the farthest needs "
            f"{worst.need_j / 1000:.1f} kJ{climb}"
        )
        remove = "remove them"
    fits = (
        f"{within} of {len(scenario.targets)} targets "
        f"{'is' if within == 1 else 'are'} within reach"
    )
    prefix = ""
    if source is not None:
        prefix = (
            f"{source}:{far[0].line}: " if far[0].line is not None else f"{source}: "
        )
    raise InfeasiblePlanError(
        f"{prefix}{what}; {fits}: {remove}, pass --e-eta {math.ceil(worst.need_j)} "
        "(J) or more, or pass --allow-infeasible to plan anyway",
        over_budget=(),
        groups_that_fit=None,
        unreachable=far,
    )


def check_geometry(
    scenario: Scenario,
    params: PlanParams,
    *,
    source: str | None = None,
    max_range_m: float = RADIO_RANGE_M,
) -> None:
    """Refuse measurement positions that cannot locate their target.

    Checked before planning, on the positions the UAVs will hover at (the
    anchor's latitude and longitude at the flight altitude above home), with
    the tests ``gcs locate`` applies after the flight
    (:func:`planner.localize.geometry_problem`, the target's height known):

    - a target's three given anchors on one line, two or three of them at
      one point (all three on the target, for example), or a geometry that
      leaves a direction unresolved: trilateration cannot tell the target
      from its mirror image (``degenerate-geometry``);
    - a measurement position farther than ``max_range_m`` from its target
      (3-D, from the flight altitude; default the simulator's radio range,
      :data:`planner.types.RADIO_RANGE_M`): the beacon would not be heard.
      For targets whose anchors the planner places (``--anchor-radius``,
      ``--altitude``) this is checked on the farthest position it may choose.

    One anchor right above its target is fine (its range is the height).

    Raises
    ------
    InvalidScenarioError
        Naming ``source``, the line (the first anchor row for the triangle,
        the far anchor's row, or the target's row for placed anchors), the
        target and what to change.
    """
    if not math.isfinite(max_range_m) or max_range_m <= 0:
        raise InvalidScenarioError(
            f"--max-anchor-range must be a number > 0 m, got {max_range_m!r}"
        )
    _, targets, given = _project(scenario)
    alt = params.altitude_m
    limit = f"--max-anchor-range {max_range_m:g} m"
    for t, c, g in zip(scenario.targets, targets, given, strict=True):
        if g is None:
            d = math.hypot(params.anchor_radius_m, alt - float(c[2]))
            if d > max_range_m:
                raise InvalidScenarioError(
                    f"--anchor-radius {params.anchor_radius_m:g} m at --altitude "
                    f"{alt:g} m puts target {t.name}'s measurement positions up to "
                    f"{d:.0f} m from it, beyond {limit} (the beacon's radio "
                    "range); lower them, or raise --max-anchor-range if the "
                    "beacons carry that far",
                    source=source,
                    line=t.line,
                    col=1 if t.line is not None else None,
                )
            continue
        lines = t.anchor_lines or (t.line,) * 3
        receivers = np.column_stack([g, np.full(3, alt)])
        rows = [str(n) for n in lines if n is not None]
        shown = f" (lines {', '.join(rows)})" if rows else ""
        problem = geometry_problem(receivers, c, height_known=True)
        if problem is not None:
            pair = [
                (i, k)
                for i in range(3)
                for k in range(i + 1, 3)
                if np.linalg.norm(g[i] - g[k]) <= _SAME_POINT_M
            ]
            if len(pair) == 3:
                on = (
                    " on the target itself"
                    if np.linalg.norm(g[0] - c[:2]) <= _SAME_POINT_M
                    else ""
                )
                what = f"are all at one point{on}"
            elif pair:
                i, k = pair[0]
                what = f"include two at one point (lines {lines[i]} and {lines[k]})"
            elif problem.endswith("on a line"):
                what = "are on one line"
            else:
                what = "leave a direction unresolved (the target is far outside them)"
            raise InvalidScenarioError(
                f"the anchors of target {t.name}{shown} {what}: "
                "trilateration cannot locate it from there (gcs locate would say "
                "degenerate-geometry); spread the three around the target",
                source=source,
                line=lines[0],
                col=1 if lines[0] is not None else None,
            )
        dists = np.linalg.norm(receivers - c, axis=1)
        far = int(np.argmax(dists))
        if dists[far] > max_range_m:
            raise InvalidScenarioError(
                f"anchor of target {t.name} is {dists[far]:.0f} m from it (from "
                f"the flight altitude {alt:g} m), beyond {limit} (the beacon's "
                "radio range): no RSSI would be heard there; move it closer, or "
                "raise --max-anchor-range if the beacons carry that far",
                source=source,
                line=lines[far],
                col=1 if lines[far] is not None else None,
            )


def plan(
    scenario: Scenario,
    params: PlanParams,
    *,
    seed: int = 0,
    stop: StopCriterion | None = None,
) -> Plan:
    """Plan every vehicle's route (the paper's TDCA-MinMax or TDCA-Rand).

    Parameters
    ----------
    scenario
        Home and targets (WGS84).
    params
        Mission parameters; ``params.method`` picks the allocation.
    seed
        Seeds anchor placement (``--anchors random``), random allocation and
        the ``fair`` search.
    stop
        ``fair``: called between search steps with the rounds done;
        returning True ends the search (the CLI's ``--time-limit``), and it is
        polled again before each group's exact allocation and before each
        neighbourhood of the finishing phase (:mod:`planner.rebalance`).
        Without it the search runs ``params.round_budget`` rounds and the phase
        at most ``_REBALANCE_EVALUATIONS`` neighbourhoods, reproducibly.
        A :class:`planner.stop.TimeLimit` (the CLI's) also bounds what comes
        before and after the search, so a limit counted from before this call
        covers the whole plan: the start gets :data:`_START_SHARE` of it
        (polled in Alg. 1 and per subtree and group), the search is skipped
        when its set-up would not fit, Alg. 4 is skipped for groups reached
        after the limit itself, and the costlier lower bounds are computed
        only when their estimate fits (:func:`planner.bounds.lower_bounds`).
        ``aga`` and ``aco`` (and their ``-rand``) poll it between generations
        and iterations and end with their best solution so far, before the
        time the allocation and the bounds need; the paper's ``tdca`` and
        ``tdca-rand`` are never cut: the limit bounds only their lower bounds.
        Without a criterion every method runs its full budget, as in the
        paper's benchmarks.
    """
    if seed < 0:
        raise InvalidScenarioError(f"seed {seed} must be >= 0")
    ctx, targets_enu = _prepare(scenario, params, seed)
    centroids, anchors_xy, placed = ctx.centroids, ctx.anchors_xy, ctx.placed
    rng_alloc = np.random.default_rng([seed, _ALLOCATION_STREAM])
    routing, random_slots = split_method(params.method)
    rng_routing = np.random.default_rng([seed, _ROUTING_STREAM])
    search: SearchInfo | None = None
    bounds: tuple[LowerBound, ...] | None = None
    limit = stop if isinstance(stop, TimeLimit) else None
    if limit is not None:
        ctx = dataclasses.replace(ctx, limit=limit)
    if routing == "fair":
        # The caller's stop criterion runs from before this call, so the time
        # limit covers the whole plan: the start and the bounds come first
        # (within shares of a TimeLimit), the search polls `stop`, and so do
        # the exact allocation and the finishing phase after it
        # (planner.fair, planner.rebalance).
        start_stop = None if limit is None else limit.share(_START_SHARE)
        if (
            limit is not None
            and len(centroids) >= _SWEEP_FROM
            and limit.remaining_s() < _TDCA_START_S_PER_TARGET * len(centroids)
        ):  # short of time at scale: the sweep, which is usually better anyway
            start_kind, start_tours = "sweep", _sweep_tours(centroids, params.n_groups)
        else:
            start_kind, start_tours = _fair_start(centroids, params, start_stop)
        d: Distances | None = None
        if start_kind == "tdca" and len(centroids) >= _SWEEP_FROM:
            # from this size the sweep is often the better start (_SWEEP_FROM)
            d = ctx.distances()
            sweep = _sweep_tours(centroids, params.n_groups)
            if route_objective(d, params.energy, _orders(sweep)) < route_objective(
                d, params.energy, _orders(start_tours)
            ):
                start_kind, start_tours = "sweep", sweep
        start = ctx.build(  # = TDCA-MinMax when nothing was cut or swept
            start_tours, "greedy", rng_alloc, adjust_stop=start_stop
        )
        if placed.all():  # the bounds do not depend on the routes: do them now
            bounds = lower_bounds(
                anchors_xy,
                params.n_uavs,
                params.energy,
                altitude_m=params.altitude_m,
                time_left=None if limit is None else limit.remaining_s,
            )
        finish_stop: TimeLimit | None = None
        if limit is not None:  # keep time for what follows the search
            finish_stop = limit.minus(
                _reserve_s(len(centroids), params.time_limit_s, bounds is None)
            )
            stop = _rounds_leave_finishing(
                descent=finish_stop,
                rounds=limit.minus(
                    _reserve_s(
                        len(centroids),
                        params.time_limit_s,
                        bounds is None,
                        finishing=True,
                    )
                ),
            )
        search_fits = (
            limit is None
            or limit.remaining_s() >= _SEARCH_SETUP_S_PER_TARGET * len(centroids)
        )
        found = (
            fair_routes(
                ctx.distances() if d is None else d,
                params.energy,
                sorted(_orders(start_tours), key=lambda o: _bearing(centroids, o)),
                rng_routing,
                max_rounds=params.round_budget,
                stop=stop,
            )
            if search_fits
            else FairResult(  # no time for the search: the start, as it is
                routes=tuple(t.target_order for t in start_tours),
                rounds=0,
                stopped_by="stop",
            )
        )
        tours = tuple(
            GroupTour(group=g, target_order=t) for g, t in enumerate(found.routes)
        )

        def cut() -> bool:  # the finishing phase has the time the search left it
            if finish_stop is not None:
                return finish_stop(found.rounds)
            return stop is not None and stop(found.rounds)

        built = ctx.finish(tours, rng_alloc, stop=cut)
        tours = built.tours
        stopped_by = "stop" if built.cut else found.stopped_by
        if built.max_energy_j > start.max_energy_j:
            tours, built = start_tours, start  # never worse than the start
        search = SearchInfo(
            rounds=found.rounds,
            stopped_by=stopped_by,
            start_max_energy_j=start.max_energy_j,
            allocation_optimal=built.optimal,
            start=start_kind,
        )
    else:
        # AGA and ACO stop at the limit with their best so far, keeping time
        # for the allocation and the bounds; TDCA runs to its end.
        routing_stop = (
            None
            if limit is None
            else limit.minus(_reserve_s(len(centroids), params.time_limit_s, True))
        )
        tours = ROUTING[routing](
            centroids, params.n_groups, params.energy, rng_routing, stop=routing_stop
        )
        built = ctx.build(tours, "random" if random_slots else "greedy", rng_alloc)
    return _assemble(
        scenario,
        params,
        seed,
        targets_enu,
        tours,
        built,
        search,
        bounds,
        time_left=None if limit is None else limit.remaining_s,
    )


def _fair_start(
    centroids: FloatArray, params: PlanParams, stop: TimeLimit | None
) -> tuple[str, tuple[GroupTour, ...]]:
    """``fair``'s start and its kind (:data:`planner.types.SEARCH_STARTS`):
    TDCA (:data:`_CHRISTOFIDES_LIMIT`), cut by ``stop``
    (:func:`planner.tdca.tdca_within`), or the sweep when Alg. 1 was cut."""
    found = tdca_within(
        centroids,
        params.n_groups,
        params.energy,
        christofides_limit=_CHRISTOFIDES_LIMIT,
        stop=stop,
        time_left=None if stop is None else stop.remaining_s,
    )
    if found is None:
        return "sweep", _sweep_tours(centroids, params.n_groups)
    return "tdca", found[0]


def _sweep_tours(centroids: FloatArray, n_groups: int) -> tuple[GroupTour, ...]:
    """The start when TDCA does not fit the time, O(M log M): the targets by
    bearing from home, cut into ``n_groups`` runs of equal size; each run is
    flown out through its first half (by bearing) nearest first and back
    through the other half farthest first (a petal)."""
    bearing = np.arctan2(centroids[:, 1], centroids[:, 0])
    dist = np.linalg.norm(centroids, axis=1)
    order = np.lexsort((dist, bearing))
    tours: list[GroupTour] = []
    for run in np.array_split(order, n_groups):
        out, back = run[: len(run) // 2], run[len(run) // 2 :]
        petal = np.concatenate(
            [
                out[np.argsort(dist[out], kind="stable")],
                back[np.argsort(-dist[back], kind="stable")],
            ]
        )
        tours.append(GroupTour(group=len(tours), target_order=tuple(petal.tolist())))
    return tuple(tours)


def _rounds_leave_finishing(*, descent: TimeLimit, rounds: TimeLimit) -> StopCriterion:
    """``fair``'s stop: its first descent (and first round) may run to
    ``descent``; the later rounds stop at ``rounds``, which leaves the exact
    allocation and the finishing phase their time (:data:`_FINISHING_S_PER_TARGET`).
    A descent cut short is worth more than that phase: 1 000 targets / 10
    groups under 2 s of CPU gave 294.5 kJ with the descent cut for it, 260.4
    kJ with the descent given that time (``gcs bench anytime --clock cpu``,
    seeds 0-2)."""

    def stop(done: int) -> bool:
        return rounds(done) if done > 0 else descent(done)

    return stop


def _reserve_s(
    n_targets: int, limit_s: float, bounds_after: bool, *, finishing: bool = False
) -> float:
    """Seconds the search leaves for what follows it, at most
    :data:`_RESERVE_SHARE` of the limit: the allocation and routes
    (:data:`_FINISH_S_PER_TARGET`) and, when ``bounds_after``, the bounds
    (:func:`planner.bounds.bound_costs_s`); estimates below
    :data:`planner.bounds.FREE_BOUND_S` count as nothing (the margin holds
    them). With ``finishing``, also ``fair``'s exact allocation and
    finishing phase (:data:`_FINISHING_S_PER_TARGET`), which poll the limit
    less the reserve without it."""
    costs = [_FINISH_S_PER_TARGET * n_targets]
    if bounds_after:
        costs += bound_costs_s(n_targets).values()
    reserve = sum(c for c in costs if c >= FREE_BOUND_S)
    if finishing:
        reserve += _FINISHING_S_PER_TARGET * n_targets
    return min(reserve, _RESERVE_SHARE * limit_s)


def plan_from_tours(
    scenario: Scenario,
    params: PlanParams,
    tours: tuple[GroupTour, ...],
    *,
    seed: int = 0,
) -> Plan:
    """A complete plan for group tours found elsewhere (baselines, references).

    The anchors come from ``seed`` exactly as in :func:`plan`; slots are
    allocated by Alg. 3 + 4, or at random for a ``-rand`` method; for
    ``fair`` as after its search (the exact allocation and the finishing
    phase, :meth:`_Context.finish`), so the plan's tours may differ from
    ``tours`` by the targets that phase moved.
    """
    if seed < 0:
        raise InvalidScenarioError(f"seed {seed} must be >= 0")
    ctx, targets_enu = _prepare(scenario, params, seed)
    routing, random_slots = split_method(params.method)
    rng_alloc = np.random.default_rng([seed, _ALLOCATION_STREAM])
    if routing == "fair":
        built = ctx.finish(tours, rng_alloc)
    else:
        built = ctx.build(tours, "random" if random_slots else "greedy", rng_alloc)
    return _assemble(scenario, params, seed, targets_enu, built.tours, built, None)


def fair_distances(
    scenario: Scenario, params: PlanParams, *, seed: int = 0
) -> Distances:
    """The distances ``fair`` routes on for this scenario and seed.

    :func:`planner.fair.triple_matrix` of the anchor triples :func:`plan`
    places (home last; dense up to :data:`planner.fair.DENSE_LIMIT` targets,
    computed on demand above): a yardstick that routes on them solves
    ``fair``'s own routing problem.
    """
    if seed < 0:
        raise InvalidScenarioError(f"seed {seed} must be >= 0")
    return _prepare(scenario, params, seed)[0].distances()


def _prepare(
    scenario: Scenario, params: PlanParams, seed: int
) -> tuple[_Context, FloatArray]:
    """ENU projection and the anchors that do not depend on the routes."""
    _, targets_enu, given = _project(scenario)
    m = len(scenario.targets)
    rng_anchor = np.random.default_rng([seed, _ANCHOR_STREAM])
    anchors_xy = np.zeros((m, 3, 2))
    placed = np.zeros(m, dtype=bool)  # True once a target's anchors are fixed
    centers = targets_enu[:, :2]
    for i, g in enumerate(given):
        if g is not None:
            anchors_xy[i], placed[i] = g, True
    if params.anchor_mode == "random":
        free = ~placed
        anchors_xy[free] = random_anchors(
            centers[free], params.anchor_radius_m, rng_anchor
        )
        placed[:] = True
    centroids = np.where(placed[:, None], anchors_xy.mean(axis=1), centers)
    return _Context(params, anchors_xy, placed, centers, centroids), targets_enu


def _assemble(
    scenario: Scenario,
    params: PlanParams,
    seed: int,
    targets_enu: FloatArray,
    tours: tuple[GroupTour, ...],
    built: _Built,
    search: SearchInfo | None,
    bounds: tuple[LowerBound, ...] | None = None,
    *,
    time_left: Callable[[], float] | None = None,
) -> Plan:
    m = len(scenario.targets)
    if bounds is None:
        bounds = lower_bounds(
            built.anchors_xy,
            params.n_uavs,
            params.energy,
            altitude_m=params.altitude_m,
            time_left=time_left,
        )
    anchors_enu = np.concatenate(
        [built.anchors_xy, np.full((m, 3, 1), params.altitude_m)], axis=2
    )
    return Plan(
        scenario=scenario,
        params=params,
        seed=seed,
        targets_enu=targets_enu,
        anchors_enu=anchors_enu,
        tours=tours,
        routes=built.routes,
        lower_bounds=bounds,
        search=search,
    )


def _orders(tours: Sequence[GroupTour]) -> list[tuple[int, ...]]:
    return [t.target_order for t in tours]


def _bearing(centroids: FloatArray, order: Sequence[int]) -> float:
    """Bearing (rad) of a tour's mean target from home; empty tours last."""
    if not order:
        return float("inf")
    c = centroids[list(order)].mean(axis=0)
    return float(np.arctan2(c[1], c[0]))


@dataclass(frozen=True, slots=True)
class _Built:
    tours: tuple[GroupTour, ...]
    routes: tuple[VehicleRoute, ...]
    anchors_xy: FloatArray
    allocs: tuple[IntArray, ...]  # per group (n, 3): slot k measures at alloc[i, k]
    thetas: tuple[float, ...]  # per group: circle anchors' orientation (rad)
    optimal: bool
    cut: bool = False  # the stop criterion cut the allocation or the phase short

    @property
    def max_energy_j(self) -> float:
        return max(r.energy_j for r in self.routes)


@dataclass(frozen=True, slots=True)
class _Context:
    """What turns group tours into vehicle routes (anchors, allocation, energy)."""

    params: PlanParams
    anchors_xy: FloatArray  # (M, 3, 2); rows of circle targets are filled per tour
    placed: npt.NDArray[np.bool_]
    centers: FloatArray
    centroids: FloatArray
    limit: TimeLimit | None = None  # the plan's, when it has one
    # the last greedy build, by its tours: an exact build of the same tours
    # with no time left is that build (the search was skipped)
    memo: dict[tuple[GroupTour, ...], _Built] = dataclasses.field(default_factory=dict)

    def build(
        self,
        tours: tuple[GroupTour, ...],
        allocation: str,
        rng: np.random.Generator,
        *,
        stop: Callable[[], bool] | None = None,
        adjust_stop: Callable[[], bool] | None = None,
    ) -> _Built:
        """Routes for ``tours`` with ``allocation`` greedy (Alg. 3 + 4), exact or random.

        ``exact`` starts from Alg. 3 + 4 and runs the dynamic programme group
        by group, costliest first, while ``stop`` (polled before each group)
        stays False; a group it cuts keeps its Alg. 3 + 4 slots (valid, not
        proven optimal) and ``cut`` says so. Alg. 4 (one Python step per
        target: 0.9 s at 10 000) is skipped, from the group where it first
        says so, once ``adjust_stop`` (default: the plan's limit itself,
        :meth:`planner.stop.TimeLimit.overdue`) is true; ``cut`` says so too.
        """
        if adjust_stop is None and self.limit is not None:
            adjust_stop = self.limit.overdue
        if allocation == "exact" and stop is not None and tours in self.memo and stop():
            return dataclasses.replace(self.memo[tours], optimal=False, cut=True)
        r = self.params.anchor_radius_m
        anchors_xy = self.anchors_xy.copy()
        optimal, cut = True, False
        orders: list[list[int]] = []
        allocs: list[IntArray] = []
        thetas: list[float] = []
        for tour in tours:
            order = list(tour.target_order)
            circle = [i for i in order if not self.placed[i]]
            theta = 0.0
            if circle:
                theta = best_orientation(
                    self.centroids[order[0]], self.centroids[order[-1]], r
                )
                anchors_xy[circle] = circle_anchors(self.centers[circle], r, theta)
            if allocation == "random":
                alloc = random_allocation(len(order), rng)
            elif cut or (adjust_stop is not None and adjust_stop()):
                alloc, cut = greedy(anchors_xy[order]), True  # no time for Alg. 4
            else:
                alloc = local_adjustment(anchors_xy[order], greedy(anchors_xy[order]))
            orders.append(order)
            allocs.append(alloc)
            thetas.append(theta)
        lengths = [
            allocation_lengths_m(anchors_xy[o], a)
            for o, a in zip(orders, allocs, strict=True)
        ]
        if allocation == "exact":
            # Only the costliest groups can set the maximum: they go first.
            for g in sorted(
                range(len(tours)), key=lambda g: -float(lengths[g].max(initial=0.0))
            ):
                if stop is not None and stop():
                    optimal, cut = False, True
                    break
                group_anchors = anchors_xy[orders[g]]
                exact = exact_allocation(
                    group_anchors,
                    allocs[g],
                    max_front=12 if len(orders[g]) <= 40 else 6,
                )
                allocs[g], optimal = exact.alloc, optimal and exact.optimal
                lengths[g] = allocation_lengths_m(group_anchors, allocs[g])
        built = self._built(tours, anchors_xy, allocs, thetas, optimal, cut)
        if allocation == "greedy" and self.limit is not None:
            self.memo.clear()
            self.memo[tours] = built
        return built

    def distances(self) -> Distances:
        """The triple distances ``fair`` routes on (:func:`fair_distances`).

        Circle targets count as their centre (their group shares one
        orientation, so inner legs equal the centre distance) plus half the
        radius on the home legs (:mod:`planner.fair`).
        """
        triples = np.where(
            self.placed[:, None, None], self.anchors_xy, self.centers[:, None, :]
        )
        extra = np.where(self.placed, 0.0, self.params.anchor_radius_m / 2.0)
        return triple_matrix(triples, extra)

    def finish(
        self,
        tours: tuple[GroupTour, ...],
        rng: np.random.Generator,
        *,
        stop: Callable[[], bool] | None = None,
    ) -> _Built:
        """``fair``'s routes for searched tours: the exact allocation, then the
        finishing phase on the allocated energies when it is lower (never
        higher); ``cut`` when ``stop`` cut either."""
        built = self.build(tours, "exact", rng, stop=stop)
        if built.cut:
            return built
        finished = self.rebalance(built, stop=stop)
        if finished.max_energy_j <= built.max_energy_j:
            return finished
        return dataclasses.replace(built, cut=finished.cut)

    def rebalance(
        self, built: _Built, *, stop: Callable[[], bool] | None = None
    ) -> _Built:
        """``built`` after :func:`planner.rebalance.rebalance` (never worse).

        Circle targets keep their group's orientation, and one moved into
        another group takes that group's; groups that lost or gained a
        target are no longer proven optimal.
        """
        if stop is not None and stop():  # before the set-up: nothing to do
            return dataclasses.replace(built, cut=True)
        m = len(self.placed)
        by_group: FloatArray
        if self.placed.all():
            by_group = np.broadcast_to(built.anchors_xy, (len(built.tours), m, 3, 2))
        else:
            r = self.params.anchor_radius_m
            by_group = np.repeat(built.anchors_xy[None], len(built.tours), axis=0)
            circle = ~self.placed
            for g, theta in enumerate(built.thetas):
                by_group[g, circle] = circle_anchors(self.centers[circle], r, theta)
        found = rebalance(
            by_group,
            [t.target_order for t in built.tours],
            built.allocs,
            self.params.energy,
            max_evaluations=_REBALANCE_EVALUATIONS,
            stop=stop,
        )
        if found.moves == 0:
            return dataclasses.replace(built, cut=found.stopped)
        tours = tuple(
            GroupTour(group=t.group, target_order=o)
            for t, o in zip(built.tours, found.orders, strict=True)
        )
        anchors_xy = built.anchors_xy.copy()
        for g, order in enumerate(found.orders):
            anchors_xy[list(order)] = by_group[g, list(order)]
        moved = any(
            t.target_order != o.target_order
            for t, o in zip(tours, built.tours, strict=True)
        )
        return self._built(
            tours,
            anchors_xy,
            list(found.allocs),
            list(built.thetas),
            built.optimal and not moved,
            found.stopped,
        )

    def _built(
        self,
        tours: tuple[GroupTour, ...],
        anchors_xy: FloatArray,
        allocs: list[IntArray],
        thetas: list[float],
        optimal: bool,
        cut: bool,
    ) -> _Built:
        """Vehicle routes (waypoints, lengths, energies) for allocated tours."""
        params = self.params
        routes: list[VehicleRoute] = []
        for tour, alloc in zip(tours, allocs, strict=True):
            order = list(tour.target_order)
            group_lengths = allocation_lengths_m(anchors_xy[order], alloc)
            for slot in range(3):
                visits = tuple(
                    (order[i], int(alloc[i, slot])) for i in range(len(order))
                )
                wp = np.array(
                    [[*anchors_xy[t, a], params.altitude_m] for t, a in visits]
                ).reshape(-1, 3)
                length = float(group_lengths[slot])
                routes.append(
                    VehicleRoute(
                        sysid=3 * tour.group + slot + 1,
                        group=tour.group,
                        slot=slot,
                        visits=visits,
                        waypoints_enu=wp,
                        tour_length_m=length,
                        energy_j=route_energy_j(
                            length,
                            len(visits),
                            params.energy,
                            altitude_m=params.altitude_m,
                        ),
                    )
                )
        return _Built(
            tours=tours,
            routes=tuple(routes),
            anchors_xy=anchors_xy,
            allocs=tuple(allocs),
            thetas=tuple(thetas),
            optimal=optimal,
            cut=cut,
        )


def over_budget(p: Plan) -> tuple[OverBudget, ...]:
    """The vehicles whose planned energy exceeds the battery e_eta (C6-4)."""
    budget = p.params.energy.budget_j
    return tuple(
        OverBudget(sysid=r.sysid, energy_j=r.energy_j, budget_j=budget)
        for r in p.routes
        if r.energy_j > budget
    )


MAX_GROUPS = 85
"""The most groups a plan can have: three MAVLink system ids (1..255) each."""
_SEARCH_SHARE = 8.0
"""A plan of the group-count search may use 1/8 of the time left (``fair``:
whether a count fits is settled by its start and early search)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class GroupSearch:
    """What :func:`search_feasible_groups` found.

    ``groups`` is the smallest count found whose plan fits the battery (None:
    none found); ``proven`` says the count below it was planned too and does
    not fit (or is the given count), so no smaller count fits by the search's
    reasoning (plans with more groups fit at least as often). ``no_count_fits``:
    the farthest-anchor bound, which no group count lowers, exceeds the
    battery. ``stopped``: the deadline ended the search before that.
    ``tried`` lists ``(groups, fits)`` in the order planned; ``given_groups``
    is the count it started above and ``limit`` the largest it could try.
    """

    given_groups: int
    groups: int | None
    proven: bool
    no_count_fits: bool
    stopped: bool
    limit: int
    tried: tuple[tuple[int, bool], ...]

    def __post_init__(self) -> None:
        if self.proven and self.groups is None:
            raise ValueError("a search can only prove a count it found")


def search_feasible_groups(
    scenario: Scenario,
    params: PlanParams,
    *,
    seed: int = 0,
    max_groups: int | None = None,
    deadline: Deadline | None = None,
    make_stop: Callable[[], StopCriterion] | None = None,
    expected_plan_s: float = 0.0,
) -> GroupSearch:
    """The smallest group count above ``params.n_groups`` whose plan fits.

    ``params.n_groups`` is taken not to fit (the caller's plan). Counts are
    planned with the same method, galloping (``n+1, n+2, n+4, ...``) up to
    the first that fits, then bisecting between it and the largest that did
    not: O(log) plans instead of one per count. Up to one group per target
    (more only add idle ones), ``max_groups`` and :data:`MAX_GROUPS`.

    With a ``deadline`` (the CLI's ``--time-limit``, on the caller's clock),
    no plan starts once it is past, nor when the longest plan so far would
    not end before it; each plan gets ``make_stop()`` as its stop criterion,
    or else an eighth of the time left (:data:`_SEARCH_SHARE`,
    :meth:`planner.stop.Deadline.share`: the shares shrink geometrically, so
    the plans of a whole search, about ``2 log2`` of the counts, fit). The search can overrun the deadline by one
    plan's time only where that plan took longer than every earlier one (the
    first plan, when nothing is known: ``expected_plan_s``, for example the
    caller's own plan's seconds, stands in for the earlier plans). The result
    then holds the best count found so far (``stopped``, not ``proven``), or
    None.
    """
    limit = min(
        max_groups if max_groups is not None else max(len(scenario.targets), 1),
        MAX_GROUPS,
    )
    lo, hi = params.n_groups, None  # lo: largest count known not to fit
    tried: list[tuple[int, bool]] = []
    longest_s = max(expected_plan_s, 0.0)

    def result(*, stopped: bool, no_count_fits: bool = False) -> GroupSearch:
        return GroupSearch(
            given_groups=params.n_groups,
            groups=hi,
            proven=hi is not None and hi - lo == 1 and not no_count_fits,
            no_count_fits=no_count_fits,
            stopped=stopped,
            limit=limit,
            tried=tuple(tried),
        )

    def out_of_time() -> bool:
        return deadline is not None and (
            deadline.expired() or deadline.remaining_s() < longest_s
        )

    def fits(groups: int) -> bool | None:
        """Plan ``groups``; None if the farthest anchor is out of reach."""
        nonlocal longest_s
        if make_stop is not None:
            stop: StopCriterion | None = make_stop()
        elif deadline is not None:
            stop = deadline.share(deadline.remaining_s() / _SEARCH_SHARE)
        else:
            stop = None
        started = deadline.clock() if deadline is not None else 0.0
        candidate = plan(
            scenario,
            dataclasses.replace(params, n_uavs=3 * groups),
            seed=seed,
            stop=stop,
        )
        if deadline is not None:
            longest_s = max(longest_s, deadline.clock() - started)
        far = next(b for b in candidate.lower_bounds if b.name == "farthest-anchor")
        if far.energy_j > params.energy.budget_j:
            return None
        ok = not over_budget(candidate)
        tried.append((groups, ok))
        return ok

    step = 1
    while hi is None and lo < limit:  # gallop up to the first count that fits
        if out_of_time():
            return result(stopped=True)
        groups = min(params.n_groups + step, limit)
        ok = fits(groups)
        if ok is None:
            return result(stopped=False, no_count_fits=True)
        if ok:
            hi = groups
        else:
            lo = groups
        step *= 2
    while hi is not None and hi - lo > 1:  # bisect: lo does not fit, hi does
        if out_of_time():
            return result(stopped=True)
        mid = (lo + hi) // 2
        ok = fits(mid)
        if ok is None:
            return result(stopped=False, no_count_fits=True)
        if ok:
            hi = mid
        else:
            lo = mid
    return result(stopped=False)


def smallest_feasible_groups(
    scenario: Scenario,
    params: PlanParams,
    *,
    seed: int = 0,
    max_groups: int | None = None,
    deadline: Deadline | None = None,
    make_stop: Callable[[], StopCriterion] | None = None,
) -> int | None:
    """The smallest group count above ``params.n_groups`` whose plan fits, or None.

    :func:`search_feasible_groups`' count: None when no count up to the
    limit fits, when the farthest-anchor bound (which more groups cannot
    lower) exceeds the battery, or when the ``deadline`` came first.
    """
    return search_feasible_groups(
        scenario,
        params,
        seed=seed,
        max_groups=max_groups,
        deadline=deadline,
        make_stop=make_stop,
    ).groups
