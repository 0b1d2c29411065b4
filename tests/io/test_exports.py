"""TUM / KML / GeoJSON exports, and evo reading them."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fgnlos.gnss.geometry import enu_to_ecef
from fgnlos.gnss.types import Solution, Truth
from fgnlos.io.exports import write_exports
from tests.conftest import require_shared

ORIGIN = np.array([-2418235.0, 5386096.0, 2405070.0])


def _case():
    t = 1_240_000_000.0 + np.arange(5.0)
    enu_true = np.column_stack([np.zeros(5), 10.0 * np.arange(5), np.zeros(5)])  # driving north
    truth_ecef = enu_to_ecef(enu_true, ORIGIN)
    import pymap3d

    lat, lon, h = pymap3d.ecef2geodetic(truth_ecef[:, 0], truth_ecef[:, 1], truth_ecef[:, 2])
    heading = np.array([0.0, 0.0, np.pi / 2, np.nan, 0.0])  # north, north, east, unknown, north
    truth = Truth(t, np.asarray(lat), np.asarray(lon), np.asarray(h), heading, "x")
    est = enu_to_ecef(enu_true + np.array([3.0, 4.0, 0.0]), ORIGIN)  # 5 m off horizontally
    est[2] = np.nan  # one unsolved epoch
    return Solution("wls", t, est), truth, enu_true


def _read_tum(p):
    return np.loadtxt(p, comments="#")


def test_tum_frame_origin_and_heading(tmp_path):
    sol, truth, enu_true = _case()
    write_exports(tmp_path, [sol], truth, "case")
    tru = _read_tum(tmp_path / "truth.tum")
    est = _read_tum(tmp_path / "wls.tum")
    assert tru.shape == (5, 8) and est.shape == (4, 8)  # the unsolved epoch is left out
    assert tru[:, 0] == pytest.approx(1_240_000_000.0 + np.arange(5.0), abs=1e-4)  # GPS seconds
    # origin = first truth record, so truth ENU = the track relative to it
    assert tru[:, 1:4] == pytest.approx(enu_true - enu_true[0], abs=2e-4)
    assert est[:, 1:3] - tru[[0, 1, 3, 4], 1:3] == pytest.approx(np.tile([3.0, 4.0], (4, 1)), abs=2e-4)
    # heading north = ENU yaw +90 deg: q = (0, 0, sin 45, cos 45); east = yaw 0 = identity; unknown = identity
    s = np.sqrt(0.5)
    assert tru[0, 4:] == pytest.approx([0, 0, s, s], abs=1e-9)
    assert tru[2, 4:] == pytest.approx([0, 0, 0, 1], abs=1e-9)
    assert tru[3, 4:] == pytest.approx([0, 0, 0, 1], abs=1e-9)
    assert est[:, 4:] == pytest.approx(np.tile([0, 0, 0, 1.0], (4, 1)))
    o = json.loads((tmp_path / "tum_origin.json").read_text())
    assert o["origin_lat_deg"] == pytest.approx(truth.lat_deg[0], abs=1e-9)
    assert "origin ECEF" in (tmp_path / "wls.tum").read_text().splitlines()[0]


def test_kml_and_geojson_coordinates(tmp_path):
    sol, truth, _ = _case()
    write_exports(tmp_path, [sol], truth, "case")
    gj = json.loads((tmp_path / "tracks.geojson").read_text())
    names = [f["properties"]["name"] for f in gj["features"]]
    assert names == ["wls", "truth"]
    tr = gj["features"][1]
    lon, lat, h = np.array(tr["geometry"]["coordinates"]).T  # RFC 7946 order: lon, lat, height
    assert lat == pytest.approx(truth.lat_deg, abs=1e-8) and lon == pytest.approx(truth.lon_deg, abs=1e-8)
    assert len(gj["features"][0]["geometry"]["coordinates"]) == 4
    import xml.etree.ElementTree as ET

    root = ET.parse(tmp_path / "tracks.kml").getroot()
    ns = {"k": "http://www.opengis.net/kml/2.2"}
    coords = [pm.find(".//k:coordinates", ns).text.split() for pm in root.iter("{http://www.opengis.net/kml/2.2}Placemark")]
    lo, la, _ = map(float, coords[1][4].split(","))
    assert (la, lo) == (pytest.approx(truth.lat_deg[4], abs=1e-8), pytest.approx(truth.lon_deg[4], abs=1e-8))


def _evo_ape_rmse(ref_path, est_path) -> tuple[float, int]:
    """evo's own APE (translation, no alignment), as `evo_ape tum ref est` computes it."""
    from evo.core import metrics, sync
    from evo.tools import file_interface

    ref = file_interface.read_tum_trajectory_file(str(ref_path))
    est = file_interface.read_tum_trajectory_file(str(est_path))
    ref, est = sync.associate_trajectories(ref, est)
    ape = metrics.APE(metrics.PoseRelation.translation_part)
    ape.process_data((ref, est))
    return ape.get_statistic(metrics.StatisticsType.rmse), est.num_poses


def test_evo_reads_exports(tmp_path):
    sol, truth, _ = _case()
    write_exports(tmp_path, [sol], truth, "case")
    rmse, n = _evo_ape_rmse(tmp_path / "truth.tum", tmp_path / "wls.tum")
    assert n == 4 and rmse == pytest.approx(5.0, abs=1e-3)


def test_evo_ape_on_real_tst_exports(tmp_path):
    require_shared("urbannav-hk-tst-20190428")
    from fgnlos.cli import main

    out = tmp_path / "tst"
    rc = main(["run", "configs/urbannav_tst_20190428.yaml", "--out", str(out), "-q", "--set", "methods=wls,fgo_window",
               "--set", "output.figures=false"])
    assert rc == 0
    m = json.loads((out / "metrics.json").read_text())
    rmse, n = _evo_ape_rmse(out / "truth.tum", out / "fgo_window.tum")
    # receiver epochs at x.997 s associate with truth at whole seconds (evo's 0.01 s tolerance)
    assert n == m["methods"]["fgo_window"]["epochs_solved"] == 485
    # APE in the run's ENU frame = fgnlos' 3D error (a distance does not depend on the frame)
    assert rmse == pytest.approx(m["methods"]["fgo_window"]["d3_rmse_m"], abs=2e-3)
    assert 20.0 < rmse < 80.0
