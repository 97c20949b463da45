"""The measurement geometry that meets an accuracy at the least energy (``gcs plan
--accuracy-m``).

A geometry is an anchor radius ``r``, a flight altitude ``h`` and a hover time
``t`` (:class:`Geometry`). For each candidate of a modest grid
(:class:`GeometryGrid`) every target's predicted 1-sigma error is its
Cramér-Rao bound (:func:`planner.crlb.crlb`, the radio model the caller
gives), and :func:`choose_geometry` keeps the candidates whose worst target
meets the accuracy ``A`` and picks the one of least max energy
(:class:`EnergyProxy`); or, when none does, names the targets that cannot and
what each could reach at best (:class:`AccuracyShortfall`).

The physics the bound holds (so the chooser need not know it):

- the slant range ``sqrt(r² + h²)`` (target on the ground) weakens the
  range-difference signal; a radius small beside the altitude leaves the
  three hovers seeing the target from nearly one direction. The horizontal
  sensitivity goes as ``r / (r² + h²)``, so the best radius is near the
  altitude, and a lower altitude is better for both accuracy and climb;
- a longer hover averages the fading down but not the correlated shadowing
  (one draw per place, shared by the hover's samples) nor the beacon's P0
  and exponent offsets, so its gain stops once those dominate;
- targets with given anchors gain only from the hover time and the altitude.

Which error is predicted, per target: its **own three hovers** only (what it
is sure to get; ``gcs plan`` prints a bound that also counts the other
targets' hovers in hearing range, which can only be smaller), each hover at
the height the separation measures give its vehicle (:class:`Layers`: the
three vehicles of a group fly on different cruise layers, measurements
included, so a target is measured from up to three heights; which group
measures it is not known before planning, so every group's layers are
checked, and the plain ``--altitude`` triangle too). An equilateral triangle
centred on the target gives the same bound at every orientation and for
every assignment of the three heights to its corners (its symmetries map any
one to any other), so one triangle per height triple is enough; given
anchors are checked under every assignment.

Energy (:class:`EnergyProxy`): a reference plan's routes (same targets per
vehicle, same order, same triangle orientations) re-priced at the candidate
geometry: e_mo times the closed tour with every planner-placed position moved
radially to the new radius, plus e_p scaled by ``t / hover_s`` per
measurement (the hover power stays the same, as ``gcs refine`` charges it),
plus the climb and descent to the vehicle's layer at the separation's rate
(:func:`planner.separation.climb_j_per_m`); tours from home, as eq. 5 (the
launch points a few metres off and the landing's loiter are alike for every
candidate). It is exact for that allocation; the final plan, made for the
chosen geometry with the user's method, is another (``fair`` starts from
``tdca`` and lowers it). It grows with ``t`` for every vehicle, so for each
``(r, h)`` only the shortest hover that meets ``A`` is a candidate. Pure: no
I/O, no clock.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from planner.anchors import circle_anchors
from planner.crlb import (
    PAYLOAD_RSSI_HZ,
    RadioModel,
    crlb,
    crlb_many,
    hover_samples,
    mean_rssi_dbm,
)
from planner.energy import closed_tour_length_m
from planner.errors import InvalidScenarioError
from planner.separation import CEILING_HEADROOM_M
from planner.types import FloatArray, Plan, readonly

__all__ = [
    "ALTITUDE_STEP_M",
    "DEFAULT_HOVERS_S",
    "DEFAULT_MIN_ALTITUDE_M",
    "DEFAULT_RADII_M",
    "AccuracyChoice",
    "AccuracyShortfall",
    "AccuracyTarget",
    "EnergyProxy",
    "Geometry",
    "GeometryGrid",
    "Layers",
    "TargetShortfall",
    "choose_geometry",
    "errors_m",
    "hover_samples",
    "target_error_m",
]

DEFAULT_RADII_M = (10.0, 15.0, 20.0, 25.0, 30.0, 40.0, 50.0, 60.0, 70.0, 80.0,
                   90.0, 100.0, 120.0, 150.0, 200.0, 250.0, 300.0)  # fmt: skip
"""Anchor radii a search tries when ``--anchor-radius`` is not given (m)."""
DEFAULT_HOVERS_S = (1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 8.0, 10.0, 12.0, 15.0, 20.0, 30.0)
"""Hover times a search tries when ``--hover-s`` is not given (s)."""
ALTITUDE_STEP_M = 10.0
"""Altitudes a search tries: every multiple of this between the limits, and both limits."""
DEFAULT_MIN_ALTITUDE_M = 30.0
"""The lowest altitude a search may choose when the operator sets none (m
above home): clear of trees and most buildings. The planner knows no
obstacles; ``--min-altitude-m`` raises it where they are taller."""


@dataclass(frozen=True, slots=True, kw_only=True)
class Geometry:
    """One candidate: ``anchor_radius_m``, ``altitude_m`` (above home), ``hover_s``."""

    anchor_radius_m: float
    altitude_m: float
    hover_s: float

    def __post_init__(self) -> None:
        for name in ("anchor_radius_m", "altitude_m", "hover_s"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise InvalidScenarioError(f"{name} must be > 0, got {value!r}")

    @property
    def flags(self) -> str:
        """The ``gcs plan`` flags that give this geometry (10 digits: exact
        for the grid's values)."""
        return (
            f"--anchor-radius {self.anchor_radius_m:.10g} --altitude "
            f"{self.altitude_m:.10g} --hover-s {self.hover_s:.10g}"
        )


def _increasing(name: str, values: tuple[float, ...]) -> None:
    if not values:
        raise InvalidScenarioError(f"{name}: no candidates")
    if any(not math.isfinite(v) or v <= 0 for v in values):
        raise InvalidScenarioError(f"{name} must all be > 0, got {values!r}")
    if any(b <= a for a, b in itertools.pairwise(values)):
        raise InvalidScenarioError(f"{name} must be strictly increasing")


@dataclass(frozen=True, slots=True, kw_only=True)
class GeometryGrid:
    """The candidates: every ``(radius, altitude, hover)`` of the three axes,
    each strictly increasing and > 0 (a single value fixes that axis)."""

    radii_m: tuple[float, ...]
    altitudes_m: tuple[float, ...]
    hovers_s: tuple[float, ...]

    def __post_init__(self) -> None:
        _increasing("radii_m", self.radii_m)
        _increasing("altitudes_m", self.altitudes_m)
        _increasing("hovers_s", self.hovers_s)

    @classmethod
    def around(
        cls,
        *,
        radius_m: float | None,
        altitude_m: float | None,
        hover_s: float | None,
        min_altitude_m: float,
        max_altitude_m: float,
        base: Geometry,
    ) -> GeometryGrid:
        """The default grid; an axis given (not None) is fixed at that value.

        Radii :data:`DEFAULT_RADII_M`, hovers :data:`DEFAULT_HOVERS_S`, both with
        ``base``'s value added; altitudes every :data:`ALTITUDE_STEP_M` from
        ``min_altitude_m`` to ``max_altitude_m``, both included, with
        ``base``'s when it lies between them.

        Raises
        ------
        InvalidScenarioError
            The altitude is searched and ``min_altitude_m`` is above
            ``max_altitude_m`` (or either is <= 0).
        """
        if altitude_m is not None:
            alts: set[float] = {altitude_m}
        else:
            if not (0 < min_altitude_m <= max_altitude_m) or not math.isfinite(
                max_altitude_m
            ):
                raise InvalidScenarioError(
                    f"no altitude to choose: the lowest allowed is {min_altitude_m:g} "
                    f"m and the highest {max_altitude_m:g} m (the ceiling, less its "
                    "headroom and the highest launch point)"
                )
            lo = math.ceil(min_altitude_m / ALTITUDE_STEP_M - 1e-9)
            hi = math.floor(max_altitude_m / ALTITUDE_STEP_M + 1e-9)
            alts = {ALTITUDE_STEP_M * k for k in range(lo, hi + 1)}
            alts |= {min_altitude_m, max_altitude_m}
            if min_altitude_m <= base.altitude_m <= max_altitude_m:
                alts.add(base.altitude_m)
        radii = (
            {radius_m}
            if radius_m is not None
            else {*DEFAULT_RADII_M, base.anchor_radius_m}
        )
        hovers = {hover_s} if hover_s is not None else {*DEFAULT_HOVERS_S, base.hover_s}
        return cls(
            radii_m=tuple(sorted(radii)),
            altitudes_m=tuple(sorted(alts)),
            hovers_s=tuple(sorted(hovers)),
        )

    def __len__(self) -> int:
        return len(self.radii_m) * len(self.altitudes_m) * len(self.hovers_s)


@dataclass(frozen=True, slots=True, kw_only=True)
class Layers:
    """The cruise layers of :func:`planner.separation.layer_altitudes_m`, as a
    function of the altitude: vehicle ``sysid`` (1..``n_uavs``, group
    ``(sysid - 1) // 3``) flies, measurements included, at ``altitude +
    min_separation_m * ((sysid - 1) mod K)`` above its launch point, ``K`` the
    layers that fit :data:`~planner.separation.CEILING_HEADROOM_M` under
    ``ceiling_m``. ``launch_heights_m``: sysid -> launch point above home
    (missing: 0, the launch grid's)."""

    n_uavs: int
    min_separation_m: float
    ceiling_m: float
    launch_heights_m: Mapping[int, float] = field(
        default_factory=lambda: MappingProxyType({})
    )

    def __post_init__(self) -> None:
        if self.n_uavs < 3 or self.n_uavs % 3:
            raise InvalidScenarioError(f"n_uavs {self.n_uavs} is not a multiple of 3")
        for name in ("min_separation_m", "ceiling_m"):
            value = getattr(self, name)
            if not math.isfinite(value) or value <= 0:
                raise InvalidScenarioError(f"{name} must be > 0, got {value!r}")
        object.__setattr__(
            self, "launch_heights_m", MappingProxyType(dict(self.launch_heights_m))
        )

    def ground_m(self, sysid: int) -> float:
        return float(self.launch_heights_m.get(sysid, 0.0))

    @property
    def max_altitude_m(self) -> float:
        """The highest altitude (above home) every vehicle's lowest layer fits under."""
        top = max(self.ground_m(s) for s in range(1, self.n_uavs + 1))
        return self.ceiling_m - CEILING_HEADROOM_M - top

    def altitudes_m(self, altitude_m: float) -> dict[int, float]:
        """``sysid -> cruise altitude above its launch point`` at ``altitude_m``."""
        out = {}
        for s in range(1, self.n_uavs + 1):
            room = self.ceiling_m - CEILING_HEADROOM_M - self.ground_m(s) - altitude_m
            k = max(math.floor(room / self.min_separation_m + 1e-9), 0) + 1
            out[s] = altitude_m + self.min_separation_m * ((s - 1) % k)
        return out

    def group_heights_m(
        self, altitude_m: float
    ) -> tuple[tuple[float, float, float], ...]:
        """Each group's three hover heights above home (slot order), distinct ones once."""
        alts = self.altitudes_m(altitude_m)
        seen: dict[tuple[float, float, float], None] = {}
        for g in range(self.n_uavs // 3):
            s = 3 * g + 1
            triple = tuple(self.ground_m(s + k) + alts[s + k] for k in range(3))
            seen[(triple[0], triple[1], triple[2])] = None
        return tuple(seen)


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class AccuracyTarget:
    """A target as the chooser sees it: ``position_enu`` (3,) its coarse
    position, ``anchors_xy`` (3, 2) its given anchors (None: placed on the
    circle of the candidate radius)."""

    name: str
    position_enu: FloatArray
    anchors_xy: FloatArray | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "position_enu", readonly(self.position_enu, (3,)))
        if self.anchors_xy is not None:
            object.__setattr__(self, "anchors_xy", readonly(self.anchors_xy, (3, 2)))


def target_error_m(
    target: AccuracyTarget,
    radius_m: float,
    heights_m: Sequence[float],
    samples: int,
    model: RadioModel,
    *,
    range_m: float = math.inf,
) -> float:
    """The target's predicted 1-sigma error (:attr:`planner.crlb.Crlb.error_m`)
    from its own three hovers at ``heights_m`` (above home), ``samples`` each:
    on the circle of ``radius_m`` (any orientation: the same bound), or its
    given anchors under every assignment of the heights (the worst).

    Infinite when a hover is farther than ``range_m`` (3-D) or its expected
    mean is not clear of the receiver's floor
    (:meth:`planner.crlb.RadioModel.usable_mean`): the beacon is not heard.
    """
    x = np.asarray(target.position_enu, dtype=np.float64)
    z = np.asarray(heights_m, dtype=np.float64).reshape(3)
    if target.anchors_xy is None:
        xy = circle_anchors(x[None, :2], radius_m, 0.0)[0]
        orders: Sequence[Sequence[int]] = ((0, 1, 2),)
    else:
        xy = np.asarray(target.anchors_xy, dtype=np.float64)
        orders = sorted(set(itertools.permutations(range(3))))
    n = np.full(3, float(samples))
    worst = 0.0
    for order in orders:
        recv = np.column_stack([xy, z[list(order)]])
        if np.any(np.linalg.norm(recv - x, axis=1) > range_m):
            return math.inf
        if not all(
            model.usable_mean(float(v)) for v in mean_rssi_dbm(x, recv, model.path_loss)
        ):
            return math.inf
        worst = max(worst, crlb(x, recv, n, model).error_m)
    return worst


def errors_m(
    targets: Sequence[AccuracyTarget],
    radius_m: float,
    heights_m: Sequence[float],
    samples: int,
    model: RadioModel,
    *,
    range_m: float = math.inf,
) -> FloatArray:
    """:func:`target_error_m` of every target, at once
    (:func:`planner.crlb.crlb_many`): ``(len(targets),)``."""
    z = np.asarray(heights_m, dtype=np.float64).reshape(3)
    orders = sorted(set(itertools.permutations(range(3))))
    placed = [i for i, tg in enumerate(targets) if tg.anchors_xy is None]
    pos = np.array([np.asarray(tg.position_enu) for tg in targets]).reshape(-1, 3)
    tri = circle_anchors(np.zeros((1, 2)), radius_m, 0.0)[0]  # (3, 2) about 0
    xs = [pos[placed]]
    recvs = [np.concatenate(
        [pos[placed, None, :2] + tri[None], np.broadcast_to(z[:, None], (len(placed), 3, 1))],
        axis=2,
    )]  # fmt: skip
    owner = list(placed)
    for i, tg in enumerate(targets):
        if tg.anchors_xy is None:
            continue
        xy = np.asarray(tg.anchors_xy, dtype=np.float64)
        for order in orders:
            xs.append(pos[i][None])
            recvs.append(np.column_stack([xy, z[list(order)]])[None])
            owner.append(i)
    if not owner:
        return np.zeros(0)
    x_all, r_all = np.concatenate(xs), np.concatenate(recvs)
    err = crlb_many(x_all, r_all, np.full(3, float(samples)), model)
    far = np.any(np.linalg.norm(r_all - x_all[:, None, :], axis=2) > range_m, axis=1)
    diff = np.linalg.norm(r_all - x_all[:, None, :], axis=2)
    radio = model.path_loss
    mean = radio.p0_dbm - 10.0 * radio.exponent * np.log10(
        np.maximum(diff, radio.d0_m) / radio.d0_m
    )
    unheard = ~model.usable_means(mean).all(axis=1)
    err = np.where(far | unheard, math.inf, err)
    out = np.zeros(len(targets))
    np.maximum.at(out, np.array(owner), err)
    return out


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class EnergyProxy:
    """A reference plan's routes re-priced at another geometry (module docstring).

    Per vehicle (``sysids`` order): the closed tour's points are ``base_xy +
    r · unit_xy`` (``unit_xy`` 0 for a given anchor), ``measurements`` hovers
    of ``measure_j`` each at ``hover_s`` (scaled with the hover time; as it is
    when ``hover_s`` is 0), and a climb and descent at ``climb_j_per_m``.
    """

    sysids: tuple[int, ...]
    base_xy: tuple[FloatArray, ...]
    unit_xy: tuple[FloatArray, ...]
    move_j_per_m: float
    measure_j: float
    hover_s: float
    climb_j_per_m: float

    @classmethod
    def from_plan(cls, plan: Plan, *, climb_j_per_m: float) -> EnergyProxy:
        """The proxy of ``plan``'s allocation (a planner-placed position is
        ``centre + r · unit``, ``r`` the plan's anchor radius)."""
        r_ref = plan.params.anchor_radius_m
        placed = [not t.anchors for t in plan.scenario.targets]
        centres = plan.targets_enu[:, :2]
        base, unit = [], []
        for route in plan.routes:
            b = np.array(route.waypoints_enu, dtype=np.float64)[:, :2].copy()
            u = np.zeros_like(b)
            for k, (t, _a) in enumerate(route.visits):
                if placed[t]:
                    u[k] = (b[k] - centres[t]) / r_ref
                    b[k] = centres[t]
            base.append(b)
            unit.append(u)
        e = plan.params.energy
        return cls(
            sysids=tuple(r.sysid for r in plan.routes),
            base_xy=tuple(base),
            unit_xy=tuple(unit),
            move_j_per_m=e.move_j_per_m,
            measure_j=e.measure_j,
            hover_s=plan.params.hover_s,
            climb_j_per_m=climb_j_per_m,
        )

    def measure_j_at(self, hover_s: float) -> float:
        """e_p for a hover of ``hover_s``: the same hover power."""
        if self.hover_s <= 0:
            return self.measure_j
        return self.measure_j * hover_s / self.hover_s

    def max_energy_j(
        self, geometry: Geometry, altitudes_m: Mapping[int, float] | None = None
    ) -> float:
        """The largest vehicle energy at ``geometry``; ``altitudes_m`` (sysid ->
        cruise altitude above its launch point, :meth:`Layers.altitudes_m`)
        gives each climb, else ``geometry.altitude_m``."""
        e_p = self.measure_j_at(geometry.hover_s)
        worst = 0.0
        for s, b, u in zip(self.sysids, self.base_xy, self.unit_xy, strict=True):
            alt = geometry.altitude_m if altitudes_m is None else altitudes_m[s]
            energy = (
                self.move_j_per_m
                * closed_tour_length_m(b + geometry.anchor_radius_m * u)
                + e_p * len(b)
                + self.climb_j_per_m * 2.0 * alt
            )
            worst = max(worst, energy)
        return worst


@dataclass(frozen=True, slots=True, kw_only=True)
class AccuracyChoice:
    """The geometry chosen: ``errors_m`` per target (in order, the worst over
    the height triples checked), its worst ``worst_error_m`` (target
    ``worst_target``), ``energy_j`` the proxy's max energy, ``candidates``
    how many geometries that meet the accuracy were priced (the search skips
    those that cannot be cheaper than one found)."""

    accuracy_m: float
    geometry: Geometry
    errors_m: tuple[float, ...]
    worst_error_m: float
    worst_target: str
    energy_j: float
    candidates: int


@dataclass(frozen=True, slots=True, kw_only=True)
class TargetShortfall:
    """A target over the accuracy at the best joint geometry (``error_m``
    there), with its own ``best_error_m`` on the grid (at the longest hover)
    and the ``geometry`` that gives it. ``best_error_m`` <= the accuracy means
    it could meet it alone, not with the geometry the others need."""

    name: str
    error_m: float
    best_error_m: float
    geometry: Geometry


@dataclass(frozen=True, slots=True, kw_only=True)
class AccuracyShortfall:
    """No candidate meets ``accuracy_m`` for every target: ``targets`` are those
    over it at ``joint`` (the candidate whose worst target is best, its worst
    ``joint_error_m``), each with what it could reach alone."""

    accuracy_m: float
    targets: tuple[TargetShortfall, ...]
    joint: Geometry
    joint_error_m: float

    def message(self, basis: str = "") -> str:
        """One paragraph: the targets, their best errors and geometries;
        ``basis`` (in brackets after the accuracy) says what predicts them."""

        def one(t: TargetShortfall) -> str:
            alone = (
                " alone" if t.best_error_m <= self.accuracy_m else ""
            )  # not with the others' geometry
            return (
                f"{t.name} {_metres(t.best_error_m)} at best{alone} "
                f"({t.geometry.flags})"
            )

        shown = "; ".join(one(t) for t in self.targets[:8]) + (
            f"; and {len(self.targets) - 8} more" if len(self.targets) > 8 else ""
        )
        return (
            f"--accuracy-m {self.accuracy_m:g}: {len(self.targets)} target(s) cannot "
            f"reach a predicted 1-sigma error of {self.accuracy_m:g} m"
            + (f" ({basis})" if basis else "")
            + f" with any geometry tried: {shown}. The best geometry for all is "
            f"{self.joint.flags} (worst {_metres(self.joint_error_m)}). Ask for a "
            "larger --accuracy-m, lower --min-altitude-m or --ceiling-m, give "
            "those targets anchors, or fly a second sortie (gcs refine); "
            "nothing written"
        )


def _metres(value: float) -> str:
    return f"{value:.1f} m" if math.isfinite(value) else "not locatable"


def choose_geometry(
    targets: Sequence[AccuracyTarget],
    grid: GeometryGrid,
    accuracy_m: float,
    *,
    model: RadioModel,
    energy_j: Callable[[Geometry], float],
    layers: Layers | None = None,
    rssi_hz: float = PAYLOAD_RSSI_HZ,
    range_m: float = math.inf,
) -> AccuracyChoice | AccuracyShortfall:
    """The candidate of ``grid`` whose every target's predicted error
    (:func:`target_error_m`, the worst over the plain ``--altitude`` triangle
    and every group's ``layers``) is <= ``accuracy_m`` at the least
    ``energy_j``; ties go to the smaller worst error, then the lower
    altitude, the smaller radius, the shorter hover.

    ``energy_j`` must grow with the hover time at a fixed radius and altitude
    (:meth:`EnergyProxy.max_energy_j` does): for each ``(r, h)`` only the
    shortest hover that meets ``accuracy_m`` is priced, found by bisection
    (the bound falls as the samples grow: more data never loses information).

    Raises
    ------
    InvalidScenarioError
        No targets, or ``accuracy_m`` not a number > 0.
    """
    if not math.isfinite(accuracy_m) or accuracy_m <= 0:
        raise InvalidScenarioError(f"--accuracy-m must be > 0 m, got {accuracy_m!r}")
    if not targets:
        raise InvalidScenarioError("no targets to choose a geometry for")
    placed = [i for i, tg in enumerate(targets) if tg.anchors_xy is None]
    given = [i for i, tg in enumerate(targets) if tg.anchors_xy is not None]
    placed_t = [targets[i] for i in placed]
    given_t = [targets[i] for i in given]
    cache: dict[tuple[object, ...], FloatArray] = {}

    def heights(h: float) -> tuple[tuple[float, float, float], ...]:
        flat = (h, h, h)
        groups = () if layers is None else layers.group_heights_m(h)
        return tuple(dict.fromkeys((flat, *groups)))

    def errors(r: float, h: float, t: float) -> FloatArray:
        """Every target's error: the worst over the height triples."""
        n = hover_samples(t, rssi_hz)
        out = np.zeros(len(targets))
        for z in heights(h):
            # A triangle's bound depends on the multiset of heights only;
            # given anchors do not move with the radius.
            kp = ("p", r, tuple(sorted(z)), n)
            if kp not in cache:
                cache[kp] = errors_m(placed_t, r, z, n, model, range_m=range_m)
            kg = ("g", z, n)
            if kg not in cache:
                cache[kg] = errors_m(given_t, r, z, n, model, range_m=range_m)
            out[placed] = np.maximum(out[placed], cache[kp])
            out[given] = np.maximum(out[given], cache[kg])
        return out

    def error(i: int, r: float, h: float, t: float) -> float:
        return float(errors(r, h, t)[i])

    def worst_at(r: float, h: float, t: float) -> float:
        return float(np.max(errors(r, h, t)))

    prices: dict[tuple[float, float, float], float] = {}

    def price(r: float, h: float, t: float) -> float:
        if (r, h, t) not in prices:
            g = Geometry(anchor_radius_m=r, altitude_m=h, hover_s=t)
            prices[(r, h, t)] = energy_j(g)
        return prices[(r, h, t)]

    hovers = grid.hovers_s
    t_max = hovers[-1]
    # Branch and bound: a radius and altitude costs at least its shortest hover.
    pairs = sorted(
        (price(r, h, hovers[0]), h, r) for h in grid.altitudes_m for r in grid.radii_m
    )
    best_joint: tuple[float, float, float] | None = None
    best_joint_err = math.inf
    chosen: tuple[tuple[float, float, float, float, float], Geometry] | None = None
    priced = 0
    for floor_j, h, r in pairs:
        cap = len(hovers) - 1
        if chosen is not None:
            if floor_j > chosen[0][0]:
                break
            # Only hovers no dearer than the best so far can win (ties too);
            # the energy grows with the hover, so bisect for the last one.
            lo, hi = 0, cap
            while lo < hi:
                mid = (lo + hi + 1) // 2
                if price(r, h, hovers[mid]) <= chosen[0][0]:
                    lo = mid
                else:
                    hi = mid - 1
            cap = lo
        top = worst_at(r, h, hovers[cap])
        if cap == len(hovers) - 1 and (best_joint is None or top < best_joint_err):
            best_joint, best_joint_err = (r, h, t_max), top
        if top > accuracy_m:
            continue
        lo, hi = 0, cap  # hovers[hi] meets it
        while lo < hi:
            mid = (lo + hi) // 2
            if worst_at(r, h, hovers[mid]) <= accuracy_m:
                hi = mid
            else:
                lo = mid + 1
        g = Geometry(anchor_radius_m=r, altitude_m=h, hover_s=hovers[hi])
        priced += 1
        key = (price(r, h, g.hover_s), worst_at(r, h, g.hover_s), h, r, g.hover_s)
        if chosen is None or key < chosen[0]:
            chosen = (key, g)
    if chosen is not None:
        g = chosen[1]
        errs = tuple(
            float(e) for e in errors(g.anchor_radius_m, g.altitude_m, g.hover_s)
        )
        k = int(np.argmax(errs))
        return AccuracyChoice(
            accuracy_m=accuracy_m,
            geometry=g,
            errors_m=errs,
            worst_error_m=errs[k],
            worst_target=targets[k].name,
            energy_j=chosen[0][0],
            candidates=priced,
        )
    assert best_joint is not None
    r, h, t = best_joint
    over = []
    for i, tg in enumerate(targets):
        if error(i, r, h, t) <= accuracy_m:
            continue
        alone = min(
            (
                (error(i, rr, hh, t_max), hh, rr)
                for hh in grid.altitudes_m
                for rr in grid.radii_m
            ),
        )
        over.append(
            TargetShortfall(
                name=tg.name,
                error_m=error(i, r, h, t),
                best_error_m=alone[0],
                geometry=Geometry(
                    anchor_radius_m=alone[2], altitude_m=alone[1], hover_s=t_max
                ),
            )
        )
    return AccuracyShortfall(
        accuracy_m=accuracy_m,
        targets=tuple(sorted(over, key=lambda s: (-s.best_error_m, s.name))),
        joint=Geometry(anchor_radius_m=r, altitude_m=h, hover_s=t),
        joint_error_m=best_joint_err,
    )
