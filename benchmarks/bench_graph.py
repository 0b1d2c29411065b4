"""Speed of the graph estimators on a simulated 1,760-epoch drive (GPS+BeiDou, ~15 sats).

Prints medians of a few runs: epochs/s of fgo_window (10 s lag) and
fgo_batch, robust variants, and their ratio to the vectorised WLS run in the
same process, plus the 3D RMS error against the simulated truth (the
accuracy column: a speed change must not move it). Times are process CPU
seconds (``time.process_time``, one core), which the shared machine's load
disturbs less than wall time. Run: .venv/bin/python benchmarks/bench_graph.py [--repeat N]

Second pass (this machine, load average 7-10 from other jobs): fgo_window
went from 1.6-2.5 ms/epoch to 0.8-1.3 ms/epoch in the same process (x1.8-2.5),
identical positions for the Gaussian window and +2.5 mm RMS for Huber
(relinearisation checked every 10th update; every update for tukey,
gemanmcclure, dcs). Where the time went
(cProfile, 600 epochs): iSAM2 update 50%, building 17 Doppler factors +
5 between-factors per epoch in Python 25%, double inserts into Values 10%.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fgnlos.gnss.wls import solve_wls
from fgnlos.graph import run_graph
from fgnlos.graph.synthetic import simulate_drive


def _median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return float(np.median(ts)), out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--epochs", type=int, default=1760)
    a = ap.parse_args()
    biases = [("G03", 100, 160, 50.0), ("C02", 400, 480, 30.0), ("G05", 900, 960, 80.0), ("C04", 1300, 1400, 25.0)]
    d = simulate_drive(a.epochs, seed=1, n_sats=(9, 8), biases=biases)
    t = d.table
    n_per = np.bincount(t.epoch_idx, minlength=t.n_epochs)
    print(f"simulated: {t.n_epochs} epochs, {len(t.epoch_idx)} rows, sats/epoch median {np.median(n_per):.0f} (min {n_per.min()}, max {n_per.max()})")
    t_wls, w = _median_time(lambda: solve_wls(t), a.repeat)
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
        dt, s = _median_time(lambda: run_graph(t, m, over), a.repeat)
        rows.append((m + ("" if over is None else " " + ",".join(f"{k}={v}" for k, v in over.items())), dt, s))
    for name, dt, s in rows:
        err = np.linalg.norm(s.pos_ecef_m - d.pos_ecef_m, axis=1)
        print(f"{name:30s} {dt:9.3f} {t.n_epochs / dt:9.0f} {dt / t_wls:7.1f} {np.sqrt(np.nanmean(err**2)):8.2f}")
    # fixed-lag smoother choice: iSAM2 vs batch LM over the window, on 300 epochs
    sub = simulate_drive(300, seed=1, n_sats=(9, 8))
    for sm in ("incremental", "batch"):
        dt, _ = _median_time(lambda: run_graph(sub.table, "fgo_window_huber", {"smoother": sm}), a.repeat)
        print(f"fgo_window_huber smoother={sm:11s}: {dt / 300 * 1e3:.2f} ms/epoch")


if __name__ == "__main__":
    main()
