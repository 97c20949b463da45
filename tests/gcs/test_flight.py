"""gcs.flight.VehicleFlight and gcs.collect.Collector: pure, on a fake clock."""

from __future__ import annotations

import math
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs import mavlink
from gcs.collect import Collector
from gcs.flight import (
    DISARM_PARAM,
    MAX_REARMS,
    RESUME_TAKEOFF_WAIT_S,
    Phase,
    VehicleFlight,
    WaypointInfo,
)
from gcs.journal import Sample, sample_to_line
from planner.timing import Timing
from planner.types import GeoPoint

SYSID = 2
ARMED = mavlink2.MAV_MODE_FLAG_SAFETY_ARMED | mavlink2.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED


def from_vehicle(msg: Any, sysid: int = SYSID) -> Any:
    msg._header = mavlink2.MAVLink_header(msg.id, srcSystem=sysid, srcComponent=1)
    return msg


def heartbeat(*, armed: bool = False, mode: int = 0, autopilot: int = 3) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_heartbeat_message(
            2, autopilot, ARMED if armed else 1, mode, 4 if armed else 3, 3
        )
    )


def gps(fix: int = 3) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_gps_raw_int_message(0, fix, 0, 0, 0, 0, 0, 0, 0, 10)
    )


def battery(consumed_hj: int) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_battery_status_message(
            0, 0, 0, 2500, [12600] + [0xFFFF] * 9, -1, -1, consumed_hj, 90
        )
    )


def ack(command: int, result: int = 0) -> Any:
    return from_vehicle(mavlink2.MAVLink_command_ack_message(command, result))


def landed(state: int) -> Any:
    return from_vehicle(mavlink2.MAVLink_extended_sys_state_message(0, state))


def current(seq: int) -> Any:
    return from_vehicle(mavlink2.MAVLink_mission_current_message(seq))


def text(t: str) -> Any:
    return from_vehicle(mavlink2.MAVLink_statustext_message(2, t.encode()))


def flight(firmware: str = "ardupilot", planned_j: float = 90_000) -> VehicleFlight:
    f = VehicleFlight(
        sysid=SYSID, firmware=firmware, planned_j=planned_j, budget_j=300_000, n_items=8
    )
    f.start(0.0)
    return f


def commands(out: list[Any]) -> list[tuple[int, float, float, float]]:
    return [(int(m.command), m.param1, m.param2, m.param3) for m in out]


def home() -> Any:
    return from_vehicle(
        mavlink2.MAVLink_home_position_message(0, 0, 0, 0, 0, 0, [1, 0, 0, 0], 0, 0, 0)
    )


def reached(seq: int) -> Any:
    return from_vehicle(mavlink2.MAVLink_mission_item_reached_message(seq))


def param(name: str, value: float) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_param_value_message(name.encode(), value, 4, 1, 0)
    )


def ready(f: VehicleFlight, t: float = 0.1) -> list[Any]:
    out: list[Any] = []
    for m in (heartbeat(), gps(), home(), battery(0)):
        out += f.handle(m, t)
    return out


GUIDED = (176, 1.0, 4.0, 0.0)
ARM = (400, 1.0, 0.0, 0.0)


def armed_and_started(f: VehicleFlight) -> None:
    """ArduPilot: GUIDED, arm, AUTO, MISSION_START, all accepted."""
    assert commands(ready(f)) == [GUIDED]
    assert commands(f.handle(ack(176), 0.15)) == [ARM]
    assert commands(f.handle(ack(400), 0.2)) == [(176, 1.0, 3.0, 0.0)]
    assert commands(f.handle(ack(176), 0.3)) == [(300, 0.0, 0.0, 0.0)]
    f.handle(ack(300), 0.4)
    assert f.phase is Phase.FLYING


def test_ardupilot_guided_arm_retry_auto_mission_start_then_landed() -> None:
    f = flight()
    assert commands(ready(f)) == [GUIDED]
    assert f.phase is Phase.ARMING
    # No position estimate yet: GUIDED is refused, retried one second later.
    f.handle(text("Mode change to GUIDED failed: requires position"), 0.15)
    assert f.handle(ack(176, mavlink2.MAV_RESULT_FAILED), 0.2) == []
    assert f.poll(0.9) == []
    assert commands(f.poll(1.25)) == [GUIDED]
    assert commands(f.handle(ack(176), 1.26)) == [ARM]
    # Temporarily rejected: retried one second later, not before.
    assert f.handle(ack(400, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED), 1.3) == []
    assert f.poll(2.0) == []
    assert commands(f.poll(2.35)) == [ARM]
    assert commands(f.handle(ack(400), 2.4)) == [(176, 1.0, 3.0, 0.0)]
    assert commands(f.handle(ack(176), 2.5)) == [(300, 0.0, 0.0, 0.0)]
    assert f.handle(ack(300), 2.6) == []
    assert f.phase is Phase.FLYING
    for m in (heartbeat(armed=True, mode=3), landed(2), current(3)):
        f.handle(m, 3.0)
    assert f.phase is Phase.FLYING
    assert f.progress_text() == "3/7"
    for m in (current(7), battery(905), heartbeat(armed=False, mode=6), landed(1)):
        f.handle(m, 30.0)
    assert f.phase is Phase.LANDED
    assert f.ok
    assert f.used_j == 90_500


def test_a_vehicle_disarmed_on_the_ground_before_its_takeoff_is_armed_again() -> None:
    """Two disarmed HEARTBEATs since the arm's ACK, never airborne (an
    ArduCopter's DISARM_DELAY; it accepts a MISSION_START disarmed): back to
    GUIDED, arm, AUTO, MISSION_START; MAX_REARMS times, then it fails."""
    f = flight()
    armed_and_started(f)
    t = 1.0
    for n in range(1, MAX_REARMS + 2):
        f.handle(landed(1), t)
        assert f.handle(heartbeat(armed=False, mode=3), t) == []  # one could be stale
        out = f.handle(heartbeat(armed=False, mode=3), t + 1.0)
        if n > MAX_REARMS:
            break
        assert commands(out) == [GUIDED]
        assert f.phase is Phase.ARMING
        assert f.rearms == n
        assert f.events[-1].startswith(f"sysid {SYSID}: disarmed on the ground before")
        assert commands(f.handle(ack(176), t + 1.1)) == [ARM]
        assert commands(f.handle(ack(400), t + 1.2)) == [(176, 1.0, 3.0, 0.0)]
        # a disarmed HEARTBEAT sent before the arm, arriving after its ACK
        assert f.handle(heartbeat(armed=False, mode=4), t + 1.25) == []
        assert f.handle(heartbeat(armed=True, mode=4), t + 1.26) == []
        assert commands(f.handle(ack(176), t + 1.3)) == [(300, 0.0, 0.0, 0.0)]
        f.handle(ack(300), t + 1.4)
        assert f.phase is Phase.FLYING
        t += 10.0
    assert f.phase is Phase.FAILED
    assert f.state_text == (
        f"failed: disarmed on the ground before its takeoff {MAX_REARMS + 1} times"
    )


