r"""Geometric features of one feedback point set: centroid, positions, distance, PCA neighbourhoods.

Every function takes ``points`` (N, 3) and a validity ``mask`` (N,) and uses valid points only; a
point whose coordinates are not finite counts as lost. Functions return ``(value, valid)``: when a
feature cannot be computed the value is a defined finite number (zeros) and ``valid`` is False.
All functions are pure and jittable (shape settings such as ``k`` are static); callers ``vmap``
them over worlds, time and batches.

Neighbourhoods (:class:`Neighbourhood`) of a query point q:

* ``"knn"``: the ``k`` nearest valid points (q itself included), ``lax.top_k`` per row.
* ``"radius"``: every valid point with ``‖p_j − q‖ ≤ radius`` (absolute units).
* ``"adaptive"``: biweight ``w_j = (1 − ‖p_j − q‖²/R²)²₊`` with ``R = radius · s̄`` where s̄ is the
  mean nearest-neighbour spacing of the valid points: scale-free and smooth in time (no
  neighbour-set jumps when points move), which helps the GP that learns from feature velocities.

A neighbourhood is usable when it holds at least 3 valid points (for ``"adaptive"``: an effective
count Σ w_j ≥ 3, self weight 1, which needs at least 3 points inside R).
Neighbourhood covariance and surface variation (Pauly et al. 2002):

.. math::
    C = \frac{1}{m}\sum_j w_j (p_j − μ)(p_j − μ)^T,\quad σ = \frac{λ_0}{λ_0 + λ_1 + λ_2},
    \quad λ_0 ≤ λ_1 ≤ λ_2,

and the normal is the eigenvector of λ0, flipped so that ``n · (viewpoint − p) ≥ 0``.

Memory: per-point neighbourhoods of all N points need the N×N distances. They are computed in row
blocks of ``max(1, block // N)`` queries (``lax.map`` with ``batch_size``), so memory is
O(block) per point set instead of O(N²) (N = 5000: 5000² float64 = 200 MB unblocked, 0.5 MB with
the default ``block = 2**16``, which stays cache-resident and is as fast as one block at N = 1000,
and keeps B = 64 vmapped sets at 64 × 0.5 MB). Compute stays O(N²); the paper's sets are N ≲ 10³.
"""

from __future__ import annotations

import dataclasses
from typing import Sequence

import jax
import jax.numpy as jnp
from jax import lax

__all__ = [
    "Neighbourhood",
    "valid_points",
    "centroid",
    "positions",
    "pair_distance",
    "neighbourhood_covariance",
    "covariance_at",
    "surface_variation",
    "surface_variation_at",
    "normals",
    "check_points",
    "eigh3",
]

_KINDS = ("knn", "radius", "adaptive")
# 3 neighbours; the slack only absorbs rounding of Σw for hard weights.
_MIN_COUNT = 3.0 - 1e-3


@dataclasses.dataclass(frozen=True)
class Neighbourhood:
    """How the neighbourhood of a query point is chosen (static, hashable).

    Attributes:
      kind: ``"knn"``, ``"radius"`` or ``"adaptive"`` (see the module docstring).
      k: number of neighbours for ``"knn"`` (clipped to N), query included.
      radius: ball radius for ``"radius"`` (point units); bandwidth in units of the mean
        nearest-neighbour spacing for ``"adaptive"``. Unused by ``"knn"``.
      block: element budget of one block of the N×N distance matrix (memory bound).
    """

    kind: str = "knn"
    k: int = 10
    radius: float = 5.0
    block: int = 2**16

    def __post_init__(self):
        if self.kind not in _KINDS:
            raise ValueError(f"Neighbourhood.kind must be one of {_KINDS}, got {self.kind!r}")
        if int(self.k) < 3:
            raise ValueError(f"Neighbourhood.k must be >= 3 (a covariance needs 3 points), got {self.k}")
        if not float(self.radius) > 0.0:
            raise ValueError(f"Neighbourhood.radius must be > 0, got {self.radius}")
        if int(self.block) < 1:
            raise ValueError(f"Neighbourhood.block must be >= 1, got {self.block}")
        object.__setattr__(self, "k", int(self.k))
        object.__setattr__(self, "radius", float(self.radius))
        object.__setattr__(self, "block", int(self.block))


