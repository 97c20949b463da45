"""The simulated vehicle's geofence (sitl.vehicle.FenceModel, the check in
step(), and SimVehicle building it from its fence plan and parameters), the
way ArduCopter's AC_Fence and Copter::fence_check behave."""

from __future__ import annotations

import math
from typing import Any

import pytest

from planner.types import MissionItem
from sitl.autopilot import SimVehicle, VehicleConfig
from sitl.modes import Mode
from sitl.vehicle import (
    FENCE_ALT_MAX,
    FENCE_POLYGON,
    FenceBreach,
    FenceModel,
    FlightPlan,
    Text,
    VehicleState,
    fence_breaches,
    fence_names,
    step,
)
from tests.sitl.test_sitl_vehicle import PARAMS, TAKEOFF, plan, start, wp

SQUARE = ((-200.0, 200.0), (200.0, 200.0), (200.0, -200.0), (-200.0, -200.0))
FENCE = FenceModel(
    types=FENCE_ALT_MAX | FENCE_POLYGON, alt_max_m=120.0, inclusion=(SQUARE,)
)


def fly_fenced(
    state: VehicleState,
    p: FlightPlan,
    seconds: float,
    fence: FenceModel,
    dt: float = 2.0,
) -> tuple[VehicleState, list[object]]:
    events: list[object] = []
    t_end = state.time_s + seconds
    while t_end - state.time_s > 1e-9:
        state, evs = step(
            state,
            plan=p,
            dt_s=min(dt, t_end - state.time_s),
            params=PARAMS,
            fence=fence,
        )
        events.extend(evs)
    return state, events


def test_fence_names_are_ardupilots() -> None:
    assert fence_names(FENCE_POLYGON) == "Polygon fence"
    assert fence_names(FENCE_ALT_MAX | FENCE_POLYGON) == "Max Alt and Polygon fences"
    assert fence_names(7) == "Max Alt, Circle and Polygon fences"


def test_breaches_and_the_distance_outside() -> None:
    assert fence_breaches(FENCE, (0.0, 0.0, 100.0)) == (0, 0.0)
    assert fence_breaches(FENCE, (0.0, 0.0, 120.0)) == (0, 0.0)  # at the ceiling
    assert fence_breaches(FENCE, (0.0, 0.0, 125.0)) == (FENCE_ALT_MAX, 5.0)
    bits, dist = fence_breaches(FENCE, (230.0, 0.0, 50.0))
    assert bits == FENCE_POLYGON
    assert dist == pytest.approx(30.0)
    off = FenceModel(types=0, inclusion=(SQUARE,))
    assert fence_breaches(off, (1000.0, 0.0, 500.0)) == (0, 0.0)


def test_leaving_the_polygon_turns_home_with_arducopters_text() -> None:
    """A leg to 1 km east, flown in 2 s steps at 10 m/s: caught within a
    metre of the 200 m line (the check runs every 0.1 s), then RTL home."""
    p = plan(TAKEOFF, wp(1, 1000.0, 0.0))
    state, events = fly_fenced(start(p), p, 200.0, FENCE)
    breaches = [e for e in events if isinstance(e, FenceBreach)]
    assert len(breaches) == 1
    assert breaches[0].bits == FENCE_POLYGON
    assert breaches[0].action is Mode.RTL
    assert breaches[0].distance_m <= 1.01
    texts = [e.text for e in events if isinstance(e, Text)]
    assert "Polygon fence breached" in texts
    assert state.landed
    assert math.hypot(*state.pos_enu[:2]) < 1e-6  # home
    assert state.mode is Mode.RTL


def test_above_the_ceiling_returns_at_the_ceiling_minus_the_margin() -> None:
    p = plan(TAKEOFF, wp(1, 100.0, 0.0, alt=150.0), wp(2, 150.0, 0.0, alt=150.0))
    fence = FenceModel(types=FENCE_ALT_MAX, alt_max_m=120.0, margin_m=2.0)
    state = start(p)
    state = VehicleState(**{**_fields(state), "rtl_ceiling_m": fence.rtl_ceiling_m})
    heights: list[float] = []
    events: list[object] = []
    for _ in range(200):
        state, evs = step(state, plan=p, dt_s=1.0, params=PARAMS, fence=fence)
        events.extend(evs)
        if state.mode is Mode.RTL and not state.landed:
            heights.append(state.pos_enu[2])
    assert "Max Alt fence breached" in [e.text for e in events if isinstance(e, Text)]
    assert heights
    assert max(heights) <= 120.0 + 0.5  # caught within the 0.1 s check
    assert min(heights[: len(heights) // 2]) <= 118.0 + 1e-6
    assert state.landed


def test_report_only_and_far_outside() -> None:
    p = plan(TAKEOFF, wp(1, 1000.0, 0.0))
    report = FenceModel(types=FENCE_POLYGON, action=0, inclusion=(SQUARE,))
    state, events = fly_fenced(start(p), p, 60.0, report)
    assert [e.action for e in events if isinstance(e, FenceBreach)] == [None]
    assert state.mode is Mode.AUTO  # it flies on
    # Taken off 150 m outside a small fence: beyond 100 m ArduCopter lands.
    tiny = ((140.0, 10.0), (160.0, 10.0), (160.0, -10.0), (140.0, -10.0))
    far = FenceModel(types=FENCE_POLYGON, inclusion=(tiny,))
    state, events = fly_fenced(start(p), p, 5.0, far)
    assert [e.action for e in events if isinstance(e, FenceBreach)] == [Mode.LAND]


def _fields(state: VehicleState) -> dict[str, Any]:
    return {name: getattr(state, name) for name in VehicleState.__slots__}


def _vertex(seq: int, n: int, lat_e7: int, lon_e7: int) -> MissionItem:
    return MissionItem(
        seq=seq,
        frame=0,
        command=5001,
        param1=float(n),
        x_e7=lat_e7,
        y_e7=lon_e7,
        mission_type=1,
    )


def test_the_vehicle_builds_its_fence_from_its_fence_plan_and_parameters() -> None:
    v = SimVehicle(VehicleConfig(sysid=1))
    assert v.fence is not None
    assert v.fence.types == 0  # FENCE_ENABLE 0 by default, as ArduCopter
    h = v.config.home
    lat, lon = round(h.lat_deg * 1e7), round(h.lon_deg * 1e7)
    d = 10_000  # about 1.1 km north, 0.75 km east
    server = v.missions
    stored = (
        _vertex(0, 4, lat + d, lon - d),
        _vertex(1, 4, lat + d, lon + d),
        _vertex(2, 4, lat - d, lon + d),
        _vertex(3, 4, lat - d, lon - d),
    )
    v.missions = type(server)(
        capacity=server.capacity,
        home_item=server.home_item,
        stored_form=server.stored_form,
        stored=(server.stored[0], stored, ()),
    )
    v.params.update(FENCE_ENABLE=1.0, FENCE_TYPE=5.0, FENCE_ALT_MAX=80.0)
    v._rebuild_fence()
    assert v.fence.types == 5
    assert v.fence.alt_max_m == 80.0
    assert len(v.fence.inclusion) == 1
    (poly,) = v.fence.inclusion
    assert len(poly) == 4
    assert all(abs(n) == pytest.approx(111.2, abs=0.5) for _, n in poly)
    assert v.state.rtl_ceiling_m == 78.0
