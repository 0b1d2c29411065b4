"""Algorithm 3 on constructed skyplots with known answers."""

import numpy as np
import pytest
from nlos_scenes import deg, walls
from shapely.geometry import Polygon

from fgnlos.errors import InputError
from fgnlos.lidar.types import Facades
from fgnlos.nlos import NlosParams, detect_nlos, skyplot_xy_deg

# wall due north, 15 m away, 30 m above the antenna, from x=-20 to x=+20:
# top edge at el atan(30/15)=63.43 deg straight north, corners E (az 306.87) and
# F (az 53.13) at el atan(30/25)=50.19 deg -- the edge crosses north.
NORTH = walls(((-20, 15), (20, 15), 30))
AZ_E = 360 - np.degrees(np.arctan2(20, 15))
MODES = ("skyplot", "exact")


def run(az_deg, el_deg, cn0=35.0, fac=NORTH, mode="skyplot", **kw):
    az = np.atleast_1d(az_deg)
    return detect_nlos(deg(*az), deg(*np.atleast_1d(el_deg)), np.broadcast_to(cn0, az.shape).astype(float), fac, NlosParams(**kw), mode)


@pytest.mark.parametrize("mode", MODES)
def test_known_answers(mode):
    # behind the wall / above the edge / within theta_thres of E / just outside the margin / strong C/N0
    lab = run([0, 0, AZ_E + 3, AZ_E + 7, 0, 0], [30, 75, 20, 20, 30, 30], cn0=[35, 35, 35, 35, 46, 45], mode=mode)
    assert lab.flag.tolist() == [True, False, False, True, False, True]
    assert lab.blocking_facade.tolist() == [0, -1, -1, 0, -1, 0]


@pytest.mark.parametrize("mode", MODES)
def test_azimuth_wraparound(mode):
    # the north edge spans az 306.9..360..53.1; satellites at 359 and 1 deg are behind it, 180 is not
    lab = run([359.0, 1.0, 0.5, 180.0, 90.0], [20, 20, 20, 20, 20], mode=mode)
    assert lab.flag.tolist() == [True, True, True, False, False]


def test_triangle_area_threshold_is_chord_length_times_distance():
    # at az 0 the chord EF lies at radius r_c = r_E cos(53.13 deg); S = |EF| * h (deg^2)
    r_e = 90 - np.degrees(np.arctan2(30, 25))
    half = np.arctan2(20, 15)
    r_c, chord = r_e * np.cos(half), 2 * r_e * np.sin(half)
    h_just_inside = 9.9 / chord  # S = 9.9 < 10 -> LOS
    h_beyond = 10.1 / chord
    lab = run([0, 0], [90 - (r_c + h_just_inside), 90 - (r_c + h_beyond)])
    assert lab.flag.tolist() == [False, True]
    # with S_threshold 0 even the first is NLOS
    assert run(0, 90 - (r_c + h_just_inside), s_threshold_deg2=0.0).flag.tolist() == [True]


def test_chord_vs_exact_edge():
    # the true edge straight north is at el 63.43 deg, the skyplot chord at 90 - r_c = 66.1 deg:
    # a satellite at 65 deg is truly above the building (exact: LOS) but beyond the chord (skyplot: NLOS)
    assert run(0, 65, mode="skyplot").flag[0]
    assert not run(0, 65, mode="exact").flag[0]
    assert run(0, 63.0, mode="exact").flag[0]
    assert not run(0, 63.9, mode="exact").flag[0]


def _reference_labels(az, el, cn0, fac, p):
    """Scalar reading of Algorithm 3 with shapely areas (independent of the vectorised code)."""
    e_az, e_el, f_az, f_el = fac.top_edge_az_el()
    out = np.zeros(len(az), bool)
    for i in range(len(az)):
        S = skyplot_xy_deg(az[i], el[i])
        for j in range(fac.n):
            E, F, O = skyplot_xy_deg(e_az[j], e_el[j]), skyplot_xy_deg(f_az[j], f_el[j]), np.zeros(2)
            area = sum(Polygon([a, b, c]).area for a, b, c in [(S, E, O), (S, F, O), (S, E, F)]) - Polygon([E, O, F]).area
            ang = lambda a, b: np.degrees(np.arccos(np.clip(a @ b / np.linalg.norm(a) / np.linalg.norm(b), -1, 1)))
            t1, t2, eof = ang(E, S), ang(F, S), ang(E, F)
            if cn0[i] > p.snr_threshold_dbhz or t1 < p.theta_thres_deg or t2 < p.theta_thres_deg:
                continue
            if area > p.s_threshold_deg2 and abs(t1 + t2 - eof) < 1e-6 and eof < 180:
                out[i] = True
    return out


def test_vectorised_matches_scalar_reference():
    rng = np.random.default_rng(5)
    fac = walls(((-20, 15), (20, 15), 30), ((12, -30), (12, 10), 45), ((-9, -5), (-9, -25), 12), ((-30, -40), (10, -40), 60))
    az = rng.uniform(0, 2 * np.pi, 400)
    el = rng.uniform(0, np.pi / 2, 400)
    cn0 = rng.uniform(25, 50, 400)
    p = NlosParams()
    lab = detect_nlos(az, el, cn0, fac, p)
    ref = _reference_labels(az, el, cn0, fac, p)
    assert 40 < ref.sum() < 360  # a meaningful mix
    assert np.array_equal(lab.flag, ref)
    # exact mode agrees with skyplot mode except near the edges: at least 90 % here
    ex = detect_nlos(az, el, cn0, fac, p, mode="exact")
    assert np.mean(ex.flag == lab.flag) > 0.9


