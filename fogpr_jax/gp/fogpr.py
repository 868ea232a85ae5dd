r"""Fast Online GP Regression (FO-GPR, Hu, Sun & Pan, RA-L 2018, §IV).

The model keeps at most M points and the inverse Gram matrix A⁻¹ (``A_inv``) of
A = K + σ_n² I (K_ij = k(x_i, x_j), RBF kernel) in fixed-size slots; empty slots have zero rows
and columns in ``A_inv`` and ``mask = False``. One update costs O(M²) and is written as named
steps (the labels are those of ``docs/notation.md``):

- **[slot]** the point goes to the next free slot i, or, once ``capacity`` points are stored,
  to the slot of the forgotten point i* (:mod:`fogpr_jax.gp.forgetting`).
- **[grow]** (fewer than M points) the block (Helmert–Wolf) formula in slot form: with
  b = k(X, δx), u = A⁻¹ b, s = 1 + σ_n² − bᵀu (Schur complement) and z = u − e_i,
  A⁻¹ ← A⁻¹ + z zᵀ / s.
- **[stable]** (full, ``replacement="stable"``, default; :func:`_stable_replacement`) remove
  i* by the Schur-complement downdate A⁻¹ ← A⁻¹ − g gᵀ / g_i (g = A⁻¹ e_i), then grow into the
  freed slot, fused into one rank-2 pass: A⁻¹ ← A⁻¹ − g gᵀ / g_i + z zᵀ / s with
  u = A⁻¹ b − g (gᵀb) / g_i.
- **[rank2]** (full, ``replacement="rank2"``; :func:`_rank2_replacement`) the paper's
  Sherman–Morrison rank-2 update of the changed row and column,
  A⁻¹ ← A⁻¹ − [g h] C⁻¹ [g h]ᵀ, h = A⁻¹ d, d = (new − old column),
  C = [[g_i, 1 + gᵀd], [1 + dᵀg, dᵀh]]. It loses digits when the 2×2 det(C) cancels, which is
  the usual case because the forgotten point is the most redundant one (drift table in
  benchmarks/results/gp.json; ``tests/gp/test_fogpr.py`` bounds it).
- **[predict]** with the current linear mean W (learned by optax on ½‖δp − W δx‖², or the
  damped inverse of a forward model F while ``params.mean_damping`` > 0; :mod:`fogpr_jax.gp.mean`):

  .. math::  \mu(δx_*) = W δx_* + k_*^T A^{-1} (Y - X W^T), \quad
             v(δx_*) = 1 - k_*^T A^{-1} k_*  \;(\text{latent variance, no } σ_n^2, \ge 0).

- **[fused]** ``update_predict`` predicts at δx_* from the reads of A⁻¹ made before the
  update, A⁻¹_new k_* = A⁻¹ k_o + Σ l (rᵀk_o) + κ (A⁻¹ e_i + Σ l r_i) (:func:`_fused_prediction`):
  two reads and one read-write pass over (M, M) per step instead of three reads and one.

Guards: a non-finite δx/δp is skipped (state unchanged, ``n_skipped`` += 1). A non-positive or
non-finite pivot (g_i), Schur complement s or det(C) skips the point (the GP part of the state
is unchanged, ``n_guard`` += 1); :func:`refactor` rebuilds A⁻¹ from the stored points. A
non-finite W step (the default normalised step cannot diverge for 0 < mean_lr < 2; a custom
optax rule can) is dropped and counted too.

Params: called from Python, ``init``/``update``/``predict``/``update_predict`` refuse concrete
values out of range (:meth:`GPParams.check`: capacity in [1, max_capacity], σ_RBF > 0,
bounds min ≤ max, ...). Inside ``jit`` the values are traced: ``capacity`` is clipped into
[1, max_capacity] and σ_RBF ≤ 0 is raised to a tiny positive number, and each update that
needed either counts in ``state.n_clamped``.

Online hyperparameters (off by default): with ``params.hyper_every`` = K > 0, every K accepted
updates take ``params.hyper_steps`` optax steps on the negative log marginal likelihood of the
stored points w.r.t. log σ_RBF and log σ_n, then A⁻¹ is rebuilt at the new values (see
:mod:`fogpr_jax.gp.hyper`). The values in use live in the state (``sigma_rbf``, ``sigma_n``).

Precision: float64. At σ_n = 1e-3, σ_n² is ~8 ulp of float32's unit diagonal and even the
exact inverse rounded to float32 is 10–20 % off; float32 is offered only for σ_n ≥ 0.05
(tests/gp/test_fogpr.py bounds it).
"""

