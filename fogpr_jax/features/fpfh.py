r"""Extended FPFH: the local (135-bin) part of the Viewpoint Feature Histogram (Rusu et al. 2010).

For every valid point i with normal n_i, against the centroid p_c and its normal n_c (the mean of
the oriented point normals, as in VFH; the cloud's PCA normal if that mean vanishes):

.. math::
    e_i = \frac{p_i − p_c}{‖p_i − p_c‖},\ u = n_c,\ v = e_i × u,\ w = u × v,\\
    \cos α = v·n_i,\quad \cos φ = u·e_i,\quad θ = \operatorname{atan2}(w·n_i,\ u·n_i).

v is used as written in the paper (not renormalised), so the angles stay continuous where e_i ∥ u.
cos α and cos φ are binned over [−1, 1], θ over [−π, π); each into ``bins`` bins, each block
normalised to sum 1 over the contributing points → a 3·bins vector (135-D for 45 bins).

Hard bins jump when a point crosses a bin edge. The soft variant spreads each value linearly over
the two nearest bin centres (θ wraps around), so the histogram is a continuous, piecewise-linear
function of the points: better for the GP, which learns from feature velocities δx.
"""

from __future__ import annotations

import jax.numpy as jnp

from fogpr_jax.features.geometry import (
    Neighbourhood,
    centroid,
    eigh3,
    normals,
    valid_points,
)

__all__ = ["darboux_angles", "histogram", "extended_fpfh", "centroid_normal"]

_RANGES = ((-1.0, 1.0, False), (-1.0, 1.0, False), (-jnp.pi, jnp.pi, True))


def centroid_normal(n, ok, p, v, viewpoint):
    """n_c: normalised mean of the valid oriented normals, else the cloud's PCA normal.

    Args:
      n: (N, 3) normals. ok: (N,) normal valid. p: (N, 3) points. v: (N,) point valid.
      viewpoint: (3,).
    Returns:
      (n_c (3,), valid ()).
    """
    dt = p.dtype
    mean = jnp.sum(jnp.where(ok[:, None], n, 0.0), 0)
    norm = jnp.sqrt(jnp.sum(mean**2))
    eps = jnp.sqrt(jnp.finfo(dt).eps)
    c, _ = centroid(p, v)
    d = jnp.where(v[:, None], p - c, 0.0)
    # Σ d dᵀ as one product with ones (the (3, N) @ (N, 3) dot is slower on CPU), and the
    # closed-form eigenvector (LAPACK's eigh costs more than the rest of this function)
    scatter = (jnp.ones_like(d[:, 0]) @ (d[:, :, None] * d[:, None, :]).reshape(-1, 9)).reshape(3, 3)
    _, pca = eigh3(scatter)
    pca = jnp.where(jnp.dot(pca, viewpoint - c) < 0, -pca, pca)
    big = norm > eps * jnp.maximum(jnp.sum(ok), 1)
    nc = jnp.where(big, mean / jnp.where(big, norm, 1.0), pca)
    return nc, (jnp.sum(ok) >= 1)


def darboux_angles(points, normals_, ok, p_c, n_c):
    """(cos α, cos φ, θ) of every point against (p_c, n_c).

    Args:
      points: (N, 3). normals_: (N, 3) unit. ok: (N,) use this point. p_c, n_c: (3,).
    Returns:
      (cos_alpha (N,), cos_phi (N,), theta (N,), ok (N,): ok and p_i ≠ p_c); zeros where not ok.
    """
    # per component: (N,) arrays rather than (N, 3) rows (XLA's CPU code is slow on 3-wide axes)
    d = [points[:, k] - p_c[k] for k in range(3)]
    nr = [normals_[:, k] for k in range(3)]
    r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    ok = ok & (r2 > jnp.finfo(points.dtype).tiny)
    r = jnp.sqrt(jnp.where(ok, r2, 1.0))
    e = [x / r for x in d]
    u = [n_c[k] for k in range(3)]
    v = _cross(e, u)
    w = _cross(u, v)
    cos_a = _dot(v, nr)
    cos_p = _dot(u, e)
    theta = jnp.arctan2(_dot(w, nr), _dot(u, nr))
    z = jnp.zeros_like(cos_a)
    return jnp.where(ok, cos_a, z), jnp.where(ok, cos_p, z), jnp.where(ok, theta, z), ok


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def histogram(values, ok, lo: float, hi: float, bins: int, soft: bool, periodic: bool = False):
    """Normalised histogram of ``values`` over [lo, hi) with ``bins`` bins.

    Soft: weight ``max(0, 1 − |t − b|)`` for bin centre b in bin coordinates t (θ: circular
    distance), each value's weights summing to 1: nonzero for the two centres around t only.
    Hard: one-hot of ``floor(t)`` clipped.
    Returns:
      (bins,) summing to 1 when any value is ok, else zeros.
    """
    return _scatter(_bin_weights(values, ok, lo, hi, bins, soft, periodic), ok, bins)


