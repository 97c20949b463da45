"""The MAVLink telemetry log (``.tlog``): write it, and read its messages back.

A ``.tlog`` (MAVProxy, QGroundControl, Mission Planner, our
``out/flight.tlog``) is a sequence of records, each an 8-byte big-endian
timestamp (microseconds since the Unix epoch) followed by one MAVLink 1 or 2
frame; pymavlink's ``mavutil.mavlink_connection("x.tlog")`` replays it.

:class:`TlogWriter` appends the frames of a flight (``gcs fly``; both ways,
see docs/architecture.md); :func:`iter_tlog_messages` yields every decodable
message of a log with its timestamp, for the readers of a log:
:mod:`gcs.tlog_samples` (RSSI samples, replayed through the flight's
collector) and :mod:`gcs.flight_log` (energy calibration). Frame boundaries
and decoding are :mod:`gcs.frames`'s.

A record cut short at the end of the file (a crash while logging) ends the
log; garbage elsewhere is an error naming the file and byte offset.
"""

from __future__ import annotations

import os
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import IO

from gcs.errors import UsageError
from gcs.frames import FrameDecoder, frame_length
from gcs.inputs import read_input_bytes
from gcs.mavlink import Message

__all__ = [
    "TlogScan",
    "TlogWriter",
    "complete_tlog_length",
    "iter_tlog_messages",
    "read_tlog_bytes",
]

_STAMP = 8  # bytes of the record's timestamp


def _record_length(data: bytes, offset: int) -> int | None:
    """Length of the record at ``offset`` (stamp + frame); None if it is cut
    short by the end of ``data``.

    Raises
    ------
    ValueError
        The byte after the stamp does not start a MAVLink frame.
    """
    n = frame_length(data, offset + _STAMP)
    if n is None or offset + _STAMP + n > len(data):
        return None
    return _STAMP + n


def complete_tlog_length(data: bytes) -> int:
    """Length of the leading run of whole records (timestamp + MAVLink frame)."""
    p = 0
    while p < len(data):
        try:
            n = _record_length(data, p)
        except ValueError:
            break
        if n is None:
            break
        p += n
    return p


class TlogWriter:
    """Append frames to a .tlog (8-byte big-endian µs timestamp + frame).

    Appending to an existing log (``gcs fly --resume``) first cuts a record
    torn by a crash, so the log stays replayable. The file is flushed at
    least every :attr:`flush_s` seconds of traffic.
    """

    flush_s = 0.5

    def __init__(self, path: Path) -> None:
        path.parent.mkdir(parents=True, exist_ok=True)
        self.path = path
        if path.exists():
            data = path.read_bytes()
            keep = complete_tlog_length(data)
            if keep < len(data):
                with path.open("r+b") as f:
                    f.truncate(keep)
        self._f: IO[bytes] = path.open("ab")
        self.frames = 0
        self._flushed_s = 0.0

    def write(self, wall_s: float, frame: bytes) -> None:
        self._f.write(struct.pack(">Q", int(wall_s * 1e6)) + frame)
        self.frames += 1
        if wall_s - self._flushed_s >= self.flush_s:
            self._f.flush()
            self._flushed_s = wall_s

    def flush(self) -> None:
        self._f.flush()

    def close(self) -> None:
        if not self._f.closed:
            self._f.flush()
            os.fsync(self._f.fileno())
            self._f.close()


@dataclass(slots=True)
class TlogScan:
    """Counters of one pass of :func:`iter_tlog_messages`, filled as it goes.

    ``frames`` records read, ``bad_frames`` frames with a bad CRC or of an
    unknown type, ``truncated`` true if the last record was cut short,
    ``first_us`` the timestamp of the first decodable frame (µs).
    """

    frames: int = 0
    bad_frames: int = 0
    truncated: bool = False
    first_us: int | None = None


def iter_tlog_messages(
    data: bytes, scan: TlogScan, *, source: str = "<tlog>"
) -> Iterator[tuple[int, Message]]:
    """``(timestamp µs, message)`` for every decodable message of tlog ``data``.

    One :class:`gcs.frames.FrameDecoder` per call. Bad frames are counted in
    ``scan`` and skipped; a torn last record ends the pass
    (``scan.truncated``).

    Raises
    ------
    UsageError
        ``SOURCE: byte OFFSET: ...`` when a record does not start a MAVLink
        frame (not a tlog, or corrupted).
    """
    decoder = FrameDecoder()
    off = 0
    while off < len(data):
        try:
            n = _record_length(data, off)
        except ValueError as err:
            raise UsageError(
                f"{source}: byte {off + _STAMP}: {err}; is this a .tlog "
                "(8-byte timestamp + frame per record)?"
            ) from None
        if n is None:
            scan.truncated = True
            return
        stamp_us = int.from_bytes(data[off : off + _STAMP], "big")
        msgs = decoder.decode(data[off + _STAMP : off + n])
        off += n
        scan.frames += 1
        scan.bad_frames = decoder.bad_frames + decoder.unknown_frames
        if msgs and scan.first_us is None:
            scan.first_us = stamp_us
        for msg in msgs:
            yield stamp_us, msg


def read_tlog_bytes(path: Path) -> bytes:
    """The bytes of the log at ``path``.

    Raises
    ------
    UsageError
        The file does not exist or cannot be read (the message names it).
    """
    return read_input_bytes(path)