from __future__ import annotations

from typing import Any, NamedTuple

import jax
import jax.numpy as jnp
import numpy as np
import optax

from fogpr_jax.gp import _common, hyper
from fogpr_jax.gp._common import Model
from fogpr_jax.gp.forgetting import get_forgetting
from fogpr_jax.gp.kernels import rbf_vector
from fogpr_jax.gp.mean import check_mean_inputs, default_mean_optimizer, mean_init, mean_update
from fogpr_jax.gp.params import GPParams, _concrete

__all__ = ["FOGPRState", "fogpr", "refactor", "adapt_hyper", "REPLACEMENTS"]

REPLACEMENTS = ("stable", "rank2")


class FOGPRState(NamedTuple):
    """FO-GPR state; M = max_capacity slots, d = dim_x, p = dim_y.

    Fields:
      X: (M, d) stored inputs δx.  Y: (M, p) stored targets δp (raw, not residuals).
      mask: (M,) bool, slot holds a point.  A_inv: (M, M) inverse of A on active slots.
      W: (p, d) linear-mean weights.  opt_state: optax state of W.
      F: (p, d) the forward model δx ≈ Fᵀ δp (W is its damped inverse while
        ``params.mean_damping`` > 0; learned either way).
      rowsum: (M,) Σ_j A[i, j] over active j (for max-rowsum forgetting).
      t_in: (M,) int32 update index at which the slot was filled.
      count: points stored.  n_updates: accepted observations.
      n_skipped: non-finite observations skipped.  n_guard: numerical guard events.
      sigma_rbf, sigma_n: () hyperparameters learned online (``params.hyper_every`` > 0; used
        instead of params' then), initialised from params.
      n_hyper: adaptations run.  n_hyper_clamped: hyperparameter steps clipped to a bound.
      n_clamped: updates whose traced params were out of range: ``capacity`` outside
        [1, max_capacity] (clipped into it) or σ_RBF ≤ 0 (raised to a tiny positive number).
    """

    X: jax.Array
    Y: jax.Array
    mask: jax.Array
    A_inv: jax.Array
    W: jax.Array
    opt_state: Any
    rowsum: jax.Array
    t_in: jax.Array
    count: jax.Array
    n_updates: jax.Array
    n_skipped: jax.Array
    n_guard: jax.Array
    sigma_rbf: jax.Array
    sigma_n: jax.Array
    n_hyper: jax.Array
    n_hyper_clamped: jax.Array
    n_clamped: jax.Array
    F: jax.Array


def _tiny(dtype):
    # Pivots below this are treated as lost (σ_n² = 1e-6 ≫ it at float64).
    return 1e3 * jnp.finfo(dtype).tiny ** 0.5


def _materialize(live, *vecs):
    """Return ``vecs`` computed once, as the rows of a tiny product with a runtime identity.

    XLA never fuses a dot into its consumers, so what feeds the (M, M) update loop is computed
    once instead of per element (slices of A, selects, guard logic: 3-5x slower), and no reader
    of A is left to run after the loop, so A is updated in place instead of copied every step.
    ``live`` is any traced boolean that is True (it keeps the identity from being folded).
    """
    V = jnp.stack(vecs, axis=0)
    eye = jnp.eye(V.shape[0], dtype=V.dtype) * live
    return tuple(eye @ V)


def _matvec2(A, R):
    """A @ R for R (M, 2): the fused step's one read of A (module-level so benchmarks can swap it).

    Written as (Rᵀ A)ᵀ (A is symmetric): the caller takes rows of the transpose, so XLA emits a
    (2, M) = (2, M)·(M, M) product, which on CPU reads A once at about the cost of one matvec;
    the (M, M)·(M, 2) form (which XLA also merges two matvecs A r_1, A r_2 into) went through a
    general matrix product 4-6x slower.
    """
    return (R.T @ A).T


