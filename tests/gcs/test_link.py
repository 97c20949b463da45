"""gcs.link: endpoint parsing, and real loopback UDP/TCP against a sitl child.

Every socket binds 127.0.0.1 on a free port; every simulator is a child
process ended by its PID (``SimProcess.close``); loops are bounded.
"""

from __future__ import annotations

import socket
import threading
import time
from collections.abc import Iterator

import pytest
from pymavlink.dialects.v20 import ardupilotmega
from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.errors import LinkError, LinkTimeoutError, UsageError
from gcs.link import (
    Endpoint,
    Fleet,
    Link,
    TcpLink,
    UdpLink,
    open_links,
    parse_endpoints,
    parse_signing_key,
)
from gcs.mission_client import (
    Timeouts,
    Upload,
    run_transfers,
)
from planner.types import MissionItem
from tests.sitl_harness import SimProcess

KEY_HEX = "42" * 32


def test_parse_endpoints_ranges_pins_and_kinds() -> None:
    eps = parse_endpoints("udp:127.0.0.1:14560-14562, 7=udp:127.0.0.1:15000")
    assert [e.port for e in eps] == [14560, 14561, 14562, 15000]
    assert [e.sysid for e in eps] == [None, None, None, 7]
    assert str(eps[3]) == "7=udp:127.0.0.1:15000"
    (tcp,) = parse_endpoints("tcp:127.0.0.1:5760")
    assert tcp == Endpoint(kind="tcp", host="127.0.0.1", port=5760)
    (listen,) = parse_endpoints("udpin:0.0.0.0:14550")
    assert listen.kind == "udpin"
    for bad in (
        "",
        "udp:host",
        "serial:/dev/ttyUSB0",
        "udp:h:9-3",
        "0=udp:h:1",
        "tcp:h:1-2",
    ):
        with pytest.raises(UsageError, match="--vehicles"):
            parse_endpoints(bad)


def test_parse_signing_key() -> None:
    assert parse_signing_key(None) is None
    assert parse_signing_key(KEY_HEX) == b"\x42" * 32
    for bad in ("42" * 31, "zz" * 32):
        with pytest.raises(UsageError, match="64 hex digits"):
            parse_signing_key(bad)


def test_bind_conflict_is_a_link_error() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
        with pytest.raises(LinkError, match="cannot bind"):
            UdpLink(bind=("127.0.0.1", port))


def test_tcp_connect_refused_is_a_link_error() -> None:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    with pytest.raises(LinkError, match="cannot connect"):
        TcpLink("127.0.0.1", port, connect_timeout_s=1.0)


def _vehicle_heartbeat(sysid: int) -> bytes:
    class Sink:
        data = b""

        def write(self, b: bytes) -> None:
            Sink.data += bytes(b)

    mav = mavlink2.MAVLink(Sink(), srcSystem=sysid, srcComponent=1)
    mav.heartbeat_send(
        mavlink2.MAV_TYPE_QUADROTOR, mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA, 0, 0, 3, 3
    )
    return Sink.data


def test_decode_drops_bad_unknown_and_own_frames() -> None:
    """Link.decode is gcs.frames.FrameDecoder on the link's own dialect object:
    a bad CRC and a message id the common dialect lacks (ArduPilot's AHRS2)
    are counted and dropped, our own frames skipped, a split frame joined."""
    link = Link()
    assert link.frames.mav is link.mav
    beat = _vehicle_heartbeat(9)
    corrupt = bytearray(beat)
    corrupt[12] ^= 0xFF  # a payload byte: the CRC no longer holds
    ahrs2 = ardupilotmega.MAVLink_ahrs2_message(0.0, 0.0, 0.0, 100.0, 0, 0)
    unknown = ahrs2.pack(ardupilotmega.MAVLink(None, srcSystem=7, srcComponent=1))
    own = mavlink.heartbeat().pack(
        mavlink2.MAVLink(
            None, srcSystem=mavlink.GCS_SYSID, srcComponent=mavlink.GCS_COMPID
        )
    )
    got = link.decode(bytes(corrupt) + unknown + own + beat[:5], None, 1.0)
    assert got == []
    (rec,) = link.decode(beat[5:], None, 2.0)  # the rest of a TCP chunk
    assert isinstance(rec.msg, mavlink2.MAVLink_heartbeat_message)
    assert (rec.sysid, rec.time_s, rec.frame) == (9, 2.0, beat)
    assert (link.bad_frames, link.frames.unknown_frames) == (1, 1)
    assert link.sysids == {9}  # the unknown frame's sysid 7 was not learnt
    # Only the last datagram's unknown frames wait for a log, so a reader
    # that never takes them holds no more.
    assert link.frames.unknown == []
    link.decode(unknown, None, 3.0)
    link.decode(unknown + unknown, None, 4.0)
    assert link.frames.take_unknown() == [unknown, unknown]


@pytest.mark.timeout(20)
def test_unknown_dialect_frames_reach_the_tlog_tap_but_route_nothing() -> None:
    """ArduPilot's own messages (not in the common dialect) are logged as
    received, but create no peer: nothing verified them."""
    ahrs2 = ardupilotmega.MAVLink_ahrs2_message(0.0, 0.0, 0.0, 100.0, 0, 0)
    unknown = ahrs2.pack(ardupilotmega.MAVLink(None, srcSystem=7, srcComponent=1))
    beat = _vehicle_heartbeat(9)
    tapped: list[bytes] = []
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as vehicle,
        Fleet([UdpLink()], tap=lambda _t, frame: tapped.append(frame)) as fleet,
    ):
        (link,) = fleet.links
        assert isinstance(link, UdpLink)
        vehicle.sendto(unknown + beat, ("127.0.0.1", link.port))
        deadline = time.monotonic() + 5.0
        while beat not in tapped and time.monotonic() < deadline:
            fleet.poll(0.05)
    assert unknown in tapped
    assert beat in tapped
    assert set(fleet.peers) == {9}


