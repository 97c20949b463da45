"""What the flight commands show on stderr: messages, transfer progress, the live table.

:class:`Console` is the command line's side of the library's progress
callbacks (``say``, ``progress``, ``show`` in :mod:`gcs.session` and
:mod:`gcs.fleet_flight`). Messages are plain lines everywhere; on a terminal
the mission transfers are one line redrawn in place (``upload 1:12/14 2:ok``)
and the flight's live table is redrawn in place below the last message.
"""

from __future__ import annotations

import sys
from collections.abc import Callable, Mapping
from typing import TextIO

from gcs.mission_client import Transfer, Upload

__all__ = ["Console"]


class Console:
    """stderr (or ``stream``) for one command."""

    def __init__(self, stream: TextIO | None = None) -> None:
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self._table_lines = 0  # lines of the table drawn last, to redraw over
        self._partial = False  # a progress line without its newline yet

    def say(self, text: str) -> None:
        """One message; the next table is drawn below it."""
        if self._partial:
            self.stream.write("\n")
            self._partial = False
        self.stream.write(text + "\n")
        self.stream.flush()
        self._table_lines = 0

    def progress(self, label: str, transfers: Mapping[int, Transfer]) -> None:
        """The transfers on one line, redrawn in place (terminals only)."""
        if not self.tty:
            return
        cells = []
        for sysid, t in sorted(transfers.items()):
            done, total = t.progress
            mark = "!" if t.error else ("ok" if t.done else f"{done}/{total}")
            if isinstance(t, Upload) and t.waiting and not t.done:
                mark = f"not ready {t.not_ready_s:.0f}s"
            cells.append(f"{sysid}:{mark}")
        finished = all(t.done for t in transfers.values())
        self.stream.write(f"\r{label} " + " ".join(cells) + ("\n" if finished else ""))
        self.stream.flush()
        self._partial = not finished

    def table(self, text: str) -> None:
        """Draw ``text`` over the table drawn last (on a terminal)."""
        if self.tty and self._table_lines:
            self.stream.write(f"\x1b[{self._table_lines}F\x1b[J")
        self.stream.write(text + "\n")
        self.stream.flush()
        self._table_lines = text.count("\n") + 1

    @property
    def show(self) -> Callable[[str], None] | None:
        """:meth:`table` on a terminal; None elsewhere (no live table)."""
        return self.table if self.tty else None

    @property
    def transfers(self) -> Callable[[str, Mapping[int, Transfer]], None] | None:
        """:meth:`progress` on a terminal; None elsewhere."""
        return self.progress if self.tty else None
