"""Peak memory of `wls` and `fgo_window` on a 10-minute vs a 2-hour simulated drive.

    .venv/bin/python benchmarks/bench_memory.py [--methods wls,fgo_window] [--repeat 1]

Each (method, duration) runs in a fresh subprocess so that peaks do not mix.
Reported per run: the tracemalloc peak of the solver call above the memory
held before it (input table included in "before"), the size of the input
RangeTable, and the process's ru_maxrss. The window is bounded when the
solver's peak grows with the output only (a few arrays per epoch), not with
the graph: the ratio 2 h / 10 min of (peak - output) is the number to watch
(target: within 20%).
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

CHILD = r"""
import json, resource, sys, time, tracemalloc
import numpy as np
from fgnlos.graph.synthetic import simulate_drive
from fgnlos.gnss.wls import solve_wls
method, n = sys.argv[1], int(sys.argv[2])
d = simulate_drive(n_epochs=n, seed=3)
table = d.table
table_mb = sum(v.nbytes for v in vars(table).values() if isinstance(v, np.ndarray)) / 1e6
init = solve_wls(table) if method != "wls" else None
if method == "fgo_window":
    from fgnlos.graph import run_graph
    run_graph(simulate_drive(n_epochs=30, seed=3).table, "fgo_window", {}, init=None)  # warm imports
tracemalloc.start()
base = tracemalloc.get_traced_memory()[0]
t0 = time.perf_counter()
if method == "wls":
    sol = solve_wls(table)
else:
    sol = run_graph(table, method, {}, init=init)
wall = time.perf_counter() - t0
cur, peak = tracemalloc.get_traced_memory()
out_mb = sum(v.nbytes for v in vars(sol).values() if isinstance(v, np.ndarray)) / 1e6
out_mb += sum(v.nbytes for v in sol.clock_m.values()) / 1e6
print(json.dumps({"method": method, "epochs": n, "rows": int(len(table.sat)), "table_mb": table_mb,
                  "peak_mb": (peak - base) / 1e6, "output_mb": out_mb, "solved": int(sol.solved.sum()),
                  "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3, "wall_s": wall}))
"""


def run(method: str, n: int) -> dict:
    r = subprocess.run([sys.executable, "-c", CHILD, method, str(n)], capture_output=True, text=True, cwd=ROOT, check=True)
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--methods", default="wls,fgo_window")
    ap.add_argument("--repeat", type=int, default=1)
    a = ap.parse_args()
    for method in a.methods.split(","):
        res = {}
        for label, n in (("10 min", 600), ("2 h", 7200)):
            runs = [run(method, n) for _ in range(a.repeat)]
            res[label] = {k: statistics.median(r[k] for r in runs) for k in ("peak_mb", "output_mb", "table_mb", "maxrss_mb", "wall_s", "solved")}
            r = res[label]
            print(f"{method:>11} {label:>6}: solver peak {r['peak_mb']:7.2f} MB (output {r['output_mb']:.2f} MB, input table "
                  f"{r['table_mb']:.1f} MB), process maxrss {r['maxrss_mb']:.0f} MB, {r['wall_s']:.2f} s, {r['solved']:.0f} solved")
        s, l = res["10 min"], res["2 h"]
        print(f"{method:>11} ratio 2 h / 10 min: solver peak {l['peak_mb'] / s['peak_mb']:.2f}, "
              f"peak minus output {(l['peak_mb'] - l['output_mb']) / max(s['peak_mb'] - s['output_mb'], 1e-9):.2f}, "
              f"maxrss {l['maxrss_mb'] / s['maxrss_mb']:.2f} (epochs x12)")


if __name__ == "__main__":
    main()
