"""Plan a fleet from a targets file: read, check the anchors' geometry and
the battery's reach, plan, refuse an infeasible plan with the facts, render
every output in memory, write them into OUT and remove what an earlier plan
left there (an earlier flight's data only when asked).

The library behind ``gcs plan`` and ``gcs run``; typed arguments, no argparse.
The planner itself is :func:`planner.solve.plan` (TDCA, the two-step greedy,
the fair-energy search); its import waits until a plan is asked for, because
it loads networkx, which ``--help`` should not wait for.
"""

from __future__ import annotations

import re
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import TYPE_CHECKING

from gcs.errors import UsageError
from gcs.export import approach_text, render_record, write_outputs
from gcs.inputs import read_input_bytes
from gcs.params import time_limit_stop
from planner.errors import InfeasiblePlanError
from planner.io import read_scenario
from planner.planfile import PlanRecord, dump_record
from planner.types import RADIO_RANGE_M, TIME_LIMITED_METHODS

if TYPE_CHECKING:
    from planner.crlb import Crlb
    from planner.separation import SafetyParams
    from planner.solve import GroupSearch
    from planner.timing import Timing
    from planner.types import Firmware, GeoPoint, Plan, PlanParams, Scenario

__all__ = [
    "check_feasible",
    "check_safe_energy",
    "plan_outputs",
    "plan_scenario",
    "read_targets",
    "refuse_flight_data",
    "safe_record",
    "safety_summary",
    "write_plan_outputs",
]

_SCIPY_FROM_POINTS = 1000
"""From this many points the planner's MSTs (of the targets, or of home and
all anchors for the bounds) use scipy (:data:`planner.tdca._DENSE_MST_LIMIT`)."""
STAGGER_MIN_S = 60.0
"""The takeoff-stagger search (:func:`planner.separation.deconflict`) gets
``--time-limit`` of its own, in CPU seconds of this process, but never less
than this: 240 UAVs (10 000 targets, 80 groups) took 11-14 s of CPU (30-80 s
wall at load 8-10) on the 2-core development machine. CPU time, because the
fallback past it (the vehicles left take off one after another's landing:
safe, but hours longer; a warning says so) must not depend on how loaded
the machine is."""

# What an earlier plan, and the flight and localization of it, left in OUT
# besides the files every plan writes again; a new plan removes those it does
# not write. The vehicle files are matched by our own naming only.
_VEHICLE_FILE = re.compile(r"vehicle-[0-9]+\.(plan|waypoints)")
_PLAN_EXTRAS = ("routes.geojson", "map.png", "report.md", "world.json")
# A flight's data (gcs.fleet_flight's JOURNAL and TLOG): removed only when asked.
_FLIGHT_DATA = ("measurements.jsonl", "flight.tlog")
# ... and the earlier flights' that gcs fly kept (measurements.1.jsonl, ...).
_KEPT_FLIGHT_DATA = re.compile(r"measurements\.[0-9]+\.jsonl|flight\.[0-9]+\.tlog")
# Derived from the flight (gcs locate, gcs calibrate, the simulator's log).
_FLIGHT_EXTRAS = ("fixes.csv", "fixes.geojson", "fixes.png", "calibration.md",
                  "sitl.log")  # fmt: skip


def read_targets(path: Path, *, home: GeoPoint | None = None) -> Scenario:
    """The targets CSV at ``path`` (``home`` replaces its home row when given).

    Raises
    ------
    UsageError
        The file is missing or unreadable.
    InvalidScenarioError
        A bad row or value, naming the file, line and column.
    """
    return read_scenario(read_input_bytes(path), source=str(path), home=home)


