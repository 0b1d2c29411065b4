"""Simulation speed: whole default drives, propagation per epoch, LiDAR per frame (medians).

Run: .venv/bin/python benchmarks/bench_sim.py
Baselines in the same process: propagation vs a LOS-only ray test of the same
epoch; the HDL-32E 0.16 deg scan vs a 0.4 deg scan. Then the presets' per-epoch
statistics over seeds 1-5 (built-in sky, and the real 2019-04-28 sky when the
shared nav files exist) against the paper's section 5.2-5.3 counts, and one
`fgnlos sweep` job per study (perception dominates: about 0.1 s per epoch and level).
"""

from __future__ import annotations

import statistics
import time

import numpy as np

from fgnlos.sim import simulate_drive
from fgnlos.sim.propagation import _occluded, _rays, trace_epoch
from fgnlos.gnss.constants import FREQ_L1_HZ, SPEED_OF_LIGHT_MPS


def _median_s(fn, n):
    ts = []
    for _ in range(n):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts)


def main():
    import open3d  # noqa: F401  (import cost kept out of the timings)

    for preset in ("canyon1", "canyon2"):
        walls = []
        for rep in range(3):
            t0 = time.perf_counter()
            d = simulate_drive({"sim": {"preset": preset, "seed": rep}})
            walls.append(time.perf_counter() - t0)
        print(f"{preset}: simulate_drive {d.n_epochs} epochs: median {statistics.median(walls):.2f} s "
              f"({statistics.median(walls) / d.n_epochs * 1e3:.1f} ms/epoch), {len(d.ranges.sat)} rows")
        st = d.stats()
        print(f"  received/epoch (mask 20) min {st['received']['min']} p50 {st['received']['p50']} "
              f"mean {st['received']['mean']} max {st['received']['max']}; NLOS min {st['nlos']['min']} "
              f"p50 {st['nlos']['p50']} mean {st['nlos']['mean']} max {st['nlos']['max']}; kinds {st['kinds']}")

        # propagation per epoch on the drive's own geometry
        city, pr = d.city, d.params.propagation
        from fgnlos.sim.constellation import BUILTIN_SATS, builtin_satellite_states
        from fgnlos.gnss.geometry import ecef_to_enu

        ks = np.linspace(0, d.n_epochs - 1, 20).astype(int)
        cases = []
        for k in ks:
            t = float(d.epoch_time_s[k])
            sats = builtin_satellite_states(BUILTIN_SATS, np.full(len(BUILTIN_SATS), t))
            enu = ecef_to_enu(sats.pos_ecef_m, d.origin_ecef_m)
            up = enu[:, 2] - d.pos_enu_m[k, 2] > 0.09 * np.linalg.norm(enu - d.pos_enu_m[k], axis=1)
            cases.append((city.scene_at(t), city.faces_at(t), d.pos_enu_m[k], enu[up]))
        wl = SPEED_OF_LIGHT_MPS / FREQ_L1_HZ

        def prop_all():
            for scene, faces, r, s in cases:
                trace_epoch(scene, faces, r, s, np.full(len(s), 45.0), city.reflection_loss_db, pr, wl)

        def los_all():
            for scene, _, r, s in cases:
                u = (s - r) / np.linalg.norm(s - r, axis=1)[:, None]
                _occluded(scene, _rays(np.broadcast_to(r, s.shape), r + u * 1e5))

        tp = _median_s(prop_all, 5) / len(cases)
        tl = _median_s(los_all, 5) / len(cases)
        tb = _median_s(lambda: city.scene_at(0.0), 20)
        print(f"  propagation per epoch: median {tp * 1e3:.2f} ms ({tp / tl:.0f}x the LOS-only ray test "
              f"{tl * 1e3:.3f} ms); scene build {tb * 1e3:.2f} ms")

    # LiDAR per frame
    for step in (0.16, 0.4):
        d = simulate_drive({"sim": {"preset": "canyon1", "duration_s": 12, "lidar": {"azimuth_step_deg": step}}})
        d.lidar_scan(0)
        n_pts = []

        def frames():
            for i in range(10):
                n_pts.append(len(d.lidar_scan(i)))

        t = _median_s(frames, 3) / 10
        print(f"LiDAR HDL-32E azimuth step {step} deg: median {t * 1e3:.1f} ms/frame "
              f"(scene build included), {int(np.median(n_pts))} points")
        if step == 0.16:
            t_fine = t
    print(f"  ratio 0.16 deg / 0.4 deg: {t_fine / t:.2f}")


