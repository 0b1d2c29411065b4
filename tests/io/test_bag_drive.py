"""ROS bag -> drive folder: values, time alignment, bad inputs, and the pipeline on a real slice."""

from __future__ import annotations

import csv
import json
import logging

import numpy as np
import pymap3d
import pytest
import yaml

from fgnlos.cli import main
from fgnlos.errors import InputError
from fgnlos.evaluation.truth import read_truth
from fgnlos.gnss.gpstime import week_tow_to_gps_s
from fgnlos.ins.imu import read_imu_csv
from fgnlos.io.bag_drive import BagDriveParams, bag_to_drive
from fgnlos.io.bag_time import BagClock, clock_from_time_reference, gps_to_unix_s, unix_to_gps_s
from fgnlos.io.rosbag import open_bag, sanitize_msgdef
from fgnlos.io.lidar_bag import read_bag_clouds
from fgnlos.lidar.pcd import read_pcd
from tests.io.bagmaker import FakeDrive, straight_drive, upstream_inspvax_msgdef, write_bag


@pytest.fixture(autouse=True)
def _restore_fgnlos_log_level():
    lg = logging.getLogger("fgnlos")
    level = lg.level
    yield
    lg.setLevel(level)


# --- time alignment ---------------------------------------------------------------------------

def test_unix_gps_conversion_matches_urbannav_and_leap_table():
    # UrbanNav_TST_GT_raw.txt (2021): UTCTime 1621218775.00 <-> week 2158, GPSTime 95593.00
    assert unix_to_gps_s(1621218775.0) == week_tow_to_gps_s(2158, 95593.0)
    assert gps_to_unix_s(week_tow_to_gps_s(2158, 95593.0)) == 1621218775.0
    # 2019-04-28 TST truth start (week 2051, TOW 46701) is UNIX 1556456283 (GPS - UTC = 18 s)
    assert unix_to_gps_s(1556456283.0) == week_tow_to_gps_s(2051, 46701.0)
    # across the 2016-12-31 leap second the offset steps from 17 to 18 s
    assert unix_to_gps_s(1483228799.0) - (1483228799.0 - 315964800.0) == 17.0
    assert unix_to_gps_s(1483228800.0) - (1483228800.0 - 315964800.0) == 18.0


def test_clock_from_time_reference_is_robust_median():
    ros = 1556456283.0 + np.arange(10.0)
    ref = ros + 0.35
    ref[3] += 5.0  # one stale NMEA time
    c = clock_from_time_reference(ros, ref)
    assert c.pc_offset_s == pytest.approx(0.35, abs=1e-6)  # float64 UNIX seconds: 2.4e-7 s resolution
    assert c.n_references == 10
    assert float(c.to_gps_s(ros[0])) == pytest.approx(week_tow_to_gps_s(2051, 46701.35), abs=1e-6)
    assert BagClock().to_gps_s(ros[0]) == week_tow_to_gps_s(2051, 46701.0)


def test_lowercase_constant_dropped_without_touching_fields():
    text = sanitize_msgdef(upstream_inspvax_msgdef())
    assert "gpssec=0" not in text and "int32 gpssec" in text and "uint16 timesince_posupdate" in text
    assert "uint8 INT8=1" in sanitize_msgdef("uint8 INT8=1\nstring name\n")


# --- a synthetic bag --------------------------------------------------------------------------

def _drive(tmp_path, d: FakeDrive, params=None, **kw):
    bag = write_bag(tmp_path / "drive.bag", d, **kw)
    return bag, bag_to_drive(bag, tmp_path / "out", params)


def test_bag_to_drive_values_and_clock(tmp_path):
    d = straight_drive(pc_error_s=0.35, latency_s=0.04)
    bag, out = _drive(tmp_path, d, time_reference=True)
    assert (out.n_truth, out.n_imu, out.n_frames) == (20, len(d.imu_gps_s), 5)
    assert out.clock.pc_offset_s == pytest.approx(0.35, abs=1e-6)
    # truth: SPAN table read back by the evaluation reader, heading included, h = MSL + undulation
    tr = read_truth(out.truth)
    assert np.array_equal(tr.time_s, d.truth_gps_s)
    assert np.max(np.abs(tr.lat_deg - d.lat_deg)) < 1e-11 and np.max(np.abs(tr.lon_deg - d.lon_deg)) < 1e-11
    assert np.max(np.abs(tr.height_m - d.h_ell_m)) < 1e-4
    assert np.allclose(tr.heading_rad, np.radians(33.5), atol=1e-9)
    # IMU: header stamps of a PC 0.35 s behind UTC come back as true GPS time
    imu = read_imu_csv(out.imu)
    assert np.max(np.abs(imu.time_s - d.imu_gps_s)) < 2e-6
    assert np.allclose(imu.accel_mps2, d.accel) and np.allclose(imu.gyro_radps, d.gyro)
    # LiDAR: PCD in the sensor frame, GPS stamps in the index
    idx = list(csv.DictReader(open(out.lidar_index)))
    assert np.max(np.abs(np.array([float(r["time_s"]) for r in idx]) - d.scan_gps_s)) < 2e-6
    c = read_pcd(out.out_dir / "lidar" / idx[2]["file"])
    assert np.array_equal(c.xyz_m, d.scans[2][0].astype(float)) and np.array_equal(c.intensity, d.scans[2][1])
    al = json.loads(out.alignment.read_text())
    assert al["inspvax"]["gpssec_unit"] == "ms" and al["inspvax"]["record_latency_s"] == pytest.approx(0.04, abs=1e-5)
    assert al["leap_s_at_truth_start"] == 18.0
    cfg = yaml.safe_load(out.config.read_text())
    assert cfg["data"]["tow_start"] == 46701.0 and cfg["data"]["tow_end"] == 46720.0
    assert cfg["data"]["truth"] == str(out.truth.resolve()) and cfg["data"]["obs"] is None