def test_a_flight_flown_while_its_start_ack_was_lost_lands_ok() -> None:
    """At 100 x a MISSION_START whose ACK is lost is retried after the
    vehicle flew and landed (a real ArduCopter accepts it disarmed): what it
    reported from the first send counts, and it is not armed again."""
    f = flight()
    assert commands(ready(f)) == [GUIDED]
    assert commands(f.handle(ack(176), 0.15)) == [ARM]
    assert commands(f.handle(ack(400), 0.2)) == [(176, 1.0, 3.0, 0.0)]
    assert commands(f.handle(ack(176), 0.3)) == [(300, 0.0, 0.0, 0.0)]
    for m in (heartbeat(armed=True, mode=3), landed(2)):
        f.handle(m, 0.5)
    for seq in range(1, 8):
        f.handle(reached(seq), 0.5 + 0.1 * seq)
    for m in (heartbeat(armed=False, mode=3), landed(1), heartbeat(armed=False)):
        f.handle(m, 1.4)
    assert f.phase is Phase.STARTING
    assert commands(f.poll(10.0)) == [(300, 0.0, 0.0, 0.0)]  # the retry
    f.handle(ack(300), 10.1)
    f.poll(10.2)
    assert f.phase is Phase.LANDED
    assert f.ok, f.cause
    assert f.rearms == 0
    assert f.progress_text() == "7/7"


def test_completion_survives_mission_current_reset_after_disarm() -> None:
    """ArduCopter sets MISSION_CURRENT back to 0 once it has landed and
    disarmed; what was reached (MISSION_ITEM_REACHED) still counts."""
    f = flight()
    armed_and_started(f)
    f.handle(heartbeat(armed=True, mode=3), 1.0)
    f.handle(landed(2), 1.0)
    for seq in range(1, 7):
        f.handle(reached(seq), 1.0 + seq)
    f.handle(heartbeat(armed=True, mode=3), 8.0)
    f.handle(reached(7), 19.9)  # RTL counts as reached once it has landed
    f.handle(current(0), 20.0)  # disarmed, then reset
    f.handle(heartbeat(armed=False, mode=3), 20.0)
    f.handle(landed(1), 20.1)
    assert f.phase is Phase.LANDED
    assert f.ok, f.cause
    # Without any progress report the same landing is an early one.
    g = flight()
    armed_and_started(g)
    g.handle(heartbeat(armed=True, mode=3), 1.0)
    g.handle(landed(2), 1.0)
    g.handle(current(0), 20.0)
    g.handle(heartbeat(armed=False, mode=3), 20.0)
    g.handle(landed(1), 20.1)
    assert g.cause == "landed early at item 0"


def test_reached_statustext_counts_as_progress() -> None:
    f = flight()
    armed_and_started(f)
    f.handle(heartbeat(armed=True, mode=3), 1.0)
    f.handle(text("Reached command #5"), 2.0)
    assert f.progress_seq == 5


def test_a_vehicle_still_in_rtl_from_an_earlier_landing_has_not_failed() -> None:
    """A real ArduCopter stays in RTL after landing; until it is seen in AUTO
    after our start, RTL is no early return."""
    f = flight()
    armed_and_started(f)
    f.handle(heartbeat(armed=True, mode=6), 0.5)  # the stale mode, once more
    f.poll(0.6)
    assert f.cause is None
    f.handle(heartbeat(armed=True, mode=3), 1.0)
    f.handle(current(2), 1.1)
    f.handle(heartbeat(armed=True, mode=6), 2.0)
    assert f.cause is not None
    assert f.cause.startswith("early RTL at item 2")


def test_px4_sets_auto_mission_in_one_command() -> None:
    f = flight("px4")
    assert commands(ready(f)) == [ARM]
    assert commands(f.handle(ack(400), 0.2)) == [(176, 1.0, 4.0, 4.0)]
    f.handle(ack(176), 0.3)
    assert f.phase is Phase.FLYING


def test_px4_arming_refusals_are_named_after_the_timeout() -> None:
    """PX4 refuses an arm with TEMPORARILY_REJECTED and says "Arming denied:
    ..." (its commander), a 51-byte text in two chunks: joined, retried, then
    named."""
    f = flight("px4")
    assert commands(ready(f)) == [ARM]
    t = 0.2
    while not f.done and t < 40:
        for seq, piece in enumerate(
            (b"Arming denied: Resolve system health failures firs", b"t")
        ):
            chunk = mavlink2.MAVLink_statustext_message(2, piece, id=5, chunk_seq=seq)
            f.handle(from_vehicle(chunk), t)
        f.handle(ack(400, mavlink2.MAV_RESULT_TEMPORARILY_REJECTED), t)
        t += 0.5
        f.poll(t)
    assert f.phase is Phase.FAILED
    reason = "Arming denied: Resolve system health failures first"
    assert f.cause == f"arming refused for 30 s: {reason}"
    assert f.events.count(f"sysid {SYSID}: {reason}") == 1  # said once, as it arms


def test_battery_below_plan_fails_preflight() -> None:
    f = flight(planned_j=290_000)
    out = []
    for m in (heartbeat(), gps(), home(), battery(200)):  # 20 kJ used, 90 % left
        out += f.handle(m, 0.1)
    assert out == []
    assert f.phase is Phase.FAILED
    assert f.cause == "battery 270.0 kJ < planned 290.0 kJ + reserve 0.0 kJ"


def _with_capacity(planned_j: float) -> tuple[VehicleFlight, list[Any]]:
    f = VehicleFlight(
        sysid=SYSID,
        firmware="ardupilot",
        planned_j=planned_j,
        budget_j=300_000,
        n_items=8,
        capacity_param="BATT_CAPACITY",
    )
    f.start(0.0)
    out = f.handle(heartbeat(), 0.1)
    for m in (gps(), home(), battery(0)):
        out += f.handle(m, 0.1)
    return f, out


def test_the_vehicles_own_capacity_decides_and_a_different_one_is_warned() -> None:
    f, out = _with_capacity(200_000)
    asks = [m for m in out if m.get_type() == "PARAM_REQUEST_READ"]
    assert [a.param_id for a in asks] == ["BATT_CAPACITY"]
    assert f.phase is Phase.PREFLIGHT  # waits for the answer
    # ArduCopter SITL: 3300 mAh, 12.6 V (a full 3S pack: 11.1 V nominal)
    f.handle(param("BATT_CAPACITY", 3300.0), 0.3)
    assert f.capacity_j == pytest.approx(3300 * 3.6 * 11.1)
    assert f.phase is Phase.FAILED
    assert f.cause is not None
    assert f.cause == (
        "battery 118.7 kJ (its own battery, BATT_CAPACITY) < planned 200.0 kJ "
        "+ reserve 0.0 kJ"
    )
    g, _ = _with_capacity(10_000)
    g.handle(param("BATT_CAPACITY", 3300.0), 0.3)
    assert g.phase is Phase.ARMING
    (warning,) = g.warnings
    assert "holds about 132 kJ (BATT_CAPACITY 3300 mAh at 11.1 V)" in warning
    assert "the plan assumes 300 kJ" in warning


