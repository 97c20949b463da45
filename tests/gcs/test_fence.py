"""gcs.fence (the polygon and ceiling, pure) and the fence's transfers:
the fence plan (mission_type 1) up and back through the simulator's mission
server with loss, and the fence parameters set and read back from a
simulated vehicle (gcs.mission_client.ParamWrite)."""

from __future__ import annotations

import math
import struct
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink2

from gcs.errors import LinkTimeoutError, MissionMismatchError, MissionRejectedError
from gcs.fence import (
    CMD_FENCE_POLYGON_VERTEX_INCLUSION,
    FENCE_MISSION_TYPE,
    Fence,
    ParamValue,
    build_fence,
    compare_fences,
    fence_params,
    polygon_around,
)
from gcs.mission_client import Download, ParamWrite, Timeouts, Upload
from planner.geo import LocalFrame
from planner.types import GeoPoint, MissionItem
from sitl.autopilot import SimVehicle, VehicleConfig
from sitl.vehicle import distance_to_edges, inside_polygon
from tests.gcs.test_mission_client import (
    HOME,
    SYSID,
    Box,
    _drop_nth,
    ardupilot_server,
    drive,
    survey,
)

# The simulator's own tests: a fence the gcs builds must hold what it enforces.
HOME_POINT = GeoPoint(lat_deg=47.397742, lon_deg=8.545594, alt_m=488.0)


def _signed_area(poly: list[tuple[float, float]]) -> float:
    return 0.5 * sum(
        poly[i - 1][0] * poly[i][1] - poly[i][0] * poly[i - 1][1]
        for i in range(len(poly))
    )


# -- the polygon (pure) ---------------------------------------------------------


@settings(max_examples=60, deadline=None)
@given(
    st.lists(
        st.tuples(
            st.floats(-3000, 3000, allow_nan=False),
            st.floats(-3000, 3000, allow_nan=False),
        ),
        min_size=1,
        max_size=30,
    ),
    st.floats(1.0, 200.0),
)
def test_the_polygon_keeps_the_margin_from_every_point_and_is_clockwise(
    points: list[tuple[float, float]], margin: float
) -> None:
    poly = polygon_around(points, margin)
    assert 3 <= len(poly) <= 255
    assert _signed_area(poly) < 0  # clockwise, as QGC and ArduPilot draw them
    for e, n in points:
        assert inside_polygon(poly, e, n)
        assert distance_to_edges(poly, e, n) >= margin * (1 - 1e-9) - 1e-6


def test_a_fence_around_a_survey_holds_home_and_every_waypoint_with_the_margin() -> (
    None
):
    items = survey(5)
    fence = build_fence(HOME_POINT, items, ceiling_m=120.0, margin_m=20.0)
    frame = LocalFrame(HOME_POINT)
    enu = frame.to_enu(
        [[lat / 1e7, lon / 1e7, 488.0] for lat, lon in fence.vertices_e7]
    )
    poly = [(float(r[0]), float(r[1])) for r in enu]
    positioned = [it for it in items if it.x_e7 or it.y_e7]
    for it in positioned:
        e, n, _ = frame.to_enu([it.x_e7 / 1e7, it.y_e7 / 1e7, 488.0])
        assert inside_polygon(poly, e, n)
        assert distance_to_edges(poly, e, n) >= 19.9  # 1e-7 degree rounding
    assert inside_polygon(poly, 0.0, 0.0)
    # The fence plan: one inclusion vertex per item, param1 the count.
    plan = fence.items
    assert [it.seq for it in plan] == list(range(len(plan)))
    assert {it.command for it in plan} == {CMD_FENCE_POLYGON_VERTEX_INCLUSION}
    assert {it.param1 for it in plan} == {float(len(plan))}
    assert {(it.frame, it.mission_type, it.z_m) for it in plan} == {(0, 1, 0.0)}
    assert fence_params(fence, "ardupilot") == (
        ParamValue(name="FENCE_TYPE", value=5.0, integer=True),
        ParamValue(name="FENCE_ALT_MAX", value=120.0),
        ParamValue(name="FENCE_ACTION", value=1.0, integer=True),
        ParamValue(name="FENCE_ENABLE", value=1.0, integer=True),
    )
    assert [p.name for p in fence_params(fence, "px4")] == [
        "GF_MAX_VER_DIST",
        "GF_ACTION",
    ]


