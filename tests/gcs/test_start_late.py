"""``gcs fly --resume --start-late`` in memory: the vehicles a crashed flight
never launched fly once every vehicle that flew is down, keeping their
planned spacing among themselves; without it they fail as before."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from gcs.fleet_flight import FlightResult
from gcs.flight import FlightPlan, Phase, VehicleFlight
from gcs.link import Received
from tests.gcs import test_earlier_flights as earlier
from tests.gcs.test_memory_link import _plan, memory_sim
from tests.memory_sim import MemorySim


@pytest.fixture(scope="module")
def plan6(tmp_path_factory: pytest.TempPathFactory) -> FlightPlan:
    return _plan(tmp_path_factory.mktemp("plan") / "out")


def say(text: str) -> None:
    print(text, file=sys.stderr)


Heights = dict[int, list[tuple[float, float]]]


def fly_from(
    fp: FlightPlan,
    sim: MemorySim,
    out: Path,
    heights: Heights,
    *,
    resume: bool = False,
    start_late: bool = False,
    max_flight_s: float = 3600.0,
) -> FlightResult:
    """``gcs fly OUT`` in memory (:func:`tests.gcs.test_earlier_flights.fly_from`);
    each vehicle's height above its home goes to ``heights`` with the fleet's
    time."""

    def watch(rec: Received) -> None:
        if isinstance(rec.msg, mavlink2.MAVLink_global_position_int_message):
            heights.setdefault(rec.sysid, []).append(
                (rec.time_s, rec.msg.relative_alt / 1000.0)
            )

    return earlier.fly_from(
        fp,
        sim,
        out,
        resume=resume,
        start_late=start_late,
        max_flight_s=max_flight_s,
        settle_s=1.0,
        watch=watch,
        say=say,
    )


def airborne(heights: Heights, sysid: int) -> tuple[float, float] | None:
    """When vehicle ``sysid`` was first and last seen more than 2 m up."""
    up = [t for t, h in heights.get(sysid, []) if h > 2.0]
    return (min(up), max(up)) if up else None


def cut_during_the_takeoffs(
    fp: FlightPlan, tmp_path: Path
) -> tuple[MemorySim, Path, set[int]]:
    """A flight whose gcs stops during the staggered takeoffs: the vehicles
    that never left the ground."""
    sim = memory_sim(fp)
    out = tmp_path / "out"
    heights: Heights = {}
    fly_from(fp, sim, out, heights, max_flight_s=0.3)  # 30 s of the vehicles'
    sim.clock.advance(0.2)  # 20 s with no gcs: an armed one disarms itself
    sim.advance(sim.clock())
    never = {s for s in fp.sysids if airborne(heights, s) is None}
    assert never  # the plan staggers its takeoffs over 72 s
    assert never != set(fp.sysids)
    return sim, out, never


def test_start_late_flies_the_vehicles_that_never_took_off_after_the_others(
    plan6: FlightPlan, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim, out, never = cut_during_the_takeoffs(plan6, tmp_path)
    heights: Heights = {}
    resumed = fly_from(plan6, sim, out, heights, resume=True, start_late=True)
    err = capsys.readouterr().err
    assert all(f.ok for f in resumed.flights.values()), err
    late = {s for s, f in resumed.flights.items() if f.late}
    assert late == never
    for s in never:
        assert f"sysid {s}: never took off: it starts once every vehicle" in err
        assert f"sysid {s}: starting late: preflight" in err
        assert resumed.counts.get(s, 0) > 0  # it measured
    # the late ones left the ground after every other vehicle was down ...
    flew = [airborne(heights, s) for s in plan6.sysids if s not in never]
    last_down = max(span[1] for span in flew if span is not None)
    late_up = {s: airborne(heights, s) for s in never}
    assert all(span is not None for span in late_up.values())
    first_up = min(span[0] for span in late_up.values() if span is not None)
    assert first_up > last_down
    # ... spaced among themselves as planned (100 x: 1 s of the fleet's
    # clock is 100 of theirs; the slots are whole seconds of theirs)
    order = sorted(never, key=lambda s: plan6.takeoff_s[s])
    first = order[0]
    for s in order[1:]:
        gap_s = 100.0 * (late_up[s][0] - late_up[first][0])  # type: ignore[index]
        planned = plan6.takeoff_s[s] - plan6.takeoff_s[first]
        assert gap_s == pytest.approx(planned, abs=3.0), (s, gap_s, planned)


def test_without_start_late_they_fail_as_before(
    plan6: FlightPlan, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    sim, out, never = cut_during_the_takeoffs(plan6, tmp_path)
    resumed = fly_from(plan6, sim, out, {}, resume=True)
    for s in never:
        f = resumed.flights[s]
        assert f.phase is Phase.FAILED
        assert f.cause is not None
        assert f.cause.startswith("never took off: the earlier gcs stopped")
        assert "--resume starts no vehicle" in f.cause
        assert not f.late
    assert all(resumed.flights[s].ok for s in plan6.sysids if s not in never)


def test_a_vehicle_that_may_still_fly_keeps_the_late_ones_down() -> None:
    """Pure: sysid 2 failed with its last reports armed in the air: the late
    sysid 3 is not started, and says why; with it known down, 3 begins."""
    from gcs.fleet_flight import _start_late

    def flight(sysid: int, phase: Phase, **kw: object) -> VehicleFlight:
        f = VehicleFlight(
            sysid=sysid, firmware="ardupilot", planned_j=1.0, budget_j=2.0, n_items=3
        )
        f.phase = phase
        for k, v in kw.items():
            setattr(f, k, v)
        return f

    on_ground = int(mavlink2.MAV_LANDED_STATE_ON_GROUND)
    flights = {
        1: flight(1, Phase.LANDED),
        2: flight(2, Phase.FAILED, armed=True, landed_state=2),
        3: flight(3, Phase.RESUMING, late=True, start_late=True, slot_s=40.0),
    }
    assert _start_late(flights, 0.0)
    assert flights[3].phase is Phase.FAILED
    assert flights[3].cause == (
        "not started late: sysid 2 failed and may still be in the air"
    )
    flights[2] = flight(2, Phase.FAILED, armed=False, landed_state=on_ground)
    flights[3] = flight(3, Phase.RESUMING, late=True, start_late=True, slot_s=40.0)
    flights[4] = flight(4, Phase.RESUMING, late=True, start_late=True, slot_s=55.0)
    flights[5] = flight(5, Phase.FLYING)
    assert not _start_late(flights, 0.0)  # sysid 5 still flies
    flights[5].phase = Phase.LANDED
    assert _start_late(flights, 1.0)
    assert [flights[s].phase for s in (3, 4)] == [Phase.PREFLIGHT] * 2
    assert [flights[s].slot_s for s in (3, 4)] == [0.0, 15.0]


def test_the_live_view_says_a_late_vehicle_waits() -> None:
    f = VehicleFlight(sysid=3, firmware="px4", planned_j=1.0, budget_j=2.0, n_items=3)
    f.start(0.0, resume=True)
    assert f.state_text == "resuming"
    f.late = True
    assert f.state_text == "waits to start late"
    f.begin_late(1.0)
    assert (f.phase, f.state_text) == (Phase.PREFLIGHT, "preflight")
