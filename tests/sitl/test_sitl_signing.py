"""The simulated vehicles' MAVLink 2 signing: a signature is checked before
any timestamp is stored, and a replay table shared by the simulated fleet
(per target) makes a frame captured on one vehicle a replay on another."""

from __future__ import annotations

import time
from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from sitl.autopilot import SimVehicle, VehicleConfig
from sitl.endpoint import (
    SIGNING_EPOCH_OFFSET_S,
    SigningStreams,
    VehicleEndpoint,
)
from sitl.faults import Faults

KEY = bytes(range(32))
NOW_S = time.time()


def now_stamp(offset_s: float = 0.0) -> int:
    return int((NOW_S + offset_s - SIGNING_EPOCH_OFFSET_S) * 100_000)


class Signer:
    """A ground station's sending side: packs frames signed with ``key``."""

    def __init__(self, key: bytes, *, timestamp: int, link_id: int = 0) -> None:
        self.frames: list[bytes] = []
        self.mav = mavlink2.MAVLink(self, srcSystem=255, srcComponent=190)
        self.mav.signing.secret_key = key
        self.mav.signing.sign_outgoing = True
        self.mav.signing.link_id = link_id
        self.mav.signing.timestamp = timestamp

    def write(self, buf: bytes) -> None:
        self.frames.append(bytes(buf))

    def pack(self, msg: Any) -> bytes:
        self.mav.send(msg)
        return self.frames.pop()


def vehicle(sysid: int, streams: SigningStreams | None = None) -> VehicleEndpoint:
    ep = VehicleEndpoint(
        SimVehicle(VehicleConfig(sysid=sysid, boot_s=0.0)),
        faults=Faults(),
        seed=0,
        logger=None,
    )
    ep.setup_signing(KEY, unix_s=NOW_S, streams=streams)
    return ep


def handled(ep: VehicleEndpoint, frame: bytes, sender: Any = "gcs") -> list[str]:
    """The message types ``ep`` would act on, from one datagram."""
    replies: list[Any] = []
    return [m.get_type() for m in ep.accept(frame, sender=sender, reply=replies.extend)]


def arm(sysid: int) -> Any:
    return mavlink2.MAVLink_command_long_message(sysid, 1, 400, 0, 1, 0, 0, 0, 0, 0, 0)


def test_a_forged_frame_with_a_huge_timestamp_does_not_lock_the_vehicle_out() -> None:
    ep = vehicle(1)
    forged = Signer(bytes(32), timestamp=2**48 - 2).pack(arm(1))
    assert handled(ep, forged) == []
    assert ep.counters.unsigned_rejected == 1
    genuine = Signer(KEY, timestamp=now_stamp()).pack(arm(1))
    assert handled(ep, genuine) == ["COMMAND_LONG"]
    assert ep.counters.replays_rejected == 0


def test_pymavlinks_own_check_is_locked_out_by_such_a_frame() -> None:
    """Why the vehicle replaces ``check_signature``: pymavlink 2.4.50 stores the
    forged timestamp before it compares the signature."""
    stock = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    stock.signing.secret_key = KEY
    stock.signing.timestamp = now_stamp()
    forged = Signer(bytes(32), timestamp=2**48 - 2).pack(arm(1))
    assert not stock.check_signature(bytearray(forged), 255, 190)
    genuine = Signer(KEY, timestamp=now_stamp()).pack(arm(1))
    assert not stock.check_signature(bytearray(genuine), 255, 190)


def test_a_broadcast_captured_on_one_vehicle_is_a_replay_on_another() -> None:
    streams = SigningStreams()
    v2, v3 = vehicle(2, streams), vehicle(3, streams)
    clear = Signer(KEY, timestamp=now_stamp()).pack(
        mavlink2.MAVLink_mission_clear_all_message(0, 0, 0)
    )
    assert handled(v2, clear) == ["MISSION_CLEAR_ALL"]
    assert handled(v3, clear, sender="stranger") == []
    assert v3.counters.replays_rejected == 1
    # and on the vehicle it was captured on, from another address
    assert handled(v2, clear, sender="stranger") == []
    assert v2.counters.replays_rejected == 1


def test_a_frame_for_one_vehicle_is_not_for_another() -> None:
    streams = SigningStreams()
    v2, v3 = vehicle(2, streams), vehicle(3, streams)
    to_v2 = Signer(KEY, timestamp=now_stamp()).pack(arm(2))
    assert handled(v2, to_v2) == ["COMMAND_LONG"]
    assert handled(v3, to_v2, sender="stranger") == []
    assert v3.counters.not_for_us == 1
    assert not v3.sim.state.armed


def test_frames_to_different_vehicles_may_arrive_out_of_order() -> None:
    """One gcs stream, two targets: the later frame to vehicle 3 arriving
    first does not make the earlier one to vehicle 2 a replay."""
    streams = SigningStreams()
    v2, v3 = vehicle(2, streams), vehicle(3, streams)
    gcs = Signer(KEY, timestamp=now_stamp())
    first, second = gcs.pack(arm(2)), gcs.pack(arm(3))
    assert handled(v3, second) == ["COMMAND_LONG"]
    assert handled(v2, first) == ["COMMAND_LONG"]


def test_an_old_new_stream_and_a_repeated_timestamp_are_replays() -> None:
    ep = vehicle(1)
    stale = Signer(KEY, timestamp=now_stamp(-120.0)).pack(arm(1))
    assert handled(ep, stale) == []
    gcs = Signer(KEY, timestamp=now_stamp())
    fresh = gcs.pack(arm(1))
    assert handled(ep, fresh) == ["COMMAND_LONG"]
    assert handled(ep, fresh, sender="again") == []
    assert ep.counters.replays_rejected == 2


def test_unprotected_messages_stay_accepted_unsigned() -> None:
    ep = vehicle(1)
    plain = mavlink2.MAVLink(None, srcSystem=255, srcComponent=190)
    hb = plain.heartbeat_encode(6, 8, 0, 0, 4).pack(plain)
    assert handled(ep, bytes(hb)) == ["HEARTBEAT"]
    cmd = arm(1).pack(plain)
    assert handled(ep, bytes(cmd)) == []
    assert ep.counters.unsigned_rejected == 1