def test_a_planned_position_above_the_ceiling_has_no_fence() -> None:
    with pytest.raises(ValueError, match=r"100\.0 m above home, over the 90\.0 m"):
        build_fence(HOME_POINT, survey(2), ceiling_m=90.0)
    with pytest.raises(ValueError, match="margin"):
        build_fence(HOME_POINT, survey(2), margin_m=0.0)
    with pytest.raises(ValueError, match="vertices"):
        Fence(vertices_e7=((1, 1), (2, 2)), ceiling_m=100.0)


def test_compare_fences_names_what_ardupilot_keeps_only() -> None:
    fence = build_fence(HOME_POINT, survey(3))
    planned = fence.items
    # As ArduPilot reads a vertex back: frame 0, z 0, autocontinue 0 anyway.
    same = tuple(
        MissionItem(
            seq=it.seq,
            frame=5,
            command=it.command,
            autocontinue=1,
            param1=it.param1,
            x_e7=it.x_e7 + 1,
            y_e7=it.y_e7,
            z_m=3.0,
            mission_type=1,
        )
        for it in planned
    )
    assert compare_fences(planned, same) == []
    moved = (
        MissionItem(
            seq=0,
            frame=0,
            command=planned[0].command,
            param1=planned[0].param1,
            x_e7=planned[0].x_e7 + 50,
            y_e7=planned[0].y_e7,
            mission_type=1,
        ),
        *planned[1:],
    )
    assert compare_fences(planned, moved) == [
        f"fence seq 0: x_e7 is {planned[0].x_e7 + 50}, planned {planned[0].x_e7}"
    ]
    assert compare_fences(planned, planned[:-1]) == [
        f"{len(planned) - 1} fence items on board, {len(planned)} planned"
    ]


# -- the fence plan over the mission protocol ----------------------------------------


@pytest.mark.parametrize(("direction", "k"), [("up", 1), ("up", 3), ("down", 2)])
def test_the_fence_goes_up_and_comes_back_as_planned_through_loss(
    direction: str, k: int
) -> None:
    server = ardupilot_server()
    server.store(survey(4))
    fence = build_fence(HOME_POINT, survey(4))
    up = Upload(SYSID, mission_type=FENCE_MISSION_TYPE, items=fence.items)
    drive(up, server, drop=_drop_nth(direction, k))
    assert up.error is None
    assert up.done
    down = Download(SYSID, mission_type=FENCE_MISSION_TYPE)
    drive(down, server, drop=_drop_nth(direction, k))
    assert down.error is None
    assert compare_fences(fence.items, down.items) == []
    # Kept apart from the mission, which is as it was.
    assert server.mission() == survey(4)
    assert {it.mission_type for it in down.items} == {1}


@pytest.mark.parametrize(
    ("change", "result"),
    [
        ({"frame": 2}, mavlink2.MAV_MISSION_UNSUPPORTED_FRAME),
        ({"command": 16}, mavlink2.MAV_MISSION_UNSUPPORTED),
        ({"param1": math.nan}, mavlink2.MAV_MISSION_INVALID_PARAM1),
        ({"param1": 300.0}, mavlink2.MAV_MISSION_INVALID_PARAM1),
    ],
)
def test_the_vehicle_refuses_fence_items_ardupilot_refuses(
    change: dict[str, Any], result: int
) -> None:
    """MissionItemProtocol_Fence::convert_MISSION_ITEM_INT_to_AC_PolyFenceItem."""
    fence = build_fence(HOME_POINT, survey(2)).items
    fields = {
        name: getattr(fence[1], name)
        for name in (
            "seq",
            "frame",
            "command",
            "param1",
            "x_e7",
            "y_e7",
            "mission_type",
        )
    }
    bad = MissionItem(**{**fields, **change})
    items = (fence[0], bad, *fence[2:])
    server = ardupilot_server()
    up = Upload(SYSID, mission_type=FENCE_MISSION_TYPE, items=items)
    drive(up, server)
    assert isinstance(up.error, MissionRejectedError)
    assert up.error.result == result
    assert server.server.mission(1) == ()


# -- the fence parameters ---------------------------------------------------------


def _vehicle(autopilot: str = "ardupilot") -> SimVehicle:
    return SimVehicle(VehicleConfig(sysid=SYSID, autopilot=autopilot))  # type: ignore[arg-type]


def _answers(vehicle: SimVehicle) -> Any:
    def answer(msg: Any, now_s: float) -> list[Any]:
        return vehicle.handle(msg, now_s=now_s)

    return answer


