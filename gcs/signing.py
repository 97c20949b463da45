"""MAVLink 2 signing at the gcs's end: which frames are accepted, and why not.

With a key, the gcs accepts a frame only when it is signed with that key and
is newer than the last frame of its stream (spec stream key: link id, sysid,
compid), or when it is an unsigned message of :data:`UNSIGNED_ALLOWED`
(RADIO_STATUS, which a telemetry radio injects unsigned; ArduPilot's
``GCS_Signing`` accepts it the same way). Such an allow-listed frame is
passed on but is never authentic: it changes no routing.

:class:`SigningDialect` is the generated ``common`` dialect with one method
replaced. pymavlink 2.4.50's ``check_signature`` stores a frame's timestamp
in the stream table *before* it compares the signature, so one forged frame
carrying a timestamp near 2^48 makes every later genuine frame of that
stream "old". Here the signature is compared first, and only a frame that
passes it moves the stream's timestamp (and our own sending timestamp).

What was refused is counted (:class:`SigningCounters`) and kept per claimed
sysid (:class:`SenderSigning`), so an error can say "vehicle 2 signs with
another key" instead of "no answer". Without a key nothing is checked, but
frames that carry a signature are still noted: a vehicle that signs while
we do not is named when it ignores us.
"""

from __future__ import annotations

import hashlib
import hmac
import struct
from dataclasses import dataclass
from typing import Any, Literal

from pymavlink.dialects.v20 import common as mavlink2

from gcs.mavlink import GCS_COMPID, GCS_SYSID

__all__ = [
    "NEW_STREAM_WINDOW",
    "SIGNING_EPOCH_S",
    "UNSIGNED_ALLOWED",
    "SenderSigning",
    "SigningCounters",
    "SigningDialect",
    "signing_timestamp",
]

SIGNING_EPOCH_S = 1_420_070_400
"""The signing clock's epoch, 2015-01-01 00:00 UTC, in Unix seconds."""
NEW_STREAM_WINDOW = 6_000_000
"""A stream first heard more than this (10 µs units: one minute) behind our
own timestamp is a replay (MAVLink signing spec, "Timestamp handling")."""
UNSIGNED_ALLOWED = frozenset({mavlink2.MAVLINK_MSG_ID_RADIO_STATUS})
"""Messages accepted unsigned from a signing link (never authentic)."""

_SIGNED = 0x01
_V2 = 0xFD
_TIMESTAMP = struct.Struct("<IH")

Refusal = Literal["unsigned", "bad signature", "replay"]


def signing_timestamp(unix_s: float) -> int:
    """A signing timestamp (10 µs units since :data:`SIGNING_EPOCH_S`)."""
    return int((unix_s - SIGNING_EPOCH_S) * 100_000)


@dataclass(slots=True)
class SigningCounters:
    """Frames the signing check accepted and refused, by reason."""

    signed: int = 0
    unsigned_allowed: int = 0
    unsigned: int = 0
    bad_signature: int = 0
    replay: int = 0

    @property
    def rejected(self) -> int:
        return self.unsigned + self.bad_signature + self.replay

    def add(self, other: SigningCounters) -> None:
        self.signed += other.signed
        self.unsigned_allowed += other.unsigned_allowed
        self.unsigned += other.unsigned
        self.bad_signature += other.bad_signature
        self.replay += other.replay

    def describe(self) -> str:
        """``"rejected 12 frames (unsigned 4, bad signature 8, replayed 0)"``."""
        return (
            f"rejected {self.rejected} frames (unsigned {self.unsigned}, "
            f"bad signature {self.bad_signature}, replayed {self.replay})"
        )


@dataclass(slots=True)
class SenderSigning:
    """What the frames claiming one sysid looked like.

    ``signed_ok`` passed our key; ``bad_signature`` carried a signature our
    key does not make; ``unsigned`` carried none; ``signed_unchecked`` carried
    a signature while we have no key.
    """

    signed_ok: int = 0
    bad_signature: int = 0
    unsigned: int = 0
    signed_unchecked: int = 0

    def hint(self, keyed: bool) -> str | None:
        """Why a vehicle that sent these frames may be ignoring us (None: no
        signing trouble seen)."""
        if not keyed:
            if self.signed_unchecked:
                return (
                    "it signs its frames (MAVLink 2 signing is on) and ignores "
                    "unsigned commands and mission messages: give its key with "
                    "--signing-key"
                )
            return None
        if self.signed_ok:
            return None
        if self.bad_signature:
            return (
                "its frames are signed with another key than --signing-key "
                f"({self.bad_signature} refused)"
            )
        if self.unsigned:
            return (
                "it sends unsigned frames, and with --signing-key only frames "
                f"signed with that key are accepted ({self.unsigned} refused); "
                "set the key on the vehicle (SETUP_SIGNING) or drop --signing-key"
            )
        return None


