"""Mirrored-satellite NLOS factor: identity, GTSAM's model, frozen vs position-dependent."""

import gtsam
import numpy as np
import pymap3d
import pytest
from nlos_scenes import deg, walls

from fgnlos.frames import az_el_to_enu, ecef_R_enu
from fgnlos.gnss.constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import ecef_to_enu, enu_to_ecef, sagnac_m
from fgnlos.gnss.types import RangeTable
from fgnlos.nlos import apply_nlos, choose_reflector
from fgnlos.nlos.graph_factor import facade_planes_to_ecef, mirror_satellites, nlos_factor_rows, pseudorange_factors

R_TRUE = np.array(pymap3d.geodetic2ecef(22.30, 114.17, 10.0))
CLOCK_M = 1234.5
# canyon in ENU at the true antenna: west x=-15 (top 40), east x=+25 (top 30), north y=+40, south y=-50
FAC = walls(((-15, -60), (-15, 60), 40), ((25, -60), (25, 60), 30), ((-15, 40), (25, 40), 50), ((-30, -50), (40, -50), 45))
LOS = [(0, 70), (45, 50), (120, 60), (160, 45), (210, 65), (280, 75), (320, 70), (20, 60)]
NLOS = [(90, 35), (250, 40), (180, 25)]  # reflected by the west, east, north wall
REFL = [0, 1, 2]
AZ, EL = np.array(LOS + NLOS, float).T
U_ENU = az_el_to_enu(np.radians(AZ), np.radians(EL))
lat, lon, _ = pymap3d.ecef2geodetic(*R_TRUE, deg=False)
SAT = R_TRUE + 2.2e7 * U_ENU @ ecef_R_enu(lat, lon).T
N_LOS = len(LOS)
K = OMEGA_EARTH_RADPS / SPEED_OF_LIGHT_MPS


def planes_ecef():
    idx = np.array(REFL)
    return facade_planes_to_ecef(FAC.e_enu_m[idx], FAC.normal_enu[idx], R_TRUE)


def reflected_pseudorange(s, p0, n, r):
    """Independent construction: mirror the RECEIVER, intersect satellite -> image with the plane."""
    n = n / np.linalg.norm(n)
    r_img = r - 2 * ((r - p0) @ n) * n
    d = r_img - s
    P = s + ((p0 - s) @ n) / (d @ n) * d
    return np.linalg.norm(s - P) + np.linalg.norm(P - r) + K * (s[0] * P[1] - s[1] * P[0] + P[0] * r[1] - P[1] * r[0]) + CLOCK_M


def measurements():
    pr = np.linalg.norm(SAT - R_TRUE, axis=1) + sagnac_m(SAT, R_TRUE) + CLOCK_M
    p0, n = planes_ecef()
    for j in range(len(NLOS)):
        pr[N_LOS + j] = reflected_pseudorange(SAT[N_LOS + j], p0[j], n[j], R_TRUE)
    return pr


def solve(pr, sats, sigma, prior):
    X, C = gtsam.symbol("x", 0), gtsam.symbol("c", 0)
    g = gtsam.NonlinearFactorGraph()
    for f in pseudorange_factors(X, C, pr, sats, sigma):
        g.add(f)
    v = gtsam.Values()
    v.insert(X, gtsam.Point3(*prior))
    v.insert(C, 0.0)
    params = gtsam.LevenbergMarquardtParams()
    params.setRelativeErrorTol(1e-12)
    params.setAbsoluteErrorTol(1e-14)
    params.setMaxIterations(50)
    res = gtsam.LevenbergMarquardtOptimizer(g, v, params).optimize()
    return np.asarray(res.atPoint3(X)), res.atDouble(C)


def test_mirror_identity_and_gtsam_model():
    p0, n = planes_ecef()
    s = SAT[N_LOS:]
    m = mirror_satellites(s, p0, n, R_TRUE)
    pr = measurements()[N_LOS:]
    # |s' - r| equals the bent path, and GTSAM's own model with s' reproduces the measurement
    X, C = gtsam.symbol("x", 0), gtsam.symbol("c", 0)
    v = gtsam.Values()
    v.insert(X, gtsam.Point3(*R_TRUE))
    v.insert(C, CLOCK_M / SPEED_OF_LIGHT_MPS)
    for j, f in enumerate(pseudorange_factors(X, C, pr - m.range_adjust_m, m.pos_ecef_m, np.ones(3))):
        assert abs(f.unwhitenedError(v)[0]) < 1e-6
    # the Earth-rotation adjustment is large for east/west-facing walls (s' is far from s), zero for a north one,
    # and constant to < 0.2 mm when evaluated 20 m away
    assert abs(m.range_adjust_m[0]) > 40 and abs(m.range_adjust_m[1]) > 40 and abs(m.range_adjust_m[2]) < 1e-9
    m20 = mirror_satellites(s, p0, n, enu_to_ecef([12.0, -16.0, 0.0], R_TRUE))
    assert np.max(np.abs(m20.range_adjust_m - m.range_adjust_m)) < 2e-4
    # exact finite-distance delay vs the far-field 2 d cos(el) cos(daz) of choose_reflector: < 1 mm
    r = choose_reflector(U_ENU[N_LOS:], FAC)
    assert r.reflector_idx.tolist() == REFL
    np.testing.assert_allclose(m.delay_m, r.delay_m, atol=1e-3)
    np.testing.assert_allclose(r.delay_m, [30 * np.cos(deg(35)[0]), 50 * np.cos(deg(40)[0]) * np.sin(deg(70)[0]),
                                           80 * np.cos(deg(25)[0])], atol=1e-9)


