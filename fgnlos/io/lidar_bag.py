"""sensor_msgs/PointCloud2 frames from ROS1 bags and ROS2 bag folders via ``rosbags``.

``rosbags`` reads both formats without ROS; the PointCloud2 payload is then
turned into numpy through its field table (offset, datatype, count), so any
driver layout (Velodyne x y z intensity ring time, Ouster, padded) works.
Message stamps are ROS time (UNIX UTC); they are returned as GPS seconds
since the GPS epoch using the leap-second table of ``fgnlos.gnss.gpstime``.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterator
from pathlib import Path

import numpy as np

from fgnlos.errors import InputError
from fgnlos.gnss.gpstime import leap_seconds_at_utc

from fgnlos.lidar.pcd import PointCloud

# sensor_msgs/PointField datatype constants -> numpy base types
_POINTFIELD = {1: "i1", 2: "u1", 3: "i2", 4: "u2", 5: "i4", 6: "u4", 7: "f4", 8: "f8"}
_UNIX_TO_GPS_EPOCH_S = 315964800.0  # 1980-01-06 minus 1970-01-01, without leap seconds


def ros_stamp_to_gps_s(sec: int, nanosec: int) -> float:
    """ROS header stamp (UNIX UTC) -> GPS seconds since the GPS epoch."""
    t_utc = _dt.datetime(1970, 1, 1) + _dt.timedelta(seconds=int(sec))
    return float(sec) - _UNIX_TO_GPS_EPOCH_S + leap_seconds_at_utc(t_utc) + nanosec * 1e-9


def pointcloud2_to_cloud(msg, path=None) -> PointCloud:
    """A deserialised sensor_msgs/PointCloud2 -> PointCloud (sensor frame, GPS stamp)."""
    endian = ">" if msg.is_bigendian else "<"
    names, formats, offsets = [], [], []
    for f in msg.fields:
        base = _POINTFIELD.get(int(f.datatype))
        if base is None:
            raise InputError(path, f"PointCloud2 field '{f.name}' has unknown datatype {f.datatype}")
        names.append(f.name)
        formats.append((endian + base, (int(f.count),)) if f.count > 1 else endian + base)
        offsets.append(int(f.offset))
    for c in ("x", "y", "z"):
        if c not in names:
            raise InputError(path, f"PointCloud2 has no '{c}' field (fields: {' '.join(names)})")
    try:
        dt = np.dtype({"names": names, "formats": formats, "offsets": offsets,
                       "itemsize": int(msg.point_step)})
    except ValueError as exc:
        raise InputError(path, f"PointCloud2 field layout does not fit point_step {msg.point_step}: {exc}") from None
    h, w = int(msg.height), int(msg.width)
    buf = np.asarray(msg.data, dtype=np.uint8)
    if buf.size < h * int(msg.row_step) or int(msg.row_step) < w * int(msg.point_step):
        raise InputError(path, f"PointCloud2 data has {buf.size} bytes for {h}x{w} points "
                         f"(point_step {msg.point_step}, row_step {msg.row_step})")
    # Rows may be padded (row_step > width*point_step): view row by row.
    rows = buf[: h * int(msg.row_step)].reshape(h, int(msg.row_step))[:, : w * int(msg.point_step)]
    arr = np.ascontiguousarray(rows).view(dt).reshape(-1)
    xyz = np.stack([arr["x"], arr["y"], arr["z"]], axis=1).astype(np.float64)
    fields = {nm: np.array(arr[nm]) for nm in names}
    inten = fields.get("intensity")
    stamp = ros_stamp_to_gps_s(msg.header.stamp.sec, msg.header.stamp.nanosec)
    return PointCloud(xyz, None if inten is None else inten.astype(np.float32), stamp, fields=fields)


def read_bag_clouds(path, topic: str = "/velodyne_points", start: int = 0,
                    stop: int | None = None) -> Iterator[PointCloud]:
    """Yield the PointCloud2 messages of ``topic`` (indices start..stop-1) of a ROS1 bag or ROS2 folder.

    Raises InputError when the bag cannot be opened, or has no such topic
    (the message lists the PointCloud2 topics it has).
    """
    # fgnlos.io.rosbag instead of rosbags' AnyReader: AnyReader refuses a whole bag when one
    # connection's definition does not parse (UrbanNav's novatel_msgs/INSPVAX does not), even
    # though the PointCloud2 topic itself is fine.
    from fgnlos.io.rosbag import open_bag

    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such bag file or folder")
    try:
        bag = open_bag(path)
    except InputError as exc:
        raise InputError(path, f"cannot open as a ROS1/ROS2 bag: {exc.message}") from None
    try:
        topics = bag.topics()
        if topic not in topics:
            clouds = sorted(t for t, m in topics.items() if m.endswith("PointCloud2"))
            raise InputError(path, f"no topic '{topic}' (PointCloud2 topics: {', '.join(clouds) or 'none'})")
        if not topics[topic].endswith("PointCloud2"):
            raise InputError(path, f"topic '{topic}' holds {topics[topic]}, not sensor_msgs/PointCloud2")
        for i, (conn, _t, raw) in enumerate(bag.raw_messages(topic, topics[topic])):
            if i < start:
                continue
            if stop is not None and i >= stop:
                break
            yield pointcloud2_to_cloud(bag.deserialize(raw, conn.msgtype), path)
    finally:
        bag.close()
