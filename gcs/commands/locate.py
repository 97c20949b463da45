"""``gcs locate OUT_DIR``: trilaterate every target from the flight's RSSI samples.

Inputs: ``OUT_DIR/plan.json`` (scenario, home, waypoint map) and the samples,
from ``OUT_DIR/measurements.jsonl`` (:mod:`gcs.journal`) or, with ``--tlog``,
from any MAVLink telemetry log that carries the ``RSSI<N>``
NAMED_VALUE_FLOAT convention (:mod:`gcs.tlog_samples`). Outputs, written
atomically:

- ``OUT_DIR/fixes.csv``: ``name, beacon, lat_deg, lon_deg, alt_m`` (metres
  above home, like the targets CSV), ``error_m`` (68.27 % horizontal error
  radius from the covariance), ``residual_m`` (RMS range misfit),
  ``samples`` (RSSI samples used: this beacon's, inside its hovers),
  ``unused_samples`` (this beacon's samples outside its three hovers: kept
  in the journal, not used), ``hovers`` and ``status``;
- ``OUT_DIR/fixes.geojson``: one Point per located target (RFC 7946);
- ``OUT_DIR/fixes.png``: the plan map with the fixes (and the true
  positions and an error inset when ``world.json`` is known;
  :mod:`gcs.fixes_map`).

Localization (:mod:`planner.localize`) works in the ENU frame of the plan's
home. Each target's samples are grouped per (vehicle, anchor) hover and the
target's height is taken as known (its CSV ``alt`` above home; Fig. 3: the
targets are on the ground) unless ``--free-altitude``. The radio model is
world.json's when known, else the flags (defaults: eq. 1 with P0 -40 dBm at
1 m, exponent 2). The shadowing sigma is ``--sigma-db`` or, by default,
estimated from the scatter inside all hovers.

With ``world.json`` (``--world`` or in OUT_DIR) a truth table follows: error
per target, mean and max. Exit 0 when every target is located, 1 if some
could not be, 2 on bad input.
"""

from __future__ import annotations

import argparse
import csv
import io
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from gcs.atomic import atomic_write_files
from gcs.errors import UsageError
from gcs.fixes_map import render_fixes_png
from gcs.journal import Sample, read_journal
from gcs.tlog_samples import HoldPositions, WaypointMap, read_tlog_samples
from planner.errors import InvalidScenarioError
from planner.geo import LocalFrame
from planner.localize import Fix, Hover, LocalizeParams, locate, pooled_sigma_db
from planner.planfile import load_plan
from planner.types import GeoPoint, PathLossModel, Plan, Scenario, World
from planner.world import load_world

__all__ = [
    "FIXES_COLUMNS",
    "TargetResult",
    "locate_samples",
    "read_plan_inputs",
    "register",
    "render_fixes_csv",
    "render_fixes_geojson",
    "run",
    "truth_table",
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


# -- gcs locate ---------------------------------------------------------------


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "locate",
        help="trilaterate the targets from the flight's RSSI samples",
        description=(
            "Read OUT_DIR/plan.json and the RSSI samples (OUT_DIR/measurements.jsonl, "
            "or --tlog FILE: any MAVLink .tlog with RSSI<N> NAMED_VALUE_FLOATs), "
            "average each measurement hover in dBm, invert eq. 1 and trilaterate "
            "(eq. 2, root below the UAVs), and write OUT_DIR/fixes.csv, "
            "fixes.geojson and fixes.png (a map). With world.json (--world, or in OUT_DIR) also "
            "print the error against the truth. Exit 1 if some target could not "
            "be located, 2 on bad input."
        ),
    )
    p.add_argument(
        "out_dir", type=Path, metavar="OUT_DIR", help="folder with plan.json"
    )
    p.add_argument(
        "--tlog",
        type=Path,
        metavar="FILE",
        help="read the samples from this telemetry log instead of the journal",
    )
    p.add_argument(
        "--world",
        type=Path,
        metavar="FILE",
        help="ground truth for the comparison (default OUT_DIR/world.json if present)",
    )
    p.add_argument(
        "--sigma-db",
        type=float,
        metavar="S",
        help="shadowing sigma per sample in dB (default: estimated from the "
        "scatter inside the hovers)",
    )
    p.add_argument(
        "--free-altitude",
        action="store_true",
        help="solve the targets' height too (below the UAVs) instead of taking "
        "the CSV alt",
    )
    p.add_argument("--p0-dbm", type=float, help="eq. 1 P0 (default world's, or -40)")
    p.add_argument("--d0-m", type=float, help="eq. 1 d0 (default world's, or 1)")
    p.add_argument(
        "--exponent", type=float, help="eq. 1 exponent (default world's, or 2)"
    )
    p.set_defaults(func=run)


