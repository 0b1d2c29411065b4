"""Speed of the graph estimators: the real TST drive against a bare native GTSAM loop, and a simulated drive.

Part 1 (real UrbanNav TST 2019-04-28 drive, 485 epochs, GPS+BeiDou, needs
../shared/data): ``fgo_window_cauchy`` per epoch against a bare fixed-lag
loop written directly on GTSAM in this process: one
``IncrementalFixedLagSmoother`` (the same iSAM2 settings and lag), per epoch
one native ``PseudorangeFactor`` per usable row with the same Cauchy
noise model, a ``BetweenFactorPoint3`` on the position and a
``BetweenFactorDouble`` per clock to the previous epoch, initial values at
the WLS fix, one ``update`` and one estimate read. It is the floor: no
Doppler/velocity/drift states, no per-row weights, no covariances, no
outputs. Printed: ms/epoch of both, their ratio, and fgo_window_cauchy with
its per-epoch marginal covariance switched off (what the covariance costs).

Part 2 (simulated 1,760-epoch drive): epochs/s of the graph methods, their
ratio to the vectorised WLS run in the same process, and the 3D RMS error
against the simulated truth (the accuracy column: a speed change must not
move it).

Times are process CPU seconds (``time.process_time``, one core), medians of
``--repeat`` runs; on the shared machine absolute numbers drift with the
load, so quote the ratios of one run.
Run: .venv/bin/python benchmarks/bench_graph.py [--repeat N] [--skip-real] [--skip-sim]
"""

from __future__ import annotations

import argparse
import time

import gtsam
import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.wls import solve_wls
from fgnlos.graph import estimators, run_graph
from fgnlos.graph.engine import prepare
from fgnlos.graph.params import resolve_params
from fgnlos.sim.synthetic_ranges import simulate_ranges


def _median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return float(np.median(ts)), out


def bare_fixed_lag(table, wls, method: str, params: dict):
    """The bare native loop of the module docstring; returns (E,3) positions (NaN where none)."""
    p = resolve_params(method, params)
    prep = prepare(table, p, wls)
    isam = gtsam.ISAM2Params()
    isam.setRelinearizeThreshold(0.01)
    isam.relinearizeSkip = 10
    isam.findUnusedFactorSlots = True
    sm = gtsam.IncrementalFixedLagSmoother(p.lag_s, isam)
    est = gtsam.noiseModel.mEstimator.Cauchy.Create(p.threshold(p.kernel))
    c = SPEED_OF_LIGHT_MPS
    sats = table.sat_pos_ecef_m
    systems = sorted(set(table.sat.astype("<U1").tolist()))
    E = table.n_epochs
    pos = np.full((E, 3), np.nan)
    prev_k, prev_clk = None, {}
    for k in range(E):
        rows = prep.rows[k]
        if len(rows) < 3 + len(systems) or not np.all(np.isfinite(prep.init_pos[k])):
            continue
        g, v, st = gtsam.NonlinearFactorGraph(), gtsam.Values(), {}
        x = gtsam.symbol("x", k)
        v.insertPoint3(x, prep.init_pos[k])
        st[x] = float(prep.t_s[k])
        sys_rows = table.sat[rows].astype("<U1")
        clk = {}
        for s in systems:
            key = gtsam.symbol(s.lower(), k)
            clk[s] = key
            res = prep.pr_m[rows[sys_rows == s]] - np.linalg.norm(sats[rows[sys_rows == s]] - prep.init_pos[k], axis=1)
            v.insert(key, c=float(np.median(res) / c) if len(res) else 0.0)
            st[key] = float(prep.t_s[k])
        for r, s in zip(rows.tolist(), sys_rows.tolist()):
            nm = gtsam.noiseModel.Robust.Create(est, gtsam.noiseModel.Isotropic.Sigma(1, float(table.sigma_m[r])))
            g.add(gtsam.PseudorangeFactor(x, clk[s], float(prep.pr_m[r]), sats[r], 0.0, nm))
        if prev_k is None:
            g.add(gtsam.PriorFactorPoint3(x, prep.init_pos[k], gtsam.noiseModel.Isotropic.Sigma(3, 100.0)))
        else:
            dt = float(prep.t_s[k] - prep.t_s[prev_k])
            g.add(gtsam.BetweenFactorPoint3(gtsam.symbol("x", prev_k), x, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, p.rw_sigma_mps * dt)))
            for s in systems:
                # clock random walk [s]: bias plus the drift over dt, as one loose tie
                g.add(gtsam.BetweenFactorDouble(prev_clk[s], clk[s], 0.0, gtsam.noiseModel.Isotropic.Sigma(1, 300.0 * dt / c)))
        sm.update(g, v, st)
        pos[k] = sm.calculateEstimatePoint3(x)
        prev_k, prev_clk = k, clk
    return pos


