"""The RSSI payload's onboard record and its replay service.

A UDP link loses samples, and a gcs that crashed hears nothing until it
comes back. So the payload keeps what it sent, like a payload logging to its
own card, and announces how much (docs/sitl.md, "RSSI delivery"):

- after the samples of each sampling instant, ``NAMED_VALUE_INT
  name="RSSI_N"``: ``value`` = samples sent since boot up to and including
  this instant, ``time_boot_ms`` = the instant. The latest one is repeated as
  a 1 Hz stream, so a gcs that lost it, or just connected, still learns it;
- on ``MAV_CMD_USER_1`` (``COMMAND_INT`` x = first, y = last ``time_boot_ms``,
  inclusive; ``COMMAND_LONG`` param5/param6 the same) it acknowledges, sends
  the ``RSSI_N`` marker of the latest instant before the window (the count
  the window starts from; ``time_boot_ms`` 0 and count 0 when there is
  none), then again every sample of the window, each as one ``DEBUG_VECT``
  (``name`` = ``RSSI<beacon>``, ``time_usec`` = ``time_boot_ms`` x 1000,
  ``x`` = dBm, ``y`` = the mission item it hovered at), each instant followed
  by its ``RSSI_N`` marker. A replayed sample carries its mission item
  because the gcs may have missed the ``MISSION_CURRENT`` of that time.

Between two markers the gcs knows exactly how many samples it should hold,
so it asks only for the windows that came up short. The count runs from
boot, over every flight flown since; the marker before a window tells a gcs
that missed the count before its own flight how many of it were earlier
flights' samples.
"""

from __future__ import annotations

import bisect
from collections import deque
from dataclasses import dataclass, field
from typing import TypeAlias

from pymavlink.dialects.v20 import common as mavlink2

__all__ = ["COUNT_NAME", "REPLAY_COMMAND", "Instant", "PayloadLog"]

COUNT_NAME = b"RSSI_N"
REPLAY_COMMAND: int = mavlink2.MAV_CMD_USER_1
REPLAY_PER_TICK = 200
"""Replay messages sent per simulator tick, so a replay never floods the link."""
REPLAY_BACKLOG = 50_000
"""A replay request that would queue more than this is rejected (retry later)."""

Message: TypeAlias = mavlink2.MAVLink_message
"""A common-dialect message the payload sends (sitl has no gcs.mavlink)."""


@dataclass(frozen=True, slots=True)
class Instant:
    """One sampling instant: its time, mission item, samples and the count."""

    time_boot_ms: int
    seq: int
    samples: tuple[tuple[int, float], ...]  # (beacon number, dBm)
    cumulative: int


def _time(inst: Instant) -> int:
    return inst.time_boot_ms


@dataclass(slots=True)
class PayloadLog:
    """What the payload sent since boot, and the replays still to send."""

    instants: list[Instant] = field(default_factory=list)
    backlog: deque[Message] = field(default_factory=deque)

    @property
    def sent(self) -> int:
        return self.instants[-1].cumulative if self.instants else 0

    def record(
        self, time_boot_ms: int, seq: int, samples: tuple[tuple[int, float], ...]
    ) -> list[Message]:
        """Log one instant; return its live messages (samples, then marker)."""
        inst = Instant(time_boot_ms, seq, samples, self.sent + len(samples))
        self.instants.append(inst)
        out: list[Message] = [
            mavlink2.MAVLink_named_value_float_message(
                time_boot_ms=time_boot_ms, name=f"RSSI{b}".encode(), value=dbm
            )
            for b, dbm in samples
        ]
        out.append(self.marker(inst))
        return out

    def marker(
        self, inst: Instant | None = None
    ) -> mavlink2.MAVLink_named_value_int_message:
        """The ``RSSI_N`` count of ``inst`` (default the latest instant)."""
        if inst is None:
            inst = self.instants[-1] if self.instants else Instant(0, 0, (), 0)
        return mavlink2.MAVLink_named_value_int_message(
            time_boot_ms=inst.time_boot_ms, name=COUNT_NAME, value=inst.cumulative
        )

    def replay(self, first_ms: int, last_ms: int) -> bool:
        """Queue the count before ``[first_ms, last_ms]`` and the window's
        instants; False if too many."""
        lo = bisect.bisect_left(self.instants, first_ms, key=_time)
        hi = bisect.bisect_right(self.instants, last_ms, key=_time)
        window = self.instants[lo:hi]
        size = 1 + sum(len(i.samples) + 1 for i in window)
        if len(self.backlog) + size > REPLAY_BACKLOG:
            return False
        # The count the window starts from: what was sent before it.
        self.backlog.append(
            self.marker(self.instants[lo - 1] if lo else Instant(0, 0, (), 0))
        )
        for inst in window:
            for b, dbm in inst.samples:
                self.backlog.append(
                    mavlink2.MAVLink_debug_vect_message(
                        name=f"RSSI{b}".encode(),
                        time_usec=inst.time_boot_ms * 1000,
                        x=dbm,
                        y=float(inst.seq),
                        z=0.0,
                    )
                )
            self.backlog.append(self.marker(inst))
        return True

    def drain(self, limit: int = REPLAY_PER_TICK) -> list[Message]:
        """Up to ``limit`` queued replay messages."""
        n = min(limit, len(self.backlog))
        return [self.backlog.popleft() for _ in range(n)]