def _rank_update(A, live, *pairs):
    """A + Σ_k l_k r_kᵀ in one elementwise pass over A (see :func:`_materialize`)."""
    V = _materialize(live, *(v for pair in pairs for v in pair))
    out = A
    for k in range(len(pairs)):
        out = out + V[2 * k][:, None] * V[2 * k + 1][None, :]
    return out


def fogpr(
    max_capacity: int = 300,
    dim_x: int = 6,
    dim_y: int = 6,
    forgetting="max_rowsum",
    replacement: str = "stable",
    optimizer: optax.GradientTransformation | None = None,
    dtype=jnp.float64,
    hyper_optimizer: optax.GradientTransformation | None = None,
    online_hyper: bool = True,
    mean_inputs: int | None = None,
    mean_forward: bool = True,
    one_kernel: bool = False,
) -> Model:
    """Build an FO-GPR model with static shapes.

    Args:
      max_capacity: static number of slots; the runtime capacity is ``params.capacity``.
      dim_x: size d of δx (GP input).  dim_y: size p of δp (GP output).
      forgetting: "max_rowsum" (paper), "oldest", "min_contribution", or a callable
        (state, params) -> slot index.
      replacement: "stable" (downdate + growth, default) or "rank2" (paper's Sherman–Morrison).
      optimizer: optax transformation for W, built with rate 1 (``params.mean_lr`` scales it);
        default ``optax.sgd(1.0)``.
      dtype: float64 (default; needs ``fogpr_jax.setup()``) or float32 (σ_n ≥ 0.05 only).
      hyper_optimizer: optax transformation for θ = (log σ_RBF, log σ_n), built with rate 1
        (``params.hyper_lr`` scales it); default ``optax.adam(1.0)``. Its state starts fresh
        at each adaptation. Used only while ``params.hyper_every`` > 0.
      online_hyper: compile the adaptation branch (default). False leaves it out (smaller,
        faster executable, ~100 KB instead of ~7 MB of scratch memory at M = 300) and then
        refuses ``params.hyper_every > 0``; ``model.specialize(params)`` picks this variant
        for params with ``hyper_every == 0``.
      mean_inputs: the linear mean W·δx uses the first ``mean_inputs`` entries of the input
        only (None: all); the kernel sees all of them (``fogpr_jax.control.servo``'s state
        input: the mean stays a function of the feature change).
      mean_forward: compile the damped inverse of the forward model (``params.mean_damping``
        > 0, :func:`fogpr_jax.gp.mean.mean_update`). False leaves out its (p, p) solve (a
        LAPACK call) and refuses ``mean_damping > 0``; ``model.specialize(params)`` picks this
        variant for params with ``mean_damping == 0`` (same results).
      one_kernel: write the products for a step that XLA:CPU compiles into one kernel
        (``fogpr_jax.control.robot_loop(..., one_kernel=True)``): inside one kernel XLA emits
        a dot as plain loops, and a vector-matrix product walks the matrix by columns. On this
        project's CPU (M = 300) the fused step's (2, M)·(M, M) read of A⁻¹ took ~160 µs there
        against ~7 µs for each of two matrix-vector products, and the predictive mean's v·X at
        d = 135 cost ~40 µs more per step than the same sums as a reduction; as separate
        kernels the dot forms are the faster ones. Same results up to rounding (the order of
        the sums).

    Returns:
      ``Model(init, update, predict, dim_x, dim_y, "fogpr", dtype, update_predict, check,
      specialize)``. Called
      from Python, each function first checks the params' concrete values
      (:meth:`GPParams.check` with this ``max_capacity``); traced values are clamped instead
      (see the module docstring).
    """
    M = _common.check_int("max_capacity", max_capacity)
    dim_x = _common.check_int("dim_x", dim_x)
    mean_inputs = check_mean_inputs(mean_inputs, dim_x)
    dim_y = _common.check_int("dim_y", dim_y)
    if replacement not in REPLACEMENTS:
        raise ValueError(f"replacement must be one of {REPLACEMENTS}, got {replacement!r}")
    dt = _common.resolve_dtype(dtype)
    forget = get_forgetting(forgetting)
    opt = default_mean_optimizer() if optimizer is None else optimizer
    hopt = _DEFAULT_HYPER_OPT if hyper_optimizer is None else hyper_optimizer
    rank2 = replacement == "rank2"
    slots = np.arange(M)

    def check(params):
        _common.check_params(params, max_capacity=M, hyper=True)
        every = _concrete(params.hyper_every)
        if not online_hyper and every is not None and np.any(every != 0):
            raise ValueError("GPParams.hyper_every must be 0 for a model built with "
                             f"online_hyper=False, got {np.asarray(params.hyper_every).tolist()!r}; "
                             "build it with online_hyper=True to learn sigma_rbf and sigma_n")
        damping = _concrete(params.mean_damping)
        if not mean_forward and damping is not None and np.any(damping != 0):
            raise ValueError("GPParams.mean_damping must be 0 for a model built with "
                             f"mean_forward=False, got {np.asarray(params.mean_damping).tolist()!r}; "
                             "build it with mean_forward=True to fit the forward model's damped inverse")
        return params

    def init(params: GPParams) -> FOGPRState:
        W, opt_state = mean_init(opt, dim_x, dim_y, dt)
        z32 = jnp.zeros((), jnp.int32)
        return FOGPRState(
            X=jnp.zeros((M, dim_x), dt),
            Y=jnp.zeros((M, dim_y), dt),
            mask=jnp.zeros((M,), bool),
            A_inv=jnp.zeros((M, M), dt),
            W=W,
            opt_state=opt_state,
            rowsum=jnp.zeros((M,), dt),
            t_in=jnp.zeros((M,), jnp.int32),
            count=z32,
            n_updates=z32,
            n_skipped=z32,
            n_guard=z32,
            sigma_rbf=jnp.asarray(params.sigma_rbf, dt),
            sigma_n=jnp.asarray(params.sigma_n, dt),
            n_hyper=z32,
            n_hyper_clamped=z32,
            n_clamped=z32,
            F=jnp.zeros_like(W),
        )

    def step(state: FOGPRState, params: GPParams, dx, dp, dx_q=None):
        """One update; with ``dx_q`` also the prediction of the updated state at ``dx_q``."""
        check(params)
        dx = _common.check_vector("dx", dx, dim_x, dt, "dim_x, the feature velocity")
        dp = _common.check_vector("dp", dp, dim_y, dt, "dim_y, the gripper velocity")
        fused = dx_q is not None
        if fused:
            dx_q = _common.check_vector("dx_q", dx_q, dim_x, dt, "dim_x, the query feature velocity")
        ok_in, dx, dp = _common.finite_pair(dx, dp)
        sig_rbf, sig_n, sig_clamped = _sigmas(state, params, with_flag=True)
        c = 1 + sig_n**2
        cap_in = jnp.asarray(params.capacity, jnp.int32)
        cap = jnp.clip(cap_in, 1, M)
        tiny = _tiny(dt)

        # Which slot the point goes to: the next free one, or the forgotten i* once full.
        full = state.count >= cap
        i = jnp.where(full, forget(state, params), state.count).astype(jnp.int32)
        at_i = jnp.asarray(slots) == i
        others = state.mask & ~at_i  # points that stay

        W, opt_state, F = mean_update(opt, state.W, state.opt_state, state.F, dx, dp, params.mean_lr,
                                      params.mean_damping, n_inputs=mean_inputs, forward=mean_forward,
                                      forward_eps=params.forward_eps)

        b = jnp.where(others, rbf_vector(state.X, dx, sig_rbf), 0)
        # Old column of K at slot i (zero while growing): for row sums and the rank-2 form.
        k_old = jnp.where(others & full, rbf_vector(state.X, state.X[i], sig_rbf), 0)
        A_inv = state.A_inv
        d = b - k_old  # new minus old column of A at slot i (rank-2 form); b while growing
        live = state.count >= 0
        rhs = d if rank2 else b
        if fused:
            # The query's kernel column on the slots that stay, read with rhs in one pass.
            k_o = jnp.where(others, rbf_vector(state.X, dx_q, sig_rbf), 0)
            # The one read of A_inv; the (2, M) stack keeps XLA's product in (2, M)·(M, M) form.
            AV = (jnp.stack([A_inv @ rhs, A_inv @ k_o]) if one_kernel
                  else _matvec2(A_inv, jnp.stack([rhs, k_o]).T).T)
            A_inv_i, A_inv_v, A_inv_k = _materialize(live, A_inv[i], AV[0], AV[1])
            g = A_inv_i * full
        else:
            A_inv_v = A_inv @ rhs  # the one read of A_inv before the update pass
            g, A_inv_v = _materialize(live, A_inv[i] * full, A_inv_v)  # g = A⁻¹ e_i (a row: symmetric)
        r = g[i]
        r_ok = jnp.isfinite(r) & (r > tiny)
        r_safe = jnp.where(full & r_ok, r, 1)

        if rank2:
            pairs, ok_g = _rank2_replacement(g, A_inv_v, b, d, at_i, full, r, c, tiny, ok_in)
        else:
            pairs, ok_g = _stable_replacement(g, A_inv_v, b, at_i, full, r_ok, r_safe, c, tiny, ok_in)
        ok = ok_in & ok_g
        A_inv_new = _rank_update(A_inv, live, *pairs)  # the update pass, gated by the coefficients

        rowsum = jnp.where(others, state.rowsum + b - k_old, 0)
        rowsum = jnp.where(at_i, jnp.sum(b) + c, rowsum)
        # A diverging mean rate must not poison the state.
        ok_w = ok_in & jnp.all(jnp.isfinite(W)) & jnp.all(jnp.isfinite(F))
        mean_part = _common.select_tree(ok_w, (W, opt_state, F), (state.W, state.opt_state, state.F))
        new = state._replace(
            **_write_slot(state, i, ok, full, dx, dp),
            A_inv=A_inv_new,
            rowsum=jnp.where(ok, rowsum, state.rowsum),
            W=mean_part[0],
            opt_state=mean_part[1],
            F=mean_part[2],
            **_common.count_outcome(state, ok_in, ~ok_g, ~ok_w),
            n_clamped=state.n_clamped + (sig_clamped | (cap != cap_in)).astype(jnp.int32),
        )
        out = (_fused_prediction(new, dx_q, i, at_i, A_inv_i, A_inv_k, k_o, pairs, sig_rbf, one_kernel)
               if fused else None)
        if not online_hyper:
            return (new, out) if fused else new
        # Adaptation: a branch (also under vmap, see hyper.cond_any), so K = 0 costs one test.
        every = jnp.asarray(params.hyper_every, jnp.int32)
        due = ok_in & (every > 0) & (jnp.mod(new.n_updates, jnp.maximum(every, 1)) == 0)
        if not fused:
            return hyper.cond_any(due, lambda op: _adapt(op[0], op[1], hopt), lambda op: op[0],
                                  (new, params))

        def adapt_and_predict(op):
            s = _adapt(op[0], op[1], hopt)
            return s, _predict(s, op[1], op[2])

        return hyper.cond_any(due, adapt_and_predict, lambda op: (op[0], op[3]),
                              (new, params, dx_q, out))

    def update(state: FOGPRState, params: GPParams, dx, dp) -> FOGPRState:
        """Learn the pair (δx, δp): growth while fewer than M points, else replacement."""
        return step(state, params, dx, dp)

    def update_predict(state: FOGPRState, params: GPParams, dx, dp, dx_q):
        """``update`` then ``predict(new_state, params, dx_q)``, in one pass over A⁻¹ (fused).

        Returns:
          ``(new_state, (mean (p,), var ()))``, equal to the two calls up to rounding.
        """
        return step(state, params, dx, dp, dx_q)

    def predict(state: FOGPRState, params: GPParams, dx_q):
        """Posterior mean (p,) with the current W and latent variance () at δx_q (d,)."""
        check(params)
        dx_q = _common.check_vector("dx_q", dx_q, dim_x, dt, "dim_x, the query feature velocity")
        return _predict(state, params, dx_q, one_kernel)

    variants = {}

    def specialize(params, one_kernel: bool = one_kernel):
        """The variant for these concrete params: without the adaptation branch when
        ``hyper_every == 0``, without the damped inverse when ``mean_damping == 0``;
        ``one_kernel`` picks the products for a one-kernel step (see :func:`fogpr`)."""
        every, damping = _concrete(params.hyper_every), _concrete(params.mean_damping)
        hyper_on = online_hyper and (every is None or bool(np.any(every != 0)))
        forward_on = mean_forward and (damping is None or bool(np.any(damping != 0)))
        key = (hyper_on, forward_on, bool(one_kernel))
        if key == (online_hyper, mean_forward, one_kernel):
            return model
        if key not in variants:
            variants[key] = fogpr(M, dim_x, dim_y, forgetting, replacement, optimizer, dtype,
                                  hyper_optimizer, online_hyper=hyper_on, mean_inputs=mean_inputs,
                                  mean_forward=forward_on, one_kernel=bool(one_kernel))
        return variants[key]

    model = Model(_common.checked(init, check, argnum=0), _common.checked(update, check),
                  _common.checked(predict, check), dim_x, dim_y, "fogpr", dt,
                  update_predict=_common.checked(update_predict, check), check=check,
                  specialize=specialize)
    return model


