"""fgo_window_ins reports a per-epoch antenna covariance: the pose marginal mapped through the lever arm."""

import gtsam
import numpy as np

from fgnlos.frames import ecef_R_enu
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.ins import run_ins
from fgnlos.ins.estimator import antenna_jacobian
from tests.ins.helpers import exact_drive, imu_T_antenna, sim_imu


def test_antenna_jacobian_equals_the_numerical_derivative_through_pose3_retract():
    R_en = ecef_R_enu(0.39, 1.99)
    pose = gtsam.Pose3(gtsam.Rot3.Ypr(0.7, -0.05, 0.03), np.array([12.0, -4.0, 1.5]))
    lever = np.array([0.8, -0.4, 1.2])

    def antenna(xi):
        return R_en @ np.asarray(pose.retract(xi).transformFrom(lever))

    J = antenna_jacobian(R_en, pose.rotation().matrix(), lever)
    h = 1e-6
    num = np.stack([(antenna(h * e) - antenna(-h * e)) / (2 * h) for e in np.eye(6)], axis=1)
    np.testing.assert_allclose(J, num, atol=1e-8)
    # and it moves the covariance: a rotation-only uncertainty becomes lever-arm-sized antenna uncertainty
    P = np.diag([1e-4, 1e-4, 1e-4, 0.0, 0.0, 0.0]) + 1e-12 * np.eye(6)
    assert np.sqrt(np.trace(J @ P @ J.T)) > 0.01 * np.linalg.norm(lever)


def test_ins_sigmas_match_the_errors_under_known_gaussian_noise():
    # Exact simulated pseudoranges plus N(0, 2 m) noise with sigma_m = 2: the reported east/north sigmas
    # must describe the actual errors (before the covariance existed every INS sigma was NaN).
    sig, err = [], []
    for seed in (2, 3):
        sim, t = exact_drive(60.0, seed=seed)
        rng = np.random.default_rng(seed)
        t.pseudorange_m = t.pseudorange_m + rng.normal(0.0, 2.0, len(t.pseudorange_m))
        t.sigma_m = np.full(len(t.epoch_idx), 2.0)
        T = imu_T_antenna()
        imu, _ = sim_imu(sim, T)
        sol = run_ins(t, "fgo_window_ins", imu, {"imu_T_antenna": T, "use_doppler": False}, nav_origin_ecef_m=sim.origin_ecef_m).solution
        lat, lon, _ = ecef_to_geodetic_rad(sim.origin_ecef_m)
        e = (sol.pos_ecef_m - sim.pos_ecef_m) @ ecef_R_enu(float(lat), float(lon))
        P = sol.cov_enu_m2
        assert np.all(np.isfinite(P[sol.solved]))
        sig.append(np.sqrt(P[sol.solved][:, [0, 1], [0, 1]]))
        err.append(e[sol.solved, :2])
    sig, err = np.concatenate(sig), np.concatenate(err)
    ratio = np.median(sig, axis=0) / np.sqrt(np.mean(err**2, axis=0))
    # measured on this data (pytest -s, printing ratio): east 0.955, north 0.897 (median sigma / RMS error);
    # 120 strongly correlated epochs, so the band allows the sampling spread of an honest covariance
    assert np.all((ratio > 0.75) & (ratio < 1.25)), ratio


def test_window_marginal_equals_gtsams_marginal_of_the_reported_pose(monkeypatch):
    # The banded marginal of the epoch leaving the window against iSAM2's own query at the same moment,
    # on an exact simulated drive with 2 m pseudorange noise, Doppler rows and the Huber kernel.
    from scipy.linalg import lapack

    import fgnlos.graph.smoother as smoother
    import fgnlos.ins.estimator as estimator

    sim, t = exact_drive(45.0, seed=4)
    rng = np.random.default_rng(4)
    t.pseudorange_m = t.pseudorange_m + rng.normal(0.0, 2.0, len(t.pseudorange_m))
    T = imu_T_antenna()
    imu, _ = sim_imu(sim, T)
    pairs, banded = [], []
    inner, dpbtrf = smoother.window_marginal, lapack.dpbtrf

    def both(sm, key, dim):
        P = inner(sm, key, dim)
        pairs.append((P, np.asarray(sm.marginalCovariance(key))))
        return P

    def band_used(ab, **kw):
        banded.append(ab.shape[0] - 1)
        return dpbtrf(ab, **kw)

    monkeypatch.setattr(estimator, "window_marginal", both)
    monkeypatch.setattr(lapack, "dpbtrf", band_used)
    sol = run_ins(t, "fgo_window_ins_huber", imu, {"imu_T_antenna": T}, nav_origin_ecef_m=sim.origin_ecef_m).solution
    assert sol.solved.sum() == len(pairs) == sim.n_epochs
    # all but the last lag's epochs (reported together at the end, GTSAM's query) go through the band
    assert len(banded) >= sim.n_epochs - 12 and max(banded) <= smoother._MAX_BAND
    rel = [np.max(np.abs(a - b)) / np.max(np.abs(b)) for a, b in pairs]
    # measured (pytest -s, printing max(rel)): 1.1e-9 (median 1.7e-10), rounding of another elimination order;
    # 36 of the 45 epochs banded, widest band 54
    assert max(rel) < 1e-8, max(rel)
