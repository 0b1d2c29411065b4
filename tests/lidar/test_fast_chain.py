"""The fast parts of the LiDAR chain give what the plain formulations give."""

from __future__ import annotations

import numpy as np
import pymap3d
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.spatial import cKDTree

from fgnlos.lidar.heights import PointHeightList
from fgnlos.lidar.perception import PerceptionParams, perceive
from fgnlos.lidar.preprocess import clean_points, fit_ground, fit_split_ground, split_ground, voxel_centroids
from fgnlos.lidar.segmentation import _components, euclidean_clusters


def _same_partition(a, b):
    """Labels a and b define the same partition (a bijection between their values)."""
    pair = np.unique(np.c_[a, b], axis=0)
    return len(pair) == len(np.unique(a)) == len(np.unique(b))


def _scipy_labels(m, pairs):
    g = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(m, m))
    return connected_components(g, directed=False)[1]


def test_components_match_scipy_on_random_and_long_graphs():
    rng = np.random.default_rng(5)
    pts = rng.uniform(0, 30, (3000, 3))
    pairs = cKDTree(pts).query_pairs(1.2, output_type="ndarray")
    lab = _components(len(pts), pairs)
    ref = _scipy_labels(len(pts), pairs)
    assert len(np.unique(ref)) > 50  # many components, not one blob
    assert _same_partition(lab, ref)
    # each label is the smallest node of its component
    first = {}
    for i, r in enumerate(ref):
        first.setdefault(r, i)
    assert np.array_equal(lab, np.array([first[r] for r in ref]))
    # a 2,000-node path numbered from its far end (the worst case for label propagation)
    # and a second, separate path: exactly two components, labelled by their smallest nodes
    n = 2000
    path = np.c_[np.arange(n - 1, 0, -1), np.arange(n - 2, -1, -1)]
    two = np.r_[path, path + n]
    lab2 = _components(2 * n, two[rng.permutation(len(two))])
    assert set(lab2[:n]) == {0} and set(lab2[n:]) == {n}


def test_clusters_same_as_kdtree_components(bus_scene):
    xyz, _ = clean_points(bus_scene, 2.5, 80.0)
    g = fit_ground(xyz)
    is_g, _ = split_ground(xyz, g)
    c, w, _ = voxel_centroids(xyz[~is_g], 0.3)
    cl = euclidean_clusters(c, w, 0.9, 1, 10**9)
    pairs = cKDTree(c).query_pairs(0.9, output_type="ndarray")
    assert _same_partition(cl.labels, _scipy_labels(len(c), pairs))


def test_fit_split_ground_equals_fit_then_split(bus_scene):
    xyz, _ = clean_points(bus_scene, 2.5, 80.0)
    g1, is_g = fit_split_ground(xyz, 2.0, 0.25)
    g0 = fit_ground(xyz, 2.0)
    ref, _ = split_ground(xyz, g0, 0.25)
    assert np.array_equal(g1.keys, g0.keys) and np.array_equal(g1.ground_z_m, g0.ground_z_m)
    assert np.array_equal(is_g, ref) and 0.3 < is_g.mean() < 0.9
    # a stray point 5 km away: too wide for the dense column grid -> the sorted-key path, same result
    far = np.r_[xyz, [[5000.0, 5000.0, -2.0]]]
    g2, is_g2 = fit_split_ground(far, 2.0, 0.25)
    g3 = fit_ground(far, 2.0)
    ref2, _ = split_ground(far, g3, 0.25)
    assert np.array_equal(is_g2, ref2) and np.array_equal(g2.keys, g3.keys)


def test_diagonal_bound_never_below_the_box_diagonal(canyon, corner, bus_scene):
    for scene in (canyon, corner, bus_scene):
        cl = perceive(scene, PerceptionParams()).clusters
        diag = np.hypot(cl.boxes[:, 6], cl.boxes[:, 7])
        bound = cl.footprint_diagonal_bound_m()
        assert cl.k >= 1 and np.all(bound >= diag - 1e-9)
        assert np.all(bound <= np.sqrt(2) * diag * np.sqrt(2) + 1e-9)  # and not loose beyond 2x


def _list(rx, pts_enu, heights):
    e, n = np.asarray(pts_enu, float).T
    lat, lon, _ = pymap3d.enu2geodetic(e, n, 0.0, *rx)
    return PointHeightList(lat, lon, heights, radius_m=40.0, behind_m=8.0)


def test_skyline_takes_the_tower_behind_the_podium():
    rx = (22.30, 114.17, 0.0)
    # facade at x = 10 m (normal west, toward the antenna), scanned over y -15..15;
    # podium centre 9 m behind it (15 m high), tower centre 19 m behind (80 m),
    # the neighbour's centre 25 m north of the facade centre (60 m), one far behind (100 m)
    hl = _list(rx, [(19, 0), (29, 2), (19, 25), (60, 0)], [15.0, 80.0, 60.0, 100.0])
    c = np.array([[10.0, 0.0, 0.0]])
    n = np.array([[-1.0, 0.0, 0.0]])
    assert hl.lookup(c, n, rx)[0] == 15.0  # nearest to the probe 8 m behind: the podium
    assert hl.lookup(c, n, rx, half_length_m=[15.0])[0] == 80.0
    # a shorter scanned piece: the neighbour (25 m along) is beyond its end + 5 m
    assert hl.skyline(c, n, np.array([15.0]), rx)[0] == 80.0
    assert hl.skyline(c, n, np.array([25.0]), rx)[0] == 80.0  # 60 m neighbour inside, tower still tallest
    # facing the other way (east): nothing behind within 35 m -> NaN, lookup keeps the nearest rule
    back = np.array([[1.0, 0.0, 0.0]])
    assert np.isnan(hl.skyline(c, back, np.array([15.0]), rx)[0])
    assert hl.lookup(c, back, rx, half_length_m=[15.0])[0] == 15.0
