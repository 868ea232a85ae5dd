"""Numeric settings shared by every deformation model (one flat, vmappable pytree)."""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["GPParams", "batch_params", "validate"]


class GPParams(NamedTuple):
    """Numbers only, so a sweep is ``jax.vmap(f, in_axes=(None, GPParams(0, ...)))``.

    Every model takes the same params; a model ignores the fields it does not use.
    Defaults are the paper's (Hu, Sun & Pan, RA-L 2018, §VI).

    Fields:
      sigma_rbf: RBF length scale σ_RBF in k(a, b) = exp(-‖a-b‖² / (2 σ_RBF²)).
      sigma_n: observation-noise std σ_n; the Gram matrix is A = K + σ_n² I.
      capacity: effective capacity M (runtime, clipped to [1, max_capacity]) of FO-GPR.
      mean_lr: learning rate of the linear mean m(δx) = W δx (scales the optax updates of the
        normalised step, stable for 0 < mean_lr < 2, see ``fogpr_jax.gp.mean``; 0 freezes W
        at zero, i.e. a zero-mean GP).
      learn_until: offline GPR (``gp.offline``) stops learning after this many accepted
        updates; -1 = never stops.
      linear_lr: gain γ of the adaptive linear (Jacobian) baseline ``gp.linear``.
      linear_eps: regulariser ε of the normalised linear rule, γ e δxᵀ / (ε + δxᵀδx).
      hyper_every: FO-GPR learns σ_RBF and σ_n online every this many accepted updates K
        (``gp.hyper``); 0 = off (default; params' σ's are used as given). While K > 0 the
        model uses the learned values in its state (``state.sigma_rbf``, ``state.sigma_n``,
        initialised from this params at ``init``) and ignores later changes of
        ``params.sigma_rbf`` / ``params.sigma_n``.
      hyper_steps: optax steps per adaptation; each costs one O(M³) Cholesky of the stored
        points, so the mean cost per update is ~hyper_steps / K factorisations.
      hyper_lr: rate of those steps on θ = (log σ_RBF, log σ_n); with the default Adam a step
        changes each σ by about this fraction (0.05: 5 %).
      sigma_rbf_min, sigma_rbf_max: bounds on the learned σ_RBF, in δx units (the model's
        input). Every clip to a bound is counted in ``state.n_hyper_clamped``.
      sigma_n_min, sigma_n_max: bounds on the learned σ_n, in δp units (the model's output);
        the minimum keeps A = K + σ_n² I well conditioned (1e-3: the paper's fixed value). Both
        bounds need min ≤ max.
      mean_damping: 0 (default): the GP's linear mean W is fitted as δp on δx. λ > 0: a forward
        model δx ≈ Fᵀ δp is fitted instead (the command is exact, the feature change noisy:
        unbiased under sensing noise) and W = (F Fᵀ + λ I)⁻¹ F, the damped inverse (gain at
        most 1/(2√λ) along any direction; ``fogpr_jax.gp.mean.forward_inverse``). Units of
        the model's (normalised) inputs and outputs.
      forward_eps: regulariser ε_F of the forward model's normalised step,
        γ δp eᵀ / (ε_F + ‖δp‖²) (``fogpr_jax.gp.mean.forward_step``), in squared command units
        (δp / dp_scale). The default 1 is the inverse fit's ε_W (``MEAN_EPS``); commands are
        at most one unit per gripper, so at ε_F = 1 the forward model learns at a fraction
        ‖δp‖² / (1 + ‖δp‖²) of ``mean_lr`` (a quarter for 4 mm steps of two grippers at
        dp_scale 1 cm). Smaller is faster, and follows each pair's noise more closely.
    """

    sigma_rbf: float = 0.6
    sigma_n: float = 1e-3
    capacity: int = 300
    mean_lr: float = 0.1
    learn_until: int = -1
    linear_lr: float = 0.1
    linear_eps: float = 1e-6
    hyper_every: int = 0
    hyper_steps: int = 3
    hyper_lr: float = 0.05
    sigma_rbf_min: float = 0.05
    sigma_rbf_max: float = 10.0
    sigma_n_min: float = 1e-3
    sigma_n_max: float = 1.0
    mean_damping: float = 0.0
    forward_eps: float = 1.0

    def check(self, max_capacity: int | None = None) -> GPParams:
        """Refuse values no model can use; returns ``self``.

        Checks every field that holds concrete numbers (Python, numpy or committed JAX
        arrays, scalars or (B,) batches); traced fields (inside ``jit``/``vmap``) are skipped,
        where the models clamp instead (see :func:`validate`).

        Args:
          max_capacity: the FO-GPR model's static ``max_capacity``; ``capacity`` must not
            exceed it (None: only ``capacity >= 1`` is checked).

        Raises:
          ValueError naming the field, its value and the allowed range.
        """
        validate(self, max_capacity=max_capacity, kernel=True, hyper=True)
        return self


