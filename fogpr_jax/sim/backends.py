"""Physics backends behind :mod:`fogpr_jax.sim.env`: MuJoCo C (``mujoco.rollout``) and MJX-Warp.

Both advance a flat physics vector (MuJoCo's ``mjSTATE_FULLPHYSICS`` layout: time, qpos,
qvel, act, ...; in MuJoCo 4.0 mocap poses are inputs, not physics state) by ``substeps`` physics steps, with the mocap positions
given per substep (``ctrl`` (substeps, nmocap, 3)), and apply the material scales of
:class:`Material` first. Each control step starts the constraint solver cold (zero warmstart)
in both backends, so they agree to solver tolerance.

* C: one ``jax.pure_callback`` per control step for the whole (vmapped) batch; the host side
  flattens the batch and calls a persistent multi-threaded ``mujoco.rollout.Rollout`` once
  with ``nstep = substeps``. Material randomisation: the host keeps one ``MjModel`` copy per
  world and writes the scaled fields into it before the call (C models cannot be vmapped).
* Warp: ``mjx.step`` of an ``mjx.put_model(m, impl="warp")`` model in a ``fori_loop``. MuJoCo
  Warp holds flex stiffness/bending/damping as static (unbatchable) arrays, and scaling the
  batchable ``body_mass`` alone leaves derived constants (``dof_M0``, ``efm0_L``) stale — measured
  2.5 cm off after 1 s — so material scales are not randomisable per world there: vary the
  scene config (``young=``, ``mass=``...) instead, one model per value (a structural axis).
"""

from __future__ import annotations

import copy
import math
import os
import threading
from typing import NamedTuple

import jax
import jax.numpy as jnp
import mujoco
import mujoco.rollout
import numpy as np

from fogpr_jax import _runtime

__all__ = [
    "Material",
    "StateLayout",
    "state_layout",
    "CRollout",
    "c_physics_step",
    "warp_model",
    "warp_physics_step",
]

STATE_SPEC = int(mujoco.mjtState.mjSTATE_FULLPHYSICS.value)


class Material(NamedTuple):
    """Per-world material scales (scalars, or batched under vmap).

    young_scale multiplies the flex membrane and bending stiffness (both ∝ E); bend_scale
    further multiplies bending only (∝ h³: a thicker/thinner sheet); damping_scale multiplies
    the flex elasticity damping; mass_scale multiplies vertex masses and inertias
    (and the vertex drag, which is per unit mass).
    """

    young_scale: jax.Array
    bend_scale: jax.Array
    damping_scale: jax.Array
    mass_scale: jax.Array


class StateLayout(NamedTuple):
    """Offsets of the components of the full-physics state vector."""

    size: int
    time: int
    qpos: int
    qvel: int
    nq: int
    nv: int
    nmocap: int


def state_layout(m: mujoco.MjModel) -> StateLayout:
    """Offsets of time/qpos/qvel in ``mj_getState(m, d, mjSTATE_FULLPHYSICS)``."""

    def off(bit: mujoco.mjtState) -> int:
        return int(mujoco.mj_stateSize(m, STATE_SPEC & (int(bit.value) - 1)))

    S = mujoco.mjtState
    return StateLayout(
        size=int(mujoco.mj_stateSize(m, STATE_SPEC)),
        time=off(S.mjSTATE_TIME),
        qpos=off(S.mjSTATE_QPOS),
        qvel=off(S.mjSTATE_QVEL),
        nq=m.nq,
        nv=m.nv,
        nmocap=m.nmocap,
    )


def _flex_bodies(m: mujoco.MjModel) -> np.ndarray:
    return np.unique(m.flex_vertbodyid)


class CRollout:
    """Host-side MuJoCo C stepping: per-world model copies and one persistent ``Rollout``.

    Args:
      model: the scene's compiled model (never mutated; copies are).
      substeps: physics steps per call.
      nthread: rollout threads (default: all cores).
    """

    def __init__(self, model: mujoco.MjModel, substeps: int, nthread: int | None = None):
        self.base = model
        self.substeps = int(substeps)
        self.nthread = int(nthread or os.cpu_count() or 1)
        self._rollout = mujoco.rollout.Rollout(nthread=self.nthread)
        self._datas = [mujoco.MjData(model) for _ in range(self.nthread)]
        self._models: list[mujoco.MjModel] = []
        self._mat: np.ndarray | None = None
        self._lock = threading.Lock()
        self._vb = _flex_bodies(model)
        self._scratch = mujoco.MjData(model)
        self._base_fields = dict(
            flex_stiffness=model.flex_stiffness.copy(),
            flex_bending=model.flex_bending.copy(),
            flex_damping=model.flex_damping.copy(),
            body_mass=model.body_mass[self._vb].copy(),
            body_inertia=model.body_inertia[self._vb].copy(),
        )
        # The scene's air drag is per unit mass (scenes.SceneConfig.drag): it scales with mass.
        vb = self._vb[model.body_jntnum[self._vb] == 3]
        self._vdof = (model.jnt_dofadr[model.body_jntadr[vb]][:, None] + np.arange(3)).ravel()
        self._base_fields["dof_damping"] = model.dof_damping[self._vdof].copy()

    def _write_material(self, m: mujoco.MjModel, mat: np.ndarray) -> None:
        young, bend, damp, mass = (float(x) for x in mat)
        b = self._base_fields
        m.flex_stiffness[:] = b["flex_stiffness"] * young
        m.flex_bending[:] = b["flex_bending"] * young * bend
        m.flex_damping[:] = b["flex_damping"] * damp
        m.body_mass[self._vb] = b["body_mass"] * mass
        m.body_inertia[self._vb] = b["body_inertia"] * mass
        m.dof_damping[self._vdof] = b["dof_damping"] * mass
        # Derived constants (dof_M0, invweights, the discrete integrator's M+K factor efm0_L)
        # depend on mass and stiffness: recompute them, or the physics is silently wrong.
        # With this the model equals MuJoCo's own compile of the scaled material (tested).
        mujoco.mj_setConst(m, self._scratch)

    def models_for(self, mat: np.ndarray) -> list[mujoco.MjModel]:
        """One model per world with the material scales ``mat`` (B, 4) written in."""
        B = mat.shape[0]
        while len(self._models) < B:
            self._models.append(copy.copy(self.base))
            self._mat = None
        if self._mat is None or self._mat.shape != mat.shape or not np.array_equal(self._mat, mat):
            for i in range(B):
                if self._mat is None or self._mat.shape != mat.shape or not np.array_equal(self._mat[i], mat[i]):
                    self._write_material(self._models[i], mat[i])
            self._mat = mat.copy()
        return self._models[:B]

    def step(self, physics: np.ndarray, ctrl: np.ndarray, mat: np.ndarray) -> np.ndarray:
        """Advance ``physics`` (B, nstate) by ``substeps`` with mocap ``ctrl`` (B, substeps, nmocap*3)."""
        with self._lock:
            models = self.models_for(np.asarray(mat, np.float64))
            state, _ = self._rollout.rollout(
                models,
                self._datas,
                np.ascontiguousarray(physics, np.float64),
                np.ascontiguousarray(ctrl, np.float64),
                control_spec=int(mujoco.mjtState.mjSTATE_MOCAP_POS.value),
                nstep=self.substeps,
            )
        return state[:, -1]


