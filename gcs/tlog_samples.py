"""RSSI samples from a MAVLink telemetry log (``.tlog``), as journal records.

A replay: the log's messages (:func:`gcs.tlog.iter_tlog_messages`) are fed,
in log order, to the same :class:`gcs.collect.Collector` the live flight
uses, with the log's timestamps as its clock, and what it journals is the
result. So a log gives the samples the flight's journal got: the same
geotags (the track, the stationary report inside a hold, the flown path
through it), the same attribution through the plan's waypoint map and the
vehicle's ``MISSION_CURRENT`` / ``MISSION_ITEM_REACHED`` as they arrived, the
same ``DEBUG_VECT`` replays carrying their own item, and the same dedupe by
:attr:`gcs.journal.Sample.key`.

The collector sees the log as the flight's driver saw the link: frames the
ground station itself sent (sysid :data:`gcs.mavlink.GCS_SYSID`) are skipped,
the messages of one timestamp arrive together, and the collector is flushed
after each timestamp's messages and :data:`POLL_S` before them (it waits for
a position after each sample on that clock), then once more at the end with
nothing left to wait for.

What a live journal can differ in: ``received_s`` here is seconds since the
log's first frame (the flight's clock starts a little earlier, so live
values are some tens of milliseconds larger), a resumed flight's journal
counts it without the time no gcs was running, and its collector started
over at ``--resume`` while a log replays the whole flight in one pass.

A flight's log also says where each vehicle's flight began (it starts on
the ground, before arming: :mod:`gcs.collect`, "Samples belong to this
flight"), for ``gcs fly --resume``, whose collector hears the vehicles only
in the air, and which vehicles were in the air at all (one on the ground
after a resume has landed, or never took off): :func:`read_earlier_flight`.
"""

from __future__ import annotations

import math
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from pathlib import Path

from gcs.collect import Collector
from gcs.delivery import FROM_BOOT, FlightStart
from gcs.errors import UsageError
from gcs.flight import WaypointInfo, is_airborne_report
from gcs.journal import Sample
from gcs.mavlink import GCS_SYSID
from gcs.tlog import TlogScan, iter_tlog_messages, read_tlog_bytes

__all__ = [
    "POLL_S",
    "EarlierFlight",
    "TlogRead",
    "flight_starts_from_bytes",
    "flown_from_bytes",
    "read_earlier_flight",
    "read_tlog_samples",
    "tlog_samples_from_bytes",
]

POLL_S = 0.02
"""How long the flight's driver waits for traffic per loop (``gcs fly``):
between two batches of the log it flushed the collector at most this long
before the second."""


@dataclass(frozen=True, slots=True, kw_only=True)
class TlogRead:
    """What the log held.

    ``samples`` in the order the collector journaled them, unique by key;
    ``frames`` records read; ``bad_frames`` frames with a bad CRC or of
    unknown type; ``duplicates`` repeats dropped; ``unlocated`` RSSI samples
    of a vehicle that never reported a position (dropped); ``not_finite``
    samples whose dBm was NaN or infinite (dropped); ``truncated`` true if
    the last record was cut.
    """

    samples: tuple[Sample, ...]
    frames: int
    bad_frames: int
    duplicates: int
    unlocated: int
    truncated: bool
    not_finite: int = 0


def tlog_samples_from_bytes(
    data: bytes,
    *,
    waypoints: Mapping[tuple[int, int], WaypointInfo] | None = None,
    source: str = "<tlog>",
) -> TlogRead:
    """Replay tlog bytes through a :class:`gcs.collect.Collector`.

    ``waypoints`` is the plan's measurement waypoints (what ``gcs fly``
    collects with: :attr:`gcs.flight.FlightPlan.waypoints`); without them no
    sample is a hover sample.

    Raises
    ------
    UsageError
        ``SOURCE: byte OFFSET: ...`` when a record does not start a MAVLink
        frame (not a tlog, or corrupted).
    """
    samples: list[Sample] = []
    collector = Collector(waypoints=waypoints or {}, sink=samples.append)
    scan = TlogScan()
    batch_us: int | None = None
    now_s = 0.0
    for stamp_us, msg in iter_tlog_messages(data, scan, source=source):
        first_us = stamp_us if scan.first_us is None else scan.first_us
        if stamp_us != batch_us:
            # The driver flushes after each batch, and on each empty poll of
            # its loop: the last one up to one poll before the next batch.
            collector.flush(now_s)
            batch_us, now_s = stamp_us, (stamp_us - first_us) / 1e6
            collector.flush(now_s - POLL_S)
        sysid = int(msg.get_srcSystem())
        if sysid == GCS_SYSID:
            continue  # our own commands, requests and heartbeats
        collector.on_message(sysid, msg, now_s)
    collector.flush(now_s)
    collector.flush(math.inf, force=True)
    return TlogRead(
        samples=tuple(samples),
        frames=scan.frames,
        bad_frames=scan.bad_frames,
        duplicates=collector.duplicates,
        unlocated=collector.unplaced,
        not_finite=collector.not_finite,
        truncated=scan.truncated,
    )


