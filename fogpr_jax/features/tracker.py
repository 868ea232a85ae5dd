r"""The feedback-point tracker: a constant-velocity Kalman filter per point (paper's tracking step).

Sits between the sensor (``env.observe``: noisy points and a visibility mask) and the features.
Each point carries position :math:`p`, velocity :math:`v` (per control step) and one 2×2
covariance :math:`P` shared by its x, y, z (the noise is isotropic, so the three axes have the
same gain). Per frame, with :math:`F = [[1, 1], [0, 1]]` and the discrete white-acceleration
process noise :math:`Q = q^2 [[1/4, 1/2], [1/2, 1]]` (:math:`q` = ``accel_std``):

.. math::

    \text{predict: } (p, v) \leftarrow (p + v, v),\; P \leftarrow F P F^T + Q; \qquad
    \text{update (seen): } K = P_{:,0} / (P_{00} + r^2),\;
    (p, v) \mathrel{+}= K\,(z - p),\; P \leftarrow (I - K e_0^T) P

with :math:`r` = ``meas_std`` (the sensor's noise, metres per coordinate). A lost point is
predicted (held at constant velocity) and its ``age`` (frames since its last measurement)
grows; it is *fresh* while ``age <= max_age``. A lost point's position is predicted with
``lost_velocity`` times its velocity (0 holds it; see :class:`TrackerParams`). Points never seen yet are not fresh. Features
take the estimates and the fresh mask, so a stale estimate or too few points give
``valid = False`` (see ``min_fraction`` of the feature terms), never a biased number.

Steady state: for a still point the position error std is :math:`r\sqrt{K_0}` (the filtered
variance :math:`P_{00}` solves the Riccati equation; ``tests/features/test_tracker.py`` checks it
against the analytic solution); a point moving at constant velocity is tracked without lag.
Everything is pure and jittable, vmaps over points (inside) and over worlds (outside); the
state belongs in the rollout's scan carry.
"""

from __future__ import annotations

from typing import NamedTuple

import jax
import jax.numpy as jnp
from jax import lax

__all__ = ["TrackerParams", "TrackerState", "tracker_init", "tracker_step", "steady_state_std"]


class TrackerParams(NamedTuple):
    """Numeric tracker settings (vmappable).

    Attributes:
      enabled: 1 runs the filter; 0 passes the observation through (estimates = observed
        points, fresh = seen this frame).
      meas_std: measurement noise r of a point [m per coordinate].
      accel_std: process noise q: std of the change of a point's velocity per frame [m/frame²].
      init_vel_std: prior std of a newly seen point's velocity [m/frame].
      max_age: frames a lost point's prediction stays fresh.
      lost_velocity: fraction of its own velocity estimate a lost point's prediction uses (1:
        constant velocity; 0: none).
      neighbour_motion: fraction of its seen neighbours' motion this frame a lost point
        follows (inverse-square-distance weights over the points seen in this frame and the
        last). A deformable object moves coherently: a lost point moves about as the points
        next to it do, which many noisy measurements estimate far better than the point's own
        extrapolated velocity (that drifts by millimetres within a few frames under 1 mm noise).
      command_model: 1 uses the command-aware model when the tracker knows the commands
        (``tracker_init(..., n_command=U)`` and ``command`` given to :func:`tracker_step`);
        0 (default) keeps the constant-velocity model. On the simulated scenes it did not
        help in closed loop (rolled towel, seeds 0-7, 150 steps: clean 8/8 -> 5/8, noisy
        3/8 -> 3/8, tracking error 1.5 mm either way, with the last command or the last two
        as input: the rollout passes two, as the physics' lag spreads a command over two
        frames).
      lost_command: fraction of a lost point's motion taken from the commands, G_i u with
        the per-point gains of the command-aware model (learned from the frames the point is
        seen, whenever the tracker knows the commands), the rest from its neighbours
        (``neighbour_motion``). Neighbours are a good guide on a large point set; with few
        points far apart (the peg-in-hole's two hole points) a lost point moves with the
        gripper above it, not with the other point. Seen points are unaffected.
      gain_lr: NLMS rate of each point's command gain G_i (displacement per unit command).
      step_std: process noise of the command-aware model per frame at rest [m].
      command_std: its extra process noise per metre of command (relative error of G_i u).
    """

    enabled: float = 1.0
    meas_std: float = 1e-3
    accel_std: float = 5e-3
    init_vel_std: float = 1e-2
    max_age: float = 10.0
    lost_velocity: float = 0.0
    neighbour_motion: float = 1.0
    command_model: float = 0.0
    lost_command: float = 0.0
    gain_lr: float = 0.2
    step_std: float = 2e-4
    command_std: float = 0.1


class TrackerState(NamedTuple):
    """Per-point filter state for N points.

    Attributes:
      pos: (N, 3) position estimates.  vel: (N, 3) velocity estimates (per frame).
      P: (N, 2, 2) covariance of (position, velocity) per axis.
      age: (N,) int32 frames since the last measurement.  seen: (N,) bool, ever measured.
      G: (N, 3, U) command gains of the command-aware model (U = 0: none).
      Pc: (N,) position variance per axis of the command-aware model.
    """

    pos: jax.Array
    vel: jax.Array
    P: jax.Array
    age: jax.Array
    seen: jax.Array
    G: jax.Array
    Pc: jax.Array


