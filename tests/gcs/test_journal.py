"""gcs.journal: the measurements.jsonl format, durability and crash tolerance,
and the writer thread a flight journals through."""

from __future__ import annotations

import errno
import io
import json
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import pytest

from gcs.errors import UsageError
from gcs.journal import (
    JournalError,
    JournalThread,
    JournalWriteError,
    JournalWriter,
    Sample,
    open_journal,
    read_journal,
    read_journal_keys,
    sample_key,
    sample_to_line,
)

BASE = Sample(
    sysid=2,
    time_boot_ms=81234,
    beacon=5,
    rssi_dbm=-83.125,
    lat_deg=47.41,
    lon_deg=8.55,
    alt_m=100.0,
    seq=7,
    target="T05",
    target_index=4,
    anchor=1,
    hover=True,
    received_s=42.75,
)


def samples(n: int) -> list[Sample]:
    return [replace(BASE, time_boot_ms=BASE.time_boot_ms + 200 * i) for i in range(n)]


def test_line_has_the_documented_keys_in_order() -> None:
    line = sample_to_line(BASE)
    assert line.endswith("}\n")
    assert line.count("\n") == 1
    doc = json.loads(line)
    assert list(doc) == [
        "v", "sysid", "time_boot_ms", "beacon", "rssi_dbm", "lat_deg", "lon_deg",
        "alt_m", "seq", "target", "target_index", "anchor", "hover", "received_s",
    ]  # fmt: skip
    assert doc["v"] == 1


def test_write_then_read_round_trips_and_dedupes(tmp_path: Path) -> None:
    path = tmp_path / "out" / "measurements.jsonl"
    outside = replace(
        BASE, time_boot_ms=1, seq=3, target=None, target_index=None, anchor=None,
        hover=False,
    )  # fmt: skip
    with JournalWriter(path) as j:
        assert j.extend(samples(3)) == 3
        assert j.append(outside)
        assert not j.append(samples(1)[0])  # same key: stored once
    with JournalWriter(path) as j:  # a resumed flight knows what is stored
        assert BASE.key in j
        assert not j.append(BASE)
        assert j.append(replace(BASE, beacon=6))
    got = read_journal(path)
    assert got.samples == (*samples(3), outside, replace(BASE, beacon=6))
    assert got.duplicates == 0
    assert not got.torn_tail
    assert path.read_bytes().count(b"\n") == 5


def test_reader_drops_duplicate_keys(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    path.write_text(sample_to_line(BASE) * 2 + sample_to_line(replace(BASE, beacon=1)))
    got = read_journal(path)
    assert len(got.samples) == 2
    assert got.duplicates == 1


def test_torn_last_line_is_tolerated_and_repaired(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    good = "".join(sample_to_line(s) for s in samples(2))
    path.write_text(good + sample_to_line(samples(3)[2])[:40])
    got = read_journal(path)
    assert got.torn_tail
    assert got.samples == tuple(samples(2))
    with JournalWriter(path) as j:  # the fragment is cut, appending stays clean
        j.append(samples(3)[2])
    assert path.read_text() == good + sample_to_line(samples(3)[2])
    # a complete last record that only lost its LF is kept
    path.write_text(good.rstrip("\n"))
    assert read_journal(path).samples == tuple(samples(2))
    with JournalWriter(path) as j:
        j.append(samples(3)[2])
    assert read_journal(path).samples == tuple(samples(3))


def test_bad_lines_are_reported_with_file_and_line(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    lines = [sample_to_line(s) for s in samples(4)]
    lines[1] = "{not json\n"
    lines[2] = lines[2].replace('"sysid": 2', '"sysid": "2"')
    path.write_text("".join(lines))
    with pytest.raises(JournalError) as info:
        read_journal(path)
    text = str(info.value)
    assert f"{path}:2: not JSON" in text
    assert f"{path}:3: sysid must be an integer" in text
    assert isinstance(info.value, UsageError)
    assert info.value.exit_code == 2


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d.pop("hover"), "missing key"),
        (lambda d: d.update(v=2), "version"),
        (lambda d: d.update(rssi_dbm=float("nan")), "rssi_dbm"),
        (lambda d: d.update(anchor=1.5), "anchor"),
        (lambda d: d.update(hover=1), "hover"),
        (lambda d: d.update(lat_deg=91.0), "out of range"),
    ],
)
def test_each_field_is_checked(tmp_path: Path, edit: object, message: str) -> None:
    doc = json.loads(sample_to_line(BASE))
    edit(doc)  # type: ignore[operator]
    path = tmp_path / "m.jsonl"
    path.write_text(json.dumps(doc) + "\n")
    with pytest.raises(JournalError, match=message):
        read_journal(path)


def test_unknown_keys_are_ignored_and_a_missing_file_is_an_error(
    tmp_path: Path,
) -> None:
    path = tmp_path / "m.jsonl"
    doc = json.loads(sample_to_line(BASE))
    doc["snr_db"] = 12.0
    path.write_text(json.dumps(doc) + "\n")
    assert read_journal(path).samples == (BASE,)
    with pytest.raises(JournalError, match="no such file"):
        read_journal(tmp_path / "absent.jsonl")


class _FullDisk(io.BytesIO):
    """A journal file on a disk that has just filled up."""

    def write(self, data: Any) -> int:
        raise OSError(errno.ENOSPC, "No space left on device")


def fill_the_disk(journal: JournalThread) -> None:
    """From now on every write of ``journal``'s writer fails."""
    assert journal.writer._file is not None
    journal.writer._file.close()
    journal.writer._file = _FullDisk()


def test_a_journal_writer_that_died_fails_the_next_append(tmp_path: Path) -> None:
    """The writer thread stops on a failed write; the flight hears it at the
    next append, not only when it lands and closes the journal."""
    path = tmp_path / "measurements.jsonl"
    journal = open_journal(path)
    journal.append(BASE)
    journal.close()
    journal = open_journal(path)
    fill_the_disk(journal)
    journal.append(samples(2)[1])  # queued; the thread's write fails
    deadline = time.monotonic() + 5.0
    with pytest.raises(JournalWriteError) as info:  # noqa: PT012
        while time.monotonic() < deadline:
            journal.append(samples(3)[2])
            time.sleep(0.01)
    assert time.monotonic() < deadline
    assert str(path) in str(info.value)
    assert "No space left on device" in str(info.value)
    assert info.value.exit_code == 1
    with pytest.raises(JournalWriteError):  # and every append after it
        journal.append(samples(4)[3])
    journal.close()  # already said: closes quietly
    assert read_journal(path).samples == (BASE,)


def test_close_reports_a_failure_no_append_reported(tmp_path: Path) -> None:
    journal = open_journal(tmp_path / "m.jsonl")
    fill_the_disk(journal)
    journal.append(BASE)
    with pytest.raises(JournalWriteError, match=r"m\.jsonl: cannot write"):
        journal.close()
    closed = open_journal(tmp_path / "n.jsonl")
    closed.close()
    with pytest.raises(RuntimeError, match="closed"):
        closed.append(BASE)


def test_journal_keys_and_last_time_of_a_resumed_flight(tmp_path: Path) -> None:
    path = tmp_path / "m.jsonl"
    assert read_journal_keys(path) == (set(), 0.0)
    later = replace(BASE, beacon=6, received_s=50.5)
    path.write_text(sample_to_line(BASE) + sample_to_line(later) + '{"v": 1, "sy')
    keys, last = read_journal_keys(path)
    assert keys == {BASE.key, later.key} == {sample_key(2, 81234, 5), (2, 81234, 6)}
    assert last == 50.5