def test_nominal_voltage_counts_lipo_cells() -> None:
    f = flight()
    for volts, nominal in ((16.8, 14.8), (14.0, 14.8), (13.2, 14.8), (12.6, 11.1)):
        f.voltage_v = volts
        assert f.nominal_voltage_v == pytest.approx(nominal), volts


def test_a_battery_within_the_estimates_accuracy_is_not_warned() -> None:
    """A plan calibrated on ArduPilot SITL says 149.6 kJ (its pack at 12.6 V);
    the nominal-voltage estimate says 132 kJ: within 15 %, no warning."""
    f = VehicleFlight(
        sysid=SYSID,
        firmware="ardupilot",
        planned_j=10_000,
        budget_j=149_600,
        n_items=8,
        capacity_param="BATT_CAPACITY",
    )
    f.start(0.0)
    for m in (heartbeat(), gps(), home(), battery(0), param("BATT_CAPACITY", 3300)):
        f.handle(m, 0.1)
    assert f.phase is Phase.ARMING
    assert f.warnings == []


def test_a_vehicle_that_never_answers_the_parameter_still_flies() -> None:
    f, _ = _with_capacity(10_000)
    t = 0.1
    asks = 0
    while f.phase is Phase.PREFLIGHT and t < 10:
        t += 0.25
        asks += sum(m.get_type() == "PARAM_REQUEST_READ" for m in f.poll(t))
    assert f.phase is Phase.ARMING
    assert 3 <= asks <= 6  # retried about once a second, for about 5 s
    assert f.capacity_j is None
    assert f.warnings == [
        f"sysid {SYSID}: no BATT_CAPACITY within 5 s; the battery check uses the "
        "plan's 300 kJ and the vehicle's % left"
    ]


def test_preflight_timeout_names_what_is_missing() -> None:
    f = flight()
    f.handle(heartbeat(), 0.1)
    f.handle(gps(fix=1), 0.1)
    f.poll(61.0)
    assert f.phase is Phase.FAILED
    assert f.cause == (
        "preflight: no 3D GPS fix, home position, BATTERY_STATUS after 60 s"
    )


def test_arm_refused_by_prearm_checks_names_them_after_the_timeout() -> None:
    f = flight()
    ready(f)
    f.handle(ack(176), 0.12)
    f.handle(text("PreArm: Battery 1 below minimum arming voltage"), 0.15)
    t = 0.2
    while not f.done and t < 40:
        f.handle(ack(400, mavlink2.MAV_RESULT_FAILED), t)
        t += 0.5
        f.poll(t)
    assert f.phase is Phase.FAILED
    assert f.cause == (
        "arming refused for 30 s: PreArm: Battery 1 below minimum arming voltage"
    )
    assert f"sysid {SYSID}: PreArm: Battery 1 below minimum arming voltage" in (
        f.events
    )


def test_a_check_that_cleared_long_ago_is_not_named() -> None:
    f = flight()
    ready(f)
    f.handle(ack(176), 0.12)
    f.handle(text("PreArm: Need Position Estimate"), 0.15)  # clears later
    t = 0.2
    while not f.done and t < 40:
        f.handle(text("PreArm: Battery 1 below minimum arming voltage"), t)
        f.handle(ack(400, mavlink2.MAV_RESULT_FAILED), t)
        t += 1.0
        f.poll(t)
    assert f.cause == (
        "arming refused for 30 s: PreArm: Battery 1 below minimum arming voltage"
    )


def test_the_answer_to_an_arm_attempt_names_the_reason_too() -> None:
    f = flight()
    ready(f)
    f.handle(ack(176), 0.12)
    f.handle(text("Arm: Need Position Estimate"), 0.15)
    f.handle(ack(400, mavlink2.MAV_RESULT_DENIED), 0.2)
    assert f.cause == "arming refused: MAV_RESULT_DENIED (Arm: Need Position Estimate)"


def test_arm_denied_fails_with_the_vehicles_reason() -> None:
    f = flight()
    ready(f)
    f.handle(ack(176), 0.12)
    f.handle(text("PreArm: no mission loaded"), 0.15)
    f.handle(ack(400, mavlink2.MAV_RESULT_DENIED), 0.2)
    assert f.phase is Phase.FAILED
    assert f.cause == "arming refused: MAV_RESULT_DENIED (PreArm: no mission loaded)"


def test_no_ack_after_retries_fails() -> None:
    f = flight()
    ready(f)
    sent = 1
    t = 0.1
    while not f.done and t < 20:
        t += 0.1
        sent += len(f.poll(t))
    assert sent == 6
    assert f.cause == "no COMMAND_ACK for command 176 after 5 retries"


def test_early_rtl_is_a_failure_even_after_landing() -> None:
    f = flight()
    armed_and_started(f)
    f.handle(heartbeat(armed=True, mode=3), 1.0)
    f.handle(current(4), 1.0)
    f.handle(text("Battery reserve reached: RTL"), 5.0)
    f.handle(heartbeat(armed=True, mode=6), 5.1)
    assert f.cause == "early RTL at item 4 (Battery reserve reached: RTL)"
    f.handle(landed(2), 5.2)
    f.handle(heartbeat(armed=False, mode=6), 9.0)
    f.handle(landed(1), 9.0)
    assert f.phase is Phase.LANDED
    assert not f.ok
    assert f.state_text.startswith("landed: early RTL")


def test_an_rtl_once_the_last_item_is_done_is_the_missions_own() -> None:
    """PX4 switches to its RTL mode for the mission's RTL item, and the
    heartbeat saying so may come before MISSION_CURRENT names the item: an
    RTL once the last item before it was reached is the mission's. One on
    the way to that item is early, as before."""
    f = flight()
    armed_and_started(f)
    f.handle(heartbeat(armed=True, mode=3), 1.0)
    f.handle(current(6), 1.0)
    f.handle(reached(6), 4.0)
    f.handle(heartbeat(armed=True, mode=6), 4.1)
    f.handle(landed(2), 5.0)
    f.handle(heartbeat(armed=False, mode=6), 9.0)
    f.handle(landed(1), 9.0)
    assert f.phase is Phase.LANDED
    assert f.ok, f.cause
    g = flight()
    armed_and_started(g)
    g.handle(heartbeat(armed=True, mode=3), 1.0)
    g.handle(reached(5), 2.0)
    g.handle(current(6), 2.0)
    g.handle(heartbeat(armed=True, mode=6), 3.0)
    assert g.cause == "early RTL at item 6"


