"""Point-mass kinematics and battery against hand-computed values."""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from planner.geo import LocalFrame
from planner.types import EnergyModel, GeoPoint, MissionItem
from sitl.battery import BatteryModel
from sitl.modes import Mode
from sitl.vehicle import (
    AutoDisarmed,
    FlightParams,
    FlightPlan,
    HoverSample,
    ItemReached,
    Landed,
    MissionComplete,
    PlanItem,
    Text,
    VehicleState,
    arm,
    begin_mission,
    power_w,
    prepare_plan,
    set_mode,
    step,
    takeoff,
)

E_MO = 13.19
E_P = 308.71
HOVER_W = E_P / 2
# No spool-up, so the hand-computed times below start the climb at t = 0.
PARAMS = FlightParams(
    battery=BatteryModel(move_j_per_m=E_MO, hover_j_per_s=HOVER_W), spool_up_s=0.0
)


def plan(*items: PlanItem) -> FlightPlan:
    return FlightPlan(items=items, first_seq=0)


def wp(seq: int, e: float, n: float, alt: float = 100.0, hold: float = 0.0) -> PlanItem:
    return PlanItem(seq=seq, command=16, param1=hold, en_m=(e, n), alt_m=alt)


def start(p: FlightPlan, params: FlightParams = PARAMS) -> VehicleState:
    state = arm(VehicleState())
    state, _ = begin_mission(state, plan=p, first=None, params=params)
    return state


def fly(
    state: VehicleState,
    p: FlightPlan,
    seconds: float,
    dt: float,
    params: FlightParams = PARAMS,
) -> tuple[VehicleState, list[object]]:
    events: list[object] = []
    t_end = state.time_s + seconds
    while t_end - state.time_s > 1e-9:
        h = min(dt, t_end - state.time_s)
        state, evs = step(state, plan=p, dt_s=h, params=params)
        events.extend(evs)
    return state, events


TAKEOFF = PlanItem(seq=0, command=22, alt_m=100.0)


@pytest.mark.parametrize("dt", [0.01, 0.37, 5.0, 1000.0])
def test_one_km_leg_costs_e_mo_times_1000_j_at_any_step_size(dt: float) -> None:
    p = plan(TAKEOFF, wp(1, 0.0, 1000.0))
    # climb 20 s + 100 s cruise: stop the clock exactly on arrival
    state, events = fly(start(p), p, 120.0, dt)
    assert state.pos_enu == pytest.approx((0.0, 1000.0, 100.0))
    assert state.horizontal_m == pytest.approx(1000.0, abs=1e-9)
    # the 20 s climb is paid at the hover rate
    assert state.consumed_j == pytest.approx(E_MO * 1000.0 + HOVER_W * 20.0, abs=1e-6)
    # climb 100 m at 5 m/s = 20 s, then 1000 m at 10 m/s = 100 s
    reached = {e.seq: e.time_s for e in events if isinstance(e, ItemReached)}
    assert reached[0] == pytest.approx(20.0)
    assert reached[1] == pytest.approx(20.0 + (1000.0 - 2.0) / 10.0)


def test_hover_costs_hover_rate_and_samples_rssi_at_rate() -> None:
    p = plan(TAKEOFF, wp(1, 0.0, 0.0, hold=2.0))
    state, events = fly(start(p), p, 100.0, 0.3)
    assert state.hover_s >= 2.0
    samples = [e for e in events if isinstance(e, HoverSample)]
    assert [round(s.time_s - samples[0].time_s, 9) for s in samples] == [
        pytest.approx(k * 0.2) for k in range(10)
    ]
    assert samples[0].time_s == pytest.approx(20.0)
    assert all(s.seq == 1 and s.pos_enu == (0.0, 0.0, 100.0) for s in samples)


