"""FacadeMap.update on a simulated drive's own frames, with and without the podium step.

    PYTHONPATH=. .venv/bin/python benchmarks/bench_facade_map_podium.py [--canyon canyon2] [--seed 11]

Perceives every epoch of the preset's LiDAR-only drive (``configs/sim_<canyon>.yaml``,
far tops on, heights looked up at the true position: speed only), then feeds the frames to
``FacadeMap.update`` twice in this process: ``lidar.map.podium_tops`` on (the far
tops kept, podiums and set-back edges) and off. Prints the median and 90th
percentile us per epoch of each and their ratio. Target: <= 2 ms per epoch.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--canyon", default="canyon2")
    ap.add_argument("--seed", type=int, default=11)
    a = ap.parse_args(argv)
    import pymap3d

    from fgnlos.config import load_config
    from fgnlos.drives.sim import perception_settings
    from fgnlos.lidar.heights import PointHeightList
    from fgnlos.lidar.perception import detect_facades
    from fgnlos.lidar.transform import SensorPose
    from fgnlos.lidar.types import Facades
    from fgnlos.lidar.workers import nearest_frames
    from fgnlos.nlos.facade_map import FacadeMap, dead_reckon, noisy_odometer
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.params import SimParams
    from fgnlos.sweep import CONFIG_DIR

    cfg = load_config(CONFIG_DIR / f"sim_{a.canyon}.yaml", [f"sim.seed={a.seed}"])
    sim = simulate_drive(SimParams.from_dict(cfg["sim"]))
    st = perception_settings(cfg["lidar"])
    _, lat, lon, h = sim.height_list
    heights = PointHeightList(np.asarray(lat), np.asarray(lon), np.asarray(h))
    k_scan, has = nearest_frames(sim.lidar_times_s, sim.epoch_time_s, st.max_age_s)
    c = sim.city
    frames = []
    for k in range(sim.n_epochs):
        if not has[k]:
            frames.append(Facades.empty())
            continue
        p = sim.pos_enu_m[k]
        llh = pymap3d.enu2geodetic(p[0], p[1], p[2], c.origin_lat_deg, c.origin_lon_deg, c.origin_height_m)
        pose = SensorPose(heading_rad=float(sim.heading_meas_rad[k]), body_T_lidar=sim.body_T_lidar)
        frames.append(detect_facades(sim.lidar_scan(int(k_scan[k])), dataclasses.replace(st.params, far_tops=True),
                                     pose=pose, height_list=heights,
                                     receiver_llh=llh)[0])
    pos = dead_reckon(sim.epoch_time_s, noisy_odometer(sim.speed_mps, a.seed), sim.heading_meas_rad)
    res = {}
    for on in (True, False):
        m = FacadeMap(dataclasses.replace(st.mparams, podium_tops=on))
        ts, n_out = [], []
        for k, fr in enumerate(frames):
            t0 = time.perf_counter()
            out = m.update(float(sim.epoch_time_s[k]), pos[k], fr)
            ts.append(time.perf_counter() - t0)
            n_out.append(out.n)
        res[on] = (1e6 * np.median(ts), 1e6 * np.percentile(ts, 90), np.mean(n_out), len(m.top_z))
    n_tops = np.mean([0 if f.far_tops_enu_m is None else len(f.far_tops_enu_m) for f in frames])
    print(f"{a.canyon} seed {a.seed}: {len(frames)} epochs, {n_tops:.0f} far tops per frame")
    for on in (True, False):
        med, p90, n_out, cells = res[on]
        print(f"FacadeMap.update podium_tops={str(on):5s} median {med:7.1f} us/epoch  p90 {p90:7.1f} us  "
              f"{n_out:.1f} facades out  {cells} far-top cells kept (target <= 2000 us)")
    print(f"ratio on / off (median): {res[True][0] / res[False][0]:.2f}")


if __name__ == "__main__":
    main()