def _write_slot(state: FOGPRState, i, ok, full, dx, dp) -> dict:
    """Row writes of the new point into slot i (in place), gated by ``ok``."""
    return dict(
        X=state.X.at[i].set(jnp.where(ok, dx, state.X[i])),
        Y=state.Y.at[i].set(jnp.where(ok, dp, state.Y[i])),
        mask=state.mask.at[i].set(ok | state.mask[i]),
        t_in=state.t_in.at[i].set(jnp.where(ok, state.n_updates, state.t_in[i])),
        count=jnp.where(ok & ~full, state.count + 1, state.count).astype(jnp.int32),
    )


def _stable_replacement(g, A_inv_b, b, at_i, full, r_ok, r_safe, c, tiny, ok_in):
    r"""Growth, or remove-then-add replacement, as one rank-2 update of A⁻¹ (the default).

    With g = A⁻¹ e_i (zero while growing), b = k(X, δx) on the slots that stay:

    .. math::  u = A^{-1} b - g\,(g^T b)/g_i,\quad s = 1 + σ_n^2 - b^T u,\quad z = u - e_i,\\
               A^{-1} \leftarrow A^{-1} - g g^T / g_i + z z^T / s

    (the Schur-complement downdate of slot i, then the block growth formula into it).

    Returns:
      ``(pairs, ok_guard)``: the rank-1 terms (l, r) of ``A⁻¹ + Σ l rᵀ``, zero when the step is
      refused; ``ok_guard`` False when the pivot g_i or s is not positive and finite.
    """
    u = A_inv_b - g * (jnp.dot(g, b) / r_safe)
    u = jnp.where(at_i, 0, u)
    s = c - jnp.dot(b, u)
    ok_g = jnp.isfinite(s) & (s > tiny) & (r_ok | ~full)
    ok = ok_in & ok_g
    z = jnp.where(at_i, -1, u)
    a1 = jnp.where(ok & full, -1 / r_safe, 0)
    a2 = jnp.where(ok, 1 / jnp.where(ok, s, 1), 0)
    return ((a1 * g, g), (a2 * z, z)), ok_g


