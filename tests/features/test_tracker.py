"""The feedback-point tracker (constant-velocity Kalman filter) and the features' validity rules."""

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from fogpr_jax import features as F
from fogpr_jax.features.tracker import TrackerParams, steady_state_std, tracker_init, tracker_step


def _riccati_std(r, q):
    """Steady-state posterior position std of the constant-velocity filter, iterated here in numpy."""
    F, H = np.array([[1.0, 1.0], [0.0, 1.0]]), np.array([[1.0, 0.0]])
    Q = q**2 * np.array([[0.25, 0.5], [0.5, 1.0]])
    P = np.eye(2)
    for _ in range(5000):
        Pp = F @ P @ F.T + Q
        K = Pp @ H.T / (H @ Pp @ H.T + r**2)
        P = (np.eye(2) - K @ H) @ Pp
    return float(np.sqrt(P[0, 0]))


def _run(params, pts, masks):
    def f(s, zm):
        s, est, fresh = tracker_step(s, params, *zm)
        return s, (est, fresh, s.age)

    return jax.jit(lambda s, a, b: jax.lax.scan(f, s, (a, b)))(tracker_init(pts.shape[1]), pts, masks)


@pytest.mark.slow
def test_tracker_error_on_a_noisy_random_acceleration_trajectory_matches_the_riccati_solution():
    # Truth follows the filter's own model (white acceleration q), observed with noise r.
    rng = np.random.default_rng(0)
    T, N, r, q = 3000, 20, 1e-3, 2e-4
    acc = q * rng.normal(size=(T, N, 3))
    vel = np.cumsum(acc, axis=0)
    pos = np.cumsum(vel, axis=0) - 0.5 * acc  # the discrete model's position increment v + a/2
    z = pos + r * rng.normal(size=pos.shape)
    params = TrackerParams(meas_std=r, accel_std=q)
    _, (est, fresh, _) = _run(params, jnp.asarray(z), jnp.ones((T, N), bool))
    err = np.asarray(est)[500:] - pos[500:]
    rmse = np.sqrt(np.mean(err**2))
    expected = _riccati_std(r, q)
    np.testing.assert_allclose(steady_state_std(r, q), expected, rtol=1e-9)
    assert expected < 0.75 * r  # the filter does reduce the noise here
    assert abs(rmse - expected) < 0.05 * expected
    assert bool(np.asarray(fresh).all())


@pytest.mark.slow
def test_a_lost_point_is_predicted_at_constant_velocity_and_goes_stale_after_max_age():
    T, N = 40, 3
    v = np.array([1e-3, -2e-3, 5e-4])
    truth = np.arange(T)[:, None, None] * v[None, None, :] + np.zeros((1, N, 3))
    masks = np.ones((T, N), bool)
    masks[25:, 1] = False  # point 1 lost from frame 25 on
    params = TrackerParams(meas_std=1e-4, accel_std=1e-5, max_age=8, lost_velocity=1.0, neighbour_motion=0.0)
    _, (est, fresh, age) = _run(params, jnp.asarray(truth), jnp.asarray(masks))
    est, fresh, age = map(np.asarray, (est, fresh, age))
    # while lost, the prediction keeps following the straight line (the velocity was learned)
    np.testing.assert_allclose(est[25:34, 1], truth[25:34, 1], atol=2e-5)
    np.testing.assert_array_equal(age[25:, 1], np.arange(1, T - 25 + 1))
    assert fresh[25 + 7, 1] and not fresh[25 + 8, 1]  # age 8 is the last fresh frame
    assert fresh[:, [0, 2]].all()
    # lost_velocity 0 holds the last estimate instead
    _, (est_h, _, _) = _run(params._replace(lost_velocity=0.0), jnp.asarray(truth), jnp.asarray(masks))
    np.testing.assert_allclose(np.asarray(est_h)[25:, 1], np.asarray(est_h)[24, 1] + 0 * truth[25:, 1], atol=1e-15)


