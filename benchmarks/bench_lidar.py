"""LiDAR chain speed: preprocessing to skyplot edges (reading excluded), per frame.

    .venv/bin/python benchmarks/bench_lidar.py [--reps 15]

Prints per-stage medians over repetitions for the real UrbanNav frame 2.pcd
(if the shared data is present) and for synthetic HDL-32E frames (0.16 deg
azimuth step, ~65k points), on one thread, and the ratio of the whole chain
against the bare voxel-grid + KD-tree clustering baseline run in the same
process. Target: <= 25 ms per frame (median over the frames).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")  # one core

import argparse  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from fgnlos.datasets import LIDAR_FRAMES, data_path  # noqa: E402
from fgnlos.lidar.pcd import read_pcd  # noqa: E402
from fgnlos.lidar.perception import PerceptionParams, perceive  # noqa: E402
from fgnlos.lidar.preprocess import voxel_centroids  # noqa: E402


def _frames():
    from tests.lidar.synthetic import Box, scan, wall

    out = {}
    real = data_path(LIDAR_FRAMES, "2.pcd")
    if real.exists():
        out["real 2.pcd"] = read_pcd(real).xyz_m
    else:
        print(f"(no real frame at {real}; synthetic only)")
    step = 0.16
    out["syn canyon"] = scan([wall(-40, 8, 40, 8, 30.0), wall(-40, -10, 40, -10, 20.0)], az_step_deg=step)
    out["syn corner"] = scan([wall(-30, 8, 20, 8, 18.0), wall(20, -15, 20, 8, 30.0)], az_step_deg=step)
    rng = np.random.default_rng(4)
    clutter = [Box(float(x), float(y), -2.0, 4.5, 1.8, 1.5, float(rng.uniform(0, 3)))
               for x, y in rng.uniform(-30, 30, (12, 2)) if abs(y) > 3 and abs(y) < 7]
    out["syn bus+cars"] = scan([wall(-40, -10, 40, -10, 25.0), wall(-40, 9, 40, 9, 40.0),
                                Box(0, -6, -2.0, 12.0, 2.5, 4.4)] + clutter, az_step_deg=step)
    return out


def _baseline(xyz, p):
    """The bare reference: voxel grid, then Algorithm 1 as KD-tree radius pairs and
    scipy's connected components (fixed here, so that speed-ups of the chain's
    own clustering show in the ratio)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components
    from scipy.spatial import cKDTree

    c, n, _ = voxel_centroids(xyz, p.voxel_m)
    m = len(c)
    pairs = cKDTree(c).query_pairs(p.r_search_m, output_type="ndarray")
    connected_components(coo_matrix((np.ones(len(pairs), np.int8), (pairs[:, 0], pairs[:, 1])), shape=(m, m)),
                         directed=False)


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=15)
    a = ap.parse_args()
    p = PerceptionParams()
    frames = _frames()
    perceive(next(iter(frames.values())), p)  # warm imports
    stages = ["clean_s", "ground_s", "voxel_s", "cluster_s", "surfaces_s", "heights_s", "transform_s"]
    print(f"{'frame':<14}{'points':>8}" + "".join(f"{s[:-2]:>10}" for s in stages)
          + f"{'total':>10}{'baseline':>10}{'ratio':>7}{'walls':>6}   [ms, median of {a.reps}]")
    totals, ratios = [], []
    for name, xyz in frames.items():
        rows, base = [], []
        for _ in range(a.reps):
            r = perceive(xyz, p, 0.0)
            rows.append([getattr(r.times, s) for s in stages] + [r.times.total_s])
            t0 = time.perf_counter()
            _baseline(xyz, p)
            base.append(time.perf_counter() - t0)
        med = np.median(np.array(rows), axis=0) * 1e3
        b = np.median(base) * 1e3
        totals.append(med[-1])
        ratios.append(med[-1] / b)
        print(f"{name:<14}{len(xyz):>8}" + "".join(f"{v:>10.1f}" for v in med[:-1])
              + f"{med[-1]:>10.1f}{b:>10.1f}{med[-1] / b:>7.2f}{len(r.surfaces):>6}")
    print(f"median over frames: {np.median(totals):.1f} ms per frame (target <= 25), "
          f"median ratio to the baseline {np.median(ratios):.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
