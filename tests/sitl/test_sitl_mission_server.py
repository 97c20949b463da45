"""The mission server state machine, driven with an injected clock."""

from __future__ import annotations

from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from planner.types import MissionItem
from sitl.mission_server import (
    FINAL_ACK_COPIES,
    RE_REQUEST_S,
    UPLOAD_CANCEL_S,
    MissionServer,
    item_message,
)


class Box:
    """Holds the immutable server between events, so tests read like a log."""

    def __init__(self, **kw: Any) -> None:
        self.s = MissionServer(**kw)

    def handle(self, msg: Any, *, src: tuple[int, int], now_s: float) -> Any:
        self.s, out = self.s.handle(msg, src=src, now_s=now_s)
        return out

    def poll(self, *, now_s: float) -> Any:
        self.s, out = self.s.poll(now_s=now_s)
        return out

    def mission(self, mission_type: int = 0) -> tuple[MissionItem, ...]:
        return self.s.mission(mission_type)

    @property
    def busy(self) -> bool:
        return self.s.busy

    def set_current(self, seq: int) -> None:
        self.s = self.s.with_current(seq)


GCS = (255, 190)
OTHER = (254, 190)
LAT, LON = 473977420, 85455940


def home() -> MissionItem:
    return MissionItem(seq=0, frame=0, command=16, x_e7=LAT, y_e7=LON, z_m=488.0)


def mission(n: int = 4) -> list[MissionItem]:
    items = [MissionItem(seq=0, frame=0, command=16, x_e7=1, y_e7=2, z_m=3.0)]
    items.append(MissionItem(seq=1, frame=3, command=22, z_m=30.0))
    items += [
        MissionItem(
            seq=i, frame=3, command=16, param1=2.0, x_e7=LAT + 100 * i, y_e7=LON, z_m=30
        )
        for i in range(2, n - 1)
    ]
    items.append(MissionItem(seq=n - 1, frame=3, command=20))
    return items


def count(n: int, mtype: int = 0) -> Any:
    return mavlink2.MAVLink_mission_count_message(
        target_system=1, target_component=1, count=n, mission_type=mtype
    )


def item_msg(it: MissionItem, mtype: int = 0) -> Any:
    return item_message(it, target=(1, 1), mission_type=mtype)


def request_list(mtype: int = 0) -> Any:
    return mavlink2.MAVLink_mission_request_list_message(
        target_system=1, target_component=1, mission_type=mtype
    )


def request_int(seq: int, mtype: int = 0) -> Any:
    return mavlink2.MAVLink_mission_request_int_message(
        target_system=1, target_component=1, seq=seq, mission_type=mtype
    )


def kinds(out: Any) -> list[str]:
    return [m.get_type() for m in out.messages]


def acks(out: Any) -> list[int]:
    return [m.type for m in out.messages if m.get_type() == "MISSION_ACK"]


def upload_clean(server: Box, items: list[MissionItem], now: float = 0.0) -> None:
    out = server.handle(count(len(items)), src=GCS, now_s=now)
    for it in items:
        (req,) = out.messages
        assert req.get_type() == "MISSION_REQUEST_INT"
        assert req.seq == it.seq
        assert (req.target_system, req.target_component) == GCS
        out = server.handle(item_msg(it), src=GCS, now_s=now)
    assert acks(out) == [0] * FINAL_ACK_COPIES
    assert out.changed == 0


def test_upload_px4_stores_items_as_sent() -> None:
    server = Box()
    items = mission()
    upload_clean(server, items)
    assert server.mission(0) == tuple(items)
    assert not server.busy


def test_upload_ardupilot_replaces_seq0_with_home() -> None:
    server = Box(home_item=home)
    items = mission()
    upload_clean(server, items)
    assert server.mission(0)[0] == home()
    assert server.mission(0)[1:] == tuple(items[1:])


def test_empty_ardupilot_mission_downloads_as_home_alone() -> None:
    server = Box(home_item=home)
    out = server.handle(request_list(), src=GCS, now_s=0)
    assert kinds(out) == ["MISSION_COUNT"]
    assert out.messages[0].count == 1
    (it,) = server.handle(request_int(0), src=GCS, now_s=0).messages
    assert (it.x, it.y, it.z) == (LAT, LON, 488.0)


class ScriptedGcs:
    """A GCS that behaves like MAVSDK: re-sends COUNT every 0.5 s until the first
    request, serves any requested seq, never re-sends an item on its own."""

    def __init__(self, items: list[MissionItem]) -> None:
        self.items = items
        self.requested = False
        self.last_count_s = 0.0
        self.result: int | None = None

    def start(self) -> list[Any]:
        return [count(len(self.items))]

    def receive(self, msg: Any) -> list[Any]:
        kind = msg.get_type()
        if kind == "MISSION_REQUEST_INT":
            self.requested = True
            return [item_msg(self.items[msg.seq])]
        if kind == "MISSION_ACK" and self.result is None:
            self.result = msg.type
        return []

    def poll(self, now: float) -> list[Any]:
        if not self.requested and now - self.last_count_s >= 0.5:
            self.last_count_s = now
            return [count(len(self.items))]
        return []


