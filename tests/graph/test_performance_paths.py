"""The speed and memory paths of the graph estimators (issues 9 and 10) give the same numbers as the direct ones."""

import gtsam
import numpy as np

from fgnlos.gnss.cycle_slip import SlipParams, detect_slips, group_median, range_jacobian
from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.wls import dops
from fgnlos.graph import run_graph, run_graph_detailed
from fgnlos.graph.engine import EpochRows
from fgnlos.graph.sources import LinearRows, linear_factor
from fgnlos.sim.synthetic_ranges import simulate_ranges
from fgnlos.graph.tdcp import TdcpSource, tdcp_clock_key
from fgnlos.graph.params import parse_method


def test_group_median_equals_numpy_median():
    rng = np.random.default_rng(0)
    keys = rng.integers(0, 7, 200)
    vals = rng.normal(size=200)
    inv, med = group_median(keys, vals)
    for k in np.unique(keys):
        assert np.all(med[inv[keys == k]] == np.median(vals[keys == k]))  # odd and even counts


def test_epoch_rows_match_the_table_for_sorted_and_shuffled_tables():
    t = simulate_ranges(20, seed=2).table
    valid = np.random.default_rng(1).random(len(t.epoch_idx)) > 0.2
    for shuffled, perm in ((False, np.arange(len(valid))), (True, np.random.default_rng(2).permutation(len(valid)))):
        tt = t.take(perm)
        v = valid[perm]
        lazy = EpochRows(tt.epoch_idx, v, tt.n_epochs)
        assert (lazy._order is not None) == shuffled
        for k, r in enumerate(tt.epoch_rows()):
            assert np.array_equal(lazy[k], r[v[r]])
        assert len(lazy) == tt.n_epochs


def test_eliminated_clock_change_equals_keeping_it_as_a_state():
    """delta eliminated inside linear_factor == delta solved as a variable (4-key factor, exact marginal)."""
    rng = np.random.default_rng(3)
    xk, xj, bk, bj, d = gtsam.symbol("x", 1), gtsam.symbol("x", 0), gtsam.symbol("G", 1), gtsam.symbol("G", 0), tdcp_clock_key("G", 1)
    m = 7
    Jk, Jj = rng.normal(size=(m, 3)), rng.normal(size=(m, 3))
    w = rng.uniform(5, 30, m)
    items = [
        LinearRows([(xk, Jk * w[:, None]), (xj, -Jj * w[:, None]), (d, w[:, None])], rng.normal(size=m) * w, 1.0),
        LinearRows([(d, np.ones((1, 1))), (bk, -3e8 * np.ones((1, 1))), (bj, 3e8 * np.ones((1, 1)))], np.zeros(1), 0.01),
        LinearRows([(xj, np.eye(3))], rng.normal(size=3), 2.0),  # priors so that the system is determined
        LinearRows([(bj, np.ones((1, 1)))], np.zeros(1), 1e-8),
        LinearRows([(bk, np.ones((1, 1)))], np.array([2e-9]), 1e-8),
    ]
    x0 = {xk: np.array([1.0, 2, 3]), xj: np.zeros(3), bk: 1e-9, bj: 0.0, d: 0.0}
    lin = gtsam.Values()
    lin.insert(xk, x0[xk])
    lin.insert(xj, x0[xj])
    lin.insert(bk, 1e-9)
    lin.insert(bj, 0.0)
    elim = linear_factor(items, lin, x0, [d]).linearize(lin)
    assert set(elim.keys()) == {xk, xj, bk, bj}  # four keys: what the wrapper cannot build directly
    full_lin = gtsam.Values(lin)
    full_lin.insert(d, np.zeros(1))
    full = linear_factor(items, full_lin, x0).linearize(full_lin)
    ge, gf = gtsam.GaussianFactorGraph(), gtsam.GaussianFactorGraph()
    ge.add(elim)
    gf.add(full)
    se, sf = ge.optimize(), gf.optimize()
    for key in (xk, xj):
        assert np.allclose(se.at(key), sf.at(key), atol=1e-9)
    assert abs(se.at(bk)[0] - sf.at(bk)[0]) * 3e8 < 1e-6


