"""``map.png`` and ``fixes.png``: the plan map, described, then drawn with Pillow.

Two steps, so that what a map shows can be checked without reading pixels:

- :func:`plan_scene` describes the plan map as a :class:`MapScene`, in metres
  east and north of home: each route a :class:`Polyline` (home -> measurement
  positions -> home, in its group's colour with its slot's dash pattern and
  marker, its energy in the legend), :class:`Markers` for the measurement
  positions (rings), the targets (``x``, each named by a :class:`Label`) and
  home (``*``), the title, and the corner that gets the scale bar.
  :func:`fixes_scene` is that map with each fix as a filled dot and, when the
  true positions are known (``world.json``), each true position as ``+``, a
  title line with the mean and max error to truth and an :class:`ErrorInset`:
  on a map kilometres wide a fix metres from its target sits on top of it; the
  inset is where the metres show.
- :func:`render_png` draws a scene: 1100 x 800 px, the axes from 7 % to 70 %
  of the width and 8 % to 93 % of the height (the former matplotlib figure's
  layout), equal scale on both axes with 6 % margins around everything
  drawn, grid, ticks, axis labels, the scale bar, the legend (every labelled
  item, in drawing order) right of the axes and the inset below it. Shapes
  are drawn at twice the size and scaled down (anti-aliasing).

The font is DejaVu Sans from matplotlib's installed data folder (found
without importing matplotlib) or the system's; Pillow's default font
otherwise (which has no ``δ`` or minus sign, U+2212). The PNG carries no
metadata, so equal scenes give equal bytes. Pillow is imported by
:func:`render_png` only: a scene needs none of it, and :mod:`gcs.export`,
which imports this module, is loaded by command lines that draw nothing
(``gcs plan --help``).
"""

from __future__ import annotations

import importlib.util
import io
import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace
from functools import cache
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from planner.timing import Timing, plan_timing
from planner.types import GeoPoint, Plan

if TYPE_CHECKING:
    from typing import TypeAlias

    import numpy as np
    import numpy.typing as npt
    from PIL import Image, ImageDraw, ImageFont

    _Font: TypeAlias = ImageFont.FreeTypeFont | ImageFont.ImageFont

__all__ = [
    "Corner",
    "ErrorInset",
    "FixRow",
    "Label",
    "MapScene",
    "Markers",
    "Polyline",
    "Symbol",
    "fixes_scene",
    "plan_scene",
    "render_png",
    "route_colour",
    "view_limits",
]

Point = tuple[float, float]
"""``(east, north)``: metres from home."""
Symbol = Literal["o", "s", "^", "ring", "x", "+", "*"]
"""A point's symbol: filled circle, square or triangle; ring; cross; plus; star."""
Corner = Literal["upper left", "upper right", "lower left", "lower right"]
FixRow = tuple[str, GeoPoint | None, float]
"""``(target name, fix or None, 1-sigma radius in metres or NaN)``."""

# Colour per group (Okabe-Ito first: colour-blind safe), then tab20's darker half.
_GROUP_COLOURS = (
    "#0072B2",
    "#D55E00",
    "#009E73",
    "#CC79A7",
    "#E69F00",
    "#56B4E9",
    "#000000",
    "#F0E442",
    "#1f77b4",
    "#ff7f0e",
    "#2ca02c",
    "#d62728",
    "#9467bd",
    "#8c564b",
    "#e377c2",
    "#7f7f7f",
    "#bcbd22",
    "#17becf",
)
# The three vehicles of a group share its colour; per slot, a dash pattern in
# points for the 1.6 pt route line (matplotlib's "-", "--" and ":" scaled by
# the width) and a marker.
_SLOT_STYLES: tuple[tuple[tuple[float, ...], Symbol], ...] = (
    ((), "o"),
    ((5.92, 2.56), "s"),
    ((1.6, 2.64), "^"),
)
_GREY = "#737373"  # matplotlib's "0.45"
_HOME = "#d62728"
_FIX = "#2ca02c"
_TRUTH = "#9467bd"
_BLACK = "#000000"


def route_colour(group: int) -> str:
    """The ``#rrggbb`` colour of a group's routes (map and GeoJSON agree)."""
    return _GROUP_COLOURS[group % len(_GROUP_COLOURS)]


# --------------------------------------------------------------------------- scene