def read_tlog_samples(
    path: Path,
    *,
    waypoints: Mapping[tuple[int, int], WaypointInfo] | None = None,
) -> TlogRead:
    """Read ``path`` (a ``.tlog``) into journal samples
    (:func:`tlog_samples_from_bytes`).

    Raises
    ------
    UsageError
        The file cannot be read or is not a tlog (message names the file).
    """
    data = read_tlog_bytes(path)
    return tlog_samples_from_bytes(data, waypoints=waypoints, source=str(path))


def flight_starts_from_bytes(
    data: bytes, sysids: Collection[int], *, source: str = "<tlog>"
) -> dict[int, FlightStart]:
    """Where the flight of each of ``sysids`` began, from the start of its
    log: the log's messages through a :class:`gcs.collect.Collector` until
    each vehicle's start and the count before it are known.

    Every one of ``sysids`` gets a start: one the log does not show began
    at boot (:data:`gcs.delivery.FROM_BOOT`); one whose count before its
    start the log lacks gets ``sent_before`` None. A log cut short or
    corrupted says what it says up to there.
    """
    collector = Collector(waypoints={}, sink=lambda _sample: None)
    wanted = set(sysids)
    scan = TlogScan()
    try:
        for stamp_us, msg in iter_tlog_messages(data, scan, source=source):
            sysid = int(msg.get_srcSystem())
            if sysid not in wanted:
                continue  # our own frames, and vehicles not in the plan
            first_us = stamp_us if scan.first_us is None else scan.first_us
            collector.on_message(sysid, msg, (stamp_us - first_us) / 1e6)
            starts = collector.flight_starts()
            if all(s in starts and starts[s].sent_before is not None for s in wanted):
                break
    except UsageError:
        pass  # a corrupted record: what came before it still holds
    starts = collector.flight_starts()
    return {s: starts.get(s, FROM_BOOT) for s in sorted(wanted)}


def flown_from_bytes(
    data: bytes, sysids: Collection[int], *, source: str = "<tlog>"
) -> frozenset[int]:
    """Which of ``sysids`` the log shows in the air
    (:func:`gcs.flight.is_airborne_report`). A log cut short or corrupted
    says what it says up to there."""
    wanted = set(sysids)
    flown: set[int] = set()
    try:
        for _stamp_us, msg in iter_tlog_messages(data, TlogScan(), source=source):
            sysid = int(msg.get_srcSystem())
            if sysid in wanted and sysid not in flown and is_airborne_report(msg):
                flown.add(sysid)
                if flown == wanted:
                    break
    except UsageError:
        pass  # a corrupted record: what came before it still holds
    return frozenset(flown)


@dataclass(frozen=True, slots=True)
class EarlierFlight:
    """What a flight's log says about it so far (``gcs fly --resume``).

    ``starts``: where each vehicle's flight began
    (:func:`flight_starts_from_bytes`); ``flown``: the vehicles it shows in
    the air (:func:`flown_from_bytes`), None without a log to read (every
    vehicle's flight then began at boot, and none is known to have flown).
    """

    starts: Mapping[int, FlightStart]
    flown: frozenset[int] | None


def read_earlier_flight(path: Path, sysids: Collection[int]) -> EarlierFlight:
    """The :class:`EarlierFlight` in the log at ``path``."""
    try:
        data = read_tlog_bytes(path)
    except UsageError:
        return EarlierFlight(
            starts=dict.fromkeys(sorted(sysids), FROM_BOOT), flown=None
        )
    return EarlierFlight(
        starts=flight_starts_from_bytes(data, sysids, source=str(path)),
        flown=flown_from_bytes(data, sysids, source=str(path)),
    )
