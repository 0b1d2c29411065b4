"""fgo_batch_ins_gnc: GTSAM's graduated non-convexity over the INS batch's pseudoranges, on a drive with NLOS-like outliers."""

import numpy as np
import pytest

from fgnlos.frames import ecef_R_enu
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.ins import run_ins

from .helpers import exact_drive, imu_T_antenna, sim_imu


@pytest.fixture(scope="module")
def nlos_drive():
    # Exact simulated pseudoranges, N(0, 1 m) noise (sigma 1 m), and 20% of the rows with an NLOS-like
    # extra path of 20-80 m (positive: a reflection is always longer); a noisy MEMS IMU.
    sim, t = exact_drive(20.0, seed=3)
    rng = np.random.default_rng(3)
    use = np.flatnonzero(t.usable)
    bad = rng.choice(use, int(0.2 * len(use)), replace=False)
    t.pseudorange_m = t.pseudorange_m + rng.normal(0.0, 1.0, len(t.epoch_idx))
    t.pseudorange_m[bad] += rng.uniform(20.0, 80.0, len(bad))
    T = imu_T_antenna()
    imu, _ = sim_imu(sim, T)
    p = {"imu_T_antenna": T, "use_doppler": False}
    lat, lon, _ = ecef_to_geodetic_rad(sim.origin_ecef_m)
    R = ecef_R_enu(float(lat), float(lon))
    out = {}
    for m in ("fgo_batch_ins", "fgo_batch_ins_gnc"):
        sol = run_ins(t, m, imu, p, nav_origin_ecef_m=sim.origin_ecef_m).solution
        e = (sol.pos_ecef_m - sim.pos_ecef_m) @ R
        out[m] = (sol, np.hypot(e[:, 0], e[:, 1]))
    return out, len(bad)


def test_gnc_ins_batch_rejects_the_nlos_rows_the_least_squares_batch_follows(nlos_drive):
    runs, n_bad = nlos_drive
    (ls, h_ls), (gnc, h_gnc) = runs["fgo_batch_ins"], runs["fgo_batch_ins_gnc"]
    assert ls.solved.all() and gnc.solved.all()
    rms = lambda h: float(np.sqrt(np.mean(h**2)))  # noqa: E731
    # measured (this file's drive): horizontal RMSE least squares 6.69 m (max 13.5), GNC 0.67 m (max 1.41);
    # 58 outlier rows, GNC weights 75 rows below 0.5 (the outliers and a few noisy ones), least squares none
    assert rms(h_gnc) < 0.75 and np.max(h_gnc) < 1.6
    assert rms(h_gnc) < 0.2 * rms(h_ls)
    assert ls.n_downweighted.sum() == 0 and n_bad <= gnc.n_downweighted.sum() <= 1.4 * n_bad
    # the covariance is that of the graph GNC converged to (its weights), finite at every epoch
    assert np.all(np.isfinite(gnc.cov_enu_m2))
