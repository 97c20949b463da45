"""Value types shared by every part of the project.

All types are frozen, keyword-only dataclasses that validate themselves in
``__post_init__`` and raise :class:`planner.errors.InvalidScenarioError` (a
``ValueError``) with a plain sentence. Stored numpy arrays are float64 and
read-only. Units are in the names: metres (``_m``), degrees (``_deg``), joules
(``_j``), seconds (``_s``), dBm (``_dbm``); ``_enu`` arrays are local East,
North, Up metres around the home station (see :mod:`planner.geo`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

import numpy as np
import numpy.typing as npt

from planner.errors import InvalidScenarioError

if TYPE_CHECKING:
    from planner.geo import LocalFrame

__all__ = [
    "CYCLES_PER_S",
    "CYCLE_ROUNDS",
    "NAME_RULE",
    "RADIO_RANGE_M",
    "AnchorMode",
    "Beacon",
    "EnergyModel",
    "Firmware",
    "FloatArray",
    "GeoPoint",
    "GroupTour",
    "LaunchPoint",
    "LowerBound",
    "MeasurementWaypoint",
    "Method",
    "Mission",
    "MissionItem",
    "PathLossModel",
    "Plan",
    "PlanParams",
    "Scenario",
    "SearchInfo",
    "Target",
    "VehicleRoute",
    "Visit",
    "World",
    "default_rounds",
    "name_problem",
    "readonly",
]

FloatArray = npt.NDArray[np.float64]
Method = Literal["fair", "tdca", "tdca-rand", "aga", "aga-rand", "aco", "aco-rand"]
AnchorMode = Literal["circle", "random"]
Firmware = Literal["ardupilot", "px4"]

METHODS: tuple[Method, ...] = (
    "fair",
    "tdca",
    "tdca-rand",
    "aga",
    "aga-rand",
    "aco",
    "aco-rand",
)
TIME_LIMITED_METHODS: frozenset[Method] = frozenset(
    ("fair", "aga", "aga-rand", "aco", "aco-rand")
)
"""The methods a time limit cuts (they end with their best so far); TDCA's
are never cut (:func:`planner.solve.plan`)."""
ANCHOR_MODES: tuple[AnchorMode, ...] = ("circle", "random")
SEARCH_STARTS = ("tdca", "sweep")
"""Where ``fair``'s search starts (:attr:`SearchInfo.start`)."""

RADIO_RANGE_M = 1_000.0
"""The simulator payload's hearing range, metres, 3-D (``world.json``
``range_m``): the default :attr:`World.range_m`, and how far from its target
``gcs plan`` accepts a measurement position (``--max-anchor-range``)."""

NAME_RULE = (
    "names may not hold control characters (U+0000-U+001F, U+007F-U+009F), "
    "line separators (U+2028, U+2029) or bidirectional-text controls "
    "(U+202A-U+202E, U+2066-U+2069)"
)
"""The one rule for every name read from a file (targets CSV, plan.json,
world.json): :func:`name_problem`."""

# Bidirectional embeddings and overrides (U+202A-U+202E) and isolates
# (U+2066-U+2069): they reorder how a terminal, report or map shows the text
# around them ("Trojan Source"), so a name could read as another.
_BIDI_CONTROLS = frozenset(
    chr(c) for c in (*range(0x202A, 0x202F), *range(0x2066, 0x206A))
)


def name_problem(name: str) -> tuple[int, str] | None:
    """The first character of ``name`` that :data:`NAME_RULE` refuses, or None.

    Returns ``(index, what)``: the 0-based index of the character in ``name``
    and a description such as ``"U+0000, a control character"``. Refused:
    C0 controls (U+0000-U+001F, tab and line breaks included), DEL and the C1
    controls (U+007F-U+009F), the line and paragraph separators U+2028 and
    U+2029, and the bidirectional-text controls U+202A-U+202E and
    U+2066-U+2069. A name is shown in tables, reports, maps and MAVLink
    messages: each of these can hide it, cut it, or make it read as another.
    """
    for index, ch in enumerate(name):
        code = ord(ch)
        if code < 0x20 or 0x7F <= code <= 0x9F:
            what = "a control character"
        elif code in (0x2028, 0x2029):
            what = "a line separator"
        elif ch in _BIDI_CONTROLS:
            what = "a bidirectional-text control"
        else:
            continue
        return index, f"U+{code:04X}, {what}"
    return None


