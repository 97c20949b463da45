"""Fit the energy model's constants from flown telemetry (eqs. 3-5 + climbing).

The model (:mod:`planner.energy`): a vehicle's energy is ``e_mo * L + e_p * K
+ v * 2 h`` for a closed horizontal tour of ``L`` metres, ``K`` measurements
and flight altitude ``h`` (``v`` = ``vertical_j_per_m``; the paper's eqs. 3-5
are ``v = 0``). A multirotor draws roughly constant power while airborne, so
cruising costs ``P_cruise / speed`` per metre, a hover of ``hold_s`` costs
``P_hover * hold_s``, and the takeoff, descent and landing cost what they
last times their power: the four constants are fitted per phase, not by a
regression over whole flights (one flight could not separate them).

Method
------
Each flight (one vehicle, :class:`FlightRecord`: the decoded telemetry and
the plan's mission for it) is cut into stages by the mission item in
progress and the geometry; a stage never goes back (ArduPilot resets
MISSION_CURRENT to 0 after landing)::

    climb    from the first sample until the item in progress is past the
             takeoff item and the vehicle is airborne: on the ground armed,
             the takeoff climb
    legs     the measurement waypoints: *hover* while the vehicle is within
             HOVER_RADIUS_M of the waypoint in progress, *travel* otherwise
    return   the return-to-launch item: *travel* until the vehicle is within
             HOME_RADIUS_M of home
    descent  from there (or as soon as the vehicle, once on its legs, drops
             below DESCENT_FRACTION of the flight altitude: a battery
             failsafe RTL keeps the item in progress) to the last sample:
             loiter, descent, landing, on the ground until disarmed

The energy between consecutive samples (``energy_consumed_j`` differences)
and the horizontal metres flown go to the phase of the earlier sample, so
the phases add up to the whole flight's measured energy: nothing is lost.
Then, pooled over every flight and vehicle given:

- ``e_mo = E_travel / m_travel`` (J per horizontal metre);
- every other phase also flies some horizontal metres (the approach inside
  the hover radius, the last metres to home), which the plan's tour length
  counts: they are charged at ``e_mo`` and the phase keeps the rest;
- hovers: ``P_hover`` = energy / time of the stationary intervals (ground
  speed at most STILL_M_S) inside the hover radius; the stop's overhead
  ``O = (E_hover - e_mo m_hover - P_hover H) / K`` (J per stop beyond the
  commanded holds ``H``: deceleration, settling); ``e_p = P_hover * hover_s
  + O``, normalised to the plan's ``hover_s`` (the hovers' mean energy when
  the holds flown were ``hover_s``);
- ``vertical_j_per_m = (E_climb + E_descent - e_mo m) / (metres climbed +
  metres descended)``, the metres measured from the relative altitude; the
  time on the ground armed is charged here, as the model has no other place
  for it and it is paid once per sortie like the climb;
- the battery ``e_eta``: the vehicle's capacity when the log has it (the
  caller passes ``capacity_j``, e.g. BATT_CAPACITY mAh x mean voltage), else
  ``energy_consumed / (1 - remaining % / 100)`` at the last sample, once at
  least MIN_USED_PCT of the battery is used (1 % steps make earlier readings
  too coarse); the smallest over the vehicles, since one e_eta must fit all.

Without hovers ``e_p`` stays the prior's, without a usable battery reading
``e_eta`` does (and :attr:`Calibration.notes` says so). Each vehicle's
*measured* energy is the consumption from its first to its last sample;
*predicted* is the fitted model on its planned tour (length, measurements,
altitude), so the residual shows how well the next plan will predict, plan
geometry against flown track included.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

from planner.energy import route_energy_j
from planner.errors import InvalidScenarioError
from planner.types import EnergyModel, FloatArray, readonly

__all__ = [
    "DESCENT_FRACTION",
    "HOME_RADIUS_M",
    "HOVER_RADIUS_M",
    "MIN_USED_PCT",
    "STILL_M_S",
    "TAKEOFF_MIN_ALT_M",
    "Calibration",
    "FlightPhases",
    "FlightRecord",
    "TelemetrySample",
    "VehicleCalibration",
    "fit_energy_model",
    "segment_flight",
]

HOVER_RADIUS_M = 5.0
"""A vehicle this close (horizontally) to the waypoint in progress is hovering."""
HOME_RADIUS_M = 5.0
"""On the return, this close to home the descent begins."""
TAKEOFF_MIN_ALT_M = 2.0
"""A flight that never climbs this high above home never took off."""
DESCENT_FRACTION = 0.9
"""Below this fraction of the flight altitude, after the takeoff, is the descent."""
MIN_USED_PCT = 10.0
"""Battery used (%) before ``remaining %`` says anything about the capacity."""
STILL_M_S = 0.5
"""Ground speed (m/s) at most which a vehicle inside the hover radius holds still."""

_CLIMB, _LEGS, _RETURN, _DESCENT = range(4)


@dataclass(frozen=True, slots=True, kw_only=True)
class TelemetrySample:
    """One decoded telemetry sample of a vehicle.

    ``time_s`` is the vehicle's clock (s; the simulator's clock when sped up),
    ``energy_consumed_j`` the battery's counter (J since the battery was full),
    ``east_m``/``north_m`` the horizontal ENU position around home,
    ``relative_alt_m`` the height above home, ``seq`` the mission item in
    progress (None before the vehicle said), ``remaining_pct`` the battery
    remaining (None if unknown).
    """

    time_s: float
    energy_consumed_j: float
    east_m: float
    north_m: float
    relative_alt_m: float
    seq: int | None = None
    remaining_pct: float | None = None

    def __post_init__(self) -> None:
        for name in ("time_s", "energy_consumed_j", "east_m", "north_m"):
            if not math.isfinite(getattr(self, name)):
                raise InvalidScenarioError(f"telemetry {name} is not finite")
        if not math.isfinite(self.relative_alt_m):
            raise InvalidScenarioError("telemetry relative_alt_m is not finite")
        if self.remaining_pct is not None and not 0 <= self.remaining_pct <= 100:
            raise InvalidScenarioError(
                f"battery remaining {self.remaining_pct} % is outside 0..100"
            )


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightRecord:
    """One vehicle's flight: its telemetry and what its mission was.

    ``waypoints_enu`` (K, 3) are the measurement waypoints in flying order,
    ``waypoint_seqs`` their mission seqs and ``holds_s`` their commanded
    holds; ``takeoff_seq``/``return_seq`` the NAV_TAKEOFF and RTL items.
    ``planned_length_m``, ``planned_energy_j`` and ``altitude_m`` are the
    plan's tour, energy (with the model it used) and flight altitude.
    ``capacity_j`` is the battery's capacity when the log told it. ``label``
    names the flight in messages (file and sysid).
    """

    label: str
    sysid: int
    samples: tuple[TelemetrySample, ...]
    waypoints_enu: FloatArray
    waypoint_seqs: tuple[int, ...]
    holds_s: tuple[float, ...]
    takeoff_seq: int
    return_seq: int
    altitude_m: float
    planned_length_m: float
    planned_energy_j: float
    capacity_j: float | None = None

    def __post_init__(self) -> None:
        k = len(self.waypoint_seqs)
        object.__setattr__(self, "waypoints_enu", readonly(self.waypoints_enu, (k, 3)))
        if len(self.holds_s) != k:
            raise InvalidScenarioError(
                f"{self.label}: {len(self.holds_s)} hold times for {k} waypoints"
            )
        if len(self.samples) < 2:
            raise InvalidScenarioError(
                f"{self.label}: {len(self.samples)} telemetry samples; a flight "
                "needs position and battery reports from takeoff to landing"
            )
        times = [s.time_s for s in self.samples]
        if any(b < a for a, b in itertools.pairwise(times)):
            raise InvalidScenarioError(f"{self.label}: sample times go backwards")
        if not self.takeoff_seq < self.return_seq:
            raise InvalidScenarioError(
                f"{self.label}: takeoff item {self.takeoff_seq} is not before "
                f"the return item {self.return_seq}"
            )
        if self.altitude_m <= 0 or not math.isfinite(self.altitude_m):
            raise InvalidScenarioError(f"{self.label}: altitude must be > 0 m")
        if self.capacity_j is not None and not self.capacity_j > 0:
            raise InvalidScenarioError(f"{self.label}: battery capacity must be > 0 J")


@dataclass(frozen=True, slots=True, kw_only=True)
class FlightPhases:
    """A flight cut into phases (see the module docstring); energies in J.

    ``*_m`` are horizontal metres flown in the phase, ``vertical_m`` the
    metres climbed plus descended, ``hover_time_s`` the time inside the
    hover radius, ``still_j``/``still_s`` the energy and time of its
    stationary part, ``hovers`` the waypoints hovered at and ``hold_s`` their
    commanded holds, summed.
    """

    travel_j: float
    travel_m: float
    hover_j: float
    hover_m: float
    hover_time_s: float
    still_j: float
    still_s: float
    hovers: int
    hold_s: float
    vertical_j: float
    vertical_horizontal_m: float
    vertical_m: float

    @property
    def total_j(self) -> float:
        return self.travel_j + self.hover_j + self.vertical_j


@dataclass(frozen=True, slots=True, kw_only=True)
class VehicleCalibration:
    """One flight's energies: planned (the plan's model), measured, predicted
    (the fitted model on the same planned tour), and its phases."""

    label: str
    sysid: int
    planned_j: float
    measured_j: float
    predicted_j: float
    phases: FlightPhases
    capacity_j: float | None
    capacity_source: str | None

    @property
    def error_pct(self) -> float:
        """Fitted model vs measured, % of measured."""
        return 100.0 * (self.predicted_j - self.measured_j) / self.measured_j

    @property
    def planned_error_pct(self) -> float:
        """The plan's model vs measured, % of measured."""
        return 100.0 * (self.planned_j - self.measured_j) / self.measured_j


