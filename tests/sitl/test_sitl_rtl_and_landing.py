"""The simulated copter's RTL, takeoff, landing and holds as each autopilot
flies them.

ArduCopter (``ModeRTL``): the return height is RTL_ALT, or RTL_CLIMB_MIN more
than now, lowered near home by RTL_CONE_SLOPE, never below the height it is
at; a loiter of RTL_LOIT_TIME, then the landing or RTL_ALT_FINAL's hover; at
RTL_SPEED (0: WPNAV_SPEED), a mission's DO_CHANGE_SPEED dropped. PX4
(FlightTaskAuto, ``RtlDirect``): the takeoff at MPC_TKO_SPEED below
MPC_LAND_ALT1, the landing slowing linearly between MPC_LAND_ALT1 and
MPC_LAND_ALT2, RTL_DESCEND_ALT before a non-zero RTL_LAND_DELAY, the cone of
RTL_CONE_ANG, a mission's RTL item switching to the RTL mode, never
reported reached, and a waypoint's hold starting at its acceptance radius.
"""

from __future__ import annotations

import math
from dataclasses import replace

import pytest

from planner.mission import PX4_ACCEPTANCE_M
from sitl.autopilot import px4_flight_values
from sitl.modes import Mode
from sitl.vehicle import (
    FlightParams,
    FlightPlan,
    HoverSample,
    ItemReached,
    Landed,
    MissionComplete,
    PlanItem,
    VehicleState,
    arm,
    begin_mission,
    landing_s,
    return_alt_m,
    set_mode,
    step,
)
from tests.px4_defaults import PX4_DEFAULTS

BASE = FlightParams(spool_up_s=0.0)


def px4(**changes: float) -> FlightParams:
    return replace(BASE, **px4_flight_values({**PX4_DEFAULTS, **changes}))


def plan(*items: PlanItem) -> FlightPlan:
    return FlightPlan(items=items, first_seq=0)


def fly(
    state: VehicleState, p: FlightPlan, params: FlightParams, seconds: float
) -> tuple[VehicleState, list[object], list[VehicleState]]:
    """``seconds`` in 0.25 s steps: the end state, the events, every state."""
    events: list[object] = []
    states = [state]
    end = state.time_s + seconds
    while end - state.time_s > 1e-9 and not (state.landed and not state.armed):
        state, evs = step(
            state, plan=p, dt_s=min(0.25, end - state.time_s), params=params
        )
        events += evs
        states.append(state)
    return state, events, states


def airborne(
    pos: tuple[float, float, float], params: FlightParams, *, speed_m_s: float | None
) -> VehicleState:
    return VehicleState(
        pos_enu=pos, armed=True, landed=False, mode=Mode.AUTO, speed_m_s=speed_m_s
    )


def landed_at(events: list[object]) -> float:
    return next(e.time_s for e in events if isinstance(e, Landed))


# -- PX4 -----------------------------------------------------------------------


def test_px4_lands_slowing_linearly_through_its_band() -> None:
    """1.5 m/s down to 10 m, then v = 0.7 + 0.16 (u - 5) to 5 m (exactly
    exponential in time), 0.7 m/s below: the flight model's landing takes
    what :func:`landing_s` says, and the band's speeds are PX4's."""
    params = px4()
    gain = (1.5 - 0.7) / 5.0
    want = 20.0 / 1.5 + math.log(1.5 / 0.7) / gain + 5.0 / 0.7
    assert landing_s(30.0, params) == pytest.approx(want)
    state = airborne((0.0, 0.0, 30.0), params, speed_m_s=None)
    state, _ = set_mode(state, Mode.LAND, plan=plan(), params=params)
    _, events, states = fly(state, plan(), params, 120.0)
    assert landed_at(events) == pytest.approx(want, abs=1e-6)
    speeds = {round(s.pos_enu[2], 3): -s.vel_enu_m_s[2] for s in states}
    for u, v in speeds.items():
        if 5.05 < u < 9.95:  # inside the band: the speed its height gives
            assert v == pytest.approx(0.7 + gain * (u - 5.0), rel=0.02), u


def test_px4_with_both_landing_heights_equal_lands_in_two_speeds() -> None:
    """MPC_LAND_ALT1 = MPC_LAND_ALT2: the step ArduCopter lands in, which
    the plan's timeline models; ALT1 below ALT2 is raised to it, as PX4 does."""
    for alt1 in (10.0, 4.0):
        params = px4(MPC_LAND_ALT1=alt1, MPC_LAND_ALT2=10.0)
        assert landing_s(30.0, params) == pytest.approx(20.0 / 1.5 + 10.0 / 0.7)


