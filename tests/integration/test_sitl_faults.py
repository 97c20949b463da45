"""Faults over real UDP: loss and duplication, fuzzing, killed and rebooted vehicles."""

from __future__ import annotations

import random
import threading
import time

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from planner.types import MissionItem
from sitl.autopilot import VehicleConfig
from sitl.faults import Faults, FaultSpec
from sitl.server import ServerConfig
from tests.sitl_harness import MavClient, read_back, running_simulator, same_items

pytestmark = [pytest.mark.integration, pytest.mark.timeout(90)]

LAT, LON = 473977420, 85455940


def mission(n: int) -> list[MissionItem]:
    items = [MissionItem(seq=0, frame=0, command=16, x_e7=LAT, y_e7=LON, z_m=488.0)]
    items.append(MissionItem(seq=1, frame=3, command=22, z_m=30.0))
    for k in range(2, n - 1):
        items.append(
            MissionItem(
                seq=k,
                frame=3,
                command=16,
                param1=1.0,
                x_e7=LAT + 500 * k,
                y_e7=LON - 300 * k,
                z_m=30.0 + k,
            )
        )
    items.append(MissionItem(seq=n - 1, frame=3, command=20))
    return items


def vehicles(n: int) -> tuple[VehicleConfig, ...]:
    # These tests are about the link, not the boot window: ready at once.
    return tuple(VehicleConfig(sysid=i + 1, boot_s=0.0) for i in range(n))


def test_our_client_with_20_percent_loss_and_5_percent_duplication_both_ways() -> None:
    spec = FaultSpec(loss_pct=20.0, duplicate_pct=5.0)
    config = ServerConfig(
        vehicles=vehicles(2),
        base_port=0,
        faults=Faults(inbound=spec, outbound=spec),
        seed=11,
    )
    with (
        running_simulator(config) as sim,
        MavClient(remote=("127.0.0.1", sim.ports[2])) as c,
    ):
        for rnd in range(2):
            items = mission(10 + rnd)
            assert c.upload(2, items, timeout_s=20) == 0
            got = c.download(2, timeout_s=20)
            assert got is not None
            assert same_items(got[1:], read_back(items)[1:])
        stats = sim.stats()["vehicles"]["2"]
    assert stats["faults_in"]["lost"] > 0
    assert stats["faults_out"]["lost"] > 0
    assert stats["faults_in"]["duplicated"] + stats["faults_out"]["duplicated"] > 0
    assert (
        stats["duplicates_dropped"] == stats["faults_in"]["duplicated"]
        or stats["duplicates_dropped"] > 0
    )


def hostile_datagrams(rng: random.Random, valid: list[bytes]) -> list[bytes]:
    out: list[bytes] = []
    for _ in range(1500):
        kind = rng.randrange(8)
        base = rng.choice(valid)
        if kind == 0:
            out.append(bytes(rng.randrange(256) for _ in range(rng.randrange(0, 300))))
        elif kind == 1:  # flipped bits
            b = bytearray(base)
            for _ in range(rng.randint(1, 4)):
                b[rng.randrange(len(b))] ^= 1 << rng.randrange(8)
            out.append(bytes(b))
        elif kind == 2:  # truncated
            out.append(base[: rng.randrange(1, len(base))])
        elif kind == 3:  # wrong CRC
            out.append(base[:-2] + bytes([base[-2] ^ 0xFF, base[-1]]))
        elif kind == 4:  # several frames and garbage in one datagram
            out.append(b"\x00\xfd" + base + b"\xfe\x05" + base + base[:5])
        elif kind == 5:  # a valid frame, as is (hostile content)
            out.append(base)
        elif kind == 6:  # marker with a huge length
            out.append(b"\xfd\xff\x01" + bytes(rng.randrange(256) for _ in range(20)))
        else:
            out.append(
                bytes(rng.randrange(256) for _ in range(rng.randrange(1000, 8000)))
            )
    return out


def hostile_frames() -> list[bytes]:
    mav = mavlink2.MAVLink(None, srcSystem=77, srcComponent=1)
    msgs = [
        mavlink2.MAVLink_heartbeat_message(
            type=6,
            autopilot=8,
            base_mode=0,
            custom_mode=0,
            system_status=0,
            mavlink_version=3,
        ),
        mavlink2.MAVLink_mission_count_message(
            target_system=2, target_component=1, count=65535, mission_type=0
        ),
        mavlink2.MAVLink_mission_count_message(
            target_system=2, target_component=1, count=3, mission_type=9
        ),
        mavlink2.MAVLink_mission_item_int_message(
            2,
            1,
            65535,
            99,
            65535,
            1,
            1,
            float("nan"),
            float("inf"),
            0,
            0,
            2**31 - 1,
            -(2**31),
            1e30,
            0,
        ),
        mavlink2.MAVLink_mission_item_message(
            2, 1, 0, 0, 16, 0, 1, 0, 0, 0, 0, 1e30, float("inf"), 0, 0
        ),
        mavlink2.MAVLink_mission_request_int_message(2, 1, 65000, 0),
        mavlink2.MAVLink_mission_set_current_message(2, 1, 65535),
        mavlink2.MAVLink_command_long_message(
            2, 1, 176, 0, float("inf"), float("nan"), 1e30, 0, 0, 0, 0
        ),
        mavlink2.MAVLink_command_long_message(
            2, 1, 178, 0, 1, float("inf"), 0, 0, 0, 0, 0
        ),
        mavlink2.MAVLink_command_long_message(2, 1, 511, 0, 1e30, -5, 0, 0, 0, 0, 0),
        mavlink2.MAVLink_command_long_message(
            2, 1, 22, 0, 0, 0, 0, 0, 0, 0, float("inf")
        ),
        mavlink2.MAVLink_command_int_message(2, 1, 6, 224, 0, 0, -7, 0, 0, 0, 0, 0, 0),
        mavlink2.MAVLink_set_mode_message(2, 1, 2**32 - 1),
    ]
    frames = [bytes(m.pack(mav)) for m in msgs]
    frames.append(bytes(msgs[0].pack(mav, force_mavlink1=True)))  # MAVLink 1
    return frames


