"""Walls cut by occluders joined again, corners closed, and bus-sized boxes as temporary blockers."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from fgnlos.lidar.perception import PerceptionParams, _join_walls, perceive
from fgnlos.nlos.detection import detect_nlos

from .conftest import SENSOR_H
from .synthetic import Box, scan, wall


def _wall_pieces(res, y_wall):
    """(left, right) x of the building facades on the plane y = y_wall (sensor frame), sorted."""
    out = []
    for s in res.surfaces:
        if abs(s.e_lidar_m[1] - y_wall) < 0.5 and abs(s.f_lidar_m[1] - y_wall) < 0.5:
            out.append(sorted([s.e_lidar_m[0], s.f_lidar_m[0]]))
    return sorted(out)


@pytest.fixture(scope="module")
def van_scene():
    """Facade y=-12 (x -40..40, 25 m) behind a 4 x 2 x 3.5 m van at (0, -6), taller than the top
    beam there: its shadow cuts the wall between x = -2 * 12 / 5 = -4.8 and +4.8."""
    boxes = [wall(-40, -12, 40, -12, 25.0), Box(0.0, -6.0, -SENSOR_H, 4.0, 2.0, 3.5)]
    return scan(boxes, SENSOR_H, seed=4)


def test_wall_cut_by_a_van_is_joined_in_its_shadow(van_scene):
    p = PerceptionParams()
    unjoined = _wall_pieces(perceive(van_scene, replace(p, join_gap_m=0.0, corner_gap_m=0.0), 0.0), -12.0)
    assert len(unjoined) == 2
    gap = unjoined[1][0] - unjoined[0][1]
    assert gap == pytest.approx(9.6, abs=0.5)  # the shadow
    res = perceive(van_scene, p, 0.0)
    joined = _wall_pieces(res, -12.0)
    assert len(joined) == 2
    mid = 0.5 * (unjoined[0][1] + unjoined[1][0])
    # the facing ends meet in the middle of the shadow: one joint, not two edge ends
    assert joined[0][1] == pytest.approx(mid, abs=0.05) and joined[1][0] == pytest.approx(mid, abs=0.05)
    assert joined[0][0] == pytest.approx(unjoined[0][0], abs=1e-6)  # the free ends stay
    # the joint is a wall's interior for Algorithm 3: a satellite behind the middle of the
    # shadow, below the top, is NLOS; the pieces alone leave it in an open gap (LOS)
    mid_az = np.radians(np.degrees(np.arctan2(12.0, mid)))  # heading 0: sensor x north, y west
    sat = (np.array([mid_az]), np.radians([30.0]), np.array([35.0]))
    assert detect_nlos(*sat, res.facades).flag[0]
    pieces = perceive(van_scene, replace(p, join_gap_m=0.0, corner_gap_m=0.0), 0.0).facades
    assert not detect_nlos(*sat, pieces).flag[0]
    assert np.allclose(res.facades.end_sigma_m, p.end_sigma_m)  # an interior joint is no end


def test_neighbours_of_different_heights_behind_a_van_keep_their_ends():
    """Two touching buildings, 25 m and 12 m tall, meet behind the van: the step between their
    tops is a real edge end, so the pieces are not joined across the shadow."""
    import pymap3d

    from fgnlos.lidar.heights import FootprintHeightList
    from fgnlos.lidar.transform import SensorPose

    llh = (22.2975, 114.1722, 5.0)
    boxes = [wall(-40, -12, 0, -12, 25.0), wall(0, -12, 40, -12, 12.0), Box(0.0, -6.0, -SENSOR_H, 4.0, 2.0, 3.5)]
    points = scan(boxes, SENSOR_H, seed=6)
    rings = []
    for n0, n1 in ((-40.0, 0.0), (0.0, 40.0)):  # heading north: sensor y=-12 is 12 m east
        la, lo, _ = pymap3d.enu2geodetic(np.array([12.0, 22.0, 22.0, 12.0, 12.0]), np.array([n0, n0, n1, n1, n0]), 0.0, *llh)
        rings.append([np.c_[lo, la]])
    heights = FootprintHeightList(rings, [25.0, 12.0])
    res = perceive(points, PerceptionParams(), pose=SensorPose(0.0), height_list=heights, receiver_llh=llh)
    pieces = _wall_pieces(res, -12.0)
    assert len(pieces) == 2
    assert pieces[0][1] == pytest.approx(-4.8, abs=0.4) and pieces[1][0] == pytest.approx(4.8, abs=0.4)
    # without the list both tops are lower bounds (cut by the top beam): one wall as far as
    # the scan can tell, so they are joined
    same = _wall_pieces(perceive(points, PerceptionParams(), 0.0), -12.0)
    assert same[0][1] == pytest.approx(0.0, abs=0.3) and same[1][0] == pytest.approx(0.0, abs=0.3)


def test_gap_between_buildings_is_not_bridged():
    """Two buildings of one street front, 6 m apart: the scan sees the ground and the back
    building through the opening, so its ends stay where the buildings end."""
    boxes = [wall(-40, -12, -3, -12, 25.0), wall(3, -12, 40, -12, 25.0), wall(-10, -40, 10, -40, 20.0)]
    res = perceive(scan(boxes, SENSOR_H, seed=5), PerceptionParams(), 0.0)
    pieces = _wall_pieces(res, -12.0)
    assert len(pieces) == 2
    assert pieces[0][1] == pytest.approx(-3.0, abs=0.3) and pieces[1][0] == pytest.approx(3.0, abs=0.3)
    assert np.allclose(res.facades.end_sigma_m, PerceptionParams().end_sigma_m)


def _geo(lines):
    left = np.array([a for a, _ in lines], float)
    right = np.array([b for _, b in lines], float)
    d = right - left
    n = np.c_[-d[:, 1], d[:, 0]] / np.linalg.norm(d, axis=1, keepdims=True)
    n[(n * left).sum(1) > 0] *= -1  # toward the sensor
    return dict(left=left, right=right, normal_l=np.c_[n, np.zeros(len(n))], top=np.full(len(n), 20.0))


def test_corner_ends_meet_at_the_walls_intersection():
    """Walls y=8 and x=20 meet at (20, 8); perception left them 1.2 and 0.9 m short of it."""
    g = _geo([((-30.0, 8.0), (18.8, 8.0)), ((20.0, 7.1), (20.0, -15.0))])
    no_points = np.zeros((0, 3))
    _join_walls(g, no_points, np.zeros(0, bool), PerceptionParams())
    np.testing.assert_allclose(g["right"][0], [20.0, 8.0], atol=1e-9)
    np.testing.assert_allclose(g["left"][1], [20.0, 8.0], atol=1e-9)
    np.testing.assert_allclose(g["left"][0], [-30.0, 8.0])  # the far ends stay
    # 2.5 m short: farther than corner_gap_m, two separate ends
    g = _geo([((-30.0, 8.0), (17.5, 8.0)), ((20.0, 7.1), (20.0, -15.0))])
    _join_walls(g, no_points, np.zeros(0, bool), PerceptionParams())
    np.testing.assert_allclose(g["right"][0], [17.5, 8.0])
    # a wall reaching 1 m past the other's line (a T, a tower's side above a podium) is not cut
    g = _geo([((-30.0, 8.0), (21.0, 8.0)), ((20.0, 7.1), (20.0, -15.0))])
    _join_walls(g, no_points, np.zeros(0, bool), PerceptionParams())
    np.testing.assert_allclose(g["right"][0], [21.0, 8.0])
    np.testing.assert_allclose(g["left"][1], [20.0, 7.1])


def test_bus_is_a_temporary_blocker_with_its_scanned_top(bus_scene):
    """The 12 x 2.5 x 4.4 m bus at y=-6 (side at y=-4.75) blocks as its one sensor-facing
    side, x -6..6, up to its highest scanned point; the 4.5 m car is no blocker."""
    res = perceive(bus_scene, PerceptionParams(), 0.0)
    tmp = res.facades.temporary_mask
    assert tmp.sum() == 1
    i = int(np.flatnonzero(tmp)[0])
    f = res.facades
    assert f.normal_distance_m[i] == pytest.approx(4.75, abs=0.15)
    xs = sorted([f.e_enu_m[i, 1], f.f_enu_m[i, 1]])  # heading 0: sensor x is north
    assert xs == pytest.approx([-6.0, 6.0], abs=0.3)
    bus_pts = bus_scene[(np.abs(bus_scene[:, 1] + 5.4) < 0.7) & (np.abs(bus_scene[:, 0]) < 6.2)]
    assert f.e_enu_m[i, 2] == pytest.approx(bus_pts[:, 2].max(), abs=0.05)
    assert f.bottom_z_m[i] == pytest.approx(-SENSOR_H, abs=0.2)
    assert not f.truncated[i]
    assert len(res.surfaces) == int((~tmp).sum())  # records are the buildings only
    off = perceive(bus_scene, replace(PerceptionParams(), blockers=False), 0.0).facades
    assert not off.temporary_mask.any()


def test_blocker_settings_are_checked():
    from fgnlos.errors import ConfigError

    with pytest.raises(ConfigError, match="blockers"):
        PerceptionParams(blockers="yes")
    with pytest.raises(ConfigError, match="blocker_len_min_m"):
        PerceptionParams(blocker_len_min_m=16.0)
