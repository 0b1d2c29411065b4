"""The estimators' own covariances against a simulated drive whose noise is known.

simulate_ranges draws every pseudorange with exactly its ``sigma_m`` (Gaussian,
no bias), so the WLS covariance ``(H^T W H)^-1`` is the true error covariance:
the horizontal NEES is chi-square with 2 degrees of freedom (mean 2), the 3D
NEES chi-square 3 (mean 3), and 95% of the errors lie in the 95% ellipse.
About 2 s.
"""

import numpy as np
import pytest

from fgnlos.evaluation.metrics import CHI2_2_95, ErrorSeries, consistency_stats, horizontal_nees
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.gnss.wls import solve_wls
from fgnlos.graph import run_graph
from fgnlos.sim.synthetic_ranges import simulate_ranges

N_EPOCHS = 600


@pytest.fixture(scope="module")
def sim():
    d = simulate_ranges(N_EPOCHS, seed=3, n_sats=(9, 8))
    w = solve_wls(d.table)
    d.table.ref_pos_ecef_m = w.pos_ecef_m.copy()
    return d, w


def _enu_error(sol, truth_ecef):
    e = sol.pos_ecef_m - truth_ecef
    lat, lon, _ = ecef_to_geodetic_rad(truth_ecef)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    return np.stack([-so * e[:, 0] + co * e[:, 1], -sl * co * e[:, 0] - sl * so * e[:, 1] + cl * e[:, 2],
                     cl * co * e[:, 0] + cl * so * e[:, 1] + sl * e[:, 2]], axis=1)


def _series(sol, d):
    enu = _enu_error(sol, d.pos_ecef_m)
    return ErrorSeries(np.arange(len(enu)), enu, np.hypot(enu[:, 0], enu[:, 1]), np.linalg.norm(enu, axis=1), sol.cov_enu_m2)


def test_gaussian_wls_nees_equals_the_dimension(sim):
    # Mean of N chi2(k) draws: k +- sqrt(2k/N) (0.082 for k=2, 0.10 for k=3 at N=600); the
    # tolerances are 3 of those. Measured (seed 3): horizontal 1.950, 3D 2.967, in ellipse 0.952.
    d, w = sim
    assert w.solved.all()
    s = _series(w, d)
    q2 = horizontal_nees(s)
    q3 = np.einsum("ki,kij,kj->k", s.enu_m, np.linalg.inv(w.cov_enu_m2), s.enu_m)
    assert abs(np.mean(q2) - 2.0) < 3 * np.sqrt(4 / N_EPOCHS)
    assert abs(np.mean(q3) - 3.0) < 3 * np.sqrt(6 / N_EPOCHS)
    # share inside the 95% ellipse: binomial, sd sqrt(0.95*0.05/600) = 0.009
    st = consistency_stats(s)
    assert abs(st["h_in_95_ellipse"] - 0.95) < 0.027
    assert st["nees_mean"] == pytest.approx(np.mean(q2), abs=1e-4)
    # a covariance 4x too small (sigma halved) is caught: NEES x4
    small = ErrorSeries(s.truth_idx, s.enu_m, s.err_h_m, s.err_3d_m, s.cov_enu_m2 / 4)
    assert consistency_stats(small)["nees_mean"] > 7.0


def test_snapshot_graph_marginal_equals_the_wls_covariance(sim):
    # same rows, same weights: GTSAM's Marginals of the snapshot graph is (H^T W H)^-1 (clocks in s there)
    d, w = sim
    s = run_graph(d.table, "fgo_snapshot", init=w)
    np.testing.assert_allclose(s.cov_enu_m2, w.cov_enu_m2, rtol=1e-4, atol=1e-6)
    assert np.all(s.sigma_enu_m[:, 2] > s.sigma_enu_m[:, :2].max(axis=1) * 0.5)  # up is the weak axis in this sky


def test_window_and_batch_marginals_are_tighter_than_snapshot_and_not_overconfident(sim):
    # The motion model adds information: the smoothed covariances are smaller than the snapshot's, and with
    # the generous process noise (3 m/s^2) they stay conservative on this drive (measured NEES 1.43, 1.43).
    d, w = sim
    for m in ("fgo_window", "fgo_batch"):
        s = run_graph(d.table, m, init=w)
        assert np.all(np.isfinite(s.cov_enu_m2))
        tr = np.trace(s.cov_enu_m2, axis1=1, axis2=2)
        assert np.median(tr / np.trace(w.cov_enu_m2, axis1=1, axis2=2)) < 0.3, m  # measured 0.244 (both)
        nees = np.mean(horizontal_nees(_series(s, d)))
        assert 1.0 < nees < 2.3, (m, nees)
    assert CHI2_2_95 == pytest.approx(5.991, abs=1e-3)