def test_px4_caps_its_speeds_by_the_velocity_limits() -> None:
    """MPC_Z_VEL_MAX_UP/DN cap the auto speeds; a descent capped below
    MPC_Z_VEL_MAX_DN reaches the band's interpolation lower down."""
    params = px4(MPC_Z_V_AUTO_UP=5.0, MPC_TKO_SPEED=4.0, MPC_Z_VEL_MAX_DN=2.5)
    assert params.climb_speed_m_s == 3.0
    assert params.takeoff_speed_m_s == 3.0
    assert params.descent_speed_m_s == 1.5
    # the interpolation from 0.7 m/s at 5 m to 2.5 at 10 m meets 1.5 at 7.22 m
    assert params.land_alt_high_m == pytest.approx(5.0 + 5.0 * 0.8 / 1.8)


def test_a_px4_takeoff_climbs_slowly_below_land_alt1() -> None:
    params = px4()
    p = plan(PlanItem(seq=0, command=22, alt_m=30.0), PlanItem(seq=1, command=20))
    state, _ = begin_mission(arm(VehicleState()), plan=p, first=None, params=params)
    _, events, _ = fly(state, p, params, 30.0)
    reached = {e.seq: e.time_s for e in events if isinstance(e, ItemReached)}
    assert reached[0] == pytest.approx(10.0 / 1.5 + 20.0 / 3.0)


def test_a_px4_mission_rtl_item_switches_to_rtl_and_is_never_reported() -> None:
    """Commander's "switch to RTL which ends the mission": the mode is RTL,
    the item is never reached, the mission never finishes; it lands from
    its return height with RTL_LAND_DELAY 0 (no stop at RTL_DESCEND_ALT)."""
    params = px4()
    p = plan(
        PlanItem(seq=0, command=22, alt_m=80.0),
        PlanItem(seq=1, command=16, en_m=(0.0, 100.0), alt_m=80.0),
        PlanItem(seq=2, command=20),
    )
    state, _ = begin_mission(arm(VehicleState()), plan=p, first=None, params=params)
    end, events, states = fly(state, p, params, 400.0)
    assert end.landed
    assert [e.seq for e in events if isinstance(e, ItemReached)] == [0, 1]
    assert not any(isinstance(e, MissionComplete) for e in events)
    assert not end.mission_complete
    home_leg = [s for s in states if s.mode is Mode.RTL]
    assert home_leg
    assert home_leg[0].current_seq == 2
    # straight down from 80 m: no hover on the way (it never stops)
    back = next(s.time_s for s in home_leg if s.pos_enu[:2] == pytest.approx((0, 0)))
    assert landed_at(events) - back == pytest.approx(landing_s(80.0, params), abs=0.3)


def test_a_px4_rtl_land_delay_descends_to_rtl_descend_alt_first() -> None:
    params = px4(RTL_LAND_DELAY=4.0)
    state = airborne((0.0, 200.0, 80.0), params, speed_m_s=None)
    state, _ = set_mode(state, Mode.RTL, plan=plan(), params=params)
    _, events, states = fly(state, plan(), params, 400.0)
    over = [s for s in states if s.pos_enu[:2] == pytest.approx((0.0, 0.0))]
    heights = [s.pos_enu[2] for s in over]
    assert max(heights) == pytest.approx(80.0)
    held = [s.time_s for s in over if s.pos_enu[2] == pytest.approx(30.0)]
    assert max(held) - min(held) == pytest.approx(4.0, abs=0.3)
    arrive = over[0].time_s
    want = 200.0 / 5.0 + 50.0 / 1.5 + 4.0 + landing_s(30.0, params)
    assert landed_at(events) - state.time_s == pytest.approx(want, abs=0.3)
    assert arrive - state.time_s == pytest.approx(40.0, abs=0.3)
    # a negative delay: it loiters there without end, and never lands
    forever = px4(RTL_LAND_DELAY=-1.0)
    state = airborne((0.0, 20.0, 80.0), forever, speed_m_s=None)
    state, _ = set_mode(state, Mode.RTL, plan=plan(), params=forever)
    end, _, _ = fly(state, plan(), forever, 600.0)
    assert not end.landed
    assert end.pos_enu == pytest.approx((0.0, 0.0, 30.0))


def test_px4_return_height_and_its_cone() -> None:
    """max(now, RTL_RETURN_ALT) far out; inside RTL_MIN_DIST the cone:
    twice the distance within the acceptance radius, else the distance over
    tan(RTL_CONE_ANG), at least twice the radius; never lower than now."""
    params = px4()

    def alt(e: float, u: float, p: FlightParams = params) -> float:
        return return_alt_m(airborne((e, 0.0, u), p, speed_m_s=None), p)

    assert alt(500.0, 20.0) == 60.0
    assert alt(500.0, 80.0) == 80.0
    # PX4's defaults: NAV_ACC_RAD = RTL_MIN_DIST = 10 m, so 2 d inside, then 60 m
    assert alt(8.0, 1.0) == pytest.approx(16.0)
    assert alt(12.0, 1.0) == 60.0
    wide = px4(NAV_ACC_RAD=2.0, RTL_MIN_DIST=20.0)
    assert alt(1.5, 1.0, wide) == pytest.approx(3.0)  # within the radius: 2 d
    assert alt(8.0, 1.0, wide) == pytest.approx(max(8.0 / math.tan(math.pi / 4), 4.0))
    assert alt(8.0, 30.0, wide) == 30.0
    assert alt(8.0, 1.0, px4(RTL_CONE_ANG=0.0)) == 60.0