def test_link_loss_reported_then_restored_or_failed() -> None:
    f = flight()
    ready(f)
    f.link_lost(3.0, now_s=5.0)
    f.link_lost(4.0, now_s=6.0)  # reported once
    assert f.phase is Phase.ARMING
    f.handle(heartbeat(), 7.0)
    assert f.events == [
        f"sysid {SYSID}: link lost (no heartbeat for 3.0 s)",
        f"sysid {SYSID}: link restored after 5.0 s",
    ]
    f.link_lost(3.0, now_s=20.0)
    f.poll(26.9)
    assert not f.done
    f.poll(27.0)
    assert f.phase is Phase.FAILED
    assert f.cause == "link lost (no heartbeat for 10.0 s)"


def resumed(flew_before: bool | None, firmware: str = "ardupilot") -> VehicleFlight:
    f = VehicleFlight(
        sysid=SYSID, firmware=firmware, planned_j=1, budget_j=2, n_items=8
    )
    f.flew_before = flew_before
    f.start(0.0, resume=True)
    return f


def report(boot_ms: int, rel_alt_mm: int = 0) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_global_position_int_message(
            boot_ms, 0, 0, 0, rel_alt_mm, 0, 0, 0, 0
        )
    )


DISARM = (400, 0.0, 0.0, 0.0)
NEVER = (
    "never took off: the earlier gcs stopped before its start, and --resume "
    "starts no vehicle"
)


@pytest.mark.parametrize("flew_before", [True, False, None])
def test_resume_picks_up_a_vehicle_in_the_air(flew_before: bool | None) -> None:
    f = resumed(flew_before)
    f.handle(heartbeat(armed=True, mode=3), 0.1)
    f.handle(landed(2), 0.2)
    assert f.phase is Phase.FLYING
    assert f.airborne_seen
    assert f.armed_in_flight
    assert f.auto_seen


def test_a_resumed_vehicle_sent_home_says_the_item_it_left_the_mission_at() -> None:
    """'gcs rtl' after the gcs died: the resumed gcs hears it only in RTL,
    where ArduCopter's MISSION_CURRENT is still the item it left the mission
    at (measured on its SITL); it lands early there, not at item 0."""
    f = resumed(True)
    f.handle(heartbeat(armed=True, mode=6), 0.1)
    f.handle(landed(2), 0.1)
    assert f.phase is Phase.FLYING
    f.handle(current(3), 0.2)
    f.handle(landed(4), 1.0)
    f.handle(heartbeat(armed=False, mode=6), 2.0)
    f.handle(landed(1), 2.0)
    assert f.phase is Phase.LANDED
    assert f.cause == "landed early at item 3"


def test_resume_counts_a_vehicle_on_the_ground_that_flew_as_landed() -> None:
    done = resumed(True)
    done.handle(heartbeat(), 0.1)
    assert done.handle(landed(1), 0.2) == []
    assert done.phase is Phase.LANDED
    assert done.ok
    assert done.events == []
    # Still armed at its touchdown: it lands (disarms) before it is done.
    touchdown = resumed(True)
    touchdown.handle(heartbeat(armed=True, mode=3), 0.1)
    touchdown.handle(landed(1), 0.2)
    assert touchdown.phase is Phase.FLYING
    touchdown.handle(current(7), 0.3)
    touchdown.handle(heartbeat(armed=False, mode=3), 0.5)
    touchdown.handle(landed(1), 0.5)
    assert touchdown.phase is Phase.LANDED
    assert touchdown.ok


def test_resume_fails_a_disarmed_vehicle_that_never_flew_and_sends_nothing() -> None:
    f = resumed(False)
    assert f.handle(heartbeat(), 0.1) == []
    assert f.handle(landed(1), 0.2) == []
    assert f.phase is Phase.FAILED
    assert f.cause == NEVER
    assert f.events == [f"sysid {SYSID}: {NEVER}"]


def test_resume_waits_for_a_takeoff_then_disarms_a_vehicle_that_never_flew() -> None:
    """Armed on the ground at its takeoff item: its start may have gone out
    just before the earlier gcs stopped, so it has RESUME_TAKEOFF_WAIT_S of
    its own time to lift off; then the resumed gcs disarms it."""
    f = resumed(False)
    f.handle(heartbeat(armed=True, mode=3), 0.1)
    f.handle(current(1), 0.1)
    out = f.handle(report(100_000), 0.1)
    out += f.handle(landed(1), 0.1)
    # 100 x: 4.9 s of its time pass in 49 ms of the gcs's.
    for i in range(1, 50):
        out += f.handle(report(100_000 + 100 * i), 0.1 + 0.001 * i)
    assert out == []
    assert f.phase is Phase.RESUMING
    out = f.handle(report(100_000 + 1000 * RESUME_TAKEOFF_WAIT_S), 0.15)
    assert commands(out) == [DISARM]
    assert f.poll(0.2) == []  # one disarm at a time
    f.handle(heartbeat(armed=False, mode=3), 0.25)
    f.handle(ack(400), 0.3)
    assert f.phase is Phase.FAILED
    assert f.cause == f"{NEVER}; disarmed it on the ground"


def test_resume_follows_a_vehicle_whose_takeoff_comes_within_the_wait() -> None:
    f = resumed(False)
    f.handle(heartbeat(armed=True, mode=3), 0.1)
    f.handle(report(100_000), 0.1)
    f.handle(landed(1), 0.1)
    f.handle(report(102_000, 1500), 0.12)
    f.handle(landed(3), 0.12)  # TAKEOFF
    assert f.phase is Phase.FLYING
    assert f.poll(1.0) == []
    f.handle(report(110_000, 30_000), 0.2)
    assert f.airborne_seen


@pytest.mark.parametrize(
    ("result", "cause"),
    [
        (
            mavlink2.MAV_RESULT_DENIED,
            f"{NEVER}; its disarm was refused (MAV_RESULT_DENIED): disarm it",
        ),
        (None, f"{NEVER}; it did not answer its disarm: disarm it"),
    ],
)
def test_resume_names_a_disarm_that_fails(result: int | None, cause: str) -> None:
    f = resumed(False)
    f.handle(heartbeat(armed=True, mode=3), 0.0)
    f.handle(landed(1), 0.0)
    assert commands(f.poll(RESUME_TAKEOFF_WAIT_S)) == [DISARM]  # no clock: gcs time
    if result is not None:
        f.handle(ack(400, result), 5.5)
    t = RESUME_TAKEOFF_WAIT_S
    sent = 1
    while not f.done and t < 30:
        t += 0.1
        sent += len(f.poll(t))
    assert f.cause == cause
    assert sent == (1 if result is not None else 6)


