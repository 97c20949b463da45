"""The measurement journal, ``out/measurements.jsonl``: one RSSI sample per line.

Format (version 1; UTF-8, one JSON object per line, LF)::

    {"v": 1, "sysid": 2, "time_boot_ms": 81234, "beacon": 5, "rssi_dbm": -83.1,
     "lat_deg": 47.41, "lon_deg": 8.55, "alt_m": 100.0, "seq": 7,
     "target": "T05", "target_index": 4, "anchor": 1, "hover": true,
     "received_s": 42.7}

- ``alt_m`` is the vehicle's altitude relative to home (GLOBAL_POSITION_INT
  ``relative_alt`` interpolated at ``time_boot_ms``); ``lat_deg``/``lon_deg``
  its position then.
- ``seq`` is the mission item current at that time; ``target``,
  ``target_index`` and ``anchor`` come from the plan's waypoint map when the
  vehicle was at a measurement waypoint (``hover`` true), else null/false.
- ``beacon`` is the ``N`` of ``RSSI<N>``: the target's 1-based CSV row order.
- ``received_s``: GCS monotonic seconds since the flight started.

A sample's identity is ``(sysid, time_boot_ms, beacon)`` (:func:`sample_key`,
:attr:`Sample.key`: the one definition every reader and writer dedupes by):
a retransmitted, duplicated or replayed sample has the same key and is
stored once.

The writer flushes and fsyncs every line, so a crash loses at most the line
being written; the reader tolerates that torn last line (no LF, not JSON) and
reports any other bad line as ``FILE:LINE: what``. Unknown keys are ignored
(a later writer may add fields); missing or mistyped ones are errors.

During a flight the writer runs on its own thread (:class:`JournalThread`,
:func:`open_journal`), so an fsync never delays the reading of the links; a
write that fails stops it, and the next :meth:`JournalThread.append` raises
:class:`JournalWriteError` naming the file.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import queue
import threading
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from types import TracebackType
from typing import Any, BinaryIO

from gcs.errors import MissionFailedError, UsageError
from planner.jsontext import decode_json

__all__ = [
    "JOURNAL_VERSION",
    "JournalError",
    "JournalRead",
    "JournalThread",
    "JournalWriteError",
    "JournalWriter",
    "Sample",
    "SampleKey",
    "open_journal",
    "read_journal",
    "read_journal_keys",
    "sample_from_dict",
    "sample_key",
    "sample_to_line",
]

JOURNAL_VERSION = 1
_MAX_REPORTED = 20


class JournalError(UsageError):
    """A journal line that is not a valid sample (exit 2); lists ``FILE:LINE``s."""

    def __init__(self, problems: Iterable[str]) -> None:
        self.problems = tuple(problems)
        shown = list(self.problems[:_MAX_REPORTED])
        more = len(self.problems) - len(shown)
        if more:
            shown.append(f"... and {more} more bad line(s)")
        super().__init__("\n".join(shown))


class JournalWriteError(MissionFailedError):
    """The journal could not be written during a flight (exit 1); names the file."""


SampleKey = tuple[int, int, int]
"""``(sysid, time_boot_ms, beacon)``: what makes two samples the same sample."""


def sample_key(sysid: int, time_boot_ms: int, beacon: int) -> SampleKey:
    """The dedupe key of a sample (also of one not yet geotagged)."""
    return (sysid, time_boot_ms, beacon)


@dataclass(frozen=True, slots=True, kw_only=True)
class Sample:
    """One geotagged, attributed RSSI sample (one journal line)."""

    sysid: int
    time_boot_ms: int
    beacon: int
    rssi_dbm: float
    lat_deg: float
    lon_deg: float
    alt_m: float
    seq: int | None
    target: str | None
    target_index: int | None
    anchor: int | None
    hover: bool
    received_s: float

    @property
    def key(self) -> SampleKey:
        """The dedupe key (:func:`sample_key`)."""
        return sample_key(self.sysid, self.time_boot_ms, self.beacon)


_INT = ("sysid", "time_boot_ms", "beacon")
_FLOAT = ("rssi_dbm", "lat_deg", "lon_deg", "alt_m", "received_s")
_OPT_INT = ("seq", "target_index", "anchor")
_ORDER = (
    "v",
    "sysid",
    "time_boot_ms",
    "beacon",
    "rssi_dbm",
    "lat_deg",
    "lon_deg",
    "alt_m",
    "seq",
    "target",
    "target_index",
    "anchor",
    "hover",
    "received_s",
)


def sample_to_line(sample: Sample) -> str:
    """One journal line (with its LF), keys in the documented order."""
    doc: dict[str, Any] = {"v": JOURNAL_VERSION}
    for key in _ORDER[1:]:
        doc[key] = getattr(sample, key)
    return json.dumps(doc, ensure_ascii=False, allow_nan=False) + "\n"


def _is_int(v: object) -> bool:
    return isinstance(v, int) and not isinstance(v, bool)


def sample_from_dict(doc: object) -> Sample:
    """Validate one decoded line.

    Raises
    ------
    ValueError
        Saying which key is missing or of the wrong type.
    """
    if not isinstance(doc, dict):
        raise ValueError("not a JSON object")
    missing = [k for k in _ORDER if k not in doc]
    if missing:
        raise ValueError(f"missing key(s) {', '.join(missing)}")
    if doc["v"] != JOURNAL_VERSION:
        raise ValueError(f"version {doc['v']!r}; this gcs reads v {JOURNAL_VERSION}")
    for k in _INT:
        if not _is_int(doc[k]):
            raise ValueError(f"{k} must be an integer, got {doc[k]!r}")
    for k in _FLOAT:
        v = doc[k]
        if not (_is_int(v) or isinstance(v, float)) or not math.isfinite(v):
            raise ValueError(f"{k} must be a finite number, got {v!r}")
    for k in _OPT_INT:
        if doc[k] is not None and not _is_int(doc[k]):
            raise ValueError(f"{k} must be an integer or null, got {doc[k]!r}")
    if doc["target"] is not None and not isinstance(doc["target"], str):
        raise ValueError(f"target must be a string or null, got {doc['target']!r}")
    if not isinstance(doc["hover"], bool):
        raise ValueError(f"hover must be true or false, got {doc['hover']!r}")
    if not (-90 <= doc["lat_deg"] <= 90 and -180 <= doc["lon_deg"] <= 180):
        raise ValueError("lat_deg/lon_deg out of range")
    return Sample(
        sysid=doc["sysid"],
        time_boot_ms=doc["time_boot_ms"],
        beacon=doc["beacon"],
        rssi_dbm=float(doc["rssi_dbm"]),
        lat_deg=float(doc["lat_deg"]),
        lon_deg=float(doc["lon_deg"]),
        alt_m=float(doc["alt_m"]),
        seq=doc["seq"],
        target=doc["target"],
        target_index=doc["target_index"],
        anchor=doc["anchor"],
        hover=doc["hover"],
        received_s=float(doc["received_s"]),
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class JournalRead:
    """What :func:`read_journal` found.

    ``samples`` are unique by key, first occurrence kept, in file order;
    ``duplicates`` counts the lines dropped as repeats; ``torn_tail`` is true
    when the last line was cut short by a crash (and ignored).
    """

    samples: tuple[Sample, ...]
    duplicates: int
    torn_tail: bool
    lines: int


def _split(data: bytes) -> tuple[list[bytes], bytes | None]:
    """Complete lines, and the unterminated tail (None if the data ends in LF)."""
    parts = data.split(b"\n")
    tail = parts.pop()
    return parts, (tail if tail else None)


def _parse_line(raw: bytes) -> Sample:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError as err:
        raise ValueError("not UTF-8") from err
    try:
        doc = decode_json(text)
    except json.JSONDecodeError as err:
        raise ValueError(f"not JSON ({err.msg} at column {err.colno})") from err
    return sample_from_dict(doc)


def read_journal(path: Path) -> JournalRead:
    """Read a journal, dedupe by key, tolerate a torn last line.

    Raises
    ------
    JournalError
        If the file cannot be read or any line other than an unterminated
        last one is bad; every bad line is listed as ``FILE:LINE: what``.
    """
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        raise JournalError([f"{path}: no such file"]) from None
    except OSError as err:
        raise JournalError([f"{path}: cannot read ({err.strerror})"]) from None
    lines, tail = _split(data)
    problems: list[str] = []
    samples: list[Sample] = []
    seen: set[SampleKey] = set()
    duplicates = 0
    torn = False

    def take(sample: Sample) -> None:
        nonlocal duplicates
        if sample.key in seen:
            duplicates += 1
            return
        seen.add(sample.key)
        samples.append(sample)

    for number, raw in enumerate(lines, start=1):
        try:
            take(_parse_line(raw.rstrip(b"\r")))
        except ValueError as err:
            problems.append(f"{path}:{number}: {err}")
    if tail is not None:
        try:
            take(_parse_line(tail))
        except ValueError:
            torn = True  # the line being written when the writer died
    if problems:
        raise JournalError(problems)
    return JournalRead(
        samples=tuple(samples),
        duplicates=duplicates,
        torn_tail=torn,
        lines=len(lines) + (tail is not None),
    )


class JournalWriter:
    """Append samples to a journal, one fsynced line each; skips known keys.

    Opening an existing journal reads its keys (so a resumed flight does not
    store a sample twice) and repairs a torn last line: a complete record
    missing only its LF gets the LF, a fragment is cut off.

    Use as a context manager::

        with JournalWriter(out / "measurements.jsonl") as journal:
            journal.append(sample)
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self._seen: set[SampleKey] = set()
        self._file: BinaryIO | None = None

    def __enter__(self) -> JournalWriter:
        self.open()
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def open(self) -> None:
        """Open for appending (creating the file and its folder if needed)."""
        self.path.parent.mkdir(parents=True, exist_ok=True)
        f = open(self.path, "a+b")  # noqa: SIM115 - closed by close()
        try:
            f.seek(0)
            data = f.read()
            lines, tail = _split(data)
            for raw in lines:
                try:
                    self._seen.add(_parse_line(raw.rstrip(b"\r")).key)
                except ValueError:
                    continue  # read_journal reports it; appending stays safe
            if tail is not None:
                try:
                    self._seen.add(_parse_line(tail).key)
                    f.write(b"\n")
                except ValueError:
                    f.truncate(len(data) - len(tail))
                f.flush()
                os.fsync(f.fileno())
        except BaseException:
            f.close()
            raise
        self._file = f

    def close(self) -> None:
        if self._file is not None:
            self._file.close()
            self._file = None

    def __contains__(self, key: object) -> bool:
        return key in self._seen

    def append(self, sample: Sample) -> bool:
        """Write ``sample`` durably; False (and nothing written) if its key is known."""
        if self._file is None:
            raise RuntimeError("JournalWriter is not open")
        if sample.key in self._seen:
            return False
        self._file.write(sample_to_line(sample).encode("utf-8"))
        self._file.flush()
        os.fsync(self._file.fileno())
        self._seen.add(sample.key)
        return True

    def extend(self, samples: Iterable[Sample]) -> int:
        """Append several samples; returns how many were new."""
        return sum(self.append(s) for s in samples)