def _rank2_replacement(g, h, b, d, at_i, full, g_i, c, tiny, ok_in):
    r"""The paper's rank-2 (Sherman–Morrison) replacement of row and column i; growth as above.

    With d = (new − old column of A at slot i), g = A⁻¹ e_i, h = A⁻¹ d:

    .. math::  C = \begin{bmatrix} g_i & 1 + g^T d \\ 1 + d^T g & d^T h \end{bmatrix},\quad
               A^{-1} \leftarrow A^{-1} - [g\; h]\, C^{-1} [g\; h]^T .

    It loses digits when det C cancels, the usual case, since the forgotten point is the most
    redundant one (``benchmarks/results/gp.json``, drift table).

    Returns:
      ``(pairs, ok_guard)`` as :func:`_stable_replacement`.
    """
    u = jnp.where(at_i, 0, h)
    s = c - jnp.dot(b, u)
    c00, c01, c11 = g_i, 1 + jnp.dot(g, d), jnp.dot(d, h)
    det = c00 * c11 - c01 * c01
    ok_grow = jnp.isfinite(s) & (s > tiny)
    ok_rep = jnp.isfinite(det) & (jnp.abs(det) > tiny * tiny)
    ok_g = jnp.where(full, ok_rep, ok_grow)
    ok = ok_in & ok_g
    det_safe = jnp.where(ok & full, det, 1)
    s_safe = jnp.where(ok & ~full, s, 1)
    # full:  A⁻¹ − (c11 g gᵀ − c01 (g hᵀ + h gᵀ) + c00 h hᵀ) / det
    # grow:  A⁻¹ + z zᵀ / s, z = u − e_i  (g = 0 here)
    q = jnp.where(full, h, jnp.where(at_i, -1, u))
    a_gg = jnp.where(ok & full, -c11 / det_safe, 0)
    a_gq = jnp.where(ok & full, c01 / det_safe, 0)
    a_qq = jnp.where(ok, jnp.where(full, -c00 / det_safe, 1 / s_safe), 0)
    # c11 g gᵀ − c01 (g qᵀ + q gᵀ) + c00 q qᵀ = (a_gg g + a_gq q) gᵀ + (a_gq g + a_qq q) qᵀ
    return ((a_gg * g + a_gq * q, g), (a_gq * g + a_qq * q, q)), ok_g


