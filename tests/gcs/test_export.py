"""gcs.export and `gcs export`: every output file, read back by us and by others."""

from __future__ import annotations

import json
import math
import re
import struct
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil, mavwp

from gcs import export
from gcs.cli import main
from gcs.export import render_geojson, render_outputs
from gcs.flight import load_flight_plan
from gcs.map_png import Polyline, plan_scene, route_colour, view_limits
from planner.io import read_scenario
from planner.mission import MavAutopilot, MavCmd, MavFrame, MavType, build_missions
from planner.missionfile import parse_mission_file
from planner.planfile import dump_plan
from planner.solve import plan as solve
from planner.timing import synchronise
from planner.types import Firmware, Mission, Plan, PlanParams

ROOT = Path(__file__).resolve().parents[2]
FIRMWARES: tuple[Firmware, ...] = ("ardupilot", "px4")


@pytest.fixture(scope="module")
def small_plan() -> Plan:
    path = ROOT / "missions" / "small.csv"
    scenario = read_scenario(path.read_bytes(), source=str(path))
    return solve(scenario, PlanParams(n_uavs=6), seed=0)


@pytest.fixture(scope="module")
def outputs(small_plan: Plan) -> dict[Firmware, dict[str, bytes]]:
    return {
        "ardupilot": render_outputs(small_plan, firmware="ardupilot"),
        "px4": render_outputs(small_plan, firmware="px4", kinds=("plan", "waypoints")),
    }


def same(a: float, b: float, tol: float) -> bool:
    return (math.isnan(a) and math.isnan(b)) or abs(a - b) <= tol


def assert_same_items(got: Mission, want: Mission, *, tol: float) -> None:
    assert got.sysid == want.sysid
    assert len(got.items) == len(want.items)
    for g, w in zip(got.items, want.items, strict=True):
        assert (g.seq, g.frame, g.command, g.current, g.autocontinue) == (
            w.seq,
            w.frame,
            w.command,
            w.current,
            w.autocontinue,
        )
        assert abs(g.x_e7 - w.x_e7) / 1e7 <= 1e-7
        assert abs(g.y_e7 - w.y_e7) / 1e7 <= 1e-7
        for name in ("param1", "param2", "param3", "param4", "z_m"):
            assert same(getattr(g, name), getattr(w, name), tol), name


def test_enums_match_pymavlink() -> None:
    """planner never imports pymavlink; this is where its constants are checked."""
    m = mavutil.mavlink
    assert MavCmd.NAV_WAYPOINT == m.MAV_CMD_NAV_WAYPOINT
    assert MavCmd.NAV_TAKEOFF == m.MAV_CMD_NAV_TAKEOFF
    assert MavCmd.NAV_RETURN_TO_LAUNCH == m.MAV_CMD_NAV_RETURN_TO_LAUNCH
    assert MavFrame.GLOBAL == m.MAV_FRAME_GLOBAL
    assert MavFrame.MISSION == m.MAV_FRAME_MISSION
    assert MavFrame.GLOBAL_RELATIVE_ALT == m.MAV_FRAME_GLOBAL_RELATIVE_ALT
    assert MavAutopilot.ARDUPILOTMEGA == m.MAV_AUTOPILOT_ARDUPILOTMEGA
    assert MavAutopilot.PX4 == m.MAV_AUTOPILOT_PX4
    assert MavType.QUADROTOR == m.MAV_TYPE_QUADROTOR


def test_all_files_are_rendered(outputs: dict[Firmware, dict[str, bytes]]) -> None:
    vehicles = [f"vehicle-{i}.{x}" for i in range(1, 7) for x in ("plan", "waypoints")]
    files = outputs["ardupilot"]
    assert sorted(files) == sorted(
        [*vehicles, "routes.geojson", "map.png", "report.md"]
    )
    assert all(isinstance(v, bytes) and v for v in files.values())
    assert sorted(outputs["px4"]) == sorted(vehicles)


