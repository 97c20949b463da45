"""Locate every target of a flown plan from its RSSI samples (``gcs locate``).

Inputs: the plan's record (:class:`~planner.planfile.PlanRecord`: scenario,
frame, measurement waypoints) and the flight's samples, from the journal
(:func:`samples_from_journal`, ``OUT/measurements.jsonl``, :mod:`gcs.journal`) or
from any MAVLink telemetry log that carries the ``RSSI<N>`` NAMED_VALUE_FLOAT
convention (:func:`samples_from_tlog`, :mod:`gcs.tlog_samples`).
:func:`locate_flight` gives a :class:`LocateResult`; :func:`write_fixes`
writes it, atomically, into the folder:

- ``fixes.csv``: ``name, beacon, lat_deg, lon_deg, alt_m`` (metres above
  home, like the targets CSV), ``error_m`` (68.27 % horizontal error radius
  from the covariance), ``residual_m`` (RMS range misfit), ``samples`` (RSSI
  samples used: this beacon's, inside its hovers), ``unused_samples`` (this
  beacon's samples outside its three hovers: kept in the journal, not used),
  ``hovers`` and ``status``;
- ``fixes.geojson``: one Point per located target (RFC 7946);
- ``fixes.png``: the plan map with the fixes (and the true positions and an
  error inset when the world is known; :func:`gcs.map_png.fixes_scene`).

Localization (:mod:`planner.localize`) works in the ENU frame of the plan's
home. Each target's samples are grouped per (vehicle, anchor) hover and the
target's height is taken as known (its CSV ``alt`` above home; Fig. 3: the
targets are on the ground) unless ``free_altitude``. The radio model is the
world's when known, else eq. 1 with P0 -40 dBm at 1 m, exponent 2, each
overridable (:func:`radio_model`). The shadowing sigma is given or, by
default, estimated from the scatter inside all hovers. A world with the
realistic radio (``--radio realistic``: correlated shadowing, fading, beacon
deviations; :attr:`planner.types.World.realistic`) is located with the
matched estimator instead (:class:`planner.crlb.RadioModel` of the world, with
the radio given here as its nominal eq. 1). With the world
(``world.json``) :func:`truth_table` gives the error per target, mean and max.
"""

from __future__ import annotations

import csv
import io
import json
import math
from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from gcs.atomic import atomic_write_files
from gcs.errors import UsageError
from gcs.inputs import read_input_text
from gcs.journal import Sample, read_journal
from gcs.map_png import fixes_scene, render_png
from gcs.tlog_samples import read_tlog_samples
from planner.crlb import RadioModel
from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.localize import Fix, Hover, LocalizeParams, locate, pooled_sigma_db
from planner.planfile import PlanRecord
from planner.types import GeoPoint, PathLossModel, Scenario, World
from planner.worldfile import load_world

__all__ = [
    "FIXES_COLUMNS",
    "FIXES_FILES",
    "FOREIGN_ANCHOR",
    "LocateResult",
    "SamplesRead",
    "TargetResult",
    "check_sigma_db",
    "find_world",
    "fix_table",
    "locate_flight",
    "locate_samples",
    "radio_model",
    "read_world_file",
    "render_fixes",
    "render_fixes_csv",
    "render_fixes_geojson",
    "samples_from_journal",
    "samples_from_tlog",
    "truth_errors_m",
    "truth_table",
    "write_fixes",
]

FIXES_COLUMNS = (
    "name",
    "beacon",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "error_m",
    "residual_m",
    "samples",
    "unused_samples",
    "hovers",
    "status",
)

FOREIGN_ANCHOR = 1000
"""Anchor numbers from here on are hovers at another target's waypoint
(``FOREIGN_ANCHOR`` + 64 x that target's index + its anchor), used by the
matched estimator."""

FIXES_FILES = ("fixes.csv", "fixes.geojson", "fixes.png")
"""What :func:`write_fixes` writes into the folder, in this order."""


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetResult:
    """One row of ``fixes.csv``: the target, its fix, and its geodetic position.

    ``position`` has ``alt_m`` above home; ``None`` when not located.
    """

    name: str
    beacon: int
    fix: Fix
    position: GeoPoint | None
    unused_samples: int


