"""The LiDAR+map facade source on a simulated canyon (configs/sim_canyon1_map.yaml, noisy map) against
the LiDAR-only source (configs/sim_canyon1.yaml), and its fallback when the map does not reach the drive.

Bounds ~10% beside the figures measured by the test's own runs (60 s of canyon 1, seed 1):
  PYTHONPATH=. .venv/bin/python -m fgnlos.map_study --lidar --seeds 1 --canyons canyon1 --set sim.duration_s=60
(recall over rows with > 2 m extra path 0.637 -> 0.835 at precision 1.000 -> 1.000;
fgo_window_nc_reflector_huber 8.68 -> 8.60 m mean 2D against fgo_window_huber's 29.05 m; aligned
position 0.68 m from the truth (median) where the smoothed prior is 26.3 m off).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.nlos.lidar_map import LIDAR_MAP_STATUS
from fgnlos.pipeline import run_config

ROOT = Path(__file__).resolve().parents[2] / "configs"
METHODS = "methods=[wls,wls_nc_reflector,fgo_window_huber,fgo_window_nc_reflector_huber]"


def _run(name, *sets):
    cfg = load_config(ROOT / name, ["sim.seed=1", METHODS, *sets])
    return run_config(cfg, None, progress=False)


def test_map_raises_recall_over_lidar_alone():
    sets = ("sim.duration_s=60",)
    lidar = _run("sim_canyon1.yaml", *sets).metrics
    both = _run("sim_canyon1_map.yaml", *sets).metrics
    assert lidar["facade_source"]["name"] == "sim"  # no map: today's LiDAR-only source
    assert both["facade_source"]["name"] == "lidar+map"
    r0, r1 = lidar["nlos"]["wls_nc_reflector"], both["nlos"]["wls_nc_reflector"]
    assert r1["recall_over_2m"] >= r0["recall_over_2m"] + 0.18  # measured +0.198 (LiDAR alone 0.637)
    assert r1["precision"] >= 0.97  # measured 1.000
    # the registered position is far nearer the truth than the smoothed prior it started from
    al = both["facade_source"]["aligned_error_m"]
    assert al["aligned_median_m"] <= 0.75  # measured 0.68 m
    assert al["prior_median_m"] >= 20.0  # measured 26.3 m: the case the registration is for
    m0, m1 = lidar["methods"], both["methods"]
    # both sources' corrected windows far below the uncorrected one (29.05 m): measured 8.60 m with the map
    # (0.30x). LiDAR alone reaches 8.68 m (0.30x; 12.14 m before nlos.weak_sigma_scale, 7.64 m before
    # nlos.list_column_radius_m, 6.73 m before nlos.shortfall_weight, which gains on the whole drives of
    # the tuning and check seeds but loses on these 60 s: rows 8-9 m short shifted by its 20 m mean):
    # its down-weighted weak rows are the walls it misses, which the map supplies, so the map's facades
    # do not take that rule
    win = m0["fgo_window_huber"]["h_mean_m"]
    assert m1["fgo_window_huber"]["h_mean_m"] == win  # the uncorrected window sees no facades
    assert m1["fgo_window_nc_reflector_huber"]["h_mean_m"] <= 0.33 * win
    assert m0["fgo_window_nc_reflector_huber"]["h_mean_m"] <= 0.33 * win


def test_map_that_does_not_reach_the_drive_falls_back_to_lidar_alone(tmp_path, capsys):
    # one building 11 km north of the simulated crossing
    from fgnlos.sim.params import SimParams

    sp = SimParams.from_dict({"preset": "canyon1"})
    lat, lon = sp.origin_lat_deg + 0.1, sp.origin_lon_deg
    ring = [[lon, lat], [lon + 3e-4, lat], [lon + 3e-4, lat + 3e-4], [lon, lat + 3e-4], [lon, lat]]
    far = tmp_path / "far.geojson"
    far.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"height_m": 40.0}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    sets = ("sim.duration_s=20", f"map.buildings={far}", "map.sim_noise=exact", "map.height_datum=ellipsoid",
            "map.ground_height_m=5")
    res = _run("sim_canyon1_map.yaml", *sets)
    out = capsys.readouterr().out
    warn = [line for line in out.splitlines() if "does not reach the drive" in line]
    assert len(warn) == 1 and str(far) in warn[0] and warn[0].startswith("warning: ")
    assert res.metrics["facade_source"]["name"] == "sim"  # the LiDAR-only provider
    sol = {s.method: s for s in res.solutions}
    assert set(sol["wls_nc_reflector"].status.tolist()) == {LIDAR_MAP_STATUS}
    assert set(sol["wls"].status.tolist()) != {LIDAR_MAP_STATUS}  # a method without facades is not touched
    # and the fixes are those of the LiDAR-only source
    ref = {s.method: s for s in _run("sim_canyon1.yaml", "sim.duration_s=20").solutions}
    for m in ("wls_nc_reflector", "fgo_window_nc_reflector_huber"):
        assert np.allclose(sol[m].pos_ecef_m, ref[m].pos_ecef_m, atol=1e-6, equal_nan=True)


@pytest.mark.parametrize("sets, key", [
    (["map.sim_noise=bad"], "map.sim_noise"),
    (["map.lidar.huber_m=-1"], "map.lidar.huber_m"),
    (["map.lidar.unknown=1"], "map.lidar"),
])
def test_bad_lidar_map_config_is_refused_by_key(sets, key):
    from fgnlos.errors import ConfigError
    from fgnlos.run import validate_config

    cfg = load_config(ROOT / "sim_canyon1_map.yaml", sets)
    with pytest.raises(ConfigError) as e:
        validate_config(cfg)
    assert key in str(e.value)
