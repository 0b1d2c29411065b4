"""Factors, one module per factor kind, below the estimators; each takes any error model of
:mod:`fgnlos.error_models` (Gaussian, Huber, Cauchy, Geman-McClure, DCS, Tukey, switchable, max-mixture),
which sits apart from them, as libRSF's error models sit apart from its factors.

* :mod:`~fgnlos.factors.base`: the factor-source protocol, stacked linear rows, per-row diagnostics;
* :mod:`~fgnlos.factors.pseudorange`, :mod:`~fgnlos.factors.doppler`, :mod:`~fgnlos.factors.motion`
  (motion and clock models), :mod:`~fgnlos.factors.tdcp`, :mod:`~fgnlos.factors.nlos` (mirrored satellites),
  :mod:`~fgnlos.factors.odometry`, :mod:`~fgnlos.factors.imu`, :mod:`~fgnlos.factors.height`.

They import the measurements (:mod:`fgnlos.gnss`) and the ground floor only, never an estimator
(tests/test_imports.py); GTSAM is imported only when a factor is built.
"""