@dataclass(frozen=True)
class Polyline:
    """Points joined in order, with ``marker`` on every point but the two ends.

    ``layer`` says what it is (``"routes"``), ``label`` is its legend entry
    (None: not in the legend). ``colour`` (``#rrggbb``) is drawn at ``alpha``
    over white; ``dashes_pt`` are on, off, ... lengths in points (``()``:
    solid); ``marker_pt`` is the marker's size across.
    """

    layer: str
    label: str | None
    points_enu: tuple[Point, ...]
    colour: str
    width_pt: float
    dashes_pt: tuple[float, ...] = ()
    marker: Symbol | None = None
    marker_pt: float = 0.0
    alpha: float = 1.0

    def __post_init__(self) -> None:
        if len(self.points_enu) < 2:
            raise ValueError(
                f"a polyline needs two points or more, got {len(self.points_enu)}"
            )
        if len(self.dashes_pt) % 2:
            raise ValueError(f"dashes come in on/off pairs, got {self.dashes_pt}")


@dataclass(frozen=True)
class Markers:
    """``symbol`` at each of ``points_enu`` (none: only its legend entry).

    ``size_pt`` across; rings, crosses and outlines are ``width_pt`` wide;
    ``edge`` is the outline colour of a filled symbol (None: no outline).
    """

    layer: str
    label: str | None
    points_enu: tuple[Point, ...]
    symbol: Symbol
    colour: str
    size_pt: float
    width_pt: float = 1.0
    edge: str | None = None


@dataclass(frozen=True)
class Label:
    """``text`` (``size_pt`` high) ``offset_pt`` right and up of ``at_enu``."""

    text: str
    at_enu: Point
    offset_pt: Point = (4.0, 4.0)
    size_pt: float = 7.0


@dataclass(frozen=True)
class ErrorInset:
    """Per located target with a known true position, in this order: its
    horizontal error to truth (a bar) and the 1-sigma error radius it
    reported (a line; NaN: none reported)."""

    names: tuple[str, ...]
    error_m: tuple[float, ...]
    sigma_m: tuple[float, ...]

    def __post_init__(self) -> None:
        if not self.names:
            raise ValueError("an error inset needs one target or more")
        if not len(self.names) == len(self.error_m) == len(self.sigma_m):
            raise ValueError(
                f"{len(self.names)} names, {len(self.error_m)} errors and "
                f"{len(self.sigma_m)} radii: one each per target"
            )

    @property
    def has_sigma(self) -> bool:
        """Whether the 1-sigma line is drawn: some radius is finite and positive."""
        return any(math.isfinite(s) and s > 0 for s in self.sigma_m)


@dataclass(frozen=True)
class MapScene:
    """Everything on a map.

    ``title``: its lines, above the axes. ``items`` are drawn in order (the
    first at the bottom) and their labels make the legend, in the same order,
    under ``legend_title``; ``labels`` are drawn over them. The scale bar goes
    into ``scale_bar_corner``; ``inset`` (None: none) below the legend.
    """

    title: tuple[str, ...]
    items: tuple[Polyline | Markers, ...]
    labels: tuple[Label, ...] = ()
    legend_title: str = ""
    scale_bar_corner: Corner = "lower right"
    inset: ErrorInset | None = None

    def layer(self, name: str) -> tuple[Polyline | Markers, ...]:
        """The items of layer ``name``, in drawing order."""
        return tuple(item for item in self.items if item.layer == name)

    @property
    def legend(self) -> tuple[str, ...]:
        """The legend's entries, top to bottom."""
        return tuple(item.label for item in self.items if item.label is not None)