class SigningDialect(mavlink2.MAVLink):
    """The ``common`` dialect, signing as the gcs does (module docstring).

    ``key`` None: no checking (frames are taken as they come; signed ones
    are noted per sysid). ``link_id`` and ``unix_s`` (the wall clock now)
    set our own signing stream.
    """

    def __init__(
        self,
        file: Any,
        *,
        key: bytes | None,
        link_id: int = 0,
        unix_s: float = 0.0,
        allow_unsigned: frozenset[int] = UNSIGNED_ALLOWED,
    ) -> None:
        super().__init__(file, srcSystem=GCS_SYSID, srcComponent=GCS_COMPID)
        self.robust_parsing = True
        self.counters = SigningCounters()
        self.senders: dict[int, SenderSigning] = {}
        self._allow = allow_unsigned
        self._sysid = 0
        self._refusal: Refusal | None = None
        if key is not None:
            if len(key) != 32:
                raise ValueError("a MAVLink 2 signing key is 32 bytes")
            self.signing.secret_key = key
            self.signing.sign_outgoing = True
            self.signing.link_id = link_id
            self.signing.timestamp = signing_timestamp(unix_s)
            self.signing.allow_unsigned_callback = self._unsigned

    @property
    def keyed(self) -> bool:
        return self.signing.secret_key is not None

    def sender(self, sysid: int) -> SenderSigning:
        got = self.senders.get(sysid)
        if got is None:
            got = self.senders[sysid] = SenderSigning()
        return got

    def decode(self, msgbuf: bytearray) -> mavlink2.MAVLink_message:
        v2 = len(msgbuf) >= 10 and msgbuf[0] == _V2
        if len(msgbuf) >= 6:
            self._sysid = msgbuf[5] if v2 else msgbuf[3]
        self._refusal = None
        msg = super().decode(msgbuf)
        if self.keyed:
            if getattr(msg, "_signed", False):
                self.counters.signed += 1
                self.sender(self._sysid).signed_ok += 1
        elif v2 and msgbuf[2] & _SIGNED:
            self.sender(self._sysid).signed_unchecked += 1
        return msg

    def check_signature(
        self, msgbuf: bytearray, srcSystem: int, srcComponent: int
    ) -> bool:
        """Verify the signature, then the stream's timestamp; store only then."""
        key = self.signing.secret_key
        assert key is not None
        digest = hashlib.sha256(key + bytes(msgbuf[:-6])).digest()[:6]
        if not hmac.compare_digest(digest, bytes(msgbuf[-6:])):
            self._refusal = "bad signature"
            return False
        low, high = _TIMESTAMP.unpack(bytes(msgbuf[-12:-6]))
        timestamp = low | (high << 32)
        stream = (msgbuf[-13], srcSystem, srcComponent)
        last = self.signing.stream_timestamps.get(stream)
        if last is not None:
            if timestamp <= last:
                self._refusal = "replay"
                return False
        elif timestamp + NEW_STREAM_WINDOW < self.signing.timestamp:
            self._refusal = "replay"
            return False
        self.signing.stream_timestamps[stream] = timestamp
        self.signing.timestamp = max(self.signing.timestamp, timestamp)
        return True

    def _unsigned(self, _mav: Any, msg_id: int) -> bool:
        """pymavlink's callback for a frame not accepted as signed: an
        unsigned allow-listed message passes; every other is refused."""
        sender = self.sender(self._sysid)
        refusal = self._refusal
        if refusal is None:
            if msg_id in self._allow:
                self.counters.unsigned_allowed += 1
                return True
            self.counters.unsigned += 1
            sender.unsigned += 1
        elif refusal == "bad signature":
            self.counters.bad_signature += 1
            sender.bad_signature += 1
        else:
            self.counters.replay += 1
        return False
