"""The error models: numpy weights equal GTSAM's m-estimators, one table everywhere, mixtures."""

import gtsam
import numpy as np
import pytest

from fgnlos import error_models as em
from fgnlos.error_models import DEFAULT_THRESHOLDS, ErrorModel, MaxMixture, Switchable

X = np.concatenate([-np.logspace(-3, 2.5, 60)[::-1], [0.0], np.logspace(-3, 2.5, 60)])  # whitened residuals


@pytest.mark.parametrize("kernel", [k for k in DEFAULT_THRESHOLDS if k != "none"])
@pytest.mark.parametrize("scale", [0.5, 1.0, 3.0])
def test_numpy_weight_equals_gtsam_mestimator_weight(kernel, scale):
    thr = DEFAULT_THRESHOLDS[kernel] * scale
    m = ErrorModel(kernel, thr)
    est = m.m_estimator()
    want = np.array([est.weight(float(x)) for x in X])
    np.testing.assert_allclose(m.weight(X), want, rtol=1e-12, atol=1e-15)
    # the noise model: this estimator over Isotropic(sigma); GTSAM whitens (3 m / 2 m = 1.5) then reweights by sqrt(w)
    nm = m.noise(2.0)
    assert isinstance(nm, gtsam.noiseModel.Robust)
    np.testing.assert_allclose(nm.whiten(np.array([3.0])), [1.5 * np.sqrt(m.weight(1.5))], rtol=1e-12)


def test_gaussian_has_weight_one_and_a_plain_isotropic_model():
    g = ErrorModel()
    assert g.m_estimator() is None and g.weight_fn() is None
    np.testing.assert_array_equal(g.weight(X), np.ones_like(X))
    assert not isinstance(g.noise(2.0), gtsam.noiseModel.Robust)
    with pytest.raises(KeyError):
        ErrorModel("welsch")


def test_one_table_serves_params_robust_and_the_tdcp_slip_tests():
    from fgnlos.gnss import cycle_slip
    from fgnlos.graph import params, robust

    assert params.KERNELS is DEFAULT_THRESHOLDS
    assert robust.weight_fn is em.weight_fn and robust.m_estimator is em.m_estimator and robust.noise is em.noise
    assert ErrorModel("cauchy").threshold == 2.3849 == params.GraphParams(kernel="cauchy").threshold("cauchy")
    assert not hasattr(cycle_slip, "_weights") and not hasattr(cycle_slip, "_KERNEL_THRESHOLD")


def test_switchable_constraint_is_geman_mcclure_with_c_one_over_xi():
    sc = Switchable(xi=0.5)
    # the closed-form switch is the minimiser of s^2 x^2 + (1 - s)^2 phi over s in [0, 1]
    s = np.linspace(0.0, 1.0, 200001)
    for x in (0.0, 0.7, 2.0, 9.0):
        cost = s**2 * x**2 + (1 - s) ** 2 * sc.phi
        assert sc.switch(x) == pytest.approx(s[np.argmin(cost)], abs=1e-5)
        assert sc.cost(x) == pytest.approx(cost.min(), abs=1e-8)
    est = sc.m_estimator()
    np.testing.assert_allclose(sc.weight(X), [est.weight(float(x)) for x in X], rtol=1e-12)
    assert isinstance(est, gtsam.noiseModel.mEstimator.GemanMcClure)
    # GTSAM's GM loss is half the eliminated cost
    np.testing.assert_allclose([est.loss(float(x)) for x in X], 0.5 * sc.cost(X), rtol=1e-12)


def test_max_mixture_picks_the_component_of_larger_likelihood():
    # line of sight N(0, 3^2) weight 0.7, NLOS N(-25, 15^2) weight 0.3 (residual h(x) - z of a delayed pseudorange)
    mm = MaxMixture(weights=(0.7, 0.3), means_m=(0.0, -25.0), sigmas_m=(3.0, 15.0))
    r = np.linspace(-80, 30, 2201)
    like = np.stack([0.7 / 3.0 * np.exp(-0.5 * (r / 3.0) ** 2), 0.3 / 15.0 * np.exp(-0.5 * ((r + 25.0) / 15.0) ** 2)], axis=1)
    np.testing.assert_array_equal(mm.select(r), np.argmax(like, axis=1))
    assert mm.select(np.array([0.0]))[0] == 0 and mm.select(np.array([-30.0]))[0] == 1
    # chosen component's whitened residual, and the normalisation row (0 for the dominant-peak component)
    e = mm.error(np.array([1.5, -30.0]))
    np.testing.assert_allclose(e[0], [0.5, 0.0])
    np.testing.assert_allclose(e[1], [-5.0 / 15.0, np.sqrt(-2 * np.log((0.3 / 15) / (0.7 / 3)))])
    np.testing.assert_allclose(mm.weight(np.array([1.5, -30.0])), [1.0, (3.0 / 15.0) ** 2])
    nm, mean = mm.noise(-30.0)
    assert mean == -25.0 and nm.sigmas()[0] == pytest.approx(15.0)
    with pytest.raises(ValueError):
        MaxMixture((1.0,), (0.0, 1.0), (1.0,))