def tracker_init(n_points: int, dtype=jnp.float64, n_command: int = 0) -> TrackerState:
    """An empty tracker for ``n_points`` points (nothing seen yet); ``n_command`` = size U of
    the command the caller will pass (0: constant-velocity model only)."""
    return TrackerState(
        pos=jnp.zeros((n_points, 3), dtype),
        vel=jnp.zeros((n_points, 3), dtype),
        P=jnp.zeros((n_points, 2, 2), dtype),
        age=jnp.zeros((n_points,), jnp.int32),
        seen=jnp.zeros((n_points,), bool),
        G=jnp.zeros((n_points, 3, n_command), dtype),
        Pc=jnp.zeros((n_points,), dtype),
    )


def _command_model(state: TrackerState, p: TrackerParams, z, m, u):
    """Command-aware filter: p_i ← p_i + G_i u (predict), Kalman update, NLMS on G_i.

    Returns (pos, Pc, G) for all points (lost points: the prediction).
    """
    dt = state.pos.dtype
    r2 = jnp.asarray(p.meas_std, dt) ** 2
    un2 = jnp.dot(u, u)
    pred = state.pos + state.G @ u
    q2 = jnp.asarray(p.step_std, dt) ** 2 + (jnp.asarray(p.command_std, dt) ** 2) * un2
    P_p = state.Pc + q2
    K = P_p / (P_p + r2)
    upd = m & state.seen
    first = m & ~state.seen
    pos = jnp.where(upd[:, None], pred + K[:, None] * (z - pred), jnp.where(first[:, None], z, pred))
    Pc = jnp.where(upd, (1 - K) * P_p, jnp.where(first, r2, P_p))
    # NLMS on each seen point's gain from its measured displacement (eps: a 1 mm command)
    e = z - pred
    lr = jnp.asarray(p.gain_lr, dt) / (1e-6 + un2)
    G = state.G + jnp.where(upd[:, None, None], lr * e[:, :, None] * u[None, None, :], 0.0)
    return pos, Pc, G


def _predict(pos, vel, P, q):
    F = jnp.array([[1.0, 1.0], [0.0, 1.0]], P.dtype)
    Q = q**2 * jnp.array([[0.25, 0.5], [0.5, 1.0]], P.dtype)
    return pos + vel, vel, F @ P @ F.T + Q


def _one(pos, vel, P, age, seen, z, m, p: TrackerParams):
    r2 = jnp.asarray(p.meas_std, P.dtype) ** 2
    pos_p, vel_p, P_p = _predict(pos, vel, P, jnp.asarray(p.accel_std, P.dtype))
    S = P_p[0, 0] + r2
    K = P_p[:, 0] / S
    innov = z - pos_p
    pos_u = pos_p + K[0] * innov
    vel_u = vel_p + K[1] * innov
    P_u = P_p - jnp.outer(K, P_p[0, :])
    P_u = 0.5 * (P_u + P_u.T)
    # first sighting: position = measurement, velocity unknown
    P_0 = jnp.diag(jnp.stack([r2, jnp.asarray(p.init_vel_std, P.dtype) ** 2]))
    upd = m & seen
    first = m & ~seen
    pos_lost = pos + jnp.asarray(p.lost_velocity, P.dtype) * vel  # neighbours: tracker_step
    pos_n = jnp.where(upd, pos_u, jnp.where(first, z, jnp.where(seen, pos_lost, pos)))
    vel_n = jnp.where(upd, vel_u, jnp.where(first, 0.0, jnp.where(seen, vel_p, vel)))
    P_n = jnp.where(upd, P_u, jnp.where(first, P_0, jnp.where(seen, P_p, P)))
    age_n = jnp.where(m, 0, age + 1)
    return pos_n, vel_n, P_n, age_n, seen | m


_LOST_CHUNK = 32  # lost points per pass of the neighbour term: (32, N) weights at a time