def plan_scene(plan: Plan, *, timing: Timing | None = None) -> MapScene:
    """The plan map (``map.png``).

    Layers ``routes`` (one :class:`Polyline` per route, in ``plan.routes``
    order), ``anchors``, ``targets`` and ``home``; a :class:`Label` per target.
    ``timing``: the plan's as recorded, whose ``--sync`` hover counts in the
    legend's energies (default :func:`planner.timing.plan_timing`).
    """
    timing = plan_timing(plan) if timing is None else timing
    budget = plan.params.energy.budget_j
    items: list[Polyline | Markers] = []
    for r in plan.routes:
        dashes, marker = _SLOT_STYLES[r.slot % 3]
        energy = r.energy_j + timing.vehicle(r.sysid).extra_hover_j
        items.append(
            Polyline(
                layer="routes",
                label=f"UAV {r.sysid} (group {r.group + 1}): "
                f"{100 * energy / budget:.1f} %",
                points_enu=((0.0, 0.0), *_east_north(r.waypoints_enu), (0.0, 0.0)),
                colour=route_colour(r.group),
                width_pt=1.6,
                dashes_pt=dashes,
                marker=marker,
                marker_pt=4.0,
                alpha=0.9,
            )
        )
    targets = _east_north(plan.targets_enu)
    # Sizes are matplotlib's scatter sizes (area in pt^2) as widths in points.
    items += [
        Markers(
            layer="anchors",
            label="measurement positions",
            points_enu=_east_north(plan.anchors_enu.reshape(-1, 3)),
            symbol="ring",
            colour=_GREY,
            size_pt=math.sqrt(14.0),
            width_pt=0.8,
        ),
        Markers(
            layer="targets",
            label="targets",
            points_enu=targets,
            symbol="x",
            colour=_BLACK,
            size_pt=6.0,
            width_pt=1.5,
        ),
        Markers(
            layer="home",
            label="home",
            points_enu=((0.0, 0.0),),
            symbol="*",
            colour=_HOME,
            size_pt=math.sqrt(220.0),
        ),
    ]
    title = (
        f"{len(plan.scenario.targets)} targets, {len(plan.routes)} UAVs in "
        f"{len(plan.tours)} groups: max energy {plan.max_energy_j / 1000:.1f} kJ "
        f"({100 * plan.max_energy_j / budget:.1f} % of battery), "
        f"worst δt {timing.worst_spread_s:.0f} s"
    )
    return MapScene(
        title=(title,),
        items=tuple(items),
        labels=tuple(
            Label(t.name, p)
            for t, p in zip(plan.scenario.targets, targets, strict=True)
        ),
        legend_title="energy, % of battery",
        scale_bar_corner=_emptiest_corner(plan),
    )


def fixes_scene(
    plan: Plan,
    fixes: Sequence[FixRow],
    *,
    truth: Mapping[str, GeoPoint] | None = None,
    timing: Timing | None = None,
) -> MapScene:
    """The fixes map (``fixes.png``): :func:`plan_scene` with the fixes on it.

    Layer ``fixes``: a dot per located row of ``fixes``, in their order. With
    ``truth`` (true position by target name), layer ``truth``: a ``+`` per
    true position; and for the located targets among them, a title line with
    the mean and max horizontal error to truth and an :class:`ErrorInset`.
    """
    scene = plan_scene(plan, timing=timing)
    frame = plan.frame
    located = [
        (name, _point(frame.point_to_enu(p)), sigma)
        for name, p, sigma in fixes
        if p is not None
    ]
    items = [
        *scene.items,
        Markers(
            layer="fixes",
            label=f"fixes ({len(located)}/{len(fixes)} located)",
            points_enu=tuple(p for _, p, _ in located),
            symbol="o",
            colour=_FIX,
            size_pt=math.sqrt(22.0),
            width_pt=0.4,
            edge=_BLACK,
        ),
    ]
    title, inset = scene.title, None
    if truth:
        true = {name: _point(frame.point_to_enu(p)) for name, p in truth.items()}
        items.append(
            Markers(
                layer="truth",
                label="true positions",
                points_enu=tuple(true.values()),
                symbol="+",
                colour=_TRUTH,
                size_pt=math.sqrt(40.0),
                width_pt=1.5,
            )
        )
        errors = [
            (name, math.dist(p, true[name]), sigma)
            for name, p, sigma in located
            if name in true
        ]
        if errors:
            worst_name, worst_m, _ = max(errors, key=lambda e: e[1])
            mean_m = sum(e[1] for e in errors) / len(errors)
            title = (
                *title,
                f"located {len(located)}/{len(fixes)}: error to truth mean "
                f"{mean_m:.2f} m, max {worst_m:.2f} m ({worst_name})",
            )
            inset = ErrorInset(
                names=tuple(e[0] for e in errors),
                error_m=tuple(e[1] for e in errors),
                sigma_m=tuple(e[2] for e in errors),
            )
    return replace(scene, title=title, items=tuple(items), inset=inset)


def _point(enu: npt.NDArray[np.float64]) -> Point:
    """``(east, north)`` of a ``(3,)`` ENU point."""
    return (float(enu[0]), float(enu[1]))


