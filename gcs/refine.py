"""A second sortie for the targets a first one located worse than asked (``gcs refine``).

The steps, each a function here (the command, :mod:`gcs.commands.refine`,
plans and flies with the same library calls as ``gcs run``):

1. **The first fixes** (:func:`read_first_fixes`): ``OUT/fixes.csv`` as
   ``gcs locate`` (or ``gcs run``) wrote it, checked against ``OUT/plan.json``.
2. **Selection** (:func:`select_targets`): every target whose 1-sigma error
   radius (``error_m``) exceeds the accuracy ``A``, and every target that was
   not located at all. The default ``A`` (:func:`default_accuracy_m`) is the
   first quartile of the located targets' 1-sigma errors: the worse three
   quarters fly again (see the function for why).
3. **Measurement positions** (:func:`refine_anchors`): three explicit anchors
   on a circle of the planner's anchor radius around each selected target's
   first fix (its CSV position when it was not located), 120 degrees apart
   (:func:`planner.anchors.circle_anchors`), turned to lie between the first
   sortie's anchors as seen from the fix (:func:`interleaved_orientation`), so
   the two sorties together measure from six directions.
4. **The second scenario** (:func:`refine_scenario`): those targets with their
   original names and beacon numbers (the ``RSSI<N>`` the payload reports),
   the fix as their coarse position, the anchors as given
   (:class:`planner.types.Target`); planned by the planner as any scenario,
   with the first plan's parameters and hovers :data:`HOVER_FACTOR` times
   as long (:func:`refine_params`).
5. **The world** (:func:`sortie_world`): the first sortie's
   ``world.json`` as it is (the same true beacons, radio and seed: a
   realistic world's shadowing field belongs to the place) with the second
   plan's launch points and the next ``sortie`` number (fresh per-sample
   noise).
6. **Merge** (:func:`merge_samples`, :func:`locate_merged`): the second
   sortie's samples are re-attributed to the first plan's target indices,
   their anchor indices shifted by :data:`ANCHOR_OFFSET` (so hover
   ``(sysid, anchor)`` never joins a first-sortie hover at another position),
   and every target is located again from *all* its samples of both sorties
   (:func:`gcs.localization.locate_flight` on the first plan's record): six
   measurement positions for a refined target, its three for the others
   (the matched estimator of a realistic world adds the hovers of either
   flight that heard the beacon while measuring another target).
7. **Report** (:func:`refine_summary`, :func:`render_refine_report`,
   :func:`render_refine_json`): per vehicle the second sortie's energy
   (planned and flown), per target the 1-sigma error before and after and,
   with the world, the true error before and after, and the mean true error
   of the worst fifth of the targets before and after.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gcs.errors import UsageError
from gcs.inputs import read_input_text
from gcs.journal import Sample
from gcs.localization import LocateResult, TargetResult, locate_flight
from planner.anchors import circle_anchors
from planner.geo import LocalFrame
from planner.planfile import PlanRecord
from planner.types import (
    FloatArray,
    GeoPoint,
    LaunchPoint,
    PathLossModel,
    PlanParams,
    Scenario,
    Target,
    World,
)

__all__ = [
    "ANCHOR_OFFSET",
    "DEFAULT_QUANTILE",
    "HOVER_FACTOR",
    "REFINE_FILES",
    "FirstFix",
    "RefineSummary",
    "TargetChange",
    "VehicleEnergy",
    "default_accuracy_m",
    "interleaved_orientation",
    "locate_merged",
    "merge_samples",
    "read_first_fixes",
    "refine_anchors",
    "refine_params",
    "refine_scenario",
    "refine_summary",
    "render_refine_json",
    "render_refine_report",
    "select_targets",
    "sortie_world",
    "worst_fifth",
]

ANCHOR_OFFSET = 3
"""Added to a second-sortie sample's anchor index when merged: its hovers are
anchors 3..5 of the target, beside the first sortie's 0..2."""

DEFAULT_QUANTILE = 0.25
"""The default threshold is this quantile of the first fixes' 1-sigma radii
(:func:`default_accuracy_m`): targets above it, the worse three quarters,
fly again."""

