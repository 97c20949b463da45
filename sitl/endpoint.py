"""One vehicle's end of a link, without sockets or clocks.

A :class:`VehicleEndpoint` owns one :class:`~sitl.autopilot.SimVehicle`'s
pymavlink ``MAVLink`` object (parser, sequence numbers, signing state), its
fault lines, counters and reboot silence, and does to the bytes what a vehicle
does whatever carries them: datagrams are cut into frames by the length fields
(:func:`split_frames`), byte-identical frames from the same sender within
:data:`DEDUPE_WINDOW` are dropped as link-layer duplicates, the rest are
decoded under the signing policy (:data:`PROTECTED_MESSAGES` must be signed),
and outgoing messages are packed (and signed) into frames. Times are passed in.

:class:`sitl.server.Simulator` puts one behind each UDP socket;
``tests/memory_sim.py`` puts them behind the gcs's in-memory link.
"""

from __future__ import annotations

import hashlib
import hmac
import logging
import struct
from collections import deque
from collections.abc import Callable, Hashable, Iterator
from dataclasses import dataclass
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from sitl.autopilot import SimVehicle
from sitl.faults import FaultLine, Faults

__all__ = [
    "DEDUPE_WINDOW",
    "NEW_STREAM_WINDOW",
    "PROTECTED_MESSAGES",
    "REBOOT_SILENCE_S",
    "SIGNING_EPOCH_OFFSET_S",
    "EndpointCounters",
    "FrameCapture",
    "FrameSplit",
    "SigningStreams",
    "VehicleEndpoint",
    "split_frames",
]

log = logging.getLogger("sitl")

DEDUPE_WINDOW = 64
REBOOT_SILENCE_S = 1.5
SIGNING_EPOCH_OFFSET_S = 1_420_070_400  # 2015-01-01 in Unix seconds
NEW_STREAM_WINDOW = 6_000_000  # 10 µs units: a new stream may lag one minute
_TIMESTAMP = struct.Struct("<IH")
PROTECTED_MESSAGES = frozenset(
    {
        mavlink2.MAVLINK_MSG_ID_COMMAND_LONG,
        mavlink2.MAVLINK_MSG_ID_COMMAND_INT,
        mavlink2.MAVLINK_MSG_ID_SET_MODE,
        mavlink2.MAVLINK_MSG_ID_MISSION_COUNT,
        mavlink2.MAVLINK_MSG_ID_MISSION_ITEM,
        mavlink2.MAVLINK_MSG_ID_MISSION_ITEM_INT,
        mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST,
        mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_INT,
        mavlink2.MAVLINK_MSG_ID_MISSION_REQUEST_LIST,
        mavlink2.MAVLINK_MSG_ID_MISSION_CLEAR_ALL,
        mavlink2.MAVLINK_MSG_ID_MISSION_SET_CURRENT,
        mavlink2.MAVLINK_MSG_ID_MISSION_ACK,
        mavlink2.MAVLINK_MSG_ID_SETUP_SIGNING,
        mavlink2.MAVLINK_MSG_ID_PARAM_SET,
    }
)
_V1, _V2 = 0xFE, 0xFD


@dataclass(frozen=True, slots=True, kw_only=True)
class FrameSplit:
    """A datagram cut into candidate frames."""

    frames: tuple[bytes, ...]
    garbage_bytes: int
    truncated: bool


def split_frames(data: bytes) -> FrameSplit:
    """Cut ``data`` at MAVLink start markers using the length fields.

    Bytes before a marker are garbage; a frame that runs past the end is
    truncated. CRC and signature checks are left to the decoder.
    """
    frames: list[bytes] = []
    garbage = 0
    i, n = 0, len(data)
    while i < n:
        b = data[i]
        if b == _V2 and i + 3 <= n:
            total = 10 + data[i + 1] + 2 + (13 if data[i + 2] & 0x01 else 0)
        elif b == _V1 and i + 2 <= n:
            total = 6 + data[i + 1] + 2
        elif b in (_V1, _V2):
            return FrameSplit(
                frames=tuple(frames), garbage_bytes=garbage, truncated=True
            )
        else:
            garbage += 1
            i += 1
            continue
        if i + total > n:
            return FrameSplit(
                frames=tuple(frames), garbage_bytes=garbage, truncated=True
            )
        frames.append(data[i : i + total])
        i += total
    return FrameSplit(frames=tuple(frames), garbage_bytes=garbage, truncated=False)