def plan_scenario(
    scenario: Scenario,
    params: PlanParams,
    *,
    seed: int,
    source: str,
    max_anchor_range_m: float = RADIO_RANGE_M,
    allow_infeasible: bool = False,
    warn: Callable[[str], None] = lambda _text: None,
) -> Plan:
    """Check the geometry and that every target is reachable, plan within
    ``params.time_limit_s`` on the wall clock (:func:`gcs.params.time_limit_stop`),
    then check the plan against the battery (:func:`check_feasible`), before
    any separation work: an infeasible plan fails fast.

    The modules a large plan needs (scipy's Delaunay and sparse graphs, about
    0.5 s to import) are imported before the limit's clock starts: the limit
    is the planner's, not the interpreter's start-up.

    Raises
    ------
    InvalidScenarioError
        Anchors that cannot locate their target, or farther from it than
        ``max_anchor_range_m`` (:func:`planner.solve.check_geometry`): exit 2.
    InfeasiblePlanError
        A target beyond the battery's reach (:func:`planner.solve.check_reachable`):
        exit 1; with ``allow_infeasible`` each such target is named through
        ``warn`` instead, and the plan is made. A plan some UAV cannot fly on
        its battery (:func:`check_feasible`, after the search for a group
        count that fits), unless ``allow_infeasible``.
    """
    import time

    from planner.solve import check_geometry, check_reachable, plan

    check_geometry(scenario, params, source=source, max_range_m=max_anchor_range_m)
    try:
        check_reachable(scenario, params, source=source)
    except InfeasiblePlanError as err:
        if not allow_infeasible:
            raise
        for u in err.unreachable:
            at = f"{source}:{u.line}" if u.line is not None else source
            warn(
                f"{at}: target {u.target} is {u.distance_m / 1000:.1f} km from "
                f"home, beyond the battery's reach ({u.reach_m / 1000:.1f} km); "
                "planned anyway (--allow-infeasible)"
            )
    if 3 * len(scenario.targets) + 1 > _SCIPY_FROM_POINTS:
        import scipy.sparse.csgraph
        import scipy.spatial  # noqa: F401

    started = time.monotonic()
    result = plan(scenario, params, seed=seed, stop=time_limit_stop(params))
    # fair, AGA and ACO may use their whole limit, and the search's plans are
    # cut to their shares; TDCA's are not cut, so its time predicts theirs.
    plan_s = (
        0.0 if params.method in TIME_LIMITED_METHODS else time.monotonic() - started
    )
    check_feasible(result, allow=allow_infeasible, plan_s=plan_s)
    return result


def check_feasible(
    result: Plan,
    *,
    allow: bool = False,
    clock: Callable[[], float] | None = None,
    plan_s: float = 0.0,
) -> None:
    """Refuse a plan some UAV cannot fly on its battery, unless ``allow``.

    The search for a group count that fits (:func:`planner.solve.search_feasible_groups`:
    galloping, then bisection) gets ``--time-limit`` again, on ``clock``
    (default ``time.monotonic``), and the refusal says what it found by then.
    ``plan_s``, the seconds ``result`` took, lets it skip a first plan that
    could not end in time (a plan it starts cannot be cut short).

    Raises
    ------
    InfeasiblePlanError
        Naming the worst vehicles, what they need, and the smallest group count
        found to fit (or that none was found, and why).
    """
    from planner.solve import over_budget, search_feasible_groups
    from planner.stop import Deadline

    over = over_budget(result)
    if not over or allow:
        return
    budget = result.params.energy.budget_j
    worst = sorted(over, key=lambda o: -o.energy_j)
    shown = ", ".join(
        f"sysid {o.sysid} needs {o.energy_j / 1000:.1f} kJ (+{o.excess_j / 1000:.1f} kJ)"
        for o in worst[:4]
    ) + (f" and {len(worst) - 4} more" if len(worst) > 4 else "")
    if clock is None:
        import time

        clock = time.monotonic
    limit_s = result.params.time_limit_s
    found = search_feasible_groups(
        result.scenario,
        result.params,
        seed=result.seed,
        deadline=Deadline.after(limit_s, clock),
        expected_plan_s=plan_s,
    )
    raise InfeasiblePlanError(
        f"{len(over)} of {len(result.routes)} UAVs exceed the battery "
        f"({budget / 1000:.1f} kJ); the best plan needs "
        f"{result.max_energy_j / 1000:.1f} kJ ({100 * result.max_energy_j / budget:.0f} % "
        f"of the battery): {shown}; {_fits_hint(found, limit_s)}, or pass "
        "--allow-infeasible",
        over_budget=over,
        groups_that_fit=found.groups,
    )