PAPER_COUNTS = {"canyon1": "5-13 (mean 10), NLOS 2-6", "canyon2": "8-15 (mean 11), NLOS 3-7, WLS 100 %"}


def preset_stats(seeds=range(1, 6)):
    from fgnlos.config import load_config
    from fgnlos.datasets import TST_2019, shared_data_dir
    from fgnlos.gnss.wls import WlsParams, solve_wls
    from fgnlos.drives.sim import _weighted
    from fgnlos.sweep import CONFIG_DIR

    d = shared_data_dir() / TST_2019
    skies = {"built-in": []}
    if (d / "hksc1180.19n").exists():
        skies["real 2019-04-28"] = [f"sim.nav={d / 'hksc1180.19n'},{d / 'hksc1180.19b'}"]
    for preset in ("canyon1", "canyon2"):
        for sky, over in skies.items():
            rx, nl, av = [], [], []
            for s in seeds:
                cfg = load_config(CONFIG_DIR / f"sim_{preset}.yaml", [f"sim.seed={s}", *over])
                sim = simulate_drive(cfg["sim"])
                m = sim.ranges.elev_rad >= np.deg2rad(20.0)
                ep = sim.ranges.epoch_idx[m]
                rx.append(np.bincount(ep, minlength=sim.n_epochs))
                nl.append(np.bincount(ep, weights=sim.labels.kind[m] != 0, minlength=sim.n_epochs))
                w = solve_wls(_weighted(sim.ranges, cfg), WlsParams(max_gdop=float(cfg["gnss"]["max_gdop"])),
                              x0_ecef_m=sim.origin_ecef_m)
                av.append(w.solved.mean())
            rx, nl = np.concatenate(rx), np.concatenate(nl)
            print(f"{preset} {sky} sky, seeds {seeds.start}-{seeds.stop - 1}: received {rx.min()}-{rx.max()} "
                  f"(2.5-97.5 %: {np.percentile(rx, 2.5):.0f}-{np.percentile(rx, 97.5):.0f}) mean {rx.mean():.1f}; "
                  f"NLOS {nl.min():.0f}-{nl.max():.0f} (2.5-97.5 %: {np.percentile(nl, 2.5):.0f}-"
                  f"{np.percentile(nl, 97.5):.0f}) mean {nl.mean():.1f}; WLS availability {100 * np.mean(av):.1f} %"
                  f"  | paper {PAPER_COUNTS[preset]}")


def sweep_jobs():
    from fgnlos.sweep import HEIGHT_NOISE_M, YAW_NOISE_DEG, SweepJob, run_job

    for job in (SweepJob("tables-4-5", "canyon1", 1, 60.0), SweepJob("table-6", "canyon1", 1, 60.0, HEIGHT_NOISE_M),
                SweepJob("table-7", "canyon2", 1, 60.0, YAW_NOISE_DEG)):
        r = run_job(job)
        n_lv = len(r.levels)
        print(f"sweep job {job.study} {job.preset} 60 s: {r.wall_s:.1f} s for {n_lv} level(s) "
              f"({r.wall_s / (r.n_epochs * n_lv) * 1e3:.0f} ms per epoch and level)")


if __name__ == "__main__":
    main()
    preset_stats()
    sweep_jobs()