# -- ArduCopter ------------------------------------------------------------------


def test_arducopter_return_height_climb_min_and_cone() -> None:
    """``compute_return_target``: max(RTL_ALT, now + RTL_CLIMB_MIN), lowered
    by the cone to max(distance x RTL_CONE_SLOPE, now + RTL_CLIMB_MIN)."""
    params = replace(BASE, rtl_alt_m=15.0, rtl_cone_slope=3.0)

    def alt(e: float, u: float, p: FlightParams = params) -> float:
        return return_alt_m(airborne((e, 0.0, u), p, speed_m_s=None), p)

    assert alt(0.0, 6.0) == 6.0  # straight over home: no climb
    assert alt(3.0, 6.0) == pytest.approx(9.0)
    assert alt(300.0, 6.0) == 15.0
    assert alt(300.0, 60.0) == 60.0
    assert alt(300.0, 60.0, replace(params, rtl_climb_min_m=4.0)) == 64.0
    assert alt(3.0, 6.0, replace(params, rtl_cone_slope=0.0)) == 15.0


def test_an_rtl_drops_do_change_speed_and_flies_rtl_speed() -> None:
    """Both autopilots reset a mission's DO_CHANGE_SPEED when an RTL starts
    (ArduCopter's ``wp_and_spline_init(RTL_SPEED)``, PX4's
    ``reset_cruising_speed``): home at RTL_SPEED, or the cruise speed."""
    for rtl_speed, want in ((0.0, 10.0), (4.0, 4.0)):
        params = replace(BASE, rtl_speed_m_s=rtl_speed, rtl_loiter_s=0.0)
        state = airborne((0.0, 400.0, 50.0), params, speed_m_s=2.0)
        state, _ = set_mode(state, Mode.RTL, plan=plan(), params=params)
        assert state.speed_m_s == (None if rtl_speed == 0 else rtl_speed)
        _, _, states = fly(state, plan(), params, 300.0)
        home = next(s.time_s for s in states if s.pos_enu[:2] == pytest.approx((0, 0)))
        assert home - state.time_s == pytest.approx(400.0 / want, abs=0.3)


def test_arducopter_rtl_alt_final_hovers_instead_of_landing() -> None:
    params = replace(BASE, rtl_final_alt_m=5.0, rtl_loiter_s=1.0)
    p = plan(PlanItem(seq=0, command=22, alt_m=40.0), PlanItem(seq=1, command=20))
    state, _ = begin_mission(arm(VehicleState()), plan=p, first=None, params=params)
    end, events, _ = fly(state, p, params, 120.0)
    assert not end.landed
    assert end.pos_enu == pytest.approx((0.0, 0.0, 5.0))
    assert 1 in [e.seq for e in events if isinstance(e, ItemReached)]


def test_a_px4_hold_starts_at_the_acceptance_radius_flying_in() -> None:
    """PX4's ``MissionBlock`` times a waypoint's hold from entering its
    acceptance radius (param2, else NAV_ACC_RAD): with param2 0 and 10 m at
    10 m/s, a 2 s hold hovers 1 s at the point (5 samples at 5 Hz, not 10).
    A PX4 mission's waypoints carry param2 2 m and param1 the hover plus
    0.2 s: it hovers the plan's 2 s there, and leaves when ArduCopter would."""

    def hover(
        params: FlightParams, hold_s: float, accept_m: float
    ) -> tuple[int, float]:
        p = plan(
            PlanItem(seq=0, command=22, alt_m=50.0),
            PlanItem(
                seq=1,
                command=16,
                param1=hold_s,
                param2=accept_m,
                en_m=(0.0, 300.0),
                alt_m=50.0,
            ),
            PlanItem(seq=2, command=16, en_m=(0.0, 600.0), alt_m=50.0),
        )
        state, _ = begin_mission(arm(VehicleState()), plan=p, first=None, params=params)
        _, events, _ = fly(state, p, params, 80.0)
        samples = sum(isinstance(e, HoverSample) and e.seq == 1 for e in events)
        left = next(
            e.time_s for e in events if isinstance(e, ItemReached) and e.seq == 1
        )
        return samples, left

    ardupilot = replace(BASE, rssi_hz=5.0)
    samples, left = hover(ardupilot, 2.0, 0.0)
    arrive = 50.0 / ardupilot.climb_speed_m_s + 300.0 / 10.0
    assert (samples, left) == (10, pytest.approx(arrive + 2.0))
    params = replace(ardupilot, nav_acc_rad_m=10.0)
    samples, left = hover(params, 2.0, 0.0)
    assert (samples, left) == (5, pytest.approx(arrive + 1.0))
    lead = PX4_ACCEPTANCE_M / 10.0
    samples, left = hover(params, 2.0 + lead, PX4_ACCEPTANCE_M)
    assert (samples, left) == (10, pytest.approx(arrive + 2.0))
