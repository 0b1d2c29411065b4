"""Correction models, reflector choice and their application to a RangeTable."""

import numpy as np
import pytest
from nlos_scenes import deg, range_table, walls

from fgnlos.errors import ConfigError, InputError
from fgnlos.frames import az_el_to_enu
from fgnlos.lidar.types import Facades
from fgnlos.nlos import (
    NlosParams,
    apply_nlos,
    choose_reflector,
    correction_for_method,
    nlos_sigma_m,
    paper_delay_m,
)


def test_paper_model_is_two_alpha_cos_el():
    alpha = np.array([5.0, 17.3, 40.0])
    el = deg(20, 45, 72)
    gamma1 = alpha / np.cos(el)  # eq. 8
    gamma2 = gamma1 * np.cos(2 * el)  # eq. 9
    np.testing.assert_allclose(paper_delay_m(alpha, el), gamma1 + gamma2, rtol=1e-12)  # eq. 7
    np.testing.assert_allclose(paper_delay_m(alpha, el), [9.396926, 24.465894, 24.721360], atol=1e-6)


EAST = ((12, -30), (12, 30), 40)  # d = 12, normal pointing west (azimuth 270)
U_SW = az_el_to_enu(deg(240), deg(40))  # in front of the east wall: daz = 30 deg


def test_reflection_delay_matches_image_method_to_1mm():
    r = choose_reflector(U_SW[None], walls(EAST))
    assert r.valid[0] and r.reflector_idx[0] == 0
    far_field = 2 * 12 * np.cos(deg(40)[0]) * np.cos(deg(30)[0])
    assert r.delay_m[0] == pytest.approx(far_field, abs=1e-9)
    assert far_field == pytest.approx(15.9219, abs=1e-4)
    P = r.specular_enu_m[0]
    assert P[0] == pytest.approx(12.0, abs=1e-12)
    # explicit path lengths with a satellite 20,200 km away: |s-P| + |P-rx| - |s-rx|
    s = 2.02e7 * U_SW
    path = np.linalg.norm(s - P) + np.linalg.norm(P) - np.linalg.norm(s)
    assert abs(path - r.delay_m[0]) < 1e-3
    # law of reflection at P: equal angles with the normal (to |P|/|s| ~ 1e-6: P is the far-field point)
    n = np.array([-1.0, 0, 0])
    a_in = (s - P) / np.linalg.norm(s - P)
    a_out = -P / np.linalg.norm(P)
    assert a_in @ n == pytest.approx(a_out @ n, abs=1e-5)


def test_reflector_validity_rules():
    # satellite behind the wall (azimuth 60): the wall shows it its back
    assert not choose_reflector(az_el_to_enu(deg(60), deg(40))[None], walls(EAST)).valid[0]
    # specular point (y = -6.9 m, z = 11.6 m) outside a short / low wall
    assert not choose_reflector(U_SW[None], walls(((12, 0), (12, 30), 40))).valid[0]
    assert not choose_reflector(U_SW[None], walls(((12, -30), (12, 30), 10))).valid[0]
    # leg P -> antenna crosses a wall at y = -3.5 (which cannot reflect: it faces away)
    r = choose_reflector(U_SW[None], walls(EAST, ((3, -3.5), (9, -3.5), 20)))
    assert not r.valid[0] and r.reflector_idx[0] == -1 and np.isnan(r.delay_m[0])
    # leg P -> satellite crosses a wall at y = -12
    assert not choose_reflector(U_SW[None], walls(EAST, ((-10, -12), (10, -12), 40))).valid[0]
    # the same walls moved out of the way do not obstruct
    assert choose_reflector(U_SW[None], walls(EAST, ((-10, -30), (10, -30), 5))).valid[0]


