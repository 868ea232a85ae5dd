"""Independent numpy references for the features tests (plain loops, written from the formulas)."""

import numpy as np


def valid_of(points, mask):
    return mask & np.all(np.isfinite(points), axis=1)


def mean_spacing(points, mask):
    """Mean nearest-neighbour distance of the valid points (double loop)."""
    v = valid_of(points, mask)
    idx = [j for j in range(len(points)) if v[j]]
    return float(np.mean([min(np.linalg.norm(points[b] - points[a]) for b in idx if b != a) for a in idx]))


def neighbours(points, mask, i, kind, k=10, radius=5.0, spacing=None):
    """Indices and weights of the neighbourhood of point i (loop over all points)."""
    v = valid_of(points, mask)
    idx = [j for j in range(len(points)) if v[j]]
    if kind == "knn":
        d = [float(np.sum((points[j] - points[i]) ** 2)) for j in idx]
        order = np.argsort(d, kind="stable")[: min(k, len(points))]
        return [idx[o] for o in order], np.ones(len(order))
    if kind == "radius":
        sel = [j for j in idx if np.linalg.norm(points[j] - points[i]) <= radius]
        return sel, np.ones(len(sel))
    # adaptive: biweight with R = radius * mean nearest-neighbour spacing (exact for N <= 256)
    big_r = radius * (mean_spacing(points, mask) if spacing is None else spacing)
    w = [max(0.0, 1.0 - np.sum((points[j] - points[i]) ** 2) / big_r**2) ** 2 for j in idx]
    return idx, np.asarray(w)


def covariance(points, mask, i, kind, **kw):
    sel, w = neighbours(points, mask, i, kind, **kw)
    q = points[sel]
    m = w.sum()
    mu = (w[:, None] * q).sum(0) / m
    c = np.zeros((3, 3))
    for wj, qj in zip(w, q):
        c += wj * np.outer(qj - mu, qj - mu)
    return c / m, m


def surface_variation_and_normal(points, mask, i, kind, viewpoint=(0.0, 0.0, 10.0), **kw):
    c, m = covariance(points, mask, i, kind, **kw)
    lam, vec = np.linalg.eigh(c)
    n = vec[:, 0]
    if np.dot(n, np.asarray(viewpoint) - points[i]) < 0:
        n = -n
    return lam[0] / lam.sum(), n, m


def fpfh(points, normals, use, bins=45, soft=False):
    """Extended FPFH from given normals: n_c = normalised mean normal, Darboux angles, bins."""
    p = points[use]
    n = normals[use]
    pc = p.mean(0)
    nc = n.sum(0)
    nc = nc / np.linalg.norm(nc)
    vals = []
    for pi, ni in zip(p, n):
        d = pi - pc
        e = d / np.linalg.norm(d)
        u = nc
        v = np.cross(e, u)
        w = np.cross(u, v)
        vals.append((v @ ni, u @ e, np.arctan2(w @ ni, u @ ni)))
    vals = np.asarray(vals)
    out = []
    for col, (lo, hi, periodic) in enumerate([(-1, 1, False), (-1, 1, False), (-np.pi, np.pi, True)]):
        h = np.zeros(bins)
        for x in vals[:, col]:
            t = (x - lo) / (hi - lo) * bins
            if not soft:
                b = int(np.floor(t)) % bins if periodic else min(max(int(np.floor(t)), 0), bins - 1)
                h[b] += 1
            else:
                s = t - 0.5
                if periodic:
                    b0 = int(np.floor(s))
                    f = s - b0
                    h[b0 % bins] += 1 - f
                    h[(b0 + 1) % bins] += f
                else:
                    s = min(max(s, 0.0), bins - 1.0)
                    b0 = min(int(np.floor(s)), bins - 2)
                    f = s - b0
                    h[b0] += 1 - f
                    h[b0 + 1] += f
        out.append(h / len(vals))
    return np.concatenate(out), vals


def random_rotation(rng):
    q, r = np.linalg.qr(rng.normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def sheet(rng, n=120, bend=0.3):
    """A gently curved sheet z = bend·sin(x) + 0.1·y over [-1, 1]²."""
    xy = rng.uniform(-1, 1, size=(n, 2))
    z = bend * np.sin(xy[:, 0]) + 0.1 * xy[:, 1]
    return np.concatenate([xy, z[:, None]], 1)
