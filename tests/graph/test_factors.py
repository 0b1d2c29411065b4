"""GTSAM 4.3 factor conventions the graph relies on, checked numerically."""

import gtsam
import numpy as np

from fgnlos.gnss.constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS as C
from fgnlos.gnss.geometry import geometric_range
from fgnlos.graph.sources import _linear

SAT = np.array([15e6, 10e6, 18e6])
SAT_VEL = np.array([1000.0, -2000.0, 500.0])
RX = np.array([-2.4e6, 5.38e6, 2.4e6])
UNIT = gtsam.noiseModel.Isotropic.Sigma(1, 1.0)


def test_pseudorange_factor_is_range_with_sagnac_plus_c_times_clock_seconds():
    f = gtsam.PseudorangeFactor(1, 2, 0.0, SAT, 0.0, UNIT)
    rng, _ = geometric_range(SAT, RX)
    assert abs(f.evaluateError(RX, 1e-3)[0] - (rng + C * 1e-3)) < 1e-6


def test_doppler_factor_sign_convention():
    # range rate = u.(v_s - v_r) + d/dt Sagnac + c*(b1 - b0)/dt - c*drift_sat = -lambda*D (RINEX sign)
    lam, dt, D = 0.19, 2.0, 1234.5
    f = gtsam.DopplerFactor(1, 2, 3, D, lam, SAT, SAT_VEL, RX, dt, 1e-9, UNIT)
    _, u = geometric_range(SAT, RX)
    v_rx = np.array([3.0, -4.0, 1.0])
    sag = OMEGA_EARTH_RADPS * (SAT_VEL[0] * RX[1] + SAT[0] * v_rx[1] - SAT_VEL[1] * RX[0] - SAT[1] * v_rx[0]) / C
    pred = u @ (SAT_VEL - v_rx) + sag + C * (2e-8 - 1e-8) / dt - C * 1e-9
    assert abs(f.measuredRangeRate() + lam * D) < 1e-9
    assert abs(f.evaluateError(v_rx, 1e-8, 2e-8)[0] - (pred + lam * D)) < 1e-7


def test_diagonal_sigmas_turns_clock_sigmas_into_constraints():
    # Why sources._linear uses Isotropic: 1 m of clock is 3.3e-9 s.
    assert gtsam.noiseModel.Diagonal.Sigmas(np.array([1.0 / C])).isConstrained()
    assert not gtsam.noiseModel.Isotropic.Sigma(1, 1.0 / C).isConstrained()


def test_linear_container_factor_is_exact_away_from_its_linearisation_point():
    X0, X1, V1 = gtsam.symbol("x", 0), gtsam.symbol("x", 1), gtsam.symbol("v", 1)
    I3 = np.eye(3)
    x0, x1, v1 = np.array([1.0, 2, 3]), np.array([5.0, 5, 5]), np.array([1.0, 1, 1])
    lin = gtsam.Values()
    for k, x in ((X0, x0), (X1, x1), (V1, v1)):
        lin.insert(k, x)
    f = _linear([(X0, -I3), (X1, I3), (V1, -2 * I3)], 0.1, lin, [x0, x1, v1])
    v = gtsam.Values()
    v.insert(X0, np.zeros(3))
    v.insert(X1, np.array([2.0, 2, 2]))
    v.insert(V1, np.array([1.0, 1, 1]))
    assert abs(f.error(v)) < 1e-12  # x1 - x0 - 2 v1 = 0
    v.update(V1, np.zeros(3))
    assert abs(f.error(v) - 0.5 * 3 * (2 / 0.1) ** 2) < 1e-9