# ----------------------------------------------------------------------------------------------
# Input handling


def check_points(points, mask, *, leading_ok: bool = False):
    """Validate ``points`` (..., N, 3) floating and ``mask`` (..., N) bool; return jnp arrays.

    Raises:
      TypeError/ValueError naming the argument and the expected shape.
    """
    points = jnp.asarray(points)
    mask = jnp.asarray(mask)
    if not jnp.issubdtype(points.dtype, jnp.floating):
        raise TypeError(
            f"points must be a float32/float64 array (N, 3), got dtype {points.dtype}; "
            "cast with points.astype(jnp.float32)"
        )
    if points.ndim < 2 or points.shape[-1] != 3 or (points.ndim > 2 and not leading_ok):
        want = "(..., N, 3)" if leading_ok else "(N, 3)"
        raise ValueError(f"points must have shape {want} (xyz per point), got {points.shape}")
    if points.shape[-2] < 1:
        raise ValueError(f"points must hold at least one point, got shape {points.shape}")
    if mask.dtype != jnp.bool_:
        raise TypeError(f"mask must be a bool array of shape {points.shape[:-1]}, got dtype {mask.dtype}")
    if mask.shape != points.shape[:-1]:
        raise ValueError(
            f"mask must have shape {points.shape[:-1]} (one flag per point of points "
            f"{points.shape}), got {mask.shape}"
        )
    return points, mask


def valid_points(points, mask):
    """Valid flags and NaN-free points: ``valid = mask & isfinite(points).all(-1)``.

    Args:
      points: (N, 3). mask: (N,) bool.
    Returns:
      (points with lost rows set to 0 (N, 3), valid (N,) bool).
    """
    valid = mask & jnp.all(jnp.isfinite(points), axis=-1)
    return jnp.where(valid[:, None], points, jnp.zeros_like(points)), valid


def _norm_index(i: int, n: int, what: str) -> int:
    i = int(i)
    if not -n <= i < n:
        raise ValueError(f"{what} index {i} is out of range for a point set of N={n} points")
    return i % n


# ----------------------------------------------------------------------------------------------
# Point features


def centroid(points, mask):
    """Centroid of the valid points, ``p_c = (1/m) Σ_valid p_i``.

    Returns:
      (p_c (3,), valid: at least one valid point). p_c = 0 when invalid.
    """
    p, v = valid_points(points, mask)
    m = jnp.sum(v)
    c = jnp.sum(p, axis=0) / jnp.maximum(m, 1).astype(p.dtype)
    return c, m >= 1


def positions(points, mask, indices: Sequence[int]):
    """Stacked positions of chosen points, ``[p_{i_1}; …; p_{i_K}]``.

    Args:
      indices: K static point indices (negative counts from the end).
    Returns:
      (x (3K,), valid: all chosen points valid). Lost points contribute zeros.
    """
    n = points.shape[0]
    idx = [_norm_index(i, n, "positions") for i in indices]
    p, v = valid_points(points, mask)
    return p[jnp.asarray(idx)].reshape(-1), jnp.all(v[jnp.asarray(idx)])


def pair_distance(points, mask, pair: Sequence[int]):
    """Distance ``‖p_i − p_j‖`` of a chosen pair.

    Returns:
      (d (), valid: both points valid and d > 0). d = 0 when invalid.
    """
    n = points.shape[0]
    i, j = (_norm_index(a, n, "pair_distance") for a in pair)
    p, v = valid_points(points, mask)
    d2 = jnp.sum((p[i] - p[j]) ** 2)
    ok = v[i] & v[j] & (d2 > jnp.finfo(p.dtype).tiny)
    # where-before-sqrt keeps gradients finite at d = 0.
    d = jnp.where(ok, jnp.sqrt(jnp.where(ok, d2, 1.0)), 0.0)
    return d.astype(p.dtype), ok


