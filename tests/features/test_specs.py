"""Feature specs: registry, hashability, jit/vmap/plain agreement, values, lost points, errors."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

import features_reference as ref
from fogpr_jax import features as F

N = 60


@pytest.fixture(scope="module")
def specs():
    # knn for the towel keeps the numpy reference simple; the default (adaptive) is covered in
    # test_fpfh and below for jit/vmap agreement.
    return {
        # min_fraction 0: these check the arithmetic under masks (validity rules: test_tracker.py)
        "rolled_towel": F.make_spec("centroid_pair_distance", pair=(0, -1), min_fraction=0.0),
        "plastic_sheet": F.make_spec("centroid_surface_variation", point=4, min_fraction=0.0),
        "peg_in_hole": F.make_spec("two_points", points=(2, 7)),
        "towel_folding": F.make_spec("extended_fpfh", min_fraction=0.0),
    }


@pytest.fixture(scope="module")
def compute():
    return jax.jit(F.compute, static_argnums=0)


@pytest.fixture(scope="module")
def batch():
    rng = np.random.default_rng(4)
    pts = np.stack([ref.sheet(rng, n=N, bend=0.2 + 0.1 * b) for b in range(3)])
    mask = rng.uniform(size=(3, N)) > 0.1
    mask[:, [0, 2, 4, 7, N - 1]] = True
    return pts, mask


def test_registry_dims_and_names(specs):
    assert set(F.spec_names()) >= {"centroid_pair_distance", "centroid_surface_variation",
                                   "two_points", "extended_fpfh"}
    assert {k: s.dim for k, s in specs.items()} == {
        "rolled_towel": 4, "plastic_sheet": 4, "peg_in_hole": 6, "towel_folding": 135}


def test_the_task_names_are_aliases_of_the_specs_they_use():
    for old, new in F.ALIASES.items():
        assert new in F.spec_names() and old not in F.spec_names()
        assert F.make_spec(old) == F.make_spec(new) and F.make_spec(old).name == new
    assert F.make_spec("peg_in_hole", points=(2, 7)) == F.make_spec("two_points", points=(2, 7))
    with pytest.raises(ValueError, match="already registered"):
        F.register_spec("peg_in_hole", lambda: None)


def test_every_scene_names_a_registered_spec():
    from fogpr_jax.sim import registry

    for name, entry in registry.SCENES.items():
        assert entry.feature in F.spec_names(), name


def test_specs_are_hashable_values_that_compare_by_type_and_content():
    a = F.make_spec("rolled_towel", pair=[0, -1])
    assert a == F.make_spec("rolled_towel", pair=(0, -1)) and hash(a) == hash(F.make_spec("rolled_towel"))
    assert F.FeatureSpec("x", (F.Positions((0, 1)),)) != F.FeatureSpec("x", (F.PairDistance((0, 1)),))
    t = F.make_spec("towel_folding", neighbourhood={"kind": "knn", "k": 12})
    assert t.terms[0].neighbourhood == F.Neighbourhood("knn", k=12)
    assert hash(t) != hash(F.make_spec("towel_folding"))


@pytest.mark.parametrize("name", ["rolled_towel", "plastic_sheet", "peg_in_hole", "towel_folding"])
@pytest.mark.slow
def test_jit_vmap_and_plain_calls_agree(name, specs, compute, batch):
    pts, mask = batch
    spec = specs[name]
    plain = F.compute(spec, pts[1], mask[1])  # eager, op by op (slow: once)
    jit_ = [compute(spec, pts[b], mask[b]) for b in range(3)]
    vm = jax.vmap(lambda p, m: F.compute(spec, p, m))(pts, mask)
    lead = compute(spec, pts, mask)  # leading axes batched inside compute
    np.testing.assert_allclose(jit_[1][0], plain[0], atol=1e-12)
    assert plain[0].shape == (spec.dim,) and bool(plain[1])
    for b in range(3):
        for other in ((vm[0][b], vm[1][b]), (lead[0][b], lead[1][b])):
            np.testing.assert_allclose(other[0], jit_[b][0], atol=1e-12)
            assert bool(other[1]) == bool(jit_[b][1])


def test_values_match_numpy(specs, compute, batch):
    pts, mask = batch[0][0], batch[1][0]
    v = ref.valid_of(pts, mask)
    c = pts[v].mean(0)
    x, ok = compute(specs["rolled_towel"], pts, mask)
    np.testing.assert_allclose(x, np.r_[c, np.linalg.norm(pts[0] - pts[-1])], rtol=1e-12)
    x, ok = compute(specs["peg_in_hole"], pts, mask)
    np.testing.assert_allclose(x, np.r_[pts[2], pts[7]], rtol=0)
    x, ok = compute(specs["plastic_sheet"], pts, mask)
    s_ref, _, _ = ref.surface_variation_and_normal(pts, mask, 4, "knn", k=10)
    np.testing.assert_allclose(x, np.r_[c, s_ref], atol=1e-10)


def test_root_surface_variation_is_the_root_and_grows_linearly_with_a_bend(specs, compute, batch):
    pts, mask = batch[0][0], batch[1][0]
    x, ok = compute(specs["plastic_sheet"], pts, mask)
    xr, okr = compute(F.make_spec("centroid_root_surface_variation", point=4, min_fraction=0.0), pts, mask)
    np.testing.assert_allclose(xr, np.r_[x[:3], np.sqrt(x[3])], rtol=1e-12)
    assert bool(ok) and bool(okr) and 0.0 < float(x[3]) < float(xr[3])  # the root is larger below 1
    # near flat, a bend moves the root ~linearly: twice the bend, ~twice the root, ~4x the variation
    flat = [np.asarray(compute(F.make_spec("centroid_root_surface_variation", point=4), ref.sheet(
        np.random.default_rng(1), n=N, bend=b), np.ones(N, bool))[0][3]) for b in (0.02, 0.04)]
    assert 1.7 < flat[1] / flat[0] < 2.3


def test_the_offset_spec_appends_the_group_offset_on_the_chosen_axes(specs, compute, batch):
    pts, mask = batch[0][0], np.ones(N, bool)
    base, _ = compute(specs["plastic_sheet"], pts, mask)
    a, b = (0, 1, 2), (N - 3, N - 2, N - 1)
    off = pts[list(b)].mean(0) - pts[list(a)].mean(0)
    for axes in ((0, 1, 2), (2,), (1, 2)):
        spec = F.make_spec("centroid_surface_variation_offset", point=4, groups=(a, b), axes=axes)
        x, ok = compute(spec, pts, mask)
        assert spec.dim == 4 + len(axes) and x.shape == (spec.dim,) and bool(ok)
        np.testing.assert_allclose(x[:4], base, atol=1e-12)
        np.testing.assert_allclose(x[4:], off[list(axes)], atol=1e-12)
    lost = mask.copy()
    lost[N - 1] = False  # a point of group b lost: the whole vector is invalid
    assert not bool(compute(F.make_spec("centroid_surface_variation_offset", point=4, groups=(a, b),
                                        min_fraction=0.0), pts, lost)[1])
    with pytest.raises(ValueError, match="axes must be distinct axes among 0, 1, 2"):
        F.make_spec("centroid_surface_variation_offset", axes=(0, 3))
    with pytest.raises(ValueError, match="groups must be two sequences"):
        F.make_spec("centroid_surface_variation_offset", groups=((0, 1),))
    with pytest.raises(ValueError, match="at least one point in each group"):
        F.make_spec("centroid_surface_variation_offset", groups=((), (1,)))


def test_lost_points_give_invalid_flags_and_finite_values(specs, compute, batch):
    pts, mask = batch[0][0].copy(), batch[1][0].copy()
    pts[-1] = np.nan  # the rolled towel's pair point is lost
    x, ok = compute(specs["rolled_towel"], pts, mask)
    assert not bool(ok) and np.all(np.isfinite(x)) and float(x[3]) == 0.0
    np.testing.assert_allclose(x[:3], pts[ref.valid_of(pts, mask)].mean(0), rtol=1e-12)
    for spec in specs.values():
        x, ok = compute(spec, np.full((N, 3), np.nan), np.ones(N, bool))
        assert not bool(ok) and np.all(np.asarray(x) == 0)


@pytest.mark.slow
def test_float32_in_float32_out(specs, compute, batch):
    pts, mask = batch[0][0].astype(np.float32), batch[1][0]
    for spec in specs.values():
        x, ok = compute(spec, pts, mask)
        assert x.dtype == jnp.float32 and bool(ok)
        x64, _ = compute(spec, pts.astype(np.float64), mask)
        np.testing.assert_allclose(x, x64, atol=1e-4)


def test_bad_input_raises_clear_errors(specs):
    spec = specs["rolled_towel"]
    with pytest.raises(ValueError, match=r"points must have shape \(\.\.\., N, 3\)"):
        F.compute(spec, np.zeros((5, 2)), np.ones(5, bool))
    with pytest.raises(ValueError, match="mask must have shape"):
        F.compute(spec, np.zeros((2, 5, 3)), np.ones(5, bool))
    with pytest.raises(ValueError, match="out of range for a point set of N=3"):
        F.compute(F.make_spec("rolled_towel", pair=(0, 3)), np.zeros((3, 3)), np.ones(3, bool))
    with pytest.raises(ValueError, match="unknown feature spec 'towel'; registered: centroid_pair_distance"):
        F.make_spec("towel")
    with pytest.raises(TypeError, match="allowed overrides: pair"):
        F.make_spec("rolled_towel", pairs=(0, 1))
    with pytest.raises(TypeError, match="spec must be a FeatureSpec"):
        F.compute("rolled_towel", np.zeros((3, 3)), np.ones(3, bool))


def test_a_second_call_with_new_points_does_not_recompile(batch, count_compiles):
    f = jax.jit(F.compute, static_argnums=0)
    spec = F.make_spec("rolled_towel")
    pts, mask = batch
    f(spec, pts[0], mask[0])
    with count_compiles() as n:
        f(F.make_spec("rolled_towel"), pts[1] + 1.0, mask[1])  # equal spec, new data
    assert n[0] == 0


def _sheet_feedback_grid(margin=1):
    """The plastic sheet scene's 25 feedback points at rest (its 9 x 6 grid, 4 cm spacing, the
    scene's own selection, ``margin`` columns in from the held edges) and the scene's keyword
    arguments of its feature spec."""
    from fogpr_jax.sim import scenes

    cfg = scenes.default_config("plastic_sheet", feedback_margin=margin)
    ij = np.array([(i, j, 0) for i in range(9) for j in range(6)])
    idx, kw = scenes._feedback(cfg, ij)
    return ij[list(idx)] * 0.04, kw


def test_the_sheets_point_positions_sit_at_its_free_edges_rows_from_margin_to_margin():
    # feature="point_positions" on the sheet (grasp short_edges): n_feedback // 2 columns from
    # feedback_margin in from one held edge to as far from the other, each at rows 1 and ny - 1
    # (next to the free edges); an odd or too small n_feedback is refused by name.
    from fogpr_jax.sim import scenes

    ij = np.array([(i, j, 0) for i in range(9) for j in range(6)])
    cfg = scenes.default_config("plastic_sheet", feature="point_positions", n_feedback=6, feedback_margin=2)
    idx, kw = scenes._feedback(cfg, ij)
    assert [tuple(ij[i][:2]) for i in idx] == [(2, 1), (2, 4), (4, 1), (4, 4), (6, 1), (6, 4)]
    assert kw == {"points": tuple(range(6))}
    spec = F.make_spec("point_positions", **kw)
    pts = jnp.asarray(ij[list(idx)] * 0.04, jnp.float64)
    x, ok = F.compute(spec, pts, jnp.ones(6, bool))
    np.testing.assert_array_equal(np.asarray(x), np.asarray(pts).reshape(-1))
    assert bool(ok)
    for bad in (5, 2):
        with pytest.raises(ValueError, match="even n_feedback >= 4"):
            scenes._feedback(scenes.default_config("plastic_sheet", feature="point_positions", n_feedback=bad), ij)
    with pytest.raises(ValueError, match="short edges"):
        scenes._feedback(scenes.default_config("rolled_towel", feature="point_positions"), ij)


@pytest.mark.parametrize("margin", [1, 2], ids=["margin1", "margin2"])
@pytest.mark.parametrize("bend", [(1.0, 0.0, 0.0), (1.0, 0.5, 0.0)], ids=["cylinder", "bowl"])
def test_the_sheet_surface_variation_has_no_jumps_on_its_feedback_grid(bend, margin):
    # On the sheet's feedback grid four neighbours of the centre point are equidistant: a kNN
    # neighbourhood of 10 takes two of the four, and which two flips with sub-micrometre noise
    # (a jump of ~5 % of the value). The scene's neighbourhood is continuous there: changes
    # proportional to the noise.
    grid, kw = _sheet_feedback_grid(margin)
    g = grid - grid[kw["point"]]
    a, b, c = bend
    pts = np.c_[g[:, :2], a * g[:, 0] ** 2 + b * g[:, 1] ** 2 + c * g[:, 0] * g[:, 1]]
    eps = 1e-7
    noisy = pts[None] + eps * np.random.default_rng(0).normal(size=(40,) + pts.shape)
    mask = np.ones(len(pts), bool)

    def jump(spec):
        f = jax.jit(jax.vmap(lambda p: F.compute(spec, p, mask)[0][3]))
        return float(np.max(np.abs(np.asarray(f(noisy)) - float(f(pts[None])[0]))))

    scene = F.make_spec("centroid_surface_variation", **kw)
    knn10 = F.make_spec("centroid_surface_variation", point=kw["point"], neighbourhood={"kind": "knn", "k": 10})
    assert scene != knn10 and bool(F.compute(scene, pts, mask)[1])
    assert jump(scene) < 1e-6  # Lipschitz ~1/m: ~1e-7 for 1e-7 m of noise
    if margin == 1:  # the tie of the grid next to the held edges
        assert jump(knn10) > 1e-5  # a jump whatever the noise's size


def test_point_positions_stack_the_named_points_or_all_of_them(compute, batch):
    pts, mask = batch[0][0], batch[1][0]
    some = F.make_spec("point_positions", points=(0, 4, -1))
    x, ok = compute(some, pts, mask)
    assert some.dim == 9 and bool(ok)
    np.testing.assert_array_equal(x, np.r_[pts[0], pts[4], pts[-1]])
    every = F.make_spec("point_positions", n_points=3)
    np.testing.assert_array_equal(compute(every, pts[:3], mask[:3])[0], pts[:3].reshape(-1))
    lost = mask.copy()
    lost[4] = False
    assert not bool(compute(some, pts, lost)[1])  # a lost named point: not a biased number
    with pytest.raises(ValueError, match="points=|n_points"):
        F.make_spec("point_positions")