HOVER_FACTOR = 3.0
"""The second sortie hovers this many times as long as the first by default:
a sortie's energy is mostly flying (13.19 J/m against 308.71 J per 2 s
measurement in the paper's model), so three times the samples per position
cost a few per cent more (4 % for the fleet on ``missions/area.csv``, 30
targets), and where the noise varies from sample to sample they weigh three
times as much in the merged fix."""

REFINE_FILES = ("refine.md", "refine.json")
"""The report ``gcs refine`` writes into OUT2 beside the plan and the fixes."""

_NEEDED_COLUMNS = ("name", "beacon", "lat_deg", "lon_deg", "alt_m", "error_m", "status")
_UNIT_ANGLES = np.array([0.0, 2.0 * np.pi / 3.0, 4.0 * np.pi / 3.0])


# -- the first fixes -------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True)
class FirstFix:
    """One row of the first sortie's ``fixes.csv``.

    ``position`` (alt above home) is None and ``error_m`` NaN when the target
    was not located (``status`` other than ``ok``); ``samples`` the RSSI
    samples the fix used (0 when the file does not say).
    """

    name: str
    beacon: int
    position: GeoPoint | None
    error_m: float
    status: str
    samples: int = 0

    def __post_init__(self) -> None:
        if not self.name or self.beacon < 1:
            raise ValueError(f"fix {self.name!r}: empty name or beacon < 1")
        if self.samples < 0:
            raise ValueError(f"fix {self.name}: samples {self.samples} < 0")
        if not (math.isnan(self.error_m) or self.error_m >= 0):
            raise ValueError(f"fix {self.name}: error_m {self.error_m} < 0")

    @property
    def located(self) -> bool:
        """A fix with a position (status ``ok``)."""
        return self.status == "ok" and self.position is not None


def _float_cell(text: str) -> float:
    return float(text) if text.strip() else math.nan


def read_first_fixes(path: Path, scenario: Scenario) -> tuple[FirstFix, ...]:
    """The fixes ``gcs locate`` wrote to ``path``, one per target of ``scenario``
    (the first plan's), in its order.

    Raises
    ------
    UsageError
        No such file (with the command that writes it), a missing column, a
        bad cell, or targets that are not the plan's (names the file and line).
    """
    text = read_input_text(
        path,
        missing_hint=f"; locate the first sortie first: gcs locate {path.parent}",
    )
    reader = csv.DictReader(io.StringIO(text))
    missing = [c for c in _NEEDED_COLUMNS if c not in (reader.fieldnames or ())]
    if missing:
        raise UsageError(
            f"{path}: not a fixes.csv of gcs locate (no column {', '.join(missing)})"
        )
    rows: dict[str, FirstFix] = {}
    for row in reader:
        line = reader.line_num
        try:
            lat, lon, alt = (
                _float_cell(row[c]) for c in ("lat_deg", "lon_deg", "alt_m")
            )
            status = row["status"].strip()
            position = None
            if status == "ok" and all(math.isfinite(v) for v in (lat, lon, alt)):
                position = GeoPoint(lat_deg=lat, lon_deg=lon, alt_m=alt)
            fix = FirstFix(
                name=row["name"],
                beacon=int(row["beacon"]),
                position=position,
                error_m=_float_cell(row["error_m"]) if position else math.nan,
                status=status,
                samples=int(row.get("samples") or 0),
            )
        except (ValueError, TypeError, AttributeError) as err:
            raise UsageError(f"{path}:{line}: bad fixes row ({err})") from None
        if fix.name in rows:
            raise UsageError(f"{path}:{line}: target {fix.name} appears twice")
        rows[fix.name] = fix
    out = []
    for t in scenario.targets:
        fix_or_none = rows.pop(t.name, None)
        if fix_or_none is None or fix_or_none.beacon != t.beacon:
            raise UsageError(
                f"{path}: no fix of target {t.name} (beacon {t.beacon}) of the "
                "plan beside it; locate again: gcs locate "
                f"{path.parent}"
            )
        out.append(fix_or_none)
    if rows:
        raise UsageError(
            f"{path}: targets the plan does not have: {', '.join(sorted(rows))}"
        )
    return tuple(out)