def _fused_prediction(new: FOGPRState, dx_q, i, at_i, A_inv_i, A_inv_k, k_o, pairs, sig_rbf,
                      one_kernel: bool = False):
    r"""Mean and variance of the updated state at δx_q from the reads made before the update.

    With k_* = k_o + κ e_i (k_o: the query's kernel column on the slots that stay, κ = k(δx_q,
    x_i) of the new point) and A⁻¹_new = A⁻¹ + Σ l rᵀ:

    .. math::  A^{-1}_{new} k_* = A^{-1} k_o + Σ l\,(r^T k_o) + κ\,(A^{-1} e_i + Σ l\, r_i),

    so predicting needs no second read of A⁻¹: 3 passes over (M, M) per step instead of 4
    (benchmarks/NOTES_gpu.md).
    """
    kappa = jnp.where(new.mask[i], rbf_vector(new.X[i][None], dx_q, sig_rbf)[0], 0)
    v = A_inv_k + kappa * A_inv_i
    for l_k, r_k in pairs:
        v = v + l_k * (jnp.dot(r_k, k_o) + kappa * r_k[i])
    k_star = jnp.where(at_i, kappa, k_o)
    return _predict_from(new, dx_q, k_star, v, one_kernel)


def _sigmas(state: FOGPRState, params: GPParams, with_flag: bool = False):
    """(σ_RBF, σ_n) in use: the state's learned values while ``params.hyper_every`` > 0.

    σ_RBF below a tiny positive number (0 would make the kernel 0/0) is raised to it; with
    ``with_flag`` also returns whether that happened (counted in ``state.n_clamped``).
    """
    dt = state.A_inv.dtype
    on = jnp.asarray(params.hyper_every) > 0
    sig_rbf = jnp.where(on, state.sigma_rbf, jnp.asarray(params.sigma_rbf, dt))
    sig_n = jnp.where(on, state.sigma_n, jnp.asarray(params.sigma_n, dt))
    small = sig_rbf < _tiny(dt)
    sig_rbf = jnp.where(small, _tiny(dt), sig_rbf)
    return (sig_rbf, sig_n, small) if with_flag else (sig_rbf, sig_n)


