"""Broadcast orbits against RTKLIB 2.4.3 (pyrtklib) on the real files and typed fixtures.

Measured agreement (the maxima _compare returns, over the tests below): positions <= 0.2 mm
(0.0 m at integer seconds; the 0.2 mm is the 0.24 us resolution of one
float64 of GPS seconds times the satellite speed), clocks <= 4e-18 s,
velocities <= 3e-4 m/s (RTKLIB differences positions 1 ms apart).
"""

from __future__ import annotations

import numpy as np
import pyrtklib
import pytest

from fgnlos.gnss.gpstime import week_tow_to_gps_s
from fgnlos.gnss.orbits import satellite_states
from fgnlos.gnss.rinex_nav import read_nav
from tests.gnss.test_rinex_nav import BDS_C03, GAL_FNAV, GAL_INAV, GLO_R05, GPS_G05, MIXED, QZS_J01, QZS_J02, header, write

POS_TOL_M = 1e-3  # required < 0.05 m; measured <= 0.2 mm (module docstring)
CLK_TOL_S = 1e-12  # required < 1e-10 s (3 cm of range); measured <= 4e-18 s
VEL_TOL_MPS = 1e-3  # RTKLIB's 1 ms finite difference vs our analytic derivative


def _rtklib_states(p, files, sats, week, tows):
    """RTKLIB satpos (EPHOPT_BRDC) per row, with RTKLIB's own RINEX reader."""
    obs, nav, sta = p.obs_t(), p.nav_t(), p.sta_t()
    for f in files:
        assert p.readrnx(str(f), 1, "", obs, nav, sta) == 1
    rs, dts, var, svh = p.Arr1Ddouble(6), p.Arr1Ddouble(2), p.Arr1Ddouble(1), p.Arr1Dint(1)
    n = len(sats)
    out = np.full((n, 8), np.nan)
    ok = np.zeros(n, bool)
    for i, (s, tow) in enumerate(zip(sats, tows)):
        t = p.gpst2time(week, float(tow))
        good = p.satpos(t, t, p.satid2no(str(s)), p.EPHOPT_BRDC, nav, rs, dts, var, svh)
        health = svh[0] & ~1 if s[0] == "J" else svh[0]  # RTKLIB satexclude masks QZSS bit 0
        ok[i] = bool(good) and health == 0
        if ok[i]:
            out[i] = [rs[k] for k in range(6)] + [dts[0], dts[1]]
    return ok, out


def _compare(st, ok, ref):
    np.testing.assert_array_equal(st.valid, ok)
    assert ok.sum() > 0
    dpos = np.linalg.norm(st.pos_ecef_m[ok] - ref[ok, :3], axis=1)
    dvel = np.linalg.norm(st.vel_ecef_mps[ok] - ref[ok, 3:6], axis=1)
    dclk = np.abs(st.clock_s[ok] - ref[ok, 6])
    ddrift = np.abs(st.clock_drift_sps[ok] - ref[ok, 7])
    assert dpos.max() < POS_TOL_M, dpos.max()
    assert dclk.max() < CLK_TOL_S, dclk.max()
    assert dvel.max() < VEL_TOL_MPS, dvel.max()
    assert ddrift.max() < 1e-14, ddrift.max()
    return dpos.max(), dclk.max(), dvel.max()


# ----------------------------------------------------------------- real files


@pytest.fixture(scope="module")
def real_nav(request):
    from tests.conftest import require_shared
    from fgnlos.datasets import TST_2019

    d = require_shared(TST_2019)
    files = [d / "hksc1180.19n", d / "hksc1180.19b"]
    return files, read_nav(files)


def test_real_gps_bds_every_satellite_vs_rtklib(real_nav):
    """All 59 satellites of both files at 7 epochs of the drive (TOW 46701-47185) and around it."""
    p = pyrtklib
    files, nav = real_nav
    sats = np.array(sorted(set(nav.gps.sat) | set(nav.bds.sat)))
    tows = np.array([46701.0, 46900.3, 47000.0, 47185.0, 43200.0, 50000.0, 54000.0])
    sat_rows = np.repeat(sats, len(tows))
    tow_rows = np.tile(tows, len(sats))
    st = satellite_states(nav, sat_rows, week_tow_to_gps_s(2051, tow_rows))
    ok, ref = _rtklib_states(p, files, sat_rows, 2051, tow_rows)
    _compare(st, ok, ref)
    # the BeiDou GEO (C01-C05), IGSO and MEO satellites are all exercised
    valid_sats = set(sat_rows[ok])
    assert {"C01", "C02", "C03", "C04", "C06", "C11", "G01"} <= valid_sats
    assert ok.sum() >= 250


