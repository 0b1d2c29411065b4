"""A recorded 10-minute drive through reading, perception, NLOS and the robust window; time per stage.

    .venv/bin/python benchmarks/bench_record.py [--duration 600] [--dir DIR] [--workers 2] [--config configs/sim_canyon1.yaml]

Setup (not timed against the target): ``fgnlos record`` of the simulated
drive (600 GNSS epochs, one ~70k-point HDL-32E frame per epoch) into
``--dir`` (kept and reused when it already holds a recording). Then, from
the files alone:

1. reading: RINEX obs + nav, orbits, corrections, WLS (``load_rinex_drive``)
2. perception: the frame nearest each epoch read from its PCD and segmented
   (Algorithms 1-2, ``facades_per_epoch``, ``--workers`` processes)
3. NLOS: Algorithm 3 + the reflector-aware correction (``apply_nlos``)
4. ``fgo_window_nc_reflector_huber``: the fixed-lag window on the corrected table

Target: stages 1-4 in at most 60 s wall on the 2-core machine. Also printed:
PCD read time per frame (median of a separate pass over 50 frames) and
wls against the in-memory WLS of the same drive (max per-epoch difference).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default="configs/sim_canyon1.yaml")
    ap.add_argument("--duration", type=float, default=600.0)
    ap.add_argument("--dir", default="runs/bench_record")
    ap.add_argument("--workers", type=int, default=2)
    a = ap.parse_args()

    from fgnlos.config import dataclass_from_dict, load_config
    from fgnlos.graph import run_graph
    from fgnlos.io.recording import facades_per_epoch, heading_source, open_frames
    from fgnlos.lidar.heights import load_height_list
    from fgnlos.lidar.pcd import read_pcd
    from fgnlos.lidar.perception import PerceptionParams
    from fgnlos.nlos import NlosParams, apply_nlos
    from fgnlos.pipeline import load_rinex_drive
    from fgnlos.sim.record import _inmemory_fix, record_drive

    cfg = load_config(a.config, [f"sim.duration_s={a.duration}"])
    out = Path(a.dir)
    if not (out / "drive.yaml").exists():
        t0 = time.perf_counter()
        rec = record_drive(cfg, out, progress=False)
        print(f"setup: recorded {rec.n_epochs} epochs, {rec.n_frames} frames in {time.perf_counter() - t0:.1f} s "
              f"(simulate {rec.wall_s['simulate_s']:.1f} s, frames {rec.wall_s['lidar_s']:.1f} s)")
    rcfg = load_config(out / "drive.yaml")
    stages = {}
    t_all = time.perf_counter()
    t0 = time.perf_counter()
    obs, _nav, table, wls, _truth = load_rinex_drive(rcfg)
    stages["reading (RINEX, orbits, WLS)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    li = rcfg["lidar"]
    fr = open_frames(li["frames"], li["body_T_lidar"], gnss_span_s=(table.epoch_time_s[0], table.epoch_time_s[-1]))
    heading = heading_source(li["heading"], rcfg["data"]["truth"], li.get("heading_file"))
    prior, last = np.empty((table.n_epochs, 3)), obs.approx_pos_ecef_m
    for k in range(table.n_epochs):
        last = wls.pos_ecef_m[k] if wls.solved[k] else last
        prior[k] = last
    fac = facades_per_epoch(fr, table.epoch_time_s, heading, prior,
                            dataclass_from_dict(PerceptionParams, li.get("params") or {}, "lidar.params"),
                            load_height_list(li["height_list"]), float(li.get("max_age_s", 0.15)), workers=a.workers)
    stages[f"perception ({len(fr)} frames, {a.workers} workers)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    ncfg = dict(rcfg["nlos"])
    mode = ncfg.pop("mode", "skyplot")
    applied = apply_nlos(table, fac, "reflector", NlosParams.from_dict(ncfg, prefix="nlos"), mode=mode)
    stages["NLOS (detection + reflector correction)"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    sol = run_graph(applied.table, "fgo_window_huber", rcfg.get("graph") or {}, init=wls)
    stages["fgo_window_nc_reflector_huber"] = time.perf_counter() - t0
    total = time.perf_counter() - t_all
    for name, s in stages.items():
        print(f"{name:<45} {s:8.2f} s")
    print(f"{'total (target <= 60 s)':<45} {total:8.2f} s   {table.n_epochs} epochs, "
          f"{int(applied.n_corrected.sum())} rows corrected, {int(sol.solved.sum())} epochs solved")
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