# ----------------------------------------------------------------------------------------------
# Neighbourhoods


def _sqdist(q, p):
    """Squared distances from query q (3,) to points p (N, 3), summed per axis (no matmul
    cancellation, fuses well on CPU)."""
    return (p[:, 0] - q[0]) ** 2 + (p[:, 1] - q[1]) ** 2 + (p[:, 2] - q[2]) ** 2


def _rows(fn, queries, n: int, block: int):
    """Map ``fn`` over query rows in blocks of ``max(1, block // n)`` rows (memory O(block))."""
    rows = max(1, block // max(n, 1))
    if rows >= jax.tree_util.tree_leaves(queries)[0].shape[0]:
        return jax.vmap(fn)(queries)
    return lax.map(fn, queries, batch_size=rows)


_SPACING_QUERIES = 256


def _mean_spacing(p, v, block: int):
    """Mean nearest-neighbour distance s̄ of the valid points (0 if fewer than 2).

    Estimated from every ``ceil(N / 256)``-th point as query (exact for N ≤ 256): O(256·N)
    instead of another N×N pass; s̄ only sets the adaptive bandwidth.
    """
    n = p.shape[0]
    inf = jnp.asarray(jnp.inf, p.dtype)
    if n < 2:
        return jnp.zeros((), p.dtype)
    qi = jnp.arange(0, n, -(-n // _SPACING_QUERIES))

    def nn(i):
        d2 = jnp.where(v & (jnp.arange(n) != i), _sqdist(p[i], p), inf)
        return jnp.min(d2)

    d2min = _rows(nn, qi, n, block)
    ok = v[qi] & jnp.isfinite(d2min)
    s = jnp.sum(jnp.where(ok, jnp.sqrt(jnp.where(ok, d2min, 0.0)), 0.0))
    return s / jnp.maximum(jnp.sum(ok), 1).astype(p.dtype)


def _weights(q, p, nb: Neighbourhood, h):
    """Neighbour weights (N,) of query q for the dense kinds (lost points are zeroed later, in
    the moment features, so the N×N pass is only distances and weights)."""
    d2 = _sqdist(q, p)
    if nb.kind == "radius":
        return (d2 <= nb.radius**2).astype(p.dtype)
    # adaptive: biweight (1 − d²/R²)²₊ with R = h, C¹-smooth with compact support, no exp.
    a = jnp.maximum(1.0 - d2 / jnp.maximum(h * h, jnp.finfo(p.dtype).tiny), 0.0)
    return a * a


def _cov_knn(q, p, v, nb: Neighbourhood):
    n = p.shape[0]
    k = min(nb.k, n)
    d2 = jnp.where(v, _sqdist(q, p), jnp.inf)
    neg, idx = lax.top_k(-d2, k)
    w = jnp.isfinite(neg).astype(p.dtype)
    nbrs = p[idx]
    m = jnp.sum(w)
    mu = jnp.sum(w[:, None] * nbrs, 0) / jnp.maximum(m, 1.0)
    dq = (nbrs - mu) * w[:, None]
    return dq.T @ dq / jnp.maximum(m, 1.0), m


def _cov_dense(q, p, nb, h, feats):
    """Weighted covariance from raw moments of centred points: ``feats`` = v·[1, p, p⊗p] (N, 10);
    under vmap the weight rows become one matmul W @ feats. The count is Σ w (exact for the
    ball; the effective neighbour count, self weight 1, for adaptive)."""
    mom = _weights(q, p, nb, h) @ feats
    m = jnp.maximum(mom[0], jnp.finfo(p.dtype).tiny)
    mu = mom[1:4] / m
    s2 = _sym(mom[4:10]) / m
    return s2 - jnp.outer(mu, mu), mom[0]


_IU = ((0, 0), (0, 1), (0, 2), (1, 1), (1, 2), (2, 2))


def _sym(six):
    a, b, c, d, e, f = (six[i] for i in range(6))
    return jnp.stack([jnp.stack([a, b, c]), jnp.stack([b, d, e]), jnp.stack([c, e, f])])


def _moment_feats(p):
    outer = jnp.stack([p[:, i] * p[:, j] for i, j in _IU], axis=1)
    return jnp.concatenate([jnp.ones_like(p[:, :1]), p, outer], axis=1)


def _prepare(points, mask, nb: Neighbourhood):
    """Valid points centred on their centroid (less cancellation in raw moments)."""
    p, v = valid_points(points, mask)
    c, _ = centroid(p, v)
    p = jnp.where(v[:, None], p - c, 0.0)
    h = _mean_spacing(p, v, nb.block) * nb.radius if nb.kind == "adaptive" else jnp.zeros((), p.dtype)
    return p, v, c, h


def _cov_fn(p, v, nb, h):
    if nb.kind == "knn":
        return lambda q: _cov_knn(q, p, v, nb)
    feats = _moment_feats(p) * v[:, None].astype(p.dtype)
    return lambda q: _cov_dense(q, p, nb, h, feats)


def neighbourhood_covariance(points, mask, nb: Neighbourhood = Neighbourhood()):
    """Neighbourhood covariance of every point.

    Returns:
      (C (N, 3, 3), count (N,) number of valid neighbours (Σ w for adaptive),
      valid (N,): point valid and count ≥ 3).
    """
    p, v, _, h = _prepare(points, mask, nb)
    cov, count = _rows(_cov_fn(p, v, nb, h), p, p.shape[0], nb.block)
    ok = v & (count >= _MIN_COUNT)
    return jnp.where(ok[:, None, None], cov, 0.0), count, ok


def covariance_at(points, mask, index: int, nb: Neighbourhood = Neighbourhood()):
    """Neighbourhood covariance around one point (O(N), no N×N work for knn/radius).

    Returns:
      (C (3, 3), count (), valid ()).
    """
    i = _norm_index(index, points.shape[0], "covariance_at")
    p, v, _, h = _prepare(points, mask, nb)
    cov, count = _cov_fn(p, v, nb, h)(p[i])
    ok = v[i] & (count >= _MIN_COUNT)
    return jnp.where(ok, cov, 0.0), count, ok


def eigh3(cov):
    """Closed-form eigen-decomposition of symmetric 3×3 matrices (trigonometric method).

    ~10× faster than batched LAPACK ``eigh`` on CPU for many small matrices. λ0 is accurate to
    O(eps·tr C) when it is isolated (planes, surfaces); when λ0 ≈ λ1 (a line) its error grows
    to O(sqrt(eps)·tr C), and its eigenvector is ill-defined anyway.

    Args:
      cov: (..., 3, 3) symmetric.
    Returns:
      (λ (..., 3) ascending, n (..., 3) unit eigenvector of λ0).
    """
    dt = cov.dtype
    c00, c11, c22 = cov[..., 0, 0], cov[..., 1, 1], cov[..., 2, 2]
    c01, c02, c12 = cov[..., 0, 1], cov[..., 0, 2], cov[..., 1, 2]
    q = (c00 + c11 + c22) / 3.0
    a, b, c = c00 - q, c11 - q, c22 - q
    p2 = (a * a + b * b + c * c + 2.0 * (c01 * c01 + c02 * c02 + c12 * c12)) / 6.0
    iso = p2 <= (jnp.finfo(dt).eps * jnp.maximum(jnp.abs(q), jnp.finfo(dt).tiny)) ** 2
    p = jnp.sqrt(jnp.where(iso, 1.0, p2))
    det = a * (b * c - c12 * c12) - c01 * (c01 * c - c12 * c02) + c02 * (c01 * c12 - b * c02)
    r = jnp.clip(det / (2.0 * p**3), -1.0, 1.0)
    phi = jnp.arccos(r) / 3.0
    lmax = q + 2.0 * p * jnp.cos(phi)
    lmin = q + 2.0 * p * jnp.cos(phi + 2.0 * jnp.pi / 3.0)
    lmid = 3.0 * q - lmax - lmin
    lam = jnp.where(iso[..., None], q[..., None], jnp.stack([lmin, lmid, lmax], -1))
    # Eigenvector of λ0: the largest cross product of two rows of C − λ0 I.
    m = cov - lam[..., 0, None, None] * jnp.eye(3, dtype=dt)
    r0, r1, r2 = m[..., 0, :], m[..., 1, :], m[..., 2, :]
    cands = jnp.stack([jnp.cross(r0, r1), jnp.cross(r0, r2), jnp.cross(r1, r2)], -2)
    nrm = jnp.sum(cands * cands, -1)
    best = jnp.argmax(nrm, -1)
    n = jnp.take_along_axis(cands, best[..., None, None], -2)[..., 0, :]
    nn = jnp.take_along_axis(nrm, best[..., None], -1)[..., 0]
    good = nn > jnp.finfo(dt).tiny
    n = jnp.where(good[..., None], n / jnp.sqrt(jnp.where(good, nn, 1.0))[..., None],
                  jnp.asarray([0.0, 0.0, 1.0], dt))
    return lam, n


def _sv_from_cov(cov, ok):
    lam, _ = eigh3(cov)
    lam = jnp.maximum(lam, 0.0)
    tr = jnp.sum(lam, axis=-1)
    ok = ok & (tr > jnp.finfo(cov.dtype).tiny)
    sv = jnp.where(ok, lam[..., 0] / jnp.where(ok, tr, 1.0), 0.0)
    return sv, ok


def surface_variation(points, mask, nb: Neighbourhood = Neighbourhood()):
    """Surface variation ``σ = λ0 / (λ0 + λ1 + λ2)`` of every point's neighbourhood.

    Returns:
      (σ (N,) in [0, 1/3], valid (N,)); σ = 0 where invalid.
    """
    cov, _, ok = neighbourhood_covariance(points, mask, nb)
    return _sv_from_cov(cov, ok)


def surface_variation_at(points, mask, index: int, nb: Neighbourhood = Neighbourhood()):
    """Surface variation at one point (the plastic-sheet feature).

    Returns:
      (σ (), valid ()).
    """
    cov, _, ok = covariance_at(points, mask, index, nb)
    return _sv_from_cov(cov, ok)


def _orient(n, p, viewpoint):
    """Flip normals n (..., 3) at p (..., 3) so that n · (viewpoint − p) ≥ 0."""
    s = jnp.sum(n * (viewpoint - p), axis=-1, keepdims=True)
    return jnp.where(s < 0, -n, n)


def normals(points, mask, nb: Neighbourhood = Neighbourhood(), viewpoint=(0.0, 0.0, 10.0)):
    """PCA normals (eigenvector of λ0 of each neighbourhood), oriented toward ``viewpoint``.

    Args:
      points: (N, 3). mask: (N,) bool. nb: neighbourhood. viewpoint: (3,) sensor position.
    Returns:
      (n (N, 3) unit normals (0 where invalid), valid (N,)).
    """
    cov, _, ok = neighbourhood_covariance(points, mask, nb)
    _, n = eigh3(cov)
    p, _ = valid_points(points, mask)
    n = _orient(n, p, jnp.asarray(viewpoint, p.dtype))
    return jnp.where(ok[:, None], n, 0.0), ok
