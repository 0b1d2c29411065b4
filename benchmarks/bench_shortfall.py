"""Cost of the delay-shortfall mixture (``nlos.shortfall_*``): the alternation's solves against one plain solve.

Run: .venv/bin/python benchmarks/bench_shortfall.py [--seconds 60] [--reps 5]
On simulated canyon2 (seed 1, LiDAR-only perception done once), each estimator
of the reflector correction is timed with the mixture and without it (the
baseline, in the same process); prints medians over ``--reps`` runs, their
ratio, and the number of solves the alternation took.
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from fgnlos.config import load_config
from fgnlos.drives.sim import load_sim
from fgnlos.methods import parse_method
from fgnlos.nlos.correction import apply_nlos
from fgnlos.nlos.shortfall import solve_with_shortfall
from fgnlos.run import nlos_settings, solve_method

CONFIGS = Path(__file__).resolve().parents[1] / "configs"
METHODS = ("wls_nc_reflector", "fgo_snapshot_nc_reflector", "fgo_window_nc_reflector_huber")


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=60.0)
    ap.add_argument("--reps", type=int, default=5)
    args = ap.parse_args()
    cfg = load_config(CONFIGS / "sim_canyon2.yaml", ["sim.seed=1", f"sim.duration_s={args.seconds:g}"])
    drive = load_sim(cfg, {"facades"}, progress=False)
    fac = drive.facades(drive, False)
    p, mode, _ = nlos_settings(cfg, "sim")
    a = apply_nlos(drive.table, fac, "reflector", p, mode=mode)
    plain = replace(a, shortfall=None)
    print(f"canyon2 seed 1, {drive.table.n_epochs} epochs, {int(a.shortfall_rows.sum())} corrected rows under the mixture")
    print(f"{'method':<32}{'plain [ms]':>12}{'mixture [ms]':>14}{'ratio':>8}{'solves':>8}")
    for name in METHODS:
        spec = parse_method(name)
        t_plain, t_mix = [], []
        for _ in range(args.reps):
            t0 = time.perf_counter()
            solve_method(spec, drive, a.table, cfg, plain)
            t_plain.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            solve_method(spec, drive, a.table, cfg, a)
            t_mix.append(time.perf_counter() - t0)
        n = []
        solve_with_shortfall(lambda t: (n.append(1), solve_method(spec, drive, t, cfg, plain))[1], a.table, a.shortfall_rows, a.shortfall)
        mp, mm = 1e3 * np.median(t_plain), 1e3 * np.median(t_mix)
        print(f"{name:<32}{mp:>12.1f}{mm:>14.1f}{mm / mp:>8.2f}{len(n):>8d}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
