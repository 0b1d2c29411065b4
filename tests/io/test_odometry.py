"""odom3 odometry rows in the window and batch graphs (fgnlos.io.odometry)."""

from __future__ import annotations

import json

import numpy as np
import pymap3d
import pytest

from fgnlos.errors import ConfigError, InputError
from fgnlos.frames import heading_to_enu_yaw
from fgnlos.graph import run_graph_detailed
from fgnlos.io.odometry import OdometryParams, OdometrySource, OdometryTrack, read_odometry, reference_yaw_offset, split_graph_config
from fgnlos.io.smartloc import Odometry, read_smartloc_input, smartloc_range_table, smartloc_text, truth_text

SPEED_SIGMA, YAW_RATE_SIGMA = 0.05, 0.002


def odom_text(t, speed_mps, yaw_rate_radps, seed=0) -> str:
    """odom3 lines with white noise of the stated sigmas (body: x forward, z up, yaw rate ccw)."""
    rng = np.random.default_rng(seed)
    v = speed_mps + rng.normal(0, SPEED_SIGMA, len(t))
    w = yaw_rate_radps + rng.normal(0, YAW_RATE_SIGMA, len(t))
    vv, ww = SPEED_SIGMA**2, YAW_RATE_SIGMA**2
    return "".join(f"odom3 {float(a)!r} {float(b)!r} 0 0 0 0 {float(c)!r} {vv!r} {vv!r} {vv!r} {ww!r} {ww!r} {ww!r}\n" for a, b, c in zip(t, v, w))


@pytest.fixture(scope="module")
def drive(tmp_path_factory):
    """A 240 s simulated canyon drive (one 90 deg turn, three stops, half the rows NLOS) in smartLoc form."""
    from fgnlos.sim import simulate_drive

    d = simulate_drive({"duration_s": 240.0, "seed": 2})
    tab = d.ranges
    tab.sigma_m = 3.0 / np.sin(np.maximum(tab.elev_rad, np.radians(10.0)))
    tab.usable &= tab.elev_rad > np.radians(15.0)
    t = tab.epoch_time_s
    yaw_rate = np.gradient(np.unwrap(heading_to_enu_yaw(d.heading_rad)), t)  # ccw about body z = -d(heading)/dt
    folder = tmp_path_factory.mktemp("odo")
    paths = {}
    for name, sign in (("good", 1.0), ("flipped", -1.0)):
        p = folder / f"{name}_Input.txt"
        p.write_text(smartloc_text(tab) + odom_text(t, d.speed_mps, sign * yaw_rate))
        paths[name] = p
    gt = folder / "drive_GT.txt"
    gt.write_text(truth_text(t, d.pos_ecef_m))
    table, wls = smartloc_range_table(read_smartloc_input(paths["good"]), ["G", "C"], 0.0, 0.0, 30.0)
    return d, table, wls, paths, gt, yaw_rate


def h_rmse(sol, truth_ecef_m) -> float:
    lat, lon, h = pymap3d.ecef2geodetic(*truth_ecef_m.T)
    e, n, _ = pymap3d.ecef2enu(*sol.pos_ecef_m.T, lat, lon, h)
    return float(np.sqrt(np.nanmean(e**2 + n**2)))


@pytest.mark.parametrize("method", ["fgo_window", "fgo_batch"])
def test_odometry_lowers_error_and_flipped_yaw_rate_raises_it(drive, method):
    d, table, wls, paths, _, _ = drive
    plain = run_graph_detailed(table, method, {}, init=wls).solution
    src = OdometrySource(read_odometry(paths["good"]), table.epoch_time_s, wls.pos_ecef_m)
    good = run_graph_detailed(table, method, {}, init=wls, extra_sources=[src]).solution
    bad = run_graph_detailed(table, method, {}, init=wls,
                             extra_sources=[OdometrySource(read_odometry(paths["flipped"]), table.epoch_time_s, wls.pos_ecef_m)]).solution
    e_plain, e_good, e_bad = h_rmse(plain, d.pos_ecef_m), h_rmse(good, d.pos_ecef_m), h_rmse(bad, d.pos_ecef_m)
    assert good.solved.sum() == plain.solved.sum() == table.n_epochs
    # measured (seed 2): plain 16.3 m, odometry 7.2-7.3 m, flipped yaw rate 7.8-8.1 m
    assert e_good < 0.6 * e_plain, (e_plain, e_good)
    assert e_bad > e_good + 0.4, (e_good, e_bad)
    n = src.n_rows.sum(axis=0)
    # every epoch but the first has a speed or standstill row; turn rows where two moving chords meet
    assert n[1] > 150 and n[2] > 150 and np.all(src.n_rows[1:, 0] >= 1)


def test_standstill_gets_zero_motion_rows_and_holds_position(drive):
    d, table, wls, paths, _, _ = drive
    src = OdometrySource(read_odometry(paths["good"]), table.epoch_time_s, wls.pos_ecef_m)
    sol = run_graph_detailed(table, "fgo_batch", {}, init=wls, extra_sources=[src]).solution
    stop = np.flatnonzero((d.speed_mps < 0.05) & (np.r_[1.0, d.speed_mps[:-1]] < 0.05))[1:]
    assert len(stop) > 30
    assert np.all(src.n_rows[stop, 0] == 3) and np.all(src.n_rows[stop, 1] == 0)
    # during a stop the estimate moves by millimetres per epoch (WLS jumps by metres)
    step = np.linalg.norm(np.diff(sol.pos_ecef_m, axis=0), axis=1)[stop - 1]
    wls_step = np.linalg.norm(np.diff(wls.pos_ecef_m, axis=0), axis=1)[stop - 1]
    assert np.median(step) < 0.05 < 1.0 < np.median(wls_step)