def run_lossy_upload(
    drop: set[int], items: list[MissionItem]
) -> tuple[Box, int | None, float]:
    """Run an upload where the messages with these indices (both directions,
    in order of sending) are lost. Returns the server, ACK result, and time."""
    server = Box()
    gcs = ScriptedGcs(items)
    sent = 0
    now = 0.0
    to_vehicle = gcs.start()
    while now < 20.0 and gcs.result is None:
        to_gcs: list[Any] = []
        for m in to_vehicle:
            sent += 1
            if sent - 1 in drop:
                continue
            to_gcs.extend(server.handle(m, src=GCS, now_s=now).messages)
        to_gcs.extend(server.poll(now_s=now).messages)
        to_vehicle = []
        for m in to_gcs:
            sent += 1
            if sent - 1 in drop:
                continue
            to_vehicle.extend(gcs.receive(m))
        now += 0.05
        to_vehicle.extend(gcs.poll(now))
    return server, gcs.result, now


N_ITEMS = 5
# One clean upload sends 1 COUNT + N (request, item) pairs + FINAL_ACK_COPIES acks.
CLEAN_MESSAGES = 1 + 2 * N_ITEMS


@pytest.mark.parametrize("lost", range(CLEAN_MESSAGES))
def test_upload_survives_the_loss_of_any_one_message(lost: int) -> None:
    items = mission(N_ITEMS)
    server, result, took = run_lossy_upload({lost}, items)
    assert result == mavlink2.MAV_MISSION_ACCEPTED
    assert server.mission(0) == tuple(items)
    assert took < 2.0  # MAVSDK's own timeout is 2.5 s after its last send


def test_upload_survives_losing_all_but_one_final_ack() -> None:
    items = mission(N_ITEMS)
    drop = set(range(CLEAN_MESSAGES, CLEAN_MESSAGES + FINAL_ACK_COPIES - 1))
    _server, result, _ = run_lossy_upload(drop, items)
    assert result == mavlink2.MAV_MISSION_ACCEPTED


def test_missing_item_is_re_requested_after_re_request_s() -> None:
    server = Box()
    server.handle(count(3), src=GCS, now_s=10.0)
    assert server.poll(now_s=10.0 + RE_REQUEST_S - 0.01).messages == ()
    (req,) = server.poll(now_s=10.0 + RE_REQUEST_S).messages
    assert req.get_type() == "MISSION_REQUEST_INT"
    assert req.seq == 0
    assert RE_REQUEST_S <= 1.0


def test_upload_cancelled_after_8_s_and_old_mission_kept() -> None:
    server = Box()
    old = mission(3)
    upload_clean(server, old)
    server.handle(count(4), src=GCS, now_s=100.0)
    server.handle(item_msg(mission(4)[0]), src=GCS, now_s=100.0)
    t = 100.0
    while t < 100.0 + UPLOAD_CANCEL_S - 0.1:
        t += 0.1
        out = server.poll(now_s=t)
        assert mavlink2.MAV_MISSION_OPERATION_CANCELLED not in acks(out)
    out = server.poll(now_s=100.0 + UPLOAD_CANCEL_S)
    assert acks(out) == [mavlink2.MAV_MISSION_OPERATION_CANCELLED]
    assert not server.busy
    assert server.mission(0) == tuple(old)


@pytest.mark.parametrize(
    ("bad", "result"),
    [
        (
            MissionItem(seq=1, frame=1, command=16),
            mavlink2.MAV_MISSION_UNSUPPORTED_FRAME,
        ),
        (MissionItem(seq=1, frame=3, command=64999), mavlink2.MAV_MISSION_UNSUPPORTED),
    ],
)
def test_rejected_item_ends_upload_and_keeps_old_mission(
    bad: MissionItem, result: int
) -> None:
    server = Box()
    old = mission(3)
    upload_clean(server, old)
    server.handle(count(3), src=GCS, now_s=1)
    server.handle(item_msg(mission(3)[0]), src=GCS, now_s=1)
    out = server.handle(item_msg(bad), src=GCS, now_s=1)
    assert acks(out) == [result]
    assert not server.busy
    assert server.mission(0) == tuple(old)


def test_no_space() -> None:
    server = Box(capacity=10)
    assert acks(server.handle(count(11), src=GCS, now_s=0)) == [
        mavlink2.MAV_MISSION_NO_SPACE
    ]
    assert not server.busy