def c_physics_step(pool: CRollout, physics: jax.Array, ctrl: jax.Array, mat: jax.Array) -> jax.Array:
    """Traceable C step: ``physics`` (nstate,), ``ctrl`` (substeps, nmocap, 3), ``mat`` (4,).

    Under ``vmap`` the callback is called once with the whole batch (``broadcast_all``).
    """

    def host(phys, ctl, mt):
        _runtime.check_cancel()  # Ctrl-C in a sweep: end the computation at this control step
        phys = np.asarray(phys)
        lead = phys.shape[:-1]
        B = int(math.prod(lead))
        out = pool.step(
            phys.reshape(B, -1),
            np.asarray(ctl).reshape(B, pool.substeps, -1),
            np.asarray(mt).reshape(B, 4),
        )
        return out.reshape(phys.shape).astype(phys.dtype)

    return jax.pure_callback(
        host,
        jax.ShapeDtypeStruct(physics.shape, physics.dtype),
        physics,
        ctrl.astype(physics.dtype),
        mat.astype(physics.dtype),
        vmap_method="broadcast_all",
    )


# --------------------------------------------------------------------------- MJX-Warp


def warp_model(m: mujoco.MjModel, max_worlds: int = 256):
    """``(mjx_model, mjx_data_template)`` for MJX's Warp backend (needs warp-lang).

    MJX-Warp preallocates contacts across *all* worlds when the data is made (JAX does not know
    the batch size then), so ``max_worlds`` bounds the vmapped batch: each world gets room for
    a contact per flex vertex and collision geom (x2), and 4 constraint rows per contact plus
    the grasp equalities. Exceeding it drops contacts (MJX-Warp prints an overflow warning).
    """
    try:
        from mujoco import mjx
        import warp  # noqa: F401
    except ImportError as e:  # pragma: no cover - depends on the install
        raise ImportError(
            "backend='warp' needs warp-lang: pip install 'fogpr_jax[warp]' (warp-lang==1.18.0), "
            "or use backend='c'"
        ) from e
    # MuJoCo Warp has no auto-reset and rejects the flag that disables it (the C scenes set it
    # so that a diverging world shows up as non-finite instead of silently resetting).
    m = copy.copy(m)
    m.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_AUTORESET.value)
    per_world = 2 * (int(m.nflexvert) + m.ngeom) + 16
    njmax = 4 * per_world + 3 * m.neq + 16
    return mjx.put_model(m, impl="warp"), mjx.make_data(
        m, impl="warp", naconmax=int(max_worlds) * per_world, njmax=njmax)


def warp_physics_step(mx, d0, layout: StateLayout, physics: jax.Array, ctrl: jax.Array) -> jax.Array:
    """Traceable MJX-Warp step with the same contract as :func:`c_physics_step` (no material input)."""
    from mujoco import mjx

    L = layout
    cast = lambda x, ref: jnp.asarray(x).astype(ref.dtype)  # noqa: E731
    d = d0.replace(
        time=cast(physics[L.time], d0.time),
        qpos=cast(physics[L.qpos : L.qpos + L.nq], d0.qpos),
        qvel=cast(physics[L.qvel : L.qvel + L.nv], d0.qvel),
    )

    def body(k, d):
        d = d.replace(mocap_pos=cast(ctrl[k], d0.mocap_pos))
        new = mjx.step(mx, d)
        # mjx.step under x64 may return wider int/float leaves than it was given: keep the carry.
        return jax.tree.map(lambda a, b: a.astype(b.dtype) if hasattr(a, "astype") else a, new, d)

    d = jax.lax.fori_loop(0, ctrl.shape[0], body, d)
    dt = physics.dtype
    out = physics.at[L.time].set(d.time.astype(dt))
    out = out.at[L.qpos : L.qpos + L.nq].set(d.qpos.astype(dt))
    out = out.at[L.qvel : L.qvel + L.nv].set(d.qvel.astype(dt))
    return out