def test_real_hand_typed_rtklib_values(real_nav):
    """RTKLIB 2.4.3 satpos at 2019-04-28 12:58:21 GPST, typed in (no pyrtklib needed)."""
    _, nav = real_nav
    t = week_tow_to_gps_s(2051, 46701.0)
    st = satellite_states(nav, np.array(["G01", "C01", "C14", "G10"]), np.full(4, t))
    np.testing.assert_allclose(st.pos_ecef_m[0], [-21566612.89503568, -14260213.904160116, -6961091.962627924], rtol=0, atol=1e-6)
    np.testing.assert_allclose(st.pos_ecef_m[1], [-32283487.32486141, 27108317.330623247, -309656.83209868614], rtol=0, atol=1e-6)
    np.testing.assert_allclose(st.pos_ecef_m[2], [-16517284.712812342, 5443980.790899185, 21901979.51194426], rtol=0, atol=1e-6)
    np.testing.assert_allclose(st.clock_s[:3], [-4.099159576384434e-06, 0.0005166567915500366, 0.0006497962395655743], rtol=0, atol=1e-17)
    assert st.valid.tolist() == [True, True, True, False]  # G10 has no record in the file
    assert np.isnan(st.pos_ecef_m[3]).all() and st.iode[3] == -1
    # group delay: GPS TGD, BeiDou TGD1 of the selected records
    assert st.group_delay_s[0] == nav.gps.tgd1_s[(nav.gps.sat == "G01") & (nav.gps.iode == st.iode[0])][0]


# ----------------------------------------------------------------- typed fixtures: GAL, GLO, QZS, BDS GEO


def test_mixed_fixture_all_systems_vs_rtklib(tmp_path):
    p = pyrtklib
    f = write(tmp_path, MIXED + BDS_C03.replace("C03", "C59", 1))
    nav = read_nav(f)
    sats = np.array(["E11", "R05", "J01", "J02", "J03", "C03", "C59", "G05"])
    # around toe 43200, both ends of every max age (GAL 14400, GLO 1800 at toe 44118, GPS/QZS 7200)
    tows = np.array([43100.0, 43201.0, 44118.0, 44500.5, 45900.0, 45919.0, 46000.0, 50000.0, 50401.0, 50402.0, 57600.0, 57601.0])
    sat_rows, tow_rows = np.repeat(sats, len(tows)), np.tile(tows, len(sats))
    st = satellite_states(nav, sat_rows, week_tow_to_gps_s(2051, tow_rows))
    ok, ref = _rtklib_states(p, [f], sat_rows, 2051, tow_rows)
    _compare(st, ok, ref)
    valid = {(s, t) for s, t, v in zip(sat_rows, tow_rows, st.valid) if v}
    # Galileo: only after toe, up to 14400 s; GLONASS 1800 s; GPS 7200 s (+1 s as RTKLIB)
    assert ("E11", 43100.0) not in valid and ("E11", 57600.0) in valid and ("E11", 57601.0) not in valid
    assert ("R05", 45900.0) in valid and ("R05", 45919.0) not in valid and ("R05", 43100.0) in valid
    assert ("G05", 50402.0) not in valid and ("G05", 50401.0) in valid
    assert ("J02", 44118.0) in valid  # health 1 = QZSS LEX bit only
    assert not any(s == "J03" for s, _ in valid)  # health 2: unhealthy
    # C59 is a GEO like C03 (same record): same position
    c03 = st.pos_ecef_m[sat_rows == "C03"]
    np.testing.assert_allclose(st.pos_ecef_m[sat_rows == "C59"], c03, rtol=0, atol=1e-9)


def test_group_delays_and_galileo_message_choice(tmp_path):
    nav = read_nav(write(tmp_path, MIXED))
    t = week_tow_to_gps_s(2051, 44000.0)
    sats = np.array(["G05", "E11", "C03", "R05", "J01"])
    st = satellite_states(nav, sats, np.full(5, t))
    # GPS TGD; Galileo I/NAV -> BGD E5b/E1; BeiDou TGD1 (B1I); GLONASS 0; QZSS TGD
    np.testing.assert_array_equal(st.group_delay_s, [-1.1e-8, -1.3e-9, 1.6e-9, 0.0, -1.1e-9])
    fn = satellite_states(nav, sats[1:2], np.array([t]), galileo_nav="fnav")
    assert fn.group_delay_s[0] == -1.1e-9  # F/NAV -> BGD E5a/E1
    # the F/NAV record (af0 -5.120e-4) is used instead of the I/NAV one (-5.123e-4)
    assert fn.clock_s[0] - st.clock_s[1] == pytest.approx(0.003e-4, abs=1e-12)
    with pytest.raises(ValueError):
        satellite_states(nav, sats, t, galileo_nav="cnav")


