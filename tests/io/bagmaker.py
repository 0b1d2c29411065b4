"""Write small UrbanNav-like ROS1 bags with rosbags (no ROS) for the bag tests.

The INSPVAX connection carries the upstream definition text of
novatel_span_driver (with its lower-case constant ``float64 gpssec=0``), as a
real UrbanNav bag would, so the tests exercise registration from the bag's
own records.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgnlos.io.bag_time import gps_to_unix_s
from fgnlos.io.rosbag import MSGDEF_DIR, ros1_typestore

UNDULATION_M = -2.9  # geoid - ellipsoid near Hong Kong [m]; INSPVAX altitude is MSL


@dataclass
class FakeDrive:
    """What goes into the bag: true GPS times and values."""

    truth_gps_s: np.ndarray
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_ell_m: np.ndarray
    heading_deg: np.ndarray  # clockwise from north, [0, 360)
    imu_gps_s: np.ndarray
    accel: np.ndarray
    gyro: np.ndarray
    scan_gps_s: np.ndarray
    scans: list
    pc_error_s: float  # the recording PC's clock is behind UTC by this [s]
    inspvax_latency_s: float


def straight_drive(t0_gps_s: float = 2051 * 604800.0 + 46701.0, n_s: int = 20, imu_hz: float = 100.0, n_scans: int = 5,
                   pc_error_s: float = 0.0, latency_s: float = 0.04) -> FakeDrive:
    """A car driving north-east at 5 m/s near TST, IMU and small wall scans."""
    t = t0_gps_s + np.arange(n_s, dtype=float)
    lat = 22.3 + 3e-5 * np.arange(n_s)
    lon = 114.17 + 2e-5 * np.arange(n_s)
    h = 3.0 + 0.01 * np.arange(n_s)
    hd = np.full(n_s, 33.5)
    ti = t[0] + np.arange(int((n_s - 1) * imu_hz)) / imu_hz
    rng = np.random.default_rng(0)
    acc = rng.normal(0, 0.1, (len(ti), 3)) + [0, 0, 9.79]
    gyr = rng.normal(0, 0.01, (len(ti), 3))
    ts = t[0] + 0.5 + np.arange(n_scans) * 0.1
    scans = []
    for k in range(n_scans):
        u = np.linspace(-10, 10, 200)
        wall = np.stack([u, np.full_like(u, 7.0 + 0.01 * k), np.linspace(-1, 5, 200)], 1)
        scans.append((wall.astype(np.float32), np.linspace(0, 100, 200).astype(np.float32)))
    return FakeDrive(t, lat, lon, h, hd, ti, acc, gyr, ts, scans, pc_error_s, latency_s)


def _time(ts, unix_s: float):
    sec = int(np.floor(unix_s))
    return ts.types["builtin_interfaces/msg/Time"](sec, int(round((unix_s - sec) * 1e9)))


def _header(ts, unix_s: float, frame: str = "map", seq: int = 0):
    return ts.types["std_msgs/msg/Header"](seq, _time(ts, unix_s), frame)


def upstream_inspvax_msgdef() -> str:
    """INSPVAX definition text as ROS1 stores it (dependencies appended)."""
    main = (MSGDEF_DIR / "novatel_msgs" / "INSPVAX.msg").read_text()
    dep = (MSGDEF_DIR / "novatel_msgs" / "CommonHeader.msg").read_text()
    return f"{main}\n{'=' * 80}\nMSG: novatel_msgs/CommonHeader\n{dep}"


def write_bag(path, d: FakeDrive, *, truth_topic="/novatel_data/inspvax", imu_topic="/imu/data",
              lidar_topic="/velodyne_points", time_reference: bool = False, gpssec_unit: str = "ms") -> Path:
    """Write ``d`` as a ROS1 bag; ROS times are the PC clock (true UTC - pc_error_s)."""
    from rosbags.rosbag1 import Writer

    ts = ros1_typestore()
    path = Path(path)
    to_ros = lambda g: float(gps_to_unix_s(g)) - d.pc_error_s  # noqa: E731
    ns = lambda ros_s: int(round(ros_s * 1e9))  # noqa: E731
    with Writer(path) as w:
        msgs = []
        if truth_topic:
            md5 = ts.generate_msgdef("novatel_msgs/msg/INSPVAX")[1]
            c = w.add_connection(truth_topic, "novatel_msgs/msg/INSPVAX", msgdef=upstream_inspvax_msgdef(), md5sum=md5)
            M, H = ts.types["novatel_msgs/msg/INSPVAX"], ts.types["novatel_msgs/msg/CommonHeader"]
            for k, g in enumerate(d.truth_gps_s):
                week = int(g // 604800)
                tow = g - week * 604800
                gpssec = int(round(tow * 1000)) if gpssec_unit == "ms" else int(round(tow))
                status = np.frombuffer(np.uint32(3).tobytes(), np.uint8).copy()
                m = M(H(1465, 0, 0, 0, k, 0, 180, week, gpssec, 0, 0, 0), status, np.zeros(4, np.uint8),
                      d.lat_deg[k], d.lon_deg[k], d.h_ell_m[k] - UNDULATION_M, UNDULATION_M,
                      5.0, 3.0, 0.0, 0.5, -0.2, d.heading_deg[k], *([0.01] * 9), np.zeros(4, np.uint8), 0)
                msgs.append((c, ns(to_ros(g + d.inspvax_latency_s)), ts.serialize_ros1(m, M.__msgtype__)))
        if imu_topic:
            c = w.add_connection(imu_topic, "sensor_msgs/msg/Imu", typestore=ts)
            M = ts.types["sensor_msgs/msg/Imu"]
            V, Q = ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
            z9 = np.zeros(9)
            for k, g in enumerate(d.imu_gps_s):
                m = M(_header(ts, to_ros(g), "imu", k), Q(0, 0, 0, 1), z9, V(*d.gyro[k]), z9, V(*d.accel[k]), z9)
                msgs.append((c, ns(to_ros(g) + 0.002), ts.serialize_ros1(m, M.__msgtype__)))
        if lidar_topic:
            c = w.add_connection(lidar_topic, "sensor_msgs/msg/PointCloud2", typestore=ts)
            M, F = ts.types["sensor_msgs/msg/PointCloud2"], ts.types["sensor_msgs/msg/PointField"]
            fields = [F("x", 0, 7, 1), F("y", 4, 7, 1), F("z", 8, 7, 1), F("intensity", 16, 7, 1), F("ring", 20, 4, 1)]
            for k, g in enumerate(d.scan_gps_s):
                xyz, inten = d.scans[k]
                rec = np.zeros(len(xyz), np.dtype({"names": ["x", "y", "z", "intensity", "ring"],
                                                   "formats": ["<f4"] * 4 + ["<u2"], "offsets": [0, 4, 8, 16, 20], "itemsize": 32}))
                rec["x"], rec["y"], rec["z"], rec["intensity"] = xyz[:, 0], xyz[:, 1], xyz[:, 2], inten
                data = np.frombuffer(rec.tobytes(), np.uint8)
                m = M(_header(ts, to_ros(g), "velodyne", k), 1, len(xyz), fields, False, 32, 32 * len(xyz), data, True)
                msgs.append((c, ns(to_ros(g) + 0.05), ts.serialize_ros1(m, M.__msgtype__)))
        if time_reference:
            c = w.add_connection("/time_reference", "sensor_msgs/msg/TimeReference", typestore=ts)
            M = ts.types["sensor_msgs/msg/TimeReference"]
            for k, g in enumerate(d.truth_gps_s):
                utc = float(gps_to_unix_s(g))
                m = M(_header(ts, utc - d.pc_error_s, "gps", k), _time(ts, utc), "nmea")
                msgs.append((c, ns(utc - d.pc_error_s), ts.serialize_ros1(m, M.__msgtype__)))
        for c, t, raw in sorted(msgs, key=lambda x: x[1]):
            w.write(c, t, raw)
    return path
