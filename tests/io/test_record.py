"""``fgnlos record``: a simulated drive on disk reproduces the in-memory drive through the real-drive readers."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
DURATION = "sim.duration_s=30"


def test_broadcast_records_reproduce_the_builtin_orbits_and_clocks(tmp_path):
    from fgnlos.gnss.orbits import satellite_states
    from fgnlos.gnss.rinex_nav import read_nav
    from fgnlos.gnss.rinex_write import write_nav
    from fgnlos.sim.broadcast import nominal_records, satellite_clocks
    from fgnlos.sim.constellation import BUILTIN_SATS, builtin_satellite_states

    t0 = 2051 * 604800.0 + 46701.0
    t1 = t0 + 3 * 3600.0  # several records per satellite (2 h GPS, 1 h BeiDou grid)
    clk = satellite_clocks(BUILTIN_SATS, 1, t0)
    write_nav(tmp_path / "x.nav", nominal_records(BUILTIN_SATS, t0 - 1.0, t1, clk), [1e-8, 0, 0, 0], [1e5, 0, 0, 0], 18)
    nav = read_nav(tmp_path / "x.nav")
    ts = np.linspace(t0 - 0.1, t1, 37)
    S, T = np.repeat(BUILTIN_SATS, len(ts)), np.tile(ts, len(BUILTIN_SATS))
    a, b = builtin_satellite_states(S, T), satellite_states(nav, S, T)
    assert b.valid.all()
    err = np.linalg.norm(a.pos_ecef_m - b.pos_ecef_m, axis=1)
    # measured 2.4e-5 m over GPS, BeiDou MEO/IGSO and the GEO rotation (13 significant digits per field)
    assert err.max() < 1e-4, (S[np.argmax(err)], err.max())
    assert np.abs(a.vel_ecef_mps - b.vel_ecef_mps).max() < 1e-6
    c, drift = clk.clock_s(S, T)
    assert np.abs(b.clock_s - c).max() < 1e-15 and np.abs(b.group_delay_s - clk.tgd(S)).max() == 0.0
    assert np.abs(c).max() > 1e-5  # the clocks are real: a reader that ignored them would be 30 km off


@pytest.fixture(scope="module", params=["sim_canyon1", "sim_canyon2"])
def recorded(request, tmp_path_factory):
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / f"{request.param}.yaml", [DURATION])
    out = tmp_path_factory.mktemp(request.param) / "rec"
    rec = record_drive(cfg, out, progress=False)
    return cfg, rec


def _sim(cfg):
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.params import SimParams

    return simulate_drive(SimParams.from_dict(cfg["sim"]))


def test_recorded_rinex_gives_the_inmemory_pseudoranges_and_wls(recorded):
    """Through read_obs/read_nav/build_range_table (satellite clock, TGD, Klobuchar, Saastamoinen)."""
    from fgnlos.pipeline import load_rinex_drive
    from fgnlos.sim.record import _inmemory_fix

    cfg, rec = recorded
    sim = _sim(cfg)
    obs, nav, table, wls, truth = load_rinex_drive(load_config(rec.config))
    r = sim.ranges
    assert np.array_equal(table.sat, r.sat) and np.array_equal(table.epoch_idx, r.epoch_idx)
    # the residual to the truth is the simulator's: only the 1 mm code resolution remains (measured max 0.500 mm)
    from fgnlos.gnss.geometry import geometric_range

    rx = sim.pos_ecef_m[r.epoch_idx]
    res_rec = table.pseudorange_m - geometric_range(table.sat_pos_ecef_m, rx)[0]
    res_sim = r.pseudorange_m - geometric_range(r.sat_pos_ecef_m, rx)[0]
    assert np.abs(res_rec - res_sim).max() < 0.51e-3
    assert np.abs(table.raw_code_m - r.pseudorange_m).max() > 1e3  # the file holds raw code, not the corrected range
    # the satellites are where they were at the transmit time the receiver derives (clock inside: metres along track)
    assert np.array_equal(table.epoch_time_s, r.epoch_time_s)
    assert np.array_equal(table.usable, r.elev_rad >= np.radians(cfg["gnss"]["elev_mask_deg"]))
    mem = _inmemory_fix(sim, cfg)
    d = np.linalg.norm(wls.pos_ecef_m - mem.pos_ecef_m, axis=1)
    assert np.isfinite(d).all() and d.max() < 0.01  # measured 3.3 mm (canyon1) / 2.6 mm (canyon2, 60 s)
    assert truth is not None and np.allclose(truth.time_s, sim.epoch_time_s)
    assert np.isfinite(table.phase_cyc).all()
    _, first = np.unique(table.sat, return_index=True)  # every satellite's first epoch starts an arc: LLI bit 0
    assert (table.lli[first] & 1).all() and (table.lli & 1).sum() < len(table.lli) / 3
    # within an arc the carrier follows the code (same geometry and clocks) to the ionosphere's divergence
    st = np.lexsort((table.epoch_idx, table.sat))
    same = (table.sat[st][1:] == table.sat[st][:-1]) & (table.lli[st][1:] == 0)
    dcode = np.diff(table.raw_code_m[st])[same]
    dphase = np.diff(table.phase_cyc[st] * table.wavelength_m[st])[same]
    assert np.median(np.abs(dcode - dphase)) < 2.0


def test_recorded_run_cli_matches_inmemory_wls(recorded, tmp_path):
    """``fgnlos run drive.yaml`` (kind: rinex) against ``fgnlos run sim config``: same per-epoch wls."""
    import csv

    from fgnlos.cli import main

    cfg, rec = recorded
    name = "sim_canyon1" if "canyon1" in cfg["dataset"] else "sim_canyon2"
    args = ["--set", "methods=wls", "--set", "output.figures=false", "-q"]
    assert main(["run", str(ROOT / "configs" / f"{name}.yaml"), "--out", str(tmp_path / "mem"), "--set", DURATION, *args]) == 0
    assert main(["run", str(rec.config), "--out", str(tmp_path / "rec"), *args]) == 0

    def xyz(p):
        rows = list(csv.DictReader(open(p / "solution.csv")))
        return np.array([[float(r["x_m"]), float(r["y_m"]), float(r["z_m"])] for r in rows if r["method"] == "wls"])

    a, b = xyz(tmp_path / "mem"), xyz(tmp_path / "rec")
    assert a.shape == b.shape == (30, 3)
    assert np.linalg.norm(a - b, axis=1).max() < 0.01


def test_recorded_aids_read_back_exactly(recorded):
    from fgnlos.evaluation.truth import read_truth
    from fgnlos.io.recording import heading_source, open_frames, read_imu
    from fgnlos.lidar.heights import load_height_list
    from fgnlos.sim.record import simulated_imu

    cfg, rec = recorded
    sim = _sim(cfg)
    dcfg = load_config(rec.config)
    li, ins = dcfg["lidar"], dcfg["ins"]
    fr = open_frames(li["frames"], li["body_T_lidar"], gnss_span_s=(sim.epoch_time_s[0], sim.epoch_time_s[-1]))
    assert np.array_equal(fr.time_s, sim.lidar_times_s) and np.array_equal(fr.body_T_lidar, sim.body_T_lidar)
    for i in (0, len(fr) // 2, len(fr) - 1):  # float32 frames: bit-exact
        assert np.array_equal(fr.points(i), sim.lidar_scan(i).astype(np.float64))
    imu = read_imu(ins["imu"], ins["imu_rate_hz"], ins["body_T_imu"])
    ref, _, _, _ = simulated_imu(sim, cfg)
    assert np.array_equal(imu.time_s, ref.time_s) and np.array_equal(imu.accel_mps2, ref.accel_mps2)
    assert np.array_equal(imu.gyro_radps, ref.gyro_radps)
    raw = read_imu(ins["imu"], ins["imu_rate_hz"])  # the file itself is in the (upside-down) IMU frame
    np.testing.assert_array_equal(raw.accel_mps2[:, 2], -ref.accel_mps2[:, 2])
    h = heading_source(li["heading"], dcfg["data"]["truth"], li["heading_file"]).at(fr.time_s)
    assert np.abs(np.angle(np.exp(1j * (h - sim.heading_meas_rad)))).max() < 1e-12
    tr = heading_source("truth", dcfg["data"]["truth"])
    assert np.abs(np.angle(np.exp(1j * (tr.at(sim.epoch_time_s) - sim.heading_rad)))).max() < 1e-9  # %.8f deg
    t = read_truth(dcfg["data"]["truth"])
    assert np.abs(t.lat_deg - sim.truth.lat_deg).max() < 1e-11 and np.abs(t.height_m - sim.truth.height_m).max() < 1e-4
    hl = load_height_list(li["height_list"])
    _, lat, lon, hh = sim.height_list
    assert np.array_equal(hl.lat_deg, lat) and np.array_equal(hl.height_m, hh)
    geo = json.loads((rec.out_dir / "building_footprints.geojson").read_text())
    assert "ellipsoidal" in geo["height_datum"]
    assert [f["properties"]["height_m"] for f in geo["features"]] == [float(x) for x in hh]
    lon0, lat0 = geo["features"][0]["geometry"]["coordinates"][0][0]
    assert abs(lat0 - sim.params.origin_lat_deg) < 0.01 and abs(lon0 - sim.params.origin_lon_deg) < 0.01


def test_record_refuses_other_kinds_and_a_used_folder(tmp_path):
    from fgnlos.sim.record import record_drive

    with pytest.raises(ConfigError, match="kind: sim"):
        record_drive(load_config(ROOT / "configs" / "smartloc.yaml"), tmp_path / "x")
    (tmp_path / "used").mkdir()
    (tmp_path / "used" / "a.txt").write_text("x")
    with pytest.raises(ConfigError, match="not empty"):
        record_drive(load_config(ROOT / "configs" / "sim_canyon1.yaml", [DURATION]), tmp_path / "used")


def test_bag_recording_through_bag2drive_gives_the_same_drive(tmp_path):
    """record --bag -> bag2drive -> the folder's frames, IMU, heading, truth and wls equal the in-memory drive's."""
    from fgnlos.cli import main
    from fgnlos.io.bag_drive import BagDriveParams, bag_to_drive
    from fgnlos.io.recording import heading_source, open_frames, read_imu
    from fgnlos.pipeline import load_rinex_drive
    from fgnlos.sim.record import _inmemory_fix, record_drive, simulated_imu

    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml", ["sim.duration_s=12"])
    rec = record_drive(cfg, tmp_path / "rec", bag=True, progress=False)
    assert rec.bag.exists() and not (tmp_path / "rec" / "lidar").exists()
    sim = _sim(cfg)
    # the recording folder itself runs its frames from the bag and topic
    dcfg = load_config(rec.config)
    fb = open_frames(dcfg["lidar"]["frames"], dcfg["lidar"]["body_T_lidar"], dcfg["lidar"]["topic"])
    assert np.array_equal(fb.points(3), sim.lidar_scan(3).astype(np.float64))
    d = bag_to_drive(rec.bag, tmp_path / "drive", BagDriveParams(span="bag"))
    assert d.n_frames == sim.n_epochs == 12
    bcfg = load_config(d.config, ["gnss.elev_mask_deg=20"])
    li, ins = bcfg["lidar"], bcfg["ins"]
    assert li["heading"] == "ins" and Path(li["height_list"]).name == "building_heights.csv"
    fr = open_frames(li["frames"], li["body_T_lidar"], gnss_span_s=(sim.epoch_time_s[0], sim.epoch_time_s[-1]))
    np.testing.assert_allclose(fr.time_s, sim.lidar_times_s, atol=1e-6, rtol=0)  # index.csv: microseconds
    assert np.array_equal(fr.points(5), sim.lidar_scan(5).astype(np.float64))
    assert np.array_equal(fr.body_T_lidar, sim.body_T_lidar)
    imu = read_imu(ins["imu"], ins["imu_rate_hz"], ins["body_T_imu"])
    ref = simulated_imu(sim, cfg)[0]
    assert len(imu) == len(ref) and np.array_equal(imu.accel_mps2, ref.accel_mps2)
    np.testing.assert_allclose(imu.time_s, ref.time_s, atol=5e-7, rtol=0)  # float ROS stamps: ~0.24 us at 1.2e9 s
    h = heading_source("ins", heading_file=li["heading_file"]).at(sim.epoch_time_s)
    assert np.abs(np.angle(np.exp(1j * (h - sim.heading_meas_rad)))).max() < 1e-12
    _obs, _nav, _table, wls, truth = load_rinex_drive(bcfg)
    assert np.linalg.norm(wls.pos_ecef_m - _inmemory_fix(sim, cfg).pos_ecef_m, axis=1).max() < 0.01
    assert np.abs(truth.height_m - sim.truth.height_m).max() < 1e-4
    assert main(["run", str(d.config), "--set", "methods=wls", "--set", "gnss.elev_mask_deg=20",
                 "--set", "output.figures=false", "--out", str(tmp_path / "run"), "-q"]) == 0


def test_a_failing_recording_leaves_no_folder(tmp_path, monkeypatch):
    import fgnlos.lidar.pcd as pcd
    from fgnlos.sim.record import record_drive

    def boom(*a, **k):
        raise OSError("disk full")

    monkeypatch.setattr(pcd, "write_pcd", boom)
    with pytest.raises(OSError, match="disk full"):
        record_drive(load_config(ROOT / "configs" / "sim_canyon1.yaml", ["sim.duration_s=3"]), tmp_path / "rec", progress=False)
    assert not (tmp_path / "rec").exists() and not (tmp_path / "rec.partial").exists()


def test_recording_on_real_broadcast_ephemerides(tmp_path, tst_dir):
    """sim.nav: the drive's nav files are copied; their clocks, TGDs and Klobuchar come back through the RINEX path."""
    from fgnlos.pipeline import load_rinex_drive
    from fgnlos.sim.record import _inmemory_fix, record_drive

    nav = [str(tst_dir / "hksc1180.19n"), str(tst_dir / "hksc1180.19b")]
    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml", ["sim.duration_s=15", "sim.nav=" + ",".join(nav)])
    rec = record_drive(cfg, tmp_path / "rec", progress=False)
    dcfg = load_config(rec.config)
    assert [Path(p).name for p in dcfg["data"]["nav"]] == ["hksc1180.19n", "hksc1180.19b"]
    _obs, _nav, table, wls, _truth = load_rinex_drive(dcfg)
    assert np.abs(table.sat_clock_s).max() > 1e-5  # real broadcast clocks were taken out of the code
    sim = _sim(cfg)
    d = np.linalg.norm(wls.pos_ecef_m - _inmemory_fix(sim, cfg).pos_ecef_m, axis=1)
    assert d.max() < 0.01  # measured 2.2 mm on 30 s


def test_a_recording_of_a_preset_runs_from_its_drive_yaml(tmp_path):
    """The presets turn the facade map and the window height prior on: the recording's drive.yaml keeps
    them (its odometer is its Doppler speed and heading.csv), and `fgnlos run drive.yaml` is accepted."""
    from fgnlos.run import validate_config
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml", ["sim.duration_s=3"])
    assert float(cfg["lidar"]["map_s"]) > 0 and cfg["lidar"]["prior"] == "window"
    rec = record_drive(cfg, tmp_path / "rec", progress=False)
    dcfg = load_config(rec.config)
    assert dcfg["lidar"]["map_s"] == cfg["lidar"]["map_s"] and dcfg["lidar"]["prior"] == "window"
    job = validate_config(dcfg)
    assert "wls_nc_reflector" in [s.name for s in job.specs]
