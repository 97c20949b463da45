"""The geofence end to end, in memory (tests/memory_sim.py): uploaded with
each mission by gcs.session, read back and verified, enforced by the
simulated vehicles, and a breach reported by the gcs as the fence sending the
vehicle home."""

from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

from gcs.collect import Collector
from gcs.errors import FlightFailedError, MissionMismatchError
from gcs.fence import FENCE_MISSION_TYPE, ParamValue, build_fence
from gcs.fleet_flight import FlightOptions, FlightResult, fly, report
from gcs.flight import FlightPlan
from gcs.link import Fleet, Received
from gcs.mission_client import ParamWrite, Upload, run_transfers
from gcs.session import (
    check_vehicles,
    fences_of,
    upload_missions,
    verify_missions,
)
from gcs.streams import StreamService
from sitl.mission_server import fence_stored
from tests.gcs.test_memory_link import _plan, memory_sim
from tests.memory_sim import MemorySim

pytestmark = pytest.mark.timeout(60)


@pytest.fixture(scope="module")
def plan6(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    return _plan(tmp_path_factory.mktemp("plan") / "out")


def _connected(fp: FlightPlan, sim: MemorySim) -> Fleet:
    fleet = sim.fleet(streams=StreamService(only=frozenset(fp.sysids)))
    fleet.wait_heartbeats(fp.sysids, timeout_s=10)
    check_vehicles(fleet, fp, ())
    return fleet


def test_every_vehicle_gets_its_fence_and_it_reads_back_as_planned(
    plan6: FlightPlan,
) -> None:
    fp = plan6
    sim = memory_sim(fp)
    said: list[str] = []
    with _connected(fp, sim) as fleet:
        upload_missions(fleet, fp, say=said.append)
        assert verify_missions(fleet, fp) == {s: [] for s in fp.sysids}
    fences = fences_of(fp)
    for s in fp.sysids:
        v = sim.vehicle(s)
        kept = tuple(fence_stored(it) for it in fences[s].items)
        assert v.missions.mission(FENCE_MISSION_TYPE) == kept
        assert v.params["FENCE_ENABLE"] == 1.0
        assert v.params["FENCE_TYPE"] == 5.0
        assert v.params["FENCE_ALT_MAX"] == fp.ceiling_m
        assert v.fence is not None
        assert v.fence.types == 5
        assert len(v.fence.inclusion) == 1
        # The mission itself is untouched by the fence plan.
        assert len(v.missions.mission(0)) == len(fp.missions[s].items)
    assert any(t.startswith(f"fence: {len(fp.sysids)} vehicles") for t in said)


def test_a_fence_parameter_changed_on_board_fails_the_verify(plan6: FlightPlan) -> None:
    fp = plan6
    sim = memory_sim(fp)
    with _connected(fp, sim) as fleet:
        upload_missions(fleet, fp)
        sim.vehicle(2).params["FENCE_ALT_MAX"] = 50.0
        with pytest.raises(
            MissionMismatchError, match="sysid 2 has FENCE_ALT_MAX = 50"
        ):
            verify_missions(fleet, fp)


def test_a_fence_changed_on_board_fails_the_verify(plan6: FlightPlan) -> None:
    fp = plan6
    sim = memory_sim(fp)
    with _connected(fp, sim) as fleet:
        upload_missions(fleet, fp)
        small = build_fence(fp.home, fp.missions[3].items[:1], margin_m=30.0)
        up = {3: Upload(3, mission_type=FENCE_MISSION_TYPE, items=small.items)}
        run_transfers(fleet, up)
        assert up[3].error is None
        with pytest.raises(MissionMismatchError, match=r"sysid 3: .*fence"):
            verify_missions(fleet, fp)


def _fly(fp: FlightPlan, fleet: Fleet) -> FlightResult:
    collector = Collector(waypoints=fp.waypoints, sink=lambda _s: None)

    def feed(rec: Received) -> None:
        collector.on_message(rec.sysid, rec.msg, rec.time_s, rec.time_s)

    def say(text: str) -> None:
        print(text, file=sys.stderr)

    options = FlightOptions(settle_s=2.0)
    return fly(fp, fleet, collector, options, feed=feed, say=say)


def test_a_breach_sends_the_vehicle_home_and_the_gcs_says_so(
    plan6: FlightPlan, capsys: pytest.CaptureFixture[str]
) -> None:
    """sysid 1 gets a fence of 30 m around home only (too small on purpose),
    sysid 2 a 50 m ceiling under its 100 m cruise: each leaves its fence, is
    sent home (RTL) with ArduCopter's text and lands; the gcs names the
    fence as the cause; the other vehicles fly their missions."""
    fp = plan6
    sim = memory_sim(fp)
    with _connected(fp, sim) as fleet:
        upload_missions(fleet, fp)
        tiny = build_fence(fp.home, fp.missions[1].items[:1], margin_m=30.0)
        up = {1: Upload(1, mission_type=FENCE_MISSION_TYPE, items=tiny.items)}
        low = {2: ParamWrite(2, params=(ParamValue(name="FENCE_ALT_MAX", value=50.0),))}
        run_transfers(fleet, up)
        run_transfers(fleet, low)
        assert up[1].error is None
        assert low[2].error is None
        result = _fly(fp, fleet)
    err = capsys.readouterr().err
    flights = result.flights
    assert re.match(
        r"landed: sent home by its fence at item \d+ \(Polygon fence breached\)",
        flights[1].state_text,
    ), flights[1].state_text
    assert re.match(
        r"landed: sent home by its fence at item \d+ \(Max Alt fence breached\)",
        flights[2].state_text,
    ), flights[2].state_text
    assert "sysid 1: Polygon fence breached: its fence sends it home" in err
    assert all(flights[s].ok for s in fp.sysids if s not in (1, 2))
    assert any("sysid 1: Polygon fence breached" in n for n in sim.notes)
    # Home again: each landed at its launch point.
    for s in (1, 2):
        e, n, _ = sim.vehicle(s).state.pos_enu
        assert (e * e + n * n) ** 0.5 < 1.0
    with pytest.raises(FlightFailedError) as failed:  # what `gcs fly` exits with
        report(result)
    assert sorted(failed.value.failures) == [1, 2]


def test_the_fence_is_enforced_on_px4_vehicles_too(tmp_path: Path) -> None:
    fp = _plan(tmp_path / "out", "--firmware", "px4")
    sim = memory_sim(fp)
    with _connected(fp, sim) as fleet:
        upload_missions(fleet, fp)
        assert verify_missions(fleet, fp) == {s: [] for s in fp.sysids}
    for s in fp.sysids:
        v = sim.vehicle(s)
        assert v.params["GF_ACTION"] == 3.0
        assert v.params["GF_MAX_VER_DIST"] == fp.ceiling_m
        assert v.fence is not None
        assert v.fence.action == 1


def test_a_ceiling_with_no_headroom_is_said(plan6: FlightPlan) -> None:
    fp = plan6
    highest = max(f.highest_m for f in fences_of(fp).values())
    tight = replace_ceiling(fp, highest + 1.0)
    sim = memory_sim(tight)
    said: list[str] = []
    with _connected(tight, sim) as fleet:
        upload_missions(fleet, tight, say=said.append)
    warned = [t for t in said if "warning" in t]
    assert len(warned) == 1
    assert "m of the" in warned[0]
    assert warned[0].endswith("an altitude overshoot trips the fence")


def replace_ceiling(fp: FlightPlan, ceiling_m: float) -> FlightPlan:
    """``fp`` with another ceiling (a field derived from the record)."""
    out = FlightPlan(path=fp.path, record=fp.record)
    object.__setattr__(out, "ceiling_m", ceiling_m)
    return out