def _fits_hint(found: GroupSearch, limit_s: float) -> str:
    """What the search for a group count that fits found, in a sentence."""
    if found.no_count_fits:
        return "no group count fits: the farthest targets are out of reach"
    g = found.groups
    if g is not None and found.proven:
        return f"--uavs {3 * g} ({g} groups) fits"
    below = max(
        [found.given_groups, *(n for n, ok in found.tried if not ok)]
    )  # the largest count known not to fit
    plans = f"{len(found.tried)} plan{'' if len(found.tried) == 1 else 's'}"
    if g is not None:  # stopped during the bisection
        open_ = f"{below + 1}" if below + 1 == g - 1 else f"{below + 1}..{g - 1}"
        return (
            f"--uavs {3 * g} ({g} groups) fits, the smallest found within "
            f"--time-limit {limit_s:g} s ({plans}; {open_} groups not decided)"
        )
    if found.stopped:
        return (
            f"no group count that fits was found within --time-limit {limit_s:g} s "
            f"({plans}, up to {below} group{'' if below == 1 else 's'}: none "
            f"fits); try --uavs "
            f"{3 * (below + 1)} or more, or a longer --time-limit"
        )
    plural = "" if len(found.tried) == 1 else "s"
    return (
        f"no plan of up to {found.limit} groups ({3 * found.limit} UAVs) fits "
        f"({len(found.tried)} plan{plural}, each within a share of --time-limit "
        f"{limit_s:g} s); a longer --time-limit may find one"
    )


def safe_record(
    plan: Plan,
    timing: Timing,
    params: SafetyParams,
    *,
    firmware: Firmware,
    allow_conflicts: bool = False,
    warn: Callable[[str], None] = lambda _text: None,
) -> PlanRecord:
    """The plan's record with its safety measures (:func:`planner.separation.deconflict`:
    launch points, cruise layers, staggered takeoffs) and the 4-D check.

    The stagger search gets ``--time-limit`` of CPU time, at least
    :data:`STAGGER_MIN_S`; if that runs out, the vehicles left take off after
    all earlier ones have landed (safe, but long), named through ``warn``.

    Raises
    ------
    InfeasiblePlanError
        Two planned trajectories closer than ``params.min_separation_m`` (only
        possible with a bounded ``max_delay_s``): exit 1, naming each pair,
        where and when; with ``allow_conflicts`` they are named through
        ``warn`` and the record is returned.
    InvalidScenarioError
        Launch rows that do not match the fleet, a ceiling below the
        measurement altitude (exit 2).
    """
    import time

    from planner.separation import deconflict
    from planner.stop import Deadline

    budget_s = max(plan.params.time_limit_s, STAGGER_MIN_S)
    deadline = Deadline.after(budget_s, time.process_time)
    safety = deconflict(plan, timing, params, stop=deadline.expired)
    record = PlanRecord.from_safety(plan, safety, firmware=firmware)
    if safety.stagger_cut_sysid is not None:
        late = [s for s in safety.takeoff_s if s >= safety.stagger_cut_sysid]
        warn(
            f"the takeoff stagger was not found within {budget_s:g} s of CPU "
            f"(--time-limit, at least {STAGGER_MIN_S:g} s): sysid {safety.stagger_cut_sysid} and "
            f"the {len(late) - 1} after it each take off after every earlier vehicle "
            f"has landed (takeoffs over "
            f"{max(safety.takeoff_s.values()) / 3600:.1f} h); safe, but raise "
            "--time-limit for a shorter stagger"
        )
    if safety.conflicts:
        shown = "; ".join(approach_text(record, c) for c in safety.conflicts[:4])
        more = len(safety.conflicts) - 4
        text = (
            f"{len(safety.conflicts)} pair(s) of planned trajectories come closer "
            f"than --min-separation-m {params.min_separation_m:g}: {shown}"
            + (f" and {more} more" if more > 0 else "")
        )
        if not allow_conflicts:
            raise InfeasiblePlanError(
                text + "; raise --max-takeoff-delay-s or --ceiling-m, or pass "
                "--allow-conflicts",
                over_budget=(),
                groups_that_fit=None,
            )
        warn(text + "; planned anyway (--allow-conflicts)")
    return record


def check_safe_energy(record: PlanRecord, *, allow: bool = False) -> None:
    """Refuse a plan whose separated flight (own launch point, layer climb)
    exceeds the battery though the plan itself fits, unless ``allow``.

    Raises
    ------
    InfeasiblePlanError
        Naming the vehicles over the battery with the safety measures.
    """
    sf = record.safety
    budget = record.plan.params.energy.budget_j
    if sf is None or allow:
        return
    over = sorted((e, s) for s, e in sf.energy_j.items() if e > budget)
    if not over:
        return
    shown = ", ".join(f"sysid {s} needs {e / 1000:.1f} kJ" for e, s in over[::-1][:4])
    raise InfeasiblePlanError(
        f"with the safety measures (own launch point, climb to its layer) "
        f"{len(over)} UAV(s) exceed the battery ({budget / 1000:.1f} kJ): {shown}; "
        "lower --ceiling-m, add UAVs, or pass --allow-infeasible",
        over_budget=(),
        groups_that_fit=None,
    )


