"""gcs.map_png: what the plan and fixes maps show (the scene), and the PNG."""

from __future__ import annotations

import io
import math
import struct
import zlib
from collections.abc import Callable

import numpy as np
import pytest
from PIL import Image

from gcs.map_png import (
    ErrorInset,
    FixRow,
    MapScene,
    Markers,
    Polyline,
    fixes_scene,
    plan_scene,
    render_png,
    view_limits,
)
from planner.solve import plan as solve
from planner.types import GeoPoint, Plan, PlanParams, Scenario

# Each target's fix this far (east, north) from it, in metres; S4 not located,
# S6 located without an error estimate.
OFFSETS_M = {
    "S1": (3.0, 4.0),
    "S2": (-6.0, 8.0),
    "S3": (0.0, -2.5),
    "S5": (12.0, 0.0),
    "S6": (-1.0, -1.0),
    "S7": (0.5, 0.0),
    "S8": (0.0, 30.0),
}


@pytest.fixture(scope="module")
def small_plan(small: Scenario) -> Plan:
    return solve(small, PlanParams(n_uavs=6), seed=0)


@pytest.fixture(scope="module")
def truth(small_plan: Plan) -> dict[str, GeoPoint]:
    return {t.name: t.position for t in small_plan.scenario.targets}


@pytest.fixture(scope="module")
def fixes(small_plan: Plan) -> list[FixRow]:
    frame = small_plan.frame
    rows: list[FixRow] = []
    for t in small_plan.scenario.targets:
        if t.name not in OFFSETS_M:
            rows.append((t.name, None, math.nan))
            continue
        east, north = OFFSETS_M[t.name]
        at = frame.point_to_enu(t.position) + np.array([east, north, 0.0])
        sigma = math.nan if t.name == "S6" else 2.0 + len(rows)
        rows.append((t.name, frame.enu_to_point(at), sigma))
    return rows


def _chunks(png: bytes) -> list[bytes]:
    """The chunk types of a PNG, in order."""
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    out, at = [], 8
    while at < len(png):
        (length,) = struct.unpack(">I", png[at : at + 4])
        kind = png[at + 4 : at + 8]
        data = png[at + 8 : at + 8 + length]
        (crc,) = struct.unpack(">I", png[at + 8 + length : at + 12 + length])
        assert zlib.crc32(kind + data) == crc
        out.append(kind)
        at += 12 + length
    return out


# ---------------------------------------------------------------- plan map


def test_plan_scene_layers_and_legend(small_plan: Plan) -> None:
    scene = plan_scene(small_plan)
    assert [item.layer for item in scene.items] == [
        *(["routes"] * len(small_plan.routes)),
        "anchors",
        "targets",
        "home",
    ]
    assert scene.legend[len(small_plan.routes) :] == (
        "measurement positions",
        "targets",
        "home",
    )
    (anchors,) = scene.layer("anchors")
    np.testing.assert_allclose(
        anchors.points_enu, small_plan.anchors_enu.reshape(-1, 3)[:, :2]
    )
    (targets,) = scene.layer("targets")
    np.testing.assert_allclose(targets.points_enu, small_plan.targets_enu[:, :2])
    assert [(label.text, label.at_enu) for label in scene.labels] == [
        (t.name, p)
        for t, p in zip(small_plan.scenario.targets, targets.points_enu, strict=True)
    ]
    (home,) = scene.layer("home")
    assert home.points_enu == ((0.0, 0.0),)
    assert scene.title == (scene.title[0],)
    assert scene.title[0].startswith("8 targets, 6 UAVs in 2 groups: max energy")
    assert scene.inset is None


def test_view_fits_every_item_at_equal_scale(small_plan: Plan) -> None:
    scene = plan_scene(small_plan)
    x0, x1, y0, y1 = view_limits(scene)
    pts = np.array([p for item in scene.items for p in item.points_enu])
    assert x0 < pts[:, 0].min()
    assert pts[:, 0].max() < x1
    assert y0 < pts[:, 1].min()
    assert pts[:, 1].max() < y1
    # the axes box is 0.63 x 0.85 of 1100 x 800 px: metres per pixel agree
    assert (x1 - x0) / (0.63 * 1100) == pytest.approx((y1 - y0) / (0.85 * 800))


# ---------------------------------------------------------------- fixes map


def test_every_fix_is_drawn_once_at_its_enu_position(
    small_plan: Plan, fixes: list[FixRow], truth: dict[str, GeoPoint]
) -> None:
    scene = fixes_scene(small_plan, fixes, truth=truth)
    plain = plan_scene(small_plan)
    assert scene.items[: len(plain.items)] == plain.items  # the plan map under it
    (dots,) = scene.layer("fixes")
    assert isinstance(dots, Markers)
    frame = small_plan.frame
    want = [frame.point_to_enu(p)[:2] for _, p, _ in fixes if p is not None]
    np.testing.assert_allclose(dots.points_enu, want, atol=1e-6)
    by_target = {
        t.name: frame.point_to_enu(t.position)[:2] for t in small_plan.scenario.targets
    }
    located = [n for n, p, _ in fixes if p is not None]
    offsets = np.asarray(dots.points_enu) - np.array([by_target[n] for n in located])
    np.testing.assert_allclose(offsets, [OFFSETS_M[n] for n in located], atol=1e-3)
    assert "fixes (7/8 located)" in scene.legend


