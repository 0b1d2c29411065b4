import json

import numpy as np
import pymap3d
import pytest

from fgnlos.errors import InputError
from fgnlos.evaluation.metrics import error_stats, errors_against_truth, nlos_detection_stats
from fgnlos.evaluation.outputs import atomic_write_text, solution_csv_text
from fgnlos.evaluation.truth import detect_format, match_truth, read_truth
from fgnlos.gnss.gpstime import week_tow_to_gps_s
from fgnlos.gnss.types import Solution

SPAN = """\
UTCTime     Week   GPSTime   Latitude          Longitude          H-Ell   VelBdyX  VelBdyY  VelBdyZ  AccBdyX  AccBdyY  AccBdyZ  Roll  Pitch  Heading  Q
(sec)       (weeks)  (sec)   (+/-D M S)        (+/-D M S)         (m)
1556456283  2051  46701.00  22 18 4.1593680  114 10 44.4011880   6.596   0.0  0.0  0.0  0.0  0.0  0.0  0.1  0.2  179.5  1
1556456284  2051  46702.00  22 18 4.1590000  114 10 44.4012000   6.586   0.0  0.0  0.0  0.0  0.0  0.0  0.1  0.2  -90.0  1
"""


def test_span_reader_dms_and_heading(tmp_path):
    p = tmp_path / "UrbanNav_TST_GT_raw.txt"
    p.write_text(SPAN)
    assert detect_format(p) == "span"
    t = read_truth(p)
    assert t.lat_deg[0] == pytest.approx(22 + 18 / 60 + 4.159368 / 3600, abs=1e-12)
    assert t.lon_deg[0] == pytest.approx(114 + 10 / 60 + 44.401188 / 3600, abs=1e-12)
    assert t.height_m[1] == pytest.approx(6.586)
    np.testing.assert_allclose(np.degrees(t.heading_rad), [179.5, -90.0])
    assert t.time_s[0] == week_tow_to_gps_s(2051, 46701.0)


def test_csv_reader_and_real_file(tst_dir):
    t = read_truth(tst_dir / "groundTruth_TST.csv")
    assert len(t.time_s) == 485
    assert t.lat_deg[0] == pytest.approx(22.30115538)
    assert t.time_s[0] == week_tow_to_gps_s(2051, 46701)


def test_match_tolerance_is_explicit():
    truth_t = week_tow_to_gps_s(2051, np.arange(100.0, 110.0))

    class T:
        time_s = truth_t

    ep = week_tow_to_gps_s(2051, np.array([99.997, 104.997, 105.5, 120.0]))
    idx = match_truth(ep, T, tolerance_s=0.1)
    assert list(idx) == [0, 5, -1, -1]
    assert match_truth(ep, T, tolerance_s=0.6)[2] in (5, 6)


def test_bad_truth_inputs(tmp_path):
    p = tmp_path / "gt.csv"
    p.write_text("2051,46701,22.3\n")
    with pytest.raises(InputError, match=r"gt.csv:1: expected 5 columns"):
        read_truth(p)
    with pytest.raises(InputError, match="does not exist"):
        read_truth(tmp_path / "none.csv")


def test_errors_are_enu_at_truth():
    lat, lon, h = 22.3, 114.17, 10.0
    x, y, z = pymap3d.geodetic2ecef(lat, lon, h)
    e, n, u = 3.0, 4.0, -12.0
    xe, ye, ze = pymap3d.enu2ecef(e, n, u, lat, lon, h)

    class T:
        time_s = np.array([100.0, 101.0])
        lat_deg = np.array([lat, lat])
        lon_deg = np.array([lon, lon])
        height_m = np.array([h, h])
        source = "t"

    sol = Solution("wls", np.array([100.0, 101.0]), np.array([[xe, ye, ze], [np.nan] * 3]))
    err = errors_against_truth(sol, T)
    assert err.err_h_m[0] == pytest.approx(5.0, abs=1e-6)
    assert err.err_3d_m[0] == pytest.approx(13.0, abs=1e-6)
    s = error_stats(err, epochs_truth=2, wall_s=0.1)
    assert s["epochs_solved"] == 1 and s["availability"] == 0.5 and s["h_rmse_m"] == pytest.approx(5.0)
    assert s["up_mean_m"] == pytest.approx(-12.0, abs=1e-6)
    csv_text = solution_csv_text([sol], {"wls": err})
    rows = csv_text.splitlines()
    assert rows[1].split(",")[12] == "5.000" and rows[2].split(",")[3] == ""


def test_nlos_detection_stats():
    s = nlos_detection_stats([1, 1, 0, 0, 1], [1, 0, 0, 1, 1])
    assert s["precision"] == pytest.approx(2 / 3) and s["recall"] == pytest.approx(2 / 3) and s["accuracy"] == pytest.approx(0.6)


def test_atomic_write_leaves_no_partial_file(tmp_path):
    p = tmp_path / "metrics.json"


    atomic_write_text(p, json.dumps({"a": 1}))
    assert json.loads(p.read_text()) == {"a": 1}
    with pytest.raises(TypeError):
        atomic_write_text(p, None)  # fails mid-write
    assert json.loads(p.read_text()) == {"a": 1}
    assert [f.name for f in tmp_path.iterdir()] == ["metrics.json"]
