"""Fly the planned fleet: the driver loop, its files, and what it reports.

Per vehicle (``gcs.flight.VehicleFlight``): heartbeat, 3D fix, battery >=
planned energy + ``reserve_j``, then arm (retrying while temporarily
rejected), start the mission the way the autopilot expects, and monitor until
it lands. :func:`fly` drives one state machine per planned vehicle over a
:class:`gcs.link.Fleet` (sockets, or memory links on a virtual clock) and
feeds every message to the RSSI :class:`gcs.collect.Collector`; after landing
it waits up to ``settle_s`` for the replays of samples lost on the way.

:func:`open_flight` opens a flight's files in ``OUT/``: the journal
(``measurements.jsonl``, ``gcs.journal``) the collector writes to, and the
telemetry log (``flight.tlog``) of every frame; closing them closes every one
even when one fails, and raises the first failure. :func:`fly_mission` is
``gcs fly``: open, connect, verify the missions on board, fly.

Options are a :class:`FlightOptions` (checked when built); progress text goes
to ``say``, the live table (one row per vehicle, once a second) to ``show``.
"""

from __future__ import annotations

import contextlib
import math
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from gcs.abort import InterruptAborted, abort_fleet, report_abort
from gcs.collect import Collector
from gcs.errors import FlightFailedError, UsageError
from gcs.flight import (
    CAPACITY_PARAM,
    DISARM_PARAM,
    FlightPlan,
    Phase,
    VehicleFlight,
    energy_text,
)
from gcs.folder_lock import FolderLock, hold_folder
from gcs.journal import JournalThread, open_journal, read_journal_keys
from gcs.link import Fleet, LinkReport, Received
from gcs.proximity import (
    WARN_FACTOR,
    Approach,
    FlatFrame,
    ProximityMonitor,
    approach_text,
    position_feed,
)
from gcs.session import (
    LinkOptions,
    Progress,
    Say,
    connect,
    quiet,
    verify_missions,
)
from gcs.timeline import timeline_params
from gcs.tlog import TlogWriter
from gcs.tlog_samples import read_earlier_flight

__all__ = [
    "DEFAULT_MIN_SEPARATION_M",
    "DEFAULT_OPTIONS",
    "JOURNAL",
    "TLOG",
    "FlightFiles",
    "FlightOptions",
    "FlightOptionsError",
    "FlightResult",
    "energy_note",
    "fly",
    "fly_connected",
    "fly_mission",
    "keep_earlier_flight",
    "min_separation_of",
    "open_flight",
    "report",
    "separation_line",
    "summary_rows",
    "view_rows",
]

JOURNAL = "measurements.jsonl"
TLOG = "flight.tlog"
CALIBRATE_HINT_FRACTION = 0.10
SETTLE_MIN_S = 0.3
DEFAULT_MIN_SEPARATION_M = 10.0
"""The minimum separation when neither the plan nor the options give one."""
"""Late samples still on the way: waited for even with ``settle_s`` 0."""