def _follow_neighbours(prev, pos, moved, follow, gain, seen):
    r"""``pos`` with each ``follow`` point moved by ``gain`` times its neighbours' mean motion.

    .. math::  \hat p_i \mathrel{+}= g\,\frac{\sum_j w_{ij}\,(p_j - p_j^-)}{\sum_j w_{ij}},\quad
               w_{ij} = \frac{[j\ \text{moved}]}{‖p_i^- - p_j^-‖^2 + 10^{-4} s^2}

    over the previous estimates :math:`p^-` (``prev``), with :math:`s^2` the mean squared
    distance of the seen points from their centroid. Only the lost points need the sum, and
    they are few: their rows are computed ``_LOST_CHUNK`` at a time, in as many passes as there
    are lost points (none on a frame where every point is seen), so a frame costs
    O(N_lost · N) instead of the O(N²) of all rows (the rows are the same; their sums are
    matrix products, so they may differ in the last bits from a row-by-row sum).
    """
    n = prev.shape[0]
    chunk = min(_LOST_CHUNK, n)
    dt = prev.dtype
    centred = jnp.sum((prev - jnp.mean(prev, 0)) ** 2, -1)
    scale2 = jnp.mean(jnp.where(seen, centred, 0.0)) + 1e-12
    # [displacement, 1] of the moved points: one product gives numerator and Σw
    src = jnp.where(moved[:, None], jnp.concatenate([pos - prev, jnp.ones((n, 1), dt)], 1), 0.0)
    n_follow = jnp.sum(follow)

    def passes(pos):
        rows_all = jnp.nonzero(follow, size=n + chunk, fill_value=0)[0]

        def one(t, pos):
            rows = lax.dynamic_slice(rows_all, (t * chunk,), (chunk,))
            q = prev[rows]
            d2 = ((q[:, 0:1] - prev[None, :, 0]) ** 2 + (q[:, 1:2] - prev[None, :, 1]) ** 2
                  + (q[:, 2:3] - prev[None, :, 2]) ** 2)
            s = (1.0 / (d2 + 1e-4 * scale2)) @ src
            nbr = s[:, :3] / jnp.maximum(s[:, 3:], 1e-30)
            live = t * chunk + jnp.arange(chunk) < n_follow
            return pos.at[rows].add(jnp.where(live[:, None], gain * nbr, 0.0))

        return lax.fori_loop(0, (n_follow + chunk - 1) // chunk, one, pos)

    return lax.cond(n_follow > 0, passes, lambda pos: pos, pos)


def tracker_step(state: TrackerState, params: TrackerParams, points, mask, command=None):
    """Fuse one observation.

    Args:
      state: :class:`TrackerState` for N points.
      params: :class:`TrackerParams`.
      points: (N, 3) observed positions (values of lost points are ignored; NaN allowed there).
      mask: (N,) bool, True where the point was observed this frame.
      command: optional (U,) gripper displacement applied since the previous frame (U as
        given to :func:`tracker_init`); with ``params.command_model`` on, positions are
        predicted as p_i + G_i u with per-point gains G_i learned online (NLMS), which removes
        the lag of the constant-velocity model when commands change and predicts lost points
        from what the robot did.

    Returns:
      ``(state, estimate (N, 3), fresh (N,) bool)``: fresh = seen and ``age <= max_age``.
      With ``params.enabled == 0``: estimate = ``points``, fresh = ``mask`` (state still runs).
    """
    points = jnp.asarray(points, state.pos.dtype)
    mask = jnp.asarray(mask, bool) & jnp.all(jnp.isfinite(points), axis=-1)
    z = jnp.where(mask[:, None], points, 0.0)
    pos, vel, P, age, seen = jax.vmap(_one, in_axes=(0, 0, 0, 0, 0, 0, 0, None))(
        state.pos, state.vel, state.P, state.age, state.seen, z, mask, params)
    # Lost points follow their seen neighbours' motion this frame (inverse-square weights).
    moved = mask & state.seen  # measured now and before: their displacement is known
    follow = state.seen & ~mask & jnp.any(moved)
    pos = _follow_neighbours(state.pos, pos, moved, follow, jnp.asarray(params.neighbour_motion, pos.dtype),
                             state.seen)
    G, Pc = state.G, state.Pc
    if command is not None and state.G.shape[-1] > 0:
        u = jnp.asarray(command, state.pos.dtype).reshape(state.G.shape[-1])
        pos_c, Pc_c, G_c = _command_model(state, params, z, mask, u)
        use = jnp.asarray(params.command_model) > 0.5
        # lost points: pos_c is their command prediction p_i + G_i u
        w = jnp.asarray(params.lost_command, pos.dtype)
        lost = state.seen & ~mask
        pos = jnp.where(lost[:, None], (1 - w) * pos + w * pos_c, pos)
        pos = jnp.where(use, pos_c, pos)
        learn_g = use | (w > 0)
        Pc, G = jnp.where(use, Pc_c, Pc), jnp.where(learn_g, G_c, G)
    new = TrackerState(pos, vel, P, age.astype(jnp.int32), seen, G, Pc)
    fresh = seen & (age <= jnp.asarray(params.max_age))
    on = jnp.asarray(params.enabled) > 0.5
    est = jnp.where(on, pos, jnp.where(mask[:, None], points, 0.0))
    return new, est, jnp.where(on, fresh, mask)


def steady_state_std(meas_std: float, accel_std: float, iters: int = 2000) -> float:
    """Steady-state position std of the filter on a continuously seen point (Riccati fixed point,
    iterated in float64 numpy: the analytic reference the tests compare against)."""
    import numpy as np

    F = np.array([[1.0, 1.0], [0.0, 1.0]])
    Q = accel_std**2 * np.array([[0.25, 0.5], [0.5, 1.0]])
    P = np.diag([meas_std**2, 1.0])
    for _ in range(iters):
        Pp = F @ P @ F.T + Q
        K = Pp[:, 0] / (Pp[0, 0] + meas_std**2)
        P = Pp - np.outer(K, Pp[0, :])
    return float(np.sqrt(P[0, 0]))