def test_resume_without_a_log_judges_by_the_armed_state_and_item() -> None:
    # Armed at its takeoff item: as one that never flew.
    waiting = resumed(None)
    waiting.handle(heartbeat(armed=True, mode=3), 0.0)
    waiting.handle(current(1), 0.0)
    waiting.handle(landed(1), 0.0)
    assert commands(waiting.poll(RESUME_TAKEOFF_WAIT_S)) == [DISARM]
    # Armed past its takeoff item: landing at the end of its mission.
    landing = resumed(None)
    landing.handle(heartbeat(armed=True, mode=3), 0.0)
    landing.handle(current(7), 0.0)
    landing.handle(landed(1), 0.0)
    assert landing.phase is Phase.FLYING
    # PX4 numbers its takeoff item 0: item 1 is past it.
    px4 = resumed(None, "px4")
    px4.handle(heartbeat(armed=True, mode=4 << 16, autopilot=12), 0.0)
    px4.handle(current(1), 0.0)
    px4.handle(landed(1), 0.0)
    assert px4.phase is Phase.FLYING
    # Disarmed: counted as landed, and said so.
    idle = resumed(None)
    idle.handle(heartbeat(), 0.0)
    idle.handle(landed(1), 0.0)
    assert idle.phase is Phase.LANDED
    assert idle.events == [
        f"sysid {SYSID}: disarmed on the ground, and no flight log tells "
        "whether it flew: counted as landed"
    ]


# -- collector --------------------------------------------------------------------

WP = WaypointInfo(
    sysid=SYSID,
    seq=3,
    target="T1",
    target_index=0,
    anchor=2,
    lat_deg=47.4,
    lon_deg=8.55,
    alt_m=100.0,
    hold_s=2.0,
)
DEG_PER_M = 1 / 111_195.0  # latitude degrees per metre, near enough


def position(t_ms: int, north_m: float, alt_m: float = 100.0) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_global_position_int_message(
            t_ms,
            round((WP.lat_deg + north_m * DEG_PER_M) * 1e7),
            round(WP.lon_deg * 1e7),
            0,
            round(alt_m * 1000),
            0,
            0,
            0,
            0,
        )
    )


def rssi(t_ms: int, beacon: int = 1, value: float = -70.0) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_named_value_float_message(
            t_ms, f"RSSI{beacon}".encode(), value
        )
    )


def collector() -> tuple[Collector, list[Sample]]:
    out: list[Sample] = []
    return Collector(waypoints={(SYSID, 3): WP}, sink=out.append), out


def test_sample_waits_for_a_later_position_then_is_geotagged_in_the_hold() -> None:
    c, out = collector()
    c.on_message(SYSID, current(3), 0.0)
    c.on_message(SYSID, position(10_000, -30.0), 0.0)  # arriving
    c.on_message(SYSID, rssi(11_000), 0.1)
    c.flush(0.2)
    assert out == []  # no position after 11 s yet
    c.on_message(SYSID, position(11_500, 0.0), 0.3)  # holding at the waypoint
    c.on_message(SYSID, position(12_500, 0.0), 0.3)
    c.flush(0.3)
    (s,) = out
    assert (s.seq, s.target, s.target_index, s.anchor, s.hover) == (3, "T1", 0, 2, True)
    assert s.lat_deg == pytest.approx(WP.lat_deg, abs=1e-7)
    assert s.alt_m == pytest.approx(100.0)
    assert s.received_s == pytest.approx(0.1)


def test_hold_between_two_reports_is_reconstructed_on_the_flown_path() -> None:
    """Reports 20 m before and 20 m after the waypoint, 2 s hold between."""
    c, out = collector()
    c.on_message(SYSID, current(3), 0.0)
    c.on_message(SYSID, position(10_000, -20.0), 0.0)
    c.on_message(SYSID, position(16_000, 20.0), 0.0)  # 4 s moving + 2 s hold
    for t in (12_000, 13_000, 14_000):
        c.on_message(SYSID, rssi(t), 0.1)
    c.on_message(SYSID, rssi(11_000, beacon=2), 0.1)  # 10 m before arriving
    c.flush(0.2)
    assert [s.lat_deg for s in out[:3]] == pytest.approx([WP.lat_deg] * 3, abs=1e-8)
    before = out[3]
    assert (before.lat_deg - WP.lat_deg) / DEG_PER_M == pytest.approx(-10.0, abs=0.01)
    assert (before.hover, before.target, before.seq) == (False, None, 3)


def test_duplicates_dropped_and_non_rssi_ignored() -> None:
    c, out = collector()
    c.on_message(SYSID, current(3), 0.0)
    c.on_message(SYSID, position(10_000, 0.0), 0.0)
    c.on_message(SYSID, rssi(10_000), 0.0)
    c.on_message(SYSID, rssi(10_000), 0.0)
    c.on_message(SYSID + 1, rssi(10_000), 0.0)  # another vehicle: a new key
    c.on_message(
        SYSID,
        from_vehicle(mavlink2.MAVLink_named_value_float_message(1, b"TEMP", 3.0)),
        0,
    )
    c.flush(0.0, force=True)
    assert c.duplicates == 1
    assert [s.sysid for s in out] == [SYSID]  # sysid 3 has no position at all
    assert c.unplaced == 1


def test_non_finite_rssi_is_dropped_and_counted_and_the_rest_journals() -> None:
    """Hostile or broken payloads: NaN / inf dBm carry no range, and a NaN in
    the journal would stop its writer (strict JSON)."""
    c, out = collector()
    c.on_message(SYSID, current(3), 0.0)
    c.on_message(SYSID, position(10_000, 0.0), 0.0)
    c.on_message(SYSID, rssi(10_000, value=math.nan), 0.0)
    c.on_message(SYSID, rssi(10_200, value=math.inf), 0.0)
    c.on_message(SYSID, rssi(10_400), 0.0)
    c.on_message(SYSID, position(11_000, 0.0), 0.0)
    c.flush(0.0, force=True)
    assert c.not_finite == 2
    assert [s.time_boot_ms for s in out] == [10_400]
    assert all(sample_to_line(s) for s in out)


def test_sample_away_from_any_hover_is_kept_and_marked() -> None:
    c, out = collector()
    c.on_message(SYSID, current(4), 0.0)
    c.on_message(SYSID, position(10_000, 300.0), 0.0)
    c.on_message(SYSID, position(11_000, 310.0), 0.0)
    c.on_message(SYSID, rssi(10_500), 0.0)
    c.flush(1.0)
    (s,) = out
    assert (s.seq, s.target, s.anchor, s.hover) == (4, None, None, False)
    assert (s.lat_deg - WP.lat_deg) / DEG_PER_M == pytest.approx(305.0, abs=0.01)