class FlightOptionsError(UsageError):
    """A :class:`FlightOptions` field out of range: ``option`` (the field's
    name) must be a finite number ``need`` (``">= 0"`` or ``"> 0"``)."""

    def __init__(self, option: str, value: float, need: str) -> None:
        super().__init__(f"{option} must be a number {need}, got {value:g}")
        self.option = option
        self.value = value
        self.need = need


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightOptions:
    """How a flight is flown; every time in wall seconds.

    ``reserve_j``: energy a battery must hold beyond the planned energy.
    ``ready_timeout_s``: how long a vehicle may take to be ready (3D fix, home,
    battery) before it fails preflight. ``arm_timeout_s``: how long to keep
    asking a vehicle whose pre-arm checks fail to arm. ``link_timeout_s``: a
    vehicle silent this long fails. ``settle_s``: after landing, how long to
    wait for replays of lost RSSI samples. ``max_flight_s``: when to give up
    monitoring. ``position_hz``: the GLOBAL_POSITION_INT rate to ask for
    (None: the link's default). ``min_separation_m``: the minimum separation
    between two vehicles; a pair measured within 1.5 times it is warned about
    (None: the plan's, else :data:`DEFAULT_MIN_SEPARATION_M`). ``arm_lead_s``,
    the one time in vehicle seconds: how long before its takeoff slot each
    vehicle arms and switches to AUTO (:attr:`gcs.flight.VehicleFlight.arm_lead_s`).
    ``home_tolerance_m``: how far a vehicle's own home may be from its planned
    launch point (:attr:`gcs.flight.VehicleFlight.home_tolerance_m`).

    Raises
    ------
    FlightOptionsError
        A value is not finite, negative, or zero where it must be positive.
    """

    reserve_j: float = 0.0
    ready_timeout_s: float = 60.0
    arm_timeout_s: float = 30.0
    link_timeout_s: float = 10.0
    settle_s: float = 10.0
    max_flight_s: float = 3600.0
    position_hz: float | None = None
    min_separation_m: float | None = None
    arm_lead_s: float = 5.0
    home_tolerance_m: float = 3.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.arm_lead_s) and 0 <= self.arm_lead_s < 10):
            # ArduCopter disarms a vehicle left idle on the ground for
            # DISARM_DELAY, 10 s by default.
            raise FlightOptionsError("arm_lead_s", self.arm_lead_s, ">= 0 and < 10")
        for name, value, positive in (
            ("home_tolerance_m", self.home_tolerance_m, True),
            ("reserve_j", self.reserve_j, False),
            ("settle_s", self.settle_s, False),
            ("link_timeout_s", self.link_timeout_s, True),
            ("ready_timeout_s", self.ready_timeout_s, True),
            ("arm_timeout_s", self.arm_timeout_s, True),
            ("max_flight_s", self.max_flight_s, True),
            ("position_hz", self.position_hz, True),
            ("min_separation_m", self.min_separation_m, True),
        ):
            if value is None:
                continue
            if not math.isfinite(value) or value < 0 or (positive and value == 0):
                raise FlightOptionsError(name, value, "> 0" if positive else ">= 0")


DEFAULT_OPTIONS = FlightOptions()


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
    link: LinkReport | None = None
    """What the links refused during the flight (signing, strangers)."""
    min_separation_m: float = DEFAULT_MIN_SEPARATION_M
    closest: Approach | None = None
    """The closest measured approach of two airborne vehicles (gcs.proximity)."""
    closest_text: str | None = None
    """:attr:`closest` in words: pair, distance, time in the flight, place."""
    takeoff_tolerance_s: float | None = None
    """The plan's takeoff tolerance (None: a plan without one)."""

    @property
    def failures(self) -> dict[int, str]:
        return {
            s: f.cause or f.phase.value for s, f in self.flights.items() if not f.ok
        }


def view_rows(
    fp: FlightPlan, flights: dict[int, VehicleFlight], collector: Collector
) -> str:
    """The live table: one row per vehicle."""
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


def min_separation_of(fp: FlightPlan, options: FlightOptions) -> float:
    """The minimum separation a flight is watched against: the options', else
    the plan's (``min_separation_m`` of its record, when it has one), else
    :data:`DEFAULT_MIN_SEPARATION_M`."""
    if options.min_separation_m is not None:
        return options.min_separation_m
    for source in (fp, fp.record):
        planned = getattr(source, "min_separation_m", None)
        if isinstance(planned, int | float) and math.isfinite(planned) and planned > 0:
            return float(planned)
    return DEFAULT_MIN_SEPARATION_M


