"""Differential inverse kinematics for the dual-arm YuMi on MJX: damped least squares.

Each arm k has a 6 x 7 task Jacobian ``J_k = [J_p; w J_r]`` (MJX site Jacobians) and a task error
``e_k = [p*_k - p_k; w e_R]`` with the small-angle orientation error
``e_R = 1/2 sum_i R[:, i] x R*[:, i]``. One damped-least-squares iteration is

.. math::  \\delta q_k = J_k^T (J_k J_k^T + \\lambda^2 I)^{-1} e_k,

plus a null-space term ``(I - J^+ J) k (q_rest - q)`` towards the rest pose, followed by the
clamps: the step from the starting ``q`` stays within ``speed_scale * v_max * dt``
per joint, and ``q`` stays inside the joint range. ``IKParams.iterations`` iterations run per call.

The arms are independent chains, so the 12 x 14 problem splits into two 6 x 7 ones.

MJX's JAX backend does not take flex objects, so pass the MJX model of the robot alone
(``mjx.put_model(mujoco.MjModel.from_xml_string(yumi.mjcf(pos=...)))``, placed as in the scene);
a rigid scene holding the robot works too. ``robot`` (from :func:`make`) is static and hashable;
``params`` is a pytree of numbers, so ``jax.vmap(step, in_axes=(None, None, 0, 0, None))`` batches
worlds and ``in_axes=(..., 0)`` on params sweeps settings without recompiling.

Precision: the kinematics run in the MJX model's dtype; ``q`` and the returned arrays keep the
dtype of the ``q`` passed in, so a ``lax.scan`` carry stays one type with or without x64.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from fogpr_jax.sim import yumi

__all__ = ["Robot", "IKParams", "make", "fk", "tcp_positions", "solve", "step"]


@jax.tree_util.register_static
@dataclasses.dataclass(frozen=True)
class Robot:
    """Static robot info resolved once from an ``mujoco.MjModel`` (hashable; a jit constant).

    Attributes:
      qpos_adr: (14,) qpos addresses of the arm joints (left arm then right, chain order).
      dof_adr: (14,) dof addresses of the same joints.
      lower, upper: (14,) joint limits (rad), from the model.
      vel_max: (14,) published max joint speeds (rad/s).
      q_rest: (14,) rest pose for the null-space posture term (``yumi.home_qpos()``).
      site_ids: (2,) TCP site ids (left, right).
      body_ids: (2,) ids of the bodies carrying the TCP sites.
      nq: the model's qpos size (checked against the MJX model).
      prefix: the name prefix found (``""`` for ``yumi.mjcf()``).
    """

    qpos_adr: tuple
    dof_adr: tuple
    lower: tuple
    upper: tuple
    vel_max: tuple
    q_rest: tuple
    site_ids: tuple
    body_ids: tuple
    nq: int
    prefix: str


class IKParams(NamedTuple):
    """Numeric IK settings (a pytree: vmap over it for sweeps).

    Attributes:
      damping: λ of the damped least squares (m); larger is steadier near singularities.
      rot_weight: w, metres per radian of orientation error in the task vector.
      speed_scale: fraction of the published joint speed limits allowed.
      dt: control period (s); the per-call joint step is at most ``speed_scale * v_max * dt``.
      iterations: DLS iterations per call (each re-linearises at the current q).
      limit_margin: keep this far (rad) inside the joint limits.
      posture_gain: k of the null-space term pulling q towards the rest pose (``yumi.home_qpos``)
        without moving the TCPs: keeps the redundant arm well conditioned and off its limits.
    """

    damping: float = 0.02
    rot_weight: float = 0.3
    speed_scale: float = 1.0
    dt: float = 0.05
    iterations: int = 4
    limit_margin: float = 0.0
    posture_gain: float = 0.2


def _find_prefix(model) -> str:
    import mujoco

    names = [
        mujoco.mj_id2name(model, mujoco.mjtObj.mjOBJ_SITE, i) or "" for i in range(model.nsite)
    ]
    hits = [n[: -len(yumi.LEFT_TCP)] for n in names if n.endswith(yumi.LEFT_TCP)]
    if len(hits) != 1:
        raise ValueError(
            f"found {len(hits)} sites named '*{yumi.LEFT_TCP}' ({hits}); pass prefix= to ik.make"
        )
    return hits[0]


def make(model, prefix: str | None = None) -> Robot:
    """Resolve the YuMi's ids and limits in ``model`` once.

    Args:
      model: a ``mujoco.MjModel`` holding the robot (``yumi.mjcf()`` or a scene with
        ``yumi.attach``).
      prefix: the name prefix used in ``yumi.attach``; found from the TCP site names if None.

    Returns:
      :class:`Robot`.
    """
    import mujoco

    if not isinstance(model, mujoco.MjModel):
        raise TypeError(f"model must be a mujoco.MjModel, got {type(model).__name__}")
    if prefix is None:
        prefix = _find_prefix(model)
    qadr = yumi.arm_qpos_adr(model, prefix)
    jids = [mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_JOINT, prefix + n) for n in yumi.ARM_JOINTS]
    sids = []
    for s in yumi.TCP_SITES:
        sid = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_SITE, prefix + s)
        if sid < 0:
            raise ValueError(f"site {prefix + s!r} not in the model; pass the prefix of yumi.attach")
        sids.append(sid)
    rng = model.jnt_range[jids]
    return Robot(
        qpos_adr=tuple(int(a) for a in qadr),
        dof_adr=tuple(int(model.jnt_dofadr[j]) for j in jids),
        lower=tuple(float(x) for x in rng[:, 0]),
        upper=tuple(float(x) for x in rng[:, 1]),
        vel_max=tuple(float(x) for x in yumi.JOINT_VEL_MAX),
        q_rest=tuple(float(x) for x in yumi.home_qpos()),
        site_ids=tuple(sids),
        body_ids=tuple(int(model.site_bodyid[s]) for s in sids),
        nq=int(model.nq),
        prefix=prefix,
    )


def _check(robot: Robot, mjx_model, q, name_shape=()):
    if not isinstance(robot, Robot):
        raise TypeError(f"robot must come from ik.make(mj_model), got {type(robot).__name__}")
    if mjx_model.nq != robot.nq:
        raise ValueError(
            f"mjx_model has nq={mjx_model.nq} but robot was made from a model with nq={robot.nq};"
            " pass the MJX model of the same MjModel given to ik.make"
        )
    if jnp.shape(q) != (14,):
        raise ValueError(
            f"q must be (14,) arm joints (left 7 then right 7), got {jnp.shape(q)};"
            " vmap over worlds for a batch"
        )
    for arg, shape, want in name_shape:
        if shape != want:
            raise ValueError(f"{arg} must be {want}, got {shape}; vmap over worlds for a batch")


def _kin(robot: Robot, mjx_model, q):
    """Kinematics at arm configuration q: TCP positions, rotations and Jacobians.

    The Jacobian is ``mjx.jac``'s formula (``cdof`` after ``mjx.com_pos``) restricted to the 7
    dofs of each arm, which are all ancestors of that arm's TCP body: the other dofs' columns are
    zero, so ``mjx.jac``'s tree-mask scan over all bodies is skipped (less to compile and run).
    tests/sim/test_ik.py checks it against MuJoCo C's ``mj_jacSite``.

    Returns:
      p (2, 3), R (2, 3, 3), J_p (2, 3, 7), J_r (2, 3, 7) in the model's dtype.
    """
    from mujoco import mjx

    qpos = mjx_model.qpos0.at[np.array(robot.qpos_adr)].set(q.astype(mjx_model.qpos0.dtype))
    d = mjx.make_data(mjx_model).replace(qpos=qpos)
    d = mjx.kinematics(mjx_model, d)
    d = mjx.com_pos(mjx_model, d)
    sid = np.array(robot.site_ids)
    p = d.site_xpos[sid]  # (2, 3)
    R = d.site_xmat[sid].reshape(2, 3, 3)
    cdof = d.cdof[np.array(robot.dof_adr).reshape(2, 7)]  # (2, 7, 6): [angular; linear]
    root = np.array(mjx_model.body_rootid)[np.array(robot.body_ids)]
    offset = p - d.subtree_com[root]  # (2, 3)
    Jp = cdof[..., 3:] + jnp.cross(cdof[..., :3], offset[:, None, :])
    Jr = cdof[..., :3]
    return p, R, jnp.swapaxes(Jp, -1, -2), jnp.swapaxes(Jr, -1, -2)


def fk(robot: Robot, mjx_model, q):
    """TCP poses at arm configuration q.

    Args:
      robot: from :func:`make`.
      mjx_model: ``mjx.Model`` of the same MjModel.
      q: (14,) arm joints (rad).

    Returns:
      p: (2, 3) TCP positions (left, right), R: (2, 3, 3) TCP rotation matrices; dtype of q.
    """
    q = jnp.asarray(q)
    _check(robot, mjx_model, q)
    from mujoco import mjx

    qpos = mjx_model.qpos0.at[np.array(robot.qpos_adr)].set(q.astype(mjx_model.qpos0.dtype))
    d = mjx.kinematics(mjx_model, mjx.make_data(mjx_model).replace(qpos=qpos))
    sid = np.array(robot.site_ids)
    return d.site_xpos[sid].astype(q.dtype), d.site_xmat[sid].reshape(2, 3, 3).astype(q.dtype)


def tcp_positions(robot: Robot, mjx_model, q):
    """(2, 3) TCP positions (left, right) at arm configuration q (14,); dtype of q."""
    return fk(robot, mjx_model, q)[0]


def _rot_error(R, R_goal):
    """Small-angle rotation error taking R to R_goal: 1/2 sum_i R[:, i] x R_goal[:, i]; (2, 3)."""
    return 0.5 * jnp.sum(jnp.cross(R, R_goal, axisa=-2, axisb=-2, axisc=-1), axis=-2)


def _dls(robot, mjx_model, q, target_p, target_R, params: IKParams, relative: bool, hold: bool):
    """Clamped DLS iterations; one kinematics call per iteration, shared by goal and result.

    Iteration i computes the kinematics at q_i; for ``relative`` the position goal is set at
    i = 0 to p_0 + target_p, and for ``hold`` the orientation goal to R_0. Iterations 0..n-1 update q; iteration n only reads
    the TCP at the final q, so the graph holds a single kinematics pass (compile time).
    """
    dtype = mjx_model.qpos0.dtype
    q0 = q.astype(dtype)
    lam2 = jnp.asarray(params.damping, dtype) ** 2
    w = jnp.asarray(params.rot_weight, dtype)
    margin = jnp.asarray(params.limit_margin, dtype)
    lo = jnp.asarray(robot.lower, dtype) + margin
    hi = jnp.asarray(robot.upper, dtype) - margin
    dq_max = jnp.asarray(robot.vel_max, dtype) * params.speed_scale * params.dt
    n = params.iterations
    k_post = jnp.asarray(params.posture_gain, dtype) / jnp.maximum(n, 1)
    q_rest = jnp.asarray(robot.q_rest, dtype)

    def body(i, carry):
        qc, pg, Rg, _ = carry
        p, R, Jp, Jr = _kin(robot, mjx_model, qc)
        if relative:
            pg = jnp.where(i == 0, p + pg, pg)
        if hold:
            Rg = jnp.where(i == 0, R, Rg)
        e = jnp.concatenate([pg - p, w * _rot_error(R, Rg)], axis=-1)  # (2, 6)
        J = jnp.concatenate([Jp, w * Jr], axis=-2)  # (2, 6, 7)
        JJt = J @ jnp.swapaxes(J, -1, -2) + lam2 * jnp.eye(6, dtype=dtype)
        dq = jnp.einsum("kij,ki->kj", J, jnp.linalg.solve(JJt, e[..., None])[..., 0])
        # null-space posture: z - J^T (J J^T + λ² I)^{-1} J z, z = k (q_rest - q)
        z = (k_post * (q_rest - qc)).reshape(2, 7)
        Jz = jnp.einsum("kij,kj->ki", J, z)
        dq = dq + z - jnp.einsum("kij,ki->kj", J, jnp.linalg.solve(JJt, Jz[..., None])[..., 0])
        qn = q0 + jnp.clip(qc + dq.reshape(14) - q0, -dq_max, dq_max)
        qn = jnp.where(i < n, jnp.clip(qn, lo, hi), qc)
        return qn, pg, Rg, p

    init = (jnp.clip(q0, lo, hi), target_p.astype(dtype), target_R.astype(dtype),
            jnp.zeros((2, 3), dtype))
    q_new, _, _, tcp = jax.lax.fori_loop(0, n + 1, body, init)
    return q_new.astype(q.dtype), tcp.astype(q.dtype)


def solve(robot: Robot, mjx_model, q, p_goal, R_goal, params: IKParams = IKParams()):
    """Move both TCPs towards (p_goal, R_goal) from q, under the speed and joint-limit clamps.

    Args:
      robot: from :func:`make`.
      mjx_model: ``mjx.Model`` of the same MjModel.
      q: (14,) current arm joints (rad).
      p_goal: (2, 3) TCP goal positions (m), rows left, right.
      R_goal: (2, 3, 3) TCP goal rotation matrices.
      params: :class:`IKParams`.

    Returns:
      q_new: (14,) joints after ``params.iterations`` clamped DLS iterations; tcp: (2, 3) the TCP
      positions at q_new (dtype of q).
    """
    q = jnp.asarray(q)
    p_goal, R_goal = jnp.asarray(p_goal), jnp.asarray(R_goal)
    _check(robot, mjx_model, q, (("p_goal", p_goal.shape, (2, 3)), ("R_goal", R_goal.shape, (2, 3, 3))))
    return _dls(robot, mjx_model, q, p_goal, R_goal, params, relative=False, hold=False)


def step(robot: Robot, mjx_model, q, dp, params: IKParams = IKParams(), R_hold=None):
    """Move both TCPs by dp holding their orientation (the controller's gripper velocity δp).

    Args:
      robot: from :func:`make`.
      mjx_model: ``mjx.Model`` of the same MjModel.
      q: (14,) current arm joints (rad).
      dp: (2, 3) TCP displacements (m) for this control step, rows left, right.
      params: :class:`IKParams`.
      R_hold: optional (2, 3, 3) TCP orientations to hold (e.g. those at reset). If None, the
        orientation at q is held, so errors left by clamped steps (joint limits, speed near a
        singularity) accumulate over a rollout; a fixed R_hold corrects them at later steps.

    Returns:
      q_new: (14,) joint targets; tcp: (2, 3) TCP positions reached at q_new (after the clamps),
      where the scene puts the grippers. Both in the dtype of q.
    """
    q = jnp.asarray(q)
    dp = jnp.asarray(dp)
    checks = [("dp", dp.shape, (2, 3))]
    if R_hold is not None:
        R_hold = jnp.asarray(R_hold)
        checks.append(("R_hold", R_hold.shape, (2, 3, 3)))
    _check(robot, mjx_model, q, checks)
    hold = R_hold is None
    R = jnp.broadcast_to(jnp.eye(3, dtype=dp.dtype), (2, 3, 3)) if hold else R_hold
    return _dls(robot, mjx_model, q, dp, R, params, relative=True, hold=hold)