@pytest.mark.timeout(20)
def test_tcp_link_both_ways() -> None:
    """A vehicle on TCP (ArduPilot SITL style): we hear it and it hears us."""
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(1)
    port = server.getsockname()[1]
    got: list[bytes] = []

    def vehicle() -> None:
        conn, _ = server.accept()
        with conn:
            conn.settimeout(5)
            conn.sendall(_vehicle_heartbeat(9) * 2)
            deadline = time.monotonic() + 5
            while time.monotonic() < deadline and not got:
                try:
                    got.append(conn.recv(4096))
                except TimeoutError:
                    break

    t = threading.Thread(target=vehicle, daemon=True)
    t.start()
    with Fleet(open_links(parse_endpoints(f"tcp:127.0.0.1:{port}"))) as fleet:
        heard = fleet.wait_heartbeats([9], timeout_s=5)
        assert set(heard) == {9}
        t.join(timeout=6)
    server.close()
    assert got
    assert got[0][0] == 0xFD


# -- against the simulator over loopback UDP ------------------------------------


@pytest.fixture
def sim3() -> Iterator[SimProcess]:
    with SimProcess(["--vehicles", "3", "--base-port", "0", "--speedup", "50"]) as sim:
        yield sim


def _spec(sim: SimProcess) -> str:
    return ",".join(f"udp:127.0.0.1:{p}" for _, p in sorted(sim.ports.items()))


def _items(n: int) -> tuple[MissionItem, ...]:
    items = [
        MissionItem(seq=0, frame=0, command=16, x_e7=473977420, y_e7=85455940, z_m=488)
    ]
    items.append(MissionItem(seq=1, frame=3, command=22, z_m=50.0))
    for k in range(n):
        items.append(
            MissionItem(
                seq=len(items),
                frame=3,
                command=16,
                param1=1.0,
                x_e7=473980000 + 500 * k,
                y_e7=85460000,
                z_m=50.0,
            )
        )
    items.append(MissionItem(seq=len(items), frame=2, command=20))
    return tuple(items)


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_one_socket_many_vehicles_routed_by_sysid(sim3: SimProcess) -> None:
    with Fleet(open_links(parse_endpoints(_spec(sim3)))) as fleet:
        heard = fleet.wait_heartbeats([1, 2, 3], timeout_s=5)
        assert set(heard) == {1, 2, 3}
        assert len(fleet.links) == 1  # three vehicles share one UDP socket
        assert all(
            int(hb.autopilot) == mavlink2.MAV_AUTOPILOT_ARDUPILOTMEGA
            for hb in heard.values()
        )
        # A command to sysid 2 is answered by sysid 2 alone.
        fleet.send(
            mavlink.request_message(2, mavlink2.MAVLINK_MSG_ID_AUTOPILOT_VERSION), 2
        )
        acks: list[int] = []
        deadline = time.monotonic() + 3
        while time.monotonic() < deadline and not acks:
            acks += [
                r.sysid for r in fleet.poll(0.05) if r.msg.get_type() == "COMMAND_ACK"
            ]
        assert acks == [2]


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_listen_for_vehicles_that_push_to_us() -> None:
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as probe:
        probe.bind(("127.0.0.1", 0))
        port = probe.getsockname()[1]
    spec = f"udpin:127.0.0.1:{port}"
    with (
        Fleet(open_links(parse_endpoints(spec))) as fleet,
        SimProcess(
            [
                "--vehicles",
                "2",
                "--base-port",
                "0",  # any free ports: the vehicles push to us
                "--gcs",
                f"udp:127.0.0.1:{port}",
            ]
        ),
    ):
        heard = fleet.wait_heartbeats([1, 2], timeout_s=5)
        assert set(heard) == {1, 2}
        up = {1: Upload(1, items=_items(2))}
        run_transfers(fleet, up, max_s=20)
        assert up[1].error is None


@pytest.mark.integration
@pytest.mark.timeout(60)
def test_signing_key_signs_what_we_send() -> None:
    key = parse_signing_key(KEY_HEX)
    args = ["--vehicles", "1", "--base-port", "0", "--signing-key", KEY_HEX]
    with SimProcess(args) as sim:
        spec = _spec(sim)
        with Fleet(open_links(parse_endpoints(spec), signing_key=key)) as fleet:
            fleet.wait_heartbeats([1], timeout_s=5)
            up = {1: Upload(1, items=_items(2))}
            run_transfers(fleet, up, max_s=20)
            assert up[1].error is None
        # Unsigned mission messages are ignored by a signed vehicle.
        with Fleet(open_links(parse_endpoints(spec))) as fleet:
            fleet.wait_heartbeats([1], timeout_s=5)
            quick = Timeouts(ack_s=0.2, retries=2)
            up = {1: Upload(1, items=_items(2), timeouts=quick)}
            run_transfers(fleet, up, max_s=20)
            assert isinstance(up[1].error, LinkTimeoutError)