def test_a_hold_is_reported_reached_when_it_ends_as_arducopter_does() -> None:
    """ArduCopter sends "Reached command #N" and MISSION_ITEM_REACHED when a
    waypoint is done: after its hold, not on arrival (measured on 4.7 SITL)."""
    p = plan(TAKEOFF, wp(1, 0.0, 500.0, hold=3.0), wp(2, 0.0, 1000.0))
    _, events = fly(start(p), p, 200.0, 0.5)
    reached = {e.seq: e.time_s for e in events if isinstance(e, ItemReached)}
    samples = [e.time_s for e in events if isinstance(e, HoverSample)]
    arrive = 20.0 + 500.0 / 10.0
    assert samples[0] == pytest.approx(arrive)
    assert reached[1] == pytest.approx(arrive + 3.0)  # the hold's end
    assert max(samples) < reached[1]  # every sample of the hold comes before it
    # Without a hold, done means arrived (within the acceptance radius).
    assert reached[2] == pytest.approx(arrive + 3.0 + (500.0 - 2.0) / 10.0)


def test_closed_tour_costs_what_the_planner_says() -> None:
    # home -> (300, 400) -> (300, 0) -> home: 500 + 400 + 300 = 1200 m, 2 hovers of 2 s
    p = plan(
        TAKEOFF,
        wp(1, 300.0, 400.0, hold=2.0),
        wp(2, 300.0, 0.0, hold=2.0),
        PlanItem(seq=3, command=20),
    )
    state, events = fly(start(p), p, 400.0, 0.5)
    assert state.landed
    assert not state.armed
    assert any(isinstance(e, Landed) for e in events)
    planned = E_MO * 1200.0 + E_P * 2
    # plus hover power for the vertical time: 20 s up, RTL's 5 s loiter over
    # home, 90 m down at 3 m/s and the last 10 m at 0.5 m/s (ArduCopter's
    # RTL_LOIT_TIME, LAND_ALT_LOW, LAND_SPEED)
    vertical_s = 20.0 + 5.0 + 90.0 / 3.0 + 10.0 / 0.5
    assert state.consumed_j == pytest.approx(planned + HOVER_W * vertical_s, rel=1e-9)
    reached = [e.seq for e in events if isinstance(e, ItemReached)]
    assert reached == [0, 1, 2, 3]


def test_flight_time_hand_computed() -> None:
    p = plan(TAKEOFF, wp(1, 600.0, 800.0), PlanItem(seq=2, command=20))
    _state, events = fly(start(p), p, 1000.0, 1.0)
    landed = next(e for e in events if isinstance(e, Landed))
    # climb 20 s + 1000 m / 10 m/s + 1000 m back + loiter 5 s + land 90 m at
    # 3 m/s and 10 m at 0.5 m/s
    assert landed.time_s == pytest.approx(
        20.0 + 100.0 + 100.0 + 5.0 + 90.0 / 3.0 + 10.0 / 0.5
    )


def test_change_speed_item() -> None:
    p = plan(
        TAKEOFF,
        PlanItem(seq=1, command=178, param1=1.0, param2=5.0),
        wp(2, 0.0, 500.0),
    )
    _, events = fly(start(p), p, 300.0, 1.0)
    reached = {e.seq: e.time_s for e in events if isinstance(e, ItemReached)}
    assert reached[2] == pytest.approx(20.0 + 498.0 / 5.0)


def test_loiter_time_and_delay_hold_without_rssi() -> None:
    p = plan(
        TAKEOFF,
        PlanItem(seq=1, command=19, param1=3.0, en_m=(0.0, 0.0), alt_m=100.0),
        PlanItem(seq=2, command=93, param1=4.0),
        wp(3, 0.0, 10.0),
    )
    state, events = fly(start(p), p, 40.0, 0.5)
    assert not any(isinstance(e, HoverSample) for e in events)
    reached = {e.seq: e.time_s for e in events if isinstance(e, ItemReached)}
    assert reached[3] == pytest.approx(20.0 + 3.0 + 4.0 + 8.0 / 10.0)
    # the 20 s takeoff climb is airborne time without horizontal motion too
    assert state.hover_s == pytest.approx(20.0 + 7.0 + (40.0 - 28.0))


def test_unknown_command_is_skipped_with_text() -> None:
    p = plan(TAKEOFF, PlanItem(seq=1, command=31010), wp(2, 0.0, 10.0))
    _, events = fly(start(p), p, 30.0, 1.0)
    texts = [e.text for e in events if isinstance(e, Text)]
    assert any("31010" in t and "skip" in t.lower() for t in texts)
    assert 2 in [e.seq for e in events if isinstance(e, ItemReached)]


