"""The speed and memory paths of the graph estimators (issues 9 and 10) give the same numbers as the direct ones."""

import gtsam
import numpy as np

from fgnlos.gnss.cycle_slip import SlipParams, detect_slips, group_median, range_jacobian
from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.wls import dops
from fgnlos.graph import run_graph, run_graph_detailed
from fgnlos.graph.engine import EpochRows
from fgnlos.graph.sources import LinearRows, linear_factor
from fgnlos.graph.synthetic import simulate_drive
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
    t = simulate_drive(20, seed=2).table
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
    sim = simulate_drive(n_epochs=40, seed=1, sigma0_m=3.0, phase_sigma_m=0.002)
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
    d = simulate_drive(600, seed=4)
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
