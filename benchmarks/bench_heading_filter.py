"""Cost of ``lidar.heading_filter`` on a simulated drive, per epoch, against perception itself.

    .venv/bin/python benchmarks/bench_heading_filter.py [--seed 11] [--duration-s 60] [--reps 5]

Perceives a canyon2 drive (tuning seed, INS yaw exact) once, then times, median
over repetitions: the smoother on those frames with the exact yaw (it estimates
the INS noise and passes the heading through: the cost the presets pay), with
2 deg white yaw noise (links, solve), and the Doppler course of 'lidar+doppler'.
A noisy heading also costs a second perception pass (the frames are detected
again with the smoothed heading): that is the perception figure printed first.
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


def main() -> int:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seed", type=int, default=11)
    ap.add_argument("--duration-s", type=float, default=60.0)
    ap.add_argument("--reps", type=int, default=5)
    a = ap.parse_args()
    from fgnlos.config import load_config
    from fgnlos.drives.sim import _height_priors, _perceive_frames, load_sim, perception_settings, sim_doppler_course
    from fgnlos.lidar.heading_filter import rotate_facades, smooth_heading
    from fgnlos.sim.drive import measured_heading

    root = Path(__file__).resolve().parent.parent
    cfg = load_config(root / "configs" / "sim_canyon2.yaml", [f"sim.seed={a.seed}", f"sim.duration_s={a.duration_s:g}",
                                                              "methods=wls"])
    d = load_sim(cfg, set(), progress=False)
    sim = d.source
    st = perception_settings(cfg["lidar"])
    pri = _height_priors(sim, d.wls, cfg, "wls", st.mparams)
    t0 = time.perf_counter()
    frames = _perceive_frames(sim, st.params, pri, sim.heading_meas_rad, False, st.max_age_s, 1)
    n = len(frames)
    perc_ms = 1e3 * (time.perf_counter() - t0) / n
    noisy_h = measured_heading(sim.heading_rad, 2.0, a.seed)
    e = np.mod(noisy_h - sim.heading_rad + np.pi, 2 * np.pi) - np.pi
    noisy = [rotate_facades(f, float(e[k])) for k, f in enumerate(frames)]  # as detected with the noisy yaw

    def med_ms(fn):
        ts = []
        for _ in range(a.reps):
            t = time.perf_counter()
            out = fn()
            ts.append(time.perf_counter() - t)
        return 1e3 * float(np.median(ts)) / n, out

    exact_ms, r0 = med_ms(lambda: smooth_heading(sim.heading_meas_rad, frames))
    noisy_ms, r1 = med_ms(lambda: smooth_heading(noisy_h, noisy))
    course_ms, course = med_ms(lambda: sim_doppler_course(sim, d.wls, cfg))
    both_ms, r2 = med_ms(lambda: smooth_heading(noisy_h, noisy, None, *course))
    print(f"canyon2 seed {a.seed}, {n} epochs, median of {a.reps}")
    print(f"perception (one pass)            {perc_ms:8.2f} ms/epoch")
    print(f"smoother, exact yaw (pass-through){exact_ms:8.3f} ms/epoch  applied={r0.applied} "
          f"est. INS {r0.ins_sigma_deg:.3f} deg  ({100 * exact_ms / perc_ms:.2f} % of perception)")
    print(f"smoother, 2 deg yaw noise         {noisy_ms:8.3f} ms/epoch  applied={r1.applied} est. INS {r1.ins_sigma_deg:.2f} deg")
    print(f"Doppler course                    {course_ms:8.3f} ms/epoch")
    print(f"smoother + course, 2 deg noise    {both_ms:8.3f} ms/epoch  courses {r2.n_course}")
    print(f"noisy yaw total (second pass + smoother + course) / one pass: "
          f"{(2 * perc_ms + both_ms + course_ms) / perc_ms:.2f}x")
    return 0


if __name__ == "__main__":
    sys.exit(main())