@pytest.mark.parametrize("firmware", FIRMWARES)
@pytest.mark.parametrize("ext", ["plan", "waypoints"])
def test_round_trip_plan_export_import(
    small_plan: Plan,
    outputs: dict[Firmware, dict[str, bytes]],
    firmware: Firmware,
    ext: str,
) -> None:
    """plan -> export -> import gives the same items within 1e-7 deg."""
    for want in build_missions(small_plan, firmware=firmware):
        name = f"vehicle-{want.sysid}.{ext}"
        parsed = parse_mission_file(outputs[firmware][name].decode(), source=name)
        assert parsed.home is not None
        assert abs(parsed.home.lat_deg - small_plan.scenario.home.lat_deg) <= 1e-7
        assert parsed.notes == ()
        got = parsed.to_mission(sysid=want.sysid, firmware=firmware)
        assert_same_items(got, want, tol=1e-6)


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_pymavlink_loads_every_waypoints_file(
    small_plan: Plan,
    outputs: dict[Firmware, dict[str, bytes]],
    firmware: Firmware,
    tmp_path: Path,
) -> None:
    home = small_plan.scenario.home
    for want in build_missions(small_plan, firmware=firmware):
        path = tmp_path / f"vehicle-{want.sysid}.waypoints"
        path.write_bytes(outputs[firmware][path.name])
        loader = mavwp.MAVWPLoader()
        items = list(want.items) if firmware == "ardupilot" else [None, *want.items]
        assert loader.load(str(path)) == len(items)
        for seq, item in enumerate(items):
            wp = loader.wp(seq)
            assert wp.seq == seq
            if item is None:  # the PX4 file's home row
                assert (wp.frame, wp.command, wp.current) == (0, 16, 1)
                assert abs(wp.x - home.lat_deg) <= 1e-7
                assert abs(wp.z - home.alt_m) <= 1e-6
                continue
            assert (wp.frame, wp.command, wp.autocontinue) == (
                item.frame,
                item.command,
                item.autocontinue,
            )
            assert wp.current == int(seq == 0)
            for name in ("param1", "param2", "param3", "param4"):
                assert same(getattr(wp, name), getattr(item, name), 1e-6)
            assert abs(wp.x - item.x_e7 / 1e7) <= 1e-7
            assert abs(wp.y - item.y_e7 / 1e7) <= 1e-7
            assert same(wp.z, item.z_m, 1e-6)


def test_waypoints_text_rules(outputs: dict[Firmware, dict[str, bytes]]) -> None:
    for files in outputs.values():
        for name, data in files.items():
            if not name.endswith(".waypoints"):
                continue
            text = data.decode()
            assert "\r" not in text
            assert text.endswith("\n")
            header, *rows = text.splitlines()
            assert header == "QGC WPL 110"
            for n, row in enumerate(rows):
                fields = row.split("\t")
                assert len(fields) == 12
                assert fields[0] == str(n)
                if fields[2] in ("0", "3"):
                    assert re.fullmatch(r"-?\d+\.\d{8,}", fields[8])
                    assert re.fullmatch(r"-?\d+\.\d{8,}", fields[9])
            assert rows[0].split("\t")[1:4] == ["1", "0", "16"]  # home, AMSL


def test_sync_holds_reach_the_files(small_plan: Plan) -> None:
    timing = synchronise(small_plan, max_spread_s=0.0)
    files = render_outputs(small_plan, timing=timing, kinds=("plan", "report"))
    for sysid, holds in timing.holds_s.items():
        doc = json.loads(files[f"vehicle-{sysid}.plan"])
        got = [i["params"][0] for i in doc["mission"]["items"][1:-1]]
        assert got == pytest.approx(list(holds))
    report = files["report.md"].decode()
    assert "--sync to within 0 s" in report
    assert "worst δ_t 0.0 s" in report


# ---------------------------------------------------------------- GeoJSON


def _position(p: object) -> None:
    assert isinstance(p, list)
    assert len(p) in (2, 3)
    assert all(isinstance(v, int | float) and math.isfinite(v) for v in p)
    lon, lat = p[0], p[1]
    assert -180 <= lon <= 180
    assert -90 <= lat <= 90


def validate_geojson(doc: dict[str, object]) -> None:
    """RFC 7946 structure: FeatureCollection of Features with valid geometries."""
    assert doc["type"] == "FeatureCollection"
    assert "crs" not in doc  # RFC 7946 §4: always WGS84
    features = doc["features"]
    assert isinstance(features, list)
    assert features
    bbox = doc.get("bbox")
    if bbox is not None:
        assert isinstance(bbox, list)
        assert len(bbox) == 4
        assert bbox[0] <= bbox[2]
        assert bbox[1] <= bbox[3]
    for f in features:
        assert isinstance(f, dict)
        assert f["type"] == "Feature"
        assert isinstance(f["properties"], dict)
        g = f["geometry"]
        if g["type"] == "Point":
            _position(g["coordinates"])
            pts = [g["coordinates"]]
        elif g["type"] == "LineString":
            assert len(g["coordinates"]) >= 2
            for p in g["coordinates"]:
                _position(p)
            pts = g["coordinates"]
        else:
            raise AssertionError(f"unexpected geometry {g['type']}")
        if bbox is not None:
            for lon, lat, *_ in pts:
                assert bbox[0] <= lon <= bbox[2]
                assert bbox[1] <= lat <= bbox[3]


