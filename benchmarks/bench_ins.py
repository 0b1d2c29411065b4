"""GNSS/INS (issue 7): speed of fgo_window_ins and the comparison on both simulated canyons.

    .venv/bin/python benchmarks/bench_ins.py [--duration 240] [--seeds 1] [--repeats 5] [--speed-only]

Per canyon preset: a simulated drive (NLOS, multipath, noise) whose
RangeTable keeps only the 2 highest satellites from t = 100 s for
``--outage`` seconds (a stretch with < 4 satellites), a noisy MEMS IMU at
100 Hz from the drive's trajectory (lever arm 0.8, -0.4, 1.2 m), and
``fgo_window`` vs ``fgo_window_ins[_huber]`` vs ``fgo_batch_ins_huber`` (the
same INS graph solved whole) vs ``fgo_batch_ins_gnc`` (that graph under GTSAM's
graduated non-convexity) vs ``fgo_window_ins_nc_huber`` (NLOS
correction of the paper, Algorithm 3 with the city's true facades, so that
perception errors are not mixed in). Prints horizontal/3D RMSE, the error
during the outage and epochs solved, then the speed (ms/epoch, lag 10 s):
fgo_window_ins_huber and fgo_window_huber run alternately in this
process, their ratio the median of the pairs'. Last, GTSAM alone on each
window's own factors (:func:`gtsam_alone`): both methods' smoother updates,
marginal queries and IMU spans recorded once and replayed without fgnlos
code, so the ratios say how much of each window's time is GTSAM's.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

LEVER = np.array([0.8, -0.4, 1.2])
# the settings of the first INS pass (independent clocks, no ZUPT, no levelling, Doppler 0.5 m/s), for comparison
FIRST_PASS = {"zupt": False, "level": False, "isb_sigma_m": None, "doppler_sigma_mps": 0.5}
METHODS = ("fgo_window", "fgo_window_ins", "fgo_window_ins_huber", "fgo_batch_ins_huber", "fgo_batch_ins_gnc", "fgo_window_ins_nc_huber", "fgo_window_ins (first pass)",
           "fgo_window_ins (no Earth rate)")


def outage_table(table, t0_s: float, dur_s: float, keep: int = 2):
    """Copy of ``table`` with only the ``keep`` highest usable satellites per epoch in [t0, t0+dur)."""
    t = table.take(np.arange(len(table.epoch_idx)))
    rel = t.epoch_time_s - t.epoch_time_s[0]
    for k in np.flatnonzero((rel >= t0_s) & (rel < t0_s + dur_s)):
        rows = np.flatnonzero((t.epoch_idx == k) & t.usable)
        drop = rows[np.argsort(-t.elev_rad[rows])][keep:]
        t.usable[drop] = False
    return t, (rel >= t0_s) & (rel < t0_s + dur_s)


def errors(sol, sim):
    from fgnlos.gnss.geometry import ecef_to_enu

    d = np.full((sim.n_epochs, 3), np.nan)
    for k in range(sim.n_epochs):
        if np.all(np.isfinite(sol.pos_ecef_m[k])):
            d[k] = ecef_to_enu(sol.pos_ecef_m[k], sim.pos_ecef_m[k])
    return np.hypot(d[:, 0], d[:, 1]), np.linalg.norm(d, axis=1)


def rms(x):
    x = x[np.isfinite(x)]
    return float(np.sqrt(np.mean(x**2))) if len(x) else float("nan")


def canyon(preset: str, seed: int, duration: float, outage: float):
    from fgnlos.graph import run_graph
    from fgnlos.gnss.wls import WlsParams, solve_wls
    from fgnlos.ins import run_ins
    from fgnlos.nlos import NlosParams, apply_nlos
    from fgnlos.drives.sim import _weighted
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.imu import simulate_imu

    cfg = {"gnss": {"systems": ["G", "C"], "elev_mask_deg": 20.0, "max_gdop": 30.0,
                    "weights": {"model": "eq12", "a": 30.0, "A": 32.0, "F": 10.0, "T": 45.0, "sigma_code_m": 0.3}}}
    sim = simulate_drive({"preset": preset, "seed": seed, "duration_s": duration})
    base = _weighted(sim.ranges, cfg)
    table, in_out = outage_table(base, 100.0, outage)
    wls = solve_wls(table, WlsParams(max_gdop=30.0), method="wls", x0_ecef_m=sim.origin_ecef_m)
    facades = [sim.truth_facades(k) for k in range(sim.n_epochs)]
    nc = apply_nlos(table, facades, "paper", NlosParams()).table
    T = np.eye(4)
    T[:3, 3] = LEVER
    sp = sim.params
    imu, _ = simulate_imu(sim.trajectory, (sp.origin_lat_deg, sp.origin_lon_deg, sp.origin_height_m), T, 100.0, seed=seed)
    ins = {"imu_T_antenna": T, "imu_rate_hz": 100.0}
    rows = []
    for name, fn in [
        ("fgo_window", lambda: run_graph(table, "fgo_window", {}, init=wls)),
        ("fgo_window_ins", lambda: run_ins(table, "fgo_window_ins", imu, ins, init=wls, nav_origin_ecef_m=sim.origin_ecef_m).solution),
        ("fgo_window_ins_huber", lambda: run_ins(table, "fgo_window_ins_huber", imu, ins, init=wls, nav_origin_ecef_m=sim.origin_ecef_m).solution),
        ("fgo_batch_ins_huber", lambda: run_ins(table, "fgo_batch_ins_huber", imu, ins, init=wls, nav_origin_ecef_m=sim.origin_ecef_m).solution),
        ("fgo_batch_ins_gnc", lambda: run_ins(table, "fgo_batch_ins_gnc", imu, ins, init=wls, nav_origin_ecef_m=sim.origin_ecef_m).solution),
        ("fgo_window_ins_nc_huber", lambda: run_ins(nc, "fgo_window_ins_huber", imu, ins, init=wls, nav_origin_ecef_m=sim.origin_ecef_m).solution),
        ("fgo_window_ins (first pass)", lambda: run_ins(table, "fgo_window_ins", imu, {**ins, **FIRST_PASS}, init=wls, nav_origin_ecef_m=sim.origin_ecef_m).solution),
        ("fgo_window_ins (no Earth rate)", lambda: run_ins(table, "fgo_window_ins", imu, {**ins, "earth_rotation": False}, init=wls, nav_origin_ecef_m=sim.origin_ecef_m).solution),
    ]:
        t0 = time.perf_counter()
        sol = fn()
        wall = time.perf_counter() - t0
        eh, e3 = errors(sol, sim)
        rows.append((name, int(sol.solved.sum()), sim.n_epochs, rms(eh), rms(e3), rms(eh[in_out]), float(np.nanmax(eh[in_out])) if np.isfinite(eh[in_out]).any() else np.nan, wall))
    n_sat = np.bincount(table.epoch_idx[table.usable], minlength=sim.n_epochs)
    print(f"\n{preset} seed {seed}: {duration:g} s, outage {outage:g} s with {int(n_sat[in_out].max())} satellites (elsewhere median {np.median(n_sat[~in_out]):.0f})")
    print(f"{'method':32s} {'solved':>9s} {'h_rmse':>8s} {'3d_rmse':>8s} {'h_rmse_out':>10s} {'h_max_out':>9s} {'wall_s':>7s}")
    for name, ns, ne, h, d3, ho, hm, w in rows:
        print(f"{name:32s} {ns:4d}/{ne:<4d} {h:8.2f} {d3:8.2f} {ho:10.2f} {hm:9.2f} {w:7.2f}")
    return (sim, table, imu, ins, wls), rows


def speed(sim, table, imu, ins, wls, repeats: int):
    """fgo_window_ins_huber against fgo_window_huber in this process (target: at most 2x), with and without covariances.

    The two are run alternately (``repeats`` pairs, the order swapped every
    pair) so that a change of the machine's load hits both; the ratio is the
    median of the pairs' ratios. Process CPU time; the load average is printed.
    """
    import os

    import fgnlos.graph.estimators as estimators
    import fgnlos.ins.estimator as ins_estimator
    from fgnlos.graph import run_graph
    from fgnlos.ins import run_ins

    def cpu(fn):
        t0 = time.process_time()
        fn()
        return time.process_time() - t0

    def pairs(a, b):
        ta, tb = [], []
        for r in range(repeats):
            for name in ((a, b) if r % 2 == 0 else (b, a)):
                (ta if name is a else tb).append(cpu(name))
        return np.array(ta), np.array(tb)

    o = sim.origin_ecef_m
    gnss = lambda: run_graph(table, "fgo_window_huber", {"lag_s": 10.0}, init=wls)  # noqa: E731
    insh = lambda: run_ins(table, "fgo_window_ins_huber", imu, {**ins, "lag_s": 10.0}, init=wls, nav_origin_ecef_m=o)  # noqa: E731
    others = [("fgo_window", lambda: run_graph(table, "fgo_window", {"lag_s": 10.0}, init=wls)),
              ("fgo_window_ins", lambda: run_ins(table, "fgo_window_ins", imu, {**ins, "lag_s": 10.0}, init=wls, nav_origin_ecef_m=o)),
              ("fgo_batch_ins_huber", lambda: run_ins(table, "fgo_batch_ins_huber", imu, ins, init=wls, nav_origin_ecef_m=o))]
    gnss(), insh()  # warm up (imports, caches)
    load0 = os.getloadavg()[0]
    g, i = pairs(gnss, insh)
    # covariances off (both loops): the per-epoch marginals' share
    orig_g, orig_i = estimators._marginal, ins_estimator.InsStates.covariance
    estimators._marginal = lambda make, key: None
    ins_estimator.InsStates.covariance = lambda self, chain, ctx, R_nb: None
    try:
        g0, i0 = pairs(gnss, insh)
    finally:
        estimators._marginal, ins_estimator.InsStates.covariance = orig_g, orig_i
    rest = {name: float(np.median([cpu(fn) for _ in range(max(1, repeats // 2))])) for name, fn in others}
    load1 = os.getloadavg()[0]
    E = sim.n_epochs
    ms = lambda t: 1e3 * float(np.median(t)) / E  # noqa: E731
    print(f"\nspeed, lag 10 s, {E} epochs, IMU {imu.rate_hz:.0f} Hz (process CPU, {repeats} alternating pairs; load average {load0:.1f} -> {load1:.1f}):")
    print(f"  fgo_window_huber       {ms(g):6.3f} ms/epoch   without covariances {ms(g0):6.3f} ms/epoch")
    print(f"  fgo_window_ins_huber   {ms(i):6.3f} ms/epoch   without covariances {ms(i0):6.3f} ms/epoch")
    for name, t in rest.items():
        print(f"  {name:22s} {1e3 * t / E:6.3f} ms/epoch")
    print(f"  ratio fgo_window_ins_huber / fgo_window_huber: {np.median(i / g):.2f}x (median of the pairs; range {np.min(i / g):.2f}-{np.max(i / g):.2f};"
          f" target <= 2x); without covariances {np.median(i0 / g0):.2f}x")
    print(f"  ratio fgo_batch_ins_huber / fgo_window_ins_huber: {rest['fgo_batch_ins_huber'] / np.median(i):.2f}x"
          " (one LM over the whole drive and its marginals, instead of the window's updates)")
    print(f"  ratio fgo_window_ins / fgo_window: {rest['fgo_window_ins'] / rest['fgo_window']:.2f}x"
          " (fgo_window_ins includes its GNSS-only fgo_window pre-pass over the epochs its alignment reads, without covariances)")


class _Recorder:
    """A fixed-lag smoother that logs what a method asks of GTSAM (updates, the marginals and states it reads)."""

    def __init__(self, smoother, make, log_marginals: bool):
        self.smoother, self.make, self.log, self.log_marginals = smoother, make, [], log_marginals

    def update(self, *args):
        self.log.append(("update", args))
        return self.smoother.update(*args)

    def marginalCovariance(self, key):
        if self.log_marginals:
            self.log.append(("cov", key))
        return self.smoother.marginalCovariance(key)

    def __getattr__(self, name):
        return getattr(self.smoother, name)


def _record(run, model_cls, marginal_module=None):
    """Run ``run()`` with every smoother of ``model_cls`` recorded; returns (result, recorders, IMU spans preintegrated)."""
    import fgnlos.ins.estimator as ins_estimator

    recs, spans = [], []
    orig_new = model_cls.new_smoother

    def new_smoother(self):
        r = _Recorder(orig_new(self), lambda: orig_new(self), marginal_module is None)
        recs.append(r)
        return r

    patches = [(model_cls, "new_smoother", new_smoother)]  # the GNSS covariance: the smoother's own marginalCovariance
    if marginal_module is not None:  # the INS covariance: fgnlos.graph.smoother.window_marginal(smoother, key, dim)
        orig_wm = marginal_module.window_marginal

        def window_marginal(sm, key, dim):
            sm.log.append(("cov", key))
            return orig_wm(sm, key, dim)

        orig_pre = ins_estimator.preintegrate

        def preintegrate(imu, t0_s, t1_s, pparams, bias):
            spans.append((t0_s, t1_s, pparams, bias))
            return orig_pre(imu, t0_s, t1_s, pparams, bias)

        patches += [(marginal_module, "window_marginal", window_marginal), (ins_estimator, "preintegrate", preintegrate)]
    saved = [(obj, name, getattr(obj, name)) for obj, name, _ in patches]
    try:
        for obj, name, fn in patches:
            setattr(obj, name, fn)
        out = run()
    finally:
        for obj, name, fn in saved:
            setattr(obj, name, fn)
    return out, recs, spans


def _replay(recs, spans, imu, read, marginal: str = "gtsam"):
    """GTSAM alone on a recorded run: the same factor graphs into fresh smoothers (one per chain), and (INS) the
    same IMU spans preintegrated natively. ``marginal``: the covariance of each reported epoch by GTSAM's own
    ``marginalCovariance`` ('gtsam'), by :func:`fgnlos.graph.smoother.window_marginal` ('banded', what the INS
    window uses) or none (''). Returns the positions ``read(smoother, key)`` of the reported epochs."""
    import gtsam

    from fgnlos.graph.smoother import window_marginal

    for t0_s, t1_s, pparams, bias in spans:
        pim = gtsam.PreintegratedCombinedMeasurements(pparams, bias)
        acc, gyr, dt = imu.between(t0_s, t1_s)
        for a, w, d in zip(acc, gyr, dt.tolist()):
            pim.integrateMeasurement(a, w, d)
    out = []
    for r in recs:
        sm = r.make()
        for what, arg in r.log:
            if what == "update":
                sm.update(*arg)
                continue
            if marginal == "gtsam":
                sm.marginalCovariance(arg)
            elif marginal == "banded":
                window_marginal(sm, arg, 6)
            out.append(np.asarray(read(sm, arg)))
    return out


def gtsam_alone(table, imu, ins, wls, o, repeats: int):
    """fgo_window_huber and fgo_window_ins_huber against GTSAM alone on their own factors (:func:`_replay`), one process.

    Each method is run once recorded (every smoother update, every epoch
    whose covariance it reads, every IMU span it preintegrates); the
    recording is then replayed: no fgnlos code but the INS's banded
    marginal in the 'banded' line. Printed per epoch, medians of
    ``repeats`` interleaved rounds.
    """
    import fgnlos.ins.estimator as ins_estimator
    from fgnlos.graph import estimators, run_graph
    from fgnlos.ins import run_ins

    gnss = lambda: run_graph(table, "fgo_window_huber", {"lag_s": 10.0}, init=wls)  # noqa: E731
    insh = lambda: run_ins(table, "fgo_window_ins_huber", imu, {**ins, "lag_s": 10.0}, init=wls, nav_origin_ecef_m=o)  # noqa: E731
    _, g_recs, _ = _record(gnss, estimators.GnssStates)
    ins_res, i_recs, i_spans = _record(insh, ins_estimator.InsStates, ins_estimator)
    pose_t = lambda sm, key: sm.calculateEstimatePose3(key).translation()  # noqa: E731
    point = lambda sm, key: sm.calculateEstimatePoint3(key)  # noqa: E731
    # the replay reproduces the method's states (same graphs, same order): IMU positions of the reported epochs
    rep = np.array(_replay(i_recs, i_spans, imu, pose_t, ""))
    got = ins_res.imu_pos_enu_m[np.isfinite(ins_res.imu_pos_enu_m[:, 0])]
    same = float(np.max(np.abs(rep - got))) if rep.shape == got.shape else float("nan")
    fns = {"fgo_window_huber": gnss,
           "fgo_window_ins_huber": insh,
           "GNSS: updates": lambda: _replay(g_recs, [], imu, point, ""),
           "GNSS: updates + marginals": lambda: _replay(g_recs, [], imu, point, "gtsam"),
           "INS: updates + IMU": lambda: _replay(i_recs, i_spans, imu, pose_t, ""),
           "INS: updates + IMU + marginals": lambda: _replay(i_recs, i_spans, imu, pose_t, "gtsam"),
           "INS: ... + banded marginals": lambda: _replay(i_recs, i_spans, imu, pose_t, "banded")}
    ts = {name: [] for name in fns}
    for r in range(repeats):
        for name in (list(fns) if r % 2 == 0 else list(fns)[::-1]):
            t0 = time.process_time()
            fns[name]()
            ts[name].append(time.process_time() - t0)
    E = table.n_epochs
    t = {name: np.array(v) / E * 1e3 for name, v in ts.items()}  # ms/epoch per round
    med = {name: float(np.median(v)) for name, v in t.items()}
    print(f"\nGTSAM alone: each method's recorded factor graphs replayed into fresh smoothers, the INS's IMU spans"
          f" preintegrated natively ({repeats} interleaved rounds, ms/epoch):")
    for name, v in med.items():
        print(f"  {name:32s} {v:6.3f}")
    g_all, i_all = t["GNSS: updates + marginals"], t["INS: updates + IMU + marginals"]
    print(f"  GTSAM alone, INS / GNSS window: {np.median(i_all / g_all):.2f}x (updates alone"
          f" {np.median(t['INS: updates + IMU'] / t['GNSS: updates']):.2f}x, IMU preintegration included)")
    print(f"  each method / GTSAM alone on its own factors (GTSAM's marginals): fgo_window_huber"
          f" {np.median(t['fgo_window_huber'] / g_all):.2f}x, fgo_window_ins_huber {np.median(t['fgo_window_ins_huber'] / i_all):.2f}x")
    floor = med["INS: ... + banded marginals"]
    print(f"  2x fgo_window_huber = {2 * med['fgo_window_huber']:.3f} ms/epoch; GTSAM alone on the INS factors with the banded"
          f" marginal takes {floor:.3f}, leaving {2 * med['fgo_window_huber'] - floor:.3f} for the INS window's Python"
          f" (fgo_window_huber's Python over its GTSAM: {med['fgo_window_huber'] - med['GNSS: updates + marginals']:.3f})")
    print(f"  (replayed INS positions against the method's: max difference {same:.1e} m)")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--duration", type=float, default=240.0)
    ap.add_argument("--outage", type=float, default=25.0)
    ap.add_argument("--seeds", type=int, default=1)
    ap.add_argument("--repeats", type=int, default=5, help="alternating pairs of the speed comparison")
    ap.add_argument("--speed-only", action="store_true", help="canyon1 seed 1 only, then the speed ratios")
    a = ap.parse_args()
    if a.speed_only:
        last, _ = canyon("canyon1", 1, a.duration, a.outage)
        speed(*last, a.repeats)
        gtsam_alone(last[1], last[2], last[3], last[4], last[0].origin_ecef_m, a.repeats)
        return
    last, allrows = None, {}
    for preset in ("canyon1", "canyon2"):
        for seed in range(1, a.seeds + 1):
            last, rows = canyon(preset, seed, a.duration, a.outage)
            for r in rows:
                allrows.setdefault((preset, r[0]), []).append(r)
    print(f"\nmean over seeds 1-{a.seeds} (RMSE per drive, then averaged) [m]")
    print(f"{'preset':8s} {'method':32s} {'h_rmse':>7s} {'3d_rmse':>7s} {'h_rmse_out':>10s} {'h_max_out':>9s} {'solved':>7s}")
    for (preset, name), rs in allrows.items():
        m = np.array([[r[3], r[4], r[5], r[6], r[1] / r[2]] for r in rs])
        print(f"{preset:8s} {name:32s} {m[:, 0].mean():7.2f} {m[:, 1].mean():7.2f} {m[:, 2].mean():10.2f} {m[:, 3].mean():9.2f} {m[:, 4].mean():7.1%}")
    speed(*last, a.repeats)
    gtsam_alone(last[1], last[2], last[3], last[4], last[0].origin_ecef_m, a.repeats)


if __name__ == "__main__":
    main()
