"""PCD, extrinsic YAML and ROS bag input, good and bad."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.io.lidar_bag import read_bag_clouds, ros_stamp_to_gps_s
from fgnlos.lidar.extrinsics import load_extrinsic
from fgnlos.lidar.pcd import read_pcd, write_pcd


def test_real_frames_headers_honoured(lidar_dir):
    full = read_pcd(lidar_dir / "2.pcd")
    crop = read_pcd(lidar_dir / "2_pillar_car.pcd")
    assert full.n == 64672 and crop.n == 958
    assert full.xyz_m[0] == pytest.approx([4.3059993, 9.884244, -1.7713289], abs=1e-6)
    assert full.intensity[:2].tolist() == [0.0, 2.0]
    # Binary crop: 'intensity _ x y z _' with 12- and 4-byte padding; its points
    # are points of 2.pcd (sensor frame, viewpoint not applied).
    assert set(crop.fields) == {"intensity", "x", "y", "z"}
    assert crop.xyz_m[0] == pytest.approx([0.1016958, 7.3750806, -1.7476394], abs=1e-6)
    from scipy.spatial import cKDTree

    d, _ = cKDTree(full.xyz_m).query(crop.xyz_m)
    assert d.max() < 1e-6
    # Its VIEWPOINT quaternion (0.707107, -0.707107, 0, 0) is -90 deg about x.
    np.testing.assert_allclose(crop.viewpoint_T[:3, :3], [[1, 0, 0], [0, 0, 1], [0, -1, 0]], atol=1e-6)


@pytest.mark.parametrize("kind", ["ascii", "binary", "binary_compressed"])
def test_pcd_round_trip(tmp_path, kind):
    rng = np.random.default_rng(0)
    xyz = rng.normal(0, 20, (500, 3)).astype(np.float32)
    inten = rng.integers(0, 255, 500).astype(np.float32)
    p = tmp_path / f"a_{kind}.pcd"
    write_pcd(p, xyz, inten, data=kind, viewpoint=(1, 2, 3, 1, 0, 0, 0))
    c = read_pcd(p)
    np.testing.assert_allclose(c.xyz_m, xyz, rtol=1e-6, atol=1e-5)
    np.testing.assert_array_equal(c.intensity, inten)
    assert c.viewpoint_T[:3, 3].tolist() == [1.0, 2.0, 3.0]


def _header(fields="x y z", size="4 4 4", type_="F F F", count="1 1 1", points=2, data="ascii"):
    return (f"VERSION 0.7\nFIELDS {fields}\nSIZE {size}\nTYPE {type_}\nCOUNT {count}\n"
            f"WIDTH {points}\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS {points}\nDATA {data}\n")


def test_pcd_header_lies_about_point_count(tmp_path):
    p = tmp_path / "lie.pcd"
    p.write_text(_header(points=3) + "1 2 3\n4 5 6\n")
    with pytest.raises(InputError, match=r"lie\.pcd:10: header says POINTS 3 .* 2 rows"):
        read_pcd(p)
    b = tmp_path / "lie_bin.pcd"
    b.write_bytes(_header(points=3, data="binary").encode() + np.zeros(6, "<f4").tobytes())
    with pytest.raises(InputError, match=r"lie_bin\.pcd:9: header says POINTS 3 \(36 bytes.* 24 data bytes"):
        read_pcd(b)


def test_pcd_unknown_field_type_and_other_errors(tmp_path):
    p = tmp_path / "t.pcd"
    p.write_text(_header(type_="F F X") + "1 2 3\n4 5 6\n")
    with pytest.raises(InputError, match=r"t\.pcd:4: field 'z': unknown type X4"):
        read_pcd(p)
    p.write_text(_header(size="4 4 3") + "1 2 3\n4 5 6\n")
    with pytest.raises(InputError, match="unknown type F3"):
        read_pcd(p)
    p.write_text(_header(fields="x y w") + "1 2 3\n4 5 6\n")
    with pytest.raises(InputError, match="no 'z' field"):
        read_pcd(p)
    p.write_text(_header() + "1 2 3\n4 five 6\n")
    with pytest.raises(InputError, match=r"t\.pcd:12: malformed ASCII point data"):
        read_pcd(p)
    p.write_text(_header(data="zip") + "1 2 3\n")
    with pytest.raises(InputError, match="unknown DATA kind 'zip'"):
        read_pcd(p)
    p.write_text("VERSION 0.7\nFIELDS x y z\n")
    with pytest.raises(InputError, match="no DATA line"):
        read_pcd(p)
    with pytest.raises(InputError, match="cannot read"):
        read_pcd(tmp_path / "missing.pcd")


def test_pcd_nan_points_are_read(tmp_path):
    p = tmp_path / "nan.pcd"
    p.write_text(_header(points=3) + "1 2 3\nnan nan nan\n4 inf 6\n")
    c = read_pcd(p)
    assert c.n == 3 and np.isfinite(c.xyz_m).all(axis=1).tolist() == [True, False, False]


def test_extrinsic_urbannav(tst_dir):
    T = load_extrinsic(tst_dir / "extrinsic.yaml")
    np.testing.assert_allclose(T[:3, :3], [[0, -1, 0], [1, 0, 0], [0, 0, 1]], atol=1e-7)
    assert T[2, 3] == pytest.approx(-0.28)
    T_cam = load_extrinsic(tst_dir / "extrinsic.yaml", "body_T_cam")
    assert T_cam[1, 3] == pytest.approx(0.17171139776467173, abs=1e-9)


def test_extrinsic_errors(tmp_path):
    good = "%YAML:1.0\nbody_T_LiDAR: !!opencv-matrix\n   rows: 4\n   cols: 4\n   dt: d\n   data: [{}]\n"
    p = tmp_path / "e.yaml"
    p.write_text(good.format(", ".join(["1", "0", "0", "0"] * 3 + ["0", "0", "0", "1"])))
    with pytest.raises(InputError, match="not a rigid transform"):
        load_extrinsic(p)
    p.write_text(good.format("1, 0, 0"))
    with pytest.raises(InputError, match="'body_T_LiDAR': data has 3 values for 4x4"):
        load_extrinsic(p)
    p.write_text(good.format(", ".join(["1", "0", "0", "0", "0", "1", "0", "0", "0", "0", "1", "0", "0", "0", "0", "1"])))
    assert load_extrinsic(p)[0, 0] == 1.0
    with pytest.raises(InputError, match="no entry 'body_T_IMU' \\(entries: body_T_LiDAR\\)"):
        load_extrinsic(p, "body_T_IMU")
    p.write_text("%YAML:1.0\nbody_T_LiDAR: [1, 2\n")
    with pytest.raises(InputError, match=r"e\.yaml:\d+: not valid YAML"):
        load_extrinsic(p)


def _pc2(ts, xyz, stamp_s=1556426650, ros1=True):
    PC2, PF = ts.types["sensor_msgs/msg/PointCloud2"], ts.types["sensor_msgs/msg/PointField"]
    Header, Time = ts.types["std_msgs/msg/Header"], ts.types["builtin_interfaces/msg/Time"]
    n = len(xyz)
    # Velodyne-like layout with 4 bytes of padding and a ring field.
    dt = np.dtype({"names": ["x", "y", "z", "intensity", "ring"], "formats": ["<f4"] * 4 + ["<u2"],
                   "offsets": [0, 4, 8, 16, 20], "itemsize": 24})
    arr = np.zeros(n, dt)
    arr["x"], arr["y"], arr["z"] = xyz.T
    arr["intensity"] = np.arange(n)
    fields = [PF(name=nm, offset=o, datatype=7, count=1) for nm, o in zip("xyz", (0, 4, 8))]
    fields += [PF(name="intensity", offset=16, datatype=7, count=1), PF(name="ring", offset=20, datatype=4, count=1)]
    hdr = Header(seq=0, stamp=Time(sec=stamp_s, nanosec=500_000_000), frame_id="velodyne") if ros1 else \
        Header(stamp=Time(sec=stamp_s, nanosec=500_000_000), frame_id="velodyne")
    return PC2(header=hdr, height=1, width=n, fields=fields, is_bigendian=False, point_step=24,
               row_step=24 * n, data=np.frombuffer(arr.tobytes(), np.uint8), is_dense=True)


def test_ros1_and_ros2_bags(tmp_path):
    from rosbags.rosbag1 import Writer as Writer1
    from rosbags.rosbag2 import Writer as Writer2
    from rosbags.typesys import Stores, get_typestore

    xyz = np.random.default_rng(1).normal(0, 10, (300, 3)).astype(np.float32)
    ts1 = get_typestore(Stores.ROS1_NOETIC)
    with Writer1(tmp_path / "a.bag") as w:
        c = w.add_connection("/velodyne_points", "sensor_msgs/msg/PointCloud2", typestore=ts1)
        for k in range(3):
            msg = _pc2(ts1, xyz + k, 1556426650 + k)
            w.write(c, (1556426650 + k) * 10**9, ts1.serialize_ros1(msg, "sensor_msgs/msg/PointCloud2"))
    ts2 = get_typestore(Stores.ROS2_HUMBLE)
    with Writer2(tmp_path / "b", version=8) as w:
        c = w.add_connection("/velodyne_points", "sensor_msgs/msg/PointCloud2", typestore=ts2)
        w.write(c, 1556426650 * 10**9, ts2.serialize_cdr(_pc2(ts2, xyz, ros1=False), "sensor_msgs/msg/PointCloud2"))
    clouds = list(read_bag_clouds(tmp_path / "a.bag", "/velodyne_points", start=1))
    assert len(clouds) == 2
    np.testing.assert_allclose(clouds[0].xyz_m, xyz + 1, atol=1e-5)
    assert clouds[0].fields["ring"].dtype == np.uint16
    # 2019-04-28 04:44:11.5 UTC = GPS 1240461869.5 s (18 leap seconds).
    assert clouds[0].stamp_s == pytest.approx(1240461869.5, abs=1e-6)
    (c2,) = read_bag_clouds(tmp_path / "b")
    np.testing.assert_allclose(c2.intensity, np.arange(300))
    with pytest.raises(InputError, match=r"a\.bag: no topic '/points' \(PointCloud2 topics: /velodyne_points\)"):
        list(read_bag_clouds(tmp_path / "a.bag", "/points"))
    with pytest.raises(InputError, match="no such bag"):
        list(read_bag_clouds(tmp_path / "none.bag"))
    (tmp_path / "junk.bag").write_bytes(b"not a bag")
    with pytest.raises(InputError, match="cannot open as a ROS1/ROS2 bag"):
        list(read_bag_clouds(tmp_path / "junk.bag"))


def test_ros_stamp_leap_seconds():
    # 2016-12-31 23:59:59 UTC had 17 leap seconds, 2017-01-01 00:00:00 has 18.
    assert ros_stamp_to_gps_s(1483228799, 0) - (1483228799 - 315964800) == 17
    assert ros_stamp_to_gps_s(1483228800, 0) - (1483228800 - 315964800) == 18