def test_geojson_structure_and_order(
    small_plan: Plan, outputs: dict[Firmware, dict[str, bytes]]
) -> None:
    doc = json.loads(outputs["ardupilot"]["routes.geojson"], parse_constant=pytest.fail)
    validate_geojson(doc)
    home = small_plan.scenario.home
    kinds = [f["properties"]["kind"] for f in doc["features"]]
    assert kinds.count("home") == 1
    assert kinds.count("target") == len(small_plan.scenario.targets)
    assert kinds.count("anchor") == 3 * len(small_plan.scenario.targets)
    assert kinds.count("route") == len(small_plan.routes)
    (h,) = [f for f in doc["features"] if f["properties"]["kind"] == "home"]
    assert h["geometry"]["coordinates"] == [home.lon_deg, home.lat_deg]  # lon, lat
    missions = {m.sysid: m for m in build_missions(small_plan, firmware="px4")}
    for f in doc["features"]:
        props = f["properties"]
        if props["kind"] == "target":
            t = small_plan.scenario.targets[props["index"]]
            lon, lat = f["geometry"]["coordinates"]
            assert (lat, lon) == pytest.approx((t.position.lat_deg, t.position.lon_deg))
        if props["kind"] != "route":
            continue
        r = small_plan.route(props["sysid"])
        assert (props["group"], props["slot"]) == (r.group, r.slot)
        assert props["energy_j"] == pytest.approx(r.energy_j, abs=1e-3)
        assert props["colour"] == props["stroke"] == route_colour(r.group)
        assert re.fullmatch(r"#[0-9a-fA-F]{6}", props["colour"])
        line = f["geometry"]["coordinates"]
        assert line[0] == line[-1] == [home.lon_deg, home.lat_deg]
        wps = missions[r.sysid].items[1:-1]
        assert len(line) == len(wps) + 2
        for (lon, lat), item in zip(line[1:-1], wps, strict=True):
            assert abs(lat - item.x_e7 / 1e7) <= 1e-7
            assert abs(lon - item.y_e7 / 1e7) <= 1e-7


def test_geojson_carries_sync_energy(small_plan: Plan) -> None:
    timing = synchronise(small_plan, max_spread_s=0.0)
    doc = json.loads(render_geojson(small_plan, timing=timing))
    for f in doc["features"]:
        if f["properties"]["kind"] == "route":
            extra = timing.extra_hover_j[f["properties"]["sysid"]]
            assert f["properties"]["sync_hover_j"] == pytest.approx(extra, abs=1e-3)


# ---------------------------------------------------------------- map


def test_png_is_produced_and_not_trivial(
    outputs: dict[Firmware, dict[str, bytes]],
) -> None:
    png = outputs["ardupilot"]["map.png"]
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    width, height = struct.unpack(">II", png[16:24])
    assert (width, height) == (1100, 800)
    assert len(png) > 30_000  # lines, markers, legend, text: not a blank canvas


def test_map_png_is_the_same_for_the_same_plan(
    small_plan: Plan, outputs: dict[Firmware, dict[str, bytes]]
) -> None:
    again = render_outputs(small_plan, kinds=("map",))["map.png"]
    assert again == outputs["ardupilot"]["map.png"]


def test_map_route_extents_match_the_plan(small_plan: Plan) -> None:
    scene = plan_scene(small_plan)
    routes = [line for line in scene.layer("routes") if isinstance(line, Polyline)]
    assert len(routes) == len(scene.layer("routes")) == len(small_plan.routes)
    for line, r in zip(routes, small_plan.routes, strict=True):
        # home -> measurement positions -> home
        assert line.points_enu[0] == line.points_enu[-1] == (0.0, 0.0)
        np.testing.assert_allclose(line.points_enu[1:-1], r.waypoints_enu[:, :2])
    pts = np.vstack(
        [np.zeros((1, 2))] + [r.waypoints_enu[:, :2] for r in small_plan.routes]
    )
    x0, x1, y0, y1 = view_limits(scene)
    assert x0 <= pts[:, 0].min()
    assert pts[:, 0].max() <= x1
    assert y0 <= pts[:, 1].min()
    assert pts[:, 1].max() <= y1
    # everything is on screen, and the routes fill most of the view
    assert (np.ptp(pts[:, 0]) / (x1 - x0)) > 0.6 or (
        np.ptp(pts[:, 1]) / (y1 - y0)
    ) > 0.6
    budget = small_plan.params.energy.budget_j
    for r in small_plan.routes:
        assert any(
            f"UAV {r.sysid} " in t and f"{100 * r.energy_j / budget:.1f} %" in t
            for t in scene.legend
        )
    # the three UAVs of a group share a colour but not a line style or marker
    for g in range(len(small_plan.tours)):
        lines = [
            line
            for line, r in zip(routes, small_plan.routes, strict=True)
            if r.group == g
        ]
        assert {line.colour for line in lines} == {route_colour(g)}
        assert len({line.dashes_pt for line in lines}) == 3
        assert len({line.marker for line in lines}) == 3