@dataclass(frozen=True, slots=True, kw_only=True)
class Calibration:
    """The fitted :class:`EnergyModel` and how well it explains the flights.

    ``hover_s`` is the hold time ``model.measure_j`` is normalised to;
    ``hover_power_w`` and ``stop_overhead_j`` let e_p be rebuilt for another
    hold (``P * hold + overhead``); None without (stationary) hovers.
    ``budget_source`` says where ``model.budget_j`` came from.
    """

    model: EnergyModel
    hover_s: float
    hover_power_w: float | None
    stop_overhead_j: float | None
    budget_source: str
    vehicles: tuple[VehicleCalibration, ...]
    notes: tuple[str, ...] = field(default=())

    def __post_init__(self) -> None:
        if not self.vehicles:
            raise InvalidScenarioError("a calibration needs at least one flight")

    @property
    def residual_rms_j(self) -> float:
        """RMS of predicted - measured over the flights, J."""
        d = [v.predicted_j - v.measured_j for v in self.vehicles]
        return math.sqrt(sum(x * x for x in d) / len(d))

    @property
    def rms_error_pct(self) -> float:
        return math.sqrt(
            sum(v.error_pct**2 for v in self.vehicles) / len(self.vehicles)
        )

    @property
    def max_abs_error_pct(self) -> float:
        return max(abs(v.error_pct) for v in self.vehicles)


