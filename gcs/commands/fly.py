"""``gcs fly OUT``: preflight, arm, start and monitor every vehicle; collect RSSI.

Per vehicle (``gcs.flight.VehicleFlight``): heartbeat, 3D fix, battery >=
planned energy + ``--reserve-j``, and the mission on board equal to the plan
(read back and compared); then arm (retrying while temporarily rejected),
start the mission the way the autopilot expects, and monitor until it lands.
A live view (one row per vehicle: item, energy used vs planned, state, last
measurement) goes to stderr. RSSI samples go to ``OUT/measurements.jsonl``
(``gcs.collect``), every frame to ``OUT/flight.tlog``.

``--resume`` (after the gcs process died mid-flight) reconnects without
uploading, arming or starting anything, keeps appending to the same journal
and tlog, and skips samples the journal already holds.

Exit 0 when every vehicle flew its mission and landed; 1 naming each vehicle
that failed and why (link lost, early RTL or battery failsafe, rejected
command); 2 on bad input.
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcs.collect import Collector, TlogWriter, open_journal, read_journal_keys
from gcs.commands.upload import add_link_arguments, connect, verify_missions
from gcs.errors import FlightFailedError, UsageError
from gcs.flight import (
    CAPACITY_PARAM,
    FlightPlan,
    Phase,
    VehicleFlight,
    energy_text,
    load_flight_plan,
)
from gcs.link import Fleet, Received, parse_signing_key

__all__ = [
    "FlightResult",
    "LiveView",
    "add_fly_arguments",
    "check_fly_arguments",
    "energy_note",
    "fly",
    "live_view",
    "register",
    "run",
]

JOURNAL = "measurements.jsonl"
TLOG = "flight.tlog"


def add_fly_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--reserve-j",
        type=float,
        default=0.0,
        metavar="J",
        help="energy a battery must hold beyond the planned energy (default 0)",
    )
    p.add_argument(
        "--position-hz",
        type=float,
        default=None,
        metavar="HZ",
        help="GLOBAL_POSITION_INT rate to ask for (default 5; the vehicle's "
        "clock: a sped-up ArduPilot SITL sends it faster in wall time)",
    )
    p.add_argument(
        "--ready-timeout",
        type=float,
        default=60.0,
        metavar="S",
        help="wait this long for each vehicle to be ready (3D fix, home set, "
        "battery reported) before it fails preflight (default 60; a vehicle "
        "that just booted needs some seconds)",
    )
    p.add_argument(
        "--arm-timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="keep asking a vehicle whose pre-arm checks fail to arm for this "
        "long; its PreArm texts are shown (default 30)",
    )
    p.add_argument(
        "--link-timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="a vehicle silent this long fails the flight; shorter silences are "
        "reported and monitoring goes on (default 10; loss is reported after 3)",
    )
    p.add_argument(
        "--settle-s",
        type=float,
        default=10.0,
        metavar="S",
        help="after landing, wait up to this many wall seconds for replays of "
        "RSSI samples lost on the way (default 10; see docs/sitl.md)",
    )
    p.add_argument(
        "--max-flight-s",
        type=float,
        default=3600.0,
        metavar="S",
        help="give up monitoring after this many wall seconds (default 3600)",
    )


def check_fly_arguments(args: argparse.Namespace) -> None:
    """Refuse impossible values of :func:`add_fly_arguments`' flags (exit 2)."""
    for flag, value, positive in (
        ("--reserve-j", args.reserve_j, False),
        ("--settle-s", args.settle_s, False),
        ("--link-timeout", args.link_timeout, True),
        ("--ready-timeout", args.ready_timeout, True),
        ("--arm-timeout", args.arm_timeout, True),
        ("--max-flight-s", args.max_flight_s, True),
        ("--position-hz", args.position_hz, True),
    ):
        if value is None:
            continue
        if not math.isfinite(value) or value < 0 or (positive and value == 0):
            need = "> 0" if positive else ">= 0"
            raise UsageError(f"{flag} must be a number {need}, got {value:g}")


