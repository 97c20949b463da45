"""``gcs calibrate OUT [OUT ...]``: fit the energy model to flown flights.

Reads each ``OUT/plan.json`` and ``OUT/flight.tlog`` (:mod:`gcs.flight_log`),
fits e_mo, e_p, vertical_j_per_m and e_eta by flight phase
(:mod:`planner.calibration`), prints per vehicle the planned energy (the
plan's model), the measured one, the fitted model's prediction for the same
plan and its error, then the fitted constants. Writes, atomically and only
when everything rendered:

- a ``mission.toml`` (``--out``, default ``FIRST_OUT/mission.toml``) with
  the keys ``gcs plan --config`` reads: ``e-mo``, ``e-p``, ``e-eta``,
  ``vertical-j-per-m``, ``hover-s``; an existing file keeps its other
  settings (its comments are not kept);
- ``OUT/calibration.md`` in every OUT: the same table, constants and notes.

Exit 0 on success, 2 on bad input (a missing or corrupt file, a log without
BATTERY_STATUS, a flight that never took off or did not land).
"""

from __future__ import annotations

import argparse
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from gcs.atomic import atomic_write_files
from gcs.errors import UsageError
from gcs.flight_log import FlightLog, read_flight_records
from gcs.params import config_text, read_config
from planner.calibration import Calibration, fit_energy_model
from planner.errors import InvalidScenarioError

__all__ = ["ENERGY_KEYS", "calibration_table", "register", "run"]

ENERGY_KEYS = ("e-mo", "e-p", "e-eta", "vertical-j-per-m", "hover-s")
"""The mission.toml keys a calibration writes (gcs.params flag names)."""

_DESCRIPTION = """\
Fit the planner's energy model to flown flights, so the next plan predicts
what the vehicles really use.

The model: a vehicle's energy = e_mo x horizontal length of its closed tour
+ e_p x measurements + vertical-j-per-m x 2 x altitude (the paper's eqs. 3-5
plus the takeoff climb and the descent home, which they leave out). A
multirotor draws about constant power in the air, so each constant is fitted
from its own flight phase: the telemetry is cut into climb (and time armed
on the ground), travel between waypoints, hovers within 5 m of a
measurement waypoint and the descent after the return home; e_mo = travel
energy / travel metres, e_p = the hover energy per measurement scaled to
hover-s, vertical-j-per-m = climb + descent energy / metres climbed and
descended, e-eta = the battery capacity (BATT_CAPACITY x mean voltage when
the log has it, else consumed / used fraction once 10 % is used). Several
OUT folders and all their vehicles are pooled.

What the fit needs, per OUT: plan.json (the plan that was flown) and
flight.tlog with the whole flight, takeoff to landing, of each vehicle:
GLOBAL_POSITION_INT, BATTERY_STATUS (energy_consumed), MISSION_CURRENT
('gcs fly' logs all of it). Vehicles that sent nothing are skipped.

Then plan with: gcs plan CSV --config mission.toml. Exit 0 on success, 2 on
bad input; nothing is written unless every flight could be used."""


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "calibrate",
        help="fit the energy model (e_mo, e_p, climb, battery) to flown flights",
        description=_DESCRIPTION,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument(
        "outs",
        nargs="+",
        type=Path,
        metavar="OUT",
        help="a flight's folder: plan.json and flight.tlog",
    )
    p.add_argument(
        "--out",
        type=Path,
        default=None,
        metavar="TOML",
        help="mission.toml to write (default FIRST_OUT/mission.toml); an existing "
        "file keeps its other settings",
    )
    p.add_argument(
        "--hover-s",
        type=float,
        default=None,
        metavar="S",
        help="hover time per measurement e_p is fitted for (default: the first "
        "plan's hover-s)",
    )
    p.set_defaults(func=run)


def _kj(value_j: float) -> str:
    return f"{value_j / 1000:.1f}"