def test_glonass_clock_and_physics(tmp_path):
    nav = read_nav(write(tmp_path, header() + GLO_R05))
    toe = nav.glo.toe_s[0]
    st = satellite_states(nav, np.array(["R05", "R05", "R05"]), np.array([toe, toe + 900.0, toe - 1799.5]))
    np.testing.assert_allclose(st.pos_ecef_m[0], [10000e3, -20000e3, 12000e3], rtol=0, atol=1e-9)
    # clock = -tau_n + gamma_n (t - toe)
    np.testing.assert_allclose(st.clock_s, -1.2e-5 + 9.1e-13 * np.array([0.0, 900.0, -1799.5]), rtol=0, atol=1e-20)
    assert np.all(st.clock_drift_sps == 9.1e-13)
    # 15 min of flight on a 25,377 km orbit keeps the radius within 0.1 %
    r = np.linalg.norm(st.pos_ecef_m, axis=1)
    assert np.all(np.abs(r / 25377155.08 - 1.0) < 1e-3)


def test_velocity_is_derivative_of_position(tmp_path):
    """Analytic Kepler / integrated GLONASS velocity vs a central difference of our positions."""
    nav = read_nav(write(tmp_path, MIXED))
    sats = np.array(["G05", "E11", "C03", "R05", "J01"])
    t = week_tow_to_gps_s(2051, 44321.0)
    h = 0.5
    st = satellite_states(nav, sats, t)
    plus, minus = satellite_states(nav, sats, t + h), satellite_states(nav, sats, t - h)
    fd = (plus.pos_ecef_m - minus.pos_ecef_m) / (2 * h)
    np.testing.assert_allclose(st.vel_ecef_mps, fd, rtol=0, atol=1e-3)
    fd_clk = (plus.clock_s - minus.clock_s) / (2 * h)
    np.testing.assert_allclose(st.clock_drift_sps, fd_clk, rtol=0, atol=1e-15)
    assert np.linalg.norm(st.vel_ecef_mps[2]) < 1000.0 < np.linalg.norm(st.vel_ecef_mps[0])  # GEO vs MEO in ECEF


def test_bad_rows_and_vectorisation(tmp_path):
    nav = read_nav(write(tmp_path, header() + GPS_G05 + GAL_INAV + GAL_FNAV + QZS_J01 + QZS_J02))
    t = week_tow_to_gps_s(2051, 44000.0)
    sats = np.array(["G05", "S27", "", "G99", "E11", "G05", "J02", "X01", "C03"])
    times = np.array([t, t, t, t, t, np.nan, t, t, t])
    st = satellite_states(nav, sats, times)
    assert st.valid.tolist() == [True, False, False, False, True, False, True, False, False]
    bad = ~st.valid
    assert np.isnan(st.pos_ecef_m[bad]).all() and np.isnan(st.clock_s[bad]).all()
    assert np.all(st.iode[bad] == -1) and st.iode[0] == 60 and st.iode[4] == 95
    # row order does not matter
    perm = np.random.default_rng(1).permutation(len(sats))
    st2 = satellite_states(nav, sats[perm], times[perm])
    np.testing.assert_array_equal(st2.pos_ecef_m, st.pos_ecef_m[perm])
    empty = satellite_states(nav, np.array([], dtype="<U3"), np.array([]))
    assert empty.pos_ecef_m.shape == (0, 3)


def test_selection_prefers_closest_toe(tmp_path):
    """Two GPS records 2 h apart: each time uses the closer toe (the later one on a tie)."""
    from tests.gnss.test_rinex_nav import kepler_values, record

    later = record("G05", (2019, 4, 28, 14, 0, 0), kepler_values(-1.6e-4, 5153.6, 0.0046, 0.95, 50400.0, 2051, tgd1=-1.1e-8, iode=61.0, last=4.0))
    nav = read_nav(write(tmp_path, header() + later + GPS_G05))  # file order reversed on purpose
    tows = np.array([43200.0, 46799.0, 46800.0, 46801.0, 57601.0, 57602.0])
    st = satellite_states(nav, np.full(len(tows), "G05"), week_tow_to_gps_s(2051, tows))
    assert st.iode.tolist() == [60, 60, 61, 61, 61, -1]
