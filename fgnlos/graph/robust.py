"""Noise models of the graph factors: the error models of :mod:`fgnlos.factors.error_models`.

``m_estimator``, ``weight_fn`` and ``noise`` are that module's, under the
names the graph code uses; there is no second copy of any kernel here.
"""

from __future__ import annotations

from fgnlos.factors.error_models import ErrorModel, m_estimator, weight_fn

__all__ = ["m_estimator", "noise", "weight_fn"]


def noise(sigma: float, estimator=None):
    """1-D noise model of standard deviation ``sigma``; robust when ``estimator`` (an m-estimator) is given.

    The m-estimator sees the whitened residual (residual / sigma), so the
    thresholds are in sigmas.
    """
    return ErrorModel().noise(sigma, estimator)
