"""The gcs's MAVLink 2 signing (gcs.signing) and its routing rules (gcs.link):
only frames signed with our key are taken (RADIO_STATUS unsigned, routing
nothing), a signature is checked before a stream's timestamp moves, replays
are refused, and a sysid speaking from a second address is a stranger."""

from __future__ import annotations

import socket
import time
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.link import Fleet, UdpLink
from gcs.signing import (
    SIGNING_EPOCH_S,
    SenderSigning,
    SigningDialect,
    signing_timestamp,
)

pytestmark = pytest.mark.timeout(30)

KEY = bytes.fromhex("42" * 32)


class Vehicle:
    """A vehicle's sending side (sysid, compid 1), signing with ``key`` if given."""

    def __init__(
        self, sysid: int = 1, key: bytes | None = None, *, timestamp: int | None = None
    ) -> None:
        self.frames: list[bytes] = []
        self.mav = mavlink2.MAVLink(self, srcSystem=sysid, srcComponent=1)
        if key is not None:
            self.mav.signing.secret_key = key
            self.mav.signing.sign_outgoing = True
            self.mav.signing.timestamp = (
                signing_timestamp(time.time()) if timestamp is None else timestamp
            )

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))

    def pack(self, msg: Any) -> bytes:
        self.mav.send(msg)
        return self.frames.pop()

    def heartbeat(self) -> bytes:
        return self.pack(mavlink2.MAVLink_heartbeat_message(2, 3, 0, 0, 4, 3))

    def rssi(self, dbm: float = -60.0) -> bytes:
        return self.pack(mavlink2.MAVLink_named_value_float_message(1, b"RSSI1", dbm))

    def radio_status(self) -> bytes:
        return self.pack(
            mavlink2.MAVLink_radio_status_message(200, 190, 90, 40, 30, 0, 0)
        )


def decoded(mav: SigningDialect, frame: bytes) -> list[str]:
    msgs = mav.parse_buffer(bytearray(frame)) or []
    return [m.get_type() for m in msgs if m.get_type() != "BAD_DATA"]


def test_a_forged_frame_with_a_huge_timestamp_does_not_lock_a_stream() -> None:
    gcs = SigningDialect(None, key=KEY, unix_s=time.time())
    forged = Vehicle(1, bytes(32), timestamp=2**48 - 2).heartbeat()
    assert decoded(gcs, forged) == []
    assert gcs.counters.bad_signature == 1
    assert decoded(gcs, Vehicle(1, KEY).heartbeat()) == ["HEARTBEAT"]
    assert gcs.signing.timestamp < 2**47  # our own clock did not follow the forgery


def test_only_frames_signed_with_our_key_are_taken() -> None:
    gcs = SigningDialect(None, key=KEY, unix_s=time.time())
    assert decoded(gcs, Vehicle(1).rssi()) == []
    assert decoded(gcs, Vehicle(1).heartbeat()) == []
    assert decoded(gcs, Vehicle(1, bytes(32)).rssi()) == []
    assert decoded(gcs, Vehicle(1).radio_status()) == ["RADIO_STATUS"]
    signed = Vehicle(1, KEY)
    frame = signed.rssi()
    assert decoded(gcs, frame) == ["NAMED_VALUE_FLOAT"]
    assert decoded(gcs, frame) == []  # the same frame again: a replay
    c = gcs.counters
    assert (c.signed, c.unsigned, c.bad_signature, c.replay) == (1, 2, 1, 1)
    assert c.unsigned_allowed == 1
    assert c.rejected == 4
    assert "rejected 4 frames" in c.describe()


def test_a_new_stream_a_minute_behind_is_a_replay() -> None:
    gcs = SigningDialect(None, key=KEY, unix_s=time.time())
    old = Vehicle(1, KEY, timestamp=signing_timestamp(time.time() - 120)).heartbeat()
    assert decoded(gcs, old) == []
    assert gcs.counters.replay == 1
    assert SIGNING_EPOCH_S == 1_420_070_400