# -- selection -------------------------------------------------------------------


def default_accuracy_m(fixes: Sequence[FirstFix]) -> float | None:
    """The default threshold: the :data:`DEFAULT_QUANTILE` (first quartile) of
    the located targets' 1-sigma error radii, linearly interpolated (None when
    none has a finite one).

    Why a quantile of the fixes, not a number of metres: the radius depends
    on the radio (about 30 m under 3 dB of shadowing with 100 m anchors, 0 in
    a noise-free world), so no fixed value suits every world; a quantile
    always selects the worse part, and a noise-free world (every radius 0)
    selects nothing. Why the first quartile (the worse three quarters fly
    again), not the median: the radius cannot see how lucky the noise was,
    so the median leaves 2-4 of the 12 worst targets of ``missions/area.csv``
    unrefined. The second sortie's energy is mostly the flight across the
    area, which half the targets need as much as three quarters: 13 % more
    energy for 45 targets than for 30 (README, "A second sortie").
    """
    errors = sorted(f.error_m for f in fixes if f.located and math.isfinite(f.error_m))
    if not errors:
        return None
    q = float(np.quantile(errors, DEFAULT_QUANTILE))
    pos = DEFAULT_QUANTILE * (len(errors) - 1)
    above = errors[min(math.floor(pos) + 1, len(errors) - 1)]
    if pos != math.floor(pos) and q >= above > errors[math.floor(pos)]:
        # between two radii a subnormal step apart the interpolation rounds
        # up onto the upper one, which would then not count as above it
        q = math.nextafter(above, -math.inf)
    return q


def select_targets(fixes: Sequence[FirstFix], accuracy_m: float) -> tuple[str, ...]:
    """Names of the targets to fly again: 1-sigma error above ``accuracy_m``,
    or not located (no fix, or no error estimate), in the fixes' order."""
    return tuple(
        f.name
        for f in fixes
        if not f.located or not math.isfinite(f.error_m) or f.error_m > accuracy_m
    )


# -- measurement positions --------------------------------------------------------


def interleaved_orientation(
    center_xy: FloatArray, first_anchors_xy: FloatArray, *, steps: int = 240
) -> float:
    """The triangle angle (radians, in [0, 2π/3)) whose three directions from
    ``center_xy`` lie farthest, in angle, from the first sortie's anchors
    ``(K, 2)`` seen from there: for a first triangle centred on the point,
    60 degrees turned (a hexagon). Grid of ``steps`` angles over the
    120-degree period; the first best wins."""
    d = np.asarray(first_anchors_xy, dtype=np.float64).reshape(-1, 2) - np.asarray(
        center_xy, dtype=np.float64
    ).reshape(2)
    seen = np.arctan2(d[:, 1], d[:, 0])
    period = 2.0 * np.pi / 3.0
    grid = np.arange(steps) * (period / steps)
    new = grid[:, None, None] + _UNIT_ANGLES[None, :, None]  # (steps, 3, 1)
    gap = np.abs(np.angle(np.exp(1j * (new - seen[None, None, :]))))
    worst = gap.min(axis=(1, 2))
    return float(grid[int(np.argmax(worst))])


def refine_anchors(
    center: GeoPoint,
    *,
    frame: LocalFrame,
    home_alt_m: float,
    radius_m: float,
    theta_rad: float,
) -> tuple[GeoPoint, GeoPoint, GeoPoint]:
    """Three anchors on the circle of ``radius_m`` around ``center`` (alt above
    home) at ``theta_rad`` + 0, 120 and 240 degrees (counted from east, as
    :func:`planner.anchors.circle_anchors`), in ``frame``; alt as ``center``'s."""
    c = frame.to_enu([center.lat_deg, center.lon_deg, home_alt_m + center.alt_m])
    xy = circle_anchors(np.array([[c[0], c[1]]]), radius_m, theta_rad)[0]
    enu = np.column_stack([xy, np.full(3, c[2])])
    geo = frame.to_geodetic(enu)
    a, b, d = (
        GeoPoint(lat_deg=float(p[0]), lon_deg=float(p[1]), alt_m=center.alt_m)
        for p in geo
    )
    return a, b, d


