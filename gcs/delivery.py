"""Which RSSI samples are missing, and the replay requests that fetch them.

A vehicle whose payload follows the project's delivery convention
(docs/sitl.md, "RSSI delivery") follows each sampling instant with
``NAMED_VALUE_INT name="RSSI_N"``: how many samples it has sent since boot,
up to and including that ``time_boot_ms``. Between two such markers the gcs
therefore knows exactly how many samples it should hold. A window that came
up short (lost on the link, or sent while this gcs was not running) is asked
for again with ``MAV_CMD_USER_1`` (``COMMAND_INT`` x = first, y = last
``time_boot_ms``); the vehicle answers with ``DEBUG_VECT`` replays and the
markers of the window, and duplicates are dropped by the journal key.

:class:`DeliveryLedger` is pure: it is told the samples and markers and the
time, and returns the requests to send. A vehicle that never sends markers
(a payload without the convention) is never asked for anything.
"""

from __future__ import annotations

import bisect
from dataclasses import dataclass, field
from typing import TypeAlias

from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink

__all__ = [
    "REPLAY_COMMAND",
    "REPLAY_REFUSED",
    "DeliveryLedger",
    "ReplayRequest",
    "replay_request",
]

REPLAY_COMMAND: int = mavlink2.MAV_CMD_USER_1
REPLAY_REFUSED = frozenset(
    {
        int(mavlink2.MAV_RESULT_UNSUPPORTED),
        int(mavlink2.MAV_RESULT_DENIED),
        int(mavlink2.MAV_RESULT_FAILED),
    }
)
"""COMMAND_ACK results that say the payload will not replay (TEMPORARILY_REJECTED
is a full queue: ask again later)."""


ReplayRequest: TypeAlias = mavlink2.MAVLink_command_int_message
"""What a replay request is: a ``COMMAND_INT`` of :data:`REPLAY_COMMAND`."""


def replay_request(sysid: int, first_ms: int, last_ms: int) -> ReplayRequest:
    """``COMMAND_INT`` asking ``sysid`` (its autopilot component) to send its
    samples of the window ``first_ms``..``last_ms`` (``time_boot_ms``,
    inclusive) again: x = first, y = last, everything else zero."""
    return mavlink.command_int(sysid, REPLAY_COMMAND, x=first_ms, y=last_ms)


@dataclass(slots=True)
class _Book:
    """One vehicle: samples held, markers not yet verified."""

    times: list[int] = field(default_factory=list)  # one entry per sample
    markers: list[tuple[int, int, float]] = field(default_factory=list)
    verified_ms: int = -1
    verified_n: int = 0
    latest: tuple[int, int] | None = None
    next_ask_s: float = 0.0
    heard_s: float = float("-inf")  # when the latest marker arrived
    # The vehicle counts but refused a replay (an ArduPilot Lua payload that
    # sends RSSI_N but does not answer MAV_CMD_USER_1): never ask again.
    no_replays: bool = False

    def held(self, after_ms: int, upto_ms: int) -> int:
        t = self.times
        return bisect.bisect_right(t, upto_ms) - bisect.bisect_right(t, after_ms)


@dataclass(slots=True)
class DeliveryLedger:
    """Samples held vs samples sent, per vehicle; the replays still needed.

    ``settle_s``: a marker younger than this may have overtaken its own
    samples, so its window is not judged yet. ``retry_s``: how long to wait
    for a replay before asking again. ``max_windows``: requests per vehicle
    per round.
    """

    settle_s: float = 0.3
    retry_s: float = 1.0
    max_windows: int = 16
    books: dict[int, _Book] = field(default_factory=dict)

    def _book(self, sysid: int) -> _Book:
        b = self.books.get(sysid)
        if b is None:
            b = self.books[sysid] = _Book()
        return b

    def sample(self, sysid: int, time_boot_ms: int) -> None:
        """A new (not duplicate) sample arrived."""
        bisect.insort(self._book(sysid).times, time_boot_ms)

    def marker(self, sysid: int, time_boot_ms: int, count: int, now_s: float) -> None:
        """``RSSI_N``: ``count`` samples sent up to and including the time."""
        b = self._book(sysid)
        b.heard_s = max(b.heard_s, now_s)
        if b.latest is None or time_boot_ms >= b.latest[0]:
            b.latest = (time_boot_ms, count)
        if time_boot_ms <= b.verified_ms:
            return
        i = bisect.bisect_left(b.markers, time_boot_ms, key=lambda m: m[0])
        if i < len(b.markers) and b.markers[i][0] == time_boot_ms:
            return
        b.markers.insert(i, (time_boot_ms, count, now_s))

    def _check(self, b: _Book, now_s: float) -> list[tuple[int, int]]:
        """Advance the verified prefix; return the short windows."""
        short: list[tuple[int, int]] = []
        prev_ms, prev_n = b.verified_ms, b.verified_n
        prefix = True
        done = 0
        for t_ms, n, arrived_s in b.markers:
            if now_s - arrived_s < self.settle_s:
                break
            # More than the vehicle counted (not possible unless it rebooted
            # unnoticed) is taken as complete: there is nothing to ask for.
            if b.held(prev_ms, t_ms) < n - prev_n:
                prefix = False
                if short and short[-1][1] == prev_ms:
                    short[-1] = (short[-1][0], t_ms)
                else:
                    short.append((prev_ms + 1, t_ms))
            elif prefix:
                b.verified_ms, b.verified_n = t_ms, n
                done += 1
            prev_ms, prev_n = t_ms, n
        del b.markers[:done]
        return short

    def requests(self, now_s: float) -> list[tuple[int, ReplayRequest]]:
        """``(sysid, COMMAND_INT)`` replay requests due now."""
        out: list[tuple[int, ReplayRequest]] = []
        for sysid, b in sorted(self.books.items()):
            short = self._check(b, now_s)
            if not short or now_s < b.next_ask_s or b.no_replays:
                continue
            b.next_ask_s = now_s + self.retry_s
            for first, last in short[: self.max_windows]:
                out.append((sysid, replay_request(sysid, first, last)))
        return out

    def supports(self, sysid: int) -> bool:
        """Whether ``sysid`` follows the convention: it sent a count and has
        not refused a replay."""
        b = self.books.get(sysid)
        return b is not None and b.latest is not None and not b.no_replays

    def refused(self, sysid: int) -> None:
        """``sysid`` answered a replay request with a refusal: it counts its
        samples but cannot send them again, so lost ones stay lost."""
        self._book(sysid).no_replays = True

    def delivered(self, since_s: float, sysids: set[int]) -> bool:
        """Each of ``sysids`` that counts has counted since ``since_s`` and
        nothing it counted is missing (vehicles that never count pass)."""
        missing = self.missing()
        return all(
            b.heard_s >= since_s and (b.no_replays or not missing.get(s, 0))
            for s, b in self.books.items()
            if s in sysids and b.latest is not None
        )

    def reset(self, sysid: int) -> None:
        """The vehicle rebooted: its counts and times start again. (Markers
        alone cannot tell: a replay's markers also go back in time.)"""
        self.books.pop(sysid, None)

    def sent(self) -> dict[int, int]:
        """Per vehicle, the latest count it announced."""
        return {s: b.latest[1] for s, b in self.books.items() if b.latest is not None}

    def missing(self) -> dict[int, int]:
        """Per vehicle with markers, samples it sent that we do not hold."""
        out = {}
        for s, b in self.books.items():
            if b.latest is not None:
                t_ms, n = b.latest
                out[s] = max(0, n - b.held(-1, t_ms))
        return out
