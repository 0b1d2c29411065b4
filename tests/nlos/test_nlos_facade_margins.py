"""Algorithm 3's margins from each facade's uncertainty (detection.facade_margins)."""

from dataclasses import replace

import numpy as np
from nlos_scenes import deg, walls

from fgnlos.lidar.types import Facades
from fgnlos.nlos.detection import detect_nlos, facade_margins
from fgnlos.nlos.facade_map import FacadeMap, FacadeMapParams
from fgnlos.nlos.params import NlosParams

WEAK = 30.0  # dB-Hz, below the C/N0 rule


def with_sigma(fac: Facades, end_m, top_m) -> Facades:
    return replace(fac, end_sigma_m=np.full((fac.n, 2), float(end_m)), top_sigma_m=np.full(fac.n, float(top_m)))


def north_wall():
    # 20 m north, x -20..20, top 30 m: top elevation at azimuth 0 is atan(30/20) = 56.31 deg
    return walls(((-20, 20), (20, 20), 30.0))


def test_a_list_top_gets_a_wider_top_margin_than_a_scanned_top():
    sat_az, sat_el = deg(0.0), deg(55.3)  # 1 deg below the top edge
    seen = with_sigma(north_wall(), 0.3, 0.05)  # beam-gap std of a scanned top
    listed = with_sigma(north_wall(), 0.3, 3.0)  # a top from the height list
    assert detect_nlos(sat_az, sat_el, [WEAK], seen).flag[0]
    assert not detect_nlos(sat_az, sat_el, [WEAK], listed).flag[0]
    # the list top's margin: 2 x 3 m moves the top's elevation by 6 * 20 / (20^2 + 30^2) rad = 15.9 deg at the
    # midpoint; a satellite 20 deg below the top is beyond it
    assert detect_nlos(sat_az, deg(36.3), [WEAK], listed).flag[0]
    s_seen, s_list = facade_margins(seen, NlosParams())[2], facade_margins(listed, NlosParams())[2]
    assert s_list[0] > 50 * (s_seen[0] - NlosParams().s_threshold_deg2)


def test_a_sharp_end_gets_a_narrower_theta_than_table_1():
    # F end at (20, 20): azimuth 45 deg, 28.3 m away. A satellite 2 deg inside that end, 20 deg below the top.
    sat_az, sat_el = deg(43.0), deg(30.0)
    fixed = north_wall()  # no uncertainty: Table 1's theta 5 deg -> LOS
    assert not detect_nlos(sat_az, sat_el, [WEAK], fixed).flag[0]
    # end_margin_z 1: theta = max(1 deg, atan(0.3 / 28.3) = 0.6 deg) = the 1 deg floor
    sharp = with_sigma(north_wall(), 0.3, 0.05)
    assert detect_nlos(sat_az, sat_el, [WEAK], sharp).flag[0]
    vague = with_sigma(north_wall(), 4.0, 0.05)  # atan(4 / 28.3) = 8 deg
    assert not detect_nlos(sat_az, sat_el, [WEAK], vague).flag[0]
    te, tf, _ = facade_margins(sharp, NlosParams())
    assert np.degrees(tf[0]) == 1.0  # theta_min_deg
    te, tf, _ = facade_margins(sharp, NlosParams(end_margin_z=2.0))
    assert np.degrees(tf[0]) == np.degrees(np.arctan2(0.6, np.hypot(20, 20)))  # 1.2 deg
    assert np.degrees(facade_margins(vague, NlosParams())[1][0]) == np.degrees(np.arctan2(4.0, np.hypot(20, 20)))
    # switched off: the fixed margins although the facade carries sigmas
    assert not detect_nlos(sat_az, sat_el, [WEAK], sharp, NlosParams(facade_margins=False)).flag[0]


def test_the_map_keeps_an_end_seen_twice_and_grows_a_remembered_one_with_the_drive():
    m = FacadeMap(FacadeMapParams(odo_scale_sigma=0.01, remembered_end_deg=0.0))
    wall = with_sigma(walls(((12, -20), (12, 30), 40.0)), 0.3, 0.05)
    m.update(0.0, np.zeros(2), wall)
    out = m.update(1.0, np.zeros(2), wall)  # the same wall again, ends at the same place
    assert out.n == 1
    np.testing.assert_allclose(out.end_sigma_m, 0.3)  # the frame facade keeps its own ends (not extended)
    np.testing.assert_allclose(m.end_sig[0], 0.3)  # seen twice at the same place: as sharp as one (correlated frames)
    # driven 100 m away (wall no longer in the frame): its ends carry 1 % of 100 m of drift
    out = m.update(2.0, np.array([0.0, 100.0]), Facades.empty())
    assert out.n == 1 and out.has_sigma
    np.testing.assert_allclose(out.end_sigma_m[0], np.hypot(0.3, 1.0))
    np.testing.assert_allclose(out.top_sigma_m[0], 0.05)


def test_a_remembered_end_keeps_table_1s_margin():
    m = FacadeMap(FacadeMapParams())  # remembered_end_deg 5
    m.update(0.0, np.zeros(2), with_sigma(walls(((12, -20), (12, 30), 40.0)), 0.3, 0.05))
    out = m.update(1.0, np.zeros(2), Facades.empty())  # not in this frame
    r = np.hypot(12.0, [20.0, 30.0])
    np.testing.assert_allclose(np.sort(out.end_sigma_m[0]), np.sort(r * np.tan(np.radians(5.0)) / 2.0))
    # its sigma turns it by 5 deg at 2 sigma: Table 1's margin at end_margin_z 2, half of it at the default 1
    te, tf, _ = facade_margins(out, NlosParams(end_margin_z=2.0))
    assert min(np.degrees(te[0]), np.degrees(tf[0])) >= 5.0 - 1e-9
    te, tf, _ = facade_margins(out, NlosParams())
    np.testing.assert_allclose(np.degrees([te[0], tf[0]]), np.degrees(np.arctan(np.tan(np.radians(5.0)) / 2.0)))
