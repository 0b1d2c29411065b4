"""Open ROS1 bags (and ROS2 bag folders) without ROS, with every message type registered.

``rosbags`` reads both formats. Two things its high-level ``AnyReader`` does
not survive on real UrbanNav bags, hence this thin layer:

* custom types such as ``novatel_msgs/INSPVAX`` are registered from the bag's
  own connection records (a ROS1 bag stores each type's full definition
  text), falling back to the definitions shipped in
  ``fgnlos/io/msgdefs/<package>/<Type>.msg`` (from ros-drivers/novatel_span_driver,
  BSD) when a record carries none;
* that ``INSPVAX.msg`` declares a lower-case constant (``float64 gpssec=0``),
  which ROS's own parser accepts and rosbags' grammar rejects, so opening the
  whole bag fails. Constants are never on the wire, so lines declaring a
  constant with a non-upper-case name are dropped before parsing.

:func:`open_bag` returns a :class:`Bag`; :meth:`Bag.connection` checks a
topic's presence and type and raises one-line :class:`InputError` naming the
bag and the topic.
"""

from __future__ import annotations

import logging
import re
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

from fgnlos.errors import InputError

log = logging.getLogger(__name__)

MSGDEF_DIR = Path(__file__).resolve().parent / "msgdefs"
# `type name=value` where the name has a lower-case letter (rosbags accepts only upper-case constant names)
_LOWER_CONST = re.compile(r"^[ \t]*[A-Za-z_][\w/]*(\[\d*\])?[ \t]+\w*[a-z]\w*[ \t]*=.*$", re.M)


def shipped_types() -> dict:
    """rosbags type dict of every ``msgdefs/<pkg>/<Type>.msg`` shipped with fgnlos."""
    from rosbags.typesys import get_types_from_msg

    typs: dict = {}
    for f in sorted(MSGDEF_DIR.glob("*/*.msg")):
        typs.update(get_types_from_msg(sanitize_msgdef(f.read_text()), f"{f.parent.name}/msg/{f.stem}"))
    return typs


def sanitize_msgdef(text: str) -> str:
    """Drop constant declarations with lower-case names (not serialised; see module docstring)."""
    return _LOWER_CONST.sub("", text)


def ros1_typestore():
    """A ROS1 (noetic) typestore with the shipped custom types added (for writing bags, e.g. in tests)."""
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    ts.register(shipped_types())
    return ts


def _norm(msgtype: str) -> str:
    """'sensor_msgs/Imu' and 'sensor_msgs/msg/Imu' -> 'sensor_msgs/msg/Imu'."""
    parts = msgtype.split("/")
    return f"{parts[0]}/msg/{parts[-1]}" if len(parts) == 2 else msgtype


