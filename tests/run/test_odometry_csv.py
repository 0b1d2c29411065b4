"""A RINEX drive's odometry from a CSV of forward speed and yaw rate (data.odometry, fgnlos.drives.odometry)."""

import json
from pathlib import Path

import numpy as np
import pytest

from fgnlos.cli import main

TST = Path(__file__).resolve().parents[2] / "configs" / "urbannav_tst_20190428.yaml"


def _odometry_from_truth(tst_dir, path, yaw_sign=1.0):
    """Speed and yaw rate (counter-clockwise, body z up) differentiated from the SPAN truth positions."""
    import pymap3d

    from fgnlos.evaluation.truth import read_truth

    t = read_truth(tst_dir / "groundTruth_TST.csv", "auto")
    e, n, _ = pymap3d.geodetic2enu(t.lat_deg, t.lon_deg, t.height_m, t.lat_deg[0], t.lon_deg[0], t.height_m[0])
    de, dn = np.gradient(e, t.time_s), np.gradient(n, t.time_s)
    yaw_rate = yaw_sign * np.gradient(np.unwrap(np.arctan2(dn, de)), t.time_s)  # ENU yaw: counter-clockwise from east
    lines = ["time_s,speed_mps,yaw_rate_radps,speed_sigma_mps,yaw_rate_sigma_radps"]
    lines += [f"{float(a)!r},{float(b)!r},{float(c)!r},0.1,0.01" for a, b, c in zip(t.time_s, np.hypot(de, dn), yaw_rate)]
    path.write_text("\n".join(lines) + "\n")
    return path


def _rmse(tmp_path, capsys, name, *sets):
    out = tmp_path / name
    rc = main(["run", str(TST), "-q", "--out", str(out), "--set", "methods=fgo_window_huber", "--set", "output.figures=false",
               *sum((["--set", s] for s in sets), [])])
    capsys.readouterr()
    assert rc == 0
    return json.loads((out / "metrics.json").read_text())["methods"]["fgo_window_huber"]["h_rmse_m"]


def test_odometry_csv_helps_the_window_and_its_yaw_sign_matters(tst_dir, tmp_path, capsys):
    good = _odometry_from_truth(tst_dir, tmp_path / "good.csv")
    flip = _odometry_from_truth(tst_dir, tmp_path / "flip.csv", -1.0)
    none = _rmse(tmp_path, capsys, "none")
    with_odo = _rmse(tmp_path, capsys, "good", f"data.odometry={good}", "graph.odometry=true")
    flipped = _rmse(tmp_path, capsys, "flip", f"data.odometry={flip}", "graph.odometry=true")
    # measured (fgnlos run configs/urbannav_tst_20190428.yaml --set methods=fgo_window_huber --set data.odometry=X.csv
    # --set graph.odometry=true, X from this helper): 11.44 m without, 8.05 m with, 10.43 m with the yaw rate flipped
    assert none == pytest.approx(11.44, abs=0.01)
    assert with_odo < 8.9
    assert flipped > 9.4


def test_bad_odometry_file_and_unused_file(tst_dir, tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("time_s,speed_mps,yaw_rate_radps,speed_sigma_mps,yaw_rate_sigma_radps\n1.0,2.0,0.0,0.1,0.01\n2.0,x,0,0.1,0.01\n")
    out = tmp_path / "o"
    rc = main(["run", str(TST), "-q", "--out", str(out), "--set", "methods=fgo_window", "--set", f"data.odometry={bad}",
               "--set", "graph.odometry=true"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and f"{bad}:3: malformed odometry line" in err[0] and not out.exists()

    from fgnlos.config import load_config
    from fgnlos.run import validate_config

    job = validate_config(load_config(TST, ["methods=fgo_window", f"data.odometry={bad}"]))
    assert "config key 'data.odometry' is not used: graph.odometry is not true" in job.warnings
