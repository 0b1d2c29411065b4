"""Noise models of the graph factors: the error models of :mod:`fgnlos.error_models`.

``m_estimator``, ``weight_fn`` and ``noise`` are that module's functions,
under the names the graph code uses; there is no second copy of any kernel
here. The thresholds are in sigmas (the m-estimators see residual / sigma).
"""

from __future__ import annotations

from fgnlos.error_models import m_estimator, noise, weight_fn

__all__ = ["m_estimator", "noise", "weight_fn"]