def test_tdcp_keys_match_gtsam_symbols_and_batched_slip_solve_matches_lstsq():
    sim = simulate_ranges(n_epochs=40, seed=1, sigma0_m=3.0, phase_sigma_m=0.002)
    t = sim.table
    wls = run_graph_detailed(t, "fgo_snapshot").solution
    src = TdcpSource(t, parse_method("fgo_window_tdcp"), ref_pos_ecef_m=wls.pos_ecef_m)
    g_start, _, g_sys, g_key = src._g
    ep = t.epoch_idx[src._rows[g_start]]
    assert all(int(k) == tdcp_clock_key(s, e) for k, s, e in zip(g_key, g_sys, ep))
    # pair (9, 10): the batched w-test LS equals a direct weighted least squares of eq. (1)
    pairs = detect_slips(t, SlipParams(), wls.pos_ecef_m)
    rk = np.nonzero((t.epoch_idx == 10) & pairs.valid)[0]
    rj = pairs.prev_row[rk]
    ref = wls.pos_ecef_m
    rng_k, los_k = geometric_range(t.sat_pos_ecef_m[rk], ref[10])
    rng_j, _ = geometric_range(t.sat_pos_ecef_m[rj], ref[9])
    sys = t.system[rk]
    A = np.c_[range_jacobian(t.sat_pos_ecef_m[rk], los_k), sys == "C", sys == "G"].astype(float)
    sw = 1.0 / pairs.sigma_m[rk]
    sol = np.linalg.lstsq(A * sw[:, None], (pairs.y_m[rk] - (rng_k - rng_j)) * sw, rcond=None)[0]
    assert np.allclose(pairs.dpos_ecef_m[10], ref[10] - ref[9] + sol[:3], atol=1e-6)
    assert abs(pairs.dclock_m["G"][10] - sol[4]) < 1e-6 and abs(pairs.dclock_m["C"][10] - sol[3]) < 1e-6


def test_chunked_dops_and_lean_output_give_the_detailed_solution():
    d = simulate_ranges(600, seed=4)
    t = d.table
    lean = run_graph(t, "fgo_window_huber")
    full = run_graph_detailed(t, "fgo_window_huber")
    assert full.row_weight is not None and full.vel_ecef_mps.shape == (600, 3)
    for f in ("pos_ecef_m", "hdop", "pdop", "n_used", "n_downweighted"):
        assert np.array_equal(getattr(lean, f), getattr(full.solution, f), equal_nan=True), f
    # the DOPs computed in chunks of 256 epochs equal one call over the whole drive
    h, p, _ = dops(t.epoch_idx, t.n_epochs, t.system, t.sat_pos_ecef_m, lean.pos_ecef_m, full.row_used, ["C", "G"])
    assert np.allclose(lean.hdop, h, rtol=1e-12) and np.allclose(lean.pdop, p, rtol=1e-12)
    assert 0.5 < np.median(lean.hdop) < 3.0