def real_drive(repeat: int) -> None:
    from fgnlos.config import load_config
    from fgnlos.datasets import TST_2019, shared_data_dir
    from fgnlos.pipeline import load_rinex_drive

    if not shared_data_dir().joinpath(TST_2019).exists():
        print(f"real drive: {shared_data_dir() / TST_2019} missing, skipped")
        return
    _, _, table, wls, _ = load_rinex_drive(load_config("configs/urbannav_tst_20190428.yaml"))
    E = table.n_epochs
    over = {"lag_s": 10.0}
    n_per = np.bincount(table.epoch_idx[table.usable], minlength=E)
    print(f"real TST drive: {E} epochs, usable satellites per epoch median {np.median(n_per):.0f}, lag {over['lag_s']:g} s")
    t_bare, pos_bare = _median_time(lambda: bare_fixed_lag(table, wls, "fgo_window_cauchy", over), repeat)
    rows = [("bare native IncrementalFixedLagSmoother loop", t_bare)]
    for m in ("fgo_window_cauchy", "fgo_window_tdcp_cauchy"):
        dt, _ = _median_time(lambda: run_graph(table, m, over, init=wls), repeat)
        rows.append((m, dt))
    orig = estimators._marginal
    estimators._marginal = lambda make, key: None  # covariance off: what the per-epoch marginal costs
    try:
        dt, _ = _median_time(lambda: run_graph(table, "fgo_window_cauchy", over, init=wls), repeat)
    finally:
        estimators._marginal = orig
    rows.append(("fgo_window_cauchy without covariance", dt))
    print(f"{'loop':48s} {'ms/epoch':>9s} {'x bare':>7s}")
    for name, dt in rows:
        print(f"{name:48s} {dt / E * 1e3:9.3f} {dt / t_bare:7.2f}")
    print(f"(bare loop solved {int(np.all(np.isfinite(pos_bare), axis=1).sum())} epochs)")


def simulated(repeat: int, epochs: int) -> None:
    biases = [("G03", 100, 160, 50.0), ("C02", 400, 480, 30.0), ("G05", 900, 960, 80.0), ("C04", 1300, 1400, 25.0)]
    d = simulate_ranges(epochs, seed=1, n_sats=(9, 8), biases=biases)
    t = d.table
    n_per = np.bincount(t.epoch_idx, minlength=t.n_epochs)
    print(f"simulated: {t.n_epochs} epochs, {len(t.epoch_idx)} rows, sats/epoch median {np.median(n_per):.0f} (min {n_per.min()}, max {n_per.max()})")
    t_wls, w = _median_time(lambda: solve_wls(t), repeat)
    t.ref_pos_ecef_m = w.pos_ecef_m.copy()
    print(f"{'method':30s} {'median s':>9s} {'epochs/s':>9s} {'x wls':>7s} {'3d rms m':>8s}")
    rows = [("wls", t_wls, w)]
    for m, over in [
        ("fgo_snapshot", None),
        ("fgo_window", None),
        ("fgo_window_huber", None),
        ("fgo_window_cauchy", None),
        ("fgo_window_tukey", None),
        ("fgo_window", {"lag_s": 30.0}),
        ("fgo_window", {"use_doppler": False}),
        ("fgo_batch", None),
        ("fgo_batch_huber", None),
    ]:
        dt, s = _median_time(lambda: run_graph(t, m, over), repeat)
        rows.append((m + ("" if over is None else " " + ",".join(f"{k}={v}" for k, v in over.items())), dt, s))
    for name, dt, s in rows:
        err = np.linalg.norm(s.pos_ecef_m - d.pos_ecef_m, axis=1)
        print(f"{name:30s} {dt:9.3f} {t.n_epochs / dt:9.0f} {dt / t_wls:7.1f} {np.sqrt(np.nanmean(err**2)):8.2f}")
    # fixed-lag smoother choice: iSAM2 vs batch LM over the window, on 300 epochs
    sub = simulate_ranges(300, seed=1, n_sats=(9, 8))
    for sm in ("incremental", "batch"):
        dt, _ = _median_time(lambda: run_graph(sub.table, "fgo_window_huber", {"smoother": sm}), repeat)
        print(f"fgo_window_huber smoother={sm:11s}: {dt / 300 * 1e3:.2f} ms/epoch")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=1760)
    ap.add_argument("--skip-real", action="store_true")
    ap.add_argument("--skip-sim", action="store_true")
    a = ap.parse_args()
    if not a.skip_real:
        real_drive(a.repeat)
    if not a.skip_sim:
        simulated(a.repeat, a.epochs)


if __name__ == "__main__":
    main()