def test_shortest_extra_path_wins():
    north = ((-50, 20), (50, 20), 60)  # d = 20, normal azimuth 180: daz = 60, delay 2*20*cos40*0.5 = 15.32
    r = choose_reflector(U_SW[None], walls(EAST, north))
    assert r.reflector_idx[0] == 1
    assert r.delay_m[0] == pytest.approx(20 * np.cos(deg(40)[0]), abs=1e-9)
    # forbidding it falls back to the east wall
    r = choose_reflector(U_SW[None], walls(EAST, north), exclude_idx=[1])
    assert r.reflector_idx[0] == 0 and r.delay_m[0] == pytest.approx(15.9219, abs=1e-4)


def test_no_facades():
    r = choose_reflector(U_SW[None], Facades.empty())
    assert r.reflector_idx.tolist() == [-1] and not r.valid[0]


# Street canyon along north: west wall x=-10 (top 40 m), east wall x=+12 (top 15 m).
CANYON = walls(((-10, -30), (-10, 30), 40), ((12, -30), (12, 30), 15))
#          LOS  LOS  NLOS(refl W) NLOS(no refl) LOS  LOS  strong
AZ0 = [0, 180, 90, 270, 45, 300, 100]
EL0 = [60, 50, 30, 25, 60, 80, 40]
CN0 = [40, 40, 30, 30, 40, 40, 48]
SATS0 = ["G01", "G02", "G03", "G04", "C01", "C02", "C03"]
# epoch 1: five satellites of two systems, one NLOS: exactly enough for a fix
AZ1, EL1, SATS1 = [0, 180, 90, 45, 300], [60, 50, 30, 60, 80], ["G01", "G02", "G03", "C01", "C02"]


def canyon_table():
    return range_table(AZ0 + AZ1, EL0 + EL1, CN0 + [40, 40, 30, 40, 40], SATS0 + SATS1, [0] * 7 + [1] * 5, 2)


ALPHA_E = np.hypot(12, 6.5)  # eq. 2 distance to the east facade's centre (12, 0, 6.5)
ALPHA_W = np.hypot(10, 19)


@pytest.mark.parametrize("mode", ["exact", "skyplot"])
def test_apply_labels_and_exclusion(mode):
    t = canyon_table()
    a = apply_nlos(t, [CANYON, CANYON], "none", mode=mode)
    assert np.flatnonzero(a.table.nlos.flag).tolist() == [2, 3, 9]
    assert a.blocking_facade[[2, 3, 9]].tolist() == [1, 0, 1]
    assert np.array_equal(a.table.pseudorange_m, t.pseudorange_m)
    e = apply_nlos(t, [CANYON, CANYON], "exclude", mode=mode)
    assert e.n_nlos.tolist() == [2, 1] and e.n_excluded.tolist() == [2, 1]
    assert e.n_usable.tolist() == [5, 4]
    # wls_ne loses epoch 1 (4 satellites, GPS+BeiDou need 5); the others keep it
    assert e.available.tolist() == [True, False]
    assert a.available.tolist() == [True, True]
    assert np.array_equal(t.usable, np.ones(12, bool))  # the input is not modified


