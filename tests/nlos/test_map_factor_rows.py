"""Map-aided graph methods report their factor sources' row counts in metrics.json, like every graph method.

A 20 s simulated canyon drive whose building map is the simulator's own city
(exact footprints, written as GeoJSON): every table row of the built epochs is
counted once, by the plain pseudorange source or by the map's sources
(``map_nlos``: kept inflated or left out; ``nlos_mirrored``: a mirrored
satellite), and the map's rows are the rows it labelled NLOS.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.pipeline import run_config

ROW_SOURCES = ("pseudorange", "map_nlos", "nlos_mirrored")  # the sources of table pseudorange rows
METHODS = "methods=wls,fgo_window_huber,fgo_window_ne_huber,fgo_window_nc_huber"


@pytest.fixture(scope="module")
def city(tmp_path_factory):
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.params import SimParams

    sp = SimParams.from_dict({"preset": "canyon1", "seed": 1, "duration_s": 20})
    path = simulate_drive(sp).city.write_geojson(tmp_path_factory.mktemp("map") / "city.geojson")
    return path, sp


def _run(path, sp, *sets):
    cfg = load_config("configs/sim_canyon1.yaml", [
        "sim.duration_s=20", "lidar.source=truth", "output.figures=false", f"map.buildings={path}", "map.height_datum=ellipsoid",
        f"map.ground_height_m={sp.origin_height_m}", f"map.antenna_height_m={sp.antenna_height_m}", METHODS, *sets])
    return run_config(cfg, None, progress=False)


def _rows_counted(sources: dict) -> int:
    return sum(sources[s]["used"] + sources[s]["excluded"] for s in ROW_SOURCES if s in sources)


@pytest.mark.parametrize("action", ["inflate", "exclude"])
def test_map_methods_count_every_row_once(city, action):
    res = _run(*city, f"map.nlos_action={action}")
    n_rows = len(res.table.epoch_idx)  # every epoch is built on this drive
    m = res.metrics["methods"]
    json.dumps(m)  # as metrics.json writes it
    assert "factor_rows" not in m["wls"]
    sol = {s.method: s for s in res.solutions}
    for name in ("fgo_window_huber", "fgo_window_ne_huber", "fgo_window_nc_huber"):
        fr = m[name]["factor_rows"]
        assert fr["reject_weight"] == 0.1
        src = fr["sources"]
        assert _rows_counted(src) == n_rows, name
        if name == "fgo_window_huber":
            assert set(src) == {"pseudorange", "doppler"}
            continue
        mp = src["map_nlos"]
        # the rows the map labelled NLOS are those it kept inflated, left out, or mirrored
        n_map = mp["used"] + mp["excluded"] + src.get("nlos_mirrored", {"used": 0})["used"]
        assert n_map == int(sol[name].n_nlos.sum()) > 0, name
        assert mp["excluded_by"] == ({"map_nlos_excluded": mp["excluded"]} if mp["excluded"] else {})
        if action == "exclude" and name == "fgo_window_ne_huber":
            assert mp["excluded"] > 0  # measured 58 of the 90 labelled rows (an epoch keeps 3 + systems + 1 rows)
        if action == "inflate":
            assert mp["excluded"] == 0
    assert m["fgo_window_nc_huber"]["factor_rows"]["sources"]["nlos_mirrored"]["used"] > 0  # measured 71
    assert int(np.sum(sol["fgo_window_nc_huber"].n_corrected)) == m["fgo_window_nc_huber"]["factor_rows"]["sources"]["nlos_mirrored"]["used"]


def test_a_map_that_does_not_reach_the_drive_still_reports_the_plain_rows(tmp_path, city):
    _, sp = city
    lat, lon = sp.origin_lat_deg + 0.1, sp.origin_lon_deg  # one building 11 km north
    ring = [[lon, lat], [lon + 3e-4, lat], [lon + 3e-4, lat + 3e-4], [lon, lat + 3e-4], [lon, lat]]
    far = tmp_path / "far.geojson"
    far.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "properties": {"height_m": 40.0}, "geometry": {"type": "Polygon", "coordinates": [ring]}}]}))
    res = _run(far, sp, "methods=fgo_window_huber,fgo_window_ne_huber")
    m = res.metrics["methods"]
    assert m["fgo_window_ne_huber"]["factor_rows"] == m["fgo_window_huber"]["factor_rows"]  # the plain method ran