@pytest.mark.parametrize("autopilot", ["ardupilot", "px4"])
def test_the_fence_parameters_are_set_and_read_back(autopilot: str) -> None:
    vehicle = _vehicle(autopilot)
    fence = build_fence(HOME_POINT, survey(2), ceiling_m=110.0)
    params = fence_params(fence, autopilot)
    write = ParamWrite(SYSID, params=params, firmware=autopilot)
    drive(write, None, vehicle=_answers(vehicle))
    assert write.error is None
    assert write.read_back == {p.name: p.value for p in params}
    for p in params:
        assert vehicle.params[p.name] == p.value
    read = ParamWrite(SYSID, params=params, firmware=autopilot, write=False)
    drive(read, None, vehicle=_answers(vehicle))
    assert read.error is None
    assert read.progress == (len(params), len(params))
    assert vehicle.fence is not None
    assert vehicle.fence.alt_max_m == 110.0


def test_px4_integers_go_byte_wise_in_the_float() -> None:
    vehicle = _vehicle("px4")
    sent: list[Any] = []

    def answer(msg: Any, now_s: float) -> list[Any]:
        sent.append(msg)
        return vehicle.handle(msg, now_s=now_s)

    write = ParamWrite(
        SYSID,
        params=(ParamValue(name="GF_ACTION", value=3.0, integer=True),),
        firmware="px4",
    )
    drive(write, None, vehicle=answer)
    assert write.error is None
    wire = struct.unpack("<i", struct.pack("<f", sent[0].param_value))[0]
    assert wire == 3
    assert vehicle.params["GF_ACTION"] == 3.0


def test_a_parameter_the_vehicle_keeps_otherwise_is_a_mismatch() -> None:
    vehicle = _vehicle()
    vehicle.params["FENCE_ALT_MAX"] = 50.0
    read = ParamWrite(
        SYSID,
        params=(ParamValue(name="FENCE_ALT_MAX", value=120.0),),
        write=False,
    )
    drive(read, None, vehicle=_answers(vehicle))
    assert isinstance(read.error, MissionMismatchError)
    assert str(read.error) == (
        f"sysid {SYSID} has FENCE_ALT_MAX = 50, the plan sets 120"
    )


def test_a_parameter_the_vehicle_does_not_have_times_out_naming_it() -> None:
    write = ParamWrite(
        SYSID,
        params=(ParamValue(name="NO_SUCH", value=1.0),),
        timeouts=Timeouts(ack_s=0.1, retries=2),
    )
    drive(write, None, vehicle=_answers(_vehicle()))
    assert isinstance(write.error, LinkTimeoutError)
    assert "no PARAM_VALUE for NO_SUCH after 2 retries" in str(write.error)


def test_home_is_a_mission_item_not_a_fence_item() -> None:
    """The ArduPilot home slot is the mission's only (seq 0 of type 0)."""
    box = Box(ardupilot_server().server)
    fence = build_fence(HOME_POINT, survey(1))
    drive(Upload(SYSID, mission_type=1, items=fence.items), box)
    assert box.server.mission(1)[0] != HOME
    assert box.server.mission(1)[0].seq == 0


@pytest.mark.parametrize(
    ("direction", "k"), [("up", 1), ("up", 4), ("down", 1), ("down", 3)]
)
def test_the_parameters_survive_the_loss_of_any_single_message(
    direction: str, k: int
) -> None:
    vehicle = _vehicle()
    params = fence_params(build_fence(HOME_POINT, survey(2)), "ardupilot")
    write = ParamWrite(SYSID, params=params)
    t = drive(write, None, vehicle=_answers(vehicle), drop=_drop_nth(direction, k))
    assert write.error is None
    assert write.retries_used == 1
    assert t < 2.0  # one ack_s timeout
    assert {p.name: vehicle.params[p.name] for p in params} == {
        p.name: p.value for p in params
    }


def test_the_fence_takes_the_launch_point_in_and_knows_the_headroom() -> None:
    far = GeoPoint(lat_deg=47.3972, lon_deg=8.5450, alt_m=0.0)  # ~70 m away
    fence = build_fence(HOME_POINT, survey(2), ceiling_m=101.0, also=(far,))
    frame = LocalFrame(HOME_POINT)
    enu = frame.to_enu([[a / 1e7, b / 1e7, 488.0] for a, b in fence.vertices_e7])
    poly = [(float(r[0]), float(r[1])) for r in enu]
    e, n, _ = frame.to_enu([far.lat_deg, far.lon_deg, 488.0])
    assert inside_polygon(poly, e, n)
    assert distance_to_edges(poly, e, n) >= 19.9
    assert fence.highest_m == 100.0
    assert fence.ceiling_m - fence.highest_m == pytest.approx(1.0)