def register(sub: Any) -> None:
    p: argparse.ArgumentParser = sub.add_parser(
        "fly",
        help="arm, start and monitor every vehicle; collect RSSI",
        description=(
            "Preflight (heartbeat, 3D fix, battery, mission on board equals the "
            "plan), arm, start each mission and monitor until every vehicle has "
            "landed, writing OUT/measurements.jsonl and OUT/flight.tlog. "
            "--resume reconnects after a crash without re-uploading. Exit 0 all "
            "landed, 1 a vehicle failed (named with its cause), 2 bad input."
        ),
    )
    p.add_argument(
        "out", type=Path, nargs="?", default=Path("out"), help="plan folder (out/)"
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="reconnect to a flight in progress: no upload, no arming; append to "
        "the journal without duplicating samples",
    )
    add_link_arguments(p)
    add_fly_arguments(p)
    p.set_defaults(func=run)


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightResult:
    """What a flight did, per vehicle."""

    flights: dict[int, VehicleFlight]
    samples: int
    duplicates: int
    counts: dict[int, int]
    wall_s: float
    replayed: int = 0
    sent: dict[int, int] = field(default_factory=dict)
    missing: dict[int, int] = field(default_factory=dict)

    @property
    def failures(self) -> dict[int, str]:
        return {
            s: f.cause or f.phase.value for s, f in self.flights.items() if not f.ok
        }


def _say(text: str) -> None:
    print(text, file=sys.stderr, flush=True)


def view_rows(
    fp: FlightPlan, flights: dict[int, VehicleFlight], collector: Collector
) -> str:
    """The live view: one row per vehicle."""
    lines = [
        f"{'sysid':>5}  {'item':>7}  {'used/planned kJ':>16}  {'samples':>7}  "
        f"{'last measurement':<22}  state"
    ]
    for s, f in sorted(flights.items()):
        energy = f"{energy_text(f.used_j)}/{energy_text(fp.planned_energy_j[s])}"
        lines.append(
            f"{s:>5}  {f.progress_text():>7}  {energy:>16}  "
            f"{collector.counts.get(s, 0):>7}  {collector.last.get(s, '-'):<22}  "
            f"{f.state_text}"
        )
    return "\n".join(lines)


class LiveView:
    """Redraw the live table in place on a terminal (plain lines elsewhere)."""

    def __init__(self) -> None:
        self.tty = sys.stderr.isatty()
        self._lines = 0

    def interrupted(self) -> None:
        """Something else was printed: draw the next table below it."""
        self._lines = 0

    def __call__(self, text: str) -> None:
        if self.tty and self._lines:
            sys.stderr.write(f"\x1b[{self._lines}F\x1b[J")
        sys.stderr.write(text + "\n")
        sys.stderr.flush()
        self._lines = text.count("\n") + 1


def live_view() -> LiveView | None:
    """A :class:`LiveView` when stderr is a terminal, else None (no table)."""
    view = LiveView()
    return view if view.tty else None


