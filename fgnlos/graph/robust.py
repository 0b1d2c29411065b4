"""Noise models: Gaussian per measurement sigma, optionally wrapped in a GTSAM m-estimator."""

from __future__ import annotations

import gtsam
import numpy as np

_M = gtsam.noiseModel.mEstimator
_FACTORY = {
    "huber": _M.Huber.Create,
    "cauchy": _M.Cauchy.Create,
    "gemanmcclure": _M.GemanMcClure.Create,
    "dcs": _M.DCS.Create,
    "tukey": _M.Tukey.Create,
}


def m_estimator(kernel: str, threshold: float | None):
    """GTSAM m-estimator for ``kernel`` (None for 'none'); threshold in sigmas."""
    if kernel == "none":
        return None
    return _FACTORY[kernel](float(threshold))


def noise(sigma: float, estimator=None):
    """1-D noise model of standard deviation ``sigma``; robust when ``estimator`` is given.

    The m-estimator sees the whitened residual (residual / sigma), so the
    thresholds are in sigmas.
    """
    base = gtsam.noiseModel.Isotropic.Sigma(1, float(sigma))
    if estimator is None:
        return base
    return gtsam.noiseModel.Robust.Create(estimator, base)


def weight_fn(kernel: str, threshold: float | None):
    """Vectorised weight ``w(x)`` of ``m_estimator(kernel, threshold)``, x the whitened residual [sigmas].

    Hand-written (the closed forms of GTSAM 4.3's ``mEstimator::weight``,
    checked against it in tests/graph/test_factors.py) because the wrapper
    takes one residual per call: two GTSAM calls per row (residual, then
    weight) cost 3 us a row at every reported epoch. None for 'none'
    (Gaussian: weight 1).
    """
    if kernel == "none":
        return None
    k = float(threshold)
    k2 = k * k
    if kernel == "huber":
        return lambda x: np.minimum(1.0, k / np.maximum(np.abs(x), 1e-300))
    if kernel == "cauchy":
        return lambda x: k2 / (k2 + x * x)
    if kernel == "gemanmcclure":
        return lambda x: (k2 * k2) / (k2 + x * x) ** 2
    if kernel == "dcs":  # GTSAM's DCS compares x^2 with c itself (not c^2)
        return lambda x: np.where(x * x > k, (2.0 * k / (k + x * x)) ** 2, 1.0)
    if kernel == "tukey":
        return lambda x: np.where(np.abs(x) <= k, (1.0 - x * x / k2) ** 2, 0.0)
    raise KeyError(kernel)
