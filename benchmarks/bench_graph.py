"""Speed of the graph estimators: the real TST drive against a bare native GTSAM loop, and a simulated drive.

Part 1 (real UrbanNav TST 2019-04-28 drive, 485 epochs, GPS+BeiDou, needs
../shared/data): ``fgo_window_cauchy`` and ``fgo_window_tdcp_cauchy`` per
epoch against two bare fixed-lag loops written directly on GTSAM in this
process. B (:func:`bare_same_factors`) builds the same states and factors
as the method (and gives its positions); A, the minimal loop, is: one
``IncrementalFixedLagSmoother`` (the same iSAM2 settings and lag), per epoch
one native ``PseudorangeFactor`` per usable row with the same Cauchy
noise model, a ``BetweenFactorPoint3`` on the position and a
``BetweenFactorDouble`` per clock to the previous epoch, initial values at
the WLS fix, one ``update`` and one estimate read. It is the floor: no
Doppler/velocity/drift states, no per-row weights, no covariances, no
outputs. Printed: ms/epoch of all, the ratios, and the methods with their
per-epoch marginal covariance switched off (what the covariance costs).

Part 2 (simulated 1,760-epoch drive): epochs/s of the graph methods, their
ratio to the vectorised WLS run in the same process, and the 3D RMS error
against the simulated truth (the accuracy column: a speed change must not
move it).

Times are process CPU seconds (``time.process_time``, one core), medians of
``--repeat`` runs (part 1: interleaved rounds); on the shared machine
absolute numbers drift with the load, so quote the ratios of one run.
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


def _median_time(fn, repeat):
    ts = []
    for _ in range(repeat):
        t0 = time.process_time()
        out = fn()
        ts.append(time.process_time() - t0)
    return float(np.median(ts)), out


def _bare_setup(table, wls, method: str, params: dict):
    """What both bare loops share: the method's parameters and rows, the smoother (the methods'
    iSAM2 settings and lag) and the Cauchy mEstimator."""
    p = resolve_params(method, params)
    prep = prepare(table, p, wls)
    isam = gtsam.ISAM2Params()
    isam.setRelinearizeThreshold(0.01)
    isam.relinearizeSkip = 10
    isam.findUnusedFactorSlots = True
    sm = gtsam.IncrementalFixedLagSmoother(p.lag_s, isam)
    return p, prep, sm, gtsam.noiseModel.mEstimator.Cauchy.Create(p.threshold(p.kernel))


def bare_fixed_lag(table, wls, method: str, params: dict):
    """The bare native loop of the module docstring; returns (E,3) positions (NaN where none)."""
    p, prep, sm, est = _bare_setup(table, wls, method, params)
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


def bare_same_factors(table, wls, method: str, params: dict, tdcp: bool = False, covariance: bool = False):
    """A bare native loop over the same factors and states as ``fgo_window[_tdcp]_cauchy``; (E,3) positions.

    Per epoch: states x, v (Point3), d (1-vector), one clock [s] per
    constellation; one robust ``PseudorangeFactor`` per usable row; ONE
    ``LinearContainerFactor`` of the linear rows (constant velocity, velocity,
    drift, clock per constellation, Doppler per constellation; priors on v,
    d at the start) with the method's sigmas; with ``tdcp`` the pair's TDCP
    rows (slip screening by the library's ``detect_slips``, done inside the
    timed call as the method does) with one clock change per constellation,
    tied to the clocks, eliminated by one ``EliminateQR``. A clock that jumped is not tied. No gaps, no
    diagnostics, no outputs but the position of each epoch as it leaves the
    window; ``covariance`` adds the iSAM2 marginal of that epoch. Initial
    values: the WLS fix at the start, then the prediction from the previous
    estimate (as the method). On the TST drive both give the method's
    positions (the largest difference is printed).
    """
    from fgnlos.factors.doppler import doppler_rows
    from fgnlos.gnss.cycle_slip import detect_slips, range_jacobian
    from fgnlos.gnss.geometry import geometric_range
    from fgnlos.factors.tdcp import slip_params

    p, prep, sm, est = _bare_setup(table, wls, method, params)
    c = SPEED_OF_LIGHT_MPS
    sats, vsat = table.sat_pos_ecef_m, table.sat_vel_ecef_mps
    lam_d = table.doppler_hz * table.wavelength_m
    drift_s = np.nan_to_num(table.sat_clock_drift_sps)
    sysrow = table.sat.astype("<U1")
    systems = sorted(set(sysrow.tolist()))
    E = table.n_epochs
    pairs = detect_slips(table, slip_params(p), prep.init_pos) if tdcp else None
    if tdcp:
        t_rows = np.flatnonzero(pairs.valid)
        t_rows = t_rows[np.argsort(table.epoch_idx[t_rows], kind="stable")]
        t_bounds = np.searchsorted(table.epoch_idx[t_rows], np.arange(E + 1))
    E = table.n_epochs
    pos = np.full((E, 3), np.nan)
    I3, one = np.eye(3), np.ones((1, 1))
    prev = None  # (k, keys, x0 dict of its initial values, Values of them, estimate (v, d, clocks))
    window = []
    for k in range(E):
        rows = prep.rows[k]
        if len(rows) < 3 + len(systems) or not np.all(np.isfinite(prep.init_pos[k])):
            continue
        t_k = float(prep.t_s[k])
        X, V, D = gtsam.symbol("x", k), gtsam.symbol("v", k), gtsam.symbol("d", k)
        B = {s: gtsam.symbol(s, k) for s in systems}
        vel, drift, clk, x_est = (prev[4] if prev is not None else (np.zeros(3), 0.0, {}, None))
        dt = float(prep.t_s[k] - prep.t_s[prev[0]]) if prev is not None else 0.0
        xk = prep.init_pos[k] if prev is None else x_est + vel * dt  # the fix at the start, else the prediction
        rng, los = geometric_range(sats[rows], xk)
        res_m = prep.pr_m[rows] - rng
        sr = sysrow[rows]
        measured = {s: float(np.median(res_m[sr == s]) / c) if np.any(sr == s) else np.nan for s in systems}
        # a receiver clock jump (measured clock far from the prediction): that clock starts afresh
        linked = {s: prev is not None and abs(measured[s] - (clk[s] + drift * dt)) * c <= p.clock_jump_m for s in systems}
        clocks = {s: clk[s] + drift * dt if linked[s] else (measured[s] if np.isfinite(measured[s]) else 0.0) for s in systems}
        v = gtsam.Values()
        v.insertPoint3(X, xk)
        v.insertPoint3(V, vel)
        v.insert(D, np.array([drift]))
        x0 = {X: xk, V: vel, D: np.array([drift])}
        for s in systems:
            v.insert(B[s], c=clocks[s])
            x0[B[s]] = clocks[s]
        g = gtsam.NonlinearFactorGraph()
        for r, s in zip(rows.tolist(), sr.tolist()):
            nm = gtsam.noiseModel.Robust.Create(est, gtsam.noiseModel.Isotropic.Sigma(1, float(table.sigma_m[r])))
            g.add(gtsam.PseudorangeFactor(X, B[s], float(prep.pr_m[r]), sats[r], 0.0, nm))
        items = []  # (blocks, rhs, sigma)
        elim = []
        if prev is None:
            items += [([(V, I3)], np.zeros(3), p.vel_prior_sigma_mps), ([(D, one)], np.zeros(1), p.drift_prior_sigma_mps / c)]
        else:
            kp, pk, px0 = prev[0], prev[1], prev[2]
            x0.update(px0)
            items.append(([(pk["x"], -I3), (X, I3), (V, -dt * I3)], np.zeros(3), p.accel_sigma_mps2 * dt * dt / 2 + p.pos_sigma_floor_m * np.sqrt(dt)))
            items.append(([(pk["v"], -I3), (V, I3)], np.zeros(3), p.accel_sigma_mps2 * dt))
            items.append(([(pk["d"], -one), (D, one)], np.zeros(1), p.drift_sigma_mps * np.sqrt(dt) / c))
            for s in systems:
                if linked[s]:
                    items.append(([(pk["b"][s], -one), (B[s], one), (D, -dt * one)], np.zeros(1), p.clock_sigma_m * np.sqrt(dt) / c))
            dop = rows[prep.doppler_ok[rows] & np.isin(sysrow[rows], [s for s in systems if linked[s]])]
            if len(dop):
                A_v, a_clk, rhs = doppler_rows(sats[dop], vsat[dop], xk, lam_d[dop], drift_s[dop], dt)
                sd = sysrow[dop]
                for s in systems:
                    m = sd == s
                    if m.any():
                        items.append(([(V, A_v[m]), (pk["b"][s], -a_clk[m][:, None]), (B[s], a_clk[m][:, None])], rhs[m], p.doppler_sigma_mps))
            if tdcp and kp == k - 1:
                tr = t_rows[t_bounds[k] : t_bounds[k + 1]]
                jr = pairs.prev_row[tr]
                if len(tr):
                    _, los_j = geometric_range(sats[jr], pk["x0"])
                    _, los_k = geometric_range(sats[tr], xk)
                    w = 1.0 / pairs.sigma_m[tr]
                    Jk = range_jacobian(sats[tr], los_k) * w[:, None]
                    Jj = range_jacobian(sats[jr], los_j) * w[:, None]
                    rng_j, _ = geometric_range(sats[jr], pk["x0"])
                    rng_k, _ = geometric_range(sats[tr], xk)
                    rhs = (pairs.y_m[tr] - rng_k + rng_j) * w + Jk @ xk - Jj @ pk["x0"]
                    st = sysrow[tr]
                    for s in systems:
                        m = st == s
                        if m.sum() >= 2:
                            key = gtsam.symbol("t", 8 * k + "GCERJISL".index(s))
                            elim.append(key)
                            x0[key] = 0.0
                            items.append(([(X, Jk[m]), (pk["x"], -Jj[m]), (key, w[m][:, None])], rhs[m], 1.0))
                            # the tie delta_s = c (b_k - b_{k-1}) where phase and code clock changes agree
                            if p.tdcp_clock_tie and linked[s] and abs(pairs.dclock_m[s][k] - pairs.code_dclock_m[s][k]) < p.clock_jump_m:
                                items.append(([(key, one), (B[s], -c * one), (pk["b"][s], c * one)], np.zeros(1), p.tdcp_clock_tie_sigma_m))
        gfg = gtsam.GaussianFactorGraph()
        for blocks, rhs, sigma in items:
            wt = 1.0 / sigma
            b = rhs - sum(A @ np.atleast_1d(x0[key]) for key, A in blocks)
            args = []
            for key, A in blocks:
                args += (key, A * wt)
            gfg.add(gtsam.JacobianFactor(*args, b * wt, gtsam.noiseModel.Unit.Create(len(b))))
        lin = gtsam.Values(v)
        if prev is not None:
            lin.insert(prev[3])
        if elim:
            order = gtsam.Ordering()
            for key in elim:
                order.push_back(key)
            g.add(gtsam.LinearContainerFactor(gtsam.EliminateQR(gfg, order)[1], lin))
        else:
            g.add(gtsam.LinearContainerFactor(gtsam.JacobianFactor(gfg), lin))
        stamps = {key: t_k for key in [X, V, D, *B.values()]}
        sm.update(g, v, stamps)
        est_state = (sm.calculateEstimatePoint3(V), float(sm.calculateEstimateVector(D)[0]), {s: sm.calculateEstimateDouble(B[s]) for s in systems},
                     sm.calculateEstimatePoint3(X))
        window.append((t_k, k, X))
        t_next = float(prep.t_s[k + 1]) if k + 1 < E else np.inf
        while window and (window[0][0] < t_next - p.lag_s or k + 1 == E):  # an epoch is reported as it leaves the window
            _, kk, key = window.pop(0)
            pos[kk] = sm.calculateEstimatePoint3(key)
            if covariance:
                sm.marginalCovariance(key)
        prev = (k, {"x": X, "v": V, "d": D, "b": B, "x0": xk}, {X: xk, V: vel, D: np.array([drift]), **{B[s]: clocks[s] for s in systems}}, v, est_state)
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
    def no_cov(fn):
        def run():
            orig = estimators._marginal
            estimators._marginal = lambda make, key: None  # covariance off: what the per-epoch marginal costs
            try:
                return fn()
            finally:
                estimators._marginal = orig
        return run

    runs = {
        "A": lambda: bare_fixed_lag(table, wls, "fgo_window_cauchy", over),
        "window": lambda: bare_same_factors(table, wls, "fgo_window_cauchy", over),
        "window+cov": lambda: bare_same_factors(table, wls, "fgo_window_cauchy", over, covariance=True),
        "tdcp": lambda: bare_same_factors(table, wls, "fgo_window_tdcp_cauchy", over, tdcp=True),
        "tdcp+cov": lambda: bare_same_factors(table, wls, "fgo_window_tdcp_cauchy", over, tdcp=True, covariance=True),
        "fgo_window_cauchy": lambda: run_graph(table, "fgo_window_cauchy", over, init=wls),
        "fgo_window_tdcp_cauchy": lambda: run_graph(table, "fgo_window_tdcp_cauchy", over, init=wls),
    }
    runs["nocov fgo_window_cauchy"] = no_cov(runs["fgo_window_cauchy"])
    runs["nocov fgo_window_tdcp_cauchy"] = no_cov(runs["fgo_window_tdcp_cauchy"])
    # interleaved rounds (every loop once per round), medians: the shared machine's load drifts between rounds
    times, outs = {name: [] for name in runs}, {}
    for _ in range(repeat):
        for name, fn in runs.items():
            t0 = time.process_time()
            outs[name] = fn()
            times[name].append(time.process_time() - t0)
    med = {name: float(np.median(ts)) for name, ts in times.items()}
    t_bare, pos_bare = med["A"], outs["A"]
    bare = {name: (med[name], outs[name]) for name in ("window", "window+cov", "tdcp", "tdcp+cov")}
    ours = {m: (med[m], outs[m]) for m in ("fgo_window_cauchy", "fgo_window_tdcp_cauchy")}
    nocov = {m: med["nocov " + m] for m in ours}
    ms = lambda t: t / E * 1e3  # noqa: E731
    print(f"{'loop (ms/epoch)':58s} {'ms':>7s}")
    print(f"{'A bare minimal loop (x, clocks; pseudoranges + between)':58s} {ms(t_bare):7.3f}")
    for name, (t, _) in bare.items():
        print(f"{'B bare, same factors and states: ' + name:58s} {ms(t):7.3f}")
    for m, (t, _) in ours.items():
        print(f"{m:58s} {ms(t):7.3f}")
        print(f"{m + ' without covariance':58s} {ms(nocov[m]):7.3f}")
    w, td = ours["fgo_window_cauchy"][0], ours["fgo_window_tdcp_cauchy"][0]
    print("ratios (targets: window <= 1.5x, tdcp <= 1.8x the bare loop):")
    print(f"  fgo_window_cauchy      / A minimal      {w / t_bare:5.2f}x")
    print(f"  fgo_window_cauchy      / B same+cov     {w / bare['window+cov'][0]:5.2f}x   (both without covariance: {nocov['fgo_window_cauchy'] / bare['window'][0]:.2f}x)")
    print(f"  fgo_window_tdcp_cauchy / B tdcp+cov     {td / bare['tdcp+cov'][0]:5.2f}x   (both without covariance: {nocov['fgo_window_tdcp_cauchy'] / bare['tdcp'][0]:.2f}x)")
    d = np.linalg.norm(bare["window"][1] - ours["fgo_window_cauchy"][1].pos_ecef_m, axis=1)
    d_t = np.linalg.norm(bare["tdcp"][1] - ours["fgo_window_tdcp_cauchy"][1].pos_ecef_m, axis=1)
    print(f"(bare loops solved {int(np.all(np.isfinite(pos_bare), axis=1).sum())} / {int(np.isfinite(bare['window'][1][:, 0]).sum())} epochs;"
          f" B vs the methods' positions: max {np.nanmax(d):.1e} m (window), {np.nanmax(d_t):.1e} m (tdcp))")


def simulated(repeat: int, epochs: int) -> None:
    from fgnlos.sim.synthetic_ranges import simulate_ranges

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