def _east_north(enu: npt.NDArray[np.float64]) -> tuple[Point, ...]:
    """``(east, north)`` of each row of an ``(N, 3)`` ENU array."""
    return tuple(_point(row) for row in enu)


def _nice_length_m(span_m: float) -> float:
    """A round scale-bar length near a fifth of ``span_m``."""
    target = max(span_m / 5.0, 1.0)
    exp = 10 ** math.floor(math.log10(target))
    return float(max(m * exp for m in (1, 2, 5) if m * exp <= target))


def _emptiest_corner(plan: Plan) -> Corner:
    """The corner of the map with the fewest drawn points, for the scale bar."""
    pts = [(0.0, 0.0)] + [
        (float(x), float(y)) for r in plan.routes for x, y, _ in r.waypoints_enu
    ]
    pts += [(float(x), float(y)) for x, y, _ in plan.targets_enu]
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    x_lo, x_hi, y_lo, y_hi = min(xs), max(xs), min(ys), max(ys)
    w, h = max(x_hi - x_lo, 1.0), max(y_hi - y_lo, 1.0)

    def count(right: bool, upper: bool) -> int:
        return sum(
            1
            for x, y in pts
            if ((x - x_lo) / w > 0.7 if right else (x - x_lo) / w < 0.3)
            and ((y - y_lo) / h > 0.8 if upper else (y - y_lo) / h < 0.2)
        )

    corners: dict[Corner, int] = {
        "lower right": count(True, False),
        "lower left": count(False, False),
        "upper right": count(True, True),
        "upper left": count(False, True),
    }
    return min(corners, key=lambda c: corners[c])


# --------------------------------------------------------------------------- layout

_W, _H = 1100, 800  # pixels (the matplotlib figure's 11 x 8 in at 100 dpi)
_S = 2  # supersampling factor
_PT = 100.0 / 72.0  # pixels per point at 100 dpi
_AX = (0.07 * _W, (1 - 0.93) * _H, 0.70 * _W, (1 - 0.08) * _H)  # left top right bottom
_INSET = (0.745 * _W, (1 - 0.34) * _H, 0.98 * _W, (1 - 0.08) * _H)
_MARGIN = 0.06
_GRID = (225, 225, 225)
_BLACK_RGB = (0, 0, 0)
RGB = tuple[int, int, int]


def view_limits(scene: MapScene) -> tuple[float, float, float, float]:
    """``(west, east, south, north)``: the axes' edges in metres.

    Every item's points with 6 % margins, the short side widened so that a
    metre east is as long as a metre north on the page.
    """
    pts = [p for item in scene.items for p in item.points_enu] or [(0.0, 0.0)]
    xs, ys = [p[0] for p in pts], [p[1] for p in pts]
    x0, x1, y0, y1 = min(xs), max(xs), min(ys), max(ys)
    dx, dy = max(x1 - x0, 1.0), max(y1 - y0, 1.0)
    x0, x1 = x0 - _MARGIN * dx, x1 + _MARGIN * dx
    y0, y1 = y0 - _MARGIN * dy, y1 + _MARGIN * dy
    left, top, right, bottom = _AX
    m_per_px = max((x1 - x0) / (right - left), (y1 - y0) / (bottom - top))
    cx, cy = (x0 + x1) / 2, (y0 + y1) / 2
    half_w, half_h = m_per_px * (right - left) / 2, m_per_px * (bottom - top) / 2
    return (cx - half_w, cx + half_w, cy - half_h, cy + half_h)


