#!/usr/bin/env python3
"""Benchmark: localization accuracy against the simulator's radio, and its bound.

For each world seed, the planned measurement geometry of a scenario (default
``missions/area.csv``, 12 UAVs, the default plan) is "flown" through the
simulator's own radio model (:class:`sitl.radio.RadioChannel`, the code the
embedded simulator samples with: fields, per-beacon deviations, fading,
rounding, sensitivity): 10 samples per hover (2 s at 5 Hz), at the exact
hover positions, true beacons moved ``--offset-m`` from the CSV. Every target
is then located (:func:`planner.localize.locate`) and compared with the truth
and with its Cramér-Rao bound (:func:`planner.crlb.crlb`, at the true
position, for the geometry flown, under the world's true statistical model).

Cases (one row each):

- ``realistic`` world, the estimator matched to it (correlated shadowing,
  P0 and exponent estimated: ``LocalizeParams(model=...)``);
- ``realistic`` world, the i.i.d. estimator (sigma pooled from the scatter
  inside the hovers, the quantization floor): what `gcs locate` did before;
- an ``i.i.d.`` world (3 dB of independent shadowing per sample, the old
  simulator), the i.i.d. estimator.

Reported per case: RMSE of the horizontal error, the RMS bound
``sqrt(mean trace CRLB)``, their ratio, the mean error and mean 68 % bound
radius, and the 1-sigma coverage (how often the error is inside the fix's own
``error_m``). Writes ``docs/bench/radio.csv``, ``docs/bench/radio.md`` (the
section ``bench/report.py`` puts into ``docs/benchmarks.md``) and
``docs/img/radio_crlb.png``, then regenerates ``docs/benchmarks.md``.

It lives in ``scripts/`` because it drives ``sitl`` and ``planner`` together:
the ``bench`` package may not import ``sitl`` (import contracts).

Usage::

    .venv/bin/python scripts/bench_radio.py [--seeds 10] [--offset-m 30]
"""

from __future__ import annotations

import argparse
import csv
import io
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, replace
from datetime import UTC, datetime
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from bench.files import replace_text
from planner.crlb import RadioModel, crlb
from planner.io import read_scenario
from planner.localize import (
    COVERAGE_1SIGMA,
    Hover,
    LocalizeParams,
    locate,
    pooled_sigma_db,
)
from planner.solve import plan as plan_scenario
from planner.types import FloatArray, Plan, PlanParams, World
from planner.world import radio_preset, with_radio, world_from_scenario
from sitl.radio import RadioChannel

ROOT = Path(__file__).resolve().parent.parent
SAMPLES_PER_HOVER = 10
"""2 s hover (PlanParams.hover_s) at the payload's 5 Hz (sitl.vehicle)."""
ACCEPT_RATIO = 0.15
ACCEPT_COVERAGE = (0.63, 0.73)


@dataclass(frozen=True, slots=True)
class TargetOutcome:
    """One target of one seed: its error, its bound, and the fix's own claim."""

    seed: int
    target: str
    error_m: float
    error_xy: tuple[float, float]
    estimate_m: float
    crlb_trace_m2: float
    crlb_radius_m: float


@dataclass(frozen=True, slots=True)
class Case:
    name: str
    world: str
    estimator: str
    radio: str
    shadowing_db: float | None = None
    overrides: tuple[tuple[str, float], ...] = ()
    foreign: bool = True