def refine_scenario(
    record: PlanRecord,
    fixes: Sequence[FirstFix],
    names: Sequence[str],
    *,
    radius_m: float,
    n_uavs: int,
) -> Scenario:
    """The second sortie's scenario: the targets ``names`` of ``record``'s
    scenario, each at its first fix (CSV position if not located) with three
    given anchors around it (:func:`refine_anchors`, turned by
    :func:`interleaved_orientation` against its first-sortie anchors); the same
    home, and the CSV launch rows of sysids ``1..n_uavs``."""
    scenario = record.plan.scenario
    frame = record.frame
    home = scenario.home
    by_name = {f.name: f for f in fixes}
    index = {t.name: i for i, t in enumerate(scenario.targets)}
    targets = []
    for name in names:
        i = index[name]
        t = scenario.targets[i]
        fix = by_name[name]
        center = (
            GeoPoint(
                lat_deg=fix.position.lat_deg,
                lon_deg=fix.position.lon_deg,
                alt_m=t.position.alt_m,
            )
            if fix.position is not None
            else t.position
        )
        c = frame.to_enu([center.lat_deg, center.lon_deg, home.alt_m + center.alt_m])
        theta = interleaved_orientation(c[:2], record.plan.anchors_enu[i][:, :2])
        anchors = refine_anchors(
            center,
            frame=frame,
            home_alt_m=home.alt_m,
            radius_m=radius_m,
            theta_rad=theta,
        )
        targets.append(
            Target(name=t.name, beacon=t.beacon, position=center, anchors=anchors)
        )
    launch = tuple(p for p in scenario.launch if p.sysid <= n_uavs)
    return Scenario(home=home, targets=tuple(targets), launch=launch)


def refine_params(
    first: PlanParams,
    *,
    targets: int,
    n_uavs: int | None = None,
    hover_s: float | None = None,
    anchor_radius_m: float | None = None,
    time_limit_s: float | None = None,
) -> PlanParams:
    """The first plan's parameters for the second sortie: the same altitude,
    energy model, method and speeds; ``n_uavs`` (default the first's, at most
    three per target), ``hover_s`` (default :data:`HOVER_FACTOR` times the
    first's), ``anchor_radius_m`` and ``time_limit_s`` as given, else the
    first's.

    A hover of another length costs in proportion: e_p (J per measurement)
    is scaled by ``hover_s / first.hover_s``, so the hover power (e_p / hover
    time, what the simulator's battery draws while holding) stays the
    first plan's. With a first hover of 0 s e_p stays as it is.

    Raises
    ------
    InvalidScenarioError
        A value :class:`planner.types.PlanParams` refuses (``--uavs`` not a
        multiple of 3, a negative hover, ...).
    """
    uavs = n_uavs if n_uavs is not None else min(first.n_uavs, 3 * max(targets, 1))
    hover = HOVER_FACTOR * first.hover_s if hover_s is None else hover_s
    energy = first.energy
    if first.hover_s > 0 and math.isfinite(hover) and hover >= 0:
        energy = replace(energy, measure_j=energy.measure_j * hover / first.hover_s)
    return replace(
        first,
        n_uavs=uavs,
        hover_s=hover,
        energy=energy,
        anchor_radius_m=first.anchor_radius_m
        if anchor_radius_m is None
        else anchor_radius_m,
        time_limit_s=first.time_limit_s if time_limit_s is None else time_limit_s,
    )


# -- the world ---------------------------------------------------------------------


def sortie_world(world: World, launch_points: Mapping[int, GeoPoint]) -> World:
    """The second sortie's world from the first's: everything kept (beacons,
    radio, noise model and its ``seed``, which also seeds a realistic world's
    shadowing field and beacon deviations) except ``launch``, the second
    plan's points (alt above home), and ``sortie``, one more than the
    first's: the place is the same, the per-sample noise is drawn afresh
    (``sitl.radio.noise_stream``)."""
    return replace(
        world,
        launch=tuple(
            LaunchPoint(sysid=s, position=p) for s, p in sorted(launch_points.items())
        ),
        sortie=world.sortie + 1,
    )


# -- merging -----------------------------------------------------------------------


