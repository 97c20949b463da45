"""Asking a vehicle for the telemetry the gcs relies on, the way a real GCS does.

ArduPilot streams nothing but HEARTBEAT on a new link until the ground station
asks (QGroundControl and MAVProxy ask on connect), forgets what it was asked
when it reboots, and PX4 streams a default set but takes the same requests.
:class:`StreamKeeper` is one vehicle's requests as a pure state machine (fed
messages and an injected time, returns the messages to send):

- one MAV_CMD_SET_MESSAGE_INTERVAL (511) per wanted message, one at a time
  (a COMMAND_ACK does not say which message it answers), each retried on
  silence; a message the vehicle refuses (DENIED, UNSUPPORTED, FAILED) or that
  never gets an answer falls back to the legacy REQUEST_DATA_STREAM of the
  stream group ArduPilot puts it in;
- HOME_POSITION, which ArduPilot sends only once home is set, is asked for on
  the same interval, so it arrives as soon as there is a home (and asked
  again while it does not come, like the others: a lost request that a
  duplicated ack seemed to answer would otherwise leave the vehicle without
  a home for the whole flight);
- everything is asked again when the vehicle reboots (its ``time_boot_ms``
  runs backwards), when its heartbeat comes back after a silence, and for any
  wanted message not heard for a while although heartbeats arrive (a request
  lost on the way; not one the vehicle refused, until it reboots).

:class:`StreamService` drives one keeper per vehicle from a
:class:`gcs.link.Fleet`'s poll loop.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field
from types import MappingProxyType

from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.mavlink import Message

__all__ = [
    "DEFAULT_INTERVALS_S",
    "StreamKeeper",
    "StreamService",
    "wanted_intervals",
]

_ID = {
    "GLOBAL_POSITION_INT": mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT,
    "GPS_RAW_INT": mavlink2.MAVLINK_MSG_ID_GPS_RAW_INT,
    "SYS_STATUS": mavlink2.MAVLINK_MSG_ID_SYS_STATUS,
    "BATTERY_STATUS": mavlink2.MAVLINK_MSG_ID_BATTERY_STATUS,
    "EXTENDED_SYS_STATE": mavlink2.MAVLINK_MSG_ID_EXTENDED_SYS_STATE,
    "MISSION_CURRENT": mavlink2.MAVLINK_MSG_ID_MISSION_CURRENT,
    "HOME_POSITION": mavlink2.MAVLINK_MSG_ID_HOME_POSITION,
}

DEFAULT_INTERVALS_S: Mapping[str, float] = MappingProxyType(
    {
        "GLOBAL_POSITION_INT": 0.2,
        "GPS_RAW_INT": 1.0,
        "SYS_STATUS": 1.0,
        "BATTERY_STATUS": 1.0,
        "EXTENDED_SYS_STATE": 1.0,
        "MISSION_CURRENT": 1.0,
        "HOME_POSITION": 2.0,
    }
)
"""What the gcs relies on, and how often (seconds of the vehicle's clock)."""

MAX_WALL_HZ = 10.0
"""A stream is asked at most this often per wall-clock second of one vehicle.

A simulator at ``--speedup S`` runs its streams on its own clock (as ArduPilot
SITL does), so 1 Hz of vehicle time is S Hz of wall time: at 100 x the
default set would be about 1 000 messages a wall second per vehicle, more than
the gcs decodes for a fleet of 12 (measured: uploads slowed from 4 to 37 s).
Above ``MAX_WALL_HZ / rate`` the interval grows with the speedup instead
(:func:`wanted_intervals`); a real vehicle (speedup 1) gets the defaults."""

# ArduCopter's stream groups (GCS_MAVLink_Copter.cpp) holding each message,
# for vehicles that refuse SET_MESSAGE_INTERVAL. HOME_POSITION is in none.
_STREAM_OF = {
    "SYS_STATUS": mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    "GPS_RAW_INT": mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    "MISSION_CURRENT": mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    "EXTENDED_SYS_STATE": mavlink2.MAV_DATA_STREAM_EXTENDED_STATUS,
    "GLOBAL_POSITION_INT": mavlink2.MAV_DATA_STREAM_POSITION,
    "BATTERY_STATUS": mavlink2.MAV_DATA_STREAM_EXTRA3,
}
_REFUSED = {
    int(mavlink2.MAV_RESULT_DENIED),
    int(mavlink2.MAV_RESULT_UNSUPPORTED),
    int(mavlink2.MAV_RESULT_FAILED),
}
_BOOT_BACKWARDS_MS = 1000


def wanted_intervals(
    position_hz: float | None = None, *, speedup: float = 1.0
) -> dict[str, float]:
    """The default wanted set for vehicles whose clock runs ``speedup`` times
    the wall clock (1 for real ones): each interval at least
    ``speedup / MAX_WALL_HZ`` vehicle seconds, GLOBAL_POSITION_INT at
    ``position_hz`` when given (the caller's need, not capped)."""
    if not (math.isfinite(speedup) and speedup > 0):
        raise ValueError(f"speedup must be > 0, got {speedup}")
    floor_s = speedup / MAX_WALL_HZ
    out = {name: max(s, floor_s) for name, s in DEFAULT_INTERVALS_S.items()}
    if position_hz:
        out["GLOBAL_POSITION_INT"] = 1.0 / position_hz
    return out


@dataclass(slots=True)
class StreamKeeper:
    """One vehicle's stream requests (pure: messages and time in, messages out)."""

    sysid: int
    intervals_s: Mapping[str, float]
    ack_timeout_s: float = 1.0
    retries: int = 3
    stale_after_s: float = 5.0
    """A wanted message unheard this long (and >= 5 of its intervals) is asked again."""
    speedup: float = 1.0
    """The vehicle's seconds per gcs second (a simulator's speedup): its
    intervals are vehicle seconds, the staleness is judged on the gcs's clock."""
    requests_sent: int = 0
    rerequests: int = 0
    fallback: set[str] = field(default_factory=set)
    refused: dict[str, int] = field(default_factory=dict)
    _queue: list[str] = field(default_factory=list)
    _pending: str | None = None
    _pending_sent_s: float = 0.0
    _tries: int = 0
    _last_heard_s: dict[str, float] = field(default_factory=dict)
    _asked_s: dict[str, float] = field(default_factory=dict)
    _boot_ms: int | None = None
    _started: bool = False

    def __post_init__(self) -> None:
        unknown = set(self.intervals_s) - set(_ID)
        if unknown:
            raise ValueError(f"cannot request {sorted(unknown)}")
        for name, s in self.intervals_s.items():
            if not math.isfinite(s) or s <= 0:
                raise ValueError(f"{name}: interval must be > 0 s, got {s}")
        if not (math.isfinite(self.speedup) and self.speedup > 0):
            raise ValueError(f"speedup must be > 0, got {self.speedup}")

    @property
    def settled(self) -> bool:
        """Every request was answered (accepted, refused or given up)."""
        return self._started and self._pending is None and not self._queue

    def request_all(self, now_s: float) -> list[Message]:
        """Ask for every wanted message again (connect, reboot, link back)."""
        self._started = True
        self.refused.clear()
        self._queue = list(self.intervals_s)
        self._pending = None
        for name in self.intervals_s:
            self._asked_s[name] = now_s
        return self._next(now_s)

    def handle(self, msg: Message, now_s: float) -> list[Message]:
        """Feed one message from this vehicle."""
        kind = msg.get_type()
        if kind in self.intervals_s:
            self._last_heard_s[kind] = now_s
        # Only the streams asked for tell the vehicle's time *now*: a payload's
        # RSSI sample or RSSI_N count carries the time of the instant it
        # counts, which can be long past, and is no reboot.
        boot_ms = getattr(msg, "time_boot_ms", None)
        if isinstance(boot_ms, int) and kind in self.intervals_s:
            rebooted = (
                self._boot_ms is not None
                and boot_ms + _BOOT_BACKWARDS_MS < self._boot_ms
            )
            self._boot_ms = boot_ms
            if rebooted:
                self.rerequests += 1
                return self.request_all(now_s)
        if (
            isinstance(msg, mavlink2.MAVLink_command_ack_message)
            and self._pending is not None
            and int(msg.command) == mavlink2.MAV_CMD_SET_MESSAGE_INTERVAL
        ):
            result = int(msg.result)
            if result == mavlink2.MAV_RESULT_IN_PROGRESS:
                return []
            name, self._pending = self._pending, None
            if result in _REFUSED:
                self.refused[name] = result
                return [*self._fall_back(name), *self._next(now_s)]
            return self._next(now_s)
        return []

    def link_restored(self, now_s: float) -> list[Message]:
        """The vehicle's heartbeat came back after a silence: ask again."""
        self.rerequests += 1
        return self.request_all(now_s)

    def poll(self, now_s: float) -> list[Message]:
        """Retries on silence; re-asks for what stopped arriving."""
        if not self._started:
            return []
        if self._pending is not None:
            if now_s - self._pending_sent_s < self.ack_timeout_s:
                return []
            if self._tries <= self.retries:
                return self._send(self._pending, now_s)
            name, self._pending = self._pending, None
            return [*self._fall_back(name), *self._next(now_s)]
        if self._queue:
            return self._next(now_s)
        stale = [
            name
            for name, interval in self.intervals_s.items()
            if name not in self.refused  # asked again only after a reboot
            and now_s
            - max(self._last_heard_s.get(name, -math.inf), self._asked_s[name])
            > max(self.stale_after_s, 5 * interval / self.speedup)
        ]
        if not stale:
            return []
        self.rerequests += 1
        for name in stale:
            self._asked_s[name] = now_s
        self._queue = stale
        return self._next(now_s)

    # internals -------------------------------------------------------------
    def _next(self, now_s: float) -> list[Message]:
        if self._pending is not None or not self._queue:
            return []
        name = self._queue.pop(0)
        self._tries = 0
        return self._send(name, now_s)

    def _send(self, name: str, now_s: float) -> list[Message]:
        self._pending = name
        self._pending_sent_s = now_s
        self._tries += 1
        self.requests_sent += 1
        return [
            mavlink.set_message_interval(
                self.sysid,
                _ID[name],
                self.intervals_s[name],
                confirmation=self._tries - 1,
            )
        ]

    def _fall_back(self, name: str) -> list[Message]:
        stream = _STREAM_OF.get(name)
        if stream is None:
            return []
        self.fallback.add(name)
        hz = max(1, round(1.0 / self.intervals_s[name]))
        return [mavlink.request_data_stream(self.sysid, stream, hz)]


@dataclass(slots=True)
class StreamService:
    """One :class:`StreamKeeper` per vehicle, driven by a fleet's poll loop.

    A vehicle gets its keeper (and its first requests) with its first
    heartbeat; ``only`` limits it to the planned sysids.
    """

    intervals_s: Mapping[str, float] = field(default_factory=wanted_intervals)
    only: frozenset[int] | None = None
    speedup: float = 1.0
    """As :attr:`StreamKeeper.speedup`."""
    keepers: dict[int, StreamKeeper] = field(default_factory=dict)

    def on_message(self, sysid: int, msg: Message, now_s: float) -> list[Message]:
        if self.only is not None and sysid not in self.only:
            return []
        keeper = self.keepers.get(sysid)
        if keeper is None:
            if msg.get_type() != "HEARTBEAT":
                return []
            keeper = self.keepers[sysid] = StreamKeeper(
                sysid, self.intervals_s, speedup=self.speedup
            )
            return keeper.request_all(now_s)
        return keeper.handle(msg, now_s)

    def on_link_restored(self, sysid: int, now_s: float) -> list[Message]:
        keeper = self.keepers.get(sysid)
        return [] if keeper is None else keeper.link_restored(now_s)

    def poll(self, now_s: float) -> Iterable[tuple[int, Message]]:
        for sysid, keeper in self.keepers.items():
            for msg in keeper.poll(now_s):
                yield sysid, msg
