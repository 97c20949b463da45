"""WGS84 geodetic <-> local ENU (east, north, up) metres around an origin.

One pyproj transformer per frame, built from a ``cart -> topocentric``
pipeline; nobody else in the project calls pyproj, so axis-order mistakes can
only happen here. Geodetic inputs are ``(lat_deg, lon_deg, h_m)`` with ``h_m``
ellipsoidal height in metres (we treat the AMSL/ellipsoid difference as a
constant offset that cancels inside a frame); outputs of ``to_enu`` are metres.
"""

from __future__ import annotations

import numpy as np
import numpy.typing as npt
from pyproj import Transformer

from planner.types import FloatArray, GeoPoint

__all__ = ["LocalFrame"]


class LocalFrame:
    """A local tangent-plane frame with its origin at ``origin`` (ENU = 0, 0, 0).

    Both conversions take and return ``(N, 3)`` arrays (a single ``(3,)`` point
    works too and comes back as ``(3,)``). Inputs are never modified.
    """

    __slots__ = ("_transformer", "origin")

    def __init__(self, origin: GeoPoint) -> None:
        self.origin = origin
        self._transformer = Transformer.from_pipeline(
            "+proj=pipeline +step +proj=cart +ellps=WGS84 "
            "+step +proj=topocentric +ellps=WGS84 "
            f"+lat_0={origin.lat_deg!r} +lon_0={origin.lon_deg!r} +h_0={origin.alt_m!r}"
        )

    def to_enu(self, lat_lon_h: npt.ArrayLike) -> FloatArray:
        """``(N, 3)`` of (lat_deg, lon_deg, h_m) -> ``(N, 3)`` of (east, north, up) m."""
        pts = np.asarray(lat_lon_h, dtype=np.float64)
        flat = np.atleast_2d(pts)
        # pyproj's cart step wants lon, lat order.
        e, n, u = self._transformer.transform(flat[:, 1], flat[:, 0], flat[:, 2])
        out = np.column_stack([e, n, u]).astype(np.float64)
        return out[0] if pts.ndim == 1 else out

    def to_geodetic(self, enu: npt.ArrayLike) -> FloatArray:
        """``(N, 3)`` of (east, north, up) m -> ``(N, 3)`` of (lat_deg, lon_deg, h_m)."""
        pts = np.asarray(enu, dtype=np.float64)
        flat = np.atleast_2d(pts)
        lon, lat, h = self._transformer.transform(
            flat[:, 0], flat[:, 1], flat[:, 2], direction="INVERSE"
        )
        out = np.column_stack([lat, lon, h]).astype(np.float64)
        return out[0] if pts.ndim == 1 else out

    def point_to_enu(self, p: GeoPoint) -> FloatArray:
        """One GeoPoint -> ``(3,)`` ENU metres."""
        return self.to_enu([p.lat_deg, p.lon_deg, p.alt_m])

    def enu_to_point(self, enu: npt.ArrayLike) -> GeoPoint:
        """One ``(3,)`` ENU point -> GeoPoint."""
        lat, lon, h = (float(v) for v in self.to_geodetic(enu))
        return GeoPoint(lat_deg=lat, lon_deg=lon, alt_m=h)