def fly(
    fp: FlightPlan,
    fleet: Fleet,
    collector: Collector,
    options: FlightOptions = DEFAULT_OPTIONS,
    *,
    resume: bool = False,
    start_late: bool = False,
    flown: frozenset[int] | None = None,
    feed: Callable[[Received], None] | None = None,
    show: Callable[[str], None] | None = None,
    say: Say = quiet,
) -> FlightResult:
    """Drive one :class:`VehicleFlight` per planned vehicle to the end.

    ``resume``: the vehicles are flying already (no arming, no start);
    ``flown`` the ones the flight's log shows in the air (None: no log), so
    one found on the ground has landed or never took off
    (:attr:`VehicleFlight.flew_before`). With ``start_late`` those that never
    took off start once every other vehicle is down (:func:`_start_late`).
    ``feed`` gets every message received (the collector's input), ``show``
    the live table once a second, ``say`` each vehicle's events, and a
    warning when two airborne vehicles come within 1.5 times the minimum
    separation (:func:`min_separation_of`; measured from their
    GLOBAL_POSITION_INT by :class:`gcs.proximity.ProximityMonitor`).

    Raises
    ------
    JournalWriteError
        The collector's journal stopped recording.
    """
    t0 = fleet.clock()
    # A plan with separation rests on each vehicle flying its timeline.
    safety = fp.record.safety
    expected = {
        s: ()
        if safety is None
        else timeline_params(
            fp.record.timing, fp.firmware, cruise_alt_m=safety.altitudes_m.get(s)
        )
        for s in fp.sysids
    }
    flights = {
        s: VehicleFlight(
            sysid=s,
            firmware=fp.firmware,
            planned_j=fp.planned_energy_j[s],
            budget_j=fp.budget_j,
            n_items=len(fp.missions[s].items),
            reserve_j=options.reserve_j,
            link_timeout_s=options.link_timeout_s,
            preflight_timeout_s=options.ready_timeout_s,
            arm_timeout_s=options.arm_timeout_s,
            capacity_param=CAPACITY_PARAM.get(fp.firmware),
            disarm_param=DISARM_PARAM.get(fp.firmware),
            expected_params=expected[s],
            arm_lead_s=options.arm_lead_s,
            launch=fp.launch_points.get(s),
            home_tolerance_m=options.home_tolerance_m,
            start_late=resume and start_late,
        )
        for s in fp.sysids
    }
    for s, f in flights.items():
        f.slot_s = float(fp.takeoff_s.get(s, 0.0))
        f.go_s = None  # until every vehicle is ready
        if resume and flown is not None:
            f.flew_before = s in flown
        f.start(t0, resume=resume)
    went = False
    late_began = False
    separation_m = min_separation_of(fp, options)
    monitor = ProximityMonitor(min_separation_m=separation_m)
    frame = FlatFrame(fp.home)

    def warn(a: Approach) -> None:
        below = a.distance_m < separation_m
        say(
            f"fly: warning: {approach_text(a, frame, t0_s=t0)}: "
            + (
                f"closer than the {separation_m:g} m minimum separation"
                if below
                else f"within {WARN_FACTOR:g} x the {separation_m:g} m minimum "
                "separation"
            )
        )

    watch = position_feed(monitor, frame, frozenset(flights))
    last_view = t0
    last_wait_note = t0
    announced: dict[int, int] = {}
    changes_said = 0
    while True:
        for rec in fleet.poll(0.02):
            if feed is not None:
                feed(rec)
            if not rec.routable:
                continue  # an unsigned allow-listed frame speaks for no vehicle
            watch(rec.sysid, rec.msg, rec.time_s)
            vf = flights.get(rec.sysid)
            if vf is not None:
                for out in vf.handle(rec.msg, rec.time_s):
                    fleet.send(out, rec.sysid)
        for approach in monitor.update():
            warn(approach)
        now = fleet.clock()
        for sysid in fleet.lost(now):
            lost = flights.get(sysid)
            if lost is not None:
                lost.link_lost(fleet.silent_s(sysid, now) or 0.0, now)
        if resume and start_late and not late_began:
            late_began = _start_late(flights, now)
        if not went and all(f.ready or f.done for f in flights.values()):
            # Every vehicle passed preflight: the fleet goes, each in its
            # takeoff slot (the plan's stagger keeps them apart).
            went = True
            for f in flights.values():
                f.go(now)
        for s, f in flights.items():
            for out in f.poll(now):
                fleet.send(out, s)
        collector.flush(now)
        _ask_replays(fleet, collector, flights, now)
        for s, f in flights.items():
            for e in f.events[announced.get(s, 0) :]:
                say(f"fly: {e}")
            announced[s] = len(f.events)
        changes = fleet.address_changes()
        for change in changes[changes_said:]:
            say(f"fly: warning: {change}")
        changes_said = len(changes)
        if now - last_wait_note >= 5.0:
            last_wait_note = now
            waiting = {s: f.waiting_for for s, f in flights.items() if f.waiting_for}
            for s, what in sorted(waiting.items()):
                say(
                    f"fly: sysid {s}: waiting for {', '.join(what)} "
                    f"({now - t0:.0f} s of {options.ready_timeout_s:.0f} s)"
                )
        if show is not None and now - last_view >= 1.0:
            last_view = now
            show(view_rows(fp, flights, collector))
        if all(f.done for f in flights.values()):
            break
        if now - t0 > options.max_flight_s:
            for f in flights.values():
                f.abort(f"still {f.phase.value} after {options.max_flight_s:.0f} s")
            break
    _settle(fleet, collector, flights, options.settle_s, feed)
    sent = collector.ledger.sent()
    missing = {
        s: n for s, n in collector.ledger.missing().items() if n and s in flights
    }
    for s, n in sorted(missing.items()):
        # A vehicle that counts but refused a replay cannot send them again.
        why = (
            "lost, and not replayed in time"
            if collector.ledger.supports(s)
            else "lost: its payload does not replay samples"
        )
        say(
            f"fly: sysid {s}: {n} of the {sent[s]} RSSI samples it sent are not "
            f"in the journal ({why})"
        )
    if collector.not_finite:
        say(
            f"fly: {collector.not_finite} RSSI samples were not finite numbers "
            "(NaN or infinite) and were dropped"
        )
    if collector.unplaced:
        say(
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
        link=fleet.report(),
        min_separation_m=separation_m,
        closest=monitor.closest,
        closest_text=(
            None
            if monitor.closest is None
            else approach_text(monitor.closest, frame, t0_s=t0)
        ),
        takeoff_tolerance_s=fp.takeoff_tolerance_s,
    )