@pytest.mark.parametrize("mode", MODES)
def test_nearest_blocking_facade(mode):
    fac = walls(((-20, 30), (20, 30), 90), ((-20, 15), (20, 15), 30))  # far tall wall first, near wall second
    lab = run([0], [20], fac=fac, mode=mode)
    assert lab.flag[0] and lab.blocking_facade[0] == 1
    # above the near wall (true edge 63.4 deg, chord 66.1 deg, 66 is within S_threshold of it), below the far one (71.6)
    lab = run([0], [66], fac=fac, mode=mode)
    assert lab.flag[0] and lab.blocking_facade[0] == 0


@pytest.mark.parametrize("mode", MODES)
def test_satellite_exactly_on_edge_end_is_los(mode):
    e_az, e_el, f_az, f_el = NORTH.top_edge_az_el()
    lab = detect_nlos(np.r_[e_az, f_az], np.r_[e_el, f_el], [30.0, 30.0], NORTH, mode=mode)
    assert not lab.flag.any()
    # with theta_thres 0 the ends are not exempt, but a point exactly on the edge is not beyond it either
    lab = detect_nlos(np.r_[e_az, f_az], np.r_[e_el, f_el], [30.0, 30.0], NORTH, NlosParams(theta_thres_deg=0.0), mode=mode)
    assert not lab.flag.any()


@pytest.mark.parametrize("mode", MODES)
def test_zero_length_edge_never_blocks(mode):
    fac = walls(((0, 15), (0, 15), 30), ((-20, 15), (20, 15), 30))
    lab = run([0, 0], [30, 30], fac=fac, mode=mode)
    assert lab.flag.all() and (lab.blocking_facade == 1).all()
    lab = run([0], [30], fac=walls(((0, 15), (0, 15), 30)), mode=mode)
    assert not lab.flag[0]


@pytest.mark.parametrize("mode", MODES)
def test_elevation_domain(mode):
    # below the horizon: defined as LOS, no error; zenith: LOS
    assert run([0, 0], [-5, 90], mode=mode).flag.tolist() == [False, False]
    with pytest.raises(InputError, match="outside"):
        detect_nlos(deg(0), np.array([np.pi / 2 + 1e-3]), [30.0], NORTH, mode=mode)
    with pytest.raises(InputError, match="degrees passed as radians"):
        detect_nlos(deg(0), np.array([45.0]), [30.0], NORTH, mode=mode)  # degrees, not radians
    with pytest.raises(InputError, match="satellite 1"):
        detect_nlos(deg(0, 0), np.array([0.3, -2.0]), [30.0, 30.0], NORTH, mode=mode)
    with pytest.raises(InputError, match="non-finite"):
        detect_nlos(deg(0), np.array([np.nan]), [30.0], NORTH, mode=mode)


def test_bad_inputs_one_line():
    with pytest.raises(InputError, match="equal 1-D shapes"):
        detect_nlos(deg(0, 1), deg(30), [30.0], NORTH)
    with pytest.raises(InputError, match="mode"):
        detect_nlos(deg(0), deg(30), [30.0], NORTH, mode="raytrace")
    bad = walls(((-20, 15), (20, 15), 30))
    bad.e_enu_m[0, 0] = np.nan
    with pytest.raises(InputError, match="facade 0") as ei:
        detect_nlos(deg(0), deg(30), [30.0], bad)
    assert "\n" not in str(ei.value)


def test_nan_cn0_lets_geometry_decide_and_empty_inputs():
    assert run(0, 30, cn0=np.nan).flag[0]
    lab = detect_nlos(deg(0), deg(30), [30.0], Facades.empty())
    assert lab.flag.tolist() == [False] and lab.blocking_facade.tolist() == [-1]
    lab = detect_nlos(np.zeros(0), np.zeros(0), np.zeros(0), NORTH)
    assert lab.flag.shape == (0,)


def test_building_due_east_of_vehicle():
    # conventions.md's sign check: a wall due east is seen at azimuth 90 deg (clockwise from north)
    east = walls(((15, -20), (15, 20), 30))
    assert run([90, 270], [30, 30], fac=east).flag.tolist() == [True, False]


@pytest.mark.parametrize("mode", MODES)
def test_labels_invariant_under_rotating_the_whole_scene(mode):
    # rotating facades and satellites by the same azimuth moves edges across north at some angles:
    # the labels must not change (no azimuth wrap-around bug anywhere)
    rng = np.random.default_rng(11)
    fac = walls(((-20, 15), (20, 15), 30), ((12, -30), (12, 10), 45), ((-9, -5), (-9, -25), 12))
    az = rng.uniform(0, 2 * np.pi, 300)
    el = rng.uniform(0, np.pi / 2, 300)
    cn0 = np.full(300, 30.0)
    ref = detect_nlos(az, el, cn0, fac, mode=mode)
    assert 30 < ref.flag.sum() < 270
    for rot_deg in (17.0, 90.0, 143.0, 250.0, 333.0):
        c, s = np.cos(np.radians(rot_deg)), np.sin(np.radians(rot_deg))
        R = np.array([[c, s, 0], [-s, c, 0], [0, 0, 1]])  # clockwise by rot_deg seen from above
        rf = Facades(fac.e_enu_m @ R.T, fac.f_enu_m @ R.T, fac.bottom_z_m, fac.normal_enu @ R.T, fac.normal_distance_m, fac.alpha_m, fac.truncated)
        lab = detect_nlos(np.mod(az + np.radians(rot_deg), 2 * np.pi), el, cn0, rf, mode=mode)
        assert np.array_equal(lab.flag, ref.flag) and np.array_equal(lab.blocking_facade, ref.blocking_facade)