def test_duplicate_item_ignored_future_item_invalid_sequence() -> None:
    server = Box()
    items = mission(4)
    server.handle(count(4), src=GCS, now_s=0)
    server.handle(item_msg(items[0]), src=GCS, now_s=0)
    assert server.handle(item_msg(items[0]), src=GCS, now_s=0).messages == ()
    out = server.handle(item_msg(items[2]), src=GCS, now_s=0)
    assert acks(out) == [mavlink2.MAV_MISSION_INVALID_SEQUENCE]
    assert server.busy  # recoverable: the transfer goes on
    for it in items[1:]:
        out = server.handle(item_msg(it), src=GCS, now_s=0)
    assert acks(out)[0] == 0
    assert server.mission(0) == tuple(items)


def test_new_count_from_the_uploader_restarts_from_seq_0() -> None:
    # MAVSDK that gave up after a timeout starts over and expects seq 0.
    server = Box()
    items = mission(4)
    server.handle(count(4), src=GCS, now_s=0)
    server.handle(item_msg(items[0]), src=GCS, now_s=0)
    (req,) = server.handle(count(4), src=GCS, now_s=0).messages
    assert req.seq == 0


def test_second_uploader_denied_first_one_finishes() -> None:
    server = Box()
    items = mission(3)
    server.handle(count(3), src=GCS, now_s=0)
    denied = mavlink2.MAV_MISSION_DENIED
    assert acks(server.handle(count(2), src=OTHER, now_s=0)) == [denied]
    assert acks(server.handle(item_msg(items[0]), src=OTHER, now_s=0)) == [denied]
    assert acks(server.handle(request_list(), src=OTHER, now_s=0)) == [denied]
    clear = mavlink2.MAVLink_mission_clear_all_message(
        target_system=1, target_component=1, mission_type=0
    )
    assert acks(server.handle(clear, src=OTHER, now_s=0)) == [denied]
    for it in items:
        out = server.handle(item_msg(it), src=GCS, now_s=0)
    assert acks(out)[0] == 0
    assert server.mission(0) == tuple(items)


def test_uploaders_own_request_list_abandons_its_upload() -> None:
    server = Box()
    old = mission(3)
    upload_clean(server, old)
    server.handle(count(5), src=GCS, now_s=0)
    out = server.handle(request_list(), src=GCS, now_s=0)
    assert kinds(out) == ["MISSION_COUNT"]
    assert out.messages[0].count == 3
    assert not server.busy


def test_uploader_nack_cancels() -> None:
    server = Box()
    server.handle(count(3), src=GCS, now_s=0)
    nack = mavlink2.MAVLink_mission_ack_message(
        target_system=1, target_component=1, type=15, mission_type=0
    )
    server.handle(nack, src=GCS, now_s=0)
    assert not server.busy


def test_late_duplicate_of_last_item_gets_the_ack_again() -> None:
    server = Box()
    items = mission(3)
    upload_clean(server, items, now=0.0)
    out = server.handle(item_msg(items[-1]), src=GCS, now_s=1.0)
    assert acks(out) == [0]


def test_download_serves_both_request_kinds_any_order() -> None:
    server = Box()
    items = mission(4)
    upload_clean(server, items)
    out = server.handle(request_list(), src=GCS, now_s=0)
    assert out.messages[0].count == 4
    for seq in (3, 0, 2, 2, 1):
        legacy = mavlink2.MAVLink_mission_request_message(
            target_system=1, target_component=1, seq=seq, mission_type=0
        )
        for req in (request_int(seq), legacy):
            (m,) = server.handle(req, src=GCS, now_s=0).messages
            assert m.get_type() == "MISSION_ITEM_INT"
            assert (m.seq, m.x, m.command) == (seq, items[seq].x_e7, items[seq].command)
    bad = server.handle(request_int(4), src=GCS, now_s=0)
    assert acks(bad) == [mavlink2.MAV_MISSION_INVALID_SEQUENCE]
    # No final ACK needed: another partner may upload straight away.
    assert server.handle(count(1), src=OTHER, now_s=0).messages[0].get_type() == (
        "MISSION_REQUEST_INT"
    )


def run_lossy_download(drop: set[int], server: Box) -> list[Any] | None:
    """A GCS that re-sends its last request after 0.25 s (MAVSDK style)."""
    sent = 0
    now = 0.0
    got: dict[int, Any] = {}
    n: int | None = None
    last: Any = request_list()
    last_s = -1.0
    while now < 20.0:
        outgoing: list[Any] = []
        if now - last_s >= 0.25:
            outgoing.append(last)
            last_s = now
        replies: list[Any] = []
        for m in outgoing:
            sent += 1
            if sent - 1 not in drop:
                replies.extend(server.handle(m, src=GCS, now_s=now).messages)
        for r in replies:
            sent += 1
            if sent - 1 in drop:
                continue
            if r.get_type() == "MISSION_COUNT" and n is None:
                n = r.count
            elif r.get_type() == "MISSION_ITEM_INT" and r.seq == len(got):
                got[r.seq] = r
            else:
                continue
            assert n is not None
            if len(got) == n:
                return [got[i] for i in range(n)]
            last, last_s = request_int(len(got)), -1.0
        now += 0.05
    return None