@dataclass(frozen=True, slots=True, kw_only=True)
class SamplesRead:
    """The flight's samples and a one-line account of the reading (``note``:
    the file, how many samples, what was dropped)."""

    samples: tuple[Sample, ...]
    note: str


@dataclass(frozen=True, slots=True, kw_only=True)
class LocateResult:
    """What :func:`locate_flight` found: one :class:`TargetResult` per target
    of the record's scenario, in CSV order, and the world it was checked
    against (None: no truth known)."""

    record: PlanRecord
    targets: tuple[TargetResult, ...]
    world: World | None = None

    @property
    def failed(self) -> tuple[str, ...]:
        """Names of the targets not located (status other than ``ok``)."""
        return tuple(r.name for r in self.targets if r.fix.status != "ok")

    @property
    def truth(self) -> dict[str, GeoPoint] | None:
        """Target name -> true position (world.json), None without a world."""
        if self.world is None:
            return None
        numbers = {b.number: b.position for b in self.world.beacons}
        return {r.name: numbers[r.beacon] for r in self.targets if r.beacon in numbers}


# -- reading ------------------------------------------------------------------


def samples_from_journal(path: Path) -> SamplesRead:
    """The samples of a measurement journal (:func:`gcs.journal.read_journal`).

    Raises
    ------
    JournalError
        Missing or bad journal (a :class:`~gcs.errors.UsageError`; every bad
        line is listed).
    """
    journal = read_journal(path)
    note = (
        f"{path}: {len(journal.samples)} samples"
        + (f", {journal.duplicates} duplicates dropped" if journal.duplicates else "")
        + (", torn last line ignored" if journal.torn_tail else "")
    )
    return SamplesRead(samples=journal.samples, note=note)


def samples_from_tlog(path: Path, record: PlanRecord) -> SamplesRead:
    """The samples a telemetry log carries, attributed through ``record``'s
    measurement waypoints (:func:`gcs.tlog_samples.read_tlog_samples`).

    Raises
    ------
    UsageError
        The file cannot be read or is not a tlog.
    """
    log = read_tlog_samples(path, waypoints=record.waypoints)
    note = (
        f"{path}: {log.frames} frames, {len(log.samples)} RSSI samples"
        + (f", {log.duplicates} duplicates dropped" if log.duplicates else "")
        + (f", {log.bad_frames} bad frames" if log.bad_frames else "")
        + (f", {log.unlocated} without a position" if log.unlocated else "")
        + (", last record cut short" if log.truncated else "")
    )
    return SamplesRead(samples=log.samples, note=note)


def find_world(out: Path, given: Path | None = None) -> Path | None:
    """``given``, else ``out/world.json`` if it is a file, else None."""
    if given is None and (out / "world.json").is_file():
        return out / "world.json"
    return given


def read_world_file(path: Path) -> World:
    """Parse a ``world.json`` (:func:`planner.worldfile.load_world`).

    Raises
    ------
    UsageError
        Missing, unreadable or not UTF-8 (names the file).
    InvalidScenarioError
        Not a valid world (names the file and field).
    """
    return load_world(read_input_text(path), source=str(path))


def radio_model(
    world: World | None,
    *,
    p0_dbm: float | None = None,
    d0_m: float | None = None,
    exponent: float | None = None,
) -> PathLossModel:
    """Eq. 1 as the world has it (default :class:`PathLossModel`), with each
    parameter given here overriding it."""
    base = world.radio if world is not None else PathLossModel()
    return PathLossModel(
        p0_dbm=base.p0_dbm if p0_dbm is None else p0_dbm,
        d0_m=base.d0_m if d0_m is None else d0_m,
        exponent=base.exponent if exponent is None else exponent,
    )


# -- locating -----------------------------------------------------------------


def check_sigma_db(sigma_db: float | None) -> None:
    """Refuse a shadowing sigma that is negative or not finite (None: estimate it).

    Raises
    ------
    UsageError
        ``--sigma-db must be >= 0, got ...``.
    """
    if sigma_db is not None and (not math.isfinite(sigma_db) or sigma_db < 0):
        raise UsageError(f"--sigma-db must be >= 0, got {sigma_db}")