@pytest.mark.slow
def test_never_seen_points_are_not_fresh_and_the_disabled_tracker_passes_through():
    z = jnp.ones((2, 3))
    s = tracker_init(2)
    s, est, fresh = tracker_step(s, TrackerParams(), z, jnp.array([True, False]))
    assert bool(fresh[0]) and not bool(fresh[1])
    np.testing.assert_array_equal(est[0], z[0])
    _, est_off, fresh_off = tracker_step(s, TrackerParams(enabled=0.0), 2 * z, jnp.array([False, True]))
    np.testing.assert_array_equal(fresh_off, [False, True])
    np.testing.assert_array_equal(est_off[1], 2 * z[1])


@pytest.mark.slow
def test_the_tracker_vmaps_over_worlds():
    rng = np.random.default_rng(1)
    z = jnp.asarray(rng.normal(size=(4, 5, 3)))
    m = jnp.asarray(rng.uniform(size=(4, 5)) > 0.3)
    s0 = jax.vmap(lambda _: tracker_init(5))(jnp.arange(4))
    s1, est, fresh = jax.vmap(lambda s, a, b: tracker_step(s, TrackerParams(), a, b))(s0, z, m)
    for i in range(4):
        _, e, f = tracker_step(tracker_init(5), TrackerParams(), z[i], m[i])
        np.testing.assert_allclose(est[i], e, atol=1e-15)
        np.testing.assert_array_equal(fresh[i], f)


def test_the_rolled_towel_centroid_under_dropout_is_invalid_rather_than_biased():
    # Five feedback points spread over 0.4 m: losing one moves a visible-points centroid by cm.
    pts = jnp.asarray(np.stack([np.linspace(-0.2, 0.2, 5), np.zeros(5), 0.3 + 0.05 * np.linspace(-1, 1, 5) ** 2], 1))
    mask = jnp.array([True, False, True, True, True])  # an interior point (not the pair's)
    biased = F.make_spec("rolled_towel", min_fraction=0.0)
    x_b, ok_b = F.compute(biased, pts, mask)
    x_true, _ = F.compute(biased, pts, jnp.ones(5, bool))
    assert bool(ok_b) and float(jnp.linalg.norm(x_b[:3] - x_true[:3])) > 0.02  # 2.5 cm
    x, ok = F.compute(F.make_spec("rolled_towel"), pts, mask)  # default: every point needed
    assert not bool(ok)
    # with the tracker holding the lost point the feature is valid and unbiased
    s = tracker_init(5)
    s, _, _ = tracker_step(s, TrackerParams(), pts, jnp.ones(5, bool))
    s, est, fresh = tracker_step(s, TrackerParams(), pts, mask)
    x_t, ok_t = F.compute(F.make_spec("rolled_towel"), est, fresh)
    assert bool(ok_t) and float(jnp.linalg.norm(x_t - x_true)) < 1e-9


def test_a_lost_point_follows_its_neighbours_motion_under_noise():
    # A strap of 5 points turning and lifting: each point moves differently (affine along it).
    rng = np.random.default_rng(2)
    T, N, r = 60, 5, 1e-3
    u = np.linspace(-1, 1, N)
    t = np.arange(T)[:, None]
    truth = np.stack([0.2 * u + 0 * t, 0.002 * t * u, 0.3 + 0.001 * t * (1 + u)], -1)
    z = truth + r * rng.normal(size=truth.shape)
    masks = np.ones((T, N), bool)
    masks[30:45, 2] = False  # the middle point is lost for 15 frames
    errs = {}
    for name, kw in {"neighbours": {}, "hold": dict(neighbour_motion=0.0),
                     "own_velocity": dict(neighbour_motion=0.0, lost_velocity=1.0)}.items():
        _, (est, fresh, _) = _run(TrackerParams(meas_std=r, max_age=20, **kw), jnp.asarray(z), jnp.asarray(masks))
        errs[name] = np.linalg.norm(np.asarray(est)[44, 2] - truth[44, 2])
    # holding lags by the 15 frames of motion (~1.6 cm), extrapolating its own noisy velocity is
    # worse (~5 cm); following the neighbours leaves the random walk of their noisy motion (~4 mm)
    assert errs["hold"] > 0.01
    assert errs["neighbours"] < 6e-3 and errs["neighbours"] < 0.35 * errs["hold"], errs