def test_first_waypoint_without_takeoff_climbs_first() -> None:
    p = plan(wp(0, 100.0, 0.0, alt=50.0))
    state, _events = fly(start(p), p, 40.0, 1.0)
    assert state.pos_enu == pytest.approx((100.0, 0.0, 50.0))
    assert state.horizontal_m == pytest.approx(100.0)


def test_rtl_mode_goes_home_and_lands() -> None:
    p = plan(TAKEOFF, wp(1, 0.0, 500.0))
    state, _ = fly(start(p), p, 80.0, 1.0)
    state, _ = set_mode(state, Mode.RTL, plan=p, params=PARAMS)
    state, _events = fly(state, p, 200.0, 1.0)
    assert state.landed
    assert not state.armed
    assert state.pos_enu == pytest.approx((0.0, 0.0, 0.0))


def test_battery_reserve_triggers_rtl() -> None:
    battery = BatteryModel(
        move_j_per_m=E_MO, hover_j_per_s=100.0, capacity_j=E_MO * 1500
    )
    params = FlightParams(battery=battery)
    p = plan(TAKEOFF, wp(1, 0.0, 1000.0), wp(2, 0.0, 2000.0))
    state, events = fly(start(p, params), p, 400.0, 1.0, params)
    texts = [e.text for e in events if isinstance(e, Text)]
    assert "Battery reserve reached: RTL" in texts
    assert state.landed
    assert state.pos_enu[:2] == pytest.approx((0.0, 0.0), abs=1e-6)
    assert state.consumed_j <= battery.capacity_j + 1e-6


def test_empty_battery_lands_where_it_is() -> None:
    battery = BatteryModel(move_j_per_m=E_MO, hover_j_per_s=1000.0, capacity_j=5000.0)
    params = FlightParams(battery=battery)
    p = plan(TAKEOFF, wp(1, 0.0, 0.0, hold=100.0))
    state, events = fly(start(p, params), p, 100.0, 1.0, params)
    texts = [e.text for e in events if isinstance(e, Text)]
    assert "Battery empty: landing" in texts
    assert state.landed
    assert battery.remaining_pct(state.consumed_j) == 0


def test_battery_model_from_planner_energy() -> None:
    b = BatteryModel.from_energy_model(EnergyModel(), hover_s=2.0)
    assert b.cost_j(horizontal_m=1000.0, hover_s=2.0) == pytest.approx(13190.0 + 308.71)
    assert b.remaining_pct(150_000.0) == 50
    assert b.remaining_pct(400_000.0) == 0
    with pytest.raises(ValueError, match="capacity"):
        BatteryModel(capacity_j=0.0)


def test_prepare_plan_frames() -> None:
    home = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)
    frame = LocalFrame(home)
    north = frame.to_geodetic([0.0, 1000.0, 0.0])
    items = (
        MissionItem(
            seq=0, frame=0, command=16, x_e7=473977420, y_e7=85455940, z_m=488.0
        ),
        MissionItem(
            seq=1,
            frame=0,
            command=16,
            x_e7=round(north[0] * 1e7),
            y_e7=round(north[1] * 1e7),
            z_m=588.0,
        ),
        MissionItem(seq=2, frame=3, command=16, z_m=30.0),
        MissionItem(seq=3, frame=2, command=178, param2=5.0),
    )
    p = prepare_plan(items, frame=frame, home_alt_m=488.0, first_seq=1)
    assert p.first_seq == 1
    assert p.has_items
    assert p.items[1].en_m == pytest.approx((0.0, 1000.0), abs=0.01)
    assert p.items[1].alt_m == pytest.approx(100.0)
    assert p.items[2].en_m is None  # lat = lon = 0: here
    assert p.items[2].alt_m == 30.0
    assert p.items[3].en_m is None
    assert p.items[3].alt_m is None