def test_robust_marginal_uses_the_effective_sigmas_of_the_robust_weights():
    # GTSAM linearises a robust factor with sqrt(w) at the estimate: the snapshot graph's Cauchy marginal is
    # (H^T W H)^-1 with W = w / sigma^2, so a down-weighted outlier widens the covariance instead of
    # leaving the Gaussian one. Biases make some rows outliers; a low threshold gives weights well below 1.
    from fgnlos.gnss.wls import enu_covariance
    from fgnlos.graph import run_graph_detailed

    d = simulate_ranges(60, seed=5, n_sats=(9, 8), biases=[("G03", 0, 60, 40.0), ("C02", 0, 60, 25.0)])
    t = d.table
    w = solve_wls(t)
    r = run_graph_detailed(t, "fgo_snapshot_cauchy", {"thresholds": {"cauchy": 1.0}}, init=w)
    s = r.solution
    assert np.nanmin(r.row_weight) < 0.1
    eff = t.sigma_m / np.sqrt(r.row_weight)
    want = enu_covariance(t.epoch_idx, t.n_epochs, t.system, t.sat_pos_ecef_m, s.pos_ecef_m, r.row_used, sorted(set(t.system.tolist())), eff)
    np.testing.assert_allclose(s.cov_enu_m2, want, rtol=1e-3, atol=1e-6)
    gauss = enu_covariance(t.epoch_idx, t.n_epochs, t.system, t.sat_pos_ecef_m, s.pos_ecef_m, r.row_used, sorted(set(t.system.tolist())), t.sigma_m)
    ratio = np.trace(s.cov_enu_m2, axis1=1, axis2=2) / np.trace(gauss, axis1=1, axis2=2)
    assert np.all(ratio > 1.1) and np.median(ratio) > 1.3, (ratio.min(), np.median(ratio))  # measured min 1.20, median 1.40


def test_batch_fixed_lag_smoother_reports_the_same_covariance_as_isam2(sim):
    # the two smoothers solve the same window; their marginals of the reported key agree (both exact
    # for this nearly linear problem), so the covariance does not depend on the smoother choice
    d, w = sim
    sub = simulate_ranges(80, seed=3, n_sats=(9, 8))
    a = run_graph(sub.table, "fgo_window", {"smoother": "incremental"})
    b = run_graph(sub.table, "fgo_window", {"smoother": "batch"})
    assert np.all(np.isfinite(b.cov_enu_m2))
    np.testing.assert_allclose(b.cov_enu_m2, a.cov_enu_m2, rtol=1e-3, atol=1e-4)


def test_gnc_marginals_scale_each_factor_by_its_weight(sim):
    # a GNC weight w on a Gaussian factor is the factor with sigma / sqrt(w); weight 0 removes it
    import gtsam

    from fgnlos.graph.engine import Builder, State, prepare
    from fgnlos.graph.estimators import _batch_marginals, lm_params
    from fgnlos.graph.params import resolve_params

    d, w = sim
    t = d.table
    p = resolve_params("fgo_snapshot", None)
    ctx, _ = Builder(prepare(t, p, w), p).epoch(7, State(w.pos_ecef_m[7], {}))
    res = gtsam.LevenbergMarquardtOptimizer(ctx.graph, ctx.values, lm_params()).optimize()
    n = ctx.graph.size()
    x = ctx.keys.x
    full = gtsam.Marginals(ctx.graph, res).marginalCovariance(x)
    np.testing.assert_allclose(_batch_marginals(ctx.graph, res, np.ones(n)).marginalCovariance(x), full, rtol=1e-9)
    weights = np.ones(n)
    weights[0], weights[1] = 0.25, 0.0
    want = gtsam.NonlinearFactorGraph()
    (g,) = ctx.diagnostics  # the snapshot's pseudorange rows
    for r, index, sigma in zip(g.rows.tolist(), g.index.tolist(), g.sigma_m.tolist()):
        if index == 1:
            continue
        s = sigma / (0.5 if index == 0 else 1.0)
        want.add(gtsam.PseudorangeFactor(x, ctx.keys.clocks[t.sat[r][0]], float(t.pseudorange_m[r]), t.sat_pos_ecef_m[r], 0.0,
                                         gtsam.noiseModel.Isotropic.Sigma(1, s)))
    got = _batch_marginals(ctx.graph, res, weights).marginalCovariance(x)
    np.testing.assert_allclose(got, gtsam.Marginals(want, res).marginalCovariance(x), rtol=1e-6)
    assert np.trace(got) > np.trace(full) * 1.01