def test_triangularised_linear_factor_keeps_the_whole_least_squares_error():
    """linear_factor's one QR reduction (EliminateQR) == the stacked rows: same error everywhere, constant included."""
    rng = np.random.default_rng(4)
    xk, xj, vk, bk, bj, d = (gtsam.symbol("x", 1), gtsam.symbol("x", 0), gtsam.symbol("v", 1), gtsam.symbol("G", 1),
                             gtsam.symbol("G", 0), tdcp_clock_key("G", 1))
    m = 9
    items = [
        LinearRows([(xj, -np.eye(3)), (xk, np.eye(3)), (vk, -np.eye(3))], rng.normal(size=3), 0.55),
        LinearRows([(vk, rng.normal(size=(m, 3))), (bj, np.full((m, 1), -3e8)), (bk, np.full((m, 1), 3e8))], rng.normal(size=m), 0.5),
        LinearRows([(xk, rng.normal(size=(m, 3))), (xj, rng.normal(size=(m, 3))), (d, rng.uniform(5, 30, (m, 1)))], rng.normal(size=m), 1.0),
        LinearRows([(d, np.ones((1, 1))), (bk, -3e8 * np.ones((1, 1))), (bj, 3e8 * np.ones((1, 1)))], np.zeros(1), 0.01),
    ]
    x0 = {xk: np.array([-2.4e6, 5.4e6, 2.4e6]), xj: np.array([-2.4e6, 5.4e6, 2.4e6]) - 1.0, vk: np.array([1.0, 2.0, 0.0]),
          bk: 1e-4, bj: 1e-4 - 2e-9, d: 0.0}
    lin = gtsam.Values()
    for key in (xk, xj, vk):
        lin.insert(key, x0[key])
    lin.insert(bk, c=x0[bk])
    lin.insert(bj, c=x0[bj])
    got = linear_factor(items, lin, x0, [d]).linearize(lin)
    # the reference: every row kept (no triangularisation), delta eliminated the same way
    stacked = gtsam.GaussianFactorGraph()
    for it in items:
        b = it.rhs - sum(A @ np.atleast_1d(x0[key]) for key, A in it.blocks)
        args = []
        for key, A in it.blocks:
            args += (key, A / it.sigma)
        stacked.add(gtsam.JacobianFactor(*args, b / it.sigma, gtsam.noiseModel.Unit.Create(len(b))))
    order = gtsam.Ordering()
    order.push_back(d)
    want = stacked.eliminatePartialSequential(order, gtsam.EliminateQR)[1]
    n_cols = 3 + 3 + 3 + 1 + 1
    assert got.rows() <= n_cols + 1 < 2 * m + 4  # 22 rows reduced to at most 12
    for _ in range(5):
        dx = gtsam.VectorValues()
        for key, dim, scale in ((xk, 3, 5.0), (xj, 3, 5.0), (vk, 3, 1.0), (bk, 1, 1e-8), (bj, 1, 1e-8)):
            dx.insert(key, rng.normal(size=dim) * scale)
        e_want = want.error(dx)  # includes the constant ||r||^2 / 2 of the least-squares fit
        assert e_want > 1.0
        assert abs(got.error(dx) - e_want) < 1e-9 * e_want


def test_window_per_key_estimate_equals_the_full_estimate():
    from fgnlos.graph.engine import read_state
    from fgnlos.graph.estimators import _estimate_state, _new_smoother
    from fgnlos.graph.sources import clock_key, drift_key, pos_key, vel_key, EpochKeys

    p = parse_method("fgo_window_cauchy")
    sm = _new_smoother(p)
    keys = EpochKeys(0, pos_key(0), vel_key(0), drift_key(0), {"G": clock_key("G", 0)})
    g, v = gtsam.NonlinearFactorGraph(), gtsam.Values()
    v.insert(keys.x, np.array([1.0, 2.0, 3.0]))
    v.insert(keys.v, np.array([0.5, 0.0, 0.0]))
    v.insert(keys.d, np.array([1e-9]))
    v.insert(keys.clocks["G"], c=1e-4)
    g.add(gtsam.PriorFactorPoint3(keys.x, np.array([1.5, 2.0, 2.0]), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
    g.add(gtsam.PriorFactorPoint3(keys.v, np.array([0.7, 0.1, 0.0]), gtsam.noiseModel.Isotropic.Sigma(3, 1.0)))
    g.add(gtsam.PriorFactorVector(keys.d, np.array([3e-9]), gtsam.noiseModel.Isotropic.Sigma(1, 1e-9)))
    g.add(gtsam.PriorFactorDouble(keys.clocks["G"], 2e-4, gtsam.noiseModel.Isotropic.Sigma(1, 1e-5)))
    sm.update(g, v, {k: 0.0 for k in (keys.x, keys.v, keys.d, keys.clocks["G"])})
    a, b = _estimate_state(sm, keys), read_state(sm.calculateEstimate(), keys)
    assert np.array_equal(a.pos, b.pos) and np.array_equal(a.vel, b.vel) and a.drift == b.drift and a.clocks == b.clocks
    assert abs(a.pos[0] - 1.5) < 1e-9 and abs(a.clocks["G"] - 2e-4) < 1e-12  # the priors' values (one update, linear)