CASES = (
    Case(
        "realistic, matched ML",
        "realistic",
        "correlated ML, P0 and exponent estimated",
        "realistic",
    ),
    Case(
        "realistic, i.i.d. estimator",
        "realistic",
        "i.i.d. (before): pooled sigma / n",
        "realistic",
    ),
    Case(
        "i.i.d. 3 dB, i.i.d. estimator",
        "i.i.d. 3 dB per sample",
        "i.i.d. (before): pooled sigma / n",
        "exact",
        3.0,
    ),
)
_MATCHED = "correlated ML, P0 and exponent estimated"
SENSITIVITY = (
    Case(
        "own three hovers only",
        "realistic",
        "correlated ML, without the other targets' hovers",
        "realistic",
        foreign=False,
    ),
    Case(
        "-95 dBm receiver",
        "realistic, a BLE-class -95 dBm floor",
        _MATCHED,
        "realistic",
        overrides=(("sensitivity_dbm", -95.0),),
    ),
    Case(
        "beacons calibrated",
        "realistic, P0 and exponent exact",
        _MATCHED,
        "realistic",
        overrides=(("p0_sigma_db", 0.0), ("exponent_sigma", 0.0)),
    ),
    Case(
        "exponent exact",
        "realistic, exponent exact",
        _MATCHED,
        "realistic",
        overrides=(("exponent_sigma", 0.0),),
    ),
    Case(
        "0.5 dB shadowing",
        "realistic, shadowing 0.5 dB",
        _MATCHED,
        "realistic",
        0.5,
    ),
    Case(
        "0.5 dB shadowing, calibrated",
        "realistic, shadowing 0.5 dB, P0 and exponent exact",
        _MATCHED,
        "realistic",
        0.5,
        (("p0_sigma_db", 0.0), ("exponent_sigma", 0.0)),
    ),
    Case(
        "2 dB shadowing",
        "realistic, shadowing 2 dB",
        _MATCHED,
        "realistic",
        2.0,
    ),
)


def hover_geometry(plan: Plan) -> dict[int, list[tuple[int, int, FloatArray]]]:
    """target index -> [(sysid, anchor, receiver ENU (3,))] of the plan."""
    out: dict[int, list[tuple[int, int, FloatArray]]] = {}
    for route in plan.routes:
        for t, k in route.visits:
            out.setdefault(t, []).append((route.sysid, k, plan.anchors_enu[t, k]))
    return out


def fly(
    plan: Plan,
    world: World,
    geometry: dict[int, list[tuple[int, int, FloatArray]]],
    *,
    foreign: RadioModel | None = None,
) -> tuple[dict[int, list[Hover]], dict[int, FloatArray]]:
    """Every hover's samples through the simulator's radio, and the true ENU.

    A target's hovers are its own three and, with ``foreign`` (the matched
    estimator's model), every other hover of the plan that heard its beacon
    (within the world's range) with a mean clear of the sensitivity floor
    (``RadioModel.usable_mean``), as ``gcs locate`` uses them (anchor 1000 +
    an index, as ``gcs.localization.FOREIGN_ANCHOR``)."""
    frame = plan.frame
    home = world.home
    channels = {
        r.sysid: RadioChannel.from_world(world, sysid=r.sysid) for r in plan.routes
    }
    truth: dict[int, FloatArray] = {}
    hovers: dict[int, list[Hover]] = {}
    by_number = {b.number: b for b in world.beacons}
    every = [
        (t, sysid, k, pos) for t, visits in geometry.items() for sysid, k, pos in visits
    ]
    for i, t in enumerate(plan.scenario.targets):
        b = by_number[t.beacon].position
        enu = np.asarray(
            frame.to_enu([b.lat_deg, b.lon_deg, home.alt_m + b.alt_m]),
            dtype=np.float64,
        ).reshape(3)
        truth[i] = enu
        for n, (owner, sysid, k, pos) in enumerate(every):
            if owner != i and foreign is None:
                continue
            off = pos - enu
            if math.hypot(*off) > world.range_m:
                continue
            values = [
                channels[sysid].measure_dbm(t.beacon, (off[0], off[1], off[2]))
                for _ in range(SAMPLES_PER_HOVER)
            ]
            got = np.array([v for v in values if v is not None], dtype=np.float64)
            if not got.size:
                continue
            if owner != i and (
                foreign is None or not foreign.usable_mean(float(np.mean(got)))
            ):
                continue
            hovers.setdefault(i, []).append(
                Hover(
                    sysid=sysid,
                    anchor=k if owner == i else 1000 + n,
                    receivers_enu=np.tile(pos, (got.size, 1)),
                    rssi_dbm=got,
                )
            )
    return hovers, truth