def test_truth_crosses_title_and_error_inset(
    small_plan: Plan, fixes: list[FixRow], truth: dict[str, GeoPoint]
) -> None:
    scene = fixes_scene(small_plan, fixes, truth=truth)
    (crosses,) = scene.layer("truth")
    assert isinstance(crosses, Markers)
    assert crosses.symbol == "+"
    frame = small_plan.frame
    want = [frame.point_to_enu(t.position)[:2] for t in small_plan.scenario.targets]
    np.testing.assert_allclose(crosses.points_enu, want, atol=1e-6)
    assert scene.legend[-2:] == ("fixes (7/8 located)", "true positions")
    inset = scene.inset
    assert inset is not None
    assert inset.names == tuple(OFFSETS_M)
    np.testing.assert_allclose(
        inset.error_m, [math.hypot(*OFFSETS_M[n]) for n in inset.names], atol=1e-3
    )
    assert inset.sigma_m == tuple(s for _, p, s in fixes if p is not None)
    assert inset.has_sigma
    errors = [math.hypot(*v) for v in OFFSETS_M.values()]
    assert scene.title[1] == (
        f"located 7/8: error to truth mean {sum(errors) / len(errors):.2f} m, "
        "max 30.00 m (S8)"
    )


def test_without_truth_there_are_no_crosses_and_no_inset(
    small_plan: Plan, fixes: list[FixRow], truth: dict[str, GeoPoint]
) -> None:
    scene = fixes_scene(small_plan, fixes)
    assert scene.layer("truth") == ()
    assert scene.inset is None
    assert scene.title == plan_scene(small_plan).title
    # truth for none of the located targets: crosses, but nothing to compare
    only_s4 = fixes_scene(small_plan, fixes, truth={"S4": truth["S4"]})
    (crosses,) = only_s4.layer("truth")
    assert len(crosses.points_enu) == 1
    assert only_s4.inset is None


def test_no_fix_located_keeps_the_legend_entry(small_plan: Plan) -> None:
    rows: list[FixRow] = [(t.name, None, math.nan) for t in small_plan.scenario.targets]
    scene = fixes_scene(small_plan, rows)
    (dots,) = scene.layer("fixes")
    assert dots.points_enu == ()
    assert "fixes (0/8 located)" in scene.legend
    assert render_png(scene)[:8] == b"\x89PNG\r\n\x1a\n"


def test_the_sigma_line_needs_a_positive_radius() -> None:
    assert not ErrorInset(("a", "b"), (1.0, 2.0), (math.nan, 0.0)).has_sigma
    assert ErrorInset(("a", "b"), (1.0, 2.0), (math.nan, 0.5)).has_sigma


@pytest.mark.parametrize(
    ("build", "message"),
    [
        (lambda: ErrorInset((), (), ()), "one target or more"),
        (lambda: ErrorInset(("a",), (1.0, 2.0), (1.0,)), "one each per target"),
        (lambda: Polyline("routes", None, ((0.0, 0.0),), "#000000", 1.0), "two"),
        (
            lambda: Polyline(
                "routes", None, ((0.0, 0.0), (1.0, 1.0)), "#000000", 1.0, (1.0,)
            ),
            "on/off pairs",
        ),
    ],
)
def test_malformed_scene_parts_raise(build: Callable[[], object], message: str) -> None:
    with pytest.raises(ValueError, match=message):
        build()


# ---------------------------------------------------------------- the PNG


def test_png_is_a_1100_by_800_rgb_image_without_metadata(
    small_plan: Plan, fixes: list[FixRow], truth: dict[str, GeoPoint]
) -> None:
    for scene in (plan_scene(small_plan), fixes_scene(small_plan, fixes, truth=truth)):
        png = render_png(scene)
        assert _chunks(png)[0] == b"IHDR"
        assert set(_chunks(png)) <= {b"IHDR", b"IDAT", b"IEND"}  # no tIME
        with Image.open(io.BytesIO(png)) as img:
            img.load()
            assert (img.size, img.mode) == ((1100, 800), "RGB")
            colours = img.getcolors(maxcolors=1 << 20)
        assert colours is not None
        assert len(colours) > 50  # lines, markers, text: not a blank canvas


def test_the_same_scene_gives_the_same_bytes(
    small_plan: Plan, fixes: list[FixRow], truth: dict[str, GeoPoint]
) -> None:
    scene = fixes_scene(small_plan, fixes, truth=truth)
    again = fixes_scene(small_plan, fixes, truth=truth)
    assert scene == again
    assert render_png(scene) == render_png(again)
    assert render_png(scene) != render_png(plan_scene(small_plan))


def test_an_empty_scene_still_draws() -> None:
    scene = MapScene(title=("nothing",), items=())
    with Image.open(io.BytesIO(render_png(scene))) as img:
        assert img.size == (1100, 800)