def merge_samples(
    first: PlanRecord,
    first_samples: Sequence[Sample],
    second: PlanRecord,
    second_samples: Sequence[Sample],
) -> tuple[Sample, ...]:
    """Both sorties' samples, attributed through ``first``'s targets.

    A second-sortie sample keeps its beacon, geotag and RSSI; its
    ``target_index`` becomes the index of the same target (by name) in the
    first plan and its ``anchor`` is shifted by :data:`ANCHOR_OFFSET`, so its
    hover is a new measurement position of that target. A sample attributed
    to no target stays so.

    Raises
    ------
    UsageError
        The second plan has a target the first does not.
    """
    index = {t.name: i for i, t in enumerate(first.plan.scenario.targets)}
    second_targets = second.plan.scenario.targets
    remap: dict[int, int] = {}
    for j, t in enumerate(second_targets):
        if t.name not in index:
            raise UsageError(f"target {t.name} of the second sortie is not the first's")
        remap[j] = index[t.name]
    moved = [
        replace(
            s,
            target_index=None if s.target_index is None else remap[s.target_index],
            anchor=None if s.anchor is None else s.anchor + ANCHOR_OFFSET,
        )
        for s in second_samples
    ]
    return (*first_samples, *moved)


def locate_merged(
    first: PlanRecord,
    first_samples: Sequence[Sample],
    second: PlanRecord,
    second_samples: Sequence[Sample],
    *,
    radio: PathLossModel,
    world: World | None,
    sigma_db: float | None = None,
) -> LocateResult:
    """Every target of ``first`` located from all its samples of both sorties
    (:func:`merge_samples`, then :func:`gcs.localization.locate_flight` in the
    first plan's frame; the shadowing sigma pooled over both sorties' hovers
    unless ``sigma_db``)."""
    merged = merge_samples(first, first_samples, second, second_samples)
    return locate_flight(first, merged, radio=radio, world=world, sigma_db=sigma_db)


# -- the report --------------------------------------------------------------------


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetChange:
    """One target before and after the second sortie; ``*_truth_m`` NaN without
    a world (or a fix)."""

    name: str
    refined: bool
    before_error_m: float
    after_error_m: float
    before_truth_m: float
    after_truth_m: float
    before_samples: int
    after_samples: int
    status: str


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleEnergy:
    """The second sortie's energy of one vehicle: planned, and flown as the
    vehicle counted it (NaN when it did not say); ``first_planned_j`` what the
    same sysid was planned to use in the first sortie (NaN if it did not fly)."""

    sysid: int
    planned_j: float
    flown_j: float
    first_planned_j: float


@dataclass(frozen=True, slots=True, kw_only=True)
class RefineSummary:
    """What :func:`refine_summary` found; ``worst_*`` are the mean true errors
    of the worst fifth of the targets (by their true error before), NaN without
    a world."""

    first: str
    accuracy_m: float
    accuracy_rule: str
    refined: tuple[str, ...]
    targets: tuple[TargetChange, ...]
    vehicles: tuple[VehicleEnergy, ...]
    budget_j: float
    worst_names: tuple[str, ...]
    worst_before_m: float
    worst_after_m: float
    mean_before_m: float
    mean_after_m: float

    @property
    def worst_cut(self) -> float:
        """Relative cut of the worst fifth's mean true error (0.4 = 40 %)."""
        if not (math.isfinite(self.worst_before_m) and self.worst_before_m > 0):
            return math.nan
        return 1.0 - self.worst_after_m / self.worst_before_m


def _truth_m(
    frame: LocalFrame, home: GeoPoint, p: GeoPoint | None, true: GeoPoint | None
) -> float:
    if p is None or true is None:
        return math.nan
    a = frame.to_enu([p.lat_deg, p.lon_deg, home.alt_m + p.alt_m])
    b = frame.to_enu([true.lat_deg, true.lon_deg, home.alt_m + true.alt_m])
    return float(np.hypot(a[0] - b[0], a[1] - b[1]))