class SigningStreams:
    """The last accepted timestamp of each signing stream, for a simulated fleet.

    The spec's stream is (link id, sysid, compid) of the sender; a vehicle
    keeps its own table. The vehicles of one simulator share this one,
    refined by the message's ``target_system``: an addressed frame belongs
    to the stream of its target (so frames to different vehicles cannot
    overtake each other), and a broadcast (target 0) one fleet-wide stream,
    so a broadcast captured on one vehicle is a replay on every other. Only
    a frame that passed its signature and is for the vehicle is entered.
    """

    __slots__ = ("_last",)

    def __init__(self) -> None:
        self._last: dict[tuple[int, int, int, int], int] = {}

    def admit(
        self, stream: tuple[int, int, int, int], timestamp: int, *, own: int
    ) -> bool:
        """Enter ``timestamp`` on ``stream`` if it is newer than the last one
        there (a new stream: at most :data:`NEW_STREAM_WINDOW` behind ``own``,
        the vehicle's own timestamp)."""
        last = self._last.get(stream)
        if last is not None:
            if timestamp <= last:
                return False
        elif timestamp + NEW_STREAM_WINDOW < own:
            return False
        self._last[stream] = timestamp
        return True


class _VehicleDialect(mavlink2.MAVLink):
    """The common dialect with the signature compared first and the stream
    table left to :class:`SigningStreams` (pymavlink 2.4.50 stores a frame's
    timestamp before it checks the signature: one forged frame with a huge
    timestamp would lock the gcs out)."""

    def check_signature(
        self, msgbuf: bytearray, srcSystem: int, srcComponent: int
    ) -> bool:
        key = self.signing.secret_key
        assert key is not None
        digest = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        return hmac.compare_digest(digest, bytes(msgbuf[-6:]))


class FrameCapture:
    """The ``file`` a pymavlink MAVLink object writes packed frames to."""

    __slots__ = ("frames",)

    def __init__(self) -> None:
        self.frames: list[bytes] = []

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))


@dataclass(slots=True)
class EndpointCounters:
    """What one vehicle's end of the link counted (``datagrams_in`` and
    ``handler_errors`` by its owner, which reads and handles)."""

    datagrams_in: int = 0
    frames_in: int = 0
    messages_in: int = 0
    messages_out: int = 0
    garbage_bytes: int = 0
    truncated: int = 0
    bad_frames: int = 0
    mavlink1_frames: int = 0
    duplicates_dropped: int = 0
    unsigned_rejected: int = 0
    replays_rejected: int = 0
    not_for_us: int = 0
    handler_errors: int = 0