def read_journal_keys(path: Path) -> tuple[set[SampleKey], float]:
    """Keys of an existing journal and its largest ``received_s`` (a resumed
    flight's starting point; a torn last line is ignored, see
    :func:`read_journal`)."""
    if not path.exists():
        return set(), 0.0
    read = read_journal(path)
    last = max((x.received_s for x in read.samples), default=0.0)
    return {x.key for x in read.samples}, last


class JournalThread:
    """A :class:`JournalWriter` on its own thread.

    Every line is still flushed and fsynced on its own, but the driver's loop
    only queues the sample, so an fsync (milliseconds each) never delays the
    reading of the links. :meth:`close` writes what is queued, then closes.

    A write that fails (a full disk, a removed drive) stops the thread. From
    then on every :meth:`append` raises :class:`JournalWriteError` naming the
    file, so the flight learns it at once instead of measuring on into a
    journal that no longer records; :meth:`close` raises it too unless an
    append already did.
    """

    def __init__(self, path: Path) -> None:
        self.path = path
        self.writer = JournalWriter(path)
        self.writer.open()
        self._queue: queue.SimpleQueue[Sample | None] = queue.SimpleQueue()
        self.error: BaseException | None = None
        self._reported = False
        self._closed = False
        self._thread = threading.Thread(target=self._run, name="journal", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while True:
            batch = [self._queue.get()]
            with contextlib.suppress(queue.Empty):
                while len(batch) < 512:
                    batch.append(self._queue.get_nowait())
            samples = [s for s in batch if s is not None]
            try:
                # One call per batch: a group-committing extend() (one fsync
                # for the batch) would remove the backlog under heavy traffic.
                self.writer.extend(samples)
            except BaseException as err:  # raised by the next append() or close()
                self.error = err
                return
            if len(samples) < len(batch):
                return

    def _failure(self) -> JournalWriteError:
        err = self.error
        what = (
            err.strerror
            if isinstance(err, OSError) and err.strerror
            else str(err) or type(err).__name__
        )
        self._reported = True
        return JournalWriteError(
            f"{self.path}: cannot write the journal ({what}); the samples from "
            "here on are not in it: fix that, then 'gcs fly --resume' collects "
            "the rest"
        )

    def append(self, sample: Sample) -> None:
        """Queue ``sample`` for writing.

        Raises
        ------
        JournalWriteError
            The writer thread stopped on a failed write (chained to it).
        RuntimeError
            The journal was closed.
        """
        if self.error is not None:
            raise self._failure() from self.error
        if self._closed:
            raise RuntimeError(f"{self.path}: journal closed")
        self._queue.put(sample)

    def close(self) -> None:
        """Write what is queued, then close the file.

        Raises
        ------
        JournalWriteError
            A write failed and no :meth:`append` has said so yet.
        """
        self._closed = True
        if self._thread.is_alive():
            self._queue.put(None)
            self._thread.join()
        self.writer.close()
        if self.error is not None and not self._reported:
            raise self._failure() from self.error


def open_journal(path: Path) -> JournalThread:
    """The journal of a flight: a :class:`JournalWriter` on a writer thread."""
    return JournalThread(path)


def iter_lines(samples: Iterable[Sample]) -> Iterator[str]:
    """Journal text for ``samples`` (tests, tools)."""
    for s in samples:
        yield sample_to_line(s)