def test_mission_complete_hover_then_restart() -> None:
    p = plan(TAKEOFF, wp(1, 0.0, 10.0))
    state, events = fly(start(p), p, 30.0, 1.0)
    assert state.mission_complete
    assert not state.mission_running
    assert any(isinstance(e, MissionComplete) for e in events)
    state, _ = begin_mission(state, plan=p, first=None, params=PARAMS)
    assert state.current_seq == 0
    assert state.mission_running
    assert math.isfinite(state.consumed_j)


def test_climbs_and_descents_cost_hover_power() -> None:
    p = plan(TAKEOFF, wp(1, 0.0, 0.0, alt=40.0), PlanItem(seq=2, command=21))
    state, _ = fly(start(p), p, 200.0, 0.7)
    assert state.landed
    # up 100 m at 5 m/s, down 60 m at 3 m/s, then LAND: 30 m at 3 m/s and the
    # last 10 m at 0.5 m/s (no loiter: that is RTL's); all at the hover rate
    vertical_s = 100.0 / 5.0 + 60.0 / 3.0 + 30.0 / 3.0 + 10.0 / 0.5
    assert state.horizontal_m == 0.0
    assert state.hover_s == pytest.approx(vertical_s)
    assert state.consumed_j == pytest.approx(HOVER_W * vertical_s)


def test_spool_up_keeps_the_vehicle_on_the_ground_first() -> None:
    params = replace(PARAMS, spool_up_s=1.5)
    p = plan(TAKEOFF, wp(1, 0.0, 100.0))
    state = start(p, params)
    assert state.landed
    state, _ = fly(state, p, 1.4, 0.1, params)
    assert state.landed
    assert state.pos_enu[2] == 0.0
    assert state.consumed_j == 0.0  # on the ground: no hover power
    state, events = fly(state, p, 0.2, 0.1, params)
    assert not state.landed
    reached = {e.seq: e.time_s for e in events if isinstance(e, ItemReached)}
    state, events = fly(state, p, 30.0, 0.5, params)
    reached = {e.seq: e.time_s for e in events if isinstance(e, ItemReached)}
    assert reached[0] == pytest.approx(1.5 + 20.0)


def test_power_follows_the_energy_rules() -> None:
    p = plan(TAKEOFF, wp(1, 0.0, 1000.0))
    state, _ = fly(start(p), p, 1.0, 1.0)
    assert power_w(state, PARAMS) == HOVER_W  # climbing
    state, _ = fly(state, p, 49.0, 1.0)
    assert power_w(state, PARAMS) == pytest.approx(E_MO * 10.0)  # cruising 10 m/s
    assert power_w(VehicleState(), PARAMS) == 0.0  # disarmed on the ground


def test_reserve_covers_the_descent_too() -> None:
    battery = BatteryModel(
        move_j_per_m=E_MO, hover_j_per_s=100.0, capacity_j=30_000.0, reserve_j=500.0
    )
    params = replace(PARAMS, battery=battery)
    p = plan(TAKEOFF, wp(1, 0.0, 5000.0))
    state, events = fly(start(p, params), p, 2000.0, 1.0, params)
    texts = [e.text for e in events if isinstance(e, Text)]
    assert "Battery reserve reached: RTL" in texts
    assert "Battery empty: landing" not in texts
    assert state.landed
    assert state.pos_enu == pytest.approx((0.0, 0.0, 0.0), abs=1e-6)
    # lands with exactly the reserve left: the descent was budgeted
    assert state.consumed_j == pytest.approx(battery.capacity_j - 500.0, abs=1e-3)


# -- auto-disarm ---------------------------------------------------------------


@pytest.mark.parametrize("dt", [0.01, 0.7, 3.0, 100.0])
def test_armed_and_idle_on_the_ground_it_disarms_after_the_delay(dt: float) -> None:
    """ArduCopter's auto_disarm_check: armed on the ground with nothing to do
    (GUIDED, or AUTO before MISSION_START), it disarms DISARM_DELAY later, at
    that moment whatever the step size."""
    params = replace(PARAMS, disarm_delay_s=10.0)
    state = arm(replace(VehicleState(), time_s=5.0))
    state, events = fly(state, plan(), 30.0, dt, params)
    assert events == [AutoDisarmed(time_s=pytest.approx(15.0))]
    assert not state.armed
    assert state.landed
    assert state.idle_since_s is None
    # re-armed, the delay counts again from the arm
    state, events = fly(arm(state), plan(), 9.9, dt, params)
    assert events == []
    assert state.armed


