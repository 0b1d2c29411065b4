"""In-memory against recorded run of a preset with the facade map and the window prior (lidar.map_s, lidar.prior).

    PYTHONPATH=$PWD nice .venv/bin/python benchmarks/bench_record_map.py sim_canyon1 SEED DURATION_S [KEY=VALUE ...] [--rec KEY=VALUE ...]

Records the simulated drive (``fgnlos record``, kept in /tmp/fgnlos_bench_record_map/ for reruns) and runs
``wls`` and ``wls_nc_reflector`` in memory and from ``drive.yaml``. It prints, for each run, recall_over_2m and
precision of the reflector detection, and wls_nc_reflector / wls mean horizontal error. A recording has no NLOS
labels, so its rows are matched to the simulator's labels by (epoch time, satellite). It also prints the recorded
odometer's speed and heading error against the simulator (fgnlos.drives.odometry.recorded_odometer).
Settings after ``--rec`` go to the recorded run only (e.g. ``lidar.heading_file=`` to use the IMU yaw).
"""

import shutil
import sys
import time
from pathlib import Path

import numpy as np

from fgnlos.config import load_config
from fgnlos.evaluation.metrics import nlos_recall_groups
from fgnlos.pipeline import run_config
from fgnlos.sim.record import record_drive

ROOT = Path(__file__).resolve().parents[1]
METHODS = "wls,wls_nc_reflector"


def _stats(res, labels, name):
    t = res.extras["applied"]["reflector"].table
    rows = np.flatnonzero(res.extras["drive"].table.usable)
    kd = np.array([labels[(round(float(t.epoch_time_s[t.epoch_idx[r]]), 3), t.sat[r])] for r in rows])
    flag = t.nlos.flag[rows]
    g = nlos_recall_groups(flag, kd[:, 0].astype(int), kd[:, 1])
    prec = np.sum(flag & (kd[:, 0] != 0)) / max(1, flag.sum())
    m = res.metrics["methods"]
    ratio = m["wls_nc_reflector"]["h_mean_m"] / m["wls"]["h_mean_m"]
    print(f"{name:9s} recall_over_2m {g['recall_over_2m']:.4f} precision {prec:.4f} wls {m['wls']['h_mean_m']:.2f} "
          f"wls_nc_reflector {m['wls_nc_reflector']['h_mean_m']:.2f} ratio {ratio:.3f}")
    return g["recall_over_2m"], ratio


def main(argv):
    preset, seed, dur = argv[0], int(argv[1]), float(argv[2])
    extra = argv[3:]
    rec_only = extra[extra.index("--rec") + 1:] if "--rec" in extra else []
    extra = extra[:extra.index("--rec")] if "--rec" in extra else extra
    cfg = load_config(ROOT / "configs" / f"{preset}.yaml",
                      [f"sim.seed={seed}", f"sim.duration_s={dur}", "methods=" + METHODS, "output.figures=false"] + extra)
    out = Path(f"/tmp/fgnlos_bench_record_map/{preset}_{seed}_{int(dur)}")
    if not (out / "drive.yaml").exists():
        shutil.rmtree(out, ignore_errors=True)
        t0 = time.perf_counter()
        record_drive(cfg, out, progress=False)
        print(f"record {time.perf_counter() - t0:.1f} s")
    t0 = time.perf_counter()
    mem = run_config(cfg, None, progress=False)
    tm = time.perf_counter() - t0
    rcfg = load_config(out / "drive.yaml", ["methods=" + METHODS] + [s for s in extra if s.startswith("lidar.")] + rec_only)
    t0 = time.perf_counter()
    rec = run_config(rcfg, None, progress=False)
    tr = time.perf_counter() - t0
    sim = mem.extras["drive"].source
    labels = {(round(float(sim.ranges.epoch_time_s[e]), 3), s): (k, d) for e, s, k, d in
              zip(sim.ranges.epoch_idx, sim.ranges.sat, sim.labels.kind, sim.labels.delay_m)}
    print(f"{preset} seed {seed} {dur:g} s {' '.join(extra + rec_only)}: in-memory {tm:.1f} s, recorded {tr:.1f} s")
    a = _stats(mem, labels, "in-memory")
    b = _stats(rec, labels, "recorded")
    print(f"difference recall {b[0] - a[0]:+.4f} ratio {b[1] - a[1]:+.4f}")
    from fgnlos.drives.odometry import recorded_odometer
    from fgnlos.io.recording import read_heading_csv

    hf = rcfg["lidar"].get("heading_file")
    odo = recorded_odometer(rcfg, rec.extras["drive"], read_heading_csv(hf) if hf else None)
    wrap = np.degrees(np.angle(np.exp(1j * (odo.heading_rad - sim.heading_rad))))
    e = odo.speed_mps - sim.speed_mps
    print(f"odometer {odo.source}: speed error mean {e.mean():+.4f} sd {e.std():.4f} max {np.abs(e).max():.3f} m/s; "
          f"heading error sd {wrap.std():.3f} max {np.abs(wrap).max():.3f} deg")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