def calibration_table(cal: Calibration) -> str:
    """Per-vehicle planned / measured / predicted energy, then the constants."""
    head = (
        f"{'flight':<24} {'sysid':>5} {'planned kJ':>10} {'measured kJ':>11} "
        f"{'predicted kJ':>12} {'error %':>8} {'plan err %':>10}"
    )
    rows = [head, "-" * len(head)]
    for v in cal.vehicles:
        flight = v.label.rsplit(" sysid ", 1)[0]
        if len(flight) > 24:
            flight = "..." + flight[-21:]
        rows.append(
            f"{flight:<24} {v.sysid:>5} {_kj(v.planned_j):>10} "
            f"{_kj(v.measured_j):>11} {_kj(v.predicted_j):>12} "
            f"{v.error_pct:>+8.1f} {v.planned_error_pct:>+10.1f}"
        )
    m = cal.model
    ph = [v.phases for v in cal.vehicles]
    travel_m = sum(p.travel_m for p in ph)
    vertical_m = sum(p.vertical_m for p in ph)
    hovers = sum(p.hovers for p in ph)
    if cal.hover_power_w is not None and cal.stop_overhead_j is not None:
        hover_note = (
            f"hover {cal.hover_s:g} s at {cal.hover_power_w:.0f} W "
            f"{'+' if cal.stop_overhead_j >= 0 else '-'} "
            f"{abs(cal.stop_overhead_j):.0f} J per stop; {hovers} hovers"
        )
    else:
        hover_note = f"{hovers} hovers"
    rows += [
        "",
        f"fitted model ({len(cal.vehicles)} vehicle flights):",
        f"  e-mo              {m.move_j_per_m:10.2f} J/m   "
        f"(travel {sum(p.travel_j for p in ph) / 1000:.1f} kJ over "
        f"{travel_m / 1000:.2f} km)",
        f"  e-p               {m.measure_j:10.1f} J     ({hover_note})",
        f"  vertical-j-per-m  {m.vertical_j_per_m:10.2f} J/m   "
        f"(climb, descent and ground {sum(p.vertical_j for p in ph) / 1000:.1f} kJ"
        f" over {vertical_m:.0f} m)",
        f"  e-eta             {m.budget_j:10.0f} J     ({cal.budget_source})",
        f"residual: rms {cal.rms_error_pct:.1f} %, max {cal.max_abs_error_pct:.1f} %, "
        f"rms {cal.residual_rms_j / 1000:.2f} kJ",
    ]
    rows += [f"note: {n}" for n in cal.notes]
    return "\n".join(rows) + "\n"


def _report_md(cal: Calibration, logs: Sequence[FlightLog], toml: Path) -> str:
    sources = "\n".join(
        f"- `{log.flight_plan.path}` + `{log.tlog}`"
        + (
            f" (sysids {', '.join(map(str, log.silent))} sent nothing: skipped)"
            if log.silent
            else ""
        )
        for log in logs
    )
    return (
        "# Energy calibration\n\n"
        "Fitted by `gcs calibrate` from:\n\n"
        f"{sources}\n\n"
        "Model: e_mo x closed horizontal tour + e_p x measurements + "
        "vertical-j-per-m x 2 x altitude (paper eqs. 3-5 plus the sortie's climb "
        "and descent), each constant fitted from its own flight phase "
        "(`planner.calibration`). *planned* is the plan's own model, *predicted* "
        "the fitted one on the same plan, *error* against *measured* "
        "(BATTERY_STATUS energy_consumed from the first to the last sample).\n\n"
        "```\n"
        f"{calibration_table(cal)}"
        "```\n\n"
        f"Written to `{toml}`; plan with `gcs plan CSV --config {toml}`.\n"
    )


def run(args: argparse.Namespace) -> int:
    logs = [read_flight_records(out) for out in args.outs]
    first = logs[0].flight_plan.plan.params
    hover_s = first.hover_s if args.hover_s is None else float(args.hover_s)
    records = [r for log in logs for r in log.records]
    try:
        cal = fit_energy_model(records, hover_s=hover_s, prior=first.energy)
    except InvalidScenarioError as err:
        raise UsageError(str(err)) from None
    toml = (
        args.out
        if args.out is not None
        else logs[0].flight_plan.path.parent / ("mission.toml")
    )
    settings: dict[str, Any] = {}
    if toml.exists():
        settings = read_config(toml)  # keep the other settings of the file
    m = cal.model
    fitted: dict[str, float] = {
        "e-mo": m.move_j_per_m,
        "e-p": m.measure_j,
        "e-eta": m.budget_j,
        "vertical-j-per-m": m.vertical_j_per_m,
        "hover-s": cal.hover_s,
    }
    settings = {k: v for k, v in settings.items() if k not in fitted} | fitted
    flights = ", ".join(str(o) for o in args.outs)
    text = config_text(
        settings,
        header=f"energy model fitted by 'gcs calibrate {flights}'\n"
        "use: gcs plan CSV --config THIS_FILE",
    )
    files = {toml: text.encode("utf-8")}
    report = _report_md(cal, logs, toml).encode("utf-8")
    for log in logs:
        files[log.flight_plan.path.parent / "calibration.md"] = report
    table = calibration_table(cal)
    atomic_write_files(files)
    print(table, end="")
    for log in logs:
        for s in log.silent:
            print(f"note: {log.tlog}: sysid {s} sent nothing; skipped")
    print(f"wrote {toml}; plan with: gcs plan CSV --config {toml}")
    return 0
