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
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from gcs.collect import Collector
from gcs.flight import WaypointInfo
from gcs.journal import Sample
from gcs.mavlink import GCS_SYSID
from gcs.tlog import TlogScan, iter_tlog_messages, read_tlog_bytes

__all__ = [
    "POLL_S",
    "TlogRead",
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