def _stages(flight: FlightRecord) -> list[int]:
    """The stage of each sample (module docstring), never going back."""
    wps = set(flight.waypoint_seqs)
    stage = _CLIMB
    out: list[int] = []
    low = DESCENT_FRACTION * flight.altitude_m
    for s in flight.samples:
        seq = s.seq
        if (
            stage == _CLIMB
            and seq is not None
            and seq > flight.takeoff_seq
            and (seq in wps or seq >= flight.return_seq)
            and s.relative_alt_m >= low
        ):
            stage = _LEGS
        if stage == _LEGS and seq is not None and seq >= flight.return_seq:
            stage = _RETURN
        if stage == _RETURN and math.hypot(s.east_m, s.north_m) <= HOME_RADIUS_M:
            stage = _DESCENT
        if stage in (_LEGS, _RETURN) and s.relative_alt_m < low:
            stage = _DESCENT
        out.append(stage)
    return out


def segment_flight(flight: FlightRecord) -> FlightPhases:
    """Cut ``flight`` into climb/travel/hover/descent (module docstring).

    Raises
    ------
    InvalidScenarioError
        The flight never took off, never left the takeoff, or did not land
        (the message names the flight's label).
    """
    samples = flight.samples
    top = max(s.relative_alt_m for s in samples)
    if top < TAKEOFF_MIN_ALT_M:
        raise InvalidScenarioError(
            f"{flight.label}: never took off (highest {top:.1f} m above home)"
        )
    stages = _stages(flight)
    if _LEGS not in stages and _RETURN not in stages:
        raise InvalidScenarioError(
            f"{flight.label}: the mission never went past the takeoff item; "
            "calibrate on flights that flew their mission"
        )
    last = samples[-1].relative_alt_m
    if last >= TAKEOFF_MIN_ALT_M:
        raise InvalidScenarioError(
            f"{flight.label}: the log ends {last:.1f} m above home, before the "
            "landing; calibrate on complete flights"
        )
    wp_index = {seq: k for k, seq in enumerate(flight.waypoint_seqs)}
    wp = flight.waypoints_enu
    travel_j = travel_m = hover_j = hover_m = hover_t = still_j = still_t = 0.0
    vert_j = vert_m = 0.0
    hovered: set[int] = set()
    for i in range(len(samples) - 1):
        a, b = samples[i], samples[i + 1]
        de = b.energy_consumed_j - a.energy_consumed_j
        dm = math.hypot(b.east_m - a.east_m, b.north_m - a.north_m)
        stage = stages[i]
        if stage in (_CLIMB, _DESCENT):
            vert_j += de
            vert_m += dm
            continue
        k = wp_index.get(a.seq) if stage == _LEGS and a.seq is not None else None
        if k is not None and (
            math.hypot(a.east_m - wp[k, 0], a.north_m - wp[k, 1]) <= HOVER_RADIUS_M
        ):
            hover_j += de
            hover_m += dm
            dt = b.time_s - a.time_s
            hover_t += dt
            if dt > 0 and dm <= STILL_M_S * dt:
                still_j += de
                still_t += dt
            hovered.add(k)
        else:
            travel_j += de
            travel_m += dm
    first_legs = next(i for i, st in enumerate(stages) if st != _CLIMB)
    ground = min(s.relative_alt_m for s in samples[: first_legs + 1])
    climbed = max(0.0, samples[first_legs].relative_alt_m - ground)
    descended = 0.0
    if _DESCENT in stages:
        start = stages.index(_DESCENT)
        tail = samples[start:]
        descended = max(
            0.0, tail[0].relative_alt_m - min(s.relative_alt_m for s in tail)
        )
    return FlightPhases(
        travel_j=travel_j,
        travel_m=travel_m,
        hover_j=hover_j,
        hover_m=hover_m,
        hover_time_s=hover_t,
        still_j=still_j,
        still_s=still_t,
        hovers=len(hovered),
        hold_s=sum(flight.holds_s[k] for k in hovered),
        vertical_j=vert_j,
        vertical_horizontal_m=vert_m,
        vertical_m=climbed + descended,
    )