def render_png(scene: MapScene) -> bytes:
    """The PNG of ``scene``: 1100 x 800 px RGB, no metadata (no timestamp)."""
    from PIL import Image, ImageDraw

    view = _View(*view_limits(scene))
    img = Image.new("RGB", (_W * _S, _H * _S), "white")
    d = ImageDraw.Draw(img)
    view.draw_grid(d)
    for item in scene.items:
        if isinstance(item, Polyline):
            colour = _rgb(item.colour, item.alpha)
            px = [view.px(p) for p in item.points_enu]
            _polyline(d, px, colour, item.width_pt * _PT, item.dashes_pt)
            if item.marker is not None:
                for p in px[1:-1]:
                    _symbol(d, item.marker, p, item.marker_pt * _PT, colour)
        else:
            for p in item.points_enu:
                _draw_markers(d, item, view.px(p), item.size_pt)
    for label in scene.labels:
        x, y = view.px(label.at_enu)
        at = (x + label.offset_pt[0] * _PT, y - label.offset_pt[1] * _PT)
        _text(d, at, label.text, _font(label.size_pt), "ls")
    view.draw_frame(d, img)
    _draw_title(d, scene.title)
    view.draw_scale_bar(d, scene.scale_bar_corner)
    _draw_legend(d, scene)
    if scene.inset is not None:
        _draw_inset(d, img, scene.inset)
    out = img.reduce(_S)  # box filter: the mean of each 2 x 2 block
    buf = io.BytesIO()
    out.save(buf, format="PNG", compress_level=3)  # 6 is 50 ms slower, 1 % smaller
    return buf.getvalue()


class _View:
    """Map metres -> pixels in the axes box, with matplotlib-like ticks."""

    def __init__(self, x0: float, x1: float, y0: float, y1: float) -> None:
        self.x0, self.x1, self.y0, self.y1 = x0, x1, y0, y1

    def px(self, p: Point) -> Point:
        left, top, right, bottom = _AX
        return (
            left + (p[0] - self.x0) / (self.x1 - self.x0) * (right - left),
            bottom - (p[1] - self.y0) / (self.y1 - self.y0) * (bottom - top),
        )

    def draw_grid(self, d: ImageDraw.ImageDraw) -> None:
        left, top, right, bottom = _AX
        for x in _ticks(self.x0, self.x1):
            px = self.px((x, 0.0))[0]
            _line(d, [(px, top), (px, bottom)], _GRID, 0.4 * _PT)
        for y in _ticks(self.y0, self.y1):
            py = self.px((0.0, y))[1]
            _line(d, [(left, py), (right, py)], _GRID, 0.4 * _PT)

    def draw_frame(self, d: ImageDraw.ImageDraw, img: Image.Image) -> None:
        left, top, right, bottom = _AX
        font = _font(10.0)
        corners = [(left, top), (right, top), (right, bottom), (left, bottom)]
        _line(d, [*corners, (left, top)], _BLACK_RGB, 0.8 * _PT)
        tick, pad = 3.5 * _PT, 3.5 * _PT
        for x in _ticks(self.x0, self.x1):
            px = self.px((x, 0.0))[0]
            _line(d, [(px, bottom), (px, bottom + tick)], _BLACK_RGB, 0.8 * _PT)
            _text(d, (px, bottom + tick + pad), _tick_label(x), font, "mt")
        widest = 0.0
        for y in _ticks(self.y0, self.y1):
            py = self.px((0.0, y))[1]
            _line(d, [(left - tick, py), (left, py)], _BLACK_RGB, 0.8 * _PT)
            _text(d, (left - tick - pad, py), _tick_label(y), font, "rm")
            widest = max(widest, _text_size(_tick_label(y), font)[0])
        digits_h = _text_size("0123456789", font)[1]
        label_at = bottom + tick + pad + digits_h + 4 * _PT  # labelpad 4 pt
        _text(d, ((left + right) / 2, label_at), "east of home (m)", font, "mt")
        label = "north of home (m)"
        half = _text_size(label, font)[1] / 2
        _vertical_text(
            img,
            (left - tick - pad - widest - 4 * _PT - half, (top + bottom) / 2),
            label,
            10.0,
        )

    def draw_scale_bar(self, d: ImageDraw.ImageDraw, corner: Corner) -> None:
        left, top, right, bottom = _AX
        bar_m = _nice_length_m(self.x1 - self.x0)
        bar_px = bar_m / (self.x1 - self.x0) * (right - left)
        bar_h = (right - left) / 300.0
        font = _font(10.0)
        label = f"{bar_m:g} m"
        tw, th = _text_size(label, font)
        pad = 0.6 * 10 * _PT
        box_w = max(bar_px, tw) + 2 * pad
        box_h = bar_h + 4 * _PT + th + 2 * pad
        inset = 0.1 * 10 * _PT
        bx = right - inset - box_w if "right" in corner else left + inset
        by = top + inset if "upper" in corner else bottom - inset - box_h
        d.rectangle(
            _scaled((bx, by, bx + box_w, by + box_h)),
            fill="white",
            outline=_BLACK_RGB,
            width=max(1, round(0.8 * _PT * _S)),
        )
        cx = bx + box_w / 2
        d.rectangle(
            _scaled((cx - bar_px / 2, by + pad, cx + bar_px / 2, by + pad + bar_h)),
            fill=_BLACK_RGB,
        )
        _text(d, (cx, by + pad + bar_h + 4 * _PT), label, font, "mt")


