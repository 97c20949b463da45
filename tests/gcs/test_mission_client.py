"""gcs.mission_client state machines, in memory, with loss at every step.

The vehicle side is the simulator's pure :class:`sitl.mission_server.MissionServer`
(tests are where gcs and sitl meet); every message crosses a real MAVLink 2
encode/decode with two dialect objects, so source ids and field packing are
those of the wire.
"""

from __future__ import annotations

import math
import random
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import LinkTimeoutError, MissionRejectedError
from gcs.mavlink import AUTOPILOT_COMPID, GCS_COMPID, GCS_SYSID
from gcs.mission_client import (
    Clear,
    Download,
    Timeouts,
    Transfer,
    Upload,
    compare_missions,
    item_to_msg,
    result_name,
)
from planner.types import MissionItem
from sitl.mission_server import MissionServer

GCS = (GCS_SYSID, GCS_COMPID)
SYSID = 3
HOME = MissionItem(seq=0, frame=0, command=16, x_e7=473977420, y_e7=85455940, z_m=488)


def survey(n: int = 5, *, home: bool = True) -> tuple[MissionItem, ...]:
    items = [HOME] if home else []
    items.append(MissionItem(seq=len(items), frame=3, command=22, z_m=100.0))
    for k in range(n):
        items.append(
            MissionItem(
                seq=len(items),
                frame=3,
                command=16,
                param1=2.0,
                x_e7=473980000 + 1000 * k,
                y_e7=85460000 - 700 * k,
                z_m=100.0,
            )
        )
    items.append(MissionItem(seq=len(items), frame=2, command=20))
    return tuple(items)


class _Sink:
    def __init__(self) -> None:
        self.data = b""

    def write(self, b: bytes) -> None:
        self.data += bytes(b)


class Wire:
    """Encode on one side, decode on the other (MAVLink 2, both directions)."""

    def __init__(self) -> None:
        self._vs, self._gs = _Sink(), _Sink()
        vehicle = (SYSID, AUTOPILOT_COMPID)
        self.vehicle_tx = mavlink2.MAVLink(self._vs, *vehicle)
        self.gcs_tx = mavlink2.MAVLink(self._gs, *GCS)
        self.gcs_rx = mavlink2.MAVLink(None, *GCS)
        self.vehicle_rx = mavlink2.MAVLink(None, *vehicle)

    def _cross(self, msg: Any, tx: Any, sink: _Sink, rx: Any) -> Any:
        sink.data = b""
        tx.send(msg)
        out = rx.parse_buffer(sink.data)
        assert out is not None
        assert len(out) == 1
        return out[0]

    def to_gcs(self, msg: Any) -> Any:
        return self._cross(msg, self.vehicle_tx, self._vs, self.gcs_rx)

    def to_vehicle(self, msg: Any) -> Any:
        return self._cross(msg, self.gcs_tx, self._gs, self.vehicle_rx)


Drop = Callable[[str, int, Any], bool]


class Box:
    """Holds a MissionServer whether its calls mutate it or return a new one."""

    def __init__(self, server: MissionServer) -> None:
        self.server = server

    def _take(self, result: Any) -> list[Any]:
        if isinstance(result, tuple):
            self.server, result = result
        return list(result.messages)

    def handle(self, msg: Any, now_s: float) -> list[Any]:
        return self._take(self.server.handle(msg, src=GCS, now_s=now_s))

    def poll(self, now_s: float) -> list[Any]:
        return self._take(self.server.poll(now_s=now_s))

    def mission(self) -> tuple[MissionItem, ...]:
        return tuple(self.server.mission())

    def store(self, items: tuple[MissionItem, ...]) -> None:
        """Put ``items`` on board through the protocol itself."""
        up = Upload(SYSID, items=items)
        drive(up, self)
        assert up.error is None
        assert self.mission() == items