def _capacity(flight: FlightRecord) -> tuple[float | None, str | None]:
    """The battery's capacity, J, and where it came from."""
    if flight.capacity_j is not None:
        return flight.capacity_j, "capacity parameter"
    for s in reversed(flight.samples):
        if s.remaining_pct is None:
            continue
        used = 100.0 - s.remaining_pct
        if used >= MIN_USED_PCT and s.energy_consumed_j > 0:
            return s.energy_consumed_j / (used / 100.0), "remaining %"
        break  # the last reading is the best one; earlier ones used less
    return None, None


def fit_energy_model(
    flights: Sequence[FlightRecord], *, hover_s: float, prior: EnergyModel
) -> Calibration:
    """Fit e_mo, e_p, vertical_j_per_m and e_eta from flights (module docstring).

    Parameters
    ----------
    flights
        One record per vehicle and flight; all are pooled.
    hover_s
        The hold (s) the fitted e_p is for, normally the plan's ``hover_s``.
    prior
        The model the flights were planned with: it keeps e_p when no flight
        hovered and e_eta when no battery reading tells the capacity.

    Raises
    ------
    InvalidScenarioError
        No flights, a flight that cannot be segmented (:func:`segment_flight`),
        no horizontal travel or no climb to fit, or no energy consumed.
    """
    if not flights:
        raise InvalidScenarioError("no flights to calibrate on")
    if not math.isfinite(hover_s) or hover_s < 0:
        raise InvalidScenarioError(f"hover_s must be >= 0, got {hover_s}")
    phases = [segment_flight(f) for f in flights]
    for f, p in zip(flights, phases, strict=True):
        if p.total_j <= 0:
            raise InvalidScenarioError(
                f"{f.label}: the battery reports no energy consumed during the "
                "flight (energy_consumed does not grow)"
            )
    notes: list[str] = []
    travel_j = sum(p.travel_j for p in phases)
    travel_m = sum(p.travel_m for p in phases)
    if travel_m < 1.0 or travel_j <= 0:
        raise InvalidScenarioError(
            "no horizontal travel between the waypoints to fit e_mo from"
        )
    e_mo = travel_j / travel_m
    vertical_m = sum(p.vertical_m for p in phases)
    if vertical_m < 1.0:
        raise InvalidScenarioError(
            "no climb or descent in the flights to fit vertical_j_per_m from"
        )
    vertical_j = sum(p.vertical_j - e_mo * p.vertical_horizontal_m for p in phases)
    vertical = max(0.0, vertical_j / vertical_m)
    hovers = sum(p.hovers for p in phases)
    hover_power: float | None = None
    overhead: float | None = None
    if hovers == 0:
        e_p = prior.measure_j
        notes.append("no measurement hover found: e_p kept from the plan")
    else:
        excess = sum(p.hover_j - e_mo * p.hover_m for p in phases)
        still_s = sum(p.still_s for p in phases)
        if still_s > 0:
            hover_power = sum(p.still_j for p in phases) / still_s
            held = sum(p.hold_s for p in phases)
            overhead = (excess - hover_power * held) / hovers
            e_p = max(0.0, hover_power * hover_s + overhead)
        else:  # no stationary sample: the energy per hover as it was flown
            e_p = max(0.0, excess / hovers)
            notes.append("no stationary hover sample: e_p not rescaled to hover_s")
    capacities = [_capacity(f) for f in flights]
    known = [(c, src) for c, src in capacities if c is not None and src is not None]
    if known:
        budget, source = min(known)
    else:
        budget, source = prior.budget_j, "plan (no battery reading)"
        notes.append(
            "no battery capacity in the log and under "
            f"{MIN_USED_PCT:g} % used: e_eta kept from the plan"
        )
    model = EnergyModel(
        move_j_per_m=e_mo, measure_j=e_p, budget_j=budget, vertical_j_per_m=vertical
    )
    vehicles = []
    for f, p, (cap, src) in zip(flights, phases, capacities, strict=True):
        vehicles.append(
            VehicleCalibration(
                label=f.label,
                sysid=f.sysid,
                planned_j=f.planned_energy_j,
                measured_j=p.total_j,
                predicted_j=route_energy_j(
                    f.planned_length_m,
                    len(f.waypoint_seqs),
                    model,
                    altitude_m=f.altitude_m,
                ),
                phases=p,
                capacity_j=cap,
                capacity_source=src,
            )
        )
    return Calibration(
        model=model,
        hover_s=hover_s,
        hover_power_w=hover_power,
        stop_overhead_j=overhead,
        budget_source=source,
        vehicles=tuple(vehicles),
        notes=tuple(notes),
    )