def test_apply_paper_and_reflector():
    t = canyon_table()
    p = apply_nlos(t, [CANYON, CANYON], "paper", mode="exact")
    want = {2: 2 * ALPHA_E * np.cos(deg(30)[0]), 3: 2 * ALPHA_W * np.cos(deg(25)[0]), 9: 2 * ALPHA_E * np.cos(deg(30)[0])}
    for row, d in want.items():
        assert p.table.nlos.delay_m[row] == pytest.approx(d, abs=1e-9)
        assert p.table.pseudorange_m[row] == pytest.approx(2.2e7 - d, abs=1e-6)
        assert p.table.sigma_m[row] == pytest.approx(np.hypot(3.0, 0.1 * d), abs=1e-9)
    assert p.n_corrected.tolist() == [2, 1] and p.table.usable.all()

    r = apply_nlos(t, [CANYON, CANYON], "reflector", mode="exact")
    # G03 (az 90, el 30) reflects off the west wall (d=10, daz=0): 2*10*cos30; its leg clears the 15 m east wall
    assert r.reflector_idx[[2, 9]].tolist() == [0, 0]
    assert r.table.nlos.delay_m[2] == pytest.approx(20 * np.cos(deg(30)[0]), abs=1e-9)
    np.testing.assert_allclose(r.reflector_normal_enu[2], [1, 0, 0], atol=1e-12)
    np.testing.assert_allclose(r.reflector_point_enu_m[2], [-10, -30, 40], atol=1e-12)
    # G04 (az 270, el 25) could only reflect off the east wall, but that leg hits the 40 m west wall:
    # default policy: kept uncorrected, sigma x 3
    assert r.reflector_idx[3] == -1 and r.table.nlos.delay_m[3] == 0 and r.downweighted[3]
    assert r.table.sigma_m[3] == pytest.approx(9.0) and r.table.usable[3]
    assert r.n_corrected.tolist() == [1, 1]
    x = apply_nlos(t, [CANYON, CANYON], "reflector", NlosParams(no_reflector="exclude"), mode="exact")
    assert not x.table.usable[3] and x.n_excluded.tolist() == [1, 0]
    f = apply_nlos(t, [CANYON, CANYON], "reflector", NlosParams(no_reflector="paper"), mode="exact")
    # the fallback reads alpha as the perpendicular distance to the wall across the 22 m street from the
    # blocking west wall (12 m)
    assert f.table.nlos.delay_m[3] == pytest.approx(24 * np.cos(deg(25)[0]), abs=1e-9) and f.n_corrected.tolist() == [2, 1]


def test_apply_without_facades_and_bad_calls():
    t = canyon_table()
    a = apply_nlos(t, [None, Facades.empty()], "reflector")
    assert not a.table.nlos.flag.any() and a.n_corrected.sum() == 0
    with pytest.raises(ConfigError, match="nlos.correction"):
        apply_nlos(t, [None, None], "wls_nc")
    with pytest.raises(ConfigError, match="nlos.mode"):
        apply_nlos(t, [None, None], "paper", mode="raytrace")
    with pytest.raises(InputError, match="1 facade sets for a table of 2 epochs"):
        apply_nlos(t, [None], "paper")
    with pytest.raises(ValueError, match="without NLOS corrections"):
        apply_nlos(apply_nlos(t, [CANYON, CANYON], "paper").table, [CANYON, CANYON], "paper")


def test_unusable_rows_are_not_labelled():
    t = canyon_table()
    t.usable[2] = False
    t.elev_rad[2] = np.nan  # e.g. no ephemeris
    a = apply_nlos(t, [CANYON, CANYON], "paper", mode="exact")
    assert not a.table.nlos.flag[2] and a.table.nlos.flag[3]


def test_sigma_and_method_names():
    np.testing.assert_allclose(nlos_sigma_m([3.0, 3.0], [0.0, 16.0], 0.25), [3.0, 5.0])
    assert [correction_for_method(m) for m in ("wls", "wls_ne", "wls_nc", "wls_nc_reflector", "fgo_window_nc_huber", "fgo_snapshot")] == [
        "none", "exclude", "paper", "reflector", "paper", "none"]


def test_params_from_config():
    p = NlosParams.from_dict({"snr_threshold_dbhz": "40", "no_reflector": "exclude"})
    assert p.snr_threshold_dbhz == 40.0 and p.s_threshold_deg2 == 10.0 and p.theta_thres_deg == 5.0
    with pytest.raises(ConfigError, match="'nlos.s_thres'"):
        NlosParams.from_dict({"s_thres": 3})
    with pytest.raises(ConfigError, match="'nlos.theta_thres_deg'.*>= 0"):
        NlosParams.from_dict({"theta_thres_deg": -1})
    with pytest.raises(ConfigError, match="'nlos.end_margin_z'.*>= 0"):
        NlosParams.from_dict({"end_margin_z": -1})
    assert NlosParams().end_margin_z == 1.0 and NlosParams().margin_z == 2.0
    with pytest.raises(ConfigError, match="'nlos.no_reflector'"):
        NlosParams(no_reflector="ignore")
    with pytest.raises(ConfigError, match="must be a number"):
        NlosParams.from_dict({"delay_sigma_frac": "lots"})