def test_without_time_reference_ros_time_is_utc(tmp_path):
    d = straight_drive(pc_error_s=0.0)
    _, out = _drive(tmp_path, d, time_reference=False)
    assert out.clock.source == "ros-utc"
    assert np.max(np.abs(read_imu_csv(out.imu).time_s - d.imu_gps_s)) < 2e-6


def test_seconds_in_inspvax_header_detected(tmp_path):
    d = straight_drive()
    _, out = _drive(tmp_path, d, gpssec_unit="s")
    assert np.array_equal(read_truth(out.truth).time_s, d.truth_gps_s)


def test_truth_span_cuts_imu_and_lidar(tmp_path):
    d = straight_drive(n_scans=5)
    d.scan_gps_s = d.truth_gps_s[0] + np.array([-30.0, -0.5, 5.0, 19.5, 40.0])  # the bag runs longer than the truth
    bag = write_bag(tmp_path / "long.bag", d)
    cut = bag_to_drive(bag, tmp_path / "cut", BagDriveParams(imu_topic=None))
    keep = bag_to_drive(bag, tmp_path / "all", BagDriveParams(imu_topic=None, span="bag"))
    assert (cut.n_frames, keep.n_frames) == (3, 5)
    assert yaml.safe_load(keep.config.read_text())["data"]["tow_start"] is None


def test_lidar_reader_opens_urbannav_like_bag(tmp_path):
    # rosbags' AnyReader refuses this bag (INSPVAX's lower-case constant); the LiDAR reader must not
    bag = write_bag(tmp_path / "u.bag", straight_drive(n_scans=3))
    clouds = list(read_bag_clouds(bag, "/velodyne_points"))
    assert len(clouds) == 3 and clouds[1].n == 200


def test_rinex_found_beside_the_bag(tmp_path):
    for name in ("COM3_1.obs", "hksc1180.19n", "hksc1180.19b"):
        (tmp_path / name).write_text("x")
    _, out = _drive(tmp_path, straight_drive(), BagDriveParams(imu_topic=None, lidar_topic=None))
    data = yaml.safe_load(out.config.read_text())["data"]
    assert data["obs"].endswith("COM3_1.obs")
    assert [p.rsplit("/", 1)[1] for p in data["nav"]] == ["hksc1180.19b", "hksc1180.19n"]  # not drive.bag


# --- bad input: one clear line naming the file and the topic ------------------------------------

