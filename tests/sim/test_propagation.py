"""Ray tracer against hand-computed geometry."""

import numpy as np
import pytest

from fgnlos.sim.propagation import (KIND_DIFFRACTED, KIND_DOUBLE, KIND_LOS, KIND_LOST, KIND_SINGLE,
                                    knife_edge_loss_db, trace_epoch)

from sim_helpers import make_city, prop, sat_at

WL = 0.19029367


def _trace(city, r, sats, **kw):
    cn0 = np.full(len(sats), 45.0)
    return trace_epoch(city.scene_at(0.0), city.faces_at(0.0), np.asarray(r, float), np.asarray(sats), cn0,
                       city.reflection_loss_db, prop(**kw), WL)


# Street along north (heading 0: a = north, c = west). West wall face at e = -10 (c = +10),
# tall east wall face at e = +8 (c = -8). Antenna at the origin, 1.8 m up.
R = np.array([0.0, 0.0, 1.8])
WEST = ((-200.0, 10.0, 0.0), (200.0, 30.0, 60.0))  # box 0, its c=lo side (face id 2) faces east
EAST = ((-200.0, -30.0, 0.0), (200.0, -8.0, 12.0))  # box 1, its c=hi side (face id 7) faces west
# (12 m: blocks the direct rays of the tests, and the reflected legs from the west wall clear it)


def test_open_sky_all_los():
    city = make_city([((500.0, 500.0, 0.0), (510.0, 510.0, 10.0))])  # one box far away, behind the sky
    sats = np.array([sat_at(R, az, el) for az, el in [(0, 10), (90, 25), (180, 45), (270, 80), (33, 5)]])
    ep = _trace(city, R, sats)
    assert np.all(ep.kind == KIND_LOS)
    assert np.all(ep.delay_m == 0.0)


@pytest.mark.parametrize("az_deg,el_deg", [(90.0, 30.0), (110.0, 40.0), (70.0, 25.0)])
def test_single_bounce_delay_matches_2d_cos_el_cos_daz(az_deg, el_deg):
    """Satellite east, behind the tall east wall, reflected by the west wall (d = 10 m)."""
    city = make_city([WEST, EAST])
    s = sat_at(R, az_deg, el_deg)
    ep = _trace(city, R, [s], double_bounce=False, diffraction=False)
    assert ep.kind[0] == KIND_SINGLE
    assert ep.reflector_id[0] == 0 * 4 + 2  # the west wall's east-facing side
    daz = np.deg2rad(az_deg - 90.0)  # the west wall's normal points east (az 90)
    far_field = 2 * 10.0 * np.cos(np.deg2rad(el_deg)) * np.cos(daz)
    assert ep.delay_m[0] == pytest.approx(far_field, abs=1e-3)
    # exact image method with the finite satellite distance
    r_img = R - np.array([20.0, 0.0, 0.0])
    exact = np.linalg.norm(s - r_img) - np.linalg.norm(s - R)
    assert ep.delay_m[0] == pytest.approx(exact, abs=1e-6)
    # the specular point is on the west wall at the height of the mirrored ray
    p = ep.point_enu_m[0]
    assert p[0] == pytest.approx(-10.0, abs=1e-9)
    assert p[2] == pytest.approx(1.8 + 10.0 / np.cos(daz) * np.tan(np.deg2rad(el_deg)), abs=1e-3)


def test_reflector_too_low_loses_the_signal():
    low_west = ((-200.0, 10.0, 0.0), (200.0, 30.0, 5.0))  # specular point would be at 7.6 m
    city = make_city([low_west, EAST])
    ep = _trace(city, R, [sat_at(R, 90.0, 30.0)], double_bounce=False, diffraction=False)
    assert ep.kind[0] == KIND_LOST


def test_double_bounce_exact_image_path():
    """Satellite west behind the west wall (h 45 m): the single bounce off the east wall would
    cross the west wall at 32.8 m (blocked), the path east wall -> west wall -> antenna at 56.6 m."""
    west = ((-200.0, 10.0, 0.0), (200.0, 30.0, 45.0))
    east = ((-200.0, -30.0, 0.0), (200.0, -8.0, 200.0))
    city = make_city([west, east])
    s = sat_at(R, 270.0, 50.0)
    ep = _trace(city, R, [s], diffraction=False)
    assert ep.kind[0] == KIND_DOUBLE
    assert (ep.reflector_id[0], ep.reflector2_id[0]) == (2, 7)  # nearest bounce on the west wall
    r1 = R * [1, 1, 1] - np.array([20.0, 0, 0])  # mirror in e = -10
    r2 = r1 + np.array([2 * (8.0 - r1[0]), 0, 0])  # mirror in e = +8
    exact = np.linalg.norm(s - r2) - np.linalg.norm(s - R)
    assert ep.delay_m[0] == pytest.approx(exact, abs=1e-6)
    assert ep.delay_m[0] == pytest.approx(2 * 18.0 * np.cos(np.deg2rad(50.0)), abs=1e-3)
    assert ep.loss_db[0] == pytest.approx(20.0)  # two reflections of 10 dB


def test_knife_edge_diffraction_over_a_roof():
    """Wall across the view to the east at 20 m, roof 10 m above the antenna; satellite 1 deg below the edge."""
    wall = ((-200.0, -40.0, 0.0), (200.0, -20.0, 11.8))
    city = make_city([wall])
    el_edge = np.degrees(np.arctan2(10.0, 20.0))
    s = sat_at(R, 90.0, el_edge - 1.0)
    ep = _trace(city, R, [s])
    assert ep.kind[0] == KIND_DIFFRACTED
    el = np.deg2rad(el_edge - 1.0)
    excess = np.hypot(20.0, 10.0) - (20.0 * np.cos(el) + 10.0 * np.sin(el))
    assert ep.delay_m[0] == pytest.approx(excess, abs=1e-6)
    assert ep.loss_db[0] == pytest.approx(float(knife_edge_loss_db(2 * np.sqrt(excess / WL))), abs=1e-9)
    assert np.allclose(ep.point_enu_m[0], [20.0, 0.0, 11.8], atol=1e-6)


def test_knife_edge_loss_values():
    # ITU-R P.526 eq. 31: J(0) = 6.0 dB (grazing), J(1) = 13.93 dB, 0 below nu = -0.78
    assert knife_edge_loss_db(0.0) == pytest.approx(6.03, abs=0.01)
    assert knife_edge_loss_db(1.0) == pytest.approx(13.93, abs=0.01)
    assert knife_edge_loss_db(-1.0) == 0.0