def run_case(
    case: Case, plan: Plan, seeds: Sequence[int], offset_m: float
) -> list[TargetOutcome]:
    geometry = hover_geometry(plan)
    out: list[TargetOutcome] = []
    for seed in seeds:
        world = replace(
            with_radio(
                world_from_scenario(plan.scenario, displacement_m=offset_m, seed=seed),
                case.radio,
                shadowing_sigma_db=case.shadowing_db,
            ),
            **dict(case.overrides),
        )
        truth_model = RadioModel.from_world(world)
        matched = case.estimator.startswith("correlated")
        hovers, truth = fly(
            plan,
            world,
            geometry,
            foreign=truth_model if matched and case.foreign else None,
        )
        if matched:
            params = LocalizeParams(radio=world.radio, model=truth_model)
        else:
            pooled = pooled_sigma_db(h for hs in hovers.values() for h in hs)
            floor = (
                0.0
                if world.quantization_db is None
                else world.quantization_db / math.sqrt(12.0)
            )
            params = LocalizeParams(
                radio=world.radio,
                sigma_db=math.nan if pooled is None else pooled,
                floor_db=floor,
            )
        for i, t in enumerate(plan.scenario.targets):
            hs = hovers.get(i, [])
            x = truth[i]
            fix = locate(hs, params=params, ground_z_m=float(x[2]))
            recv = np.array([h.receivers_enu[0] for h in hs]).reshape(-1, 3)
            n = np.array([h.rssi_dbm.size for h in hs], dtype=np.float64)
            bound = crlb(x, recv, n, truth_model)
            if fix.status != "ok" or fix.position_enu is None:
                err_xy = (math.nan, math.nan)
            else:
                err_xy = (
                    float(fix.position_enu[0] - x[0]),
                    float(fix.position_enu[1] - x[1]),
                )
            out.append(
                TargetOutcome(
                    seed=seed,
                    target=t.name,
                    error_m=math.hypot(*err_xy),
                    error_xy=err_xy,
                    estimate_m=fix.error_m,
                    crlb_trace_m2=float(np.trace(bound.covariance_xy_m2)),
                    crlb_radius_m=bound.error_m,
                )
            )
    return out


@dataclass(frozen=True, slots=True)
class Summary:
    targets: int
    located: int
    rmse_m: float
    crlb_rms_m: float
    ratio: float
    mean_error_m: float
    mean_crlb_radius_m: float
    coverage: float


def summarise(rows: Sequence[TargetOutcome]) -> Summary:
    ok = [r for r in rows if math.isfinite(r.error_m)]
    err2 = np.array([r.error_m**2 for r in ok])
    rmse = math.sqrt(float(np.mean(err2))) if ok else math.nan
    bound = math.sqrt(float(np.mean([r.crlb_trace_m2 for r in ok]))) if ok else math.nan
    covered = [r.error_m <= r.estimate_m for r in ok if math.isfinite(r.estimate_m)]
    return Summary(
        targets=len(rows),
        located=len(ok),
        rmse_m=rmse,
        crlb_rms_m=bound,
        ratio=rmse / bound if bound > 0 else math.nan,
        mean_error_m=float(np.mean([r.error_m for r in ok])) if ok else math.nan,
        mean_crlb_radius_m=float(np.mean([r.crlb_radius_m for r in ok]))
        if ok
        else math.nan,
        coverage=float(np.mean(covered)) if covered else math.nan,
    )


def holds(s: Summary) -> tuple[bool, bool]:
    """(RMSE within 15 % of the RMS bound, coverage 68 +- 5 %)."""
    return (
        abs(s.ratio - 1.0) <= ACCEPT_RATIO,
        ACCEPT_COVERAGE[0] <= s.coverage <= ACCEPT_COVERAGE[1],
    )


