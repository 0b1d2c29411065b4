"""Noise models: Gaussian per measurement sigma, optionally wrapped in a GTSAM m-estimator."""

from __future__ import annotations

import gtsam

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