def test_tlog_records_replay_and_a_torn_tail_is_cut(tmp_path: Any) -> None:
    import os

    from gcs.tlog import TlogWriter, complete_tlog_length

    class Sink:
        data = b""

        def write(self, b: bytes) -> None:
            Sink.data += bytes(b)

    mav = mavlink2.MAVLink(Sink(), srcSystem=SYSID, srcComponent=1)
    frames = []
    for t in (1000, 2000):
        Sink.data = b""
        mav.send(mavlink2.MAVLink_named_value_float_message(t, b"RSSI4", -60.5))
        frames.append(Sink.data)
    path = tmp_path / "flight.tlog"
    w = TlogWriter(path)
    w.write(1_700_000_000.0, frames[0])
    w.close()
    whole = path.read_bytes()
    assert whole[:8] == (1_700_000_000 * 1_000_000).to_bytes(8, "big")
    assert complete_tlog_length(whole) == len(whole)
    path.write_bytes(whole + whole[:11])  # a crash mid-record
    w = TlogWriter(path)  # --resume: cut the torn record, then append
    w.write(1_700_000_001.0, frames[1])
    w.close()
    os.environ.setdefault("MAVLINK20", "1")
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(path))
    got = []
    while (m := log.recv_match(type="NAMED_VALUE_FLOAT", blocking=False)) is not None:
        got.append((m.time_boot_ms, m.get_srcSystem()))
    log.close()
    assert got == [(1000, SYSID), (2000, SYSID)]


@pytest.mark.parametrize(
    "words", ["Polygon fence breached", "Max Alt and Polygon fences breached"]
)
def test_an_rtl_after_a_fence_breach_is_the_fence_sending_it_home(words: str) -> None:
    """ArduCopter says so at NOTICE (below the warnings kept as last_text)."""
    f = flight()
    armed_and_started(f)
    f.handle(heartbeat(armed=True, mode=3), 1.0)
    f.handle(current(3), 1.0)
    notice = mavlink2.MAVLink_statustext_message(
        mavlink2.MAV_SEVERITY_NOTICE, words.encode()
    )
    f.handle(from_vehicle(notice), 4.0)
    assert f.events[-1] == f"sysid {f.sysid}: {words}: its fence sends it home"
    f.handle(heartbeat(armed=True, mode=6), 4.1)
    assert f.cause == f"sent home by its fence at item 3 ({words})"
    f.handle(landed(2), 5.0)
    f.handle(heartbeat(armed=False, mode=6), 9.0)
    f.handle(landed(1), 9.0)
    assert f.phase is Phase.LANDED
    assert not f.ok


def test_a_fence_text_after_the_rtl_heartbeat_still_names_the_fence() -> None:
    f = flight()
    armed_and_started(f)
    f.handle(heartbeat(armed=True, mode=3), 1.0)
    f.handle(current(1), 1.0)
    f.handle(heartbeat(armed=True, mode=6), 2.0)
    assert f.cause == "early RTL at item 1"
    notice = mavlink2.MAVLink_statustext_message(
        mavlink2.MAV_SEVERITY_NOTICE, b"Max Alt fence breached"
    )
    f.handle(from_vehicle(notice), 2.1)
    assert f.cause == "sent home by its fence at item 1 (Max Alt fence breached)"


def test_a_fleet_vehicle_arms_ahead_and_takes_off_in_its_slot_on_its_own_clock() -> (
    None
):
    """With a stagger slot of 4 s and an arm lead of 5 s, on a vehicle whose
    clock runs 100 times faster than the gcs's (a sped-up simulator): GUIDED,
    arm and AUTO go out at go + 4 s of vehicle time, MISSION_START at go + 9 s
    (predicted between its position reports, which come every 2 s of its
    time), so only that last command's round trip is in the takeoff time."""
    f = VehicleFlight(
        sysid=SYSID,
        firmware="ardupilot",
        planned_j=90_000,
        budget_j=300_000,
        n_items=8,
        slot_s=4.0,
        arm_lead_s=5.0,
        go_s=None,
    )
    f.start(0.0)

    def report(boot_ms: int) -> list[Any]:
        return f.handle(position(boot_ms, 0.0, 0.0), boot_ms / 100_000)

    for boot_ms in range(0, 10_001, 2000):
        report(boot_ms)
    assert commands(ready(f, 0.1)) == []
    assert f.ready
    assert f.phase is Phase.PREFLIGHT
    f.go(0.1)  # vehicle time 10 s
    assert f.poll(0.1399) == []  # 13.99 s
    assert commands(f.poll(0.1401)) == [GUIDED]  # 14.01 s: its slot
    assert commands(f.handle(ack(176), 0.1402)) == [ARM]
    assert commands(f.handle(ack(400), 0.1403)) == [(176, 1.0, 3.0, 0.0)]
    assert f.handle(ack(176), 0.1404) == []  # armed in AUTO: waits
    report(16_000)
    assert f.poll(0.1899) == []  # 18.99 s, predicted from the report at 16 s
    assert commands(f.poll(0.1901)) == [(300, 0.0, 0.0, 0.0)]  # 19.01 s
    f.handle(ack(300), 0.1902)
    assert f.phase is Phase.FLYING
    assert f.takeoff_late_s == pytest.approx(0.02)


def test_px4_waits_to_switch_to_mission_mode_until_its_takeoff() -> None:
    f = flight("px4")
    f.arm_lead_s = 2.0
    assert commands(ready(f)) == [ARM]
    assert f.handle(ack(400), 0.2) == []  # PX4 takes off on the mode switch
    assert f.poll(1.99) == []  # 2 s after go (0 s), on the gcs clock without reports
    assert commands(f.poll(2.01)) == [(176, 1.0, 4.0, 4.0)]


def home_at(lat_deg: float, lon_deg: float) -> Any:
    return from_vehicle(
        mavlink2.MAVLink_home_position_message(
            round(lat_deg * 1e7),
            round(lon_deg * 1e7),
            0,
            0,
            0,
            0,
            [1, 0, 0, 0],
            0,
            0,
            0,
        )
    )


@pytest.mark.parametrize(("north_m", "ok"), [(2.9, True), (3.1, False)])
def test_a_vehicle_whose_home_is_not_its_launch_point_does_not_fly(
    north_m: float, ok: bool
) -> None:
    f = VehicleFlight(
        sysid=SYSID,
        firmware="ardupilot",
        planned_j=90_000,
        budget_j=300_000,
        n_items=8,
        launch=GeoPoint(lat_deg=WP.lat_deg, lon_deg=WP.lon_deg),
        home_tolerance_m=3.0,
    )
    f.start(0.0)
    out: list[Any] = []
    for m in (
        heartbeat(),
        gps(),
        home_at(WP.lat_deg + north_m * DEG_PER_M, WP.lon_deg),
    ):
        out += f.handle(m, 0.1)
    out += f.handle(battery(0), 0.1)
    if ok:
        assert commands(out) == [GUIDED]
        return
    assert f.phase is Phase.FAILED
    assert f.cause is not None
    assert f.cause.startswith("its home is 3.1 m from its planned launch point")
    assert "--home-tolerance-m 3" in f.cause