def test_fuzzing_one_vehicle_never_stalls_an_upload_to_another() -> None:
    config = ServerConfig(vehicles=vehicles(3), base_port=0)
    rng = random.Random(20261214)
    with running_simulator(config) as sim:
        target = ("127.0.0.1", sim.ports[2])
        datagrams = hostile_datagrams(rng, hostile_frames())
        stop = threading.Event()

        def fuzz() -> None:
            with MavClient() as f:
                while not stop.is_set():
                    for d in datagrams:
                        f.send_raw(d, target)
                        if stop.is_set():
                            return

        t = threading.Thread(target=fuzz, daemon=True)
        t.start()
        try:
            with MavClient(remote=("127.0.0.1", sim.ports[1])) as c:
                for n in (8, 30):
                    items = mission(n)
                    assert c.upload(1, items, timeout_s=20) == 0
                    got = c.download(1, timeout_s=20)
                    assert got is not None
                    assert same_items(got[1:], read_back(items)[1:])
        finally:
            stop.set()
            t.join(timeout=10)
        # the fuzzed vehicle still works
        with MavClient(remote=target) as c2:
            items = mission(5)
            assert c2.upload(2, items, timeout_s=10) == 0
            got = c2.download(2, timeout_s=10)
            assert got is not None
            assert same_items(got[1:], read_back(items)[1:])
        st = sim.stats()["vehicles"]["2"]
    assert st["bad_frames"] > 0
    assert st["garbage_bytes"] > 0
    assert st["truncated"] > 0
    assert st["mavlink1_frames"] > 0
    assert st["handler_errors"] == 0


def test_killed_vehicle_goes_silent_rebooted_vehicle_comes_back() -> None:
    config = ServerConfig(
        vehicles=vehicles(2),
        base_port=0,
        kill_at_s=((2, 2.0),),
        reboot_at_s=((1, 2.5),),
    )
    with running_simulator(config) as sim:
        c1 = MavClient(remote=("127.0.0.1", sim.ports[1]))
        c2 = MavClient(remote=("127.0.0.1", sim.ports[2]))
        try:
            c1.heartbeat()
            c2.heartbeat()
            assert c1.request_streams(1, {33: 2.0}) == {33: 0}
            assert c1.wait_for("GLOBAL_POSITION_INT", sysid=1, timeout_s=1) is not None
            assert c1.upload(1, mission(5)) == 0
            assert c2.wait_for("HEARTBEAT", sysid=2, timeout_s=2) is not None
            time.sleep(max(0.0, 2.2 - (time.monotonic() - sim.start_wall_s)))
            c2.drain()
            assert c2.wait_for("HEARTBEAT", sysid=2, timeout_s=2.0) is None
            assert c2.command(2, 512, 148.0, timeout_s=1.0) == -1
            # sysid 1: silent for a moment, then back with a fresh boot clock;
            # it forgot the streams it was asked for, so ask again (as a GCS
            # does when the heartbeat comes back).
            deadline = time.monotonic() + 8
            back = None
            while time.monotonic() < deadline and back is None:
                m = c1.wait_for("HEARTBEAT", sysid=1, timeout_s=0.5)
                if m is not None and time.monotonic() - sim.start_wall_s > 4.2:
                    back = m
            assert back is not None
            c1.drain()
            assert c1.wait_for("GLOBAL_POSITION_INT", sysid=1, timeout_s=1.0) is None
            rates = {mavlink2.MAVLINK_MSG_ID_GLOBAL_POSITION_INT: 2.0}
            assert c1.request_streams(1, rates) == {33: 0}
            booted = c1.wait_for("GLOBAL_POSITION_INT", sysid=1, timeout_s=2.0)
            assert booted is not None
            since_boot_s = time.monotonic() - sim.start_wall_s - 4.0
            # its clock restarted at the reboot (4.0 s wall), 20x faster
            assert booted.time_boot_ms < 1000 * 20 * (since_boot_s + 0.5)
            got = c1.download(1)
            assert got is not None
            assert len(got) == 5
        finally:
            c1.close()
            c2.close()
        assert sim.stats()["vehicles"]["2"]["alive"] is False


def test_latency_reorder_and_corruption_still_transfer_correctly() -> None:
    spec = FaultSpec(latency_ms=30.0, reorder_pct=10.0, corrupt_pct=5.0)
    config = ServerConfig(
        vehicles=vehicles(1),
        base_port=0,
        faults=Faults(inbound=spec, outbound=spec),
        seed=5,
    )
    with (
        running_simulator(config) as sim,
        MavClient(remote=("127.0.0.1", sim.ports[1])) as c,
    ):
        items = mission(12)
        assert c.upload(1, items, timeout_s=20) == 0
        got = c.download(1, timeout_s=20)
        assert got is not None
        assert same_items(got[1:], read_back(items)[1:])
        st = sim.stats()["vehicles"]["1"]
    assert st["faults_in"]["reordered"] + st["faults_out"]["reordered"] > 0
    assert st["faults_in"]["corrupted"] + st["faults_out"]["corrupted"] > 0