def fly(
    fp: FlightPlan,
    fleet: Fleet,
    collector: Collector,
    *,
    resume: bool = False,
    reserve_j: float = 0.0,
    ready_timeout_s: float = 60.0,
    arm_timeout_s: float = 30.0,
    max_flight_s: float = 3600.0,
    link_timeout_s: float = 10.0,
    settle_s: float = 10.0,
    feed: Callable[[Received], None] | None = None,
    show: LiveView | None = None,
) -> FlightResult:
    """Drive one :class:`VehicleFlight` per planned vehicle to the end."""
    t0 = fleet.clock()
    flights = {
        s: VehicleFlight(
            sysid=s,
            firmware=fp.firmware,
            planned_j=fp.planned_energy_j[s],
            budget_j=fp.budget_j,
            n_items=len(fp.missions[s].items),
            reserve_j=reserve_j,
            link_timeout_s=link_timeout_s,
            preflight_timeout_s=ready_timeout_s,
            arm_timeout_s=arm_timeout_s,
            capacity_param=CAPACITY_PARAM.get(fp.firmware),
        )
        for s in fp.sysids
    }
    for f in flights.values():
        f.start(t0, resume=resume)
    last_view = t0
    last_wait_note = t0
    announced: dict[int, int] = {}
    while True:
        for rec in fleet.poll(0.02):
            if feed is not None:
                feed(rec)
            vf = flights.get(rec.sysid)
            if vf is not None:
                for out in vf.handle(rec.msg, rec.time_s):
                    fleet.send(out, rec.sysid)
        now = fleet.clock()
        for sysid in fleet.lost(now):
            lost = flights.get(sysid)
            if lost is not None:
                lost.link_lost(fleet.silent_s(sysid, now) or 0.0, now)
        for s, f in flights.items():
            for out in f.poll(now):
                fleet.send(out, s)
        collector.flush(now)
        _ask_replays(fleet, collector, flights, now)
        for s, f in flights.items():
            for e in f.events[announced.get(s, 0) :]:
                _say(f"fly: {e}")
                if show is not None:
                    show.interrupted()
            announced[s] = len(f.events)
        if now - last_wait_note >= 5.0:
            last_wait_note = now
            waiting = {s: f.waiting_for for s, f in flights.items() if f.waiting_for}
            for s, what in sorted(waiting.items()):
                _say(
                    f"fly: sysid {s}: waiting for {', '.join(what)} "
                    f"({now - t0:.0f} s of {ready_timeout_s:.0f} s)"
                )
            if waiting and show is not None:
                show.interrupted()
        if show is not None and now - last_view >= 1.0:
            last_view = now
            show(view_rows(fp, flights, collector))
        if all(f.done for f in flights.values()):
            break
        if now - t0 > max_flight_s:
            for f in flights.values():
                f.abort(f"still {f.phase.value} after {max_flight_s:.0f} s")
            break
    # Late samples still in flight, then the replays of what got lost: until
    # every vehicle that landed has announced its count once more and we
    # hold all it sent, or settle_s passed.
    landed_s = fleet.clock()
    end = landed_s + max(settle_s, 0.3)
    while fleet.clock() < end:
        for rec in fleet.poll(0.02):
            if feed is not None:
                feed(rec)
        now = fleet.clock()
        collector.flush(now)
        _ask_replays(fleet, collector, flights, now)
        alive = {s for s, f in flights.items() if f.phase is not Phase.FAILED}
        if now - landed_s >= 0.3 and collector.ledger.delivered(landed_s, alive):
            break
    collector.flush(fleet.clock(), force=True)
    sent = collector.ledger.sent()
    missing = {
        s: n for s, n in collector.ledger.missing().items() if n and s in flights
    }
    for s, n in sorted(missing.items()):
        _say(
            f"fly: sysid {s}: {n} of the {sent[s]} RSSI samples it sent are not "
            "in the journal (lost, and not replayed in time)"
        )
    if collector.not_finite:
        _say(
            f"fly: {collector.not_finite} RSSI samples were not finite numbers "
            "(NaN or infinite) and were dropped"
        )
    if collector.unplaced:
        _say(
            f"fly: {collector.unplaced} RSSI samples came from vehicles that never "
            "reported a position and were dropped"
        )
    return FlightResult(
        flights=flights,
        samples=collector.written,
        duplicates=collector.duplicates,
        counts=dict(collector.counts),
        wall_s=fleet.clock() - t0,
        replayed=collector.replayed,
        sent=sent,
        missing=missing,
    )


def _ask_replays(
    fleet: Fleet,
    collector: Collector,
    flights: dict[int, VehicleFlight],
    now_s: float,
) -> None:
    """Send the replay requests for samples we miss (gcs.delivery)."""
    for sysid, msg in collector.replay_requests(now_s):
        f = flights.get(sysid)
        if f is not None and f.phase is not Phase.FAILED:
            fleet.send(msg, sysid)


def open_flight(
    fp: FlightPlan, out: Path, *, resume: bool
) -> tuple[Collector, TlogWriter, Any, Callable[[Received], None]]:
    """The journal, tlog and collector of a flight in ``out``."""
    journal_path = out / JOURNAL
    tlog_path = out / TLOG
    if not resume:
        for path in (journal_path, tlog_path):
            if path.exists() and path.stat().st_size:
                _say(f"fly: starting a new flight; replacing {path}")
            path.unlink(missing_ok=True)
    seen, last_s = read_journal_keys(journal_path)
    journal = open_journal(journal_path)
    tlog = TlogWriter(tlog_path)
    start = time.monotonic() - last_s
    collector = Collector(waypoints=fp.waypoints, sink=journal.append, seen=seen)

    def feed(rec: Received) -> None:
        collector.on_message(rec.sysid, rec.msg, time.monotonic() - start, rec.time_s)

    return collector, tlog, journal, feed