def _read_text(path: Path, what: str) -> str:
    try:
        return path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise UsageError(f"{path}: no such file{what}") from None
    except UnicodeDecodeError:
        raise UsageError(f"{path}: not UTF-8 text") from None
    except OSError as err:
        raise UsageError(f"{path}: cannot read ({err.strerror})") from None


def read_plan_inputs(path: Path) -> tuple[Plan, WaypointMap, HoldPositions]:
    """The plan, its waypoint map and the position of every measurement hold.

    The map is ``(sysid, seq) -> (target, target index, anchor)`` (plan.json
    ``missions.waypoint_map``); the holds ``(sysid, seq) -> (lat_deg,
    lon_deg, alt_m above home)`` come from the vehicles' visits.

    Raises
    ------
    UsageError, InvalidScenarioError
        Missing or bad ``plan.json``; the message names the file and field.
    """
    text = _read_text(path, "; run `gcs plan CSV --out DIR` first")
    plan = load_plan(text, source=str(path))
    doc = json.loads(text)
    missions = doc.get("missions") if isinstance(doc, dict) else None
    entries = missions.get("waypoint_map") if isinstance(missions, dict) else None
    if not isinstance(entries, list):
        raise InvalidScenarioError(
            "$.missions.waypoint_map: missing; regenerate the file with 'gcs plan'",
            source=str(path),
        )
    sc = plan.scenario
    m = len(sc.targets)
    wmap: dict[tuple[int, int], tuple[str, int, int]] = {}
    holds: dict[tuple[int, int], tuple[float, float, float]] = {}
    visits = {
        (r.sysid, t_idx, a_idx): k
        for r in plan.routes
        for k, (t_idx, a_idx) in enumerate(r.visits)
    }
    frame = LocalFrame(sc.home)
    for k, e in enumerate(entries):
        ok = isinstance(e, dict) and all(
            isinstance(e.get(f), int) and not isinstance(e.get(f), bool)
            for f in ("sysid", "seq", "target_index", "anchor")
        )
        if not ok or not 0 <= e["target_index"] < m or not 0 <= e["anchor"] < 3:
            raise InvalidScenarioError(
                f"$.missions.waypoint_map[{k}]: needs integer sysid, seq, "
                "target_index (< number of targets) and anchor (0..2)",
                source=str(path),
            )
        idx, anchor = e["target_index"], e["anchor"]
        wmap[(e["sysid"], e["seq"])] = (sc.targets[idx].name, idx, anchor)
        visit = visits.get((e["sysid"], idx, anchor))
        if visit is not None:
            wp = plan.route(e["sysid"]).waypoints_enu[visit]
            lat, lon, _h = (float(v) for v in frame.to_geodetic([wp[0], wp[1], 0.0]))
            holds[(e["sysid"], e["seq"])] = (lat, lon, float(wp[2]))
    return plan, wmap, holds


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


def locate_samples(
    scenario: Scenario,
    samples: Sequence[Sample],
    *,
    radio: PathLossModel = PathLossModel(),  # noqa: B008 - frozen, harmless
    sigma_db: float | None = None,
    floor_db: float = 0.0,
    free_altitude: bool = False,
) -> tuple[TargetResult, ...]:
    """Locate every target of ``scenario`` from journal samples.

    A sample counts for target ``i`` when it is a hover sample attributed to
    ``i`` (``hover`` and ``target_index == i``) *and* of that target's beacon;
    other samples of the beacon are counted as unused. Positions go to the
    ENU frame of home (sample height = home alt + ``alt_m``). ``sigma_db``
    None pools the within-hover scatter of all targets.
    """
    home = scenario.home
    frame = LocalFrame(home)
    by_target: dict[int, dict[tuple[int, int], list[Sample]]] = {}
    unused: dict[int, int] = {}
    index_of = {t.beacon: i for i, t in enumerate(scenario.targets)}
    for s in samples:
        i = index_of.get(s.beacon)
        if i is None:
            continue
        if s.hover and s.target_index == i and s.anchor is not None:
            by_target.setdefault(i, {}).setdefault((s.sysid, s.anchor), []).append(s)
        else:
            unused[i] = unused.get(i, 0) + 1
    hovers: dict[int, list[Hover]] = {}
    for i, groups in by_target.items():
        for (sysid, anchor), group in sorted(groups.items()):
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
    if sigma_db is None:
        pooled = pooled_sigma_db(h for hs in hovers.values() for h in hs)
        sigma_db = math.nan if pooled is None else pooled
    params = LocalizeParams(radio=radio, sigma_db=sigma_db, floor_db=floor_db)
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