def _ticks(lo: float, hi: float, nbins: int = 9) -> list[float]:
    """matplotlib's MaxNLocator(steps=[1, 2, 2.5, 5, 10]) ticks within [lo, hi]."""
    raw = (hi - lo) / nbins
    scale = 10.0 ** math.floor(math.log10(raw))
    step = next(s * scale for s in (1.0, 2.0, 2.5, 5.0, 10.0) if s * scale >= raw)
    first = math.ceil(lo / step - 1e-9)
    return [k * step for k in range(first, math.floor(hi / step + 1e-9) + 1)]


def _tick_label(v: float) -> str:
    text = f"{v:.0f}" if abs(v - round(v)) < 1e-9 else f"{v:g}"
    return text.replace("-", "\u2212") if v < 0 else text.lstrip("-")


def _draw_title(d: ImageDraw.ImageDraw, lines: Sequence[str]) -> None:
    """Centred above the axes, the last line 6 pt above them."""
    left, top, right, _bottom = _AX
    font = _font(10.0)
    step = 1.2 * 10.0 * _PT
    for k, line in enumerate(reversed(lines)):
        _text(d, ((left + right) / 2, top - 6 * _PT - k * step), line, font, "md")


def _draw_legend(d: ImageDraw.ImageDraw, scene: MapScene) -> None:
    """Right of the axes: every labelled item, in drawing order."""
    left, top, right, _bottom = _AX
    em = 8.0 * _PT
    font = _font(8.0)
    x = right + 0.01 * (right - left) + 0.4 * em
    y = top + 0.4 * em
    handle = 2.0 * em
    entries = [item for item in scene.items if item.label is not None]
    widths = [_text_size(item.label or "", font)[0] for item in entries]
    inner = handle + 0.8 * em + max(widths, default=0.0)
    if scene.legend_title:
        _text(d, (x + inner / 2, y), scene.legend_title, font, "mt")
        y += _text_size("Ag", font)[1] + 0.5 * em
    row_h = 0.7 * em * 1.35 + 0.5 * em
    for item in entries:
        mid = y + row_h / 2 - 0.25 * em
        centre = (x + handle / 2, mid)
        if isinstance(item, Polyline):
            colour = _rgb(item.colour, item.alpha)
            ends = [(x, mid), (x + handle, mid)]
            _polyline(d, ends, colour, item.width_pt * _PT, item.dashes_pt)
            if item.marker is not None:
                _symbol(d, item.marker, centre, item.marker_pt * _PT, colour)
        else:
            _draw_markers(d, item, centre, min(item.size_pt, 10.0))
        _text(d, (x + handle + 0.8 * em, mid), item.label or "", font, "lm")
        y += row_h


