"""Building-map speed: ray queries per epoch, and the map-aided window against the plain one.

Run: PYTHONPATH=. .venv/bin/python benchmarks/bench_map.py [--repeat 5]
Prints medians:
  1. one receiver position, 20 satellites, a city of 40 buildings (7 edges each,
     TST's mean) within 100 m: STRtree query + ray test, us per epoch (target <= 100 us);
  2. the same against the 81 candidates of the 10 m / 2 m disc the map methods use;
  3. on the shared TST drive (if present): fgo_window_tdcp_cauchy and
     fgo_window_ne_tdcp_cauchy in the same process, and their time ratio
     (target: the map-aided window at least half as fast, ratio <= 2);
  4. LiDAR + noisy map on a simulated canyon 1 drive (60 s): what the map adds to the LiDAR
     facades per epoch (registration, Algorithm 2's map heights, the map's walls;
     ``metrics.json`` ``facade_source.combine_ms_per_epoch``) against the per-frame
     perception of the same run.
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from fgnlos.maps.candidates import disc_offsets, visibility
from fgnlos.maps.model import Building, BuildingMap


def city(rng, n=40, radius_m=100.0) -> BuildingMap:
    """n heptagonal footprints 8-14 m across, 15-120 m tall, centres 12-100 m from the origin."""
    bs = []
    for i in range(n):
        r, a = rng.uniform(12, radius_m), rng.uniform(0, 2 * np.pi)
        c = np.array([r * np.sin(a), r * np.cos(a)])
        ang = np.sort(rng.uniform(0, 2 * np.pi, 7))
        ring = c + rng.uniform(4, 7) * np.stack([np.cos(ang), np.sin(ang)], 1)
        bs.append(Building(f"b{i}", np.vstack([ring, ring[:1]]), float(rng.uniform(15, 120)), 0.0, "bench"))
    return BuildingMap(22.3, 114.17, bs)


def median_us(fn, n):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ts))


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=5)
    args = ap.parse_args()
    rng = np.random.default_rng(1)
    m = city(rng)
    p = np.array([0.0, 0.0, 2.0])
    az = rng.uniform(0, 2 * np.pi, 20)
    el = np.radians(rng.uniform(15, 85, 20))
    reach = m.reach_m(p[2], np.radians(15.0))

    def one():
        m.blocked_at(p, az, el, m.edges_near(p[:2], reach))

    off = disc_offsets(10.0, 2.0)

    def disc():
        visibility(m, p, az, el, off)

    one(), disc()
    print(f"map: {len(m.buildings)} buildings, {len(m.ax)} edges within 100 m; 20 satellites per epoch")
    print(f"  ray test at one position (STRtree + azimuth-span test): median {median_us(one, 200):.0f} us per epoch (target <= 100 us)")
    print(f"  ray test over {len(off)} candidates (10 m disc, 2 m grid): median {median_us(disc, 200):.0f} us per epoch")
    lidar_map(args.repeat)
    try:
        from fgnlos.config import load_config
        from fgnlos.pipeline import load_rinex_drive
        from fgnlos.graph import run_graph
        from fgnlos.nlos.map_methods import facade_map, solve_map_method
        from pathlib import Path

        cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "urbannav_tst_20190428_map.yaml")
        if not Path(cfg["data"]["obs"]).exists():
            raise FileNotFoundError(cfg["data"]["obs"])
    except FileNotFoundError as e:
        print(f"TST drive not found ({e}): window comparison skipped")
        return
    _, _, table, wls, truth = load_rinex_drive(cfg)
    bmap = facade_map(cfg)
    run_graph(table, "fgo_window_tdcp_cauchy", cfg["graph"], init=wls)  # warm-up (imports)
    solve_map_method(cfg, table, wls, "fgo_window_ne_tdcp_cauchy", bmap)
    tp, ta = [], []
    for _ in range(args.repeat):  # interleaved: both see the same machine load
        t0 = time.perf_counter(); run_graph(table, "fgo_window_tdcp_cauchy", cfg["graph"], init=wls); tp.append(time.perf_counter() - t0)
        t0 = time.perf_counter(); solve_map_method(cfg, table, wls, "fgo_window_ne_tdcp_cauchy", bmap); ta.append(time.perf_counter() - t0)
    a, b = float(np.median(tp)), float(np.median(ta))
    E = table.n_epochs
    print(f"TST drive, {E} epochs, medians of {args.repeat}:")
    print(f"  fgo_window_tdcp_cauchy     {a:.3f} s ({E / a:.0f} epochs/s)")
    print(f"  fgo_window_ne_tdcp_cauchy  {b:.3f} s ({E / b:.0f} epochs/s)")
    print(f"  map-aided / plain time ratio {b / a:.2f} (target <= 2.0)")


def lidar_map(repeat: int) -> None:
    """Part 4 of the module docstring: medians over ``repeat`` seeds."""
    from pathlib import Path

    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    comb, perc = [], []
    for seed in range(1, repeat + 1):
        cfg = load_config(Path(__file__).resolve().parents[1] / "configs" / "sim_canyon1_map.yaml",
                          [f"sim.seed={seed}", "sim.duration_s=60", "methods=wls_nc_reflector", "output.figures=false"])
        m = run_config(cfg, None, progress=False).metrics
        n = m["facade_source"]["epochs_aligned"] or 1
        comb.append(m["facade_source"]["combine_ms_per_epoch"])
        perc.append(1e3 * m["preprocess_s"]["perception_s"] / n)
    c, q = float(np.median(comb)), float(np.median(perc))
    print(f"LiDAR + noisy map, canyon 1, 60 s, seeds 1-{repeat}: the map's part {c:.2f} ms per epoch (CPU), "
          f"whole facade provider {q:.1f} ms per epoch (wall), map share {c / q:.0%}")


if __name__ == "__main__":
    main()