def _start_late(flights: Mapping[int, VehicleFlight], now_s: float) -> bool:
    """``--start-late``: once every vehicle that is not :attr:`late
    <gcs.flight.VehicleFlight.late>` is done, begin the late ones with their
    planned takeoff offsets among themselves (the plan's stagger holds within
    any subset of the fleet flown on its own timeline), counted from the
    first of them; True once decided. A vehicle that failed and may still be
    in the air (its last reports not disarmed on the ground) keeps them on
    the ground: they fail, naming it."""
    late = [f for f in flights.values() if f.late and not f.done]
    rest = [f for f in flights.values() if not f.late]
    if not late or not all(f.done for f in rest):
        return False
    unknown = [f.sysid for f in rest if f.phase is Phase.FAILED and not f.known_down]
    if unknown:
        which = ", ".join(map(str, unknown))
        for f in late:
            f.abort(
                f"not started late: sysid {which} failed and may still be in the air"
            )
        return True
    base = min(f.slot_s for f in late)
    for f in late:
        f.slot_s -= base
        f.begin_late(now_s)
    return True


def _settle(
    fleet: Fleet,
    collector: Collector,
    flights: dict[int, VehicleFlight],
    settle_s: float,
    feed: Callable[[Received], None] | None,
) -> None:
    """Late samples still in flight, then the replays of what got lost: until
    every vehicle that landed has announced its count once more and we hold
    all it sent, or ``settle_s`` passed; then journal what is pending."""
    landed_s = fleet.clock()
    end = landed_s + max(settle_s, SETTLE_MIN_S)
    while fleet.clock() < end:
        for rec in fleet.poll(0.02):
            if feed is not None:
                feed(rec)
        now = fleet.clock()
        collector.flush(now)
        _ask_replays(fleet, collector, flights, now)
        alive = {s for s, f in flights.items() if f.phase is not Phase.FAILED}
        if now - landed_s >= SETTLE_MIN_S and collector.ledger.delivered(
            landed_s, alive
        ):
            break
    collector.flush(fleet.clock(), force=True)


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


