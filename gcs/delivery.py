"""Which RSSI samples are missing, and the replay requests that fetch them.

A vehicle whose payload follows the project's delivery convention
(docs/sitl.md, "RSSI delivery") follows each sampling instant with
``NAMED_VALUE_INT name="RSSI_N"``: how many samples it has sent since boot,
up to and including that ``time_boot_ms``. Between two such markers the gcs
therefore knows exactly how many samples it should hold. A window that came
up short (lost on the link, or sent while this gcs was not running) is asked
for again with ``MAV_CMD_USER_1`` (``COMMAND_INT`` x = first, y = last
``time_boot_ms``); the vehicle answers with ``DEBUG_VECT`` replays and the
markers of the window (the first of them the count *before* the window),
and duplicates are dropped by the journal key.

The count runs from boot, and a vehicle that stays powered flies several
flights on one count. So the ledger judges only the vehicle's current
flight (:meth:`DeliveryLedger.begin_flight`): samples at or before the
flight's start (:class:`FlightStart`, a ``time_boot_ms``) are an earlier
flight's; the latest marker at or before it says how many of the count they
are, so they are neither counted as missing nor asked for. Until a vehicle's
flight begins (:meth:`DeliveryLedger.await_flight`: it is on the ground
before it) nothing it sent is asked for. A vehicle the ledger was told
nothing about is judged from boot.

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
    "FROM_BOOT",
    "REPLAY_COMMAND",
    "REPLAY_REFUSED",
    "DeliveryLedger",
    "FlightStart",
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


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightStart:
    """Where a vehicle's current flight begins on its own clock.

    ``after_ms``: its samples are those taken after this ``time_boot_ms``
    (-1: every sample since boot); ``sent_before``: the payload's count at
    ``after_ms`` (the latest ``RSSI_N`` at or before it), the samples of
    earlier flights, or None while no such marker was heard.
    """

    after_ms: int
    sent_before: int | None = None

    def __post_init__(self) -> None:
        if self.after_ms < -1:
            raise ValueError(f"after_ms must be >= -1, got {self.after_ms}")
        if self.sent_before is not None and self.sent_before < 0:
            raise ValueError(f"sent_before must be >= 0, got {self.sent_before}")


FROM_BOOT = FlightStart(after_ms=-1, sent_before=0)
"""A flight that began at boot: every sample the vehicle counted is its."""


@dataclass(slots=True)
class _Book:
    """One vehicle: samples held, markers not yet verified.

    ``after_ms`` None: the vehicle's flight has not begun (nothing is
    judged); else the verified prefix starts at ``after_ms`` with
    ``before_n``, the count before the flight (None while unknown: then the
    prefix cannot move on).
    """

    times: list[int] = field(default_factory=list)  # one entry per sample
    markers: list[tuple[int, int, float]] = field(default_factory=list)
    after_ms: int | None = -1
    before_n: int | None = 0
    verified_ms: int = -1
    verified_n: int | None = 0
    latest: tuple[int, int] | None = None
    next_ask_s: float = 0.0
    heard_s: float = float("-inf")  # when the latest marker arrived
    # The vehicle counts but refused a replay (an ArduPilot Lua payload that
    # sends RSSI_N but does not answer MAV_CMD_USER_1): never ask again.
    no_replays: bool = False

    def held(self, after_ms: int, upto_ms: int) -> int:
        t = self.times
        return bisect.bisect_right(t, upto_ms) - bisect.bisect_right(t, after_ms)

    def earlier(self, time_boot_ms: int, count: int) -> bool:
        """Whether a marker is of an earlier flight; if so its count may be
        the one the flight starts from (the largest such: counts only grow).
        The prefix moves on only from the right count (a smaller one makes
        the first window look short), so it is still at ``after_ms`` here."""
        if self.after_ms is None or time_boot_ms > self.after_ms:
            return False
        self.before_n = max(self.before_n or 0, count)
        if self.verified_ms == self.after_ms:
            self.verified_n = self.before_n
        return True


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
        if b.earlier(time_boot_ms, count) or time_boot_ms <= b.verified_ms:
            return
        i = bisect.bisect_left(b.markers, time_boot_ms, key=lambda m: m[0])
        if i < len(b.markers) and b.markers[i][0] == time_boot_ms:
            return
        b.markers.insert(i, (time_boot_ms, count, now_s))

    def _check(self, b: _Book, now_s: float) -> list[tuple[int, int]]:
        """Advance the verified prefix; return the short windows."""
        short: list[tuple[int, int]] = []
        prev_ms, prev_n = b.verified_ms, b.verified_n
        if prev_n is None:
            # The count before the flight is unknown, so no window can be
            # judged yet. A replay starts with the count before its window:
            # the (empty) window just after the flight's start asks for it.
            settled = any(now_s - m[2] >= self.settle_s for m in b.markers)
            return [(prev_ms + 1, prev_ms + 1)] if settled else []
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
            if b.after_ms is None:
                continue  # on the ground before its flight: nothing is ours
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

    def await_flight(self, sysid: int) -> None:
        """``sysid`` is on the ground before its flight: everything it sent
        so far is an earlier flight's, so nothing is asked for until
        :meth:`begin_flight` (its markers are kept: one of them will say the
        count the flight starts from)."""
        b = self._book(sysid)
        b.after_ms = b.before_n = b.verified_n = None
        b.verified_ms = -1

    def begin_flight(self, sysid: int, start: FlightStart) -> None:
        """``sysid``'s flight began at ``start``: judge only what it sent
        after ``start.after_ms``; the markers at or before it (those heard
        already and any that come later) give the count before the flight,
        unless ``start.sent_before`` already does."""
        b = self._book(sysid)
        b.after_ms = b.verified_ms = start.after_ms
        b.before_n = b.verified_n = start.sent_before
        b.markers = [m for m in b.markers if not b.earlier(m[0], m[1])]

    def flight_start(self, sysid: int) -> FlightStart | None:
        """Where ``sysid``'s flight began (None: not begun or never told),
        with the count before it as far as it is known."""
        b = self.books.get(sysid)
        if b is None or b.after_ms is None:
            return None
        return FlightStart(after_ms=b.after_ms, sent_before=b.before_n)

    def counted_by(self, sysid: int, time_boot_ms: int) -> int | None:
        """The largest count ``sysid`` announced for a time at or before
        ``time_boot_ms``, among the markers not yet verified and the count
        before its flight (None: no such count is known)."""
        b = self.books.get(sysid)
        if b is None:
            return None
        counts = [n for t, n, _ in b.markers if t <= time_boot_ms]
        begun = b.after_ms is not None and b.after_ms <= time_boot_ms
        if begun and b.before_n is not None:
            counts.append(b.before_n)
        return max(counts, default=None)

    def delivered(self, since_s: float, sysids: set[int]) -> bool:
        """Each of ``sysids`` that counts has counted since ``since_s`` and
        nothing it counted in this flight is missing, or it cannot replay
        (vehicles that never count pass)."""
        return all(
            b.heard_s >= since_s and (b.no_replays or self._missing(b) == 0)
            for s, b in self.books.items()
            if s in sysids and b.latest is not None
        )

    def reset(self, sysid: int) -> None:
        """The vehicle rebooted: its counts and times start again, from boot.
        (Markers alone cannot tell: a replay's markers also go back in time.)"""
        self.books.pop(sysid, None)

    def _sent(self, b: _Book) -> int | None:
        """Samples the vehicle counted in this flight (None: the count
        before the flight is unknown)."""
        if b.latest is None or b.after_ms is None or b.latest[0] <= b.after_ms:
            return 0
        if b.before_n is None:
            return None
        return max(0, b.latest[1] - b.before_n)

    def _missing(self, b: _Book) -> int | None:
        sent = self._sent(b)
        if sent is None or b.latest is None or b.after_ms is None:
            return sent
        return max(0, sent - b.held(b.after_ms, b.latest[0]))

    def sent(self) -> dict[int, int]:
        """Per vehicle with markers, the samples it counted in this flight
        (a vehicle whose count before the flight is still unknown is left
        out)."""
        out = {}
        for s, b in self.books.items():
            if b.latest is not None and (n := self._sent(b)) is not None:
                out[s] = n
        return out

    def missing(self) -> dict[int, int]:
        """Per vehicle with markers, samples it counted in this flight that
        we do not hold (left out as :meth:`sent` leaves it out)."""
        out = {}
        for s, b in self.books.items():
            if b.latest is not None and (n := self._missing(b)) is not None:
                out[s] = n
        return out
