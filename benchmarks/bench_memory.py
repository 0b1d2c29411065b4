"""Peak memory of `wls` and `fgo_window` on a 10-minute vs a 2-hour simulated drive (issue 9).

    .venv/bin/python benchmarks/bench_memory.py [--methods wls,fgo_window] [--repeat 1] [--top 0]

Each (method, duration) runs in a fresh subprocess so that peaks do not mix.
Reported per run:

* ``table``: size of the input RangeTable (inherently O(epochs); held
  before the call, so not in the peak);
* ``output``: the returned Solution's arrays (inherently O(epochs));
* ``peak``: tracemalloc peak of the solver call above what was held before
  it (Python and numpy allocations; GTSAM's C++ heap is not traced);
* ``working set`` = peak - output: what the estimator itself needs. The
  window is bounded when this does not grow with the drive: the ratio
  2 h / 10 min is the number to watch (target: within 20%);
* ``rss growth``: the largest resident set size sampled (every 2 ms, a
  thread) during the solver call minus the RSS before it: this one does see
  GTSAM's C++ allocations (smoother, key/timestamp maps), at page
  granularity and including freed memory the allocator keeps;
* ``maxrss``: the process's ru_maxrss (simulation and WLS included).

``--top N`` prints the N largest allocation sites alive at the end of the call (the
snapshot is taken at the end of the solver call, outputs included).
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
import json, os, resource, sys, threading, time, tracemalloc
import numpy as np
from fgnlos.sim.synthetic_ranges import simulate_ranges
from fgnlos.gnss.wls import solve_wls
method, n, top = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
PAGE = os.sysconf("SC_PAGE_SIZE")
def rss():
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * PAGE
d = simulate_ranges(n_epochs=n, seed=3)
table = d.table
table_mb = sum(v.nbytes for o in (table, table.nlos, table.truth) if o is not None for v in vars(o).values() if isinstance(v, np.ndarray)) / 1e6
init = solve_wls(table) if method != "wls" else None
if method != "wls":
    from fgnlos.graph import run_graph
    run_graph(simulate_ranges(n_epochs=30, seed=3).table, method, {}, init=None)  # warm imports
run = (lambda: solve_wls(table)) if method == "wls" else (lambda: run_graph(table, method, {}, init=init))
peak_rss = [0]
stop = threading.Event()
def sample():
    while not stop.is_set():
        peak_rss[0] = max(peak_rss[0], rss())
        time.sleep(0.002)
tracemalloc.start(10 if top else 1)
base = tracemalloc.get_traced_memory()[0]
rss0 = rss()
th = threading.Thread(target=sample, daemon=True)
th.start()
t0 = time.perf_counter()
sol = run()
wall = time.perf_counter() - t0
stop.set(); th.join()
cur, peak = tracemalloc.get_traced_memory()
if top:
    snap = tracemalloc.take_snapshot()
    for st in snap.statistics("traceback")[:top]:
        print(f"# {st.size / 1e6:7.3f} MB  {st.count:7d} blocks  " + " <- ".join(f"{Path(fr.filename).name}:{fr.lineno}" for fr in list(st.traceback)[-4:][::-1]), file=sys.stderr)
tracemalloc.stop()
out_mb = sum(v.nbytes for v in vars(sol).values() if isinstance(v, np.ndarray)) / 1e6
out_mb += sum(v.nbytes for v in sol.clock_m.values()) / 1e6
print(json.dumps({"method": method, "epochs": n, "rows": int(len(table.sat)), "table_mb": table_mb,
                  "peak_mb": (peak - base) / 1e6, "output_mb": out_mb, "solved": int(sol.solved.sum()),
                  "rss_growth_mb": max(peak_rss[0] - rss0, 0) / 1e6,
                  "maxrss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1e3, "wall_s": wall}))
""".replace("from fgnlos.sim.synthetic_ranges", "from pathlib import Path\nfrom fgnlos.sim.synthetic_ranges")

KEYS = ("peak_mb", "output_mb", "table_mb", "rss_growth_mb", "maxrss_mb", "wall_s", "solved")


def run(method: str, n: int, top: int = 0) -> dict:
    r = subprocess.run([sys.executable, "-c", CHILD, method, str(n), str(top)], capture_output=True, text=True, cwd=ROOT)
    if r.returncode:
        raise SystemExit(r.stderr)
    if top:
        print(f"--- {method}, {n} epochs: largest allocations alive at the end of the call")
        print(r.stderr.replace("# ", "  "), end="")
    return json.loads(r.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--methods", default="wls,fgo_window")
    ap.add_argument("--repeat", type=int, default=1)
    ap.add_argument("--top", type=int, default=0, help="print the N largest allocation sites (first repeat)")
    a = ap.parse_args()
    for method in a.methods.split(","):
        res = {}
        for label, n in (("10 min", 600), ("2 h", 7200)):
            runs = [run(method, n, a.top if i == 0 else 0) for i in range(a.repeat)]
            res[label] = r = {k: statistics.median(x[k] for x in runs) for k in KEYS}
            print(f"{method:>11} {label:>6}: working set {r['peak_mb'] - r['output_mb']:6.2f} MB (tracemalloc peak {r['peak_mb']:6.2f} MB "
                  f"- output {r['output_mb']:.2f} MB), rss growth {r['rss_growth_mb']:5.1f} MB, input table {r['table_mb']:.1f} MB, "
                  f"process maxrss {r['maxrss_mb']:.0f} MB, {r['wall_s']:.2f} s, {r['solved']:.0f} solved")
        s, l = res["10 min"], res["2 h"]
        print(f"{method:>11} ratio 2 h / 10 min (epochs x12): working set {(l['peak_mb'] - l['output_mb']) / max(s['peak_mb'] - s['output_mb'], 1e-9):.2f}, "
              f"tracemalloc peak {l['peak_mb'] / s['peak_mb']:.2f}, rss growth {l['rss_growth_mb'] / max(s['rss_growth_mb'], 1e-9):.2f}, "
              f"maxrss {l['maxrss_mb'] / s['maxrss_mb']:.2f}")


if __name__ == "__main__":
    main()
