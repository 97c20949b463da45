"""``gcs calibrate OUT [OUT ...]``: fit the energy model to flown flights.

Reads each ``OUT/plan.json`` and ``OUT/flight.tlog`` (:mod:`gcs.flight_log`, :mod:`gcs.energy_calibration`),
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
from pathlib import Path
from typing import Any

from gcs.atomic import atomic_write_files
from gcs.energy_calibration import calibrate_flights

__all__ = ["register", "run"]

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


def run(args: argparse.Namespace) -> int:
    done = calibrate_flights(args.outs, hover_s=args.hover_s, toml=args.out)
    table = done.table
    atomic_write_files(done.files)
    print(table, end="")
    for log in done.logs:
        for s in log.silent:
            print(f"note: {log.tlog}: sysid {s} sent nothing; skipped")
    print(f"wrote {done.toml}; plan with: gcs plan CSV --config {done.toml}")
    return 0