def locate_samples(
    scenario: Scenario,
    samples: Sequence[Sample],
    *,
    radio: PathLossModel = PathLossModel(),  # noqa: B008 - frozen, harmless
    sigma_db: float | None = None,
    floor_db: float = 0.0,
    free_altitude: bool = False,
    frame: LocalFrame | None = None,
    model: RadioModel | None = None,
) -> tuple[TargetResult, ...]:
    """Locate every target of ``scenario`` from journal samples.

    A sample counts for target ``i`` when it is a hover sample attributed to
    ``i`` (``hover`` and ``target_index == i``) *and* of that target's beacon;
    other samples of the beacon are counted as unused. Positions go to the
    ENU frame of home (``frame``, the plan's; sample height = home alt +
    ``alt_m``). ``sigma_db`` None pools the within-hover scatter of all targets.
    ``model`` (a radio model, its ``path_loss`` replaced by ``radio``) makes
    every fix the maximum likelihood under it (:class:`planner.localize.LocalizeParams`),
    and then the beacon's samples heard while hovering for *other* targets
    count too: each such hover (vehicle, mission item) is one more position
    (anchor number :data:`FOREIGN_ANCHOR` + 64 x its target index + its
    anchor) when its mean is
    clear of the sensitivity floor (:meth:`planner.crlb.RadioModel.usable_mean`).
    More distinct positions, at other distances, are what let the fix
    estimate the beacon's P0 and exponent and average the shadowing.

    Raises
    ------
    InvalidScenarioError
        ``sigma_db`` or ``floor_db`` negative or not finite.
    """
    home = scenario.home
    frame = LocalFrame(home) if frame is None else frame
    by_target: dict[int, dict[tuple[int, int], list[Sample]]] = {}
    unused: dict[int, int] = {}
    index_of = {t.beacon: i for i, t in enumerate(scenario.targets)}
    for s in samples:
        i = index_of.get(s.beacon)
        if i is None:
            continue
        if s.hover and s.target_index == i and s.anchor is not None:
            by_target.setdefault(i, {}).setdefault((s.sysid, s.anchor), []).append(s)
        elif (
            model is not None
            and s.hover
            and s.target_index is not None
            and s.anchor is not None
        ):
            # One hover per (vehicle, its own target and anchor): a second
            # sortie's anchors are shifted (gcs.refine), so they stay apart.
            key = (s.sysid, FOREIGN_ANCHOR + 64 * s.target_index + s.anchor)
            by_target.setdefault(i, {}).setdefault(key, []).append(s)
        else:
            unused[i] = unused.get(i, 0) + 1
    hovers: dict[int, list[Hover]] = {}
    for i, groups in by_target.items():
        for (sysid, anchor), group in sorted(groups.items()):
            if anchor >= FOREIGN_ANCHOR and (
                model is None
                or not model.usable_mean(float(np.mean([s.rssi_dbm for s in group])))
            ):
                unused[i] = unused.get(i, 0) + len(group)
                continue
            geo = np.array(
                [[s.lat_deg, s.lon_deg, home.alt_m + s.alt_m] for s in group]
            )
            hovers.setdefault(i, []).append(
                Hover(
                    sysid=sysid,
                    anchor=anchor,
                    receivers_enu=frame.to_enu(geo).reshape(-1, 3),
                    rssi_dbm=np.array([s.rssi_dbm for s in group]),
                )
            )
    if model is not None:
        model = replace(model, path_loss=radio)
        sigma_db = model.shadowing_db
    elif sigma_db is None:
        pooled = pooled_sigma_db(h for hs in hovers.values() for h in hs)
        sigma_db = math.nan if pooled is None else pooled
    params = LocalizeParams(
        radio=radio, sigma_db=sigma_db, floor_db=floor_db, model=model
    )
    results = []
    for i, t in enumerate(scenario.targets):
        if free_altitude:
            fix = locate(hovers.get(i, []), params=params, ground_z_m=None)
        else:
            # The known height is geodetic (home alt + CSV alt); its ENU z
            # drops with the distance from home (Earth curvature: 0.7 m at
            # 3 km), so take it under the coarse position, then under the fix.
            lat, lon = t.position.lat_deg, t.position.lon_deg
            for _ in range(3):
                ground = float(
                    frame.to_enu([lat, lon, home.alt_m + t.position.alt_m])[2]
                )
                fix = locate(hovers.get(i, []), params=params, ground_z_m=ground)
                if fix.position_enu is None:
                    break
                lat, lon, _h = (float(v) for v in frame.to_geodetic(fix.position_enu))
        position = None
        if fix.status == "ok" and fix.position_enu is not None:
            lat, lon, h = (float(v) for v in frame.to_geodetic(fix.position_enu))
            position = GeoPoint(lat_deg=lat, lon_deg=lon, alt_m=h - home.alt_m)
        results.append(
            TargetResult(
                name=t.name,
                beacon=t.beacon,
                fix=fix,
                position=position,
                unused_samples=unused.get(i, 0),
            )
        )
    return tuple(results)