def batch_params(params: GPParams) -> GPParams:
    """Broadcast every field to the batch size B of the fields given as (B,) arrays.

    ``batch_params(GPParams(sigma_rbf=jnp.array([0.4, 0.6])))`` gives a GPParams whose fields
    are all (2,), ready for ``jax.vmap(f, in_axes=(..., 0))``.

    Raises:
      ValueError: if the batched fields disagree on B or are not 1-D.
    """
    import jax.numpy as jnp  # local: this module stays importable without touching JAX state

    sizes = {}
    for name, v in zip(GPParams._fields, params):
        shape = jnp.shape(v)
        if len(shape) > 1:
            raise ValueError(f"GPParams.{name} must be a scalar or a (B,) array, got shape {shape}")
        if len(shape) == 1:
            sizes[name] = shape[0]
    if len(set(sizes.values())) > 1:
        raise ValueError(f"GPParams batch sizes disagree: {sizes}; give every batched field length B")
    if not sizes:
        raise ValueError("batch_params needs at least one (B,) field")
    B = next(iter(sizes.values()))
    return GPParams(*(jnp.broadcast_to(jnp.asarray(v), (B,)) for v in params))


def _concrete(value):
    """``value`` as a float64 numpy array, or None when it is traced (no number to check)."""
    import jax  # local: see batch_params
    import numpy as np

    if isinstance(value, jax.core.Tracer):
        return None
    if isinstance(value, (bool, np.bool_)):
        return np.asarray(value, np.float64)
    try:
        return np.asarray(value, np.float64)
    except (TypeError, ValueError):
        raise TypeError(f"must be a number or an array of numbers, got {value!r}") from None


def _require(name, value, ok, want: str):
    import numpy as np

    v = _concrete(value)
    if v is None:
        return
    bad = ~ok(v)
    if np.any(bad):
        shown = np.asarray(value)
        shown = shown.item() if shown.ndim == 0 else shown[bad].tolist()
        raise ValueError(f"GPParams.{name} must be {want}, got {shown!r}")


def validate(params: GPParams, *, max_capacity: int | None = None, kernel: bool = True,
             hyper: bool = False) -> GPParams:
    """Check the concrete fields a model uses; traced fields are skipped.

    What each model does with a traced (in-``jit``) value out of range instead: FO-GPR clips
    ``capacity`` into [1, max_capacity] and ``sigma_rbf`` up to a tiny positive number and
    counts the steps that needed it in ``state.n_clamped``; the learned-σ bounds are applied
    as ``clip(θ, log min, log max)``, which returns ``log max`` when min > max.

    Args:
      params: a :class:`GPParams`.
      max_capacity: check ``1 <= capacity <= max_capacity`` (FO-GPR); None skips capacity.
      kernel: check ``sigma_rbf > 0``, ``sigma_n >= 0``, ``mean_damping >= 0`` and
        ``forward_eps > 0`` (finite).
      hyper: check the learned-σ settings: ``0 < sigma_rbf_min <= sigma_rbf_max``,
        ``0 < sigma_n_min <= sigma_n_max``, ``hyper_every >= 0``, ``hyper_steps >= 0``.

    Returns:
      ``params`` unchanged.

    Raises:
      ValueError naming the first field out of range.
    """
    import numpy as np

    finite = np.isfinite
    if kernel:
        _require("sigma_rbf", params.sigma_rbf, lambda v: finite(v) & (v > 0),
                 "a finite length scale > 0 (0 divides by zero in the RBF kernel)")
        _require("sigma_n", params.sigma_n, lambda v: finite(v) & (v >= 0), "a finite noise std >= 0")
        _require("mean_damping", params.mean_damping, lambda v: finite(v) & (v >= 0),
                 "a finite damping >= 0 (0: the inverse mean)")
        _require("forward_eps", params.forward_eps, lambda v: finite(v) & (v > 0),
                 "a finite regulariser > 0 (the forward step divides by forward_eps + |dp|^2)")
    if max_capacity is not None:
        cap = int(max_capacity)
        _require("capacity", params.capacity, lambda v: (v == np.round(v)) & (v >= 1) & (v <= cap),
                 f"an integer in [1, max_capacity={cap}] (build the model with a larger "
                 f"max_capacity to keep more points)")
    if hyper:
        for lo_name, hi_name in (("sigma_rbf_min", "sigma_rbf_max"), ("sigma_n_min", "sigma_n_max")):
            _require(lo_name, getattr(params, lo_name), lambda v: finite(v) & (v > 0), "a finite bound > 0")
            _require(hi_name, getattr(params, hi_name), lambda v: finite(v) & (v > 0), "a finite bound > 0")
            lo, hi = _concrete(getattr(params, lo_name)), _concrete(getattr(params, hi_name))
            if lo is not None and hi is not None and np.any(lo > hi):
                raise ValueError(f"GPParams.{lo_name} must be <= {hi_name}, got "
                                 f"{np.asarray(getattr(params, lo_name)).tolist()!r} > "
                                 f"{np.asarray(getattr(params, hi_name)).tolist()!r}")
        for name in ("hyper_every", "hyper_steps"):
            _require(name, getattr(params, name), lambda v: (v == np.round(v)) & (v >= 0),
                     "an integer >= 0")
    return params
