"""Wall time of `fgnlos batch` over simulated drives: 1 vs 2 local workers (and a Dask LocalCluster).

    .venv/bin/python benchmarks/bench_batch.py [n_drives] [duration_s]

Prints the median of 3 repeats for each way of running and the ratio to 1 worker.
"""

from __future__ import annotations

import statistics
import sys
import time

from fgnlos.batch import comparison_rows, expand_jobs, run_jobs, table_csv


def main():
    n = int(sys.argv[1]) if len(sys.argv) > 1 else 20
    dur = float(sys.argv[2]) if len(sys.argv) > 2 else 60.0
    jobs = expand_jobs(["configs/sim_canyon1.yaml"], [f"sim.duration_s={dur}", "methods=wls,wls_nc,fgo_window_huber,fgo_window_nc_huber"], f"1-{n}")
    modes = [("1 worker", 1, None), ("2 workers", 2, None)]
    try:
        import dask.distributed  # noqa: F401

        modes.append(("dask local x2", 2, "local"))
    except ImportError:
        pass
    med, tables = {}, {}
    for name, w, d in modes:
        ts = []
        for _ in range(3):
            t0 = time.perf_counter()
            m = run_jobs(jobs, workers=w, dask=d, progress=False)
            ts.append(time.perf_counter() - t0)
        tables[name] = table_csv(comparison_rows(jobs, m))
        med[name] = statistics.median(ts)
        print(f"{name:<14} median {med[name]:.2f} s over 3 runs ({n} drives x {dur:.0f} s)  ratio to 1 worker {med[name] / med['1 worker']:.2f}")
    print("tables identical:", len(set(tables.values())) == 1)


if __name__ == "__main__":
    main()