def test_no_auto_disarm_when_off_in_a_takeoff_or_in_the_air() -> None:
    p = plan(TAKEOFF, wp(1, 0.0, 0.0, hold=300.0))
    off = replace(PARAMS, disarm_delay_s=0.0)
    state, events = fly(arm(VehicleState()), p, 60.0, 1.0, off)
    assert events == []
    assert state.armed
    # a slow spool-up and climb are not idle; a 300 s hover in the air neither
    slow = replace(PARAMS, disarm_delay_s=2.0, spool_up_s=1.5, climb_speed_m_s=1.0)
    state, events = fly(start(p, slow), p, 250.0, 0.5, slow)
    assert state.armed
    assert not state.landed
    assert not any(isinstance(e, AutoDisarmed) for e in events)
    # a GUIDED takeoff started 1 s after the arm resets the timer
    state = arm(VehicleState())
    state, _ = fly(state, plan(), 1.5, 0.5, slow)
    state = takeoff(state, alt_m=20.0, params=slow)
    state, events = fly(state, plan(), 30.0, 0.5, slow)
    assert events == []
    assert state.armed
    assert state.pos_enu[2] == pytest.approx(20.0)


def test_a_takeoff_waits_for_the_arming_delay_and_the_disarm_timer_runs_meanwhile() -> (
    None
):
    """ArduCopter's ARM_DELAY_MS: motors still for 2 s after arming, so a
    takeoff started at once spools up at 2 s and climbs at 3 s; until the
    spool-up the vehicle counts as idle, so with DISARM_DELAY 2 s it disarms
    instead (the real SITL did: MISSION_START 1.4 s after arming, disarmed
    at 2 s, never airborne)."""
    p = plan(TAKEOFF)
    params = replace(PARAMS, arming_delay_s=2.0, spool_up_s=1.0, disarm_delay_s=4.0)
    state, _ = begin_mission(arm(VehicleState()), plan=p, first=None, params=params)
    state, events = fly(state, p, 2.9, 0.1, params)
    assert state.landed
    assert state.pos_enu[2] == 0.0
    assert events == []
    state, events = fly(state, p, 1.1, 0.1, params)
    assert not state.landed
    assert state.pos_enu[2] == pytest.approx(5.0 * 1.0, abs=1e-6)  # climbing since 3 s
    short = replace(params, disarm_delay_s=2.0)
    state = arm(VehicleState())
    state, _ = fly(state, p, 1.4, 0.2, short)
    state, _ = begin_mission(state, plan=p, first=None, params=short)
    state, events = fly(state, p, 10.0, 0.2, short)
    assert events[-1:] == [AutoDisarmed(time_s=pytest.approx(2.0))]
    assert state.landed
    assert not state.armed
    assert state.queue == ()


def test_arrived_at_a_hold_it_reports_standing_still() -> None:
    """The step that ends exactly on arrival at a waypoint with a hold leaves
    the vehicle stopped: a position report at that moment says 0 m/s (it
    said the cruise speed, and a gcs then placed the sample taken there
    outside the hold)."""
    p = plan(TAKEOFF, wp(1, 100.0, 0.0, hold=2.0), wp(2, 200.0, 0.0))
    state = start(p)
    state, _ = fly(state, p, 100.0 / 5.0, 0.5)  # the climb to 100 m
    state, _ = fly(state, p, 10.0, 10.0)  # one step: exactly the 100 m leg
    assert state.pos_enu == pytest.approx((100.0, 0.0, 100.0))
    assert state.vel_enu_m_s == (0.0, 0.0, 0.0)
    state, _ = fly(state, p, 2.0 + 5.0, 7.0)  # the hold, then half the next leg
    assert state.vel_enu_m_s == pytest.approx((10.0, 0.0, 0.0))