@dataclass(slots=True, kw_only=True)
class FlightFiles:
    """A flight's collector and the files it writes; a context manager.

    ``feed`` is the collector's input (every message received); ``tlog.write``
    is the fleet's tap.
    """

    collector: Collector
    journal: JournalThread
    tlog: TlogWriter
    feed: Callable[[Received], None]
    lock: FolderLock | None = None
    """The plan folder's lock (:mod:`gcs.folder_lock`), released last."""
    flown: frozenset[int] | None = None
    """Resumed: the vehicles the flight's log shows in the air
    (:attr:`gcs.tlog_samples.EarlierFlight.flown`); None: a new flight, or
    no log."""

    def close(self) -> None:
        """Journal what the collector still holds, close the journal, close
        (and fsync) the tlog, release the folder: every step runs, whatever
        an earlier one raised, and the first error is raised at the end."""
        first: BaseException | None = None
        steps = [self._flush, self.journal.close, self.tlog.close]
        if self.lock is not None:
            steps.append(self.lock.release)
        for step in steps:
            try:
                step()
            except BaseException as err:
                if first is None:
                    first = err
        if first is not None:
            raise first

    def _flush(self) -> None:
        self.collector.flush(math.inf, force=True)

    def __enter__(self) -> FlightFiles:
        return self

    def __exit__(
        self,
        kind: type[BaseException] | None,
        err: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if err is None:
            self.close()
            return
        # The flight's own error comes first (a journal that died mid-flight
        # raises there already); what closing raises is secondary.
        try:
            self.close()
        except BaseException as also:
            if str(also) != str(err):  # not the dead journal saying it again
                err.add_note(f"and closing the flight's files: {also}")


def keep_earlier_flight(paths: list[Path]) -> list[Path]:
    """Move an earlier flight's files aside before a new one starts:
    ``measurements.jsonl`` to ``measurements.N.jsonl`` and so on, with the
    first ``N`` free for all of them (a flight's files keep one number).
    Empty ones are removed. The new names, in order."""
    full = [p for p in paths if p.exists() and p.stat().st_size]
    for p in paths:
        if p not in full:
            p.unlink(missing_ok=True)
    if not full:
        return []
    n = 1
    while any(_numbered(p, n).exists() for p in paths):
        n += 1
    for p in full:
        p.rename(_numbered(p, n))
    return [_numbered(p, n) for p in full]


def _numbered(path: Path, n: int) -> Path:
    return path.with_name(f"{path.stem}.{n}{path.suffix}")


def open_flight(
    fp: FlightPlan, out: Path, *, resume: bool, say: Say = quiet
) -> FlightFiles:
    """The journal, tlog and collector of a flight in ``out``.

    A new flight (not ``resume``) starts a new journal and tlog, the earlier
    flight's kept beside them (:func:`keep_earlier_flight`); a resumed one
    appends to them and skips the samples the journal already holds. The
    folder is locked first, so a second gcs flying from it is refused before
    it touches them.

    Raises
    ------
    UsageError
        Another process flies from ``out`` (named); ``resume`` in a folder
        with no flight's journal or tlog.
    """
    lock = hold_folder(out, flag=None)  # OUT is gcs fly's argument, not a flag
    try:
        return _open_flight(fp, out, resume=resume, say=say, lock=lock)
    except BaseException:
        lock.release()
        raise


def _open_flight(
    fp: FlightPlan, out: Path, *, resume: bool, say: Say, lock: FolderLock
) -> FlightFiles:
    journal_path = out / JOURNAL
    tlog_path = out / TLOG
    if resume and not journal_path.exists() and not tlog_path.exists():
        raise UsageError(
            f"--resume: {out} holds no flight to resume (no {JOURNAL} or {TLOG}); "
            f"start one with 'gcs fly {out}'"
        )
    if not resume:
        kept = keep_earlier_flight([journal_path, tlog_path])
        if kept:
            say(
                "fly: starting a new flight; the last one's files are kept as "
                + ", ".join(str(p) for p in kept)
            )
    seen, last_s = read_journal_keys(journal_path)
    # Resumed, the vehicles are heard in the air: where their flight began
    # (so which samples are its) is in the start of its tlog, and whether one
    # on the ground has flown in the rest of it.
    earlier = read_earlier_flight(tlog_path, fp.sysids) if resume else None
    starts = earlier.starts if earlier is not None else {}
    with contextlib.ExitStack() as opened:
        journal = open_journal(journal_path)
        opened.callback(journal.close)
        tlog = TlogWriter(tlog_path)
        opened.pop_all()
    start = time.monotonic() - last_s
    collector = Collector(
        waypoints=fp.waypoints, sink=journal.append, seen=seen, starts=starts
    )

    def feed(rec: Received) -> None:
        collector.on_message(rec.sysid, rec.msg, time.monotonic() - start, rec.time_s)

    return FlightFiles(
        collector=collector,
        journal=journal,
        tlog=tlog,
        feed=feed,
        lock=lock,
        flown=earlier.flown if earlier is not None else None,
    )


def fly_mission(
    fp: FlightPlan,
    out: Path,
    link: LinkOptions,
    options: FlightOptions,
    *,
    resume: bool = False,
    start_late: bool = False,
    say: Say = quiet,
    show: Callable[[str], None] | None = None,
    progress: Progress | None = None,
    rtl_on_interrupt: bool = False,
) -> FlightResult:
    """``gcs fly``: open the flight's files in ``out``, connect, and
    :func:`fly_connected`.

    Raises what :func:`gcs.session.connect`, :func:`fly_connected` and
    closing the files raise.
    """
    with (
        open_flight(fp, out, resume=resume, say=say) as files,
        connect(
            fp,
            link,
            tap=files.tlog.write,
            on_message=files.feed,
            position_hz=options.position_hz,
        ) as fleet,
    ):
        return fly_connected(
            fp,
            fleet,
            files,
            options,
            resume=resume,
            start_late=start_late,
            say=say,
            show=show,
            progress=progress,
            rtl_on_interrupt=rtl_on_interrupt,
        )


def fly_connected(
    fp: FlightPlan,
    fleet: Fleet,
    files: FlightFiles,
    options: FlightOptions,
    *,
    resume: bool = False,
    start_late: bool = False,
    say: Say = quiet,
    show: Callable[[str], None] | None = None,
    progress: Progress | None = None,
    rtl_on_interrupt: bool = False,
) -> FlightResult:
    """A flight over a connected ``fleet`` into ``files``: check that every
    mission on board is the plan's (a new flight, or one that starts
    vehicles late: ``resume`` with ``start_late``; a plain resume flies what
    is on board), then :func:`fly`.

    ``rtl_on_interrupt``: on Ctrl-C (KeyboardInterrupt) during the flight,
    command every vehicle home over the same links and confirm it
    (:func:`gcs.abort.abort_fleet`, kept apart by the plan's separation)
    before the interrupt goes on; without it the vehicles are left flying
    their missions.

    Raises what :func:`verify_missions` and :func:`fly` raise;
    KeyboardInterrupt after a confirmed abort,
    :class:`gcs.abort.AbortFailedError` after one that some vehicle did not
    confirm.
    """
    if not resume or start_late:
        verify_missions(fleet, fp, on_message=files.feed, progress=progress)
    try:
        return fly(
            fp,
            fleet,
            files.collector,
            options,
            resume=resume,
            start_late=start_late,
            flown=files.flown,
            feed=files.feed,
            show=show,
            say=say,
        )
    except KeyboardInterrupt:
        if not rtl_on_interrupt:
            raise
        say("fly: interrupted: commanding every vehicle to RTL (--rtl-on-interrupt)")
        aborted = abort_fleet(fleet, fp.sysids, plan=fp, on_message=files.feed, say=say)
        report_abort(aborted, say=say)
        raise InterruptAborted from None


def summary_rows(fp: FlightPlan, result: FlightResult) -> str:
    """Per vehicle: energy planned and flown, samples, result."""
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


def energy_note(fp: FlightPlan, result: FlightResult, out: Path) -> str:
    """The model the plan's energies came from, and what to do when the
    vehicles did not follow it (judged on the vehicles that flew their whole
    mission: one that never took off, or came home early, used less for
    its own reason)."""
    e = fp.plan.params.energy
    lines = [
        f"planned with e-mo {e.move_j_per_m:g} J/m, e-p {e.measure_j:g} J, "
        f"vertical-j-per-m {e.vertical_j_per_m:g} J/m, battery "
        f"{e.budget_j / 1000:g} kJ ({fp.path})"
    ]
    off = [
        (used - fp.planned_energy_j[s]) / fp.planned_energy_j[s]
        for s, f in result.flights.items()
        if f.ok and (used := f.used_j) is not None and fp.planned_energy_j[s] > 0
    ]
    worst = max(off, key=abs, default=0.0)
    if abs(worst) > CALIBRATE_HINT_FRACTION:
        lines.append(
            f"the vehicles used up to {100 * worst:+.0f} % of the plan's energy: "
            f"fit the model to this flight with 'gcs calibrate {out}' and plan "
            f"the next one with --config {out / 'mission.toml'}"
        )
    return "\n".join(f"fly: {line}" for line in lines)


def separation_line(result: FlightResult) -> str:
    """The closest measured approach of the flight against the minimum."""
    if result.closest_text is None or result.closest is None:
        return (
            "closest measured approach: none (never two vehicles more than 2 m "
            "above their homes at once)"
        )
    verdict = (
        "BELOW the minimum separation"
        if result.closest.distance_m < result.min_separation_m
        else "at least the minimum separation"
    )
    return (
        f"closest measured approach: {result.closest_text} ({verdict} of "
        f"{result.min_separation_m:g} m)"
    )


def takeoff_line(result: FlightResult) -> str | None:
    """How close to their slots the vehicles took off (None: no clock told),
    and a warning when one was later or earlier than the plan's tolerance."""
    late = {
        s: f.takeoff_late_s
        for s, f in result.flights.items()
        if f.takeoff_late_s is not None
    }
    if not late:
        return None
    worst = max(late, key=lambda s: abs(late[s]))
    line = (
        f"takeoffs: within {abs(late[worst]):.1f} s of their slots "
        f"(sysid {worst} {late[worst]:+.1f} s, on its own clock)"
    )
    tol = result.takeoff_tolerance_s
    off = [] if tol is None else sorted(s for s, v in late.items() if abs(v) > tol)
    if off:
        line += (
            f"; WARNING: sysid {', '.join(map(str, off))} outside the plan's "
            f"{tol:g} s takeoff tolerance: the planned separation does not "
            "cover them (a loaded machine, a slow link; --takeoff-tolerance-s)"
        )
    return line


def report(result: FlightResult, *, say: Say = quiet) -> int:
    """Say how many vehicles completed and what was journaled; 0, or raise.

    Raises
    ------
    FlightFailedError
        Some vehicles failed: each named with its cause.
    """
    failures = result.failures
    delivery = ""
    if result.sent:
        held = sum(result.sent.values()) - sum(result.missing.values())
        delivery = (
            f"; {held} of the {sum(result.sent.values())} the vehicles sent, "
            f"{result.replayed} of them replayed"
        )
    say(
        f"fly: {len(result.flights) - len(failures)} of {len(result.flights)} "
        f"vehicles completed; {result.samples} samples journaled "
        f"({result.duplicates} duplicates dropped{delivery}) in "
        f"{result.wall_s:.1f} s"
    )
    takeoffs = takeoff_line(result)
    if takeoffs is not None:
        say(f"fly: {takeoffs}")
    say(f"fly: {separation_line(result)}")
    if result.link is not None:
        for line in result.link.lines():
            say(f"fly: link: {line}")
    if failures:
        raise FlightFailedError(
            "flight failed: "
            + "; ".join(f"sysid {s}: {c}" for s, c in sorted(failures.items())),
            failures=failures,
        )
    return 0
