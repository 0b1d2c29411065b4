"""Graph estimators on simulated drives with known truth."""

import numpy as np
import pytest

from fgnlos.errors import ConfigError, InputError
from fgnlos.gnss.wls import solve_wls
from fgnlos.graph import run_graph, run_graph_detailed
from fgnlos.sim.synthetic_ranges import simulate_ranges

BIASES = [("G03", 10, 30, 50.0), ("C02", 45, 60, 30.0), ("G05", 70, 85, 80.0), ("C04", 95, 110, 20.0)]


def _err(sol, drive):
    return np.linalg.norm(sol.pos_ecef_m - drive.pos_ecef_m, axis=1)


@pytest.fixture(scope="module")
def biased():
    d = simulate_ranges(130, seed=3, biases=BIASES)  # straight 60 s, 90 deg turn over 20 s, straight
    d.table.ref_pos_ecef_m = solve_wls(d.table).pos_ecef_m.copy()
    return d


def test_snapshot_equals_wls_to_a_millimetre(biased):
    t = biased.table
    w = solve_wls(t)
    for init in (True, False):  # from the fix, and from the Earth's centre as WLS does without one
        tt = t if init else t.take(np.arange(len(t.epoch_idx)))
        if not init:
            tt.ref_pos_ecef_m = np.full_like(t.ref_pos_ecef_m, np.nan)
        s = run_graph(tt, "fgo_snapshot")
        assert s.solved.all()
        assert np.max(np.abs(s.pos_ecef_m - w.pos_ecef_m)) < 1e-4  # 0.1 mm, measured 1e-5
        for sys in ("G", "C"):
            assert np.max(np.abs(s.clock_m[sys] - w.clock_m[sys])) < 1e-4
        assert np.array_equal(s.n_used, w.n_used)
        assert np.allclose(s.hdop, w.hdop)


def test_robust_window_downweights_the_biased_rows_and_beats_snapshot(biased):
    t = biased.table
    snap = np.sqrt(np.mean(_err(run_graph(t, "fgo_snapshot"), biased) ** 2))
    gauss = run_graph_detailed(t, "fgo_window")
    assert gauss.solution.n_downweighted.sum() == 0
    biased_rows = t.truth.delay_m > 0
    for kernel, max_rms in (("huber", 2.5), ("cauchy", 2.0)):
        r = run_graph_detailed(t, f"fgo_window_{kernel}")
        err = _err(r.solution, biased)
        rms = np.sqrt(np.mean(err**2))
        # snapshot 13.7 m, huber 1.7 m, cauchy 1.3 m measured (seed 3)
        assert rms < max_rms and rms < 0.2 * snap, (kernel, rms, snap)
        low = r.row_weight < 0.5
        assert low[biased_rows].mean() > 0.95  # nearly every biased row is down-weighted
        assert (t.truth.delay_m[low] > 0).mean() > 0.6  # and most down-weighted rows are biased
        assert r.solution.n_downweighted.sum() == low.sum()
        assert np.array_equal(np.bincount(t.epoch_idx[low], minlength=t.n_epochs), r.solution.n_downweighted)


def test_window_and_batch_beat_snapshot_on_gaussian_noise():
    d = simulate_ranges(100, seed=5)
    snap = _err(run_graph(d.table, "fgo_snapshot"), d)
    win = run_graph_detailed(d.table, "fgo_window")
    bat = run_graph_detailed(d.table, "fgo_batch")
    rms = lambda e: np.sqrt(np.mean(e**2))
    assert rms(_err(win.solution, d)) < 0.6 * rms(snap)
    assert rms(_err(bat.solution, d)) < 0.6 * rms(snap)
    # velocity from Doppler + motion model: true speed 10 m/s
    assert np.nanmedian(np.linalg.norm(win.vel_ecef_mps - d.vel_ecef_mps, axis=1)) < 0.3
    assert np.nanmedian(np.abs(win.drift_sps - d.drift_sps)) * 299792458.0 < 0.3


def test_robust_batch_and_gnc(biased):
    for m in ("fgo_batch_huber", "fgo_batch_gnc"):
        r = run_graph_detailed(biased.table, m)
        assert np.sqrt(np.mean(_err(r.solution, biased) ** 2)) < 2.5
        assert (r.row_weight[biased.table.truth.delay_m > 0] < 0.5).mean() > 0.95


def test_clock_jump_is_absorbed():
    d = simulate_ranges(60, seed=2, clock_jump_epoch=30)
    for m in ("fgo_window", "fgo_batch"):
        s = run_graph(d.table, m)
        assert s.solved.all()
        assert _err(s, d).max() < 4.0
        assert abs(s.clock_m["G"][30] - s.clock_m["G"][29] - 299792458.0 * 1e-3) < 20.0


def test_gap_longer_than_lag_restarts_and_outage_is_bridged():
    times = 1_240_000_000.0 + np.concatenate([np.arange(40.0), 70.0 + np.arange(40.0)])
    d = simulate_ranges(times_s=times, seed=4)
    t = d.table
    out = (t.epoch_idx >= 20) & (t.epoch_idx <= 22)  # three epochs without usable satellites
    t.usable[out] = False
    s = run_graph(t, "fgo_window")
    assert s.solved.all()
    assert np.all(s.status[20:23] == "bridged: no usable satellites")  # solved, marked as bridged
    assert np.all(np.delete(s.status, [20, 21, 22]) == "")
    assert np.all(s.n_used[20:23] == 0)
    b = run_graph(t, "fgo_batch")
    assert b.solved.all() and np.all(b.status[20:23] == "bridged: no usable satellites")
    assert _err(s, d)[20:23].max() < 4.0  # bridged by the motion model
    assert _err(s, d)[40:].max() < 6.0  # restarted cleanly after the 31 s gap
    snap = run_graph(t, "fgo_snapshot")
    assert not snap.solved[20:23].any() and snap.status[20] == "no usable satellites"


def test_bad_rows_are_dropped_not_propagated():
    d = simulate_ranges(40, seed=6)
    t = d.table
    rows0 = np.nonzero(t.epoch_idx == 5)[0]
    t.pseudorange_m[rows0[0]] = np.nan
    t.sat_pos_ecef_m[rows0[1]] = np.nan  # invalid ephemeris left usable
    t.usable[rows0[2]] = False
    for m in ("fgo_snapshot", "fgo_window", "fgo_batch"):
        r = run_graph_detailed(t, m)
        assert r.solution.solved.all()
        assert r.solution.n_used[5] == len(rows0) - 3
        assert not r.row_used[rows0[:3]].any()
        assert np.all(np.isfinite(r.solution.pos_ecef_m))


def test_too_few_satellites_at_start_and_duplicate_times():
    d = simulate_ranges(30, seed=7)
    t = d.table
    t.usable[t.epoch_idx == 0] = False
    t.usable[(t.epoch_idx == 1) & (np.arange(len(t.epoch_idx)) % 15 > 2)] = False
    s = run_graph(t, "fgo_window")
    assert s.status[0] == "no usable satellites" and s.status[1].startswith("too few satellites")
    assert s.solved[2:].all()
    t.epoch_time_s[10] = t.epoch_time_s[9]
    with pytest.raises(InputError, match="epochs 9 and 10 have the same time"):
        run_graph(t, "fgo_window")
    assert run_graph(t, "fgo_snapshot").solved[2:].all()  # epochs are independent there
    with pytest.raises(ConfigError, match="graph.kernel"):
        run_graph(t, "fgo_window", {"kernel": "bisquare"})