def locate_flight(
    record: PlanRecord,
    samples: Sequence[Sample],
    *,
    radio: PathLossModel,
    world: World | None = None,
    sigma_db: float | None = None,
    free_altitude: bool = False,
) -> LocateResult:
    """Locate every target of ``record`` from the flight's ``samples``.

    :func:`locate_samples` in the record's frame. ``world`` (the truth, when
    known) adds a per-hover error floor of its quantization step / √12 and
    is kept for :func:`truth_table` and the map; ``radio`` is eq. 1 as the
    localization inverts it (:func:`radio_model`). ``sigma_db`` None
    estimates the shadowing from the scatter inside the hovers. A realistic
    ``world`` (and no ``sigma_db``) is located with its own radio model
    (:meth:`planner.crlb.RadioModel.from_world`).

    Raises
    ------
    UsageError
        ``sigma_db`` negative or not finite, or the samples cannot be
        localized (``cannot locate: ...``).
    """
    check_sigma_db(sigma_db)
    floor = 0.0
    model = None
    if world is not None and world.realistic and sigma_db is None:
        # The model's own rounding term replaces the floor.
        model = RadioModel.from_world(world)
    elif world is not None and world.quantization_db is not None:
        floor = world.quantization_db / math.sqrt(12.0)
    try:
        targets = locate_samples(
            record.plan.scenario,
            samples,
            radio=radio,
            sigma_db=sigma_db,
            floor_db=floor,
            free_altitude=free_altitude,
            frame=record.frame,
            model=model,
        )
    except InvalidScenarioError as err:
        raise UsageError(f"cannot locate: {err}") from None
    return LocateResult(record=record, targets=targets, world=world)


# -- rendering ----------------------------------------------------------------


def _m(value: float) -> str:
    return "" if not math.isfinite(value) else f"{value:.3f}"


def render_fixes_csv(results: Sequence[TargetResult]) -> str:
    """``fixes.csv`` text (LF); empty cells where a value is unknown."""
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(FIXES_COLUMNS)
    for r in results:
        p = r.position
        w.writerow(
            [
                r.name,
                r.beacon,
                "" if p is None else f"{p.lat_deg:.9f}",
                "" if p is None else f"{p.lon_deg:.9f}",
                "" if p is None else f"{p.alt_m:.3f}",
                _m(r.fix.error_m) if p is not None else "",
                _m(r.fix.residual_m) if p is not None else "",
                r.fix.samples,
                r.unused_samples,
                len(r.fix.hovers),
                r.fix.status,
            ]
        )
    return buf.getvalue()


def _num_or_none(value: float) -> float | None:
    return value if math.isfinite(value) else None


def render_fixes_geojson(results: Sequence[TargetResult]) -> str:
    """``fixes.geojson``: a FeatureCollection with one Point per located target."""
    features = []
    for r in results:
        if r.position is None:
            continue
        features.append(
            {
                "type": "Feature",
                "geometry": {
                    "type": "Point",
                    "coordinates": [
                        round(r.position.lon_deg, 9),
                        round(r.position.lat_deg, 9),
                    ],
                },
                "properties": {
                    "kind": "fix",
                    "name": r.name,
                    "beacon": r.beacon,
                    "alt_m": round(r.position.alt_m, 3),
                    "error_m": _num_or_none(round(r.fix.error_m, 3)),
                    "residual_m": _num_or_none(round(r.fix.residual_m, 3)),
                    "samples": r.fix.samples,
                    "status": r.fix.status,
                },
            }
        )
    doc = {"type": "FeatureCollection", "features": features}
    return json.dumps(doc, indent=2, allow_nan=False) + "\n"