def drive(
    transfer: Transfer,
    server: Box | None,
    *,
    drop: Drop = lambda _d, _n, _m: False,
    max_s: float = 60.0,
    dt: float = 0.01,
    vehicle: Callable[[Any, float], list[Any]] | None = None,
) -> float:
    """Run ``transfer`` against ``server`` on a fake clock; returns the time."""
    wire = Wire()
    t = 0.0
    n = {"up": 0, "down": 0}
    to_vehicle = list(transfer.start(t))
    while not transfer.done and t < max_s:
        to_gcs: list[Any] = []
        for msg in to_vehicle:
            n["up"] += 1
            if drop("up", n["up"], msg):
                continue
            m = wire.to_vehicle(msg)
            if vehicle is not None:
                to_gcs.extend(vehicle(m, t))
            elif server is not None:
                to_gcs.extend(server.handle(m, t))
        if server is not None:
            to_gcs.extend(server.poll(t))
        to_vehicle = []
        for msg in to_gcs:
            n["down"] += 1
            if drop("down", n["down"], msg):
                continue
            to_vehicle.extend(transfer.handle(wire.to_gcs(msg), t))
        t += dt
        to_vehicle.extend(transfer.poll(t))
    return t


def _drop_nth(direction: str, k: int) -> Drop:
    def drop(d: str, n: int, _msg: Any) -> bool:
        return d == direction and n == k

    return drop


def ardupilot_server(capacity: int = 700) -> Box:
    return Box(MissionServer(capacity=capacity, home_item=lambda: HOME))


# -- upload ----------------------------------------------------------------------


def test_upload_clean() -> None:
    items = survey()
    server = ardupilot_server()
    up = Upload(SYSID, items=items)
    t = drive(up, server)
    assert up.done
    assert up.error is None
    assert up.confirmed
    assert up.progress == (len(items), len(items))
    assert server.mission() == items
    assert t < 0.5


def _message_count(items: tuple[MissionItem, ...]) -> tuple[int, int]:
    counts = {"up": 0, "down": 0}

    def count(direction: str, n: int, msg: Any) -> bool:
        counts[direction] = max(counts[direction], n)
        return False

    drive(Upload(SYSID, items=items), ardupilot_server(), drop=count)
    return counts["up"], counts["down"]


@pytest.mark.parametrize("direction", ["up", "down"])
def test_upload_survives_the_loss_of_any_single_message(direction: str) -> None:
    items = survey(3)
    ups, downs = _message_count(items)
    total = ups if direction == "up" else downs
    for k in range(1, total + 1):
        server = ardupilot_server()
        up = Upload(SYSID, items=items)
        drive(up, server, drop=_drop_nth(direction, k))
        assert up.done, (direction, k)
        assert up.error is None, (direction, k)
        assert server.mission() == items, (direction, k)


@pytest.mark.parametrize("seed", range(8))
def test_upload_with_30_percent_loss_both_ways(seed: int) -> None:
    rng = random.Random(seed)
    items = survey(8)
    server = ardupilot_server()
    up = Upload(SYSID, items=items)
    drive(up, server, drop=lambda _d, _n, _m: rng.random() < 0.3, max_s=120)
    assert up.error is None
    assert server.mission() == items


def test_upload_nack_carries_result_and_seq() -> None:
    server = ardupilot_server(capacity=3)
    up = Upload(SYSID, items=survey(5))
    t = drive(up, server, max_s=120)
    assert isinstance(up.error, MissionRejectedError)
    assert up.error.result == mavlink2.MAV_MISSION_NO_SPACE
    assert up.error.sysid == SYSID
    assert "MAV_MISSION_NO_SPACE" in str(up.error)
    # Without a word from the vehicle, NO_SPACE may be a store still booting:
    # retried for Timeouts.ready_s, then refused.
    assert 30.0 <= t < 32.0
    assert "after waiting 30 s for the vehicle to be ready" in str(up.error)


