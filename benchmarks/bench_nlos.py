"""NLOS detection + correction speed: 30 satellites x 20 facades per epoch.

Run: .venv/bin/python benchmarks/bench_nlos.py
Prints medians in microseconds per epoch, and the ratio to a scalar Python
loop over (satellite, edge) pairs of the same Algorithm 3 (the baseline).
"""

from __future__ import annotations

import time

import numpy as np

from fgnlos.frames import az_el_to_enu
from fgnlos.gnss.types import RangeTable
from fgnlos.lidar.types import Facades
from fgnlos.nlos import NlosParams, apply_nlos, choose_reflector, detect_nlos, skyplot_xy_deg

N_SAT, N_FAC, N_EPOCH = 30, 20, 200


def street(rng) -> Facades:
    """20 facade segments, 10 per side of a north-south street 20-30 m wide."""
    e, f = [], []
    w_w, w_e = rng.uniform(8, 12), rng.uniform(10, 16)
    for side, x in ((-1, -w_w), (1, w_e)):
        y0 = -100.0
        for _ in range(N_FAC // 2):
            ln = rng.uniform(12, 28)
            h = rng.uniform(10, 80)
            e.append([x, y0, h])
            f.append([x, y0 + ln, h])
            y0 += ln
    e, f = np.array(e), np.array(f)
    n = np.zeros_like(e)
    n[:, 0] = -np.sign(e[:, 0])
    c = (e + f) / 2
    c[:, 2] /= 2
    return Facades(e, f, np.full(len(e), -2.0), n, np.abs(e[:, 0]), np.linalg.norm(c, axis=1), np.zeros(len(e), bool))


def scalar_detect(az, el, cn0, fac, p):
    """Baseline: the printed double loop, one (edge, satellite) pair at a time."""
    e_az, e_el, f_az, f_el = fac.top_edge_az_el()
    out = np.zeros(len(az), bool)
    for j in range(fac.n):
        E = skyplot_xy_deg(e_az[j], e_el[j])
        F = skyplot_xy_deg(f_az[j], f_el[j])
        for i in range(len(az)):
            S = skyplot_xy_deg(az[i], el[i])
            cr = lambda a, b: a[0] * b[1] - a[1] * b[0]
            ang = lambda a, b: np.arctan2(abs(cr(a, b)), a @ b)
            t1, t2, eof = ang(E, S), ang(F, S), ang(E, F)
            if cn0[i] > p.snr_threshold_dbhz or t1 < np.radians(p.theta_thres_deg) or t2 < np.radians(p.theta_thres_deg):
                continue
            area = 0.5 * (abs(cr(E, S)) + abs(cr(F, S)) + abs(cr(E - S, F - S)) - abs(cr(E, F)))
            if area > p.s_threshold_deg2 and t1 + t2 <= eof + 1e-9 and eof < np.pi:
                out[i] = True
    return out


def median_us(fn, reps):
    ts = []
    for _ in range(reps):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return 1e6 * float(np.median(ts))


def main():
    rng = np.random.default_rng(1)
    p = NlosParams()
    facs = [street(rng) for _ in range(N_EPOCH)]
    az = rng.uniform(0, 2 * np.pi, (N_EPOCH, N_SAT))
    el = np.arcsin(rng.uniform(np.sin(np.radians(5)), 1, (N_EPOCH, N_SAT)))
    cn0 = rng.uniform(20, 50, (N_EPOCH, N_SAT))
    it = iter(range(10**9))

    def per_epoch(fn):
        return lambda: fn(next(it) % N_EPOCH)

    sky = median_us(per_epoch(lambda i: detect_nlos(az[i], el[i], cn0[i], facs[i], p)), 400)
    exact = median_us(per_epoch(lambda i: detect_nlos(az[i], el[i], cn0[i], facs[i], p, mode="exact")), 400)
    base = median_us(per_epoch(lambda i: scalar_detect(az[i], el[i], cn0[i], facs[i], p)), 20)
    u = az_el_to_enu(az, el)
    refl = median_us(per_epoch(lambda i: choose_reflector(u[i], facs[i])), 400)
    n_nlos = np.mean([detect_nlos(az[i], el[i], cn0[i], facs[i], p).flag.sum() for i in range(N_EPOCH)])
    lab_ok = all(np.array_equal(detect_nlos(az[i], el[i], cn0[i], facs[i], p).flag, scalar_detect(az[i], el[i], cn0[i], facs[i], p)) for i in range(20))

    n = N_EPOCH * N_SAT
    t = RangeTable.build(
        epoch_time_s=np.arange(N_EPOCH, dtype=float), ref_pos_ecef_m=np.zeros((N_EPOCH, 3)),
        epoch_idx=np.repeat(np.arange(N_EPOCH), N_SAT), sat=np.array([f"G{i % 32 + 1:02d}" for i in range(n)]),
        pseudorange_m=np.full(n, 2.2e7), sat_pos_ecef_m=np.zeros((n, 3)), elev_rad=el.ravel(), azim_rad=az.ravel(),
        cn0_dbhz=cn0.ravel(), sigma_m=np.full(n, 3.0), usable=np.ones(n, bool))
    drive = {}
    for corr, mode in (("paper", "skyplot"), ("reflector", "skyplot"), ("reflector", "exact")):
        ts = []
        for _ in range(5):
            t0 = time.perf_counter()
            a = apply_nlos(t, facs, corr, p, mode)
            ts.append(time.perf_counter() - t0)
        drive[(corr, mode)] = (1e6 * np.median(ts) / N_EPOCH, a.n_corrected.mean(), a.table.nlos.flag.sum() / N_EPOCH)

    print(f"{N_SAT} satellites x {N_FAC} facades per epoch, {N_EPOCH} epochs; mean NLOS per epoch {n_nlos:.1f}")
    print(f"detect_nlos skyplot        median {sky:8.1f} us/epoch   (scalar-loop baseline {base:9.1f} us: x{base / sky:.0f} faster; labels identical: {lab_ok})")
    print(f"detect_nlos exact          median {exact:8.1f} us/epoch   (x{exact / sky:.2f} of skyplot)")
    print(f"choose_reflector (30 sats) median {refl:8.1f} us/epoch")
    for (corr, mode), (us, ncorr, nnl) in drive.items():
        print(f"apply_nlos {corr:9s} {mode:7s} {us:8.1f} us/epoch over a {N_EPOCH}-epoch table (NLOS {nnl:.1f}, corrected {ncorr:.1f} per epoch)")
    us_map, n_out = bench_map(rng)
    print(f"FacadeMap.update (20 s map) median {us_map:8.1f} us/epoch, {n_out:.0f} facades out per epoch (target <= 2000 us)")


def bench_map(rng):
    """The facade map over a 240 s drive at 8 m/s past the street of ``street``:
    each epoch sees the 8 facades nearest the vehicle (frame ENU), the map holds
    the rest of the last 20 s. Returns (median us per update, mean facades out)."""
    from fgnlos.nlos.facade_map import FacadeMap, FacadeMapParams

    world = street(rng)
    world.e_enu_m[:, 1] *= 10.0  # a 2 km street: 20 facades of 120-280 m -> stretch along y
    world.f_enu_m[:, 1] *= 10.0
    m = FacadeMap(FacadeMapParams(horizon_s=20.0))
    ts, n_out = [], []
    for k in range(240):
        pos = np.array([0.0, -900.0 + 8.0 * k])
        mid = 0.5 * (world.e_enu_m[:, 1] + world.f_enu_m[:, 1])
        near = np.argsort(np.abs(mid - pos[1]))[:8]
        sh = np.r_[pos, 0.0]
        fr = Facades(world.e_enu_m[near] - sh, world.f_enu_m[near] - sh, world.bottom_z_m[near], world.normal_enu[near],
                     world.normal_distance_m[near], world.alpha_m[near], world.truncated[near])
        t0 = time.perf_counter()
        out = m.update(float(k), pos, fr)
        ts.append(time.perf_counter() - t0)
        n_out.append(out.n)
    return 1e6 * float(np.median(ts)), float(np.mean(n_out))


if __name__ == "__main__":
    main()