@pytest.mark.parametrize(
    ("seen", "keyed", "needle"),
    [
        (SenderSigning(signed_unchecked=3), False, "give its key with --signing-key"),
        (SenderSigning(bad_signature=3), True, "another key than --signing-key"),
        (SenderSigning(unsigned=3), True, "sends unsigned frames"),
        (SenderSigning(signed_ok=1, bad_signature=3), True, None),
        (SenderSigning(), False, None),
    ],
)
def test_signing_hints_name_the_cause(
    seen: SenderSigning, keyed: bool, needle: str | None
) -> None:
    hint = seen.hint(keyed)
    if needle is None:
        assert hint is None
    else:
        assert hint is not None
        assert needle in hint


# -- routing over real sockets ----------------------------------------------------


@contextmanager
def sockets(n: int) -> Iterator[list[socket.socket]]:
    socks = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(n)]
    try:
        for s in socks:
            s.bind(("127.0.0.1", 0))
        yield socks
    finally:
        for s in socks:
            s.close()


def addr(sock: socket.socket) -> tuple[str, int]:
    host, port = sock.getsockname()
    return str(host), int(port)


def received(fleet: Fleet, want: int) -> list[Any]:
    got: list[Any] = []
    deadline = time.monotonic() + 3.0
    while len(got) < want and time.monotonic() < deadline:
        got.extend(fleet.poll(0.05))
    return got


def test_a_stranger_claiming_a_vehicles_sysid_is_dropped_and_reported() -> None:
    with sockets(2) as (vehicle, stranger):
        link = UdpLink(remotes=[addr(vehicle)])
        with Fleet([link]) as fleet:
            me = ("127.0.0.1", link.port)
            vehicle.sendto(Vehicle(1).heartbeat(), me)
            assert [r.sysid for r in received(fleet, 1)] == [1]
            forged = Vehicle(1)
            for _ in range(5):
                stranger.sendto(forged.rssi(), me)
            vehicle.sendto(Vehicle(1).rssi(-50.0), me)
            got = received(fleet, 1)
            assert [float(r.msg.value) for r in got] == [-50.0]
            assert link.peers[1] == addr(vehicle)
            assert fleet.strangers == 5
            (change,) = fleet.address_changes()
            assert (change.sysid, change.new, change.followed) == (
                1,
                addr(stranger),
                False,
            )
            assert "dropped" in str(change)


def test_a_configured_remote_takes_over_from_a_stranger_who_spoke_first() -> None:
    with sockets(2) as (vehicle, stranger):
        link = UdpLink(remotes=[addr(vehicle)])
        with Fleet([link]) as fleet:
            me = ("127.0.0.1", link.port)
            stranger.sendto(Vehicle(1).heartbeat(), me)
            received(fleet, 1)
            vehicle.sendto(Vehicle(1).heartbeat(), me)
            received(fleet, 1)
            assert link.peers[1] == addr(vehicle)
            stranger.sendto(Vehicle(1).rssi(), me)
            assert received(fleet, 1) == []
            assert [c.followed for c in fleet.address_changes()] == [True, False]


def test_a_listening_link_keeps_the_first_address_of_a_sysid() -> None:
    with sockets(2) as (vehicle, stranger):
        link = UdpLink()  # udpin: no remotes
        with Fleet([link]) as fleet:
            me = ("127.0.0.1", link.port)
            vehicle.sendto(Vehicle(1).heartbeat(), me)
            received(fleet, 1)
            stranger.sendto(Vehicle(1).heartbeat(), me)
            assert received(fleet, 1) == []
            assert link.peers[1] == addr(vehicle)


def test_on_a_signing_link_only_signed_frames_route() -> None:
    with sockets(2) as (vehicle, stranger):
        link = UdpLink(signing_key=KEY)  # listening: any address may speak first
        with Fleet([link]) as fleet:
            me = ("127.0.0.1", link.port)
            stranger.sendto(Vehicle(1).heartbeat(), me)
            stranger.sendto(Vehicle(1).rssi(), me)
            stranger.sendto(Vehicle(1).radio_status(), me)
            got = received(fleet, 1)
            assert [r.msg.get_type() for r in got] == ["RADIO_STATUS"]
            assert not got[0].routable
            assert 1 not in link.peers
            assert 1 not in fleet.peers
            vehicle.sendto(Vehicle(1, KEY).heartbeat(), me)
            got = received(fleet, 1)
            assert [r.routable for r in got] == [True]
            assert link.peers[1] == addr(vehicle)
            assert fleet.signing.unsigned == 2
            assert fleet.signing_hint(1) is None  # a signed frame passed