class BootingVehicle:
    """ArduPilot right after boot: for ``boot_s`` an upload is answered
    STATUSTEXT "Only 0 items are supported" and MISSION_ACK NO_SPACE."""

    def __init__(self, boot_s: float, capacity_text: str = "Only 0 items") -> None:
        self.boot_s = boot_s
        self.text = capacity_text
        self.server = ardupilot_server()
        self.refused = 0

    def __call__(self, msg: Any, now_s: float) -> list[Any]:
        if msg.get_type() == "MISSION_COUNT" and now_s < self.boot_s:
            self.refused += 1
            return [
                mavlink2.MAVLink_statustext_message(
                    6, f"{self.text} are supported".encode()
                ),
                mavlink2.MAVLink_mission_ack_message(
                    *GCS, mavlink2.MAV_MISSION_NO_SPACE, 0
                ),
            ]
        return self.server.handle(msg, now_s)


def test_no_space_while_booting_is_not_ready_yet_and_the_upload_retries() -> None:
    items = survey(3)
    vehicle = BootingVehicle(boot_s=4.0)
    up = Upload(SYSID, items=items)
    t = drive(up, None, vehicle=vehicle)
    assert up.error is None
    assert up.confirmed
    assert vehicle.server.mission() == items
    assert vehicle.refused >= 4  # retried about once a second
    assert up.not_ready_s == pytest.approx(4.0, abs=1.1)
    assert t < 6.0


def test_no_space_for_a_real_capacity_fails_at_once_with_the_vehicles_words() -> None:
    vehicle = BootingVehicle(boot_s=1e9, capacity_text="Only 3 items")
    up = Upload(SYSID, items=survey(5))
    t = drive(up, None, vehicle=vehicle)
    assert isinstance(up.error, MissionRejectedError)
    assert vehicle.refused == 1
    assert t < 0.1
    assert 'the vehicle says "Only 3 items are supported"' in str(up.error)


def test_upload_unsupported_frame_names_the_item() -> None:
    items = list(survey(3))
    items[3] = MissionItem(seq=3, frame=1, command=16, z_m=5.0)  # LOCAL_NED
    server = ardupilot_server()
    up = Upload(SYSID, items=tuple(items))
    drive(up, server)
    assert isinstance(up.error, MissionRejectedError)
    assert up.error.result == mavlink2.MAV_MISSION_UNSUPPORTED_FRAME
    assert up.error.seq == 3


def test_upload_times_out_after_five_retries_of_count() -> None:
    up = Upload(SYSID, items=survey(2))
    sent: list[str] = []

    def vehicle(m: Any, _t: float) -> list[Any]:
        sent.append(m.get_type())
        return []

    t = drive(up, None, vehicle=vehicle, max_s=30)
    assert isinstance(up.error, LinkTimeoutError)
    assert sent == ["MISSION_COUNT"] * 6  # first + 5 retries
    assert 6 * 1.5 - 0.05 <= t <= 6 * 1.5 + 0.1


def test_upload_serves_legacy_requests_in_any_order_and_shrugs_off_invalid_sequence() -> (
    None
):
    items = survey(4)
    order = [0, 2, 1, 1, 3, 5, 4, 6, 0, 7]  # repeats and backwards; ends on last
    got: dict[int, MissionItem] = {}
    state = {"i": 0}

    def vehicle(m: Any, _t: float) -> list[Any]:
        if m.get_type() == "MISSION_ITEM_INT":
            got[m.seq] = m
        if state["i"] < len(order):
            seq = order[state["i"]]
            state["i"] += 1
            legacy = state["i"] % 2 == 0
            if state["i"] == 4:  # a stray INVALID_SEQUENCE is not fatal
                return [
                    mavlink2.MAVLink_mission_ack_message(
                        *GCS, mavlink2.MAV_MISSION_INVALID_SEQUENCE, 0
                    ),
                    mavlink2.MAVLink_mission_request_message(*GCS, seq, 0),
                ]
            cls = (
                mavlink2.MAVLink_mission_request_message
                if legacy
                else mavlink2.MAVLink_mission_request_int_message
            )
            return [cls(*GCS, seq, 0)]
        return [mavlink2.MAVLink_mission_ack_message(*GCS, 0, 0)]

    up = Upload(SYSID, items=items)
    drive(up, None, vehicle=vehicle)
    assert up.error is None
    assert up.confirmed
    assert sorted(got) == list(range(len(items)))


