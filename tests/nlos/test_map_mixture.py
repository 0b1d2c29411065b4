"""The LOS/NLOS max-mixture of the map methods and its helpers."""

from __future__ import annotations

import math

import numpy as np

from fgnlos.nlos.map_methods import MapNlosParams, _median_of_los, mixture_nlos, ndtr


def test_mixture_decisions_follow_prior_and_residual_sign():
    p = MapNlosParams()  # s = sqrt(sigma^2 + 5^2): a 3 m sigma gives s = 5.8 m
    frac = np.array([0.5, 0.95, 0.95, 0.0, 0.95, 0.5])
    res = np.array([0.0, 2.0, 40.0, 40.0, -25.0, 12.0])
    sigma = np.full(6, 3.0)
    # no residual: LOS even when half blocked; a small residual when blocked almost everywhere: NLOS;
    # a 40 m residual is NLOS whatever the map says (the prior never leaves [0.05, 0.95]);
    # a negative residual is never NLOS (delays are positive); 12 m at prior 0.5: NLOS (2 s out)
    assert mixture_nlos(frac, res, sigma, p).tolist() == [False, True, True, True, False, True]


def test_normal_cdf_and_median_of_los():
    x = np.linspace(-8, 8, 801)
    ref = np.array([0.5 * (1 + math.erf(v / math.sqrt(2))) for v in x])
    assert np.abs(ndtr(x) - ref).max() < 2e-7
    r = np.array([[1.0, 2.0, 3.0, 4.0], [5.0, 1.0, 9.0, 2.0], [7.0, 1.0, 3.0, 50.0]])
    b = np.array([[False, True, False, False], [True, True, True, True], [False, False, False, True]])
    assert _median_of_los(r, b).tolist() == [3.0, 3.5, 3.0]
