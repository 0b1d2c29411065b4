"""Linear rows under a non-Gaussian error model: robust native factors and max-mixture re-whitening."""

import gtsam
import numpy as np
import pytest

from fgnlos.error_models import ErrorModel, MaxMixture, Switchable, model_from_spec
from fgnlos.factors.base import LinearRows, mixture_rows, rows_factor
from fgnlos.factors.pseudorange import mixture_pseudoranges

MIX = MaxMixture((0.9, 0.1), (0.0, 3.0), (1.0, 10.0))  # means/sigmas in units of the row's sigma


def test_mixture_rows_choose_the_component_per_row_at_the_linearisation_point():
    key = gtsam.symbol("x", 0)
    A = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    x0 = np.array([1.0, 2.0, 3.0])
    sigma = 2.0
    rhs = A @ x0 - np.array([0.5, 40.0]) * sigma  # whitened residuals 0.5 and 40 at x0
    out, w = mixture_rows(LinearRows([(key, A)], rhs, sigma), MIX, {key: x0})
    # row 0 keeps the narrow component (s 1, mean 0), row 1 takes the wide one (s 10, mean 3)
    np.testing.assert_allclose(w, [1.0, 1.0 / 100.0])
    assert out.sigma == 1.0
    np.testing.assert_allclose(out.blocks[0][1], A / np.array([[2.0], [20.0]]))
    np.testing.assert_allclose(out.rhs, (rhs + np.array([0.0, 3.0 * sigma])) / np.array([2.0, 20.0]))
    # the whitened residual at x0 is (x - mu_k) / s_k
    np.testing.assert_allclose(out.blocks[0][1] @ x0 - out.rhs, [0.5, (40.0 - 3.0) / 10.0])


def test_mixture_pseudoranges_shift_and_scale_each_row_by_its_component():
    pr = np.array([100.0, 200.0])
    sigma = np.array([1.0, 4.0])
    rng = np.array([100.5, 200.0 + 4.0 * 30.0])  # residuals 0.5 and 30 sigma (clock 0)
    s_m, pr_m, w = mixture_pseudoranges(MIX, rng, np.zeros(2), pr, sigma)
    np.testing.assert_allclose(s_m, [1.0, 40.0])
    np.testing.assert_allclose(pr_m, [100.0, 200.0 + 3.0 * 4.0])
    np.testing.assert_allclose(w, [1.0, 0.01])


@pytest.mark.parametrize("model", [ErrorModel("cauchy", 2.0), ErrorModel("tukey"), Switchable(0.5)])
def test_a_robust_row_factor_is_the_native_robust_prior(model):
    # a 1-row factor on a clock (double) key: same error and linearisation as PriorFactorDouble with the robust noise
    key = gtsam.symbol("G", 3)
    row = LinearRows([(key, np.array([[1.0]]))], np.array([0.25]), 0.1)
    f = rows_factor(row, model)
    est = (model.as_error_model() if isinstance(model, Switchable) else model).m_estimator()
    ref = gtsam.PriorFactorDouble(key, 0.25, gtsam.noiseModel.Robust.Create(est, gtsam.noiseModel.Isotropic.Sigma(1, 0.1)))
    for x in (0.25, 0.31, 0.9, -3.0):
        v = gtsam.Values()
        v.insert(key, c=x)
        assert f.error(v) == pytest.approx(ref.error(v), rel=1e-12, abs=1e-15)
        np.testing.assert_allclose(f.unwhitenedError(v), [x - 0.25], atol=1e-15)
        np.testing.assert_allclose(f.linearize(v).jacobian()[0], ref.linearize(v).jacobian()[0], atol=1e-12)


def test_a_robust_row_factor_on_point3_and_drift_keys():
    x, d = gtsam.symbol("x", 1), gtsam.symbol("d", 1)
    A, a = np.array([[0.0, 1.0, 0.0]]), np.array([[2.0]])
    row = LinearRows([(x, A), (d, a)], np.array([1.0]), 0.5)
    f = rows_factor(row, model_from_spec({"model": "huber", "k": 1.0}))
    v = gtsam.Values()
    v.insertPoint3(x, np.array([0.0, 3.0, 0.0]))
    v.insert(d, np.array([0.5]))
    np.testing.assert_allclose(f.unwhitenedError(v), [3.0 + 1.0 - 1.0])
    r = 3.0 / 0.5  # whitened; Huber k 1: rho = k |r| - k^2/2
    assert f.error(v) == pytest.approx(1.0 * r - 0.5)
