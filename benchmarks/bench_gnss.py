"""GNSS core speed: decoding the UrbanNav obs + nav files and WLS over all 1,760 epochs,
against RTKLIB (pyrtklib: readrnx + pntpos) in the same process, and the CLI end to end.

Run: .venv/bin/python benchmarks/bench_gnss.py   (medians of N runs; machine is noisy)
"""

from __future__ import annotations

import statistics
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from fgnlos.datasets import TST_2019, data_path  # noqa: E402
from fgnlos.gnss.measurements import MeasurementParams, build_range_table  # noqa: E402
from fgnlos.gnss.rinex_nav import read_nav  # noqa: E402
from fgnlos.gnss.rinex_obs import read_obs  # noqa: E402

N = 7


def median_time(fn, n=N):
    ts = []
    out = None
    for _ in range(n):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), out


def main() -> int:
    d = data_path(TST_2019)
    if not d.exists():
        print(f"shared data missing at {d}")
        return 1
    obs_p = d / "COM3_190428_124409.obs"
    nav_p = [d / "hksc1180.19n", d / "hksc1180.19b"]
    t_obs, obs = median_time(lambda: read_obs(obs_p))
    t_nav, nav = median_time(lambda: read_nav(nav_p))
    t_wls, (table, wls) = median_time(lambda: build_range_table(obs, nav, MeasurementParams()))
    n_ep = obs.n_epochs
    ours = t_obs + t_nav + t_wls
    print(f"decode obs ({obs_p.stat().st_size / 1e6:.1f} MB, {len(obs.sat)} rows): median {t_obs * 1e3:.1f} ms (target <= 300 ms)")
    print(f"decode nav (2 files): median {t_nav * 1e3:.1f} ms")
    print(f"orbits + corrections + WLS, {n_ep} epochs: median {t_wls * 1e3:.1f} ms = {t_wls / n_ep * 1e6:.1f} us/epoch, "
          f"{int(wls.solution.solved.sum())} solved")
    try:
        from fgnlos.evaluation.peers import rtklib_spp

        rts = [rtklib_spp(obs_p, nav_p) for _ in range(3)]
        r_read = statistics.median(r.read_s for r in rts)
        r_spp = statistics.median(r.solve_s for r in rts)
        print(f"RTKLIB (pyrtklib) readrnx: median {r_read * 1e3:.1f} ms; pntpos loop {r_spp * 1e3:.1f} ms = {r_spp / n_ep * 1e6:.1f} us/epoch")
        print(f"ratio fgnlos/RTKLIB in-process: decode {(t_obs + t_nav) / r_read:.2f}x, per-epoch solve {t_wls / r_spp:.2f}x, "
              f"total {ours / (r_read + r_spp):.2f}x (below 1 = fgnlos faster)")
    except ImportError:
        print("pyrtklib not installed: no in-process RTKLIB baseline")
    cli = [str(ROOT / ".venv" / "bin" / "fgnlos"), "run", str(ROOT / "configs" / "urbannav_tst_20190428.yaml"), "-q",
           "--out", "/tmp/fgnlos_bench_cli", "--set", "data.tow_start=", "--set", "data.tow_end=", "--set", "output.figures=false",
           "--set", "methods=wls"]
    ts = []
    for _ in range(5):
        t0 = time.perf_counter()
        subprocess.run(cli, check=True, capture_output=True)
        ts.append(time.perf_counter() - t0)
    print(f"CLI end to end, whole {n_ep}-epoch file, no figures (incl. Python start-up and imports): median {statistics.median(ts):.2f} s "
          f"(RTKLIB CLI 0.40 s in facts.md; ratio {statistics.median(ts) / 0.40:.2f}x, target <= 2x)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