def render_fixes(result: LocateResult) -> dict[str, bytes]:
    """``{file name: bytes}`` of :data:`FIXES_FILES`, rendered in memory."""
    record, targets = result.record, result.targets
    csv_name, geojson_name, png_name = FIXES_FILES
    return {
        csv_name: render_fixes_csv(targets).encode("utf-8"),
        geojson_name: render_fixes_geojson(targets).encode("utf-8"),
        png_name: render_png(
            fixes_scene(
                record.plan,
                [(r.name, r.position, r.fix.error_m) for r in targets],
                truth=result.truth,
                timing=record.timing,
            )
        ),
    }


def write_fixes(out: Path, result: LocateResult) -> tuple[Path, ...]:
    """Write :data:`FIXES_FILES` into ``out`` atomically (all rendered
    first); the paths, in that order."""
    files = {out / name: data for name, data in render_fixes(result).items()}
    atomic_write_files(files)
    return tuple(files)


def truth_errors_m(
    results: Sequence[TargetResult],
    world: World,
    home: GeoPoint,
    *,
    frame: LocalFrame | None = None,
) -> dict[str, float]:
    """Horizontal distance (m) from each located target to its true beacon
    (in ``frame``, default the ENU frame of ``home``)."""
    frame = LocalFrame(home) if frame is None else frame
    truth = {b.number: b.position for b in world.beacons}
    out: dict[str, float] = {}
    for r in results:
        true = truth.get(r.beacon)
        if r.position is None or true is None:
            continue
        a = frame.point_to_enu(r.position)
        b = frame.point_to_enu(true)
        out[r.name] = float(np.hypot(a[0] - b[0], a[1] - b[1]))
    return out


def truth_table(
    results: Sequence[TargetResult],
    world: World,
    home: GeoPoint,
    *,
    frame: LocalFrame | None = None,
) -> str:
    """Error per target against world.json, then mean and max (text table)."""
    errors = truth_errors_m(results, world, home, frame=frame)
    # In a noise-free world the estimate is 0 m by construction: there is no
    # 1-sigma claim to check, so say so instead of printing "no" 60 times.
    noisy = (
        world.shadowing_sigma_db > 0
        or world.quantization_db is not None
        or world.realistic
    )
    lines = [f"{'target':<12} {'error m':>9} {'estimate m':>10} {'covered':>7}"]
    covered = 0
    for r in results:
        if r.name not in errors:
            lines.append(f"{r.name:<12} {'-':>9} {'-':>10} {r.fix.status:>7}")
            continue
        e = errors[r.name]
        inside = math.isfinite(r.fix.error_m) and e <= r.fix.error_m
        covered += inside
        lines.append(
            f"{r.name:<12} {e:>9.3f} {_m(r.fix.error_m) or '-':>10} "
            f"{('yes' if inside else 'no') if noisy else 'n/a':>7}"
        )
    if errors:
        vals = list(errors.values())
        lines.append(
            f"located {len(vals)}/{len(results)}: mean error "
            f"{sum(vals) / len(vals):.3f} m, max {max(vals):.3f} m, "
            + (
                f"estimate covers {covered}/{len(vals)}"
                if noisy
                else "noise-free world (no error estimate to check)"
            )
        )
    else:
        lines.append(f"located 0/{len(results)}")
    return "\n".join(lines)


def fix_table(results: Sequence[TargetResult]) -> str:
    """The fixes as a text table: position, error, residual, samples, status."""
    lines = [
        f"{'target':<12} {'lat':>13} {'lon':>13} {'error m':>9} "
        f"{'resid m':>8} {'samples':>7}  status"
    ]
    for r in results:
        p = r.position
        lat = "-" if p is None else f"{p.lat_deg:.8f}"
        lon = "-" if p is None else f"{p.lon_deg:.8f}"
        err = (_m(r.fix.error_m) or "-") if p is not None else "-"
        res = (_m(r.fix.residual_m) or "-") if p is not None else "-"
        lines.append(
            f"{r.name:<12} {lat:>13} {lon:>13} {err:>9} {res:>8} "
            f"{r.fix.samples:>7}  {r.fix.status}"
            + (f" ({r.fix.detail})" if r.fix.detail else "")
        )
    return "\n".join(lines)