@pytest.mark.parametrize("lost", range(2 + 2 * 4))
def test_download_survives_the_loss_of_any_one_message(lost: int) -> None:
    server = Box()
    items = mission(4)
    upload_clean(server, items)
    got = run_lossy_download({lost}, server)
    assert got is not None
    assert [(m.seq, m.x, m.y, m.command) for m in got] == [
        (it.seq, it.x_e7, it.y_e7, it.command) for it in items
    ]


def test_clear_and_count_zero() -> None:
    server = Box()
    upload_clean(server, mission(3))
    clear = mavlink2.MAVLink_mission_clear_all_message(
        target_system=1, target_component=1, mission_type=0
    )
    out = server.handle(clear, src=GCS, now_s=0)
    assert acks(out) == [0]
    assert out.changed == 0
    assert server.mission(0) == ()
    upload_clean(server, mission(3))
    out = server.handle(count(0), src=GCS, now_s=0)
    assert acks(out) == [0]
    assert server.mission(0) == ()


def test_fence_and_rally_stored_separately_unknown_type_unsupported() -> None:
    server = Box()
    upload_clean(server, mission(3))
    fence = [MissionItem(seq=0, frame=5, command=5001, param1=3, mission_type=1)]
    out = server.handle(count(1, 1), src=GCS, now_s=0)
    assert out.messages[0].mission_type == 1
    out = server.handle(item_msg(fence[0], 1), src=GCS, now_s=0)
    assert acks(out)[0] == 0
    assert out.messages[0].mission_type == 1
    assert len(server.mission(1)) == 1
    assert len(server.mission(0)) == 3
    assert acks(server.handle(count(1, 7), src=GCS, now_s=0)) == [
        mavlink2.MAV_MISSION_UNSUPPORTED
    ]
    clear_all = mavlink2.MAVLink_mission_clear_all_message(
        target_system=1, target_component=1, mission_type=255
    )
    server.handle(clear_all, src=GCS, now_s=0)
    assert server.mission(0) == ()
    assert server.mission(1) == ()


def test_legacy_float_mission_item_is_scaled() -> None:
    server = Box()
    server.handle(count(1), src=GCS, now_s=0)
    legacy = mavlink2.MAVLink_mission_item_message(
        target_system=1,
        target_component=1,
        seq=0,
        frame=3,
        command=16,
        current=1,
        autocontinue=1,
        param1=0,
        param2=0,
        param3=0,
        param4=0,
        x=47.3977421,
        y=8.5455941,
        z=20.0,
        mission_type=0,
    )
    server.handle(legacy, src=GCS, now_s=0)
    (it,) = server.mission(0)
    assert (it.x_e7, it.y_e7) == (473977421, 85455941)


def test_current_flag_on_download() -> None:
    server = Box()
    upload_clean(server, mission(3))
    server.set_current(2)
    flags = [
        server.handle(request_int(s), src=GCS, now_s=0).messages[0].current
        for s in range(3)
    ]
    assert flags == [0, 0, 1]


@given(
    drops=st.sets(st.integers(min_value=0, max_value=80), max_size=25),
    n=st.integers(min_value=1, max_value=12),
)
def test_property_any_loss_pattern_gives_old_or_new_mission_never_a_mix(
    drops: set[int], n: int
) -> None:
    """Whatever is lost, the stored mission is the old one or the new one, and
    with the uploader patient enough it is the new one."""
    items = mission(max(n, 3))
    server, result, _ = run_lossy_upload(drops, items)
    stored = server.mission(0)
    assert stored in ((), tuple(items))
    if result == mavlink2.MAV_MISSION_ACCEPTED:
        assert stored == tuple(items)


@given(drops=st.sets(st.integers(min_value=0, max_value=60), max_size=20))
def test_property_download_survives_any_loss_pattern(drops: set[int]) -> None:
    server = Box()
    items = mission(6)
    upload_clean(server, items)
    got = run_lossy_download(drops, server)
    assert got is not None
    assert [(m.seq, m.x, m.command) for m in got] == [
        (it.seq, it.x_e7, it.command) for it in items
    ]


def test_server_is_an_immutable_value() -> None:
    start = MissionServer()
    after, out = start.handle(count(3), src=GCS, now_s=0.0)
    assert not start.busy
    assert after.busy
    assert out.messages[0].seq == 0
    with pytest.raises(AttributeError):
        after.upload = None  # type: ignore[misc]