def _draw_inset(d: ImageDraw.ImageDraw, img: Image.Image, inset: ErrorInset) -> None:
    """Bars of the error per target, the 1-sigma radii as a line over them."""
    left, top, right, bottom = _INSET
    n = len(inset.error_m)
    radii = [s for s in inset.sigma_m if math.isfinite(s)] if inset.has_sigma else []
    y_max = 1.05 * max([*inset.error_m, *radii])
    y_max = y_max if y_max > 0 else 1.0
    x0, x1 = -0.6, n - 0.4  # bars 0.8 wide at 0 .. n-1, matplotlib's margins

    def px(i: float, v: float) -> Point:
        return (
            left + (i - x0) / (x1 - x0) * (right - left),
            bottom - v / y_max * (bottom - top),
        )

    d.rectangle(_scaled((left, top, right, bottom)), fill="white")
    green = _rgb(_FIX)
    for i, e in enumerate(inset.error_m):
        (ax, ay), (bx, by) = px(i - 0.4, e), px(i + 0.4, 0.0)
        d.rectangle(_scaled((ax, ay, bx, by)), fill=green)
    if inset.has_sigma:  # a line through the known radii, broken where unknown
        runs: list[list[Point]] = [[]]
        for i, s in enumerate(inset.sigma_m):
            if math.isfinite(s):
                runs[-1].append(px(i, s))
            elif runs[-1]:
                runs.append([])
        for run in runs:
            if len(run) > 1:
                _line(d, run, _BLACK_RGB, 0.8 * _PT)
    corners = [(left, top), (right, top), (right, bottom), (left, bottom)]
    _line(d, [*corners, (left, top)], _BLACK_RGB, 0.8 * _PT)
    small, label_font = _font(6.0), _font(7.0)
    tick, pad = 3.5 * _PT, 3.5 * _PT
    widest = 0.0
    for v in _ticks(0.0, y_max, nbins=5):
        py = px(0.0, v)[1]
        _line(d, [(left - tick, py), (left, py)], _BLACK_RGB, 0.8 * _PT)
        _text(d, (left - tick - pad, py), _tick_label(v), small, "rm")
        widest = max(widest, _text_size(_tick_label(v), small)[0])
    slot = (right - left) / (x1 - x0)
    names_fit = max(_text_size(name, small)[0] for name in inset.names) < 0.95 * slot
    below = bottom + pad
    if names_fit:
        for i, name in enumerate(inset.names):
            _text(d, (px(i, 0.0)[0], below), name, small, "mt")
        below += _text_size("Ag", small)[1] + 2 * _PT
    _text(d, ((left + right) / 2, below), "target", label_font, "mt")
    ylabel = "horizontal error (m)"
    half = _text_size(ylabel, label_font)[1] / 2
    _vertical_text(
        img,
        (left - tick - pad - widest - 4 * _PT - half, (top + bottom) / 2),
        ylabel,
        7.0,
    )
    # legend above the box: a bar swatch for the errors, a line for the radii
    mid, x = top - 6 * _PT, left
    d.rectangle(_scaled((x, mid - 3 * _PT, x + 10 * _PT, mid + 3 * _PT)), fill=green)
    _text(d, (x + 14 * _PT, mid), "error", small, "lm")
    if inset.has_sigma:
        x += 14 * _PT + _text_size("error", small)[0] + 10 * _PT
        _line(d, [(x, mid), (x + 10 * _PT, mid)], _BLACK_RGB, 0.8 * _PT)
        _text(d, (x + 14 * _PT, mid), "1-sigma estimate", small, "lm")


# --------------------------------------------------------------------------- shapes
# Coordinates are final pixels; drawing is at _S times that.


def _scaled(box: tuple[float, float, float, float]) -> tuple[float, ...]:
    return tuple(v * _S for v in box)


def _rgb(hex_colour: str, alpha: float = 1.0) -> RGB:
    """``#rrggbb`` at ``alpha`` over white."""
    h = hex_colour.lstrip("#")
    r, g, b = (
        round(alpha * int(h[k : k + 2], 16) + (1 - alpha) * 255) for k in (0, 2, 4)
    )
    return (r, g, b)


def _line(
    d: ImageDraw.ImageDraw, pts: Sequence[Point], colour: RGB, width: float
) -> None:
    d.line(
        [(x * _S, y * _S) for x, y in pts],
        fill=colour,
        width=max(1, round(width * _S)),
        joint="curve",
    )


def _polyline(
    d: ImageDraw.ImageDraw,
    pts: Sequence[Point],
    colour: RGB,
    width: float,
    dashes_pt: Sequence[float],
) -> None:
    """A solid or dashed polyline; the dash pattern runs on across vertices."""
    if not dashes_pt:
        _line(d, pts, colour, width)
        return
    pattern = [v * _PT for v in dashes_pt]
    k, left, on = 0, pattern[0], True
    for (ax, ay), (bx, by) in itertools.pairwise(pts):
        seg = math.hypot(bx - ax, by - ay)
        pos = 0.0
        while pos < seg:
            step = min(left, seg - pos)
            if on:
                t0, t1 = pos / seg, (pos + step) / seg
                _line(
                    d,
                    [
                        (ax + (bx - ax) * t0, ay + (by - ay) * t0),
                        (ax + (bx - ax) * t1, ay + (by - ay) * t1),
                    ],
                    colour,
                    width,
                )
            pos += step
            left -= step
            if left <= 1e-9:
                k = (k + 1) % len(pattern)
                left, on = pattern[k], not on


