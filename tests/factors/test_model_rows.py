"""Linear rows under a non-Gaussian error model: robust native factors and max-mixture re-whitening."""

import gtsam
import numpy as np
import pytest

from fgnlos.error_models import ErrorModel, MaxMixture, Switchable, model_from_spec
from fgnlos.factors.base import LinearRows, MixtureRows, mixture_factor, rows_factor, rows_residual
from fgnlos.factors.pseudorange import mixture_pseudorange_factors

MIX = MaxMixture((0.9, 0.1), (0.0, 3.0), (1.0, 10.0))  # means/sigmas in units of the row's sigma


def _mixture_error(x):
    """Closed form of the max-mixture error rows at whitened residual x (module docstring of fgnlos.error_models)."""
    w, mu, s = (np.asarray(v) for v in (MIX.weights, MIX.means_m, MIX.sigmas_m))
    nll = 0.5 * ((x - mu) / s) ** 2 - np.log(w / s)
    k = int(np.argmin(nll))
    g = w / s
    return k, np.array([(x - mu[k]) / s[k], np.sqrt(-2 * np.log(g[k] / g.max()))])


def test_mixture_rows_re_choose_the_component_at_every_evaluation():
    # two linear rows on a Point3; whitened residuals change with the values: the component follows them
    key = gtsam.symbol("x", 0)
    A = np.array([[1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    sigma = 2.0
    row = LinearRows([(key, A)], np.zeros(2), sigma)
    res = rows_residual(row)
    f = mixture_factor([key], res, 2, MIX)
    diag = MixtureRows("s", "s", [0, 1], [res], MIX, [0], [2], table_rows=False)
    for x0 in (np.array([1.0, 0.5, 0.0]), np.array([80.0, 0.2, 0.0]), np.array([0.3, 40.0, 0.0])):
        v = gtsam.Values()
        v.insertPoint3(key, x0)
        xs = A @ x0 / sigma
        (k0, e0), (k1, e1) = _mixture_error(xs[0]), _mixture_error(xs[1])
        np.testing.assert_allclose(f.unwhitenedError(v), [e0[0], e1[0], e0[1], e1[1]], rtol=1e-12)
        assert f.error(v) == pytest.approx(0.5 * (e0 @ e0 + e1 @ e1), rel=1e-12)
        s = np.array(MIX.sigmas_m)[[k0, k1]]
        np.testing.assert_allclose(diag.weights(None, v), 1.0 / s**2)
        # the Jacobian: A / (sigma s_k) on the residual rows, zero on the normalisation rows
        J = f.linearize(v).jacobian()[0]
        np.testing.assert_allclose(J[:2], A / (sigma * s[:, None]), rtol=1e-12)
        np.testing.assert_allclose(J[2:], 0.0)
    assert (_mixture_error(A[0] @ [80.0, 0, 0] / sigma)[0], _mixture_error(A[0] @ [1.0, 0, 0] / sigma)[0]) == (1, 0)


def test_mixture_pseudorange_factor_is_the_mixture_of_the_native_factor():
    xk, ck = gtsam.symbol("x", 0), gtsam.symbol("G", 0)
    sat = np.array([2.0e7, 1.0e7, 1.0e7])
    pos = np.array([-2.4e6, 5.4e6, 2.4e6])
    sigma = 4.0
    g = gtsam.NonlinearFactorGraph()
    native = gtsam.PseudorangeFactor(xk, ck, 0.0, sat, 0.0, gtsam.noiseModel.Isotropic.Sigma(1, sigma))
    v = gtsam.Values()
    v.insertPoint3(xk, pos)
    v.insert(ck, c=0.0)
    rng = float(native.unwhitenedError(v)[0])  # the range (+ Sagnac) at pos: pr = rng - 30 sigma is a 30-sigma outlier
    res = mixture_pseudorange_factors(g, MIX, xk, [ck], [rng - 30 * sigma], [sat], [sigma])
    f = g.at(0)
    k, e = _mixture_error(30.0)
    assert k == 1
    np.testing.assert_allclose(f.unwhitenedError(v), e, rtol=1e-9)
    np.testing.assert_allclose(res[0](v, False)[0], [30.0], rtol=1e-9)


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
