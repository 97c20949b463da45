"""Target localization from RSSI: invert eq. 1, trilaterate by eq. 2 (paper Sec. III).

The pipeline, for one target:

1. **Per-hover averaging** (:func:`average_hover`). The samples one vehicle
   takes of one beacon during one measurement hover are averaged *in the dBm
   domain*, then the mean is turned into a range. Shadowing is Gaussian in dB
   (log-normal in power and in range), so the mean of the dBm samples is the
   maximum-likelihood estimate of the hover's path loss and its inversion is
   the median-unbiased range. Averaging ranges (or milliwatts) instead would be
   biased by the convexity of ``10**(x / (10 λ))``: a factor
   ``exp((sigma ln 10 / (10 λ))**2 / 2)``, +6 % in range for sigma = 3 dB, λ = 2.
   The receiver position of a hover is the component-wise *median* of its
   samples' geotags: a hovering vehicle is stationary, and the median ignores
   the few geotags at the hover's edges that a GCS interpolating between a
   fix inside the hover and one on the leg drags along the leg (seen with
   sparse GLOBAL_POSITION_INT at high simulator speedups).
2. **RSSI -> range** (:func:`rssi_to_range_m`): eq. 1,
   ``P_r(d) = P0 - 10 λ log10(d / d0)``, solved for ``d``.
3. **Closed form** (:func:`closed_form_enu`): eq. 2's three sphere equations;
   subtracting their mean leaves a linear system whose solution is a line
   (the anchors are at flight altitude, so the line is near vertical), and
   the spheres cut that line in two points mirrored about the anchors'
   plane. Fig. 3: the target is on the ground and the UAVs at flight
   altitude, so the root *below* the UAVs is kept. When the target's height is
   known (``ground_z_m``, the CSV altitude), the horizontal ranges to that
   height give a 2-D linear system instead.
4. **Least-squares refinement** (:func:`trilaterate`): maximum likelihood for
   Gaussian dB noise, i.e. minimise ``Σ_k w_k (10 λ log10(|x - a_k| / d_k))²``
   over the unknown coordinates (horizontal only when the height is known,
   else all three with ``z`` bounded below the lowest UAV), started from the
   closed form (scipy's trust-region reflective solver).
5. **Covariance**: the inverse Fisher information of the same model,
   ``(Σ_k J_kᵀ J_k / sigma_k²)⁻¹`` with ``J_k = 10 λ / ln 10 · (x - a_k)ᵀ / |x - a_k|²``
   and ``sigma_k² = sigma² / n_k + floor²`` (``n_k`` samples of independent shadowing
   sigma dB average down; the floor, e.g. quantization step / √12, does not).
   With a :class:`planner.crlb.RadioModel` (``LocalizeParams.model``) the
   same solve is the maximum-likelihood (MAP for the beacon's P0 and exponent
   deviations) estimate under that model instead: the hover means are
   ``N(μ(x, b, δλ), C)`` with ``C`` the correlated-shadowing covariance of
   :func:`planner.crlb.hover_covariance_db2` (shadowing shared between
   nearby hovers and not averaged down within one), the residuals whitened
   by ``C``'s Cholesky factor, the P0 offset ``b`` and exponent offset ``δλ``
   solved for with their priors; the covariance is the inverse of
   :func:`planner.crlb.information_matrix` at the fix.
   The reported 1-sigma horizontal error :attr:`Fix.error_m` is the radius of the
   circle that holds 68.27 % of the horizontal error distribution
   ``N(0, Σ_xy)`` (the probability of a 1-sigma interval in one dimension), so
   over many targets it should cover the actual error about 68 % of the time.

Every function is pure and works in ENU metres of a
:class:`planner.geo.LocalFrame` chosen by the caller. Statuses: ``"ok"``,
``"too-few-measurements"`` (fewer than three distinct anchors),
``"degenerate-geometry"`` (anchors on a line, or a direction the geometry
cannot resolve, such as the height of a target in the UAVs' plane), ``"no-convergence"`` (the solver failed or ran
away).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np
import numpy.typing as npt

from planner.crlb import RadioModel, hover_covariance_db2, information_matrix
from planner.errors import InvalidScenarioError
from planner.types import FloatArray, PathLossModel, readonly

__all__ = [
    "COVERAGE_1SIGMA",
    "Fix",
    "FixStatus",
    "Hover",
    "HoverRange",
    "LocalizeParams",
    "average_hover",
    "closed_form_enu",
    "error_radius_m",
    "geometry_problem",
    "locate",
    "pooled_sigma_db",
    "range_to_rssi_dbm",
    "rssi_to_range_m",
    "trilaterate",
]

FixStatus = Literal[
    "ok", "too-few-measurements", "degenerate-geometry", "no-convergence"
]

COVERAGE_1SIGMA = math.erf(1.0 / math.sqrt(2.0))
"""0.6827: the probability mass of a 1-sigma interval of a normal distribution."""

_MIN_ANCHORS = 3
# Anchors whose horizontal spread is thinner than this fraction of their
# extent are "on a line": the mirror image across the line fits as well.
_COLLINEAR_RATIO = 1e-3
# A geometry matrix (sum of outer products of the unit vectors from the UAVs
# to the target) worse conditioned than this leaves a direction unresolved:
# 1e6 means some direction is seen 1000 times less well than the best one.
_MAX_CONDITION = 1e6
# The matched estimator tries several starts from this many distinct
# positions on (fewer: one start; see _trilaterate_model).
_MULTI_START_POSITIONS = 6
# Keep the free-height root at least this far below the lowest UAV.
_BELOW_M = 1e-3


def rssi_to_range_m(rssi_dbm: npt.ArrayLike, radio: PathLossModel) -> FloatArray:
    """Invert eq. 1: ``d = d0 · 10**((P0 - P_r) / (10 λ))`` metres.

    Parameters
    ----------
    rssi_dbm
        Received power(s) ``P_r`` in dBm.
    radio
        The path-loss model (P0 dBm at d0 m, exponent λ).
    """
    p = np.asarray(rssi_dbm, dtype=np.float64)
    return np.asarray(
        radio.d0_m * 10.0 ** ((radio.p0_dbm - p) / (10.0 * radio.exponent)),
        dtype=np.float64,
    )


def range_to_rssi_dbm(range_m: npt.ArrayLike, radio: PathLossModel) -> FloatArray:
    """Eq. 1 forward, ``P0 - 10 λ log10(d / d0)`` dBm (for tests and plots)."""
    d = np.asarray(range_m, dtype=np.float64)
    return np.asarray(
        radio.p0_dbm - 10.0 * radio.exponent * np.log10(d / radio.d0_m),
        dtype=np.float64,
    )


@dataclass(frozen=True, slots=True, kw_only=True)
class Hover:
    """The samples of one beacon taken by one vehicle during one measurement hover.

    ``receivers_enu`` (K, 3) holds each sample's geotag in ENU metres and
    ``rssi_dbm`` (K,) its received power.
    """

    sysid: int
    anchor: int
    receivers_enu: FloatArray
    rssi_dbm: FloatArray

    def __post_init__(self) -> None:
        rssi = readonly(self.rssi_dbm, (None,))
        if rssi.size == 0:
            raise InvalidScenarioError(
                f"hover of sysid {self.sysid} at anchor {self.anchor} has no samples"
            )
        recv = readonly(self.receivers_enu, (rssi.size, 3))
        if not (np.all(np.isfinite(rssi)) and np.all(np.isfinite(recv))):
            raise InvalidScenarioError(
                f"hover of sysid {self.sysid} at anchor {self.anchor} has a "
                "non-finite sample"
            )
        object.__setattr__(self, "rssi_dbm", rssi)
        object.__setattr__(self, "receivers_enu", recv)


@dataclass(frozen=True, slots=True, kw_only=True)
class HoverRange:
    """One hover reduced to one measurement: median position, mean dBm, range.

    ``spread_db`` is the sample standard deviation of the hover's dBm values
    (0 for a single sample).
    """

    sysid: int
    anchor: int
    receiver_enu: FloatArray
    rssi_dbm: float
    range_m: float
    samples: int
    spread_db: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "receiver_enu", readonly(self.receiver_enu, (3,)))


def average_hover(hover: Hover, radio: PathLossModel) -> HoverRange:
    """Average one hover in the dBm domain, then invert eq. 1 (see module docstring).

    The receiver position is the median of the samples' geotags.
    """
    mean_dbm = float(np.mean(hover.rssi_dbm))
    k = int(hover.rssi_dbm.size)
    spread = float(np.std(hover.rssi_dbm, ddof=1)) if k > 1 else 0.0
    return HoverRange(
        sysid=hover.sysid,
        anchor=hover.anchor,
        receiver_enu=np.median(hover.receivers_enu, axis=0),
        rssi_dbm=mean_dbm,
        range_m=float(rssi_to_range_m(mean_dbm, radio)),
        samples=k,
        spread_db=spread,
    )


def pooled_sigma_db(hovers: Iterable[Hover]) -> float | None:
    """The per-sample shadowing sigma (dB) estimated from the scatter inside hovers.

    Pooled within-hover standard deviation,
    ``sqrt(Σ_h Σ_j (P_hj - mean_h)² / Σ_h (n_h - 1))``; ``None`` when no hover
    has two samples. Inside one hover the distance is constant, so the
    scatter is the shadowing alone.
    """
    ss = 0.0
    dof = 0
    for h in hovers:
        n = int(h.rssi_dbm.size)
        if n > 1:
            ss += float(np.sum((h.rssi_dbm - np.mean(h.rssi_dbm)) ** 2))
            dof += n - 1
    return math.sqrt(ss / dof) if dof else None


@dataclass(frozen=True, slots=True, kw_only=True)
class LocalizeParams:
    """How measurements become fixes.

    ``sigma_db`` is the per-sample shadowing sigma in dB (``None``: estimate it
    with :func:`pooled_sigma_db` from the hovers given to :func:`locate`);
    ``floor_db`` a per-hover error that averaging does not remove
    (quantization step / √12, calibration of P0). ``model``, when given,
    replaces all three: the estimate is the maximum likelihood under that
    radio model (correlated shadowing, fading, P0 and exponent estimated;
    module docstring), and its ``path_loss`` replaces ``radio``.
    """

    radio: PathLossModel = field(default_factory=PathLossModel)
    sigma_db: float | None = None
    floor_db: float = 0.0
    model: RadioModel | None = None

    def __post_init__(self) -> None:
        for name in ("sigma_db", "floor_db"):
            value = getattr(self, name)
            if value is not None and (not math.isfinite(value) or value < 0):
                raise InvalidScenarioError(f"{name} must be >= 0, got {value!r}")


@dataclass(frozen=True, slots=True, kw_only=True)
class Fix:
    """The located target (ENU metres of the caller's frame) and how good it is.

    Only a fix with status ``"ok"`` is a location. Otherwise
    ``position_enu`` is ``None``, or (``"no-convergence"``,
    ``"degenerate-geometry"`` found after solving) the closed-form guess or
    unresolved solution, for diagnosis only. ``covariance_enu_m2`` (3, 3) is
    set for ``"ok"`` fixes with a known sigma; when the height was given its
    ``z`` row and column are zero. ``error_m`` is the 68.27 % horizontal error radius
    (NaN if unknown), ``residual_m`` the RMS of ``|x - a_k| - d_k`` over the
    hovers, ``samples`` the RSSI samples used. ``p0_offset_db`` and
    ``exponent_offset`` are the estimated deviations of the beacon's P0 and
    exponent from the nominal ones (0 when the model does not estimate them).
    """

    status: FixStatus
    position_enu: FloatArray | None
    covariance_enu_m2: FloatArray | None
    error_m: float
    residual_m: float
    sigma_db: float
    samples: int
    hovers: tuple[HoverRange, ...]
    detail: str = ""
    p0_offset_db: float = 0.0
    exponent_offset: float = 0.0

    def __post_init__(self) -> None:
        if self.position_enu is not None:
            object.__setattr__(self, "position_enu", readonly(self.position_enu, (3,)))
        if self.covariance_enu_m2 is not None:
            object.__setattr__(
                self, "covariance_enu_m2", readonly(self.covariance_enu_m2, (3, 3))
            )


def error_radius_m(
    covariance_xy_m2: npt.ArrayLike, coverage: float = COVERAGE_1SIGMA
) -> float:
    """Radius of the circle holding ``coverage`` of ``N(0, Σ)`` in the plane.

    For ``e ~ N(0, diag(λ1, λ2))`` (the eigenvalues of Σ),
    ``P(|e| <= r) = (1 / 2π) ∫ 1 - exp(-r² / (2 q(θ))) dθ`` with
    ``q(θ) = λ1 cos²θ + λ2 sin²θ``; the integrand is smooth and periodic, so
    the trapezoidal rule is spectrally accurate; the radius is found by
    bisection between the two circular cases.
    """
    cov = np.asarray(covariance_xy_m2, dtype=np.float64)
    lam = np.clip(np.linalg.eigvalsh(0.5 * (cov + cov.T)), 0.0, None)
    if lam[-1] <= 0.0:
        return 0.0
    theta = np.linspace(0.0, math.pi, 512, endpoint=False)
    q = lam[0] * np.cos(theta) ** 2 + lam[1] * np.sin(theta) ** 2
    q = np.maximum(q, lam[-1] * 1e-18)

    def excess(r: float) -> float:
        return float(np.mean(1.0 - np.exp(-(r * r) / (2.0 * q)))) - coverage

    k = math.sqrt(-2.0 * math.log(1.0 - coverage))
    lo = k * math.sqrt(lam[0]) * 0.999
    hi = k * math.sqrt(lam[1]) * 1.001
    if excess(lo) >= 0.0:
        return lo
    # scipy loads on first use, so `gcs locate --help` does not pay for it.
    from scipy.optimize import brentq

    return float(brentq(excess, lo, hi, xtol=1e-12 * hi, rtol=1e-12))


def _is_collinear(anchors_enu: FloatArray) -> bool:
    xy = anchors_enu[:, :2] - np.mean(anchors_enu[:, :2], axis=0)
    s = np.linalg.svd(xy, compute_uv=False)
    return bool(s[0] <= 0.0 or s[1] <= _COLLINEAR_RATIO * s[0])


def _unresolved(receivers_enu: FloatArray, target_enu: FloatArray, free: int) -> bool:
    """Whether the directions from the receivers to the target leave one of the
    ``free`` coordinates (2: horizontal, height known; 3: all) unresolved."""
    diff = target_enu - receivers_enu
    dist2 = np.maximum(np.sum(diff * diff, axis=1), 1e-18)
    unit = diff[:, :free] / np.sqrt(dist2)[:, None]
    return bool(np.linalg.cond(unit.T @ unit) > _MAX_CONDITION)


def geometry_problem(
    receivers_enu: npt.ArrayLike,
    target_enu: npt.ArrayLike,
    *,
    height_known: bool = True,
) -> str | None:
    """Why :func:`trilaterate` would call this geometry degenerate, or None.

    The tests :func:`trilaterate` applies (``"degenerate-geometry"``), here on
    planned positions before a flight: the receivers ``(K, 3)`` on a line
    (horizontal spread thinner than 1e-3 of its extent; two or three at one
    point included), or the directions from them to ``target_enu`` ``(3,)``
    leaving a coordinate unresolved (condition number over 1e6: the target
    far outside a small triangle, or, with ``height_known`` False, in the
    receivers' plane).
    """
    a = np.asarray(receivers_enu, dtype=np.float64).reshape(-1, 3)
    x = np.asarray(target_enu, dtype=np.float64).reshape(3)
    if _is_collinear(a):
        return "the measurement positions are on a line"
    if _unresolved(a, x, 2 if height_known else 3):
        return (
            "the geometry leaves a direction unresolved (target in the UAVs' "
            "plane, or far outside their triangle)"
        )
    return None


def closed_form_enu(
    anchors_enu: npt.ArrayLike,
    ranges_m: npt.ArrayLike,
    *,
    ground_z_m: float | None = None,
) -> FloatArray:
    """Solve eq. 2 in closed form; keep the root below the UAVs (Fig. 3).

    With ``n >= 3`` anchors ``a_i`` and ranges ``d_i``, subtracting the mean
    of the sphere equations ``|x - a_i|² = d_i²`` leaves the linear system
    ``-2 (a_i - ā)·(x - ā) = d_i² - mean(d²) - |a_i - ā|² + mean(|a - ā|²)``.
    Its two dominant singular directions fix ``x`` up to a line; the mean
    sphere equation cuts the line in two roots, and the one with the lower
    ``z`` is the target (the other is its mirror above the anchors). When the
    spheres miss the line (noisy ranges) the closest point is returned. With
    ``ground_z_m`` the same is done in 2-D with the horizontal ranges
    ``sqrt(d_i² - (z - z_i)²)`` (clamped at 0).

    Raises
    ------
    InvalidScenarioError
        Fewer than three anchors, or shapes that do not match.
    """
    a = readonly(anchors_enu, (None, 3))
    d = readonly(ranges_m, (a.shape[0],))
    if a.shape[0] < _MIN_ANCHORS:
        raise InvalidScenarioError(
            f"trilateration needs at least 3 anchors, got {a.shape[0]}"
        )
    if ground_z_m is not None:
        rho2 = np.maximum(d**2 - (ground_z_m - a[:, 2]) ** 2, 0.0)
        pts, r2 = a[:, :2], rho2
    else:
        pts, r2 = a, d**2
    c = np.mean(pts, axis=0)
    b = pts - c
    bb = np.sum(b * b, axis=1)
    lhs = -2.0 * b
    rhs = r2 - np.mean(r2) - bb + np.mean(bb)
    u, s, vt = np.linalg.svd(lhs, full_matrices=True)
    keep = 2
    p = vt[:keep].T @ ((u[:, :keep].T @ rhs) / s[:keep])
    if ground_z_m is not None:
        xy = c + p
        return readonly([xy[0], xy[1], ground_z_m], (3,))
    v = vt[2]
    t2 = float(np.mean(r2) - np.mean(bb) - p @ p)
    t = math.sqrt(t2) if t2 > 0.0 else 0.0
    root_a = c + p + t * v
    root_b = c + p - t * v
    return readonly(root_a if root_a[2] <= root_b[2] else root_b, (3,))


def _no_fix(
    status: FixStatus,
    detail: str,
    pos: FloatArray | None,
    *,
    sigma_db: float,
    samples: int,
    hovers: tuple[HoverRange, ...],
) -> Fix:
    """A target not located (``status``, why), with what it was tried from."""
    return Fix(
        status=status,
        position_enu=pos,
        covariance_enu_m2=None,
        error_m=math.nan,
        residual_m=math.nan,
        sigma_db=sigma_db,
        samples=samples,
        hovers=hovers,
        detail=detail,
    )


def _least_squares(
    resid: Callable[[FloatArray], FloatArray],
    x0: FloatArray,
    jac: Callable[[FloatArray], FloatArray],
    lower: FloatArray,
    upper: FloatArray,
) -> Any:
    """scipy's trust-region reflective solve, as every fit here runs it (scipy
    imported here: ``import planner`` stays light)."""
    from scipy.optimize import least_squares

    return least_squares(
        resid,
        x0,
        jac=jac,
        bounds=(lower, upper),
        method="trf",
        xtol=1e-12,
        ftol=1e-12,
        gtol=1e-12,
        max_nfev=1000,
    )


def trilaterate(
    ranges: Sequence[HoverRange],
    *,
    radio: PathLossModel = PathLossModel(),  # noqa: B008 - frozen, harmless
    sigma_db: float,
    floor_db: float = 0.0,
    ground_z_m: float | None = None,
    model: RadioModel | None = None,
) -> Fix:
    """Locate one target from its averaged hovers: closed form, then refinement.

    Parameters
    ----------
    ranges
        The target's hovers (:func:`average_hover`), one per (vehicle, anchor).
    radio
        Eq. 1 model, used for the log-domain residuals and the covariance.
    sigma_db
        Per-sample shadowing sigma in dB (0 = exact ranges: covariance 0; NaN =
        unknown: no covariance, ``error_m`` NaN).
    floor_db
        Per-hover dB error that averaging does not remove.
    ground_z_m
        The target's known height (ENU z), or ``None`` to solve for it below
        the UAVs.
    model
        The radio model to be the maximum likelihood of (module docstring,
        step 5); ``sigma_db`` is then only reported.

    Returns
    -------
    Fix
        With one of the statuses of the module docstring.
    """
    hovers = tuple(ranges)
    used = sum(h.samples for h in hovers)

    def fail(status: FixStatus, detail: str, pos: FloatArray | None = None) -> Fix:
        return _no_fix(
            status, detail, pos, sigma_db=sigma_db, samples=used, hovers=hovers
        )

    anchors_seen = {h.anchor for h in hovers}
    if len(anchors_seen) < _MIN_ANCHORS:
        return fail(
            "too-few-measurements",
            f"{len(anchors_seen)} distinct anchor(s) measured; trilateration needs 3",
        )
    a = np.array([h.receiver_enu for h in hovers], dtype=np.float64)
    d = np.array([h.range_m for h in hovers], dtype=np.float64)
    n = np.array([h.samples for h in hovers], dtype=np.float64)
    if _is_collinear(a):
        return fail("degenerate-geometry", "the measurement positions are on a line")
    start = closed_form_enu(a, d, ground_z_m=ground_z_m)

    if model is not None:
        cov_db = hover_covariance_db2(a, n, model, floor_db=floor_db)
        if np.any(np.diag(cov_db) > 0):
            return _trilaterate_model(
                hovers, a, n, start, model, cov_db, floor_db, ground_z_m, sigma_db
            )
    known = math.isfinite(sigma_db)
    var_k = (sigma_db**2 if known else 0.0) / n + floor_db**2
    # Relative weights for the solve; with no (known) noise, weight by samples.
    w = 1.0 / var_k if np.all(var_k > 0) else n
    sw = np.sqrt(w / np.max(w))
    gain = 10.0 * radio.exponent / math.log(10.0)
    free = 2 if ground_z_m is not None else 3

    def full(x: FloatArray) -> FloatArray:
        if ground_z_m is None:
            return x
        return np.array([x[0], x[1], ground_z_m], dtype=np.float64)

    def resid(x: FloatArray) -> FloatArray:
        dist = np.linalg.norm(full(x) - a, axis=1)
        out: FloatArray = sw * gain * np.log(np.maximum(dist, 1e-9) / d)
        return out

    def jac(x: FloatArray) -> FloatArray:
        diff = full(x) - a
        dist2 = np.maximum(np.sum(diff * diff, axis=1), 1e-18)
        out: FloatArray = (sw * gain / dist2)[:, None] * diff[:, :free]
        return out

    x0 = start[:free].copy()
    if ground_z_m is None:
        top = float(np.min(a[:, 2])) - _BELOW_M
        x0[2] = min(x0[2], top - _BELOW_M)
        lower = np.full(3, -np.inf)
        upper = np.array([np.inf, np.inf, top])
    else:
        lower = np.full(2, -np.inf)
        upper = np.full(2, np.inf)
    try:
        sol = _least_squares(resid, x0, jac, lower, upper)
    except (ValueError, np.linalg.LinAlgError) as err:
        return fail("no-convergence", f"least squares failed: {err}", start)
    x = np.asarray(sol.x, dtype=np.float64)
    reach = float(np.max(d)) + float(np.max(np.linalg.norm(a - a.mean(axis=0), axis=1)))
    if (
        sol.status <= 0
        or not np.all(np.isfinite(x))
        or np.linalg.norm(full(x)[:2] - a[:, :2].mean(axis=0)) > 10.0 * reach
    ):
        return fail("no-convergence", f"least squares: {sol.message}", start)
    pos = full(x)
    if ground_z_m is None and sol.active_mask[2] != 0:
        return fail(
            "degenerate-geometry",
            "the best fit is at the UAVs' height: the target's height (and so "
            "its mirror root) cannot be resolved",
            pos,
        )

    diff = pos - a
    dist2 = np.sum(diff * diff, axis=1)
    j = (gain / dist2)[:, None] * diff[:, :free]
    # Geometry alone: the directions from the UAVs to the target. A direction
    # in which they barely change (target in the UAVs' plane, or far outside
    # a small triangle) cannot be resolved whatever the noise.
    if _unresolved(a, pos, free):
        return fail(
            "degenerate-geometry",
            "the geometry leaves a direction unresolved (target in the UAVs' "
            "plane, or far outside their triangle)",
            pos,
        )
    cov: FloatArray | None = np.zeros((3, 3))
    if not known:
        cov = None
    elif np.all(var_k > 0):
        cov = np.zeros((3, 3))
        cov[:free, :free] = np.linalg.inv(j.T @ (j / var_k[:, None]))
    residual = float(np.sqrt(np.mean((np.sqrt(dist2) - d) ** 2)))
    return Fix(
        status="ok",
        position_enu=pos,
        covariance_enu_m2=cov,
        error_m=math.nan if cov is None else error_radius_m(cov[:2, :2]),
        residual_m=residual,
        sigma_db=sigma_db,
        samples=used,
        hovers=hovers,
        detail="",
    )


def _trilaterate_model(
    hovers: tuple[HoverRange, ...],
    a: FloatArray,
    n: FloatArray,
    start: FloatArray,
    model: RadioModel,
    cov_db: FloatArray,
    floor_db: float,
    ground_z_m: float | None,
    sigma_db: float,
) -> Fix:
    """:func:`trilaterate` under ``model``: whitened ML over (x, b, δλ)."""
    used = int(np.sum(n))
    radio = model.path_loss
    m = np.array([h.rssi_dbm for h in hovers], dtype=np.float64)
    d = np.array([h.range_m for h in hovers], dtype=np.float64)
    free = 2 if ground_z_m is not None else 3
    nuis = model.nuisance
    prior_sd = np.array(
        [model.p0_sigma_db if k == "p0" else model.exponent_sigma for k in nuis]
    )
    # Whitening by the inverse Cholesky factor (K is a handful of hovers, so
    # one small inverse beats a triangular solve per call).
    unwhite = np.linalg.inv(np.linalg.cholesky(cov_db))

    def white(v: FloatArray) -> FloatArray:
        out: FloatArray = unwhite @ v
        return out

    def split(p: FloatArray) -> tuple[FloatArray, float, float]:
        x = p[:free]
        pos = x if ground_z_m is None else np.array([x[0], x[1], ground_z_m])
        b = float(p[free + nuis.index("p0")]) if "p0" in nuis else 0.0
        dl = float(p[free + nuis.index("exponent")]) if "exponent" in nuis else 0.0
        return pos, b, dl

    def resid(p: FloatArray) -> FloatArray:
        pos, b, dl = split(p)
        dist = np.maximum(np.linalg.norm(pos - a, axis=1), 1e-9)
        mu = (
            radio.p0_dbm
            + b
            - 10.0 * (radio.exponent + dl) * np.log10(dist / radio.d0_m)
        )
        out: FloatArray = np.concatenate([white(m - mu), p[free:] / prior_sd])
        return out

    def jac(p: FloatArray) -> FloatArray:
        pos, _b, dl = split(p)
        diff = pos - a
        dist2 = np.maximum(np.sum(diff * diff, axis=1), 1e-18)
        gain = 10.0 * (radio.exponent + dl) / math.log(10.0)
        cols = [-(gain / dist2)[:, None] * diff[:, :free]]
        for k in nuis:
            if k == "p0":
                cols.append(np.ones((a.shape[0], 1)))
            else:
                cols.append((-10.0 * np.log10(np.sqrt(dist2) / radio.d0_m))[:, None])
        h = np.hstack(cols)
        top = -white(h)
        bottom = np.hstack([np.zeros((len(nuis), free)), np.diag(1.0 / prior_sd)])
        out: FloatArray = np.vstack([top, bottom])
        return out

    def fail(status: FixStatus, detail: str, pos: FloatArray | None = None) -> Fix:
        return _no_fix(
            status, detail, pos, sigma_db=sigma_db, samples=used, hovers=hovers
        )

    lower = np.full(free + len(nuis), -np.inf)
    upper = np.full(free + len(nuis), np.inf)
    top_z = float(np.min(a[:, 2])) - _BELOW_M
    if ground_z_m is None:
        upper[2] = top_z
    # Starts: the closed form of the nominal ranges (b = δλ = 0, the priors'
    # mode). With more than three distinct positions the nuisance is
    # identifiable and the fit can still stop in a wrong basin, so also
    # start from the closed forms of the ranges shifted by ±1 and ±2 prior
    # sigmas of the common offset and from the least-squares centre of the
    # strongest hovers, and keep the fit of least cost. With three, the
    # likelihood's second basin is more often the wrong one than the basin
    # the priors' mode starts in (measured: docs/benchmarks.md), so one start.
    starts = [start]
    distinct = np.unique(np.round(a, 1), axis=0).shape[0]
    if distinct >= _MULTI_START_POSITIONS and nuis:
        common_db = math.hypot(
            model.p0_sigma_db,
            10.0 * model.exponent_sigma * math.log10(max(float(np.median(d)), 1.0)),
        )
        for k in (1.0, -1.0, 2.0, -2.0):
            shifted = rssi_to_range_m(m - k * common_db, radio)
            starts.append(closed_form_enu(a, shifted, ground_z_m=ground_z_m))
        strong = a[np.argsort(-m)[:3]]
        centre = np.mean(strong, axis=0)
        centre[2] = start[2]
        starts.append(centre)
    sol = None
    for guess in starts:
        x0 = np.concatenate([guess[:free], np.zeros(len(nuis))])
        if ground_z_m is None:
            x0[2] = min(x0[2], top_z - _BELOW_M)
        try:
            trial = _least_squares(resid, x0, jac, lower, upper)
        except (ValueError, np.linalg.LinAlgError) as err:
            return fail("no-convergence", f"least squares failed: {err}", start)
        if sol is None or (trial.status > 0 and trial.cost < sol.cost):
            sol = trial
    assert sol is not None
    p = np.asarray(sol.x, dtype=np.float64)
    pos, b, dl = split(p)
    reach = float(np.max(d)) + float(np.max(np.linalg.norm(a - a.mean(axis=0), axis=1)))
    if (
        sol.status <= 0
        or not np.all(np.isfinite(p))
        or np.linalg.norm(pos[:2] - a[:, :2].mean(axis=0)) > 10.0 * reach
    ):
        return fail("no-convergence", f"least squares: {sol.message}", start)
    if ground_z_m is None and sol.active_mask[2] != 0:
        return fail(
            "degenerate-geometry",
            "the best fit is at the UAVs' height: the target's height (and so "
            "its mirror root) cannot be resolved",
            pos,
        )
    if _unresolved(a, pos, free):
        return fail(
            "degenerate-geometry",
            "the geometry leaves a direction unresolved (target in the UAVs' "
            "plane, or far outside their triangle)",
            pos,
        )
    info = information_matrix(
        pos, a, n, model, height_known=ground_z_m is not None, floor_db=floor_db
    )
    cov = np.zeros((3, 3))
    cov[:free, :free] = np.linalg.inv(info)[:free, :free]
    dist = np.linalg.norm(pos - a, axis=1)
    return Fix(
        status="ok",
        position_enu=pos,
        covariance_enu_m2=cov,
        error_m=error_radius_m(cov[:2, :2]),
        residual_m=float(np.sqrt(np.mean((dist - d) ** 2))),
        sigma_db=sigma_db,
        samples=used,
        hovers=hovers,
        detail="",
        p0_offset_db=b,
        exponent_offset=dl,
    )


def locate(
    hovers: Sequence[Hover],
    *,
    params: LocalizeParams = LocalizeParams(),
    ground_z_m: float | None = None,
) -> Fix:
    """Locate one target from the raw samples of its hovers.

    Hovers of the same ``(sysid, anchor)`` are merged (a resumed flight may
    hover twice), each is averaged in dBm (:func:`average_hover`) and the
    result trilaterated (:func:`trilaterate`). Without ``params.sigma_db`` the
    sigma is estimated from these hovers' own scatter (:func:`pooled_sigma_db`;
    callers with many targets should pool over all of them and pass it in).
    """
    merged: dict[tuple[int, int], list[Hover]] = {}
    for h in hovers:
        merged.setdefault((h.sysid, h.anchor), []).append(h)
    joined = [
        Hover(
            sysid=sysid,
            anchor=anchor,
            receivers_enu=np.concatenate([h.receivers_enu for h in group]),
            rssi_dbm=np.concatenate([h.rssi_dbm for h in group]),
        )
        for (sysid, anchor), group in sorted(merged.items())
    ]
    sigma = params.sigma_db
    if params.model is not None:
        sigma = params.model.shadowing_db
    elif sigma is None:
        pooled = pooled_sigma_db(joined)
        sigma = math.nan if pooled is None else pooled
    radio = params.radio if params.model is None else params.model.path_loss
    return trilaterate(
        [average_hover(h, radio) for h in joined],
        radio=radio,
        sigma_db=sigma,
        floor_db=params.floor_db,
        ground_z_m=ground_z_m,
        model=params.model,
    )