def test_the_summary_says_how_late_the_takeoffs_were_and_warns_beyond_the_tolerance() -> (
    None
):
    from gcs.fleet_flight import FlightResult, takeoff_line

    flights = {s: flight() for s in (1, 2, 3)}
    for s, late in ((1, 0.4), (2, -1.2), (3, None)):
        flights[s].takeoff_late_s = late
    result = FlightResult(
        flights=flights,
        samples=0,
        duplicates=0,
        counts={},
        wall_s=1.0,
        takeoff_tolerance_s=3.0,
    )
    assert takeoff_line(result) == (
        "takeoffs: within 1.2 s of their slots (sysid 2 -1.2 s, on its own clock)"
    )
    flights[3].takeoff_late_s = 4.5
    line = takeoff_line(result)
    assert line is not None
    assert line.endswith(
        "; WARNING: sysid 3 outside the plan's 3 s takeoff tolerance: the planned "
        "separation does not cover them (a loaded machine, a slow link; "
        "--takeoff-tolerance-s)"
    )
    for f in flights.values():
        f.takeoff_late_s = None
    assert takeoff_line(result) is None


def test_a_vehicle_that_would_not_fly_the_plans_timeline_fails_preflight() -> None:
    """ArduCopter's WPNAV_SPEED_UP at its default 250 cm/s under a plan timed
    at 5 m/s climbs: refused, naming the parameter and the flag; a parameter
    it does not answer for is warned about and the flight goes on."""
    from gcs.timeline import timeline_params

    timing = Timing(
        speed_m_s=10.0,
        hover_s=2.0,
        climb_m_s=5.0,
        descent_m_s=3.0,
        vehicles=(),
        spread_s=(),
        land_speed_m_s=0.5,
        land_alt_low_m=10.0,
        rtl_loiter_s=5.0,
    )
    expected = timeline_params(timing, "ardupilot")[1:6]
    assert [p.name for p in expected] == [
        "WPNAV_SPEED_UP",
        "WPNAV_SPEED_DN",
        "LAND_SPEED",
        "LAND_ALT_LOW",
        "RTL_LOIT_TIME",
    ]

    def preflight(answers: dict[str, float]) -> VehicleFlight:
        f = VehicleFlight(
            sysid=SYSID,
            firmware="ardupilot",
            planned_j=90_000,
            budget_j=300_000,
            n_items=8,
            expected_params=expected,
        )
        f.start(0.0)
        asked = f.handle(heartbeat(), 0.1)
        assert sorted(mavlink.text_of(m.param_id) for m in asked) == sorted(
            p.name for p in expected
        )
        for name, value in answers.items():
            f.handle(param(name, value), 0.2)
        for m in (gps(), home(), battery(0)):
            f.handle(m, 0.3)
        f.poll(6.0)  # past the 5 s the parameters are waited for
        return f

    slow = preflight(
        {"WPNAV_SPEED_UP": 250.0, "WPNAV_SPEED_DN": 300.0, "LAND_SPEED": 50.0}
    )
    assert slow.phase is Phase.FAILED
    assert slow.cause == (
        "WPNAV_SPEED_UP is 250 (2.5 m/s), the plan's timeline assumes 500 (5 m/s): "
        "re-plan with --climb-speed 2.5, or set WPNAV_SPEED_UP 500"
    )
    good = preflight(
        {"WPNAV_SPEED_UP": 500.0, "WPNAV_SPEED_DN": 300.0, "LAND_SPEED": 50.0}
    )
    assert good.phase is Phase.ARMING
    assert [w.split(": ", 1)[1] for w in good.warnings] == [
        "no LAND_ALT_LOW within 5 s; it is assumed to fly the plan's timeline",
        "no RTL_LOIT_TIME within 5 s; it is assumed to fly the plan's timeline",
    ]


def _timing(**kw: float) -> Timing:
    values: dict[str, Any] = {
        "speed_m_s": 10.0,
        "hover_s": 2.0,
        "climb_m_s": 5.0,
        "descent_m_s": 3.0,
        "vehicles": (),
        "spread_s": (),
        "land_speed_m_s": 0.7,
        "land_alt_low_m": 10.0,
        "rtl_loiter_s": 5.0,
    }
    return Timing(**{**values, **kw})


def test_the_timeline_parameters_of_both_autopilots_and_their_bounds() -> None:
    """Every speed the plan's timeline is flown at, each autopilot by its own
    names and units; the return height no higher than the cruise layer, and
    PX4's descent before its RTL_LAND_DELAY no lower."""
    from gcs.timeline import timeline_params

    ap = {p.name: p for p in timeline_params(_timing(), "ardupilot", cruise_alt_m=110)}
    assert list(ap) == [
        "WPNAV_SPEED",
        "WPNAV_SPEED_UP",
        "WPNAV_SPEED_DN",
        "LAND_SPEED",
        "LAND_ALT_LOW",
        "RTL_LOIT_TIME",
        "RTL_SPEED",
        "RTL_ALT_FINAL",
        "RTL_CLIMB_MIN",
        "RTL_ALT",
    ]
    assert ap["WPNAV_SPEED"].problem(1000.0) is None
    assert ap["WPNAV_SPEED"].problem(500.0) == (
        "WPNAV_SPEED is 500 (5 m/s), the plan's timeline assumes 1000 (10 m/s): "
        "re-plan with --speed 5, or set WPNAV_SPEED 1000"
    )
    assert ap["RTL_SPEED"].problem(0.0) is None  # 0: WPNAV_SPEED, checked itself
    assert ap["RTL_SPEED"].problem(1000.0) is None
    assert ap["RTL_SPEED"].problem(300.0) == (
        "RTL_SPEED is 300 (3 m/s), the plan's timeline assumes 1000 (10 m/s): "
        "re-plan with --speed 3, or set RTL_SPEED 1000, or set it 0 (it then "
        "flies by WPNAV_SPEED)"
    )
    assert ap["RTL_ALT_FINAL"].problem(500.0) == (
        "RTL_ALT_FINAL is 500 (5 m), the plan's timeline assumes 0 (0 m): "
        "set RTL_ALT_FINAL 0"
    )
    assert ap["RTL_ALT"].problem(1500.0) is None
    assert ap["RTL_ALT"].problem(11000.0) is None
    assert ap["RTL_ALT"].problem(12000.0) == (
        "RTL_ALT is 12000 (120 m), the plan's timeline needs at most 11000 "
        "(110 m): set RTL_ALT 11000 or less"
    )
    px4 = {p.name: p for p in timeline_params(_timing(), "px4", cruise_alt_m=110)}
    assert list(px4) == [
        "MPC_XY_CRUISE",
        "MPC_TKO_SPEED",
        "MPC_Z_V_AUTO_UP",
        "MPC_Z_V_AUTO_DN",
        "MPC_LAND_SPEED",
        "MPC_LAND_ALT1",
        "MPC_LAND_ALT2",
        "RTL_LAND_DELAY",
        "MPC_Z_VEL_MAX_UP",
        "MPC_Z_VEL_MAX_DN",
        "RTL_RETURN_ALT",
        "RTL_DESCEND_ALT",
    ]
    assert px4["MPC_TKO_SPEED"].problem(1.5) == (
        "MPC_TKO_SPEED is 1.5 (1.5 m/s), the plan's timeline assumes 5 (5 m/s): "
        "re-plan with --climb-speed 1.5, or set MPC_TKO_SPEED 5"
    )
    assert px4["MPC_LAND_ALT2"].problem(5.0) is not None  # PX4's own 5 m
    assert px4["MPC_Z_VEL_MAX_UP"].problem(8.0) is None
    assert px4["MPC_Z_VEL_MAX_UP"].problem(3.0) == (
        "MPC_Z_VEL_MAX_UP is 3 (3 m/s), the plan's timeline needs at least 5 "
        "(5 m/s): set MPC_Z_VEL_MAX_UP 5 or more"
    )
    assert px4["RTL_DESCEND_ALT"].problem(30.0) == (
        "RTL_DESCEND_ALT is 30 (30 m), the plan's timeline needs at least 110 "
        "(110 m): set RTL_DESCEND_ALT 110 or more, or re-plan with "
        "--rtl-loiter-s 0 (and set RTL_LAND_DELAY 0)"
    )
    assert px4["RTL_RETURN_ALT"].problem(60.0) is None
    # no loiter over home: PX4 lands straight from its return height
    names = [p.name for p in timeline_params(_timing(rtl_loiter_s=0.0), "px4")]
    assert "RTL_DESCEND_ALT" not in names
    assert "RTL_RETURN_ALT" not in names  # no cruise height given


