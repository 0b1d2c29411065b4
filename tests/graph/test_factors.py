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


def test_vectorised_doppler_rows_equal_gtsam_doppler_factor():
    # sources.doppler_rows hand-writes DopplerFactor's (linear) model for many rows at once.
    from fgnlos.graph.sources import doppler_rows

    rng = np.random.default_rng(0)
    sats = SAT + rng.normal(0, 3e6, (5, 3))
    vels = SAT_VEL + rng.normal(0, 800, (5, 3))
    lam_d = rng.normal(0, 800, 5)  # lambda * D [m/s]
    drift = rng.normal(0, 1e-9, 5)
    dt = 1.5
    A_v, a, rhs = doppler_rows(sats, vels, RX, lam_d, drift, dt)
    for v_rx, b0, b1 in ((np.array([3.0, -4.0, 1.0]), 1e-4, 1e-4 + 3e-8), (np.array([-12.0, 0.5, 7.0]), -2e-3, -2e-3 - 1e-7)):
        for i in range(5):
            f = gtsam.DopplerFactor(1, 2, 3, lam_d[i] / 0.19, 0.19, sats[i], vels[i], RX, dt, drift[i], UNIT)
            lin = A_v[i] @ v_rx + a[i] * (b1 - b0) - rhs[i]
            assert abs(f.evaluateError(v_rx, b0, b1)[0] - lin) < 1e-6  # m/s, residual sizes ~1e3
    assert np.allclose(a, C / dt)


def test_linear_factor_stacks_models_with_clock_sized_sigmas():
    # Several LinearRows in one factor, one with a 1 m clock sigma in seconds (3.3e-9 s): error = sum of the parts.
    from fgnlos.graph.sources import LinearRows, linear_factor

    B0, B1, D1 = gtsam.symbol("G", 0), gtsam.symbol("G", 1), gtsam.symbol("d", 1)
    one = np.ones((1, 1))
    lin = gtsam.Values()
    lin.insert(B0, 1e-4)
    lin.insert(B1, 2e-4)
    lin.insert(D1, np.array([5e-5]))
    x0 = {B0: 1e-4, B1: 2e-4, D1: 5e-5}
    s_clk = 1.0 / C
    items = [LinearRows([(B0, -one), (B1, one), (D1, -2 * one)], np.zeros(1), s_clk), LinearRows([(D1, one)], np.array([4e-5]), 1e-6)]
    f = linear_factor(items, lin, x0)
    v = gtsam.Values()
    v.insert(B0, 1e-4)
    v.insert(B1, 1e-4 + 2 * 4e-5 + 3.0 / C)  # clock 3 m off the model
    v.insert(D1, np.array([4e-5]))
    assert abs(f.error(v) - 0.5 * 3.0**2) < 1e-6


def test_closed_form_kernel_weights_equal_gtsam_mestimators():
    import pytest

    from fgnlos.graph.robust import m_estimator, weight_fn

    x = np.array([-80.0, -7.3, -3.0, -1.2, -0.3, 0.0, 0.4, 1.0, 1.345, 2.5, 3.0, 4.685, 6.0, 1e3])
    for kernel in ("huber", "cauchy", "gemanmcclure", "dcs", "tukey"):
        for thr in (1.0, 1.345, 2.5, 4.685):
            est = m_estimator(kernel, thr)
            want = np.array([est.weight(float(v)) for v in x])
            np.testing.assert_allclose(weight_fn(kernel, thr)(x), want, rtol=1e-12, atol=1e-15, err_msg=kernel)
    assert weight_fn("none", None) is None
    assert weight_fn("cauchy", 2.0)(np.array([2.0]))[0] == pytest.approx(0.5)  # w = k^2 / (k^2 + x^2)
    with pytest.raises(KeyError):
        weight_fn("welsch", 1.0)


def test_recorded_weights_equal_gtsam_at_the_final_estimate():
    # Output.record computes the PseudorangeSource rows' weights with numpy: they must equal
    # the factor's own unwhitenedError -> mEstimator.weight at the reported values.
    import fgnlos.graph.engine as engine
    from fgnlos.graph.estimators import run_graph_detailed
    from fgnlos.sim.synthetic_ranges import simulate_ranges

    from fgnlos.graph.robust import m_estimator

    sim = simulate_ranges(n_epochs=40, seed=5, sigma0_m=3.0)
    est = m_estimator("cauchy", 0.5)
    checked = []
    orig = engine.Output.record

    def spy(self, ctx, state, values=None, weights=None):
        orig(self, ctx, state, values, weights)
        if values is engine.FINAL_STATE:  # the window smoother's per-key estimate: the same state as a gtsam.Values
            values = gtsam.Values()
            values.insertPoint3(ctx.keys.x, state.pos)
            for s, key in ctx.keys.clocks.items():
                values.insert(key, c=float(state.clocks[s]))
        plain = [g for g in ctx.diagnostics if g.source == "pseudorange"]
        if values is not None and plain and len(checked) < 400:
            g = plain[0]
            for row, i, sigma in zip(g.rows, g.index, g.sigma_m):
                r = float(ctx.graph.at(int(i)).unwhitenedError(values)[0]) / sigma
                checked.append((self.row_weight[row], est.weight(r), r))

    engine.Output.record = spy
    try:
        res = run_graph_detailed(sim.table, "fgo_window_cauchy", {"thresholds": {"cauchy": 0.5}})
    finally:
        engine.Output.record = orig
    got, want, r = np.array(checked).T
    assert len(got) >= 300 and np.min(want) < 0.5 < np.max(want)  # a threshold low enough for weights on both sides of 0.5
    np.testing.assert_allclose(got, want, rtol=1e-9, atol=1e-12)
    used = res.row_used
    assert res.solution.n_downweighted.sum() == np.count_nonzero(res.row_weight[used] < 0.5)
    assert np.all(res.doppler_weight[np.isfinite(res.doppler_weight)] == 1.0)  # Gaussian Doppler rows