def _draw_markers(
    d: ImageDraw.ImageDraw, item: Markers, p: Point, size_pt: float
) -> None:
    edge = None if item.edge is None else _rgb(item.edge)
    colour = _rgb(item.colour)
    _symbol(d, item.symbol, p, size_pt * _PT, colour, item.width_pt * _PT, edge)


def _symbol(
    d: ImageDraw.ImageDraw,
    kind: Symbol,
    p: Point,
    size: float,
    colour: RGB,
    width: float = 1.0,
    edge: RGB | None = None,
) -> None:
    """``kind`` centred on ``p``, ``size`` pixels across."""
    x, y, r = p[0] * _S, p[1] * _S, size * _S / 2
    w = max(1, round(width * _S))
    h = size / 2
    if kind == "o":
        d.ellipse((x - r, y - r, x + r, y + r), fill=colour, outline=edge, width=w)
    elif kind == "s":
        q = r * 0.9
        d.rectangle((x - q, y - q, x + q, y + q), fill=colour, outline=edge, width=w)
    elif kind == "^":
        tri = [(x, y - r), (x + r, y + r * 0.8), (x - r, y + r * 0.8)]
        d.polygon(tri, fill=colour, outline=edge, width=w)
    elif kind == "ring":
        d.ellipse((x - r, y - r, x + r, y + r), outline=colour, width=w)
    elif kind == "x":
        _line(d, [(p[0] - h, p[1] - h), (p[0] + h, p[1] + h)], colour, width)
        _line(d, [(p[0] - h, p[1] + h), (p[0] + h, p[1] - h)], colour, width)
    elif kind == "+":
        _line(d, [(p[0] - h, p[1]), (p[0] + h, p[1])], colour, width)
        _line(d, [(p[0], p[1] - h), (p[0], p[1] + h)], colour, width)
    else:  # "*": a five-pointed star
        star = []
        for k in range(10):  # tips and notches, counter-clockwise from the top
            radius, angle = (r if k % 2 == 0 else r * 0.381966), math.pi * (0.5 + k / 5)
            star.append((x + radius * math.cos(angle), y - radius * math.sin(angle)))
        d.polygon(star, fill=colour)


# --------------------------------------------------------------------------- text


@cache
def _font(size_pt: float) -> _Font:
    """DejaVu Sans at ``size_pt`` (at the supersampled scale)."""
    from PIL import ImageFont

    px = round(size_pt * _PT * _S)
    path = _dejavu_sans()
    if path is not None:
        return ImageFont.truetype(str(path), px)
    return ImageFont.load_default(px)


def _dejavu_sans() -> Path | None:
    """matplotlib's copy of DejaVu Sans (found, not imported), else the
    system's (Debian's path), else None."""
    spec = importlib.util.find_spec("matplotlib")
    bases = (spec.submodule_search_locations or []) if spec else []
    candidates = [
        Path(b) / "mpl-data" / "fonts" / "ttf" / "DejaVuSans.ttf" for b in bases
    ]
    candidates.append(Path("/usr/share/fonts/truetype/dejavu/DejaVuSans.ttf"))
    return next((path for path in candidates if path.is_file()), None)


def _text_size(text: str, font: _Font) -> tuple[float, float]:
    x0, y0, x1, y1 = font.getbbox(text)
    return (x1 - x0) / _S, (y1 - y0) / _S


def _text(
    d: ImageDraw.ImageDraw, p: Point, text: str, font: _Font, anchor: str
) -> None:
    d.text((p[0] * _S, p[1] * _S), text, fill=_BLACK_RGB, font=font, anchor=anchor)


def _vertical_text(img: Image.Image, p: Point, text: str, size_pt: float) -> None:
    """``text`` turned 90 degrees counter-clockwise, centred on ``p``."""
    from PIL import Image, ImageDraw

    font = _font(size_pt)
    x0, y0, x1, y1 = font.getbbox(text)
    label = Image.new("L", (int(x1 - x0) + 4, int(y1 - y0) + 4), 0)
    ImageDraw.Draw(label).text((2 - x0, 2 - y0), text, fill=255, font=font)
    turned = label.transpose(Image.Transpose.ROTATE_90)
    w, h = turned.size
    black = Image.new("RGB", turned.size, _BLACK_RGB)
    img.paste(black, (round(p[0] * _S - w / 2), round(p[1] * _S - h / 2)), turned)