def test_the_fleets_timeline_parameters_take_the_tightest_bound() -> None:
    """One list for a fleet (report.md): the return height no higher than
    the lowest layer, PX4's RTL_DESCEND_ALT no lower than the highest."""
    from gcs.timeline import fleet_timeline_params

    layers = {1: 100.0, 2: 110.0, 3: 100.0}
    px4 = {p.name: p for p in fleet_timeline_params(_timing(), "px4", layers)}
    assert (px4["RTL_RETURN_ALT"].bound, px4["RTL_RETURN_ALT"].value) == (
        "at_most",
        100,
    )
    assert (px4["RTL_DESCEND_ALT"].bound, px4["RTL_DESCEND_ALT"].value) == (
        "at_least",
        110,
    )
    assert px4["MPC_XY_CRUISE"].value == 10.0
    ap = {p.name: p for p in fleet_timeline_params(_timing(), "ardupilot", layers)}
    assert ap["RTL_ALT"].value == 10000.0
    assert "RTL_ALT" not in {
        p.name for p in fleet_timeline_params(_timing(), "ardupilot", {})
    }


def sys_status(prearm: bool | None) -> Any:
    bit = mavlink2.MAV_SYS_STATUS_PREARM_CHECK
    present = 0 if prearm is None else bit
    health = bit if prearm else 0
    return from_vehicle(
        mavlink2.MAVLink_sys_status_message(
            present, present, health, 0, 16000, -1, -1, 0, 0, 0, 0, 0, 0
        )
    )


def test_a_vehicle_not_ready_to_arm_is_not_ready_until_it_says_so() -> None:
    """ArduPilot's SYS_STATUS pre-arm bit: a fleet goes only once every vehicle
    passes its pre-arm checks (arming earlier is refused, then retried a
    second later: a second of a sped-up SITL's clock is many)."""
    f = flight()
    f.handle(sys_status(False), 0.05)
    assert commands(ready(f)) == []
    assert not f.ready
    assert f.waiting_for == ["pre-arm checks passing"]
    assert commands(f.handle(sys_status(True), 0.2)) == [GUIDED]
    g = flight()  # a vehicle that does not report the bit is not waited for
    g.handle(sys_status(None), 0.05)
    assert commands(ready(g)) == [GUIDED]


def test_a_vehicle_whose_pre_arm_checks_keep_failing_fails_with_its_reasons() -> None:
    f = flight()
    f.handle(sys_status(False), 0.05)
    f.handle(text("PreArm: Battery 1 below minimum arming voltage"), 0.06)
    ready(f)
    assert f.poll(29.0) == []
    f.poll(30.5)
    assert f.phase is Phase.FAILED
    assert f.cause == (
        "pre-arm checks failing for 30 s: PreArm: Battery 1 below minimum arming voltage"
    )


@pytest.mark.parametrize(
    ("firmware", "delay_s", "warned"),
    [
        ("ardupilot", 5.0, True),  # 5 s < 5 s lead + 1 s
        ("ardupilot", 6.0, False),
        ("ardupilot", 0.0, False),  # off
        ("px4", 3.0, True),
        ("px4", -1.0, False),  # off
    ],
)
def test_a_disarm_delay_within_the_arm_lead_is_read_and_warned(
    firmware: str, delay_s: float, warned: bool
) -> None:
    """Preflight asks for the auto-disarm delay; one that would end before
    the arm lead plus 1 s is warned about, naming both fixes; the vehicle
    still goes on to arm (the re-arm takes over if it does disarm)."""
    name = DISARM_PARAM[firmware]
    f = VehicleFlight(
        sysid=SYSID,
        firmware=firmware,
        planned_j=10_000,
        budget_j=300_000,
        n_items=8,
        disarm_param=name,
        arm_lead_s=5.0,
    )
    f.start(0.0)
    out = f.handle(heartbeat(), 0.1)
    for m in (gps(), home(), battery(0)):
        out += f.handle(m, 0.1)
    assert [m.param_id for m in out if m.get_type() == "PARAM_REQUEST_READ"] == [name]
    assert f.phase is Phase.PREFLIGHT  # waits for the answer
    f.handle(param(name, delay_s), 0.3)
    assert f.disarm_delay_s == delay_s
    assert f.phase is Phase.ARMING
    if warned:
        assert f.warnings == [
            f"sysid {SYSID}: {name} is {delay_s:g} s, too short for its 5 s arm "
            "lead (it needs 6 s or more): it will disarm on the ground before its "
            "takeoff and be armed again, off its slot; fly with --arm-lead-s "
            f"{delay_s - 1:g} or less, or set {name} 0 (off) or at least 6"
        ]
    else:
        assert f.warnings == []
