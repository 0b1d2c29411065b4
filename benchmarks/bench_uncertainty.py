"""How honest the estimators' covariances are on the real TST drive, and what a residual-scaled one would give.

For ``wls``, ``fgo_window_cauchy`` and ``fgo_window_tdcp_cauchy`` prints the
share of epochs inside the 95% error ellipse and the mean horizontal NEES
(metrics.json's ``h_in_95_ellipse``, ``nees_mean``) of

* the formal covariance the estimators report (``solution.csv`` sigmas), and
* that covariance times ``max(1, s0^2)``, the epoch's a posteriori variance
  factor of the pseudorange fit: ``s0^2 = sum(w x^2) / (sum(w) - 3 - S)``
  with ``x`` the whitened post-fit residuals at the solution, ``w`` the
  robust weights (1 for WLS) and S the clocks. Nothing is fitted: under the
  assumed noise ``E[s0^2] = 1`` and the factor only inflates. Not applied
  in the outputs; printed to show how much of the overconfidence the
  residual scatter reveals.

A simulated drive with known noise closes the table: there the formal
covariance is right (in ellipse 0.95, NEES 2) and the factor only makes it
slightly conservative.
Run: .venv/bin/python benchmarks/bench_uncertainty.py   (needs ../shared/data)
"""

from __future__ import annotations

import numpy as np

from fgnlos.config import load_config
from fgnlos.evaluation.metrics import CHI2_2_95, errors_against_truth, horizontal_nees
from fgnlos.gnss.geometry import geometric_range
from fgnlos.graph import run_graph_detailed
from fgnlos.pipeline import load_rinex_drive


def variance_factor(t, sol, w, used) -> np.ndarray:
    """(E,) a posteriori variance factor s0^2 of each epoch's pseudorange fit (module docstring)."""
    pos = sol.pos_ecef_m[t.epoch_idx]
    rng, _ = geometric_range(t.sat_pos_ecef_m, np.where(np.isfinite(pos), pos, 0.0))
    sys = t.sat.astype("<U1")
    clk = np.zeros(len(sys))
    for s, c in sol.clock_m.items():
        clk[sys == s] = c[t.epoch_idx][sys == s]
    x = np.nan_to_num((t.pseudorange_m - rng - clk) / t.sigma_m)
    ww = np.where(used, np.nan_to_num(w), 0.0)
    E = t.n_epochs
    q = np.bincount(t.epoch_idx, weights=ww * x * x, minlength=E)
    n = np.bincount(t.epoch_idx, weights=ww, minlength=E)
    n_clk = np.array([len(set(sys[(t.epoch_idx == k) & used].tolist())) for k in range(E)])
    return q / np.maximum(n - 3 - n_clk, 1.0)


def simulated_wls() -> None:
    """The same two covariances of WLS on a simulated drive whose noise is exactly ``sigma_m`` (sim.synthetic_ranges)."""
    from fgnlos.evaluation.metrics import ErrorSeries
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.gnss.wls import solve_wls
    from fgnlos.sim.synthetic_ranges import simulate_ranges

    d = simulate_ranges(600, seed=3, n_sats=(9, 8))
    t = d.table
    w = solve_wls(t)
    e = w.pos_ecef_m - d.pos_ecef_m
    lat, lon, _ = ecef_to_geodetic_rad(d.pos_ecef_m)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    enu = np.stack([-so * e[:, 0] + co * e[:, 1], -sl * co * e[:, 0] - sl * so * e[:, 1] + cl * e[:, 2], np.zeros(len(e))], axis=1)
    q = horizontal_nees(ErrorSeries(np.arange(len(e)), enu, np.hypot(enu[:, 0], enu[:, 1]), np.zeros(len(e)), w.cov_enu_m2))
    f = variance_factor(t, w, np.ones(len(t.sat)), t.usable)
    for name, scale in (("formal", 1.0), ("max(1,s0^2)", np.maximum(1.0, f))):
        qs = q / scale
        print(f"{'wls (simulated, known noise)':24s} {name:12s} {np.mean(qs <= CHI2_2_95):14.3f} {np.mean(qs):14.1f} {np.median(f):11.2f}")


def main() -> None:
    _, _, t, wls, truth = load_rinex_drive(load_config("configs/urbannav_tst_20190428.yaml"))
    print(f"{'method':24s} {'covariance':12s} {'in 95% ellipse':>14s} {'mean NEES (2D)':>14s} {'median s0^2':>11s}")
    for m in ("wls", "fgo_window_cauchy", "fgo_window_tdcp_cauchy"):
        if m == "wls":
            sol, w, used = wls, np.ones(len(t.sat)), t.usable & np.isfinite(t.pseudorange_m)
        else:
            r = run_graph_detailed(t, m, {"lag_s": 10.0}, init=wls)
            sol, w, used = r.solution, r.row_weight, r.row_used
        f = variance_factor(t, sol, w, used)
        q = horizontal_nees(errors_against_truth(sol, truth, 0.1))
        for name, scale in (("formal", 1.0), ("max(1,s0^2)", np.maximum(1.0, f))):
            qs = q / scale
            print(f"{m:24s} {name:12s} {np.nanmean(qs <= CHI2_2_95):14.3f} {np.nanmean(qs):14.1f} {np.nanmedian(f):11.1f}")
    simulated_wls()


if __name__ == "__main__":
    main()