def test_position_dependent_converges_frozen_does_not():
    # facades fixed in the world (a map); the prior fix is 20 m off
    pr = measurements()
    off_enu = 20.0 * np.array([-0.3, np.sqrt(1 - 0.09), 0.0])
    prior = enu_to_ecef(off_enu, R_TRUE)
    assert np.linalg.norm(prior - R_TRUE) == pytest.approx(20.0, abs=1e-6)
    p0, n = planes_ecef()
    sig = np.ones(len(pr))
    # frozen: delays evaluated at the prior and subtracted
    m_prior = mirror_satellites(SAT[N_LOS:], p0, n, prior)
    pr_frozen = pr.copy()
    pr_frozen[N_LOS:] -= m_prior.delay_m
    x_frozen, _ = solve(pr_frozen, SAT, sig, prior)
    # position-dependent: mirrored satellites, adjustment evaluated at the prior
    pr_pd = pr.copy()
    pr_pd[N_LOS:] -= m_prior.range_adjust_m
    sats = SAT.copy()
    sats[N_LOS:] = m_prior.pos_ecef_m
    x_pd, clk = solve(pr_pd, sats, sig, prior)
    assert np.linalg.norm(x_pd - R_TRUE) < 1e-3  # 7e-5 m: the adjustment was evaluated at the prior
    assert clk * SPEED_OF_LIGHT_MPS == pytest.approx(CLOCK_M, abs=1e-3)
    assert np.linalg.norm(x_frozen - R_TRUE) > 10.0  # 31.5 m here


def test_factor_rows_from_applied_table():
    # LiDAR-style: facades relative to the true antenna; the table's prior is 20 m off
    pr = measurements()
    prior = enu_to_ecef([6.0, -19.0, 0.0], R_TRUE)
    n = len(pr)
    t = RangeTable.build(
        epoch_time_s=np.array([1.2e9]), ref_pos_ecef_m=prior[None], epoch_idx=np.zeros(n, int),
        sat=np.array([f"G{i + 1:02d}" for i in range(n)]), pseudorange_m=pr, sat_pos_ecef_m=SAT,
        elev_rad=np.radians(EL), azim_rad=np.radians(AZ), cn0_dbhz=np.full(n, 35.0), sigma_m=np.ones(n),
        usable=np.ones(n, bool))
    a = apply_nlos(t, [FAC], "reflector", mode="exact")
    assert np.flatnonzero(a.table.nlos.flag).tolist() == list(range(N_LOS, n))
    assert a.reflector_idx[N_LOS:].tolist() == REFL
    rows = nlos_factor_rows(a, R_TRUE[None])
    assert rows.rows.tolist() == list(range(N_LOS, n))
    p0, nv = planes_ecef()
    m = mirror_satellites(SAT[N_LOS:], p0, nv, prior)
    np.testing.assert_allclose(rows.sat_pos_ecef_m, m.pos_ecef_m, atol=1e-6)
    np.testing.assert_allclose(rows.pseudorange_m, pr[N_LOS:] - m.range_adjust_m, atol=1e-9)
    np.testing.assert_allclose(rows.sigma_m, np.hypot(1.0, 0.1 * a.table.nlos.delay_m[N_LOS:]))
    # planes anchored at the true antenna: the mirrored factors and the frozen LiDAR correction both land on the truth
    sats = SAT.copy()
    sats[N_LOS:] = rows.sat_pos_ecef_m
    pr_pd = a.table.pseudorange_m.copy()
    pr_pd[N_LOS:] = rows.pseudorange_m
    x_pd, _ = solve(pr_pd, sats, a.table.sigma_m, prior)
    x_fr, _ = solve(a.table.pseudorange_m, SAT, a.table.sigma_m, prior)
    assert np.linalg.norm(x_pd - R_TRUE) < 1e-3
    assert np.linalg.norm(x_fr - R_TRUE) < 1e-2  # far-field delay error only


def test_planes_to_ecef_matches_enu_to_ecef():
    p, nv = facade_planes_to_ecef(FAC.e_enu_m, FAC.normal_enu, R_TRUE)
    np.testing.assert_allclose(p, enu_to_ecef(FAC.e_enu_m, R_TRUE), atol=1e-6)
    np.testing.assert_allclose(ecef_to_enu(R_TRUE + nv, R_TRUE), FAC.normal_enu, atol=1e-9)
