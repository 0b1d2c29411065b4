"""HDL-32E simulation: points on the facades within noise, nothing above the field of view,
and the heading convention (a building due east of a vehicle heading north is on its right)."""

import numpy as np
import pytest

from fgnlos.sim.lidar import HDL32_ELEV_DEG, beam_directions, scan
from fgnlos.sim.params import LidarParams

from sim_helpers import make_city

SENSOR = np.array([0.0, 0.0, 2.1])


def _east_wall_city():
    # heading 0: a = north, c = west; wall face at e = +10 facing west, 150 m tall, 400 m long
    return make_city([((-200.0, -30.0, 0.0), (200.0, -10.0, 150.0))])


def test_points_on_facade_within_noise_and_cut_by_fov():
    city = _east_wall_city()
    lp = LidarParams(azimuth_step_deg=0.4)
    pts = scan(city.scene_at(0.0), SENSOR, 0.0, lp, np.random.default_rng(0))  # heading north
    assert pts.dtype == np.float32
    wall = pts[pts[:, 2] > -2.0]  # above the ground (ground is 2.1 m below the sensor)
    # heading north: east is the sensor's -y (right); the wall plane is y = -10
    assert np.median(wall[:, 1]) == pytest.approx(-10.0, abs=0.01)
    on_plane = np.abs(wall[:, 1] + 10.0) < 4 * lp.range_sigma_m * 1.5
    assert on_plane.mean() > 0.99
    # the top beam (+10.67 deg) hits the 150 m wall at most ~ 100 m range * sin(10.67) above the sensor
    el = np.degrees(np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1])))
    assert el.max() <= HDL32_ELEV_DEG[-1] + 0.05
    assert wall[:, 2].max() < 100.0 * np.sin(np.deg2rad(10.67)) + 0.1  # facade cut at the top of the FOV
    assert np.linalg.norm(pts, axis=1).max() <= lp.max_range_m + 0.1
    # ground points: z = -2.1 within noise
    ground = pts[pts[:, 2] <= -2.0]
    assert np.median(ground[:, 2]) == pytest.approx(-2.1, abs=0.01)


def test_heading_east_puts_wall_ahead():
    city = _east_wall_city()
    lp = LidarParams(azimuth_step_deg=0.5, range_sigma_m=0.0)
    pts = scan(city.scene_at(0.0), SENSOR, np.pi / 2, lp, np.random.default_rng(0))  # heading east
    fwd = pts[(np.abs(pts[:, 1]) < 0.5) & (pts[:, 2] > -1.0)]
    assert fwd[:, 0].min() == pytest.approx(10.0, abs=0.05)


def test_beam_pattern():
    d = beam_directions(0.16)
    assert d.shape == (2250 * 32, 3)
    el = np.degrees(np.arcsin(d[:, 2]))
    assert el.min() == pytest.approx(-30.67) and el.max() == pytest.approx(10.67)
    assert np.diff(np.unique(np.round(el, 6))).mean() == pytest.approx(41.34 / 31)
