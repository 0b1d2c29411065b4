"""TDCP (issue 10): speed of fgo_window_tdcp_* against fgo_window_* in the same process, and the real-drive table.

    .venv/bin/python benchmarks/bench_tdcp.py [--real] [--repeat 3] [--baseline DIR]

Simulated drive: 600 epochs, 15 satellites, phase 2 mm. Prints median (and
minimum) process CPU time and epochs/s per method (target of the graph issue: 1,000 epochs/s),
the TDCP share of it (slip detection), and with ``--real`` the TST 2019
table (2D/3D mean, RMSE, p95) with the TDCP coverage and slip causes.

``--baseline DIR``: a copy of an older ``fgnlos/graph`` folder (e.g.
``cp -r fgnlos/graph /tmp/graph_before`` before a change), imported as a
separate package and timed in the same interleaved rounds: prints its
epochs/s, the speed-up and the largest position difference per method.
"""

from __future__ import annotations

import argparse
import importlib.util
import json
import sys
import time
from pathlib import Path

import numpy as np

from fgnlos.gnss.cycle_slip import detect_slips
from fgnlos.graph import run_graph_detailed
from fgnlos.sim.synthetic_ranges import simulate_ranges


def _median_time(fn, repeat):
    """Median process CPU time [s] (one core; less disturbed by the shared machine's load than wall time)."""
    ts = []
    for _ in range(repeat):
        t0 = time.process_time()
        fn()
        ts.append(time.process_time() - t0)
    return float(np.median(ts))


def _load_baseline(folder: str):
    """The ``fgnlos/graph`` copy in ``folder`` as the package ``graph_baseline`` (its imports are relative)."""
    path = Path(folder).resolve()
    spec = importlib.util.spec_from_file_location("graph_baseline", path / "__init__.py", submodule_search_locations=[str(path)])
    mod = importlib.util.module_from_spec(spec)
    sys.modules["graph_baseline"] = mod
    spec.loader.exec_module(mod)
    return mod


def speed(repeat: int, baseline: str | None = None) -> None:
    sim = simulate_ranges(n_epochs=600, seed=3, sigma0_m=3.0, phase_sigma_m=0.002)
    t = sim.table
    wls = run_graph_detailed(t, "fgo_snapshot").solution
    E = t.n_epochs
    methods = ("fgo_window", "fgo_window_tdcp", "fgo_window_cauchy", "fgo_window_tdcp_cauchy", "fgo_batch", "fgo_batch_tdcp")
    runners = {"": run_graph_detailed}
    if baseline:
        runners["baseline"] = _load_baseline(baseline).run_graph_detailed
    # interleaved rounds, so that a burst of load on the shared machine hits every method alike
    times = {(r, m): [] for r in runners for m in methods}
    pos = {}
    for _ in range(repeat):
        for m in methods:
            for r, run in runners.items():
                t0 = time.process_time()
                pos[r, m] = run(t, m, init=wls).solution.pos_ecef_m
                times[r, m].append(time.process_time() - t0)
    print(f"simulated drive: {E} epochs, {len(t.epoch_idx)} rows; process CPU time, median (min) of {repeat} interleaved rounds")
    for m in methods:
        w, lo = float(np.median(times["", m])), float(np.min(times["", m]))
        plain = m.replace("_tdcp", "")
        ratio = f"  x{w / np.median(times['', plain]):.2f} of {plain}" if plain != m else ""
        print(f"  {m:24s} {w * 1e3:8.1f} ms ({lo * 1e3:6.1f})  {E / w:7.0f} epochs/s ({E / lo:5.0f}){ratio}")
        if baseline:
            wb = float(np.median(times["baseline", m]))
            d = float(np.nanmax(np.abs(pos["", m] - pos["baseline", m])))
            print(f"    baseline {wb * 1e3:8.1f} ms        {E / wb:7.0f} epochs/s  speed-up x{wb / w:.3f}  max |dpos| {d:.1e} m")
    d = _median_time(lambda: detect_slips(t, ref_pos_ecef_m=wls.pos_ecef_m), repeat)
    print(f"  detect_slips             {d * 1e3:8.1f} ms  ({d / E * 1e6:.0f} us/epoch)")


def real(repeat: int) -> None:
    from pathlib import Path

    from fgnlos.config import load_config
    from fgnlos.evaluation.metrics import errors_against_truth
    from fgnlos.pipeline import load_rinex_drive

    cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "urbannav_tst_20190428.yaml")
    _, _, table, wls, truth = load_rinex_drive(cfg)

    def row(name, sol, wall):
        e = errors_against_truth(sol, truth, 0.1)
        h, d = e.err_h_m, e.err_3d_m
        print(f"| {name:26s} | {np.nanmean(h):6.2f} | {np.sqrt(np.nanmean(h**2)):6.2f} | {np.nanpercentile(h, 95):6.2f} "
              f"| {np.nanmean(d):6.2f} | {np.sqrt(np.nanmean(d**2)):6.2f} | {np.nanpercentile(d, 95):6.2f} | {int(sol.solved.sum())} | {wall:5.2f} |")

    print("| method | 2D mean | 2D RMSE | 2D p95 | 3D mean | 3D RMSE | 3D p95 | solved | wall s |\n|---|---|---|---|---|---|---|---|---|")
    row("wls", wls, wls.wall_s)
    for m in ("fgo_window_cauchy", "fgo_window_tdcp", "fgo_window_tdcp_huber", "fgo_window_tdcp_cauchy", "fgo_window_tdcp_gemanmcclure",
              "fgo_batch_gnc", "fgo_batch_tdcp", "fgo_batch_tdcp_cauchy", "fgo_batch_tdcp_gnc"):
        t0 = time.perf_counter()
        r = run_graph_detailed(table, m, init=wls)
        row(m, r.solution, time.perf_counter() - t0)
    print(json.dumps(detect_slips(table).summary(table), indent=1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--real", action="store_true")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--baseline", help="folder with a copy of an older fgnlos/graph, timed in the same rounds")
    a = ap.parse_args()
    speed(a.repeat, a.baseline)
    if a.real:
        real(a.repeat)
