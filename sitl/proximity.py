"""The simulator's own record of how close its vehicles came to each other.

From the truth, not from telemetry: every tick the server (and the tests'
in-memory simulator) hands :meth:`TruthSeparation.observe` each vehicle's
flight-model position (ENU metres around its own home), which this puts in one
frame (the first vehicle's home; the homes' offsets computed once, so
vehicles launched from different points compare correctly). Between two
ticks every vehicle moves on a straight line, so a pair's closest point in
the tick has a closed form. A pair counts while both vehicles are more than
:data:`MIN_HEIGHT_M` above their own homes at both ends of the tick.

The gcs measures the same from the vehicles' reports (``gcs.proximity``);
this is written separately on purpose, so that one cannot hide the other's
mistake.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from planner.geo import LocalFrame
from planner.types import GeoPoint

__all__ = ["MIN_HEIGHT_M", "ClosestApproach", "TruthSeparation"]

MIN_HEIGHT_M = 2.0

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True, kw_only=True)
class ClosestApproach:
    """Vehicles ``sysids`` ``distance_m`` apart at simulated time ``sim_s``,
    the point halfway between them at ``lat_deg``, ``lon_deg``, ``alt_m``
    (AMSL)."""

    sysids: tuple[int, int]
    distance_m: float
    sim_s: float
    lat_deg: float
    lon_deg: float
    alt_m: float

    def as_dict(self) -> dict[str, object]:
        return {
            "sysids": list(self.sysids),
            "distance_m": round(self.distance_m, 3),
            "sim_s": round(self.sim_s, 3),
            "lat_deg": round(self.lat_deg, 8),
            "lon_deg": round(self.lon_deg, 8),
            "alt_m": round(self.alt_m, 3),
        }

    def text(self) -> str:
        return (
            f"closest approach: sysid {self.sysids[0]} and {self.sysids[1]} "
            f"{self.distance_m:.1f} m apart at sim t={self.sim_s:.1f} s over "
            f"{self.lat_deg:.7f}, {self.lon_deg:.7f}, {self.alt_m:.1f} m AMSL"
        )


class TruthSeparation:
    """The closest approach of any two vehicles, from their true positions.

    ``homes``: each vehicle's home (sysid -> GeoPoint, AMSL altitude).
    """

    def __init__(
        self, homes: Mapping[int, GeoPoint], *, min_height_m: float = MIN_HEIGHT_M
    ) -> None:
        self.sysids = tuple(sorted(homes))
        self.min_height_m = min_height_m
        first = homes[self.sysids[0]] if self.sysids else None
        self._frame = None if first is None else LocalFrame(first)
        self._offsets = np.array(
            [
                self._frame.point_to_enu(homes[s]) if self._frame else (0, 0, 0)
                for s in self.sysids
            ],
            dtype=np.float64,
        ).reshape(-1, 3)
        self._last: tuple[float, npt.NDArray[np.float64], npt.NDArray[np.bool_]] | None
        self._last = None
        self._best: tuple[float, int, int, float, npt.NDArray[np.float64]] | None = None
        self.ticks = 0

    def observe(self, sim_s: float, positions: Mapping[int, Vec3]) -> None:
        """Every vehicle's position at simulated time ``sim_s`` (ENU metres
        around its own home: ``u`` is its height above it)."""
        if len(self.sysids) < 2:
            return
        local = np.array([positions[s] for s in self.sysids], dtype=np.float64)
        now = local + self._offsets
        up = local[:, 2] > self.min_height_m
        last, self._last = self._last, (sim_s, now, up)
        self.ticks += 1
        if last is None:
            return
        t0, before, up0 = last
        both = up & up0
        both_pairs = both[:, None] & both[None, :]
        np.fill_diagonal(both_pairs, False)
        if not both_pairs.any():
            return
        r0 = before[:, None, :] - before[None, :, :]
        r1 = now[:, None, :] - now[None, :, :]
        dr = r1 - r0
        dd = np.einsum("ijk,ijk->ij", dr, dr)
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(dd > 0, -np.einsum("ijk,ijk->ij", r0, dr) / dd, 0.0)
        f = np.clip(np.nan_to_num(f), 0.0, 1.0)
        r = r0 + f[:, :, None] * dr
        d = np.linalg.norm(r, axis=2)
        d = np.where(both_pairs, d, np.inf)
        i, j = np.unravel_index(int(np.argmin(d)), d.shape)
        dist = float(d[i, j])
        if self._best is not None and dist >= self._best[0]:
            return
        ff = float(f[i, j])
        a, b = min(int(i), int(j)), max(int(i), int(j))
        mid = (
            (before[a] + ff * (now[a] - before[a]))
            + (before[b] + ff * (now[b] - before[b]))
        ) / 2
        self._best = (dist, a, b, t0 + ff * (sim_s - t0), mid)

    @property
    def closest(self) -> ClosestApproach | None:
        """The closest approach so far (None: never two vehicles airborne)."""
        if self._best is None or self._frame is None:
            return None
        dist, a, b, t, mid = self._best
        lat, lon, alt = (float(v) for v in self._frame.to_geodetic(mid))
        return ClosestApproach(
            sysids=(self.sysids[a], self.sysids[b]),
            distance_m=dist,
            sim_s=t,
            lat_deg=lat,
            lon_deg=lon,
            alt_m=alt,
        )
