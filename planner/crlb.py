"""The radio's statistical model, and the Cramér-Rao bound of a measurement geometry.

A hover ``k`` (receiver at ``a_k``, ``n_k`` samples of one beacon) gives one
measurement, the mean of its dBm samples::

    m_k = P0 + b - 10 (λ + δλ) log10(|x - a_k| / d0) + s(a_k) + e_k

- ``s`` is the shadowing. Spatially correlated (:attr:`RadioModel.shadowing_corr_m`
  set; Gudmundson 1991): ``cov(s(a_k), s(a_l)) = sigma_sh² exp(-|a_k - a_l| /
  d_corr)``, shared by the samples of a hover, so it does *not* average down.
  Independent per sample (``shadowing_corr_m`` None, the original model): it
  averages like fading, ``sigma_sh² / n_k``.
- ``e_k`` is fading averaged over the hover, ``fading² / n_k``, plus the
  receiver's rounding, ``q² / 12`` (taken as one error per hover: the
  conservative end; it is small beside the shadowing), plus any ``floor_db²``.
- ``b ~ N(0, p0_sigma²)`` and ``δλ ~ N(0, exponent_sigma²)`` are the beacon's
  unknown deviations from the nominal ``P0`` and ``λ``: nuisance parameters,
  estimated with the target (maximum a posteriori, their prior as the
  regulariser) and so *estimated from the data where the data allow* — with
  more than three distinct positions, or positions at different distances.

So ``m ~ N(μ(θ), C)`` with ``C`` of :func:`hover_covariance_db2` and
``θ = (x, b, δλ)``; its Fisher information is
``F = Hᵀ C⁻¹ H + diag(0, 1 / p0_sigma², 1 / exponent_sigma²)`` with ``H =
∂μ/∂θ`` (:func:`information_matrix`), and ``F⁻¹`` bounds the covariance of
any unbiased estimate of ``x`` (the Bayesian bound for the nuisance,
Van Trees 1968). :func:`crlb` gives its horizontal block and the 68.27 %
radius in the sense of :attr:`planner.localize.Fix.error_m`. Pure: no I/O.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt

from planner.errors import InvalidScenarioError
from planner.types import FloatArray, PathLossModel, Plan, World, readonly

__all__ = [
    "PAYLOAD_RSSI_HZ",
    "Crlb",
    "RadioModel",
    "circle_radii_m",
    "circle_radius_m",
    "crlb",
    "crlb_many",
    "hover_covariance_db2",
    "hover_samples",
    "information_matrix",
    "mean_rssi_dbm",
    "plan_crlb",
]

MAX_FOREIGN_HOVERS = 48
"""Other targets' hovers a plan's bound counts per target at most (the
nearest usable ones): at paper sizes every one in range (``missions/area.csv``
has at most 33), at 10 000 targets thousands, whose correlated covariance
costs K³ per target while the far ones, near the floor, add little. Fewer
receivers only widen the bound."""
PAYLOAD_RSSI_HZ = 5.0
"""Samples per second of one beacon during a hover: the simulated payload's
rate (``sitl``'s ``rssi_hz``), what a prediction assumes; a real payload's
rate may differ."""


def hover_samples(hover_s: float, rssi_hz: float = PAYLOAD_RSSI_HZ) -> int:
    """Samples of one beacon in a hover of ``hover_s``: ``floor(hover_s ·
    rssi_hz)``, at least 1 (how :func:`plan_crlb` counts them)."""
    return max(1, math.floor(hover_s * rssi_hz + 1e-9))


# Added to the diagonal of C when the shadowing is correlated, so two hovers
# at one point (an exactly singular C) stay invertible: 1e-6 dB².
_JITTER_DB2 = 1e-6
_COVERAGE_1SIGMA = math.erf(1.0 / math.sqrt(2.0))


@dataclass(frozen=True, slots=True, kw_only=True)
class RadioModel:
    """What the estimator and the bound assume about the radio (module docstring).

    ``path_loss`` is the nominal eq. 1; ``shadowing_db`` the shadowing sigma,
    correlated over ``shadowing_corr_m`` metres (None: independent per
    sample); ``fading_db`` the per-sample fading sigma; ``quantization_db``
    the receiver's step (None: none); ``p0_sigma_db`` and ``exponent_sigma``
    how well the beacon's P0 and exponent are known; ``sensitivity_dbm`` the
    receiver's floor (None: none), below which samples go unreported, so a
    hover near it is biased (:meth:`usable_mean`).
    """

    path_loss: PathLossModel = field(default_factory=PathLossModel)
    shadowing_db: float = 0.0
    shadowing_corr_m: float | None = None
    fading_db: float = 0.0
    quantization_db: float | None = None
    p0_sigma_db: float = 0.0
    exponent_sigma: float = 0.0
    sensitivity_dbm: float | None = None

    def __post_init__(self) -> None:
        if self.sensitivity_dbm is not None and not math.isfinite(self.sensitivity_dbm):
            raise InvalidScenarioError("sensitivity_dbm must be finite")
        for name in ("shadowing_db", "fading_db", "p0_sigma_db", "exponent_sigma"):
            value = getattr(self, name)
            if not math.isfinite(value) or value < 0:
                raise InvalidScenarioError(f"{name} must be >= 0, got {value!r}")
        for name in ("shadowing_corr_m", "quantization_db"):
            value = getattr(self, name)
            if value is not None and (not math.isfinite(value) or value <= 0):
                raise InvalidScenarioError(f"{name} must be > 0, got {value!r}")

    @classmethod
    def from_world(cls, world: World) -> RadioModel:
        """The model of ``world``'s radio, with its nominal eq. 1 (what a gcs
        that knows the preset, but not the beacons' own values, assumes)."""
        return cls(
            path_loss=world.radio,
            shadowing_db=world.shadowing_sigma_db,
            shadowing_corr_m=world.shadowing_corr_m,
            fading_db=world.fading_sigma_db,
            quantization_db=world.quantization_db,
            p0_sigma_db=world.p0_sigma_db,
            exponent_sigma=world.exponent_sigma,
            sensitivity_dbm=world.sensitivity_dbm,
        )

    def usable_mean(self, mean_dbm: float) -> bool:
        """Whether a hover mean is clear of the sensitivity floor: at least
        3 fading sigmas (and 3 dB) above it, where fewer than 0.2 % of the
        samples fall below and go unreported, so the mean is not biased by
        the missing ones. Always True without a floor."""
        if self.sensitivity_dbm is None:
            return True
        return mean_dbm >= self.sensitivity_dbm + max(3.0 * self.fading_db, 3.0)

    def usable_means(self, means_dbm: npt.ArrayLike) -> npt.NDArray[np.bool_]:
        """:meth:`usable_mean` of each mean, at once (same shape)."""
        m = np.asarray(means_dbm, dtype=np.float64)
        if self.sensitivity_dbm is None:
            return np.ones(m.shape, dtype=bool)
        return np.asarray(m >= self.sensitivity_dbm + max(3.0 * self.fading_db, 3.0))

    @property
    def nuisance(self) -> tuple[str, ...]:
        """The nuisance parameters estimated with the position, in order."""
        return tuple(
            name
            for name, sigma in (
                ("p0", self.p0_sigma_db),
                ("exponent", self.exponent_sigma),
            )
            if sigma > 0
        )


@dataclass(frozen=True, slots=True, kw_only=True, eq=False)
class Crlb:
    """The bound for one target: ``covariance_xy_m2`` (2, 2) in ENU metres² and
    ``error_m``, the radius of the circle that holds 68.27 % of
    ``N(0, covariance_xy_m2)`` (as :attr:`planner.localize.Fix.error_m`)."""

    covariance_xy_m2: FloatArray
    error_m: float

    def __post_init__(self) -> None:
        object.__setattr__(
            self, "covariance_xy_m2", readonly(self.covariance_xy_m2, (2, 2))
        )

    @property
    def rms_m(self) -> float:
        """``sqrt(trace)``: the bound on the horizontal RMS error."""
        return math.sqrt(max(float(np.trace(self.covariance_xy_m2)), 0.0))


def hover_covariance_db2(
    receivers_enu: npt.ArrayLike,
    samples: npt.ArrayLike,
    model: RadioModel,
    *,
    floor_db: float = 0.0,
) -> FloatArray:
    """``C`` (K, K), dB², of the hover means at receivers ``(K, 3)`` with
    ``samples`` ``(K,)`` each (module docstring): correlated shadowing
    ``sigma_sh² exp(-d_kl / d_corr)`` plus ``diag(fading² / n_k + q² / 12 +
    floor²)``; with i.i.d. shadowing ``diag((sigma_sh² + fading²) / n_k + q² /
    12 + floor²)``. Receivers ``(N, K, 3)`` give ``N`` of them at once.
    """
    a = np.asarray(receivers_enu, dtype=np.float64)
    a = a.reshape(-1, 3) if a.ndim < 2 else a
    k = a.shape[-2]
    n = np.asarray(samples, dtype=np.float64).reshape(k)
    if np.any(n < 1):
        raise InvalidScenarioError("every hover needs at least one sample")
    quant2 = 0.0 if model.quantization_db is None else model.quantization_db**2 / 12
    per_sample = model.fading_db**2
    cov = np.zeros((*a.shape[:-2], k, k))
    if model.shadowing_corr_m is not None:
        if model.shadowing_db > 0:
            dist = np.linalg.norm(a[..., :, None, :] - a[..., None, :, :], axis=-1)
            cov += model.shadowing_db**2 * np.exp(-dist / model.shadowing_corr_m)
            cov += _JITTER_DB2 * np.eye(k)
    else:
        per_sample += model.shadowing_db**2
    cov += np.diag(per_sample / n + quant2 + floor_db**2)
    return cov


def mean_rssi_dbm(
    target_enu: npt.ArrayLike, receivers_enu: npt.ArrayLike, radio: PathLossModel
) -> FloatArray:
    """Nominal eq. 1 at each receiver ``(K, 3)`` for a target at ``(3,)``."""
    x = np.asarray(target_enu, dtype=np.float64).reshape(3)
    a = np.asarray(receivers_enu, dtype=np.float64).reshape(-1, 3)
    d = np.maximum(np.linalg.norm(a - x, axis=1), radio.d0_m)
    return np.asarray(
        radio.p0_dbm - 10.0 * radio.exponent * np.log10(d / radio.d0_m),
        dtype=np.float64,
    )


def sensitivity(
    target_enu: npt.ArrayLike,
    receivers_enu: npt.ArrayLike,
    model: RadioModel,
    *,
    free: int,
) -> FloatArray:
    """``H = ∂μ/∂θ`` (K, free + nuisance): the position's ``free`` coordinates,
    then ``b`` (1) and ``δλ`` (``-10 log10(d_k / d0)``) when estimated.
    Targets ``(N, 3)`` with receivers ``(N, K, 3)`` give ``(N, K, ...)``."""
    x = np.asarray(target_enu, dtype=np.float64)
    a = np.asarray(receivers_enu, dtype=np.float64)
    x = x.reshape(3) if x.ndim < 2 else x
    a = a.reshape(-1, 3) if a.ndim < 2 else a
    radio = model.path_loss
    diff = x[..., None, :] - a
    dist2 = np.maximum(np.sum(diff * diff, axis=-1), 1e-18)
    gain = 10.0 * radio.exponent / math.log(10.0)
    cols = [-(gain / dist2)[..., None] * diff[..., :free]]
    for name in model.nuisance:
        if name == "p0":
            cols.append(np.ones((*a.shape[:-1], 1)))
        else:
            d = np.maximum(np.sqrt(dist2), radio.d0_m)
            cols.append((-10.0 * np.log10(d / radio.d0_m))[..., None])
    return np.asarray(np.concatenate(cols, axis=-1), dtype=np.float64)


def prior_information(model: RadioModel, free: int) -> FloatArray:
    """``diag(0 (free), 1 / p0_sigma², 1 / exponent_sigma²)`` for the estimated
    nuisance parameters."""
    sig = {"p0": model.p0_sigma_db, "exponent": model.exponent_sigma}
    diag = [0.0] * free + [1.0 / sig[name] ** 2 for name in model.nuisance]
    return np.diag(np.asarray(diag, dtype=np.float64))


def information_matrix(
    target_enu: npt.ArrayLike,
    receivers_enu: npt.ArrayLike,
    samples: npt.ArrayLike,
    model: RadioModel,
    *,
    height_known: bool = True,
    floor_db: float = 0.0,
) -> FloatArray:
    """Fisher information ``Hᵀ C⁻¹ H + prior`` of ``θ = (x, y[, z], b, δλ)``
    (module docstring; ``b`` and ``δλ`` only when their sigma is > 0).

    Raises
    ------
    InvalidScenarioError
        The model has no noise at all (``C`` = 0: the information is infinite).
    """
    free = 2 if height_known else 3
    cov = hover_covariance_db2(receivers_enu, samples, model, floor_db=floor_db)
    if not np.any(np.diag(cov) > 0):
        raise InvalidScenarioError(
            "the radio model has no noise: the bound is 0 (exact ranges)"
        )
    h = sensitivity(target_enu, receivers_enu, model, free=free)
    info = h.T @ np.linalg.solve(cov, h) + prior_information(model, free)
    return np.asarray(info, dtype=np.float64)


def circle_radius_m(covariance_xy_m2: npt.ArrayLike) -> float:
    """Radius of the circle holding 68.27 % of ``N(0, Σ)`` in the plane.

    For ``e ~ N(0, diag(λ1, λ2))`` (the eigenvalues of Σ),
    ``P(|e| <= r) = (1 / 2π) ∫ 1 - exp(-r² / (2 q(θ))) dθ`` with
    ``q(θ) = λ1 cos²θ + λ2 sin²θ``; the trapezoidal rule on the smooth
    periodic integrand is spectrally accurate, the radius found between the
    two circular cases by Newton's method kept inside the bracket (a
    bisection step when it would leave it): a few steps instead of forty,
    because the planner's accuracy search (:mod:`planner.accuracy`) asks for
    thousands of bounds. (:func:`planner.localize.error_radius_m` is the same
    function with a chosen coverage.)
    """
    return float(circle_radii_m(np.asarray(covariance_xy_m2)[None])[0])


def circle_radii_m(covariances_xy_m2: npt.ArrayLike) -> FloatArray:
    """:func:`circle_radius_m` of each of ``(N, 2, 2)`` covariances, at once."""
    cov = np.asarray(covariances_xy_m2, dtype=np.float64).reshape(-1, 2, 2)
    lam = np.clip(np.linalg.eigvalsh(0.5 * (cov + cov.transpose(0, 2, 1))), 0.0, None)
    out = np.zeros(cov.shape[0])
    live = lam[:, -1] > 0.0
    if not np.any(live):
        return out
    lam = lam[live]
    theta = np.linspace(0.0, math.pi, 512, endpoint=False)
    q = np.maximum(
        lam[:, :1] * np.cos(theta) ** 2 + lam[:, 1:] * np.sin(theta) ** 2,
        lam[:, 1:] * 1e-18,
    )
    k = math.sqrt(-2.0 * math.log(1.0 - _COVERAGE_1SIGMA))
    lo = k * np.sqrt(lam[:, 0]) * 0.999
    hi = k * np.sqrt(lam[:, 1]) * 1.001
    inv = 1.0 / (2.0 * q)
    r = 0.5 * (lo + hi)
    todo = np.ones(r.shape, dtype=bool)
    for _ in range(200):
        g = np.exp(-(r * r)[todo, None] * inv[todo])
        excess = 1.0 - g.mean(axis=1) - _COVERAGE_1SIGMA
        lo_t, hi_t, r_t = lo[todo], hi[todo], r[todo]
        lo_t = np.where(excess < 0.0, r_t, lo_t)
        hi_t = np.where(excess < 0.0, hi_t, r_t)
        slope = 2.0 * r_t * (g * inv[todo]).mean(axis=1)  # d excess / dr > 0
        with np.errstate(divide="ignore", invalid="ignore"):
            step = np.where(slope > 0.0, r_t - excess / slope, np.nan)
        close = np.abs(step - r_t) <= 1e-13 * hi_t  # converged (NaN: not)
        inside = close | ((lo_t < step) & (step < hi_t))
        step = np.where(inside, step, 0.5 * (lo_t + hi_t))
        done = close | (hi_t - lo_t <= 1e-12 * hi_t)
        lo[todo], hi[todo], r[todo] = lo_t, hi_t, step
        todo[np.flatnonzero(todo)[done]] = False
        if not np.any(todo):
            break
    out[live] = r
    return out


def crlb_many(
    targets_enu: npt.ArrayLike,
    receivers_enu: npt.ArrayLike,
    samples: npt.ArrayLike,
    model: RadioModel,
) -> FloatArray:
    """:attr:`Crlb.error_m` of :func:`crlb` (height known) for ``N`` targets
    ``(N, 3)``, target ``i`` measured from ``receivers_enu[i]`` ``(N, K, 3)``
    with ``samples`` ``(K,)`` each, at once (the accuracy search prices
    thousands of geometries): :func:`hover_covariance_db2` and
    :func:`sensitivity` on the batch, then the same steps as :func:`crlb`."""
    return _crlb_stack(targets_enu, receivers_enu, samples, model)[1]


def _crlb_stack(
    targets_enu: npt.ArrayLike,
    receivers_enu: npt.ArrayLike,
    samples: npt.ArrayLike,
    model: RadioModel,
) -> tuple[FloatArray, FloatArray]:
    """:func:`crlb_many`'s horizontal covariances ``(N, 2, 2)`` and radii
    ``(N,)``, as :func:`crlb` gives them one by one (zeros without noise,
    inf for a geometry that leaves a direction unresolved)."""
    x = np.asarray(targets_enu, dtype=np.float64).reshape(-1, 3)
    a = np.asarray(receivers_enu, dtype=np.float64).reshape(x.shape[0], -1, 3)
    n_t, k = a.shape[0], a.shape[1]
    if n_t == 0:
        return np.zeros((0, 2, 2)), np.zeros(0)
    cov = hover_covariance_db2(a, samples, model)
    if not np.any(np.diag(cov[0]) > 0):
        return np.zeros((n_t, 2, 2)), np.zeros(n_t)
    cov_xy = np.full((n_t, 2, 2), math.inf)
    out = np.full(n_t, math.inf)
    if k < 3:
        return cov_xy, out
    h = sensitivity(x, a, model, free=2)
    info = h.transpose(0, 2, 1) @ np.linalg.solve(cov, h) + prior_information(model, 2)
    good = ~(np.linalg.cond(info) > 1e12)
    if np.any(good):
        c = np.linalg.inv(info[good])[:, :2, :2]
        cov_xy[good] = 0.5 * (c + c.transpose(0, 2, 1))
        out[good] = circle_radii_m(cov_xy[good])
    return cov_xy, out


def crlb(
    target_enu: npt.ArrayLike,
    receivers_enu: npt.ArrayLike,
    samples: npt.ArrayLike,
    model: RadioModel,
    *,
    height_known: bool = True,
    floor_db: float = 0.0,
) -> Crlb:
    """The Cramér-Rao bound of the target at ``target_enu`` (3,) measured from
    ``receivers_enu`` (K, 3) with ``samples`` (K,) samples each.

    The horizontal block of ``F⁻¹`` (:func:`information_matrix`) and its
    68.27 % radius. A model without noise gives a zero bound; a geometry that
    leaves a direction unresolved an infinite one (``error_m`` inf).
    """
    a = np.asarray(receivers_enu, dtype=np.float64).reshape(-1, 3)
    free = 2 if height_known else 3
    cov0 = hover_covariance_db2(a, samples, model, floor_db=floor_db)
    if not np.any(np.diag(cov0) > 0):
        return Crlb(covariance_xy_m2=np.zeros((2, 2)), error_m=0.0)
    info = information_matrix(
        target_enu,
        a,
        samples,
        model,
        height_known=height_known,
        floor_db=floor_db,
    )
    if a.shape[0] < 3 or np.linalg.cond(info) > 1e12:
        return Crlb(covariance_xy_m2=np.full((2, 2), math.inf), error_m=math.inf)
    cov = np.linalg.inv(info)[:free, :free]
    cov_xy = 0.5 * (cov[:2, :2] + cov[:2, :2].T)
    return Crlb(covariance_xy_m2=cov_xy, error_m=circle_radius_m(cov_xy))


_CHUNK_TARGETS = 256
"""Targets whose distances to every hover are computed at once (at most)."""
_CHUNK_DISTANCES = 1 << 20
"""Target-hover distances computed at once (at least one target's): their
(n, 3) differences are the largest temporaries, 24 MB at this size."""
_TREE_FROM_PAIRS = 1 << 24
"""From this many target-hover pairs (about 2 400 targets with 3 hovers
each) the nearest are found with a k-d tree: every pair took 11 s at 10 000
targets."""
_TREE_SLACK = 8
"""Neighbours the tree returns beyond those needed, so a near tie at the
last place is decided on the exact distances."""
_TREE_TIE_REL = 1e-9
"""How much the tree's distances may differ from the exact ones (relative)."""


def _first_k(
    idx: npt.NDArray[np.int64], dist: FloatArray, k: int, range_m: float
) -> tuple[npt.NDArray[np.int64], float]:
    """Of the candidate hovers ``idx`` at exact distances ``dist``, the ``k``
    first by (distance, index) that are within ``range_m``, and the distance
    of the last of them (inf: none)."""
    order = np.lexsort((idx, dist))[:k]
    idx, dist = idx[order], dist[order]
    keep = dist <= range_m
    last_m = float(dist[keep][-1]) if bool(keep.any()) else math.inf
    return idx[keep].astype(np.int64), last_m


def _distances(target: FloatArray, hovers: FloatArray) -> FloatArray:
    """Exact 3-D distances from one target: the row-wise norm, as every path
    here computes them."""
    out: FloatArray = np.linalg.norm(hovers - target[None, :], axis=1)
    return out


def _nearest_hovers(
    targets: FloatArray,
    hovers: FloatArray,
    per: int,
    range_m: float,
    k: int,
    *,
    tree_from_pairs: int = _TREE_FROM_PAIRS,
) -> list[npt.NDArray[np.int64]]:
    """Per target, the indices of the ``k`` hovers nearest to it within
    ``range_m`` (3-D), nearest first (ties: the lower index), its own ``per``
    hovers (target ``i``'s are ``i·per .. i·per + per - 1``) left out.

    Distances in chunks of targets, so a plan of tens of thousands of hovers
    needs no M x M array; from ``tree_from_pairs`` target-hover pairs the
    candidates come from a k-d tree instead, and the same exact distances
    decide (a target whose answer the tree's cannot be proven to hold, a
    near tie at its last place, is computed against every hover)."""
    k = min(k, len(hovers))
    if len(targets) * len(hovers) >= tree_from_pairs and k > 0:
        return _nearest_by_tree(targets, hovers, per, range_m, k)
    out: list[npt.NDArray[np.int64]] = []
    # at most _CHUNK_TARGETS targets and about _CHUNK_DISTANCES distances at once
    rows = max(1, min(_CHUNK_TARGETS, _CHUNK_DISTANCES // max(1, len(hovers))))
    for lo in range(0, len(targets), rows):
        block = targets[lo : lo + rows]
        d = np.linalg.norm(block[:, None, :] - hovers[None, :, :], axis=2)
        for row, i in enumerate(range(lo, lo + len(block))):
            d[row, i * per : (i + 1) * per] = np.inf
        kth = (
            np.partition(d, k - 1, axis=1)[:, k - 1]
            if 0 < k < d.shape[1]
            else np.full(len(block), np.inf)
        )
        for row in range(len(block)):
            # (its own hovers are at inf: out even when the range is)
            near = np.flatnonzero(
                (d[row] <= min(kth[row], range_m)) & (d[row] < np.inf)
            )
            out.append(_first_k(near, d[row, near], k, range_m)[0])
    return out


def _nearest_by_tree(
    targets: FloatArray, hovers: FloatArray, per: int, range_m: float, k: int
) -> list[npt.NDArray[np.int64]]:
    """:func:`_nearest_hovers` with the candidates from a k-d tree."""
    from scipy.spatial import cKDTree  # loaded by the planner at this size

    n = len(hovers)
    want = min(n, k + per + _TREE_SLACK)
    bound_m = range_m * (1.0 + 1e-6) + 1e-6
    tree_d, tree_i = cKDTree(hovers).query(
        targets, k=want, distance_upper_bound=bound_m
    )
    tree_d = np.asarray(tree_d, dtype=np.float64).reshape(len(targets), want)
    tree_i = np.asarray(tree_i, dtype=np.int64).reshape(len(targets), want)
    out: list[npt.NDArray[np.int64]] = []
    for i in range(len(targets)):
        found = tree_i[i][tree_i[i] < n]
        found = found[(found < i * per) | (found >= (i + 1) * per)]
        got, last_m = _first_k(found, _distances(targets[i], hovers[found]), k, range_m)
        # Full: the hovers the tree left out are at least as far as its last
        # one by its distances; then an answer short of k, or whose last place
        # comes near that, is decided against every hover.
        if want < n and bool(np.isfinite(tree_d[i, -1])):
            floor_m = float(tree_d[i, -1]) * (1.0 - _TREE_TIE_REL)
            if len(got) < k or last_m >= floor_m:
                every = np.arange(n, dtype=np.int64)
                every = every[(every < i * per) | (every >= (i + 1) * per)]
                dist = _distances(targets[i], hovers[every])
                got = _first_k(every, dist, k, range_m)[0]
        out.append(got)
    return out


def plan_crlb(
    plan: Plan,
    model: RadioModel,
    *,
    rssi_hz: float = PAYLOAD_RSSI_HZ,
    range_m: float | None = None,
    heights_m: Mapping[int, float] | None = None,
) -> tuple[Crlb, ...]:
    """Each target's bound (:func:`crlb`) for the plan's hovers, at its coarse
    position (height known), with ``floor(hover_s · rssi_hz)`` samples per
    hover (at least 1), in target order.

    The positions are the target's own three and, with ``range_m``, the other
    hovers of the plan within ``range_m`` (3-D) whose expected mean is clear
    of the sensitivity floor (:meth:`RadioModel.usable_mean`), the nearest
    :data:`MAX_FOREIGN_HOVERS` of them: the payload samples every beacon it
    hears at every hover, and the matched estimator uses them.

    ``heights_m`` (sysid -> height above home of that vehicle's hovers: its
    launch point plus its cruise layer, as the separation measures fly them)
    puts each hover at its vehicle's height; None: all at the plan's altitude.
    """
    n = hover_samples(plan.params.hover_s, rssi_hz)
    anchors = np.array(plan.anchors_enu, dtype=np.float64)
    if heights_m is not None:
        for route in plan.routes:
            for t, a in route.visits:
                anchors[t, a, 2] = heights_m[route.sysid]
    every = anchors.reshape(-1, 3)
    per = anchors.shape[1]
    targets = np.asarray(plan.targets_enu, dtype=np.float64).reshape(-1, 3)
    nearest = (
        _nearest_hovers(targets, every, per, range_m, MAX_FOREIGN_HOVERS + per)
        if range_m is not None
        else None
    )
    receivers = []
    for i in range(len(targets)):
        x = targets[i]
        own = anchors[i]
        recv = own
        if nearest is not None:
            # The expected mean falls with distance, so the nearest hovers in
            # range are the usable ones.
            near = every[nearest[i]]
            mean = mean_rssi_dbm(x, near, model.path_loss)
            keep = model.usable_means(mean)
            usable = near[keep][:MAX_FOREIGN_HOVERS] if keep.size else near[:0]
            recv = np.vstack([own, usable]) if len(usable) else own
        receivers.append(recv)
    # The targets with as many receivers at once (:func:`crlb`'s steps).
    by_count: dict[int, list[int]] = {}
    for i, recv in enumerate(receivers):
        by_count.setdefault(len(recv), []).append(i)
    bounds: list[Crlb | None] = [None] * len(targets)
    for count, same in sorted(by_count.items()):
        for lo in range(0, len(same), _CHUNK_TARGETS):  # (n, K, K, 3) temporaries
            idx = same[lo : lo + _CHUNK_TARGETS]
            cov_xy, err = _crlb_stack(
                targets[idx],
                np.stack([receivers[i] for i in idx]),
                np.full(count, float(n)),
                model,
            )
            for row, i in enumerate(idx):
                bounds[i] = Crlb(covariance_xy_m2=cov_xy[row], error_m=float(err[row]))
    return tuple(b for b in bounds if b is not None)