def worst_fifth(before_m: Mapping[str, float]) -> tuple[str, ...]:
    """The names of the worst fifth (rounded up, at least one) of the targets
    with a finite ``before_m``, worst first (ties by name)."""
    known = sorted(
        ((v, k) for k, v in before_m.items() if math.isfinite(v)),
        key=lambda vk: (-vk[0], vk[1]),
    )
    n = math.ceil(len(known) / 5) if known else 0
    return tuple(k for _v, k in known[:n])


def _mean(values: Sequence[float]) -> float:
    vals = [v for v in values if math.isfinite(v)]
    return sum(vals) / len(vals) if vals else math.nan


def refine_summary(
    *,
    first_dir: Path,
    record: PlanRecord,
    fixes: Sequence[FirstFix],
    refined: Sequence[str],
    accuracy_m: float,
    accuracy_rule: str,
    after: Sequence[TargetResult],
    world: World | None,
    planned_j: Mapping[int, float],
    flown_j: Mapping[int, float],
) -> RefineSummary:
    """Before/after per target (the first fixes against the merged ones) and
    the second sortie's energy per vehicle."""
    frame, home = record.frame, record.plan.scenario.home
    first_j = record.planned_energy_j
    truth = {b.number: b.position for b in world.beacons} if world else {}
    first_by = {f.name: f for f in fixes}
    chosen = set(refined)
    changes = []
    for r in after:
        f = first_by[r.name]
        changes.append(
            TargetChange(
                name=r.name,
                refined=r.name in chosen,
                before_error_m=f.error_m,
                after_error_m=r.fix.error_m if r.position is not None else math.nan,
                before_truth_m=_truth_m(frame, home, f.position, truth.get(f.beacon)),
                after_truth_m=_truth_m(frame, home, r.position, truth.get(r.beacon)),
                before_samples=f.samples,
                after_samples=r.fix.samples,
                status=r.fix.status,
            )
        )
    before = {c.name: c.before_truth_m for c in changes}
    worst = worst_fifth(before) if world is not None else ()
    by = {c.name: c for c in changes}
    return RefineSummary(
        first=str(first_dir),
        accuracy_m=accuracy_m,
        accuracy_rule=accuracy_rule,
        refined=tuple(refined),
        targets=tuple(changes),
        vehicles=tuple(
            VehicleEnergy(
                sysid=s,
                planned_j=planned_j[s],
                flown_j=flown_j.get(s, math.nan),
                first_planned_j=first_j.get(s, math.nan),
            )
            for s in sorted(planned_j)
        ),
        budget_j=record.plan.params.energy.budget_j,
        worst_names=worst,
        worst_before_m=_mean([by[n].before_truth_m for n in worst]),
        worst_after_m=_mean([by[n].after_truth_m for n in worst]),
        mean_before_m=_mean([c.before_truth_m for c in changes]),
        mean_after_m=_mean([c.after_truth_m for c in changes]),
    )


def _f(value: float, spec: str = ".1f") -> str:
    return format(value, spec) if math.isfinite(value) else "-"


def _energy_rows(s: RefineSummary) -> list[str]:
    rows = [
        f"{'sysid':>5}  {'planned kJ':>10}  {'flown kJ':>9}  {'of battery':>10}  "
        f"{'first planned kJ':>16}  {'of first':>8}",
    ]
    for v in s.vehicles:
        used = v.flown_j if math.isfinite(v.flown_j) else v.planned_j
        rows.append(
            f"{v.sysid:>5}  {v.planned_j / 1000:>10.1f}  {_f(v.flown_j / 1000):>9}  "
            f"{100 * used / s.budget_j:>9.1f}%  {_f(v.first_planned_j / 1000):>16}  "
            f"{_f(100 * v.planned_j / v.first_planned_j, '.0f'):>7}%"
        )
    total_p = sum(v.planned_j for v in s.vehicles)
    total_f = sum(v.flown_j for v in s.vehicles if math.isfinite(v.flown_j))
    total_1 = sum(
        v.first_planned_j for v in s.vehicles if math.isfinite(v.first_planned_j)
    )
    rows.append(
        f"{'total':>5}  {total_p / 1000:>10.1f}  {total_f / 1000:>9.1f}  {'':>10}  "
        f"{total_1 / 1000:>16.1f}"
    )
    return rows


