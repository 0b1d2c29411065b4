"""Bad or degenerate inputs: clear one-line errors or well-defined empty results."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fgnlos.errors import ConfigError, InputError
from fgnlos.lidar.heights import FootprintHeightList, PointHeightList, load_height_list
from fgnlos.lidar.perception import PerceptionParams, detect_facades, perceive


def test_empty_scan_gives_empty_facades():
    for pts in (np.zeros((0, 3)), [], np.full((5, 3), np.nan)):
        fac, surf, times = detect_facades(pts, PerceptionParams(), 0.0)
        assert fac.n == 0 and surf == [] and times.total_s >= 0
        assert fac.e_enu_m.shape == (0, 3)


def test_nan_and_inf_points_are_dropped_and_counted(canyon):
    pts = canyon.copy()
    pts[::50] = np.nan
    pts[1::97, 1] = np.inf
    res = perceive(pts, PerceptionParams(), 0.0)
    assert res.n_nonfinite == int((~np.isfinite(pts).all(axis=1)).sum()) > 1600
    assert len(res.surfaces) == 2


def test_points_of_wrong_shape():
    with pytest.raises(InputError, match=r"points must be an \(n,3\) array, got shape \(4, 2\)"):
        detect_facades(np.zeros((4, 2)))


def test_bad_params():
    with pytest.raises(ConfigError, match="lidar.voxel_m"):
        PerceptionParams(voxel_m=-1.0)
    with pytest.raises(ConfigError, match="lidar.min_range_m"):
        PerceptionParams(min_range_m=90.0)
    with pytest.raises(ConfigError, match="receiver_llh"):
        perceive(np.zeros((0, 3)), height_list=PointHeightList([22.3], [114.2], [50.0]))


def _fc(features):
    return json.dumps({"type": "FeatureCollection", "features": features})


def _feat(ring, h=40.0):
    return {"type": "Feature", "properties": {"height_m": h}, "geometry": {"type": "Polygon", "coordinates": [ring]}}


SQUARE = [[114.17, 22.30], [114.171, 22.30], [114.171, 22.301], [114.17, 22.301], [114.17, 22.30]]


def test_geojson_polygon_not_closed(tmp_path):
    p = tmp_path / "b.geojson"
    p.write_text(_fc([_feat(SQUARE), _feat(SQUARE[:-1] + [[114.17, 22.3005]])]))
    with pytest.raises(InputError, match=r"b\.geojson: features\[1\]\.geometry\.coordinates\[0\]: ring does not close"):
        load_height_list(p)


def test_geojson_other_errors(tmp_path):
    p = tmp_path / "b.geojson"
    p.write_text(_fc([_feat(SQUARE, h="tall")]))
    with pytest.raises(InputError, match=r"features\[0\]\.properties\.height_m must be a number > 0"):
        load_height_list(p)
    p.write_text(_fc([{"type": "Feature", "properties": {"height_m": 3}, "geometry": {"type": "Point", "coordinates": [1, 2]}}]))
    with pytest.raises(InputError, match="must be Polygon or MultiPolygon, got 'Point'"):
        load_height_list(p)
    p.write_text('{"type": "FeatureCollection",\n "features": [}')
    with pytest.raises(InputError, match=r"b\.geojson:2: not valid JSON"):
        load_height_list(p)
    p.write_text(_fc([_feat(SQUARE[:2] + SQUARE[:1])]))
    with pytest.raises(InputError, match="at least 4 positions"):
        load_height_list(p)


def test_csv_height_list(tmp_path):
    p = tmp_path / "h.csv"
    p.write_text("latitude,longitude,height\n22.30,114.17,55\n22.301,114.171,80.5\n")
    hl = load_height_list(p)
    assert isinstance(hl, PointHeightList) and hl.height_m.tolist() == [55.0, 80.5]
    p.write_text("latitude,longitude,height\n22.30,114.17,55\n22.301,114.171\n")
    with pytest.raises(InputError, match=r"h\.csv:3: expected 'latitude, longitude, height'"):
        load_height_list(p)
    p.write_text("22.30,114.17,-5\n")
    with pytest.raises(InputError, match=r"h\.csv:1: .*height not > 0"):
        load_height_list(p)
    with pytest.raises(InputError, match="no such height list"):
        load_height_list(tmp_path / "none.csv")


def test_height_lookup_rules():
    """Point list: nearest within the radius behind the facade; footprints: containing polygon."""
    import pymap3d

    rx = (22.30, 114.17, 0.0)
    lat, lon, _ = pymap3d.enu2geodetic(np.array([20.0, -60.0]), np.array([0.0, 0.0]), 0.0, *rx)
    pl = PointHeightList(lat, lon, [50.0, 90.0], radius_m=40.0, behind_m=8.0)
    # Facades at 10 m east (normal west) and 10 m north (normal south).
    c = np.array([[10.0, 0.0, 0.0], [0.0, 10.0, 0.0]])
    n = np.array([[-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    h = pl.lookup(c, n, rx)
    assert h[0] == 50.0  # probe at 18 m east, building 2 m away
    assert h[1] == 50.0  # probe (0, 18): building at (20, 0) is 26.9 m away, within 40
    pl_small = PointHeightList(lat, lon, [50.0, 90.0], radius_m=20.0)
    assert np.isnan(pl_small.lookup(c, n, rx)[1])
    # Footprint 10..30 m east, -10..10 m north, and a tower inside its podium.
    e = np.array([10.0, 30.0, 30.0, 10.0, 10.0])
    nn = np.array([-10.0, -10.0, 10.0, 10.0, -10.0])
    la, lo, _ = pymap3d.enu2geodetic(e, nn, 0.0, *rx)
    la2, lo2, _ = pymap3d.enu2geodetic(e / 2 + 5.0, nn / 2, 0.0, *rx)
    fl = FootprintHeightList([[np.c_[lo, la]], [np.c_[lo2, la2]]], [20.0, 60.0])
    got = fl.lookup(np.array([[10.0, -5.0, 0.0], [10.0, 5.0, 0.0], [0.0, 30.0, 0.0]]),
                    np.array([[-1.0, 0, 0], [-1.0, 0, 0], [0, -1.0, 0]]), rx)
    assert got[0] == 20.0  # probe 1 m inside the podium only
    assert got[1] == 20.0
    assert np.isnan(got[2])  # nothing within 3 m
    got2 = fl.lookup(np.array([[15.0, 0.0, 0.0]]), np.array([[-1.0, 0, 0]]), rx)
    assert got2[0] == 60.0  # inside both: the tallest
