"""Fit the energy model to flown flights and render what the fit found.

The library behind ``gcs calibrate``: each ``OUT/plan.json`` + ``OUT/flight.tlog``
becomes flight records (:mod:`gcs.flight_log`), :func:`planner.calibration.fit_energy_model`
fits e_mo, e_p, vertical_j_per_m and e_eta by flight phase, and
:func:`calibrate_flights` renders the ``mission.toml`` ``gcs plan --config``
reads and each flight's ``calibration.md``, in memory.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from gcs.errors import UsageError
from gcs.flight_log import FlightLog, read_flight_records
from gcs.params import config_text, read_config
from planner.calibration import Calibration, fit_energy_model
from planner.errors import InvalidScenarioError

__all__ = [
    "ENERGY_KEYS",
    "CalibrationRun",
    "calibrate_flights",
    "calibration_table",
]

ENERGY_KEYS = ("e-mo", "e-p", "e-eta", "vertical-j-per-m", "hover-s")
"""The mission.toml keys a calibration writes (gcs.params flag names)."""


@dataclass(frozen=True, slots=True, kw_only=True)
class CalibrationRun:
    """A fit, the flights it came from, and the files it renders (not written)."""

    calibration: Calibration
    logs: tuple[FlightLog, ...]
    toml: Path
    files: dict[Path, bytes]

    @property
    def table(self) -> str:
        return calibration_table(self.calibration)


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


def calibrate_flights(
    outs: Sequence[Path], *, hover_s: float | None = None, toml: Path | None = None
) -> CalibrationRun:
    """Fit the model to the flights in ``outs`` and render the files.

    ``hover_s``: the hover time e_p is fitted for (default the first plan's);
    ``toml``: the mission.toml to render (default ``outs[0]/mission.toml``;
    an existing file keeps its other settings).

    Raises
    ------
    UsageError
        A missing or corrupt file, a log the fit cannot use (the message names it).
    """
    logs = tuple(read_flight_records(out) for out in outs)
    first = logs[0].flight_plan.plan.params
    hover = first.hover_s if hover_s is None else float(hover_s)
    records = [r for log in logs for r in log.records]
    try:
        cal = fit_energy_model(records, hover_s=hover, prior=first.energy)
    except InvalidScenarioError as err:
        raise UsageError(str(err)) from None
    if toml is None:
        toml = logs[0].flight_plan.path.parent / "mission.toml"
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
    flights = ", ".join(str(o) for o in outs)
    text = config_text(
        settings,
        header=f"energy model fitted by 'gcs calibrate {flights}'\n"
        "use: gcs plan CSV --config THIS_FILE",
    )
    files = {toml: text.encode("utf-8")}
    report = _report_md(cal, logs, toml).encode("utf-8")
    for log in logs:
        files[log.flight_plan.path.parent / "calibration.md"] = report
    return CalibrationRun(calibration=cal, logs=logs, toml=toml, files=files)
