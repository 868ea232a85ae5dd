"""RBF kernel against scikit-learn's RBF and its closed form."""

import numpy as np
from sklearn.gaussian_process.kernels import RBF

from fogpr_jax import gp


def test_rbf_forms_equal_sklearn_and_duplicates_give_exactly_one(rng):
    X1, X2 = rng.normal(size=(7, 4)), rng.normal(size=(5, 4))
    ref = RBF(length_scale=0.6)(X1, X2)
    np.testing.assert_allclose(np.asarray(gp.rbf_gram(X1, X2, 0.6)), ref, rtol=1e-13)
    np.testing.assert_allclose(np.asarray(gp.rbf_vector(X1, X2[0], 0.6)), ref[:, 0], rtol=1e-13)
    assert float(gp.rbf(X1[0], X1[0], 0.6)) == 1.0
    np.testing.assert_allclose(float(gp.rbf(np.zeros(4), np.full(4, 0.3), 0.6)),
                               np.exp(-4 * 0.09 / 0.72), rtol=1e-14)