def _neighbour_motion_reference(prev_pos, prev_seen, new_pos, mask, gain):
    """The lost points' neighbour term written densely in numpy (all N rows, then the lost ones)."""
    moved = mask & prev_seen
    disp = np.where(moved[:, None], new_pos - prev_pos, 0.0)
    d2 = np.sum((prev_pos[:, None, :] - prev_pos[None, :, :]) ** 2, -1)
    centred = np.sum((prev_pos - prev_pos.mean(0)) ** 2, -1)
    scale2 = np.mean(np.where(prev_seen, centred, 0.0)) + 1e-12
    w = np.where(moved[None, :], 1.0 / (d2 + 1e-4 * scale2), 0.0)
    nbr = (w @ disp) / np.maximum(w.sum(1, keepdims=True), 1e-30)
    follow = prev_seen & ~mask & moved.any()
    return np.where(follow[:, None], new_pos + gain * nbr, new_pos)


@pytest.mark.parametrize("n_lost", [0, 1, 31, 32, 33, 150])
def test_lost_points_follow_the_dense_neighbour_formula_for_any_number_lost(n_lost):
    # The term is computed for the lost rows only, 32 at a time: every count of passes.
    rng = np.random.default_rng(n_lost)
    n = 200
    p0 = rng.uniform(-0.2, 0.2, size=(n, 3))
    params = TrackerParams(meas_std=1e-3, neighbour_motion=0.7)
    s = tracker_init(n)
    for _ in range(3):
        s, _, _ = tracker_step(s, params, p0 + 1e-3 * rng.normal(size=(n, 3)), jnp.ones(n, bool))
    z = p0 + 0.01 * p0[:, [1, 2, 0]] + 1e-3 * rng.normal(size=(n, 3))
    mask = np.ones(n, bool)
    mask[rng.permutation(n)[:n_lost]] = False
    step = jax.jit(tracker_step)
    s1, est, _ = step(s, params, jnp.asarray(np.where(mask[:, None], z, np.nan)), jnp.asarray(mask))
    # the Kalman part alone (neighbour_motion 0), then the neighbour term in numpy on top
    _, est0, _ = step(s, params._replace(neighbour_motion=0.0), jnp.asarray(z), jnp.asarray(mask))
    want = _neighbour_motion_reference(np.asarray(s.pos), np.asarray(s.seen), np.asarray(est0), mask, 0.7)
    np.testing.assert_allclose(np.asarray(est), want, rtol=0, atol=1e-13)
    assert bool(jnp.all(jnp.isfinite(s1.pos)))


def test_the_neighbour_term_vmaps_over_worlds_with_different_numbers_lost():
    rng = np.random.default_rng(4)
    B, n = 3, 80
    p0 = rng.uniform(-0.2, 0.2, size=(n, 3))
    s = tracker_init(n)
    s, _, _ = tracker_step(s, TrackerParams(), p0, jnp.ones(n, bool))
    z = jnp.asarray(p0 + 0.01 + 1e-3 * rng.normal(size=(B, n, 3)))
    masks = np.ones((B, n), bool)
    masks[1, :5] = False
    masks[2, 10:60] = False  # two passes in this world, none in world 0
    _, est, _ = jax.vmap(lambda z, m: tracker_step(s, TrackerParams(), z, m))(z, jnp.asarray(masks))
    for i in range(B):
        _, e, _ = tracker_step(s, TrackerParams(), z[i], jnp.asarray(masks[i]))
        np.testing.assert_allclose(est[i], e, rtol=0, atol=1e-14)