def test_upload_without_final_ack_ends_unconfirmed() -> None:
    items = survey(1)
    server = ardupilot_server()
    up = Upload(SYSID, items=items)
    drive(
        up,
        server,
        drop=lambda d, _n, m: d == "down" and m.get_type() == "MISSION_ACK",
    )
    assert up.done
    assert up.error is None
    assert not up.confirmed
    assert server.mission() == items  # the read-back decides


def test_ignores_other_vehicles_and_other_mission_types() -> None:
    up = Upload(SYSID, items=survey(1))
    up.start(0.0)
    fence = mavlink2.MAVLink_mission_request_int_message(*GCS, 0, 1)
    fence._header = mavlink2.MAVLink_header(0, srcSystem=SYSID, srcComponent=1)
    other = mavlink2.MAVLink_mission_request_int_message(*GCS, 0, 0)
    other._header = mavlink2.MAVLink_header(0, srcSystem=SYSID + 1, srcComponent=1)
    assert up.handle(fence, 0.1) == []
    assert up.handle(other, 0.1) == []


# -- download, clear, compare -------------------------------------------------------


@pytest.mark.parametrize("direction", ["up", "down"])
def test_download_survives_the_loss_of_any_single_message(direction: str) -> None:
    items = survey(3)
    server = ardupilot_server()
    server.store(items)
    for k in range(1, 12):
        down = Download(SYSID)
        drive(down, server, drop=_drop_nth(direction, k))
        assert down.error is None, (direction, k)
        assert compare_missions(items, down.items) == []


@pytest.mark.parametrize("seed", range(6))
def test_download_with_15_percent_loss_both_ways(seed: int) -> None:
    # Download is GCS-driven: 5 retries of a 0.25 s request per item (the
    # spec's budget) ride out 15 % loss each way; 30 % would exhaust it on
    # some item about one run in five.
    rng = random.Random(100 + seed)
    items = survey(10)
    server = ardupilot_server()
    server.store(items)
    down = Download(SYSID)
    drive(down, server, drop=lambda _d, _n, _m: rng.random() < 0.15, max_s=120)
    assert down.error is None
    assert compare_missions(items, down.items) == []


def test_download_empty_mission_and_timeout() -> None:
    server = Box(MissionServer())
    down = Download(SYSID)
    drive(down, server)
    assert down.error is None
    assert down.items == ()
    silent = Download(SYSID, timeouts=Timeouts(ack_s=0.2, retries=2))
    t = drive(silent, None, vehicle=lambda _m, _t: [])
    assert isinstance(silent.error, LinkTimeoutError)
    assert t == pytest.approx(0.6, abs=0.05)


def test_clear_with_loss_then_nothing_on_board() -> None:
    server = ardupilot_server()
    server.store(survey(2))
    clear = Clear(SYSID)
    drive(clear, server, drop=lambda d, n, _m: d == "down" and n == 1)
    assert clear.error is None
    assert server.mission() in ((), (HOME,))


def test_compare_missions_tolerances() -> None:
    planned = survey(2)
    assert compare_missions(planned, planned) == []
    onboard = list(planned)
    onboard[0] = MissionItem(seq=0, frame=0, command=16, x_e7=1, y_e7=2, z_m=400.0)
    onboard[2] = MissionItem(
        **{**_fields(planned[2]), "x_e7": planned[2].x_e7 + 1, "current": 1}
    )
    assert compare_missions(planned, onboard, firmware="ardupilot") == []
    assert compare_missions(planned, onboard, firmware="px4")  # seq 0 counts there
    onboard[3] = MissionItem(**{**_fields(planned[3]), "param1": 3.0})
    diffs = compare_missions(planned, onboard)
    assert diffs == ["seq 3: param1 is 3.0, planned 2.0"]
    assert compare_missions(planned, planned[:-1]) == [
        f"{len(planned) - 1} items on board, {len(planned)} planned"
    ]
    nan = MissionItem(**{**_fields(planned[1]), "param4": math.nan})
    assert compare_missions([nan], [nan], firmware="px4") == []