def test_not_a_bag(tmp_path, capsys):
    junk = tmp_path / "notes.bag"
    junk.write_text("this is not a bag\n")
    with pytest.raises(InputError, match=r"notes\.bag: not a readable ROS1 bag"):
        open_bag(junk)
    assert main(["bag2drive", str(junk), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "notes.bag" in err[0] and "not a readable ROS1 bag" in err[0]
    assert not (tmp_path / "o").exists()


def test_topic_of_wrong_type(tmp_path, capsys):
    bag = write_bag(tmp_path / "a.bag", straight_drive())
    assert main(["bag2drive", str(bag), "--imu-topic", "/velodyne_points", "--out", str(tmp_path / "o")]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert f"{bag}: topic '/velodyne_points' holds sensor_msgs/msg/PointCloud2, not sensor_msgs/msg/Imu" in err
    assert not (tmp_path / "o").exists()  # checked before anything is written


def test_missing_topic(tmp_path, capsys):
    bag = write_bag(tmp_path / "a.bag", straight_drive(), truth_topic=None)
    with pytest.raises(InputError, match=r"a\.bag: no topic '/novatel_data/inspvax' in the bag \(topics: /imu/data \(sensor_msgs/msg/Imu\)"):
        bag_to_drive(bag, tmp_path / "o")
    assert main(["bag2drive", str(bag), "--out", str(tmp_path / "o")]) == 2
    (err,) = capsys.readouterr().err.strip().splitlines()
    assert "no topic '/novatel_data/inspvax'" in err


# --- logging ------------------------------------------------------------------------------------

def test_verbosity_levels(tmp_path, caplog):
    bag = write_bag(tmp_path / "a.bag", straight_drive())
    caplog.set_level(logging.DEBUG)
    assert main(["bag2drive", str(bag), "--out", str(tmp_path / "q")]) == 0
    assert not [r for r in caplog.records if r.name.startswith("fgnlos") and r.levelno < logging.WARNING]
    caplog.clear()
    assert main(["-v", "bag2drive", str(bag), "--out", str(tmp_path / "v")]) == 0
    info = [r.getMessage() for r in caplog.records if r.name == "fgnlos.io.bag_drive" and r.levelno == logging.INFO]
    assert any(m.startswith("truth: 20 INSPVAX records") for m in info) and any(m.startswith("imu: ") for m in info)
    assert not [r for r in caplog.records if r.name.startswith("fgnlos") and r.levelno == logging.DEBUG]
    caplog.clear()
    assert main(["-vv", "bag2drive", str(bag), "--out", str(tmp_path / "vv")]) == 0
    assert any(r.levelno == logging.DEBUG and r.name == "fgnlos.io.rosbag" for r in caplog.records)


# --- end to end on a slice of the real TST drive ------------------------------------------------

def _tst_slice(tst_dir, tow0=46701, tow1=46760) -> FakeDrive:
    a = np.loadtxt(tst_dir / "groundTruth_TST.csv", delimiter=",")
    a = a[(a[:, 1] >= tow0) & (a[:, 1] <= tow1)]
    t = week_tow_to_gps_s(a[:, 0], a[:, 1])
    e, n, _ = pymap3d.geodetic2enu(a[:, 2], a[:, 3], a[:, 4], a[0, 2], a[0, 3], a[0, 4])
    hd = np.degrees(np.arctan2(np.gradient(e), np.gradient(n))) % 360.0  # clockwise from north
    base = straight_drive(t0_gps_s=float(t[0]), n_s=len(t), imu_hz=20.0, n_scans=3, pc_error_s=0.35)
    base.truth_gps_s, base.lat_deg, base.lon_deg, base.h_ell_m, base.heading_deg = t, a[:, 2], a[:, 3], a[:, 4], hd
    return base


def test_real_slice_end_to_end_same_as_rinex_path(tmp_path, tst_dir, caplog):
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    d = _tst_slice(tst_dir)
    bag = write_bag(tmp_path / "tst.bag", d, time_reference=True)
    rc = main(["bag2drive", str(bag), "--rinex-obs", str(tst_dir / "COM3_190428_124409.obs"), "--rinex-nav",
               str(tst_dir / "hksc1180.19n"), str(tst_dir / "hksc1180.19b"), "--methods", "wls,fgo_window",
               "--out", str(tmp_path / "drive")])
    assert rc == 0
    drive_cfg = tmp_path / "drive" / "drive.yaml"
    tr = read_truth(yaml.safe_load(drive_cfg.read_text())["data"]["truth"])
    assert np.allclose(np.degrees(tr.heading_rad), d.heading_deg, atol=1e-7)
    # the pipeline end to end on the drive folder (with -v: INFO lines of each stage)
    caplog.set_level(logging.INFO)
    assert main(["-v", "run", str(drive_cfg), "--out", str(tmp_path / "run"), "-q"]) == 0
    msgs = [r.getMessage() for r in caplog.records if r.name.startswith("fgnlos.")]  # drives, run, pipeline
    for head in ("reading: COM3_190428_124409.obs", "orbits, corrections and WLS", "method wls:", "method fgo_window:"):
        assert any(m.startswith(head) for m in msgs), head
    got = json.loads((tmp_path / "run" / "metrics.json").read_text())
    # the same span through the shipped RINEX config (truth from groundTruth_TST.csv) gives the same errors
    ref = run_config(load_config("configs/urbannav_tst_20190428.yaml",
                                 ["data.tow_start=46701", "data.tow_end=46760", "methods=wls,fgo_window"]), None, progress=False).metrics
    assert got["epochs_truth"] == ref["epochs_truth"] == 60
    for m in ("wls", "fgo_window"):
        assert got["methods"][m]["epochs_solved"] == 60
        for k in ("h_mean_m", "h_rmse_m", "d3_rmse_m"):
            assert got["methods"][m][k] == pytest.approx(ref["methods"][m][k], abs=1e-3), (m, k)
    assert 2.0 < got["methods"]["wls"]["h_mean_m"] < 60.0  # a real urban-canyon error, not a zero


def test_ins_imu_reader_on_urbannav_like_bag(tmp_path):
    """fgnlos.io.bag_drive.read_imu_rosbag opens a bag holding INSPVAX and returns GPS time."""
    from fgnlos.errors import InputError
    from fgnlos.io.bag_drive import read_imu_rosbag

    d = straight_drive(pc_error_s=0.35)
    bag = write_bag(tmp_path / "d.bag", d)
    imu = read_imu_rosbag(bag, "/imu/data", time_offset_s=0.35)
    assert np.max(np.abs(imu.time_s - d.imu_gps_s)) < 2e-6
    assert np.allclose(imu.accel_mps2, d.accel)
    not_a_bag = tmp_path / "x.bag"
    not_a_bag.write_text("hello\n")
    with pytest.raises(InputError, match="not a readable ROS1 bag"):
        read_imu_rosbag(not_a_bag, "/imu/data")
    with pytest.raises(InputError, match="holds"):
        read_imu_rosbag(bag, "/novatel_data/inspvax")