class VehicleEndpoint:
    """One vehicle, its ``MAVLink`` object and what happens to its frames.

    ``faults`` and ``seed`` give the vehicle's two fault lines
    (:attr:`inbound`, :attr:`outbound`; applying them is the owner's part).
    Warnings (each kind once, then only counted) go to ``logger`` (the
    ``sitl`` logger); with None, nothing is logged.
    """

    def __init__(
        self,
        sim: SimVehicle,
        *,
        faults: Faults,
        seed: int,
        logger: logging.Logger | None = log,
    ) -> None:
        self.sim = sim
        self._log = logger
        self._capture = FrameCapture()
        self.mav = _VehicleDialect(
            self._capture,
            srcSystem=sim.config.sysid,
            srcComponent=sim.config.compid,
        )
        self.mav.robust_parsing = False
        self.inbound = FaultLine(
            faults.inbound, seed=seed * 1000 + 2 * sim.config.sysid
        )
        self.outbound = FaultLine(
            faults.outbound, seed=seed * 1000 + 2 * sim.config.sysid + 1
        )
        # (sender, frame bytes) of recent frames: a byte-identical frame from
        # the same sender is a link-layer duplicate.
        self._recent: deque[tuple[Hashable, bytes]] = deque(maxlen=DEDUPE_WINDOW)
        self._recent_set: set[tuple[Hashable, bytes]] = set()
        self.counters = EndpointCounters()
        self.alive = True
        self.down_until_s: float | None = None
        self._signing_warned = False
        self._logged: set[str] = set()
        self._streams: SigningStreams | None = None

    @property
    def sysid(self) -> int:
        return self.sim.config.sysid

    @property
    def silent(self) -> bool:
        """Dead or rebooting: it hears nothing and sends nothing."""
        return not self.alive or self.down_until_s is not None

    @property
    def signing(self) -> bool:
        """Whether outgoing frames are signed (then :meth:`pack` needs ``unix_s``)."""
        return self.mav.signing.secret_key is not None

    # -- signing ---------------------------------------------------------------

    def setup_signing(
        self, key: bytes, *, unix_s: float, streams: SigningStreams | None = None
    ) -> None:
        """Sign every outgoing frame with ``key`` (link id 0, timestamps from
        ``unix_s``, the wall clock now) and accept only signed, fresh
        :data:`PROTECTED_MESSAGES`; ``streams`` is the fleet's replay table
        (None: this vehicle's own)."""
        self._streams = streams if streams is not None else SigningStreams()
        signing = self.mav.signing
        signing.secret_key = key
        signing.sign_outgoing = True
        signing.link_id = 0
        signing.timestamp = _signing_timestamp(unix_s)
        signing.allow_unsigned_callback = _allow_unsigned

    # -- receiving ---------------------------------------------------------------

    def accept(
        self,
        data: bytes,
        *,
        sender: Hashable,
        reply: Callable[[list[Any]], None],
    ) -> Iterator[mavlink2.MAVLink_message]:
        """The messages of one datagram from ``sender`` this vehicle should
        handle, in order, one at a time (the owner handles each before the
        next frame is decoded).

        Counts garbage bytes, truncated frames, frames, duplicates, bad
        frames, MAVLink 1 frames, messages and messages for another sysid.
        The first unsigned or badly signed protected message is answered,
        when it is met, with a STATUSTEXT through ``reply``.
        """
        split = split_frames(data)
        c = self.counters
        if split.garbage_bytes:
            c.garbage_bytes += split.garbage_bytes
            self.log_once("garbage", "garbage bytes received (counted)")
        if split.truncated:
            c.truncated += 1
            self.log_once("truncated", "truncated frame received (counted)")
        for frame in split.frames:
            c.frames_in += 1
            key = (sender, frame)
            if key in self._recent_set:
                c.duplicates_dropped += 1
                continue
            if len(self._recent) == self._recent.maxlen:
                self._recent_set.discard(self._recent[0])
            self._recent.append(key)
            self._recent_set.add(key)
            msg = self._decode(frame, reply)
            if msg is None:
                continue
            if frame[0] == _V1:
                c.mavlink1_frames += 1
            c.messages_in += 1
            target = getattr(msg, "target_system", 0)
            if target not in (0, self.sysid):
                c.not_for_us += 1
                continue
            if not self._fresh(msg, target, frame, reply):
                continue
            yield msg

    def _fresh(
        self,
        msg: mavlink2.MAVLink_message,
        target: int,
        frame: bytes,
        reply: Callable[[list[Any]], None],
    ) -> bool:
        """A protected message passed its signature; is it newer than the
        last of its stream (:class:`SigningStreams`)? Others always are."""
        streams = self._streams
        if streams is None or msg.get_msgId() not in PROTECTED_MESSAGES:
            return True
        low, high = _TIMESTAMP.unpack(frame[-12:-6])
        timestamp = low | (high << 32)
        stream = (frame[-13], msg.get_srcSystem(), msg.get_srcComponent(), target)
        signing = self.mav.signing
        if not streams.admit(stream, timestamp, own=signing.timestamp):
            self.counters.replays_rejected += 1
            self._refused("a replayed (old-timestamp) signed message", reply)
            return False
        signing.timestamp = max(signing.timestamp, timestamp)
        return True

    def _refused(self, what: str, reply: Callable[[list[Any]], None]) -> None:
        """Log and answer (STATUSTEXT) the first refused protected message."""
        if self._signing_warned:
            return
        self._signing_warned = True
        if self._log is not None:
            self._log.warning(
                "sysid %d: rejected %s (counted; logged once)", self.sysid, what
            )
        reply(
            [
                mavlink2.MAVLink_statustext_message(
                    severity=mavlink2.MAV_SEVERITY_WARNING,
                    text=b"Rejected unsigned/badly signed message",
                    id=0,
                    chunk_seq=0,
                )
            ]
        )

    def _decode(
        self, frame: bytes, reply: Callable[[list[Any]], None]
    ) -> mavlink2.MAVLink_message | None:
        try:
            msg = self.mav.decode(bytearray(frame))
        except mavlink2.MAVError as err:
            text = str(err)
            if "signature" in text:
                self.counters.unsigned_rejected += 1
                self._refused(
                    "an unsigned or badly signed command or mission message", reply
                )
            else:
                self.counters.bad_frames += 1
                self.log_once("bad", f"bad frame (counted): {text}")
            return None
        except Exception as err:
            self.counters.bad_frames += 1
            self.log_once("decode", f"undecodable frame (counted): {err!r}")
            return None
        if msg.get_type() in ("UNKNOWN", "BAD_DATA") or msg.get_type().startswith(
            "UNKNOWN"
        ):
            self.counters.bad_frames += 1
            return None
        return msg

    # -- sending -----------------------------------------------------------------

    def pack(self, messages: list[Any], *, unix_s: float | None) -> list[bytes]:
        """``messages`` as frames (signed when :attr:`signing`, with a
        timestamp from ``unix_s``, the wall clock now; unsigned, None will
        do), counted as ``messages_out``."""
        signing = self.mav.signing
        if signing.secret_key is not None:
            if unix_s is None:
                raise ValueError("a signing endpoint packs with unix_s")
            signing.timestamp = max(signing.timestamp, _signing_timestamp(unix_s))
        for msg in messages:
            self.mav.send(msg)
        frames, self._capture.frames = self._capture.frames, []
        self.counters.messages_out += len(frames)
        return frames

    # -- time ----------------------------------------------------------------------

    def tick(self, *, now_s: float, dt_sim_s: float) -> list[Any] | None:
        """What the vehicle sends this tick; None (not ticked) while it is
        dead or still rebooting. A reboot whose silence is over completes
        first: the vehicle starts afresh and the dedupe window is emptied."""
        if not self.alive:
            return None
        if self.down_until_s is not None:
            if now_s < self.down_until_s:
                return None
            self.down_until_s = None
            self.sim.reboot(now_s)
            self._recent.clear()
            self._recent_set.clear()
        return self.sim.tick(now_s=now_s, dt_sim_s=dt_sim_s)

    def start_reboot(self, now_s: float) -> None:
        """Power-cycle: silent for :data:`REBOOT_SILENCE_S`, then a fresh
        vehicle (at the first :meth:`tick` after that)."""
        self.sim.reboot_requested = False
        self.down_until_s = now_s + REBOOT_SILENCE_S
        if self._log is not None:
            self._log.warning(
                "sysid %d: rebooting (silent for %.1f s)", self.sysid, REBOOT_SILENCE_S
            )

    def log_once(self, kind: str, text: str) -> None:
        """Log a warning of ``kind`` the first time only."""
        if kind not in self._logged:
            self._logged.add(kind)
            if self._log is not None:
                self._log.warning(
                    "sysid %d: %s (further ones only counted)", self.sysid, text
                )


def _signing_timestamp(unix_s: float) -> int:
    return int((unix_s - SIGNING_EPOCH_OFFSET_S) * 100_000)


def _allow_unsigned(mav: Any, msg_id: int) -> bool:
    """Signing policy: telemetry and heartbeats may be unsigned; commands and
    mission messages may not."""
    return msg_id not in PROTECTED_MESSAGES