def _check_name(kind: str, name: str) -> None:
    problem = name_problem(name)
    if problem is not None:
        raise InvalidScenarioError(
            f"{kind} name {name!r} holds {problem[1]} at character "
            f"{problem[0] + 1}; {NAME_RULE}"
        )


def readonly(values: npt.ArrayLike, shape: tuple[int | None, ...]) -> FloatArray:
    """A float64 copy of ``values``, checked against ``shape`` (None = any), read-only."""
    arr = np.array(values, dtype=np.float64)
    if arr.ndim != len(shape) or any(
        want is not None and got != want
        for got, want in zip(arr.shape, shape, strict=True)
    ):
        raise InvalidScenarioError(f"array of shape {arr.shape}, expected {shape}")
    arr.setflags(write=False)
    return arr


def _finite(name: str, value: float) -> None:
    if not math.isfinite(value):
        raise InvalidScenarioError(f"{name} must be a finite number, got {value!r}")


def _positive(name: str, value: float) -> None:
    _finite(name, value)
    if value <= 0:
        raise InvalidScenarioError(f"{name} must be > 0, got {value!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class GeoPoint:
    """A WGS84 position. What ``alt_m`` is measured from is stated by its owner."""

    lat_deg: float
    lon_deg: float
    alt_m: float = 0.0

    def __post_init__(self) -> None:
        for name in ("lat_deg", "lon_deg", "alt_m"):
            _finite(name, getattr(self, name))
        if not -90.0 <= self.lat_deg <= 90.0:
            raise InvalidScenarioError(
                f"latitude {self.lat_deg} is outside -90..90 degrees"
            )
        if not -180.0 <= self.lon_deg <= 180.0:
            raise InvalidScenarioError(
                f"longitude {self.lon_deg} is outside -180..180 degrees"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class Target:
    """A radio emitter to locate.

    ``position`` is the coarse position; its ``alt_m`` is metres above home.
    ``anchors`` is empty (the planner places three measurement positions) or
    holds exactly the three given coarse positions (paper Sec. III-A), alt above
    home. ``beacon`` is the target's 1-based row order among the CSV's targets:
    the number in the ``RSSI<beacon>`` NAMED_VALUE_FLOAT names.
    """

    name: str
    beacon: int
    position: GeoPoint
    anchors: tuple[GeoPoint, ...] = ()
    line: int | None = field(default=None, compare=False)
    """CSV line of the target row, for error messages (not compared)."""
    anchor_lines: tuple[int, ...] = field(default=(), compare=False)

    def __post_init__(self) -> None:
        if not self.name or self.name != self.name.strip():
            raise InvalidScenarioError(f"target name {self.name!r} is empty or padded")
        _check_name("target", self.name)
        if self.beacon < 1:
            raise InvalidScenarioError(f"beacon number {self.beacon} must be >= 1")
        if len(self.anchors) not in (0, 3):
            raise InvalidScenarioError(
                f"target {self.name} has {len(self.anchors)} anchors; give exactly 3 or none"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class LaunchPoint:
    """Where vehicle ``sysid`` takes off and lands (a CSV ``launch`` row).

    ``position.alt_m`` is metres above home, like a target's.
    """

    sysid: int
    position: GeoPoint
    line: int | None = field(default=None, compare=False)

    def __post_init__(self) -> None:
        if self.sysid < 1 or self.sysid > 255:
            raise InvalidScenarioError(
                f"launch sysid {self.sysid} is outside 1..255 (MAVLink system ids)"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class Scenario:
    """What the operator asked for: a home station (alt AMSL) and targets.

    ``launch`` holds the explicit launch points of the CSV (none: a grid
    around home, :func:`planner.separation.launch_grid`).
    """

    home: GeoPoint
    targets: tuple[Target, ...]
    launch: tuple[LaunchPoint, ...] = ()

    def __post_init__(self) -> None:
        sysids = [p.sysid for p in self.launch]
        if len(set(sysids)) != len(sysids):
            raise InvalidScenarioError("launch sysids must be unique")
        names = [t.name for t in self.targets]
        if len(set(names)) != len(names):
            raise InvalidScenarioError("target names must be unique")
        beacons = [t.beacon for t in self.targets]
        if len(set(beacons)) != len(beacons):
            raise InvalidScenarioError("beacon numbers must be unique")


@dataclass(frozen=True, slots=True, kw_only=True)
class EnergyModel:
    """The paper's energy model, eqs. 3-5, with Table 2 defaults, plus climbing.

    ``move_j_per_m`` is e_mo (J per horizontal metre), ``measure_j`` is e_p (J per
    measurement), ``budget_j`` is the battery e_eta.

    ``vertical_j_per_m`` (not in the paper) is J per metre climbed or descended:
    every sortie climbs from home to the flight altitude and comes back down, so
    each vehicle is charged ``vertical_j_per_m * 2 * altitude_m`` once
    (:func:`planner.energy.sortie_j`). A real multirotor draws about its hover
    power for the whole climb, descent and landing, which eqs. 3-5 ignore; the
    default 0.0 is the paper's model. The term is the same for every vehicle,
    so it shifts every energy and bound alike and leaves the min-max routes as
    they are. :mod:`planner.calibration` fits all four constants from flights.
    """

    move_j_per_m: float = 13.19
    measure_j: float = 308.71
    budget_j: float = 300_000.0
    vertical_j_per_m: float = 0.0

    def __post_init__(self) -> None:
        _positive("e_mo (move_j_per_m)", self.move_j_per_m)
        _finite("e_p (measure_j)", self.measure_j)
        if self.measure_j < 0:
            raise InvalidScenarioError(f"e_p must be >= 0, got {self.measure_j}")
        _positive("e_eta (budget_j)", self.budget_j)
        _finite("vertical_j_per_m", self.vertical_j_per_m)
        if self.vertical_j_per_m < 0:
            raise InvalidScenarioError(
                f"vertical_j_per_m must be >= 0, got {self.vertical_j_per_m}"
            )


CYCLE_ROUNDS = 100
"""``fair``'s rounds per annealing schedule: a longer budget
(:attr:`PlanParams.iterations`) is split into cycles of about this many,
each from the best routes found (:func:`planner.fair.fair_routes`)."""

CYCLES_PER_S = 2
"""``fair``'s default round budget: this many annealing cycles per second of
the time limit, at least two (200 rounds at the default 1 s). A longer limit
buys more rounds, so the plan keeps improving with the time it is given,
while the budget stays a round count: a plan whose rounds fit in the limit
is reproducible on any machine (:attr:`PlanParams.round_budget`)."""


def default_rounds(time_limit_s: float) -> int:
    """``fair``'s round budget for a time limit (:data:`CYCLES_PER_S`)."""
    cycles = max(2, math.ceil(CYCLES_PER_S * time_limit_s - 1e-9))
    return CYCLE_ROUNDS * cycles


@dataclass(frozen=True, slots=True, kw_only=True)
class PlanParams:
    """Mission parameters (CLI flags or ``--config mission.toml``, same names)."""

    n_uavs: int = 12
    altitude_m: float = 100.0
    energy: EnergyModel = field(default_factory=EnergyModel)
    anchor_radius_m: float = 100.0
    anchor_mode: AnchorMode = "circle"
    method: Method = "fair"
    speed_m_s: float = 10.0
    climb_m_s: float = 5.0
    """Vertical speed up (takeoff and climbs), for flight-time estimates and
    the separation timeline: the embedded simulator's default (ArduCopter
    climbs at WPNAV_SPEED_UP, 2.5 m/s by default)."""
    descent_m_s: float = 3.0
    """Vertical speed down (the landing after the return), as ``climb_m_s``
    (ArduCopter: WPNAV_SPEED_DN, 1.5 m/s by default)."""
    land_speed_m_s: float = 0.5
    """The landing's last part, below ``land_alt_low_m`` (ArduCopter's
    LAND_SPEED, 50 cm/s, and the embedded simulator's)."""
    land_alt_low_m: float = 10.0
    """Where a landing slows to ``land_speed_m_s`` (ArduCopter's LAND_ALT_LOW)."""
    rtl_loiter_s: float = 5.0
    """The hover over home before the landing (ArduCopter's RTL_LOIT_TIME)."""
    hover_s: float = 2.0
    iterations: int | None = None
    """``fair``: ruin-and-recreate rounds after the first local optimum, in
    annealing cycles of about :data:`CYCLE_ROUNDS` (each from the best
    routes found); ``None`` (the default) takes :func:`default_rounds` of
    ``time_limit_s`` (:attr:`round_budget`)."""
    time_limit_s: float = 1.0
    """``fair``: wall-time cap, enforced by the caller's stop criterion (the
    planner reads no clock); recorded so a plan says how it was made."""

    def __post_init__(self) -> None:
        if self.iterations is not None and self.iterations < 0:
            raise InvalidScenarioError(
                f"iterations must be >= 0, got {self.iterations}"
            )
        _finite("time_limit_s", self.time_limit_s)
        if self.time_limit_s <= 0:
            raise InvalidScenarioError(
                f"--time-limit must be > 0 s, got {self.time_limit_s}"
            )
        if self.n_uavs < 3 or self.n_uavs % 3:
            raise InvalidScenarioError(
                f"--uavs {self.n_uavs} is not a positive multiple of 3; "
                "UAVs fly in groups of three (for example --uavs 12)"
            )
        _positive("altitude_m", self.altitude_m)
        _positive("anchor_radius_m", self.anchor_radius_m)
        _positive("speed_m_s", self.speed_m_s)
        # Named by their flags (and --config keys): these only come from there.
        _positive("--climb-speed", self.climb_m_s)
        _positive("--descent-speed", self.descent_m_s)
        _positive("--land-speed", self.land_speed_m_s)
        for flag, value in (
            ("--land-alt-low", self.land_alt_low_m),
            ("--rtl-loiter-s", self.rtl_loiter_s),
        ):
            _finite(flag, value)
            if value < 0:
                raise InvalidScenarioError(f"{flag} must be >= 0, got {value}")
        _finite("hover_s", self.hover_s)
        if self.hover_s < 0:
            raise InvalidScenarioError(f"hover_s must be >= 0, got {self.hover_s}")
        if self.anchor_mode not in ANCHOR_MODES:
            raise InvalidScenarioError(
                f"anchor mode {self.anchor_mode!r}; choose one of {ANCHOR_MODES}"
            )
        if self.method not in METHODS:
            raise InvalidScenarioError(
                f"method {self.method!r}; choose one of {METHODS}"
            )

    @property
    def n_groups(self) -> int:
        """N' = N / 3."""
        return self.n_uavs // 3

    @property
    def round_budget(self) -> int:
        """``fair``'s rounds: ``iterations``, or :func:`default_rounds` of the limit."""
        if self.iterations is not None:
            return self.iterations
        return default_rounds(self.time_limit_s)


Visit = tuple[int, int]
"""``(target index, anchor index)``: one measurement."""


@dataclass(frozen=True, slots=True, kw_only=True)
class GroupTour:
    """Subproblem 1 output: a group's target order (indices into the scenario).

    The tour is closed through home: home -> targets in order -> home.
    """

    group: int
    target_order: tuple[int, ...]


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleRoute:
    """Subproblem 2 output for one UAV.

    ``slot`` is the UAV's index 0..2 inside its group; ``visits`` the
    measurements in flying order; ``waypoints_enu`` (K, 3) the measurement
    positions (x east, y north, z = flight altitude above home).
    """

    sysid: int
    group: int
    slot: int
    visits: tuple[Visit, ...]
    waypoints_enu: FloatArray
    tour_length_m: float
    energy_j: float

    def __post_init__(self) -> None:
        if self.sysid < 1 or self.sysid > 255:
            raise InvalidScenarioError(f"sysid {self.sysid} outside 1..255")
        object.__setattr__(
            self, "waypoints_enu", readonly(self.waypoints_enu, (len(self.visits), 3))
        )


@dataclass(frozen=True, slots=True, kw_only=True)
class LowerBound:
    """A valid lower bound on any feasible plan's max energy, with why it holds."""

    name: str
    energy_j: float
    why: str


@dataclass(frozen=True, slots=True, kw_only=True)
class SearchInfo:
    """How a plan was found (``fair``), so a reader can judge and reproduce it.

    ``stopped_by`` is ``"iterations"`` (the round budget: reproducible on any
    machine), ``"converged"`` (nothing left to search) or ``"stop"`` (the
    caller's time limit: may differ between machines). ``start`` names the
    search's start: ``"tdca"`` (TDCA-MinMax, paper Alg. 1-4) or ``"sweep"``
    (targets by bearing: when TDCA did not fit the time limit, or from 300
    targets when it is the better start, :data:`planner.solve._SWEEP_FROM`).
    """

    rounds: int
    stopped_by: str
    start_max_energy_j: float
    allocation_optimal: bool
    start: str = "tdca"

    def __post_init__(self) -> None:
        if self.start not in SEARCH_STARTS:
            raise InvalidScenarioError(
                f"search start {self.start!r} is not one of {', '.join(SEARCH_STARTS)}"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class Plan:
    """A complete plan; everything written to ``plan.json`` derives from it.

    ``targets_enu`` (M, 3) are the coarse target positions and ``anchors_enu``
    (M, 3, 3) the three measurement positions of each target, horizontal
    components in metres around home and z = flight altitude.
    """

    scenario: Scenario
    params: PlanParams
    seed: int
    targets_enu: FloatArray
    anchors_enu: FloatArray
    tours: tuple[GroupTour, ...]
    routes: tuple[VehicleRoute, ...]
    lower_bounds: tuple[LowerBound, ...]
    search: SearchInfo | None = None
    _frame: LocalFrame | None = field(
        default=None, init=False, repr=False, compare=False
    )

    def __post_init__(self) -> None:
        m = len(self.scenario.targets)
        object.__setattr__(self, "targets_enu", readonly(self.targets_enu, (m, 3)))
        object.__setattr__(self, "anchors_enu", readonly(self.anchors_enu, (m, 3, 3)))

    @property
    def frame(self) -> LocalFrame:
        """The ENU frame around ``scenario.home`` every ``_enu`` array is in.

        Built on first use and kept (one pyproj pipeline per plan).
        """
        frame = self._frame
        if frame is None:
            from planner.geo import LocalFrame  # geo imports this module

            frame = LocalFrame(self.scenario.home)
            object.__setattr__(self, "_frame", frame)
        return frame

    @property
    def max_energy_j(self) -> float:
        return max(r.energy_j for r in self.routes)

    @property
    def mean_energy_j(self) -> float:
        return sum(r.energy_j for r in self.routes) / len(self.routes)

    @property
    def min_energy_j(self) -> float:
        return min(r.energy_j for r in self.routes)

    @property
    def best_lower_bound(self) -> LowerBound:
        return max(self.lower_bounds, key=lambda b: b.energy_j)

    def route(self, sysid: int) -> VehicleRoute:
        for r in self.routes:
            if r.sysid == sysid:
                return r
        raise KeyError(sysid)


@dataclass(frozen=True, slots=True, kw_only=True)
class MeasurementWaypoint:
    """A measurement waypoint of one vehicle's mission: where it hovers, for whom.

    ``(sysid, seq)`` is the mission item (its seq depends on the firmware);
    ``target``/``target_index`` and ``anchor`` (0..2) what it measures;
    ``lat_deg``/``lon_deg`` the hover position and ``alt_m`` its altitude above
    home; ``enu_m`` the same position in the plan's frame; ``hold_s`` the hold
    time (``param1``) and ``eta_s`` the planned arrival, seconds after takeoff.
    ``enu_m`` and ``eta_s`` are None only for a waypoint built by hand.
    """

    sysid: int
    seq: int
    target: str
    target_index: int
    anchor: int
    lat_deg: float
    lon_deg: float
    alt_m: float
    hold_s: float
    enu_m: tuple[float, float, float] | None = None
    eta_s: float | None = None

    def __post_init__(self) -> None:
        where = f"waypoint (sysid {self.sysid}, seq {self.seq})"
        if not 1 <= self.sysid <= 255:
            raise InvalidScenarioError(f"{where}: sysid outside 1..255")
        if self.seq < 0:
            raise InvalidScenarioError(f"{where}: seq is negative")
        if not self.target:
            raise InvalidScenarioError(f"{where}: empty target name")
        if self.target_index < 0 or not 0 <= self.anchor < 3:
            raise InvalidScenarioError(
                f"{where}: target index {self.target_index} < 0 or anchor "
                f"{self.anchor} outside 0..2"
            )
        for name in ("lat_deg", "lon_deg", "alt_m", "hold_s"):
            _finite(name, getattr(self, name))
        if not (-90.0 <= self.lat_deg <= 90.0 and -180.0 <= self.lon_deg <= 180.0):
            raise InvalidScenarioError(
                f"{where}: position {self.lat_deg}, {self.lon_deg} is outside "
                "-90..90 / -180..180 degrees"
            )
        if self.hold_s < 0:
            raise InvalidScenarioError(f"{where}: hold {self.hold_s} s < 0")
        if self.eta_s is not None:
            _finite("eta_s", self.eta_s)
        if self.enu_m is not None:
            if len(self.enu_m) != 3:
                raise InvalidScenarioError(f"{where}: enu_m needs 3 values")
            for v in self.enu_m:
                _finite("enu_m", v)


@dataclass(frozen=True, slots=True, kw_only=True)
class MissionItem:
    """One mission item, field for field a MISSION_ITEM_INT.

    ``x_e7``/``y_e7`` are latitude/longitude as ``round(deg * 1e7)`` (int32) for
    global frames; ``z_m`` is the altitude in the item's frame. Params may be NaN
    (QGC writes those as ``null``).
    """

    seq: int
    frame: int
    command: int
    current: int = 0
    autocontinue: int = 1
    param1: float = 0.0
    param2: float = 0.0
    param3: float = 0.0
    param4: float = 0.0
    x_e7: int = 0
    y_e7: int = 0
    z_m: float = 0.0
    mission_type: int = 0

    def __post_init__(self) -> None:
        if self.seq < 0:
            raise InvalidScenarioError(f"mission item seq {self.seq} is negative")
        for name in ("x_e7", "y_e7"):
            v = getattr(self, name)
            if not -(2**31) <= v < 2**31:
                raise InvalidScenarioError(f"{name}={v} does not fit an int32")


@dataclass(frozen=True, slots=True, kw_only=True)
class Mission:
    """The mission of one vehicle; ``items[i].seq == i``."""

    sysid: int
    items: tuple[MissionItem, ...]

    def __post_init__(self) -> None:
        for i, item in enumerate(self.items):
            if item.seq != i:
                raise InvalidScenarioError(
                    f"mission for sysid {self.sysid}: item {i} has seq {item.seq}"
                )


@dataclass(frozen=True, slots=True, kw_only=True)
class PathLossModel:
    """Log-distance path loss, paper eq. 1: ``P_r(d) = P0 - 10 λ log10(d / d0)``."""

    p0_dbm: float = -40.0
    d0_m: float = 1.0
    exponent: float = 2.0

    def __post_init__(self) -> None:
        _finite("p0_dbm", self.p0_dbm)
        _positive("d0_m", self.d0_m)
        _positive("exponent", self.exponent)


@dataclass(frozen=True, slots=True, kw_only=True)
class Beacon:
    """A true emitter position in the simulated world (alt above home, metres)."""

    number: int
    name: str
    position: GeoPoint

    def __post_init__(self) -> None:
        _check_name("beacon", self.name)


@dataclass(frozen=True, slots=True, kw_only=True)
class World:
    """Ground truth for the simulator's RSSI payload (``out/world.json``).

    ``launch``: where each simulated vehicle stands at boot (alt above home);
    a vehicle without one boots at ``home``.

    The radio beyond eq. 1 (docs/sitl.md, "Radio model"):
    ``shadowing_sigma_db`` is drawn independently for every sample when
    ``shadowing_corr_m`` is None, else it is the sigma of a spatially
    correlated (Gudmundson, ``exp(-d / shadowing_corr_m)``) field per beacon
    that every sample at the same place shares. ``fading_sigma_db`` is
    per-sample Gaussian dB fading, ``sensitivity_dbm`` the level below which a
    sample is not reported, and ``p0_sigma_db`` / ``exponent_sigma`` the
    spread of each beacon's true ``P0`` and exponent around ``radio``.

    ``sortie`` counts the flights over this world (0 for the first): the
    place's randomness (the shadowing field, the beacon deviations) comes from
    ``seed`` alone, the per-sample noise of a later sortie from its own
    streams, so a second flight does not repeat the first one's fading.
    """

    home: GeoPoint
    beacons: tuple[Beacon, ...]
    radio: PathLossModel = field(default_factory=PathLossModel)
    shadowing_sigma_db: float = 0.0
    quantization_db: float | None = None
    range_m: float = RADIO_RANGE_M
    seed: int = 0
    launch: tuple[LaunchPoint, ...] = ()
    shadowing_corr_m: float | None = None
    fading_sigma_db: float = 0.0
    sensitivity_dbm: float | None = None
    p0_sigma_db: float = 0.0
    exponent_sigma: float = 0.0
    sortie: int = 0

    def __post_init__(self) -> None:
        if self.sortie < 0:
            raise InvalidScenarioError(f"sortie must be >= 0, got {self.sortie}")
        sysids = [p.sysid for p in self.launch]
        if len(set(sysids)) != len(sysids):
            raise InvalidScenarioError("launch sysids must be unique")
        numbers = [b.number for b in self.beacons]
        if len(set(numbers)) != len(numbers):
            raise InvalidScenarioError("beacon numbers in a world must be unique")
        _finite("shadowing_sigma_db", self.shadowing_sigma_db)
        if self.shadowing_sigma_db < 0:
            raise InvalidScenarioError("shadowing_sigma_db must be >= 0")
        if self.quantization_db is not None:
            _positive("quantization_db", self.quantization_db)
        _positive("range_m", self.range_m)
        if self.shadowing_corr_m is not None:
            _positive("shadowing_corr_m", self.shadowing_corr_m)
        if self.sensitivity_dbm is not None:
            _finite("sensitivity_dbm", self.sensitivity_dbm)
        for name in ("fading_sigma_db", "p0_sigma_db", "exponent_sigma"):
            value = getattr(self, name)
            _finite(name, value)
            if value < 0:
                raise InvalidScenarioError(f"{name} must be >= 0, got {value!r}")

    @property
    def realistic(self) -> bool:
        """Whether any radio effect beyond eq. 1 and i.i.d. shadowing is on."""
        return (
            self.shadowing_corr_m is not None
            or self.fading_sigma_db > 0
            or self.sensitivity_dbm is not None
            or self.p0_sigma_db > 0
            or self.exponent_sigma > 0
        )
