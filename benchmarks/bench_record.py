"""A recorded 10-minute drive through reading, perception, NLOS and the robust window; time per stage.

    .venv/bin/python benchmarks/bench_record.py [--duration 600] [--dir DIR] [--workers 2] [--config configs/sim_canyon1.yaml]

Setup (not timed against the target): ``fgnlos record`` of the simulated
drive (600 GNSS epochs, one ~70k-point HDL-32E frame per epoch) into
``--dir`` (kept and reused when it already holds a recording). Then the run
of ``fgnlos run DIR/drive.yaml --set methods=fgo_window_nc_reflector_huber``
(``fgnlos.pipeline.run_config``, no output files), its stages as the loop
reports them (``metrics.json`` ``preprocess_s`` and ``wall_s``):

1. reading: RINEX obs + nav, orbits, corrections, WLS
2. perception: the frame nearest each epoch read from its PCD and segmented
   (Algorithms 1-2, ``lidar.workers`` = ``--workers`` processes)
3. NLOS: Algorithm 3 + the reflector-aware correction
4. ``fgo_window_nc_reflector_huber``: the fixed-lag window on the corrected table

Target: the whole run in at most 60 s wall on the 2-core machine. Also printed:
PCD read time per frame (median of a separate pass over 50 frames) and
wls against the in-memory WLS of the same drive (max per-epoch difference).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one thread per worker process: the workers are the parallelism

import argparse  # noqa: E402
import resource  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/sim_canyon1.yaml")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--dir", default="runs/bench_record")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()

    from fgnlos.config import load_config
    from fgnlos.io.recording import open_frames
    from fgnlos.lidar.pcd import read_pcd
    from fgnlos.pipeline import load_rinex_drive, run_config
    from fgnlos.sim.record import _inmemory_fix, record_drive

    cfg = load_config(a.config, [f"sim.duration_s={a.duration}"])
    out = Path(a.dir)
    if not (out / "drive.yaml").exists():
        t0 = time.perf_counter()
        rec = record_drive(cfg, out, progress=False)
        print(f"setup: recorded {rec.n_epochs} epochs, {rec.n_frames} frames in {time.perf_counter() - t0:.1f} s "
              f"(simulate {rec.wall_s['simulate_s']:.1f} s, frames {rec.wall_s['lidar_s']:.1f} s)")
    method = "fgo_window_nc_reflector_huber"
    rcfg = load_config(out / "drive.yaml", [f"methods={method}", f"lidar.workers={a.workers}", "output.figures=false"])
    cpu0 = resource.getrusage(resource.RUSAGE_SELF).ru_utime + resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime
    t_all = time.perf_counter()
    res = run_config(rcfg, None, progress=False)  # the run loop of 'fgnlos run DIR/drive.yaml', no output files
    total = time.perf_counter() - t_all
    cpu = resource.getrusage(resource.RUSAGE_SELF).ru_utime + resource.getrusage(resource.RUSAGE_CHILDREN).ru_utime - cpu0
    pre = res.metrics.get("preprocess_s", {})
    stages = {"reading (RINEX, orbits, corrections, WLS)": pre.get("read_and_wls_s"),
              f"perception (PCD read + Algorithms 1-2, {a.workers} workers)": pre.get("perception_s"),
              "NLOS (detection + reflector correction)": pre.get("apply_nlos_s"),
              method: res.metrics["methods"][method]["wall_s"]}
    for name, s in stages.items():
        print(f"{name:<58} {s:8.2f} s")
    sol = res.solutions[0]
    print(f"{'total wall of the run (target <= 60 s)':<58} {total:8.2f} s   {len(sol.epoch_time_s)} epochs, "
          f"{int(np.nansum(sol.n_corrected))} rows corrected, {int(sol.solved.sum())} epochs solved")
    print(f"CPU time of the run (this process + perception workers): {cpu:.1f} s; load average now "
          f"{os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (the wall time above depends on it)")
    _obs, _nav, table, wls, _truth = load_rinex_drive(rcfg)
    li = rcfg["lidar"]
    fr = open_frames(li["frames"], li["body_T_lidar"])
    reads = []
    for i in np.linspace(0, len(fr) - 1, min(50, len(fr))).astype(int):
        t0 = time.perf_counter()
        pts = read_pcd(fr._load.files[i]).xyz_m if hasattr(fr._load, "files") else fr.points(i)
        reads.append(time.perf_counter() - t0)
    print(f"PCD read: median {1e3 * np.median(reads):.1f} ms per frame ({len(pts)} points)")
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.params import SimParams

    mem = _inmemory_fix(simulate_drive(SimParams.from_dict(cfg["sim"])), cfg)
    d = np.linalg.norm(mem.pos_ecef_m - wls.pos_ecef_m, axis=1)
    print(f"wls recorded vs in-memory: max {1e3 * np.nanmax(d):.2f} mm, median {1e3 * np.nanmedian(d):.2f} mm")
    return 0 if total <= 60.0 else 1


if __name__ == "__main__":
    sys.exit(main())
