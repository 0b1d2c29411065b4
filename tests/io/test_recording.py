"""Readers of a recorded drive (fgnlos.io.recording): frames, IMU, heading, and their one-line errors."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import ConfigError, InputError
from fgnlos.io.recording import (HeadingTable, as_transform, heading_from_track, heading_source, open_frames,
                                 read_heading_csv, read_imu, write_heading_csv)

T0 = 2051 * 604800.0 + 46701.0


def _frames_dir(tmp_path, times, n_pts=50, missing=None):
    from fgnlos.lidar.pcd import write_pcd

    d = tmp_path / "lidar"
    d.mkdir()
    rng = np.random.default_rng(3)
    clouds = []
    lines = ["frame,time_s,gps_week,gps_tow_s,n_points,file,bag_index"]
    for i, t in enumerate(times):
        xyz = rng.normal(0, 20, (n_pts, 3)).astype(np.float32)
        name = f"{i:06d}.pcd"
        if i != missing:
            write_pcd(d / name, xyz, np.arange(n_pts, dtype=np.float32))
        clouds.append(xyz)
        lines.append(f"{i},{t:.6f},2051,{t - 2051 * 604800.0:.6f},{n_pts},{name},{i}")
    (d / "index.csv").write_text("\n".join(lines) + "\n")
    return d / "index.csv", clouds


def test_frames_from_folder_round_trip_points_and_nearest(tmp_path):
    idx, clouds = _frames_dir(tmp_path, T0 + np.arange(4.0))
    T = np.eye(4)
    T[2, 3] = 0.3
    fr = open_frames(idx, T.tolist(), gnss_span_s=(T0, T0 + 3))
    assert len(fr) == 4 and fr.time_s[2] == T0 + 2
    p = fr.points(2)
    assert p.dtype == np.float64 and p.shape == (50, 3)
    np.testing.assert_array_equal(p, clouds[2].astype(np.float64))  # float32 on disk: bit-exact
    assert fr.body_T_lidar[2, 3] == 0.3
    k, ok = fr.nearest([T0 + 0.9, T0 + 2.04, T0 + 10], 0.15)
    assert k.tolist() == [1, 2, 3] and ok.tolist() == [True, True, False]
    assert open_frames(idx.parent).time_s.tolist() == fr.time_s.tolist()  # the folder works too


def test_index_naming_a_missing_frame_is_one_line_with_its_line(tmp_path):
    idx, _ = _frames_dir(tmp_path, T0 + np.arange(4.0), missing=2)
    with pytest.raises(InputError) as e:
        open_frames(idx)
    assert e.value.line == 4 and "000002.pcd" in str(e.value) and str(idx) in str(e.value)


def test_frame_stamps_out_of_order(tmp_path):
    idx, _ = _frames_dir(tmp_path, T0 + np.array([0.0, 1.0, 0.5, 2.0]))
    with pytest.raises(InputError, match="out of order") as e:
        open_frames(idx)
    assert e.value.line == 4


def test_frame_stamps_far_outside_the_gnss_span(tmp_path):
    # 18 s (a leap-second mistake) past the last epoch is allowed with a 60 s margin; 8 h (local time) is not
    idx, _ = _frames_dir(tmp_path, T0 + np.array([0.0, 1.0, 2.0 + 18.0]))
    open_frames(idx, gnss_span_s=(T0, T0 + 2))
    with pytest.raises(InputError, match="outside the GNSS span") as e:
        open_frames(idx, gnss_span_s=(T0 + 8 * 3600, T0 + 8 * 3600 + 2))
    assert e.value.line == 2


def test_imu_rotated_into_body_frame_and_rate_checked(tmp_path):
    from fgnlos.ins.imu import ImuData, write_imu_csv

    t = T0 + np.arange(200) / 100.0
    acc = np.tile([1.0, 2.0, 9.8], (200, 1))
    gyr = np.tile([0.01, 0.02, 0.03], (200, 1))
    write_imu_csv(tmp_path / "imu.csv", ImuData(t, acc, gyr))
    # IMU x axis points left in the body frame (yaw +90 deg): body = Rz(90) imu
    T = np.eye(4)
    T[:3, :3] = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]
    imu = read_imu(tmp_path / "imu.csv", 100.0, T.tolist())
    np.testing.assert_allclose(imu.accel_mps2[0], [-2.0, 1.0, 9.8])
    np.testing.assert_allclose(imu.gyro_radps[5], [-0.02, 0.01, 0.03])
    assert np.array_equal(imu.time_s, t)  # %.17g: exact
    with pytest.raises(InputError, match="IMU rate is 100.0 Hz but the config says ins.imu_rate_hz = 200") as e:
        read_imu(tmp_path / "imu.csv", 200.0)
    assert "imu.csv" in str(e.value)


def test_transform_must_be_rigid():
    with pytest.raises(ConfigError, match="ins.body_T_imu"):
        as_transform(np.diag([2.0, 1, 1, 1]).tolist(), "ins.body_T_imu")
    with pytest.raises(ConfigError, match="4x4"):
        as_transform([[1, 0], [0, 1]], "lidar.body_T_lidar")


def test_heading_sources_truth_ins_track_and_missing(tmp_path):
    from fgnlos.io.bag_drive import InspvaxTable, write_span_table

    t = T0 + np.arange(5.0)
    hd = np.array([358.0, 359.5, 1.0, 2.0, 3.0])  # wraps through north
    lat = 22.3 + 1e-5 * np.arange(5)
    lon = np.full(5, 114.17)
    tab = InspvaxTable(t, t, lat, lon, np.full(5, 5.0), np.zeros((5, 3)),
                       np.column_stack([np.zeros(5), np.zeros(5), hd]), np.full(5, 3))
    write_span_table(tmp_path / "truth_span.txt", tab)
    tr = heading_source("truth", tmp_path / "truth_span.txt")
    # halfway between 359.5 and 1.0 deg is 0.25 deg, not 180.25 (unwrapped interpolation)
    assert np.degrees(tr.at(T0 + 1.5))[0] == pytest.approx(0.25, abs=1e-6)
    assert np.degrees(tr.at(T0 + 3))[0] == pytest.approx(2.0, abs=1e-7)
    with pytest.raises(InputError, match="no heading within"):
        tr.at(T0 + 30)
    # driving due north: the track heading is 0
    trk = heading_source("track", tmp_path / "truth_span.txt")
    h = np.degrees(trk.at(T0 + 2))[0]
    assert min(h, 360.0 - h) < 1e-3
    write_heading_csv(tmp_path / "heading.csv", t, np.radians(hd))
    ins = heading_source("ins", heading_file=tmp_path / "heading.csv")
    np.testing.assert_allclose(np.degrees(ins.heading_rad), hd % 360, atol=1e-12)
    assert heading_source("estimate") is None
    with pytest.raises(ConfigError, match="lidar.heading.*no INS heading table"):
        heading_source("ins", tmp_path / "truth_span.txt")
    (tmp_path / "gt.csv").write_text("".join(f"2051,{46701 + k},22.3,114.17,5.0\n" for k in range(5)))
    with pytest.raises(ConfigError, match="has no Heading column"):
        heading_source("truth", tmp_path / "gt.csv")
    with pytest.raises(ConfigError, match="unknown heading source"):
        heading_source("compass", tmp_path / "gt.csv")


def test_heading_csv_bad_line(tmp_path):
    (tmp_path / "h.csv").write_text("time_s,heading_deg\n1.0,10\n2.0,abc\n")
    with pytest.raises(InputError) as e:
        read_heading_csv(tmp_path / "h.csv")
    assert e.value.line == 3


def test_heading_table_corrected_exactly_at_the_frame_stamps():
    """lidar.heading_filter's corrected table: a frame's heading at its own stamp gets its epoch's correction,
    across north (359 deg + 2 deg = 1 deg); a frame nearest two epochs gets their mean correction."""
    tab = HeadingTable(np.arange(0.0, 10.0), np.radians(np.full(10, 359.0) + np.arange(10) * 0.1), "heading.csv")
    stamps = np.array([2.3, 5.7, 5.7, np.nan])
    corr = np.radians([2.0, -1.0, -0.5, 7.0])  # NaN stamp (an epoch without a frame): left out
    out = tab.corrected(stamps, corr)
    got = np.degrees(out.at([2.3, 5.7, 4.0, 9.0]))
    want = np.degrees(tab.at([2.3, 5.7, 4.0, 9.0])) + [2.0, -0.75, 2.0 - 2.75 * 1.7 / 3.4, -0.75]
    np.testing.assert_allclose(np.mod(got - want + 180, 360) - 180, 0.0, atol=1e-9)
    assert np.degrees(out.at(2.3))[0] < 5.0  # wrapped to [0, 360): 359.23 + 2 = 1.23 deg


def test_track_heading_east():
    t = T0 + np.arange(4.0)
    h = heading_from_track(t, np.full(4, 22.3), 114.17 + 1e-4 * np.arange(4))
    np.testing.assert_allclose(np.degrees(h.heading_rad), 90.0, atol=1e-3)
    assert isinstance(h, HeadingTable)


def test_bag_frames_and_empty_lidar_topic(tmp_path):
    from rosbags.rosbag1 import Writer

    from fgnlos.io.rosbag import ros1_typestore
    from tests.io.bagmaker import straight_drive, write_bag

    d = straight_drive(n_scans=4)
    bag = write_bag(tmp_path / "drive.bag", d)
    fr = open_frames(bag, topic="/velodyne_points", gnss_span_s=(d.truth_gps_s[0], d.truth_gps_s[-1]))
    np.testing.assert_allclose(fr.time_s, d.scan_gps_s, atol=2e-9)
    np.testing.assert_array_equal(fr.points(3), d.scans[3][0].astype(np.float64))
    np.testing.assert_array_equal(fr.points(1), d.scans[1][0].astype(np.float64))  # backwards: reopened
    ts = ros1_typestore()
    empty = tmp_path / "empty.bag"
    with Writer(empty) as w:
        w.add_connection("/velodyne_points", "sensor_msgs/msg/PointCloud2", typestore=ts)
    with pytest.raises(InputError, match="LiDAR topic '/velodyne_points' has no messages") as e:
        open_frames(empty)
    assert "empty.bag" in str(e.value)


def test_bag2drive_refuses_an_empty_lidar_topic_before_writing(tmp_path):
    from rosbags.rosbag1 import Writer

    from fgnlos.io.bag_drive import BagDriveParams, bag_to_drive
    from fgnlos.io.rosbag import ros1_typestore

    ts = ros1_typestore()
    bag = tmp_path / "b.bag"
    with Writer(bag) as w:
        w.add_connection("/velodyne_points", "sensor_msgs/msg/PointCloud2", typestore=ts)
    with pytest.raises(InputError, match="LiDAR topic '/velodyne_points' has no messages"):
        bag_to_drive(bag, tmp_path / "out", BagDriveParams(truth_topic=None, imu_topic=None))
    assert not (tmp_path / "out").exists()