def test_dead_reckoning_constant_turn_is_exact():
    t = np.arange(0.0, 11.0)
    w, v = 0.3, 5.0
    o = Odometry(t, np.tile([v, 0, 0], (len(t), 1)), np.tile([0, 0, w], (len(t), 1)), np.zeros((len(t), 3)), np.zeros((len(t), 3)))
    tr = OdometryTrack(o, OdometryParams())
    D, psi, _, _ = tr.at(t)
    r = v / w  # circle of radius v/w centred at (0, r): left turn from yaw 0
    expect = np.stack([r * np.sin(w * t), r * (1 - np.cos(w * t))], axis=1)
    assert np.max(np.abs(D[:, :2] - expect)) < 1e-9
    assert psi[-1] == pytest.approx(3.0)


def test_reference_yaw_offset_recovers_rotation():
    rng = np.random.default_rng(1)
    t = np.arange(200.0)
    dr = np.stack([8.0 * t, 20.0 * np.sin(t / 30.0)], axis=1)
    a = np.radians(37.0)
    R = np.array([[np.cos(a), -np.sin(a)], [np.sin(a), np.cos(a)]])
    fix = dr @ R.T + [100.0, -50.0] + rng.normal(0, 3.0, dr.shape)
    fix[5] = np.nan
    off = reference_yaw_offset(t, dr, fix, 10.0, 15.0)
    err = np.abs(np.degrees(off) - 37.0)
    # 3 m noise on ~110 m of track per window: about 1 deg, 2 deg at the ends (half windows)
    assert np.max(err) < 3.0 and np.median(err) < 1.0
    # a window with too little motion widens (x2..x8); none big enough anywhere: NaN
    assert np.all(np.isnan(reference_yaw_offset(t, dr * 0.01, fix, 10.0, 15.0)))


def test_pipeline_odometry_switch(drive, tmp_path):
    from fgnlos.cli import main

    d, _, _, paths, gt, _ = drive
    res = {}
    for on in ("true", "false"):
        out = tmp_path / on
        rc = main(["run", "configs/smartloc.yaml", "--out", str(out), "-q", "--set", f"data.input={paths['good']}", "--set", f"data.truth={gt}",
                   "--set", "gnss.systems=G,C", "--set", "output.figures=false", "--set", f"graph.odometry={on}"])
        assert rc == 0
        res[on] = json.loads((out / "metrics.json").read_text())["methods"]
    assert res["true"]["wls"]["h_rmse_m"] == res["false"]["wls"]["h_rmse_m"]
    for m in ("fgo_window", "fgo_batch"):
        assert res["true"][m]["h_rmse_m"] < 0.6 * res["false"][m]["h_rmse_m"], m


def test_split_graph_config():
    rest, p = split_graph_config({"odometry": True, "odometry_min_move_m": 0.5, "lag_s": 5.0})
    assert rest == {"lag_s": 5.0} and p.min_move_m == 0.5
    assert split_graph_config({"odometry": False, "lag_s": 5.0}) == ({"lag_s": 5.0}, None)
    with pytest.raises(ConfigError, match="'graph.odometry_nope': unknown key"):
        split_graph_config({"odometry": True, "odometry_nope": 1})
    with pytest.raises(ConfigError, match="'graph.odometry': expected true/false"):
        split_graph_config({"odometry": "yes"})
    with pytest.raises(ConfigError, match="'graph.odometry_min_move_m': must be non-negative"):
        split_graph_config({"odometry": True, "odometry_min_move_m": -1})


GOOD = "odom3 1.0 5 0 0 0 0 0.1 0.0025 0.0009 0.0009 4e-06 4e-06 4e-05\n"


@pytest.mark.parametrize("line, expect", [
    ("odom3 2.0 5 0 0 0 0 0.1\n", ":3: odom3 line has 8 columns, expected 14"),
    ("odom3 2.0 5 0 0 0 0 0.1 0.0025 0.0009 -0.0009 4e-06 4e-06 4e-05\n", ":3: odom3 variance var_vz = -0.0009 is negative"),
    ("odom3 2.0 5 0 0 0 0 0.1 0.0025 0.0009 0.0009 4e-06 4e-06 nan\n", ":3: odom3: value is not finite"),
    ("odom3 2.0 5 0 0 0 0 x 0.0025 0.0009 0.0009 4e-06 4e-06 4e-05\n", ":3: odom3: 'x' is not a number"),
    ("odom3 0.5 5 0 0 0 0 0.1 0.0025 0.0009 0.0009 4e-06 4e-06 4e-05\n", ":3: odom3 time 0.5 s is earlier"),
])
def test_bad_odom3_lines_name_file_and_line(tmp_path, line, expect):
    p = tmp_path / "bad_Input.txt"
    p.write_text("pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 5 1 40 40\n" + GOOD + line)
    with pytest.raises(InputError) as ei:
        read_odometry(p)
    msg = str(ei.value)
    assert "\n" not in msg and str(p) in msg and expect in msg


def test_pipeline_negative_variance_is_one_line_error(drive, tmp_path):
    from fgnlos.cli import main

    _, _, _, paths, _, _ = drive
    p = tmp_path / "neg_Input.txt"
    text = paths["good"].read_text().splitlines(keepends=True)
    i = next(i for i, s in enumerate(text) if s.startswith("odom3"))
    tok = text[i].split()
    tok[10] = "-1e-3"
    text[i] = " ".join(tok) + "\n"
    p.write_text("".join(text))
    rc = main(["run", "configs/smartloc.yaml", "--out", str(tmp_path / "o"), "-q", "--set", f"data.input={p}",
               "--set", "gnss.systems=G,C", "--set", "output.figures=false"])
    assert rc != 0
    assert not (tmp_path / "o" / "metrics.json").exists()