def _predict(state: FOGPRState, params: GPParams, dx_q, one_kernel: bool = False):
    k_star = jnp.where(state.mask, rbf_vector(state.X, dx_q, _sigmas(state, params)[0]), 0)
    return _predict_from(state, dx_q, k_star, state.A_inv @ k_star, one_kernel)


def _predict_from(state: FOGPRState, dx_q, k_star, v, one_kernel: bool = False):
    """Mean and latent variance at dx_q from k_* and v = A⁻¹ k_* (``one_kernel``: the two
    vector-matrix products as column sums, see :func:`fogpr`)."""
    if one_kernel:
        vY, vX = jnp.sum(v[:, None] * state.Y, axis=0), jnp.sum(v[:, None] * state.X, axis=0)
    else:
        vY, vX = v @ state.Y, v @ state.X
    mean = state.W @ dx_q + vY - state.W @ vX
    var = jnp.maximum(1 - jnp.dot(k_star, v), 0)
    return mean, var


def refactor(state: FOGPRState, params: GPParams) -> FOGPRState:
    """Rebuild ``A_inv`` (and row sums) from the stored points by Cholesky, O(M³).

    Use it to recover after guard events or to reset accumulated round-off. Empty slots stay
    zero. Uses the σ's in use (the state's while ``params.hyper_every`` > 0). Returns the state
    with new ``A_inv`` and ``rowsum``.
    """
    sig_rbf, sig_n = _sigmas(state, params)
    A_inv, rowsum, _, _ = hyper.inverse_gram(hyper.sq_dists(state.X), state.mask, sig_rbf, sig_n)
    return state._replace(A_inv=A_inv, rowsum=rowsum)