def _bin_weights(values, ok, lo: float, hi: float, bins: int, soft: bool, periodic: bool):
    """The bins each value falls in and its weights there: a list of (idx (N,), w (N,)), w 0
    for values not ok.

    A scatter-add of two weights per value, where the dense (N, bins) weights and their sum
    over N took ~2.5× as long on CPU (N = 1000, float32).
    """
    dt = values.dtype
    values = jnp.where(ok, values, lo)  # any finite value: its weight is 0
    okf = ok.astype(dt)
    t = (values - lo) / (hi - lo) * bins
    if soft and bins == 1:  # one centre: its distance is the circular one for θ (weights < 1)
        d = jnp.minimum(_wrap(t - 0.5, 1), 1.0 - _wrap(t - 0.5, 1)) if periodic else 0.0
        return [(jnp.zeros(values.shape, jnp.int32), jnp.maximum(0.0, 1.0 - d) * okf)]
    if soft:
        t = t - 0.5  # bin centres at integers 0..bins-1
        if periodic:
            t = _wrap(t, bins)
            b0 = jnp.clip(jnp.floor(t), 0, bins - 1)
            b1 = jnp.where(b0 >= bins - 1, 0.0, b0 + 1)  # the last centre's right neighbour is the first
        else:
            t = jnp.clip(t, 0.0, bins - 1.0)
            b0 = jnp.clip(jnp.floor(t), 0, bins - 2)
            b1 = b0 + 1
        f = t - b0  # the distance to b0; 1 − f to b1
        return [(b0.astype(jnp.int32), (1.0 - f) * okf), (b1.astype(jnp.int32), f * okf)]
    if periodic:
        t = _wrap(t, bins)
    return [(jnp.clip(jnp.floor(t), 0, bins - 1).astype(jnp.int32), okf)]


def _scatter(parts, ok, size: int):
    """Σ of the (idx, w) parts into ``size`` bins, normalised by the ok count; one scatter per
    part (joined into one array first, XLA's CPU backend recomputes the angles per element)."""
    dt = parts[0][1].dtype
    h = jnp.zeros(size, dt)
    for idx, w in parts:
        h = h.at[idx].add(w, mode="promise_in_bounds")
    return h / jnp.maximum(jnp.sum(ok), 1).astype(dt)


def _wrap(t, bins: int):
    """``jnp.mod(t, bins)`` (the same value for t in [-bins, 2·bins)) without the float
    remainder, which took XLA's CPU backend ~30 µs per 1000 values (a tenth of the histograms)."""
    return t - bins * jnp.floor(t / bins)


def extended_fpfh(points, mask, bins: int = 45, soft: bool = True,
                  nb: Neighbourhood = Neighbourhood(), viewpoint=(0.0, 0.0, 10.0)):
    """Extended FPFH histogram of a point set (see the module docstring).

    Args:
      points: (N, 3). mask: (N,) bool. bins: bins per angle (static). soft: soft binning.
      nb: neighbourhood for the PCA normals. viewpoint: (3,) normals face it.
    Returns:
      (h (3·bins,), valid: some point has a valid normal and p_i ≠ p_c).
    """
    p, v = valid_points(points, mask)
    vp = jnp.asarray(viewpoint, p.dtype)
    n, ok = normals(p, v, nb, vp)
    c, _ = centroid(p, v)
    n_c, nc_ok = centroid_normal(n, ok, p, v, vp)
    ca, cp, th, use = darboux_angles(p, n, ok, c, n_c)
    # the three histograms side by side in one array of 3·bins slots
    parts = [(i + k * bins, w) for k, (x, (lo, hi, per)) in enumerate(zip((ca, cp, th), _RANGES))
             for i, w in _bin_weights(x, use, lo, hi, bins, soft, per)]
    return _scatter(parts, use, 3 * bins), nc_ok & jnp.any(use)