# ---------------------------------------------------------------- report


def test_report_has_table_timing_bound_and_gap(
    small_plan: Plan, outputs: dict[Firmware, dict[str, bytes]]
) -> None:
    report = outputs["ardupilot"]["report.md"].decode()
    assert report.startswith("# Mission plan\n")
    for r in small_plan.routes:
        assert re.search(rf"^\| {r.sysid} \| {r.group + 1} \|", report, re.M)
    assert "worst δ_t" in report
    assert f"{small_plan.best_lower_bound.energy_j:.1f} J" in report
    assert "gap" in report
    for t in small_plan.scenario.targets:
        assert f"| {t.name} |" in report


# ---------------------------------------------------------------- CLI


@pytest.fixture
def out_dir(small_plan: Plan, tmp_path: Path) -> Path:
    (tmp_path / "plan.json").write_text(dump_plan(small_plan), encoding="utf-8")
    return tmp_path


def test_cli_export_all(out_dir: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the PNG itself is checked above; here only that `all` writes every file
    monkeypatch.setattr(export, "render_map_png", lambda plan, timing: b"\x89PNG")
    assert main(["export", str(out_dir)]) == 0
    names = sorted(p.name for p in out_dir.iterdir())
    assert "map.png" in names
    assert "routes.geojson" in names
    assert "report.md" in names
    assert len([n for n in names if n.endswith(".plan")]) == 6
    assert not [n for n in names if n.endswith(".tmp")]


@pytest.mark.parametrize(
    ("fmt", "pattern"),
    [
        ("plan", r"vehicle-\d\.plan"),
        ("waypoints", r"vehicle-\d\.waypoints"),
        ("geojson", r"routes\.geojson"),
    ],
)
def test_cli_export_one_format(out_dir: Path, fmt: str, pattern: str) -> None:
    assert main(["export", str(out_dir), "--format", fmt, "--firmware", "px4"]) == 0
    written = {p.name for p in out_dir.iterdir()} - {"plan.json"}
    assert written
    assert all(re.fullmatch(pattern, n) for n in written)


def test_cli_export_sync(out_dir: Path) -> None:
    assert main(["export", str(out_dir), "--format", "report", "--sync"]) == 0
    assert "--sync to within 0 s" in (out_dir / "report.md").read_text()
    # the padded holds are plan.json's now, as the files show them
    assert json.loads((out_dir / "plan.json").read_text())["timing"]["synchronised"]


def test_cli_export_missing_or_bad_plan_exits_2(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert main(["export", str(tmp_path)]) == 2
    assert "plan.json: no such file" in capsys.readouterr().err
    (tmp_path / "plan.json").write_text("{\n  not json\n", encoding="utf-8")
    assert main(["export", str(tmp_path)]) == 2
    assert f"{tmp_path / 'plan.json'}:2" in capsys.readouterr().err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["plan.json"]


def test_a_failed_render_writes_nothing(
    out_dir: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    def boom(*args: object, **kwargs: object) -> bytes:
        raise RuntimeError("renderer broke")

    monkeypatch.setattr(export, "render_map_png", boom)
    with pytest.raises(RuntimeError):
        main(["export", str(out_dir)])
    assert sorted(p.name for p in out_dir.iterdir()) == ["plan.json"]


@pytest.mark.parametrize("firmware", FIRMWARES)
def test_mission_items_pack_as_mission_item_int(
    small_plan: Plan, firmware: Firmware
) -> None:
    """Every item fits MISSION_ITEM_INT on the wire and survives encode/decode."""
    from pymavlink.dialects.v20 import common

    mav = common.MAVLink(None, srcSystem=255, srcComponent=190)
    for mission in build_missions(small_plan, firmware=firmware):
        for item in mission.items:
            msg = mav.mission_item_int_encode(
                mission.sysid,
                1,
                item.seq,
                item.frame,
                item.command,
                item.current,
                item.autocontinue,
                item.param1,
                item.param2,
                item.param3,
                item.param4,
                item.x_e7,
                item.y_e7,
                item.z_m,
                item.mission_type,
            )
            back = mav.decode(bytearray(msg.pack(mav)))
            assert back.get_type() == "MISSION_ITEM_INT"
            assert (back.target_system, back.seq, back.command) == (
                mission.sysid,
                item.seq,
                item.command,
            )
            assert (back.x, back.y) == (item.x_e7, item.y_e7)
            assert same(back.param1, item.param1, 1e-6)
            assert same(back.param4, item.param4, 0.0)
            assert same(back.z, item.z_m, 1e-4)


def _plan_into(out: Path, *flags: str) -> dict[str, bytes]:
    """`gcs plan missions/small.csv` into ``out``; what it wrote, by name."""
    csv = str(ROOT / "missions" / "small.csv")
    argv = ["plan", csv, "--uavs", "6", "--method", "tdca", "--out", str(out)]
    assert main([*argv, *flags]) == 0
    return {p.name: p.read_bytes() for p in out.iterdir()}


@pytest.mark.parametrize("flags", [("--firmware", "px4"), ("--sync",)])
def test_cli_export_writes_what_plan_wrote(
    tmp_path: Path, flags: tuple[str, ...]
) -> None:
    """`gcs export` follows plan.json: its firmware (a PX4 plan gives PX4
    files, firmwareType 12, yaw NaN) and its --sync holds, byte for byte
    what `gcs plan` wrote; plan.json is left as it was."""
    planned = _plan_into(tmp_path, *flags)
    for name in planned:
        if name != "plan.json":
            (tmp_path / name).unlink()
    assert main(["export", str(tmp_path)]) == 0
    for name, data in planned.items():
        assert (tmp_path / name).read_bytes() == data, name
    doc = json.loads((tmp_path / "vehicle-1.plan").read_text())
    rows = (tmp_path / "vehicle-1.waypoints").read_text().splitlines()
    takeoff = rows[2].split("\t")  # row 0 is WPL's home row in both firmwares
    assert takeoff[3] == str(int(MavCmd.NAV_TAKEOFF))
    if "px4" in flags:
        assert doc["mission"]["firmwareType"] == MavAutopilot.PX4
        assert takeoff[7] == "nan"  # PX4: keep the current yaw
    else:
        assert doc["mission"]["firmwareType"] == MavAutopilot.ARDUPILOTMEGA
        recorded = json.loads(planned["plan.json"])["vehicles"][0]["visits"]
        holds = [i["params"][0] for i in doc["mission"]["items"][1:-1]]
        assert holds == [v["hold_s"] for v in recorded]
        assert max(holds) > min(holds)  # padded by --sync


def test_cli_export_another_firmware_rewrites_plan_json(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """An explicit --firmware that is not the plan's re-derives the missions
    and plan.json's waypoint map, so upload and fly follow the files."""
    planned = _plan_into(tmp_path, "--firmware", "px4")
    capsys.readouterr()
    same = ["export", str(tmp_path), "--firmware", "px4", "--format", "plan"]
    assert main(same) == 0
    assert "plan.json" not in capsys.readouterr().err  # same firmware: untouched
    assert main(["export", str(tmp_path), "--firmware", "ardupilot"]) == 0
    assert f"wrote {tmp_path / 'plan.json'}" in capsys.readouterr().err
    before = json.loads(planned["plan.json"])
    after = json.loads((tmp_path / "plan.json").read_text())
    assert after["missions"]["firmware"] == "ardupilot"
    assert [w["seq"] - 1 for w in after["missions"]["waypoint_map"]] == [
        w["seq"] for w in before["missions"]["waypoint_map"]
    ]
    assert {k: v for k, v in after.items() if k != "missions"} == {
        k: v for k, v in before.items() if k != "missions"
    }
    doc = json.loads((tmp_path / "vehicle-1.plan").read_text())
    assert doc["mission"]["firmwareType"] == MavAutopilot.ARDUPILOTMEGA
    assert load_flight_plan(tmp_path).firmware == "ardupilot"


def test_cli_export_refuses_to_rederive_a_flown_plan(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    planned = _plan_into(tmp_path, "--firmware", "px4")
    (tmp_path / "measurements.jsonl").write_text("")
    capsys.readouterr()
    for flags in (["--firmware", "ardupilot"], ["--sync"]):
        assert main(["export", str(tmp_path), *flags]) == 2
        err = capsys.readouterr().err
        assert "measurements.jsonl: a flight was recorded" in err
        assert "px4" in err
    for name, data in planned.items():
        assert (tmp_path / name).read_bytes() == data
    assert main(["export", str(tmp_path), "--max-spread-s", "5"]) == 2
    assert "--max-spread-s applies only with --sync" in capsys.readouterr().err