def adapt_hyper(state: FOGPRState, params: GPParams,
                optimizer: optax.GradientTransformation | None = None) -> FOGPRState:
    """One adaptation now: ``params.hyper_steps`` steps on the evidence, then A⁻¹ rebuilt.

    What FO-GPR's update runs every ``params.hyper_every`` accepted updates (see
    :mod:`fogpr_jax.gp.hyper`), callable on its own (e.g. after a warm-up, whatever
    ``hyper_every``). Starts from ``state.sigma_rbf``, ``state.sigma_n``.

    Args:
      state: an FO-GPR state.  params: its params (steps, rate and bounds are read from it).
      optimizer: the model's ``hyper_optimizer`` (default Adam, as ``gp.fogpr``'s default).

    Returns:
      the state with new ``sigma_rbf``, ``sigma_n``, ``A_inv``, ``rowsum`` and counters
      (``n_hyper`` += 1; clips in ``n_hyper_clamped``; dropped steps in ``n_guard``).
    """
    _common.check_params(params, hyper=True)
    return _adapt_jit(state, params, _DEFAULT_HYPER_OPT if optimizer is None else optimizer)


def _adapt(state: FOGPRState, params: GPParams, opt) -> FOGPRState:
    dt = state.A_inv.dtype
    D = hyper.sq_dists(state.X)
    R = jnp.where(state.mask[:, None], state.Y - state.X @ state.W.T, 0)
    lo, hi = hyper.log_bounds(params, dt)
    lr = jnp.asarray(params.hyper_lr, dt)
    z32 = jnp.zeros((), jnp.int32)

    def step(_, carry):
        sig, A_inv, rowsum, opt_state, n_clamp, n_guard = carry
        grad = hyper.nlml_grad(D, R, A_inv, sig[0], sig[1])
        updates, new_opt = opt.update(grad, opt_state, jnp.log(sig))
        theta = jnp.log(sig) + lr * updates.astype(dt)
        theta_c = jnp.clip(theta, lo, hi)
        sig_new = jnp.exp(theta_c)
        A_new, rowsum_new, _, ok_chol = hyper.inverse_gram(D, state.mask, sig_new[0], sig_new[1])
        ok = (jnp.all(jnp.isfinite(grad)) & jnp.all(jnp.isfinite(theta_c)) & ok_chol
              & jnp.all(jnp.isfinite(A_new)))
        n_clamp = n_clamp + jnp.where(ok, jnp.sum(theta_c != theta), 0).astype(jnp.int32)
        new = (sig_new, A_new, rowsum_new, new_opt)
        old = (sig, A_inv, rowsum, opt_state)
        sig, A_inv, rowsum, opt_state = _common.select_tree(ok, new, old)
        return sig, A_inv, rowsum, opt_state, n_clamp, n_guard + jnp.where(ok, 0, 1).astype(jnp.int32)

    sig0 = jnp.stack([state.sigma_rbf, state.sigma_n]).astype(dt)
    # A fresh optimiser state per adaptation: the evidence changes between adaptations, and
    # Adam moments carried from an earlier, smaller data set (gradients orders of magnitude
    # larger) froze σ_n at 3 % of the true noise on a stream where a fresh start recovers it.
    opt_state = opt.init(jnp.log(sig0))
    n_steps = jnp.asarray(params.hyper_steps, jnp.int32)
    sig, A_inv, rowsum, _, n_clamp, n_guard = jax.lax.fori_loop(
        0, n_steps, step, (sig0, state.A_inv, state.rowsum, opt_state, z32, z32))
    return state._replace(
        A_inv=A_inv, rowsum=rowsum, sigma_rbf=sig[0], sigma_n=sig[1],
        n_hyper=state.n_hyper + 1, n_hyper_clamped=state.n_hyper_clamped + n_clamp,
        n_guard=state.n_guard + n_guard,
    )


_adapt_jit = jax.jit(_adapt, static_argnums=2)
_DEFAULT_HYPER_OPT = hyper.default_hyper_optimizer()  # one instance: a static jit argument