def _target_rows(s: RefineSummary, *, all_targets: bool) -> list[str]:
    rows = [
        f"{'target':<12} {'refined':>7} {'1-sigma m':>9} {'->':>2} {'after':>6} "
        f"{'true m':>7} {'->':>2} {'after':>6} {'samples':>7}  status"
    ]
    for c in s.targets:
        if not (all_targets or c.refined):
            continue
        rows.append(
            f"{c.name:<12} {'yes' if c.refined else 'no':>7} "
            f"{_f(c.before_error_m):>9} {'':>2} {_f(c.after_error_m):>6} "
            f"{_f(c.before_truth_m):>7} {'':>2} {_f(c.after_truth_m):>6} "
            f"{c.after_samples:>7}  {c.status}"
        )
    return rows


def _headline(s: RefineSummary) -> list[str]:
    lines = [
        f"refined {len(s.refined)} of {len(s.targets)} targets: 1-sigma error "
        f"above {s.accuracy_m:.2f} m ({s.accuracy_rule})"
    ]
    if s.worst_names:
        lines.append(
            f"true error: mean {_f(s.mean_before_m, '.2f')} -> "
            f"{_f(s.mean_after_m, '.2f')} m; worst fifth ({len(s.worst_names)} "
            f"targets) {_f(s.worst_before_m, '.2f')} -> "
            f"{_f(s.worst_after_m, '.2f')} m ({_f(100 * s.worst_cut, '.0f')} % cut)"
        )
    return lines


def render_refine_report(s: RefineSummary, *, text: bool = False) -> str:
    """``refine.md`` (or, with ``text``, the lines ``gcs refine`` prints)."""
    energy = "\n".join(_energy_rows(s))
    targets = "\n".join(_target_rows(s, all_targets=not text))
    head = "\n".join(_headline(s))
    if text:
        return f"{targets}\n\n{energy}\n\n{head}"
    return (
        "# Second sortie\n\n"
        f"First sortie: `{s.first}`. Fixes here merge both sorties: each refined "
        "target is located from all its samples (its first three hovers and the "
        "three of this sortie), the others from their first samples.\n\n"
        f"{head}\n\n"
        "## Extra energy per vehicle (this sortie)\n\n"
        f"```\n{energy}\n```\n\n"
        "## Targets before and after\n\n"
        "`1-sigma m`: the error radius the fix claims (68 %); `true m`: the "
        "distance to the true beacon (world.json), before -> after.\n\n"
        f"```\n{targets}\n```\n"
    )


def _num(value: float) -> float | None:
    return round(value, 3) if math.isfinite(value) else None


def render_refine_json(s: RefineSummary) -> str:
    """``refine.json``: the summary, machine-readable (docs/formats.md)."""
    doc = {
        "format": "uav-trilat-refine",
        "version": 1,
        "first": s.first,
        "accuracy_m": _num(s.accuracy_m),
        "accuracy_rule": s.accuracy_rule,
        "refined": list(s.refined),
        "vehicles": [
            {
                "sysid": v.sysid,
                "planned_j": _num(v.planned_j),
                "flown_j": _num(v.flown_j),
                "first_planned_j": _num(v.first_planned_j),
            }
            for v in s.vehicles
        ],
        "targets": [
            {
                "name": c.name,
                "refined": c.refined,
                "before_error_m": _num(c.before_error_m),
                "after_error_m": _num(c.after_error_m),
                "before_truth_m": _num(c.before_truth_m),
                "after_truth_m": _num(c.after_truth_m),
                "before_samples": c.before_samples,
                "after_samples": c.after_samples,
                "status": c.status,
            }
            for c in s.targets
        ],
        "truth": None
        if not s.worst_names
        else {
            "mean_before_m": _num(s.mean_before_m),
            "mean_after_m": _num(s.mean_after_m),
            "worst_fifth": list(s.worst_names),
            "worst_fifth_before_m": _num(s.worst_before_m),
            "worst_fifth_after_m": _num(s.worst_after_m),
            "worst_fifth_cut": _num(s.worst_cut),
        },
    }
    return json.dumps(doc, indent=2, ensure_ascii=False, allow_nan=False) + "\n"