@dataclass
class Bag:
    """An open bag: ``connections`` (rosbags Connection records), typed deserialisation."""

    path: Path
    reader: object
    typestore: object
    is_ros2: bool

    @property
    def connections(self) -> list:
        return list(self.reader.connections)

    def topics(self) -> dict[str, str]:
        """topic -> message type (normalised 'pkg/msg/Type')."""
        return {c.topic: _norm(c.msgtype) for c in self.connections}

    def connection(self, topic: str, msgtype: str):
        """The connections of ``topic``; InputError if it is missing or not of type ``msgtype``."""
        conns = [c for c in self.connections if c.topic == topic]
        if not conns:
            have = ", ".join(f"{t} ({m})" for t, m in sorted(self.topics().items())) or "none"
            raise InputError(self.path, f"no topic '{topic}' in the bag (topics: {have})")
        got = _norm(conns[0].msgtype)
        if got != _norm(msgtype):
            raise InputError(self.path, f"topic '{topic}' holds {got}, not {_norm(msgtype)}")
        return conns

    def messages(self, topic: str, msgtype: str) -> Iterator[tuple[int, object]]:
        """(bag record time [ns, ROS time], deserialised message) of ``topic`` in record order."""
        conns = self.connection(topic, msgtype)
        for conn, t_ns, raw in self.reader.messages(connections=conns):
            yield t_ns, self.deserialize(raw, conn.msgtype)

    def raw_messages(self, topic: str, msgtype: str):
        conns = self.connection(topic, msgtype)
        return self.reader.messages(connections=conns)

    def deserialize(self, raw, msgtype: str):
        try:
            if self.is_ros2:
                return self.typestore.deserialize_cdr(raw, _norm(msgtype))
            return self.typestore.deserialize_ros1(raw, _norm(msgtype))
        except Exception as exc:  # a truncated record or a definition that does not match the bytes
            raise InputError(self.path, f"cannot decode a {_norm(msgtype)} message: {exc}") from None

    def close(self) -> None:
        self.reader.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def open_bag(path) -> Bag:
    """Open a ROS1 ``.bag`` file or a ROS2 bag folder; InputError (one line) when it is not one."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such bag file or folder")
    if path.is_dir():
        return _open_ros2(path)
    from rosbags.rosbag1 import Reader

    reader = Reader(path)
    try:
        reader.open()
    except Exception as exc:  # rosbags' ReaderError and friends: a text file, a truncated bag, ...
        raise InputError(path, f"not a readable ROS1 bag ({exc})") from None
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    typs = shipped_types()
    for c in reader.connections:
        text = getattr(c.msgdef, "data", "") or ""
        if not text.strip():
            continue
        try:
            typs.update(get_types_from_msg(sanitize_msgdef(text), _norm(c.msgtype)))
        except Exception as exc:  # keep the shipped/standard definition, say so
            log.warning("%s: cannot parse the bag's definition of %s (%s); using the built-in one", path, c.msgtype, exc)
    try:
        ts.register(typs)
    except Exception as exc:
        reader.close()
        raise InputError(path, f"conflicting message definitions in the bag: {exc}") from None
    log.debug("%s: %d connections, types registered from the bag: %s", path, len(reader.connections),
              ", ".join(sorted({_norm(c.msgtype) for c in reader.connections})))
    return Bag(path, reader, ts, is_ros2=False)


def _open_ros2(path: Path) -> Bag:
    from rosbags.highlevel import AnyReader
    from rosbags.typesys import Stores, get_typestore

    default = get_typestore(Stores.ROS2_HUMBLE)
    default.register(shipped_types())
    reader = AnyReader([path], default_typestore=default)
    try:
        reader.open()
    except Exception as exc:
        raise InputError(path, f"not a readable ROS2 bag folder ({exc})") from None
    return Bag(path, _AnyAdapter(reader), reader.typestore, is_ros2=True)


class _AnyAdapter:
    """AnyReader behind the same connections/messages/close surface as rosbag1.Reader."""

    def __init__(self, reader):
        self._r = reader

    @property
    def connections(self):
        return self._r.connections

    def messages(self, connections):
        return self._r.messages(connections=connections)

    def close(self):
        self._r.close()


# --------------------------------------------------------------------------- writing

UNDULATION_M = -2.9  # geoid minus ellipsoid written into INSPVAX (Hong Kong, EGM96 ~ -2.9 m); altitude = h_ell - undulation


def write_drive_bag(path, truth, imu, scan_times_gps_s, scans, *, truth_topic: str = "/novatel_data/inspvax",
                    imu_topic: str = "/imu/data", lidar_topic: str = "/velodyne_points") -> Path:
    """A ROS1 bag with UrbanNav's topics and types, in record-time order, written without ROS.

    ``truth``: an :class:`fgnlos.io.bag_drive.InspvaxTable` (-> novatel_msgs/INSPVAX,
    header week + milliseconds of week, azimuth = heading); ``imu``: ImuData
    (-> sensor_msgs/Imu, IMU frame as given); ``scans``: an iterable of (N,3)
    sensor-frame points, one per ``scan_times_gps_s`` (-> sensor_msgs/PointCloud2
    x y z intensity float32, streamed: one scan in memory at a time). ROS stamps
    are UTC (the recording PC trusted, no /time_reference).
    """
    import numpy as np
    from rosbags.rosbag1 import Writer

    from fgnlos.io.bag_time import UNIX_TO_GPS_EPOCH_S, leap_seconds_at_unix

    ts = ros1_typestore()
    path = Path(path)

    def stamp(g: float):
        """GPS seconds -> (sec, nanosec) of UTC, split before the large integer so nanoseconds stay exact."""
        whole = float(np.floor(g))
        leap = float(leap_seconds_at_unix(whole + UNIX_TO_GPS_EPOCH_S - 18.0))
        sec = int(whole + UNIX_TO_GPS_EPOCH_S - leap)
        ns = int(round((g - whole) * 1e9))
        if ns >= 1_000_000_000:
            sec, ns = sec + 1, ns - 1_000_000_000
        return sec, ns

    Time, Header = ts.types["builtin_interfaces/msg/Time"], ts.types["std_msgs/msg/Header"]
    with Writer(path) as w:
        md5 = ts.generate_msgdef("novatel_msgs/msg/INSPVAX")[1]
        from_def = (MSGDEF_DIR / "novatel_msgs" / "INSPVAX.msg").read_text() + "\n" + "=" * 80 + \
            "\nMSG: novatel_msgs/CommonHeader\n" + (MSGDEF_DIR / "novatel_msgs" / "CommonHeader.msg").read_text()
        c_ins = w.add_connection(truth_topic, "novatel_msgs/msg/INSPVAX", msgdef=from_def, md5sum=md5)
        c_imu = w.add_connection(imu_topic, "sensor_msgs/msg/Imu", typestore=ts)
        c_pc = w.add_connection(lidar_topic, "sensor_msgs/msg/PointCloud2", typestore=ts)
        INS, CH = ts.types["novatel_msgs/msg/INSPVAX"], ts.types["novatel_msgs/msg/CommonHeader"]
        IMU, V, Q = ts.types["sensor_msgs/msg/Imu"], ts.types["geometry_msgs/msg/Vector3"], ts.types["geometry_msgs/msg/Quaternion"]
        PC, PF = ts.types["sensor_msgs/msg/PointCloud2"], ts.types["sensor_msgs/msg/PointField"]
        fields = [PF("x", 0, 7, 1), PF("y", 4, 7, 1), PF("z", 8, 7, 1), PF("intensity", 12, 7, 1)]
        small = []  # (record ns, connection, raw) of truth and IMU, merged with the scans by time
        status = np.frombuffer(np.uint32(3).tobytes(), np.uint8).copy()
        for k, g in enumerate(np.asarray(truth.time_s, float)):
            week = int(g // 604800)
            ms = int(round((g - week * 604800) * 1000.0))
            v, r = truth.vel_neu_mps[k], truth.rph_deg[k]
            m = INS(CH(1465, 0, 0, 0, k, 0, 180, week, ms, 0, 0, 0), status, np.zeros(4, np.uint8),
                    float(truth.lat_deg[k]), float(truth.lon_deg[k]), float(truth.h_ell_m[k]) - UNDULATION_M, UNDULATION_M,
                    float(v[0]), float(v[1]), float(v[2]), float(r[0]), float(r[1]), float(r[2]), *([0.01] * 9),
                    np.zeros(4, np.uint8), 0)
            s, ns = stamp(g)
            small.append((s * 1_000_000_000 + ns, c_ins, ts.serialize_ros1(m, INS.__msgtype__)))
        z9 = np.zeros(9)
        for k, g in enumerate(np.asarray(imu.time_s, float)):
            s, ns = stamp(g)
            m = IMU(Header(k, Time(s, ns), "imu"), Q(0, 0, 0, 1), z9, V(*map(float, imu.gyro_radps[k])), z9,
                    V(*map(float, imu.accel_mps2[k])), z9)
            small.append((s * 1_000_000_000 + ns, c_imu, ts.serialize_ros1(m, IMU.__msgtype__)))
        small.sort(key=lambda x: x[0])
        j = 0
        for k, (g, pts) in enumerate(zip(np.asarray(scan_times_gps_s, float), scans)):
            s, ns = stamp(float(g))
            t_ns = s * 1_000_000_000 + ns
            while j < len(small) and small[j][0] <= t_ns:
                w.write(small[j][1], small[j][0], small[j][2])
                j += 1
            p = np.asarray(pts, np.float32).reshape(-1, 3)
            rec = np.zeros((len(p), 4), "<f4")
            rec[:, :3] = p
            data = np.frombuffer(rec.tobytes(), np.uint8)
            m = PC(Header(k, Time(s, ns), "velodyne"), 1, len(p), fields, False, 16, 16 * len(p), data, True)
            w.write(c_pc, t_ns, ts.serialize_ros1(m, PC.__msgtype__))
        for t_ns, c, raw in small[j:]:
            w.write(c, t_ns, raw)
    return path