def test_the_command_aware_model_learns_each_points_gain_and_filters_below_the_noise():
    # Points move by G_i u_t for random commands u_t (a quasi-static object); r = 1 mm noise.
    rng = np.random.default_rng(3)
    T, N, U, r = 400, 6, 6, 1e-3
    G_true = 0.5 * rng.normal(size=(N, 3, U))
    u = 3e-3 * rng.normal(size=(T, U)) * (rng.uniform(size=(T, 1)) < 0.7)  # moves and pauses
    truth = np.cumsum(np.einsum("nij,tj->tni", G_true, u), axis=0)
    z = truth + r * rng.normal(size=truth.shape)
    masks = np.ones((T, N), bool)
    masks[300:320, 0] = False  # point 0 lost for 20 frames while the robot moves

    def run(params, n_command):
        def f(s, xs):
            zi, mi, ui = xs
            s, est, fresh = tracker_step(s, params, zi, mi, ui)
            return s, est

        s0 = tracker_init(N, n_command=n_command)
        return np.asarray(jax.jit(lambda s: jax.lax.scan(f, s, (jnp.asarray(z), jnp.asarray(masks),
                                                                 jnp.asarray(u))))(s0)[1])

    est = run(TrackerParams(meas_std=r, command_model=1.0), U)
    cv = run(TrackerParams(meas_std=r, command_model=0.0, neighbour_motion=0.0), U)
    seen = slice(150, 300)
    rmse = np.sqrt(np.mean((est[seen] - truth[seen]) ** 2))
    rmse_cv = np.sqrt(np.mean((cv[seen] - truth[seen]) ** 2))
    assert rmse < 0.6 * r and rmse < 0.6 * rmse_cv, (rmse, rmse_cv)
    # the lost point is predicted from the commands (20 frames of ~5 mm moves)
    e_cmd = np.linalg.norm(est[319, 0] - truth[319, 0])
    e_cv = np.linalg.norm(cv[319, 0] - truth[319, 0])
    assert e_cmd < 4e-3 and e_cmd < 0.5 * e_cv, (e_cmd, e_cv)


def test_a_lost_point_far_from_the_others_moves_with_the_commands():
    # Two points far apart, each driven by its own gripper (peg-in-hole's hole points): the
    # neighbour's motion is no guide to a lost point's, the commands are (lost_command = 1).
    rng = np.random.default_rng(4)
    T, N, U, r = 300, 2, 6, 1e-3
    G_true = np.zeros((N, 3, U))
    G_true[0, :, :3], G_true[1, :, 3:] = np.eye(3), 0.8 * np.eye(3)
    u = 3e-3 * rng.normal(size=(T, U))
    truth = np.cumsum(np.einsum("nij,tj->tni", G_true, u), axis=0) + np.array([[-0.1, 0, 0.3], [0.1, 0, 0.3]])
    z = truth + r * rng.normal(size=truth.shape)
    masks = np.ones((T, N), bool)
    masks[250:265, 0] = False  # point 0 lost for 15 frames while the grippers move

    def run(**kw):
        def f(s, xs):
            zi, mi, ui = xs
            s, est, fresh = tracker_step(s, TrackerParams(meas_std=r, max_age=30, **kw), zi, mi, ui)
            return s, est

        s0 = tracker_init(N, n_command=U)
        return np.asarray(jax.jit(lambda s: jax.lax.scan(f, s, (jnp.asarray(z), jnp.asarray(masks),
                                                                 jnp.asarray(u))))(s0)[1])

    nbr, cmd = run(), run(lost_command=1.0)
    e_nbr = np.linalg.norm(nbr[264, 0] - truth[264, 0])
    e_cmd = np.linalg.norm(cmd[264, 0] - truth[264, 0])
    # following the other point: the random walk of 15 unrelated ~5 mm moves (~2 cm);
    # the commands: the gain error after 250 frames of NLMS
    assert e_cmd < 5e-3 and e_cmd < 0.3 * e_nbr, (e_cmd, e_nbr)
    # seen points are estimated exactly as without it (the gains only serve lost points)
    np.testing.assert_array_equal(cmd[:250], nbr[:250])