def render_csv(results: dict[str, list[TargetOutcome]]) -> str:
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(
        ["case", "seed", "target", "error_m", "estimate_m", "crlb_rms_m", "crlb_m"]
    )
    for case in CASES:
        name, rows = case.name, results[case.name]
        for r in rows:
            w.writerow(
                [
                    name,
                    r.seed,
                    r.target,
                    f"{r.error_m:.3f}",
                    f"{r.estimate_m:.3f}",
                    f"{math.sqrt(r.crlb_trace_m2):.3f}",
                    f"{r.crlb_radius_m:.3f}",
                ]
            )
    return buf.getvalue()


def render_md(
    summaries: dict[str, Summary], command: str, wall_s: float, plan: Plan
) -> str:
    preset = radio_preset("realistic")
    lines = [
        "## Localization accuracy: a realistic radio and its Cramér-Rao bound",
        "",
        f"Command: `{command}` ({wall_s:.0f} s wall, "
        f"{datetime.now(UTC):%Y-%m-%d %H:%M} UTC). The planned geometry of "
        f"`missions/area.csv` ({len(plan.scenario.targets)} targets, "
        f"{len(plan.routes)} UAVs, anchor radius {plan.params.anchor_radius_m:.0f} m, "
        f"altitude {plan.params.altitude_m:.0f} m, {SAMPLES_PER_HOVER} samples per "
        "hover) flown through the simulator's radio model (`sitl.radio`) for "
        "every world seed, the true beacons moved 30 m from the CSV; each target "
        "located by `planner.localize` and bounded by `planner.crlb.crlb` at its "
        "true position under the world's model. The `realistic` preset "
        "(`--radio realistic`): "
        + ", ".join(f"{k} = {getattr(preset, k)}" for k in preset.__slots__)
        + ".",
        "",
        "RMSE: horizontal, over the located targets; bound: `sqrt(mean trace CRLB)`, "
        "the RMS error an efficient unbiased estimator would reach; coverage: the "
        "fraction of targets whose error is inside the fix's own 1-sigma "
        f"`error_m` (ideal {COVERAGE_1SIGMA:.1%}). Acceptance: RMSE within 15 % of "
        "the bound and coverage 68 +- 5 %, for the matched estimator on the "
        "realistic radio. Each row's bound is that of the hovers its estimator "
        "uses (the i.i.d. estimator uses only a target's own three).",
        "",
        "| case | world | estimator | targets | located | RMSE m | bound m | "
        "RMSE / bound | mean error m | mean 68 % bound m | 1-sigma coverage | "
        "within 15 % | coverage 68 +- 5 % |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for case in CASES:
        s = summaries[case.name]
        ok_ratio, ok_cov = holds(s)
        lines.append(
            f"| {case.name} | {case.world} | {case.estimator} | {s.targets} | "
            f"{s.located} | {s.rmse_m:.1f} | {s.crlb_rms_m:.1f} | {s.ratio:.3f} | "
            f"{s.mean_error_m:.1f} | {s.mean_crlb_radius_m:.1f} | {s.coverage:.1%} | "
            f"{'yes' if ok_ratio else 'no'} | {'yes' if ok_cov else 'no'} |"
        )
    lines += [
        "",
        "Where the bound is reached: the matched estimator on the realistic radio "
        "with one thing changed (same geometry and seeds).",
        "",
        "| variant | world | RMSE m | bound m | RMSE / bound | 1-sigma coverage | "
        "within 15 % |",
        "|---|---|---|---|---|---|---|",
    ]
    for case in SENSITIVITY:
        s = summaries[case.name]
        ok_ratio, _ = holds(s)
        lines.append(
            f"| {case.name} | {case.world} | {s.rmse_m:.1f} | {s.crlb_rms_m:.1f} | "
            f"{s.ratio:.3f} | {s.coverage:.1%} | {'yes' if ok_ratio else 'no'} |"
        )
    lines += [
        "",
        "![error against bound](img/radio_crlb.png)",
        "",
        "Reading it: under the realistic radio the shadowing belongs to the place, "
        "so the 10 samples of a hover share it and averaging them removes only the "
        "fading; the i.i.d. estimator divides the shadowing by n as well and claims "
        "an error far too small (its coverage collapses). The matched estimator "
        "also uses the beacon's samples heard while hovering for *other* targets "
        "(each one more position, at another distance; those clear of the "
        "sensitivity floor): they average the shadowing and, above all, let it "
        "estimate the beacon's P0 and exponent. With only a target's own three "
        "hovers, or a -95 dBm receiver that hears few others, those offsets are "
        "not identifiable beyond their priors, the likelihood has a second basin "
        "and the RMSE stays well above the bound (rows above); with calibrated "
        "beacons three hovers reach it. Three hovers 100 m from the target at "
        "100 m altitude see nearly independent shadowing, so more samples per "
        "hover do not help; more distinct positions do "
        "(`gcs plan` prints each target's predicted 1-sigma).",
        "",
    ]
    return "\n".join(lines)


def render_png(results: dict[str, list[TargetOutcome]], path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4.5))
    colors = ["tab:blue", "tab:red", "tab:gray"]
    for case, color in zip(CASES, colors, strict=True):
        rows = [r for r in results[case.name] if math.isfinite(r.error_m)]
        crlb_m = np.array([math.sqrt(r.crlb_trace_m2) for r in rows])
        err = np.array([r.error_m for r in rows])
        axes[0].scatter(crlb_m, err, s=6, alpha=0.5, color=color, label=case.name)
        ratio = np.array([r.error_m / r.estimate_m for r in rows if r.estimate_m > 0])
        xs = np.sort(ratio)
        axes[1].plot(
            xs, np.arange(1, xs.size + 1) / xs.size, color=color, label=case.name
        )
    top = float(axes[0].get_xlim()[1])
    axes[0].plot([0, top], [0, top], "k--", lw=1, label="error = bound")
    axes[0].set_xlabel("per-target bound sqrt(trace CRLB), m")
    axes[0].set_ylabel("actual horizontal error, m")
    axes[0].legend(fontsize=8)
    axes[0].set_title("error against the Cramér-Rao bound")
    axes[1].axvline(1.0, color="k", lw=1)
    axes[1].axhline(COVERAGE_1SIGMA, color="k", lw=1, ls=":")
    axes[1].set_xscale("log")
    axes[1].set_xlabel("error / claimed 1-sigma radius (error_m)")
    axes[1].set_ylabel("fraction of targets")
    axes[1].set_title("coverage of the claimed 1-sigma (68 % at 1)")
    axes[1].legend(fontsize=8)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n", 1)[0])
    ap.add_argument("--seeds", type=int, default=10, help="world seeds (default 10)")
    ap.add_argument("--offset-m", type=float, default=30.0)
    ap.add_argument("--scenario", type=Path, default=ROOT / "missions" / "area.csv")
    ap.add_argument("--uavs", type=int, default=12)
    ap.add_argument("--docs", type=Path, default=ROOT / "docs")
    ap.add_argument(
        "--no-docs", action="store_true", help="print the table, write nothing"
    )
    args = ap.parse_args(argv)
    start = time.perf_counter()
    scenario = read_scenario(args.scenario.read_bytes(), source=str(args.scenario))
    plan = plan_scenario(scenario, replace(PlanParams(), n_uavs=args.uavs), seed=0)
    seeds = range(args.seeds)
    results = {
        c.name: run_case(c, plan, seeds, args.offset_m) for c in CASES + SENSITIVITY
    }
    summaries = {name: summarise(rows) for name, rows in results.items()}
    wall = time.perf_counter() - start
    command = "python scripts/bench_radio.py" + (
        f" --seeds {args.seeds}" if args.seeds != 10 else ""
    )
    md = render_md(summaries, command, wall, plan)
    print(md)
    if not args.no_docs:
        bench_dir = args.docs / "bench"
        replace_text(bench_dir / "radio.csv", render_csv(results))
        replace_text(bench_dir / "radio.md", md)
        render_png(results, args.docs / "img" / "radio_crlb.png")
        from bench.report import write_markdown

        write_markdown(bench_dir, args.docs / "benchmarks.md")
    main_ok = holds(summaries[CASES[0].name])
    return 0 if all(main_ok) else 1


if __name__ == "__main__":
    sys.exit(main())
