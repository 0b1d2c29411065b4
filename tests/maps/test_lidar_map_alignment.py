"""LiDAR facades registered against map footprint edges, and the map facades added around them (fgnlos.nlos.lidar_map).

Hand-made street: blocks on both sides of a north-south street and a cross street, so that
walls of both directions fix the 2D offset. The 'LiDAR' facades are the exact city's facades
within 40 m of the true antenna, each moved by its own 0.1-0.3 m (a scanned plane's error).
"""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.maps.model import Building, BuildingMap
from fgnlos.nlos.lidar_map import LidarMapParams, MAP_EDGE_ID_OFFSET, _Edges, align_to_map, map_facades_at, rotate_facades

ANT_Z = 2.0  # antenna height in the map frame (ground at 0)


def _city(shift=(0.0, 0.0), drop=()):
    boxes = []
    for side in (-1, 1):  # west / east of the street x in [-11, 11]
        for y0, y1 in ((-90, -50), (-40, -12), (12, 40), (50, 90)):  # cross street y in [-12, 12]
            x0, x1 = (11, 40) if side > 0 else (-40, -11)
            boxes.append((x0, x1, y0, y1))
    bs = []
    for i, (x0, x1, y0, y1) in enumerate(boxes):
        if i in drop:
            continue
        r = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], float) + np.asarray(shift)
        bs.append(Building(f"b{i}", r, 30.0 + 5 * i, 0.0, "test"))
    return BuildingMap(22.3, 114.17, bs)


def _lidar(truth_xy, theta=0.0, seed=3):
    """Exact facades within 40 m of the antenna (no occlusion test: the street is open), each offset a little."""
    p = LidarMapParams(max_range_m=40.0, antenna_height_m=ANT_Z)
    fac = map_facades_at(_Edges(_city()), truth_xy, ANT_Z, None, p)
    rng = np.random.default_rng(seed)
    d = rng.uniform(0.1, 0.3, fac.n) * rng.choice([-1, 1], fac.n)
    fac.e_enu_m[:, :2] += d[:, None] * fac.normal_enu[:, :2]
    fac.f_enu_m[:, :2] += d[:, None] * fac.normal_enu[:, :2]
    return rotate_facades(fac, theta)


@pytest.mark.parametrize("shift", [(1.5, 0.0), (0.0, -1.5), (1.1, 1.1)])
def test_alignment_recovers_an_injected_map_offset(shift):
    truth = np.array([2.0, -5.0])  # in the street, south of the crossing
    lidar = _lidar(truth)
    prior_err = np.array([2.5, -3.0])  # the smoothed position's own error
    prior = truth + prior_err
    al = align_to_map(lidar, _Edges(_city(shift)), prior, LidarMapParams())
    # the antenna relative to the shifted map is at truth + shift
    est = prior + al.offset_m
    assert np.linalg.norm(est - (truth + np.asarray(shift))) < 0.3
    assert al.n_matched >= 4
    # without alignment the position would be off by the prior's error and the shift
    assert np.linalg.norm(prior - (truth + np.asarray(shift))) > 2.5


def test_alignment_recovers_a_heading_error():
    truth = np.array([-3.0, 20.0])
    lidar = _lidar(truth, theta=np.radians(1.5))  # facades turned by a 1.5 deg heading error
    al = align_to_map(lidar, _Edges(_city()), truth + np.array([1.0, 2.0]), LidarMapParams(heading_sigma_deg=3.0))
    assert al.heading_rad == pytest.approx(np.radians(-1.5), abs=np.radians(0.3))
    assert np.linalg.norm(truth + np.array([1.0, 2.0]) + al.offset_m - truth) < 0.5


def test_map_adds_unseen_facades_and_lidar_takes_precedence():
    truth = np.array([0.0, -30.0])
    edges = _Edges(_city())
    lidar = _lidar(truth)  # 40 m: the blocks north of the crossing are beyond it in part
    p = LidarMapParams(antenna_height_m=ANT_Z)
    full = map_facades_at(edges, truth, ANT_Z, None, p)
    added = map_facades_at(edges, truth, ANT_Z, lidar, p)
    assert full.n > lidar.n  # the map sees farther than the LiDAR
    assert np.all(added.ids >= MAP_EDGE_ID_OFFSET)
    # nothing the LiDAR saw is added again: no added piece lies on a LiDAR facade's line within its extent
    for i in range(added.n):
        mid = 0.5 * (added.e_enu_m[i, :2] + added.f_enu_m[i, :2])
        for k in range(lidar.n):
            n = lidar.normal_enu[k, :2]
            on_line = abs((mid - lidar.e_enu_m[k, :2]) @ n) < 1.0 and added.normal_enu[i, :2] @ n > 0.9
            u = lidar.f_enu_m[k, :2] - lidar.e_enu_m[k, :2]
            s = (mid - lidar.e_enu_m[k, :2]) @ u / (u @ u)
            assert not (on_line and 0.0 <= s <= 1.0)
    # every added facade faces the antenna, with the map's roof above the antenna
    assert np.all(np.einsum("ij,ij->i", added.e_enu_m[:, :2], added.normal_enu[:, :2]) < 0)
    assert np.all(added.e_enu_m[:, 2] >= 30.0 - ANT_Z - 1e-9)
    assert added.n >= 2


def test_height_extension_takes_the_matched_map_building():
    from fgnlos.nlos.lidar_map import extend_heights, map_height_list

    truth = np.array([2.0, -5.0])
    city = _city((1.2, 0.0))
    edges = _Edges(city)
    lidar = _lidar(truth)
    # the scan saw 4 m of every wall (the top beam cut it), no list yet
    lidar.e_enu_m[:, 2] = lidar.bottom_z_m + 4.0
    lidar.f_enu_m[:, 2] = lidar.bottom_z_m + 4.0
    lidar.truncated[:] = True
    al = align_to_map(lidar, edges, truth + np.array([2.0, 1.0]), LidarMapParams())
    pos = truth + np.array([2.0, 1.0]) + al.offset_m
    import pymap3d

    llh = pymap3d.enu2geodetic(pos[0], pos[1], ANT_Z, city.origin_lat_deg, city.origin_lon_deg, 0.0)
    out = extend_heights(lidar, al.matched_edge, edges, map_height_list(city), llh)
    has = al.matched_edge >= 0
    assert has.sum() >= 4
    want = edges.roof[al.matched_edge[has]] - edges.ground[al.matched_edge[has]]
    assert np.allclose(out.e_enu_m[has, 2] - out.bottom_z_m[has], want)
    assert not out.truncated[has].any()
    # each LiDAR facade got the building it lies on: the one whose footprint edge is nearest its midpoint
    mid = 0.5 * (lidar.e_enu_m[has, :2] + lidar.f_enu_m[has, :2]) + pos
    for (x, y), j in zip(mid, al.matched_edge[has]):
        d = abs((np.array([x, y]) - edges.a[j]) @ edges.m[j])
        assert d < 0.5