def test_compare_by_meaning_follows_how_ardupilot_stores_missions() -> None:
    """What ArduCopter 4.7 SITL reads back for what we upload."""
    planned = survey(2)  # home, takeoff, 2 waypoints (hold 2 s), RTL frame 2
    onboard = list(planned)
    # RTL has no position: read back with frame 0 and zeros.
    onboard[-1] = MissionItem(seq=planned[-1].seq, frame=0, command=20)
    # MISSION_ITEM_INT twin frame; altitude in whole centimetres.
    onboard[2] = MissionItem(**{**_fields(planned[2]), "frame": 6, "z_m": 100.004})
    # Unused waypoint params (acceptance radius, yaw) are not stored.
    onboard[3] = MissionItem(**{**_fields(planned[3]), "param2": 0.0, "param4": 0.0})
    assert compare_missions(planned, onboard) == []
    # Hold time is kept in whole seconds: 2.5 s reads back as 2.
    half = list(planned)
    half[2] = MissionItem(**{**_fields(planned[2]), "param1": 2.5})
    truncated = list(planned)
    truncated[2] = MissionItem(**{**_fields(planned[2]), "param1": 2.0})
    assert compare_missions(half, truncated, firmware="ardupilot") == []
    assert compare_missions(half, truncated, firmware="px4") == [
        "seq 2: param1 is 2.0, planned 2.5"
    ]
    # What still counts: a position, an altitude, a frame with a position.
    moved = list(planned)
    moved[2] = MissionItem(**{**_fields(planned[2]), "y_e7": planned[2].y_e7 + 5})
    assert compare_missions(planned, moved) == [
        f"seq 2: y_e7 is {planned[2].y_e7 + 5}, planned {planned[2].y_e7}"
    ]
    amsl = list(planned)
    amsl[2] = MissionItem(**{**_fields(planned[2]), "frame": 0})
    assert compare_missions(planned, amsl) == ["seq 2: frame is 0, planned 3"]
    low = list(planned)
    low[3] = MissionItem(**{**_fields(planned[3]), "z_m": 99.9})
    assert compare_missions(planned, low) == ["seq 3: z_m is 99.9, planned 100.0"]
    other = list(planned)
    other[-1] = MissionItem(seq=planned[-1].seq, frame=0, command=21)
    assert compare_missions(planned, other) == ["seq 4: command is 21, planned 20"]


def _fields(item: MissionItem) -> dict[str, Any]:
    return {name: getattr(item, name) for name in MissionItem.__slots__}


def test_item_round_trip_and_result_names() -> None:
    item = survey(1)[2]
    msg = Wire().to_gcs(item_to_msg(GCS_SYSID, item))
    from gcs.mission_client import item_from_msg

    assert item_from_msg(msg) == item
    assert result_name(13) == "MAV_MISSION_INVALID_SEQUENCE"
    assert result_name(999) == "MAV_MISSION_RESULT 999"


def test_a_vehicle_that_goes_silent_while_not_ready_times_out() -> None:
    vehicle = BootingVehicle(boot_s=1e9)
    up = Upload(SYSID, items=survey(2), timeouts=Timeouts(ack_s=0.5, retries=3))
    answering = {"on": True}

    def flaky(msg: Any, now_s: float) -> list[Any]:
        if now_s > 3.0:
            answering["on"] = False
        return vehicle(msg, now_s) if answering["on"] else []

    t = drive(up, None, vehicle=flaky)
    assert isinstance(up.error, LinkTimeoutError)
    assert t < 3.0 + 1.0 + 4 * 0.5 + 0.1
