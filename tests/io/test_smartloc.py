"""libRSF/smartLoc reader: same measurements as the RINEX path give the same results."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import FgnlosError, InputError
from fgnlos.graph import run_graph
from fgnlos.io.smartloc import read_smartloc_input, read_smartloc_truth, smartloc_range_table, smartloc_text, truth_text
from tests.conftest import require_shared
from tests.io.helpers import small_drive

ODOM = "odom3 0.3 6.0777 0 0 0 0 -0.0169 0.0025 0.0009 0.0009 4e-06 4e-06 4e-05\n"


def _write(tmp_path, table, truth_t=None, truth_p=None, extra=""):
    inp = tmp_path / "drive_Input.txt"
    inp.write_text(ODOM + smartloc_text(table) + extra)
    gt = None
    if truth_t is not None:
        gt = tmp_path / "drive_GT.txt"
        gt.write_text(truth_text(truth_t, truth_p))
    return inp, gt


def test_synthetic_round_trip_identical_estimates(tmp_path):
    d, wls, _ = small_drive()
    inp, _ = _write(tmp_path, d.table)
    table2, wls2 = smartloc_range_table(read_smartloc_input(inp), ["G", "C"], 0.0, 0.0, 30.0)
    assert table2.n_epochs == d.table.n_epochs == 40
    assert np.array_equal(np.sort(table2.sat), np.sort(d.table.sat))
    # WLS converges to the same fix from another start point: mm-level or better
    assert np.nanmax(np.abs(wls2.pos_ecef_m - wls.pos_ecef_m)) < 1e-4
    for m in ("fgo_window", "fgo_batch"):
        a = run_graph(d.table, m, {}, init=wls)
        b = run_graph(table2, m, {}, init=wls2)
        assert np.nanmax(np.abs(a.pos_ecef_m - b.pos_ecef_m)) < 1e-4, m
        # and the estimate is a real one (not both NaN): within 5 m of truth
        assert np.nanmax(np.linalg.norm(a.pos_ecef_m - d.pos_ecef_m, axis=1)) < 5.0


def test_run_config_smartloc_matches_direct_solution(tmp_path):
    from fgnlos.cli import main

    d, wls, truth = small_drive(n_epochs=30)
    inp, gt = _write(tmp_path, d.table, d.table.epoch_time_s, d.pos_ecef_m)
    out = tmp_path / "run"
    rc = main(["run", "configs/smartloc.yaml", "--out", str(out), "-q", "--set", f"data.input={inp}", "--set", f"data.truth={gt}",
               "--set", "gnss.systems=G,C", "--set", "output.figures=false", "--set", "graph.odometry=false"])
    assert rc == 0
    # the same file with the config's graph.odometry: true is refused, naming the key (it has one odom3 line)
    assert main(["run", "configs/smartloc.yaml", "--out", str(tmp_path / "refused"), "-q", "--set", f"data.input={inp}",
                 "--set", "gnss.systems=G,C"]) == 2
    assert not (tmp_path / "refused").exists()
    import json

    m = json.loads((out / "metrics.json").read_text())
    assert m["epochs_truth"] == 30 and set(m["methods"]) == {"wls", "fgo_window", "fgo_batch"}
    # the WLS error statistics equal those computed directly on the simulated table
    err = np.linalg.norm(wls.pos_ecef_m - d.pos_ecef_m, axis=1)
    assert m["methods"]["wls"]["d3_rmse_m"] == pytest.approx(np.sqrt(np.mean(err**2)), abs=1e-3)
    assert (out / "wls.tum").exists() and (out / "truth.tum").exists() and (out / "report.html").exists()


def test_real_drive_rows_through_smartloc_equal_rinex_path(tmp_path):
    tst = require_shared("urbannav-hk-tst-20190428")
    from fgnlos.config import load_config
    from fgnlos.pipeline import load_rinex_drive

    cfg = load_config("configs/urbannav_tst_20190428.yaml", ["data.tow_start=46701", "data.tow_end=46760"])
    _, _, table, wls, _ = load_rinex_drive(cfg)
    table.doppler_hz[:] = np.nan  # the smartLoc format carries no Doppler
    inp, _ = _write(tmp_path, table)
    table2, wls2 = smartloc_range_table(read_smartloc_input(inp), ["G", "C"], 15.0, 0.0, 30.0)
    assert table2.n_epochs == table.n_epochs == 60
    assert int(table2.usable.sum()) == int(table.usable.sum())
    both = wls.solved & wls2.solved
    assert both.sum() == wls.solved.sum() >= 55
    assert np.max(np.abs(wls2.pos_ecef_m[both] - wls.pos_ecef_m[both])) < 1e-4
    for m in ("fgo_window", "fgo_batch"):
        a = run_graph(table, m, {}, init=wls)
        b = run_graph(table2, m, {}, init=wls2)
        ok = a.solved & b.solved
        assert ok.sum() == a.solved.sum()
        assert np.max(np.abs(a.pos_ecef_m[ok] - b.pos_ecef_m[ok])) < 1e-3, m
    assert tst.exists()


def test_ten_column_form_maps_gps_and_glonass_ids(tmp_path):
    p = tmp_path / "old_Input.txt"
    p.write_text(
        "pseudorange3 271.299 23508551.77 81 13891015.3 22283458.3 5638743.1 2 23.6 36\n"
        "pseudorange3 271.299 22762315.82 121 9730228.0 -19829823.9 12778180.5 601 17.1 34\n"
        + ODOM
    )
    inp = read_smartloc_input(p)
    assert list(inp.sat) == ["G02", "R01"]
    assert inp.var_m2.tolist() == [81.0, 121.0]
    assert inp.elev_rad[0] == pytest.approx(np.radians(23.6))
    o = inp.odometry
    assert o.n == 1 and o.vel_mps[0, 0] == pytest.approx(6.0777) and o.turn_rate_radps[0, 2] == pytest.approx(-0.0169)
    assert o.vel_var_m2ps2[0].tolist() == [0.0025, 0.0009, 0.0009] and o.turn_rate_var_rad2ps2[0, 2] == pytest.approx(4e-5)


def test_truth_point3_to_geodetic(tmp_path):
    p = tmp_path / "x_GT.txt"
    p.write_text("point3 0 3785108.1107158 899901.49390314 5037234.4571748 0 0 0 0 0 0 0 0 0\n")
    t = read_smartloc_truth(p)
    # Berlin Potsdamer Platz: 52.509 N, 13.374 E
    assert t.lat_deg[0] == pytest.approx(52.509, abs=0.01) and t.lon_deg[0] == pytest.approx(13.374, abs=0.01)


@pytest.mark.parametrize("line, expect", [
    ("pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 5\n", "line has 8 columns, expected 10"),
    ("pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 5 1 x 40\n", "'x' is not a number"),
    ("pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 5 3 40 40\n", "satellite system 3.0 is not one of"),
    ("pseudorange3 1.0 2.2e7 0 1e7 2e7 3e7 5 1 40 40\n", "variance 0.0 must be positive"),
    ("odom3 1.0 5 0 0\n", "odom3 line has 5 columns"),
    ("range4 1 2 3\n", "unknown measurement type 'range4'"),
])
def test_bad_lines_name_file_and_line(tmp_path, line, expect):
    p = tmp_path / "bad_Input.txt"
    p.write_text("pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 5 1 40 40\n" + line)
    with pytest.raises(InputError) as e:
        read_smartloc_input(p)
    assert str(e.value).startswith(f"{p}:2: ") and expect in str(e.value)


def test_cli_bad_smartloc_input_is_one_line(tmp_path, capsys):
    from fgnlos.cli import main

    p = tmp_path / "bad_Input.txt"
    p.write_text("pseudorange3 1.0 2.2e7 4\n")
    rc = main(["run", "configs/smartloc.yaml", "--out", str(tmp_path / "o"), "-q", "--set", f"data.input={p}"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and f"{p}:1: pseudorange3 line has 4 columns" in err[0]
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_missing_input_key_and_file(tmp_path):
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    with pytest.raises(FgnlosError, match="data.input"):
        run_config(load_config("configs/smartloc.yaml"), None, progress=False)
    with pytest.raises(InputError, match="does not exist"):
        run_config(load_config("configs/smartloc.yaml", [f"data.input={tmp_path / 'nope.txt'}"]), None, progress=False)


# Lines of libRSF's published files (TUC-ProAut/libRSF, CC BY-SA 4.0):
# datasets/smartLoc-RTKLIB/Berlin_Potsdamer_Platz_RTK_Input.txt (11 columns, gnss_converter) and
# datasets/smartLoc/Berlin_Potsdamer_Platz_Input.txt (10 columns), the same drive.
LIBRSF_RTK_LINES = """\
pseudorange3 186.19999980927 21339843.022574 25 20673240.280256 12893429.374785 10745623.9358 24 1 49.00839168083 33
pseudorange3 186.19999980927 21744385.613547 25 10397000.743268 21316444.7279 9354912.6306905 41 4 27.817599516963 29
pseudorange3 186.19999980927 19098117.013043 25 12038366.021413 6790833.1098595 21393528.095642 42 4 76.268472841037 46
pseudorange3 186.19999980927 20822888.516262 25 -64001.769512007 10913816.504878 23054547.341076 51 4 39.81452831058 41
pseudorange3 186.39999985695 22722420.289069 25 9635839.8125688 -19712671.00817 13028567.662379 33 4 17.568768699542 27
"""
LIBRSF_10COL_LINES = """\
pseudorange3 142.59999990463 22702073.531617 100 9586178.7419677 -19651791.798919 13156558.827407 601 17.800309885815 27
pseudorange3 142.59999990463 19098108.962996 36 11999403.977973 6668375.8558604 21454094.219309 610 76.391719879676 39
pseudorange3 142.59999990463 20803630.630196 64 68929.6711107 10949765.114086 23037452.972321 619 40.113350860927 42
pseudorange3 142.59999990463 22211990.380374 64 10796954.73352 -15066837.181473 19026325.41339 32 35.568103748415 44
"""


def test_librsf_numbering_on_published_lines(tmp_path):
    rtk = tmp_path / "rtk_Input.txt"
    rtk.write_text(LIBRSF_RTK_LINES)
    old = tmp_path / "old_Input.txt"
    old.write_text(LIBRSF_10COL_LINES)
    a, b = read_smartloc_input(rtk), read_smartloc_input(old)
    # 11 columns: RTKLIB satellite numbers (GLONASS = 32 + slot); 10 columns: 600 + slot
    assert list(a.sat) == ["G24", "R09", "R10", "R19", "R01"]
    assert list(b.sat) == ["R01", "R10", "R19", "G32"]
    # the two files agree on which satellite is which: same elevation and orbit radius per id
    for s in ("R01", "R10", "R19"):
        ea, eb = a.elev_rad[a.sat == s][0], b.elev_rad[b.sat == s][0]
        ra, rb = (np.linalg.norm(x.sat_pos_ecef_m[x.sat == s][0]) for x in (a, b))
        assert abs(np.degrees(ea - eb)) < 0.5 and abs(ra - rb) < 5e3, s


@pytest.mark.parametrize("sid, system, expect", [
    (66, 8, "E07"), (60, 8, "E01"), (116, 32, "C11"), (106, 32, "C01"), (168, 32, "C63"), (96, 16, "J01"), (193, 16, "J01"),
    (169, 2, "S20"), (127, 2, "S27"), (10, 4, "R10"), (610, 4, "R10"), (59, 4, "R27"), (7, 8, "E07"), (32, 1, "G32"),
])
def test_librsf_ids_of_every_system(tmp_path, sid, system, expect):
    p = tmp_path / "x_Input.txt"
    p.write_text(f"pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 {sid} {system} 40 40\n")
    assert list(read_smartloc_input(p).sat) == [expect]


@pytest.mark.parametrize("sid, system, needle", [
    (320, 4, "satellite id 320 for system R is neither a PRN/slot (1-27) nor an RTKLIB satellite number of that system (33-59"),
    (33, 1, "satellite id 33 for system G"),
    (40, 8, "satellite id 40 for system E"),
])
def test_librsf_ids_outside_every_numbering(tmp_path, sid, system, needle):
    p = tmp_path / "x_Input.txt"
    p.write_text(f"pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 {sid} {system} 40 40\n")
    with pytest.raises(InputError) as e:
        read_smartloc_input(p)
    assert str(e.value).startswith(f"{p}:1: ") and needle in str(e.value)


def test_writer_uses_librsf_numbering(tmp_path):
    from fgnlos.io.smartloc import librsf_satno

    assert [librsf_satno(s) for s in ("G05", "R10", "E01", "J01", "C11", "S20")] == [5, 42, 60, 96, 116, 169]
    p = tmp_path / "rtk_Input.txt"
    p.write_text(LIBRSF_RTK_LINES)
    inp = read_smartloc_input(p)
    table, _ = smartloc_range_table(inp)
    text = smartloc_text(table, rows=np.arange(len(table.sat)))
    assert [ln.split()[7:9] for ln in text.splitlines()] == [ln.split()[7:9] for ln in LIBRSF_RTK_LINES.splitlines()]
