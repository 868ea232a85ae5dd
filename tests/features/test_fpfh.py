"""Extended FPFH against an independent numpy pipeline, invariances, masks and smoothness."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import features_reference as ref
from fogpr_jax import features as F

KNN = F.Neighbourhood("knn", k=8)
VP = (0.3, -0.2, 6.0)


@pytest.fixture(scope="module")
def fpfh():
    """extended_fpfh compiled once: (points, mask, bins, soft, nb, viewpoint) with the last four static."""
    return jax.jit(F.extended_fpfh, static_argnums=(2, 3, 4, 5))


@pytest.fixture(scope="module")
def cloud():
    rng = np.random.default_rng(7)
    return ref.sheet(rng, n=150, bend=0.5)


def numpy_pipeline(pts, mask, soft, k=8, vp=VP):
    """Normals by a numpy loop (kNN PCA, oriented), then the reference histogram."""
    v = ref.valid_of(pts, mask)
    normals = np.zeros_like(pts)
    for i in np.flatnonzero(v):
        _, normals[i], _ = ref.surface_variation_and_normal(pts, mask, i, "knn", viewpoint=vp, k=k)
    return ref.fpfh(pts, normals, v, soft=soft)


@pytest.mark.parametrize("soft", [False, True])
def test_histogram_matches_an_independent_numpy_pipeline(fpfh, cloud, soft):
    mask = np.ones(len(cloud), bool)
    h, ok = fpfh(cloud, mask, 45, soft, KNN, VP)
    h_ref, _ = numpy_pipeline(cloud, mask, soft)
    assert bool(ok) and h.shape == (135,)
    np.testing.assert_allclose(h, h_ref, atol=1e-9)
    np.testing.assert_allclose(np.asarray(h).reshape(3, 45).sum(1), 1.0, rtol=1e-12)


def test_darboux_angles_match_the_formulas_on_one_point():
    p = jnp.asarray([[1.0, 2.0, 0.5]])
    n = jnp.asarray([[0.0, 0.6, 0.8]])
    pc, nc = jnp.zeros(3), jnp.asarray([0.0, 0.0, 1.0])
    ca, cp, th, ok = F.darboux_angles(p, n, jnp.ones(1, bool), pc, nc)
    e = np.array([1.0, 2.0, 0.5]) / np.linalg.norm([1.0, 2.0, 0.5])
    v = np.cross(e, [0, 0, 1.0])
    w = np.cross([0, 0, 1.0], v)
    assert float(ca[0]) == pytest.approx(v @ [0, 0.6, 0.8])
    assert float(cp[0]) == pytest.approx(e[2])
    assert float(th[0]) == pytest.approx(np.arctan2(w @ [0, 0.6, 0.8], 0.8))
    assert bool(ok[0])


def test_angles_and_histograms_are_invariant_to_rotation_and_translation(fpfh, cloud):
    rng = np.random.default_rng(3)
    R, t = ref.random_rotation(rng), rng.normal(size=3)
    moved = cloud @ R.T + t
    vp_moved = tuple(np.asarray(VP) @ R.T + t)
    mask = np.ones(len(cloud), bool)
    for soft in (False, True):
        h0, _ = fpfh(cloud, mask, 45, soft, KNN, VP)
        h1, _ = fpfh(moved, mask, 45, soft, KNN, vp_moved)
        np.testing.assert_allclose(h1, h0, atol=1e-9)
    _, a0 = numpy_pipeline(cloud, mask, False)
    _, a1 = numpy_pipeline(moved, mask, False, vp=vp_moved)
    np.testing.assert_allclose(a1, a0, atol=1e-9)  # the angles themselves, not only their bins


def test_histograms_are_invariant_to_point_order(fpfh, cloud):
    perm = np.random.default_rng(5).permutation(len(cloud))
    mask = np.ones(len(cloud), bool)
    mask[::9] = False
    for soft in (False, True):
        h0, _ = fpfh(cloud, mask, 45, soft, KNN, VP)
        h1, _ = fpfh(cloud[perm], mask[perm], 45, soft, KNN, VP)
        np.testing.assert_allclose(h1, h0, atol=1e-12)


@pytest.mark.parametrize("nb", [KNN, F.Neighbourhood("adaptive", radius=5.0)], ids=["knn", "adaptive"])
def test_masking_points_out_equals_computing_on_the_subset(fpfh, cloud, nb):
    rng = np.random.default_rng(11)
    keep = rng.uniform(size=len(cloud)) > 0.3
    pts = cloud.copy()
    pts[~keep] = rng.normal(size=((~keep).sum(), 3)) * 50  # garbage where lost
    pts[np.flatnonzero(~keep)[:3]] = np.nan
    h_mask, ok_m = fpfh(pts, keep, 45, True, nb, VP)
    h_sub, ok_s = jax.jit(F.extended_fpfh, static_argnums=(2, 3, 4, 5))(cloud[keep], np.ones(keep.sum(), bool), 45, True, nb, VP)
    assert bool(ok_m) and bool(ok_s)
    np.testing.assert_allclose(h_mask, h_sub, atol=1e-12)


def test_too_few_points_give_an_invalid_zero_histogram_not_nan(fpfh, cloud):
    mask = np.zeros(len(cloud), bool)
    mask[:2] = True
    h, ok = fpfh(cloud, mask, 45, True, KNN, VP)
    assert not bool(ok) and np.all(np.asarray(h) == 0)
    h, ok = fpfh(np.full_like(cloud, np.nan), np.ones(len(cloud), bool), 45, True, KNN, VP)
    assert not bool(ok) and np.all(np.isfinite(h))


def test_soft_bins_change_smoothly_while_hard_bins_jump_on_a_slowly_bending_cloud(fpfh):
    """δx between steps: soft bins scale with the step (Lipschitz); hard bins jump by whole counts."""
    rng = np.random.default_rng(2)
    xy = rng.uniform(-1, 1, size=(200, 2))
    mask = np.ones(200, bool)
    nb = F.Neighbourhood("adaptive", radius=5.0)

    def feats(soft, dt):
        out = []
        for s in range(6):
            bend = 0.4 + s * dt
            pts = np.concatenate([xy, (bend * np.sin(xy[:, 0]) + 0.1 * xy[:, 1])[:, None]], 1)
            out.append(np.asarray(fpfh(pts, mask, 45, soft, nb, VP)[0]))
        return np.linalg.norm(np.diff(out, axis=0), axis=1)

    soft1, soft2 = feats(True, 1e-3), feats(True, 5e-4)
    hard1 = feats(False, 1e-3)
    # Halving the step halves the soft change (to first order).
    assert 0.35 < soft2.mean() / soft1.mean() < 0.65
    # Hard bins: some step moves a whole point's mass (≥ 1/N per block) — far larger jumps.
    assert hard1.max() > 3 * soft1.max()


def test_the_histogram_of_a_large_set_is_the_same_with_the_sorted_and_the_dense_search(fpfh):
    # from 256 points the adaptive neighbourhoods are found by sorting (search="auto")
    rng = np.random.default_rng(12)
    pts = ref.sheet(rng, n=600, bend=0.5)
    mask = rng.uniform(size=600) > 0.05
    for soft in (True, False):
        h_s, ok_s = fpfh(pts, mask, 45, soft, F.Neighbourhood("adaptive", radius=5.0), VP)
        h_d, ok_d = fpfh(pts, mask, 45, soft, F.Neighbourhood("adaptive", radius=5.0, search="dense"), VP)
        assert bool(ok_s) and bool(ok_d)
        np.testing.assert_allclose(h_s, h_d, rtol=0, atol=1e-12)


def _dense_histogram(values, ok, lo, hi, bins, soft, periodic):
    """The histogram as the dense (N, bins) weights of the docstring, in numpy."""
    t = (values - lo) / (hi - lo) * bins
    b = np.arange(bins)
    if soft:
        t = t - 0.5
        if periodic:
            t = np.mod(t, bins)
            d = np.abs(t[:, None] - b)
            d = np.minimum(d, bins - d)
        else:
            d = np.abs(np.clip(t, 0, bins - 1)[:, None] - b)
        w = np.maximum(0.0, 1.0 - d)
    else:
        if periodic:
            t = np.mod(t, bins)
        w = (np.clip(np.floor(t), 0, bins - 1)[:, None] == b).astype(float)
    return np.where(ok[:, None], w, 0.0).sum(0) / max(ok.sum(), 1)


@pytest.mark.parametrize("bins", [1, 2, 45])
@pytest.mark.parametrize("soft, periodic", [(True, False), (True, True), (False, False), (False, True)])
def test_the_scattered_histogram_equals_the_dense_bin_weights(bins, soft, periodic):
    rng = np.random.default_rng(bins)
    lo, hi = (-np.pi, np.pi) if periodic else (-1.0, 1.0)
    x = rng.uniform(lo, hi, 400)
    x[:4] = [lo, hi, 0.5 * (lo + hi), np.nextafter(hi, lo)]  # range ends and a centre
    ok = rng.uniform(size=400) > 0.2
    x[np.flatnonzero(~ok)[:3]] = np.nan  # skipped values may be anything
    h = F.histogram(jnp.asarray(x), jnp.asarray(ok), lo, hi, bins, soft, periodic)
    np.testing.assert_allclose(h, _dense_histogram(np.nan_to_num(x), ok, lo, hi, bins, soft, periodic),
                               rtol=0, atol=1e-14)
    if not (soft and periodic and bins == 1):  # one circular centre: weights below 1
        assert float(jnp.sum(h)) == pytest.approx(1.0, rel=1e-12)