def summary_rows(fp: FlightPlan, result: FlightResult) -> str:
    lines = [
        f"{'sysid':>5}  {'planned kJ':>10}  {'flown kJ':>9}  {'diff':>7}  "
        f"{'samples':>7}  result"
    ]
    for s, f in sorted(result.flights.items()):
        planned = fp.planned_energy_j[s]
        used = f.used_j
        diff = (
            f"{100 * (used - planned) / planned:+.1f}%"
            if used is not None and planned > 0
            else "-"
        )
        lines.append(
            f"{s:>5}  {planned / 1000:>10.1f}  {energy_text(used):>9}  {diff:>7}  "
            f"{result.counts.get(s, 0):>7}  {'ok' if f.ok else f.state_text}"
        )
    return "\n".join(lines)


CALIBRATE_HINT_FRACTION = 0.10


def energy_note(fp: FlightPlan, result: FlightResult, out: Path) -> str:
    """The model the plan's energies came from, and what to do when the
    vehicles did not follow it."""
    e = fp.plan.params.energy
    lines = [
        f"planned with e-mo {e.move_j_per_m:g} J/m, e-p {e.measure_j:g} J, "
        f"vertical-j-per-m {e.vertical_j_per_m:g} J/m, battery "
        f"{e.budget_j / 1000:g} kJ ({fp.path})"
    ]
    off = [
        (used - fp.planned_energy_j[s]) / fp.planned_energy_j[s]
        for s, f in result.flights.items()
        if (used := f.used_j) is not None and fp.planned_energy_j[s] > 0
    ]
    worst = max(off, key=abs, default=0.0)
    if abs(worst) > CALIBRATE_HINT_FRACTION:
        lines.append(
            f"the vehicles used up to {100 * worst:+.0f} % of the plan's energy: "
            f"fit the model to this flight with 'gcs calibrate {out}' and plan "
            f"the next one with --config {out / 'mission.toml'}"
        )
    return "\n".join(f"fly: {line}" for line in lines)


def run(args: argparse.Namespace) -> int:
    check_fly_arguments(args)
    fp = load_flight_plan(args.out)
    key = parse_signing_key(args.signing_key)
    out = args.out if args.out.is_dir() else args.out.parent
    collector, tlog, journal, feed = open_flight(fp, out, resume=args.resume)
    try:
        with connect(
            fp,
            args.vehicles,
            signing_key=key,
            timeout_s=args.connect_timeout,
            tap=tlog.write,
            on_message=feed,
            position_hz=args.position_hz,
        ) as fleet:
            result = run_flight(fp, fleet, collector, feed, args)
    finally:
        collector.flush(float("inf"), force=True)
        journal.close()
        tlog.close()
    print(summary_rows(fp, result))
    _say(energy_note(fp, result, out))
    return report(result)


def run_flight(
    fp: FlightPlan,
    fleet: Fleet,
    collector: Collector,
    feed: Callable[[Received], None],
    args: argparse.Namespace,
) -> FlightResult:
    """Preflight mission check (unless resuming), then :func:`fly`."""
    if not args.resume:
        verify_missions(fleet, fp, on_message=feed)
    return fly(
        fp,
        fleet,
        collector,
        resume=args.resume,
        reserve_j=args.reserve_j,
        ready_timeout_s=args.ready_timeout,
        arm_timeout_s=args.arm_timeout,
        max_flight_s=args.max_flight_s,
        link_timeout_s=args.link_timeout,
        settle_s=args.settle_s,
        feed=feed,
        show=live_view(),
    )


def report(result: FlightResult) -> int:
    """0, or raise :class:`FlightFailedError` naming each failed vehicle."""
    failures = result.failures
    delivery = ""
    if result.sent:
        held = sum(result.sent.values()) - sum(result.missing.values())
        delivery = (
            f"; {held} of the {sum(result.sent.values())} the vehicles sent, "
            f"{result.replayed} of them replayed"
        )
    _say(
        f"fly: {len(result.flights) - len(failures)} of {len(result.flights)} "
        f"vehicles completed; {result.samples} samples journaled "
        f"({result.duplicates} duplicates dropped{delivery}) in "
        f"{result.wall_s:.1f} s"
    )
    if failures:
        raise FlightFailedError(
            "flight failed: "
            + "; ".join(f"sysid {s}: {c}" for s, c in sorted(failures.items())),
            failures=failures,
        )
    return 0
