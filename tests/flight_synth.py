"""Synthetic flights whose energy is known exactly (a constant-power model).

A vehicle draws ``ground_w`` armed on the ground, ``hover_w`` while climbing,
descending and holding, ``cruise_w`` while cruising at ``speed_m_s``. Each
segment is sampled every ``dt_s`` and at both ends, with the energy counter
integrated exactly, so the truth of any plan is ``energy_j(...)``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from planner.calibration import FlightRecord, TelemetrySample
from planner.energy import closed_tour_length_m


@dataclass(frozen=True, kw_only=True)
class Truth:
    cruise_w: float = 350.0
    hover_w: float = 380.0
    ground_w: float = 40.0
    speed_m_s: float = 10.0
    climb_m_s: float = 2.5
    descent_m_s: float = 1.5
    ground_s: float = 6.0
    """Armed on the ground, before takeoff and again after landing."""
    capacity_j: float = 400_000.0

    @property
    def move_j_per_m(self) -> float:
        return self.cruise_w / self.speed_m_s

    def vertical_j_per_m(self, altitude_m: float) -> float:
        """The model's constant: climb + descent + ground, per vertical metre."""
        up = self.hover_w * altitude_m / self.climb_m_s
        down = self.hover_w * altitude_m / self.descent_m_s
        return (up + down + 2 * self.ground_w * self.ground_s) / (2 * altitude_m)

    def energy_j(
        self, waypoints_xy: np.ndarray, hold_s: float, altitude_m: float
    ) -> float:
        """The exact energy of flying this tour (what the model must predict)."""
        length = closed_tour_length_m(waypoints_xy)
        return (
            self.move_j_per_m * length
            + self.hover_w * hold_s * len(waypoints_xy)
            + self.vertical_j_per_m(altitude_m) * 2 * altitude_m
        )


@dataclass(frozen=True)
class Point:
    time_s: float
    energy_j: float
    east_m: float
    north_m: float
    alt_m: float
    seq: int


def fly(
    truth: Truth,
    waypoints_xy: Sequence[Sequence[float]],
    *,
    altitude_m: float = 100.0,
    hold_s: float = 2.0,
    dt_s: float = 0.25,
    first_wp_seq: int = 2,
    energy_at_start_j: float = 500.0,
) -> list[Point]:
    """The flight's samples (ArduPilot numbering: takeoff seq 1, RTL after the wps)."""
    pts: list[Point] = []
    t, e = 0.0, energy_at_start_j
    pos = np.zeros(3)
    takeoff = first_wp_seq - 1
    rtl = first_wp_seq + len(waypoints_xy)

    def segment(duration: float, power: float, to: np.ndarray, seq: int) -> None:
        nonlocal t, e, pos
        n = max(1, math.ceil(duration / dt_s))
        start = pos.copy()
        for k in range(1, n + 1):
            f = k / n
            p = start + f * (to - start)
            pts.append(Point(t + f * duration, e + f * duration * power, *p, seq))
        t += duration
        e += duration * power
        pos = to.copy()

    pts.append(Point(t, e, 0.0, 0.0, 0.0, 0))
    segment(truth.ground_s, truth.ground_w, pos, takeoff)
    top = np.array([0.0, 0.0, altitude_m])
    segment(altitude_m / truth.climb_m_s, truth.hover_w, top, takeoff)
    for i, (x, y) in enumerate(waypoints_xy):
        to = np.array([x, y, altitude_m])
        d = float(np.linalg.norm(to[:2] - pos[:2]))
        segment(d / truth.speed_m_s, truth.cruise_w, to, first_wp_seq + i)
        segment(hold_s, truth.hover_w, to, first_wp_seq + i)
    d = float(np.linalg.norm(pos[:2]))
    segment(d / truth.speed_m_s, truth.cruise_w, top, rtl)
    segment(altitude_m / truth.descent_m_s, truth.hover_w, np.zeros(3), rtl)
    # ArduPilot resets MISSION_CURRENT to 0 once it disarms
    segment(truth.ground_s, truth.ground_w, np.zeros(3), 0)
    return pts


def record(
    truth: Truth,
    waypoints_xy: Sequence[Sequence[float]],
    *,
    altitude_m: float = 100.0,
    hold_s: float = 2.0,
    dt_s: float = 0.25,
    sysid: int = 1,
    planned_energy_j: float = 1.0,
    remaining: bool = True,
) -> FlightRecord:
    """A planner.calibration.FlightRecord of the synthetic flight."""
    pts = fly(truth, waypoints_xy, altitude_m=altitude_m, hold_s=hold_s, dt_s=dt_s)
    wp = np.array([[x, y, altitude_m] for x, y in waypoints_xy]).reshape(-1, 3)
    samples = tuple(
        TelemetrySample(
            time_s=p.time_s,
            energy_consumed_j=p.energy_j,
            east_m=float(p.east_m),
            north_m=float(p.north_m),
            relative_alt_m=float(p.alt_m),
            seq=p.seq,
            remaining_pct=100.0 * (1 - p.energy_j / truth.capacity_j)
            if remaining
            else None,
        )
        for p in pts
    )
    k = len(waypoints_xy)
    return FlightRecord(
        label=f"synthetic sysid {sysid}",
        sysid=sysid,
        samples=samples,
        waypoints_enu=wp,
        waypoint_seqs=tuple(range(2, 2 + k)),
        holds_s=(hold_s,) * k,
        takeoff_seq=1,
        return_seq=2 + k,
        altitude_m=altitude_m,
        planned_length_m=closed_tour_length_m(wp),
        planned_energy_j=planned_energy_j,
    )
