"""Deformation models δx → δp: FO-GPR and its baselines, one API (init, update, predict)."""

from fogpr_jax.gp._common import Model, update_predict
from fogpr_jax.gp.exact import ExactGPState, standard_gpr
from fogpr_jax.gp.fast import FastModel, FastParams, fast
from fogpr_jax.gp.fogpr import REPLACEMENTS, FOGPRState, adapt_hyper, fogpr, refactor
from fogpr_jax.gp.hyper import nlml, nlml_grad
from fogpr_jax.gp.forgetting import FORGETTING, max_rowsum, min_contribution, oldest
from fogpr_jax.gp.kernels import rbf, rbf_gram, rbf_vector
from fogpr_jax.gp.linear import LinearState, linear
from fogpr_jax.gp.offline import offline
from fogpr_jax.gp.params import GPParams, batch_params
from fogpr_jax.gp.registry import KINDS, make

__all__ = [
    "Model", "update_predict", "GPParams", "batch_params", "make", "KINDS",
    "fast", "FastModel", "FastParams",
    "fogpr", "FOGPRState", "refactor", "REPLACEMENTS",
    "adapt_hyper", "nlml", "nlml_grad",
    "standard_gpr", "ExactGPState", "linear", "LinearState", "offline",
    "FORGETTING", "max_rowsum", "oldest", "min_contribution",
    "rbf", "rbf_vector", "rbf_gram",
]
