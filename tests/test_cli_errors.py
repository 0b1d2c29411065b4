"""Bad input through the command line: one clear line naming file/line/key, exit 2, no traceback,
and no half-written outputs."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fgnlos.cli import main

CONFIG = Path(__file__).resolve().parent.parent / "configs" / "urbannav_tst_20190428.yaml"


def run_cli(args, capsys):
    code = main(args)
    cap = capsys.readouterr()
    return code, cap.out, cap.err


def small_obs(tst_dir: Path, tmp_path: Path, n_epochs: int = 20, start_tow_line: str = "12 58 30") -> Path:
    """The real obs header plus the first ``n_epochs`` epochs from TOW ~46700 on."""
    lines = (tst_dir / "COM3_190428_124409.obs").read_text().splitlines(True)
    end = next(i for i, l in enumerate(lines) if "END OF HEADER" in l) + 1
    start = next(i for i, l in enumerate(lines) if l.startswith(">") and start_tow_line in l)
    body, count, i = [], 0, start
    while i < len(lines) and count < n_epochs:
        nsat = int(lines[i][32:35])
        body.extend(lines[i : i + 1 + nsat])
        i += 1 + nsat
        count += 1
    p = tmp_path / "small.obs"
    p.write_text("".join(lines[:end] + body))
    return p


def test_run_on_small_real_subset_writes_outputs(tst_dir, tmp_path, capsys):
    obs = small_obs(tst_dir, tmp_path)
    out = tmp_path / "out"
    code, stdout, err = run_cli(["run", str(CONFIG), "-q", "--out", str(out), "--set", f"data.obs={obs}",
                                 "--set", "data.tow_start=", "--set", "data.tow_end="], capsys)
    assert code == 0, err
    m = json.loads((out / "metrics.json").read_text())
    assert m["epochs_truth"] == 20 and m["methods"]["wls"]["epochs_solved"] == 20
    assert set(m["methods"]["wls"]) >= {"epochs_solved", "availability", "h_mean_m", "h_std_m", "h_rmse_m", "h_p50_m",
                                        "h_p95_m", "h_max_m", "d3_mean_m", "d3_rmse_m", "wall_s"}
    header = (out / "solution.csv").read_text().splitlines()[0].split(",")
    assert header[:14] == ["method", "gps_week", "gps_tow_s", "x_m", "y_m", "z_m", "lat_deg", "lon_deg", "height_m",
                           "n_used", "n_nlos", "n_corrected", "err_h_m", "err_3d_m"]
    assert (out / "errors.png").exists() and (out / "track.png").exists()
    # G04 (tracked, no broadcast record) must not poison the DOP of its epochs
    rows = [r.split(",") for r in (out / "solution.csv").read_text().splitlines()[1:]]
    hdop = [float(r[header.index("hdop")]) for r in rows]
    assert all(0.3 < h < 10 for h in hdop)


def test_unknown_config_key(capsys, tmp_path):
    code, _, err = run_cli(["run", str(CONFIG), "--out", str(tmp_path / "o"), "--set", "gnss.elev_maks_deg=20"], capsys)
    assert code == 2 and err.strip().count("\n") == 0
    assert "gnss.elev_maks_deg" in err and "Traceback" not in err
    assert not (tmp_path / "o").exists()


def test_unknown_key_in_yaml(capsys, tmp_path):
    cfg = tmp_path / "c.yaml"
    cfg.write_text("data:\n  obz: x.obs\n")
    code, _, err = run_cli(["run", str(cfg), "--out", str(tmp_path / "o")], capsys)
    assert code == 2 and "data.obz" in err and str(cfg) in err


def test_missing_obs_file_names_key(capsys, tmp_path):
    code, _, err = run_cli(["run", str(CONFIG), "--out", str(tmp_path / "o"), "--set", "data.obs=/nonexistent/x.obs"], capsys)
    assert code == 2 and "/nonexistent/x.obs" in err and "data.obs" in err


def test_garbled_epoch_line_names_line(tst_dir, tmp_path, capsys):
    obs = small_obs(tst_dir, tmp_path, 5)
    lines = obs.read_text().splitlines(True)
    k = [i for i, l in enumerate(lines) if l.startswith(">")][2]
    lines[k] = lines[k].replace(" 58 ", " 5X ")
    obs.write_text("".join(lines))
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(tmp_path / "o"), "--set", f"data.obs={obs}",
                            "--set", "data.tow_start=", "--set", "data.tow_end="], capsys)
    assert code == 2 and f"{obs}:{k + 1}:" in err and "garbled epoch record" in err
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_truncated_obs_keeps_complete_epochs_and_warns(tst_dir, tmp_path, capsys):
    obs = small_obs(tst_dir, tmp_path, 6)
    text = obs.read_text().splitlines(True)
    obs.write_text("".join(text[:-3]))
    out = tmp_path / "o"
    code, stdout, err = run_cli(["run", str(CONFIG), "-q", "--out", str(out), "--set", f"data.obs={obs}",
                                 "--set", "data.tow_start=", "--set", "data.tow_end="], capsys)
    assert code == 0 and "file ends inside this epoch" in stdout
    assert json.loads((out / "metrics.json").read_text())["methods"]["wls"]["epochs_solved"] == 5


def test_nav_file_for_the_wrong_day(tst_dir, tmp_path, capsys):
    nav = tmp_path / "wrong.19n"
    text = (tst_dir / "hksc1180.19n").read_text()
    nav.write_text(text.replace("G01 2019 04 27", "G01 2019 03 27").replace(" 2019 04 2", " 2019 03 2"))
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(tmp_path / "o"), "--set", f"data.nav={nav}",
                            "--set", "gnss.systems=G"], capsys)
    assert code == 2 and str(nav) in err and "wrong day" in err


def test_three_satellite_epoch_gets_a_reason(tst_dir, tmp_path, capsys):
    obs = small_obs(tst_dir, tmp_path, 4)
    lines = obs.read_text().splitlines(True)
    k = [i for i, l in enumerate(lines) if l.startswith(">")][1]
    nsat = int(lines[k][32:35])
    lines[k] = lines[k][:32] + f"{3:3d}" + lines[k][35:]
    del lines[k + 4 : k + 1 + nsat]
    obs.write_text("".join(lines))
    out = tmp_path / "o"
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(out), "--set", f"data.obs={obs}",
                            "--set", "data.tow_start=", "--set", "data.tow_end="], capsys)
    assert code == 0, err
    rows = [r.split(",") for r in (out / "solution.csv").read_text().splitlines()[1:]]
    assert rows[1][-1].startswith("too few satellites: "), ",".join(rows[1])
    assert rows[1][3] == "" and rows[0][3] != ""
    m = json.loads((out / "metrics.json").read_text())["methods"]["wls"]
    assert m["epochs_solved"] == 3 and m["availability"] == pytest.approx(0.75)


def test_satellite_without_ephemeris_is_unused(tst_dir, tmp_path, capsys):
    obs = small_obs(tst_dir, tmp_path, 3)
    lines = obs.read_text().splitlines(True)
    # rename one GPS satellite to a PRN that has no broadcast record (G04 has no record in the file)
    k = next(i for i, l in enumerate(lines) if l.startswith("G 5 "))
    nav_text = (tst_dir / "hksc1180.19n").read_text()
    assert "\nG04 " not in nav_text
    lines[k] = "G04" + lines[k][3:]
    obs.write_text("".join(lines))
    from fgnlos.gnss.rinex_obs import read_obs

    assert "G04" in set(read_obs(obs).sat)
    out = tmp_path / "o"
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(out), "--set", f"data.obs={obs}",
                            "--set", "data.tow_start=", "--set", "data.tow_end="], capsys)
    assert code == 0, err
    m = json.loads((out / "metrics.json").read_text())["methods"]["wls"]
    assert m["epochs_solved"] == 3


def test_truth_without_overlap(tst_dir, tmp_path, capsys):
    truth = tmp_path / "gt.csv"
    truth.write_text("2051,100.0,22.3,114.17,5.0\n2051,101.0,22.3,114.17,5.0\n")
    # wls only: the overlap is checked once the methods have run, and the graph methods add 10 s
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(tmp_path / "o"), "--set", f"data.truth={truth}",
                            "--set", "methods=wls"], capsys)
    assert code == 2 and str(truth) in err and "no time overlap" in err
    assert not (tmp_path / "o" / "metrics.json").exists()


def test_bad_truth_line(tst_dir, tmp_path, capsys):
    truth = tmp_path / "gt.csv"
    truth.write_text("2051,46701,22.3,114.17,5.0\n2051,46702,abc,114.17,5.0\n")
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(tmp_path / "o"), "--set", f"data.truth={truth}"], capsys)
    assert code == 2 and f"{truth}:2:" in err


def test_tow_window_outside_file(tst_dir, capsys, tmp_path):
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(tmp_path / "o"), "--set", "data.tow_start=100", "--set", "data.tow_end=200"], capsys)
    assert code == 2 and "data.tow_start" in err


def test_unknown_system_letter(capsys, tmp_path):
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(tmp_path / "o"), "--set", "gnss.systems=G,X"], capsys)
    assert code == 2 and "gnss.systems" in err


def test_unknown_weight_model(tst_dir, capsys, tmp_path):
    code, _, err = run_cli(["run", str(CONFIG), "-q", "--out", str(tmp_path / "o"), "--set", "gnss.weights.model=magic"], capsys)
    assert code == 2 and "gnss.weights.model" in err