def safety_summary(record: PlanRecord) -> str:
    """Lines for the ``gcs plan`` output: layers, stagger, closest planned
    approach, and max energy with and without the safety measures."""
    sf = record.safety
    if sf is None:
        return "no separation measures (a plan.json from before them)"
    layers = sorted(set(sf.altitudes_m.values()))
    stagger = max(sf.takeoff_s.values(), default=0.0)
    lines = [
        f"separation: minimum {sf.params.min_separation_m:g} m, ceiling "
        f"{sf.params.ceiling_m:g} m; cruise layers "
        + ", ".join(f"{z:g}" for z in layers)
        + f" m; takeoffs staggered over {stagger:.0f} s",
    ]
    if sf.closest is not None:
        lines.append("closest planned approach: " + approach_text(record, sf.closest))
    price = sf.max_energy_j - sf.baseline_max_energy_j
    lines.append(
        f"max energy with safety {sf.max_energy_j / 1000:.2f} kJ, without "
        f"{sf.baseline_max_energy_j / 1000:.2f} kJ ({price / 1000:+.2f} kJ; climbs "
        f"and descents charged at {sf.climb_j_per_m:.1f} J/m, plus the RTL loiter "
        "and landing)"
    )
    return "\n".join(lines)


def plan_outputs(
    record: PlanRecord, *, bounds: Sequence[Crlb] | None = None
) -> dict[str, bytes]:
    """``plan.json`` and every export of ``record``, in memory (nothing written);
    ``bounds`` as for :func:`gcs.export.render_record`."""
    return {
        "plan.json": dump_record(record).encode(),
        **render_record(record, bounds=bounds),
    }


def refuse_flight_data(out: Path) -> None:
    """:class:`UsageError` (exit 2) if ``out`` holds an earlier flight's data."""
    flown = [name for name in _FLIGHT_DATA if (out / name).is_file()]
    if out.is_dir():
        flown += sorted(
            p.name
            for p in out.iterdir()
            if _KEPT_FLIGHT_DATA.fullmatch(p.name) and p.is_file()
        )
    if flown:
        raise UsageError(
            f"--out {out} holds an earlier flight's {' and '.join(flown)}; "
            "choose another --out, remove them, or pass --overwrite"
        )


def _stale_outputs(
    out: Path, names: Mapping[str, bytes], *, overwrite: bool
) -> list[Path]:
    """The files in ``out`` an earlier plan (or its flight) left that ``names``
    does not write again; an earlier flight's data is refused (exit 2) unless
    ``overwrite``. Nothing is touched."""
    if not overwrite:
        refuse_flight_data(out)
    if not out.is_dir():
        return []
    known = (*_PLAN_EXTRAS, *_FLIGHT_DATA, *_FLIGHT_EXTRAS)
    return sorted(
        path
        for path in out.iterdir()
        if path.name not in names
        and (
            path.name in known
            or _VEHICLE_FILE.fullmatch(path.name)
            or _KEPT_FLIGHT_DATA.fullmatch(path.name)
        )
        and (path.is_file() or path.is_symlink())
    )


def write_plan_outputs(
    out: Path,
    files: Mapping[str, bytes],
    *,
    overwrite: bool,
    say: Callable[[str], None] = lambda _text: None,
) -> list[Path]:
    """Write a new plan's rendered ``files`` into ``out``, then remove what an
    earlier plan left there (:func:`_stale_outputs`), each named through ``say``.

    Shared by ``gcs plan`` (``overwrite`` is its flag) and ``gcs run``
    (``overwrite=True``: a re-run replaces the earlier flight, as ``gcs fly``
    does). Returns the paths written.
    """
    stale = _stale_outputs(out, files, overwrite=overwrite)
    paths = write_outputs(out, files)
    for path in stale:
        path.unlink(missing_ok=True)
        say(f"removed stale {path}")
    return paths