def truth_errors_m(
    results: Sequence[TargetResult], world: World, home: GeoPoint
) -> dict[str, float]:
    """Horizontal distance (m) from each located target to its true beacon."""
    frame = LocalFrame(home)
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


def truth_table(results: Sequence[TargetResult], world: World, home: GeoPoint) -> str:
    """Error per target against world.json, then mean and max (text table)."""
    errors = truth_errors_m(results, world, home)
    # In a noise-free world the estimate is 0 m by construction: there is no
    # 1-sigma claim to check, so say so instead of printing "no" 60 times.
    noisy = world.shadowing_sigma_db > 0 or world.quantization_db is not None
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


def _fix_table(results: Sequence[TargetResult]) -> str:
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


def _load_world(path: Path) -> World:
    return load_world(_read_text(path, ""), source=str(path))


def _radio(args: argparse.Namespace, world: World | None) -> PathLossModel:
    base = world.radio if world is not None else PathLossModel()
    return PathLossModel(
        p0_dbm=base.p0_dbm if args.p0_dbm is None else args.p0_dbm,
        d0_m=base.d0_m if args.d0_m is None else args.d0_m,
        exponent=base.exponent if args.exponent is None else args.exponent,
    )


def run(args: argparse.Namespace) -> int:
    out: Path = args.out_dir
    plan, wmap, holds = read_plan_inputs(out / "plan.json")
    world_path: Path | None = args.world
    if world_path is None and (out / "world.json").is_file():
        world_path = out / "world.json"
    world = _load_world(world_path) if world_path is not None else None
    if args.sigma_db is not None and (
        not math.isfinite(args.sigma_db) or args.sigma_db < 0
    ):
        raise UsageError(f"--sigma-db must be >= 0, got {args.sigma_db}")
    samples: Sequence[Sample]
    if args.tlog is not None:
        log = read_tlog_samples(args.tlog, waypoint_map=wmap, hold_positions=holds)
        samples = log.samples
        print(
            f"{args.tlog}: {log.frames} frames, {len(samples)} RSSI samples"
            + (f", {log.duplicates} duplicates dropped" if log.duplicates else "")
            + (f", {log.bad_frames} bad frames" if log.bad_frames else "")
            + (f", {log.unlocated} without a position" if log.unlocated else "")
            + (", last record cut short" if log.truncated else ""),
            file=sys.stderr,
        )
    else:
        journal = read_journal(out / "measurements.jsonl")
        samples = journal.samples
        print(
            f"{out / 'measurements.jsonl'}: {len(samples)} samples"
            + (
                f", {journal.duplicates} duplicates dropped"
                if journal.duplicates
                else ""
            )
            + (", torn last line ignored" if journal.torn_tail else ""),
            file=sys.stderr,
        )
    floor = 0.0
    if world is not None and world.quantization_db is not None:
        floor = world.quantization_db / math.sqrt(12.0)
    try:
        results = locate_samples(
            plan.scenario,
            samples,
            radio=_radio(args, world),
            sigma_db=args.sigma_db,
            floor_db=floor,
            free_altitude=args.free_altitude,
        )
    except InvalidScenarioError as err:
        raise UsageError(f"cannot locate: {err}") from None
    truth = None
    if world is not None:
        numbers = {b.number: b.position for b in world.beacons}
        truth = {r.name: numbers[r.beacon] for r in results if r.beacon in numbers}
    atomic_write_files(
        {
            out / "fixes.csv": render_fixes_csv(results).encode("utf-8"),
            out / "fixes.geojson": render_fixes_geojson(results).encode("utf-8"),
            out / "fixes.png": render_fixes_png(
                plan,
                [(r.name, r.position, r.fix.error_m) for r in results],
                truth=truth,
            ),
        }
    )
    print(_fix_table(results))
    if world is not None:
        print()
        print(f"truth ({world_path}):")
        print(truth_table(results, world, plan.scenario.home))
    failed = [r.name for r in results if r.fix.status != "ok"]
    print(
        f"wrote {out / 'fixes.csv'}, {out / 'fixes.geojson'} and {out / 'fixes.png'}"
        + (f"; not located: {', '.join(failed)}" if failed else ""),
        file=sys.stderr,
    )
    return 1 if failed else 0
