"""Readers of a recorded drive's aids: LiDAR frames, IMU, heading (the layout ``bag2drive`` writes).

A drive folder (``fgnlos bag2drive`` or ``fgnlos record``) holds, beside the
RINEX files::

    lidar/NNNNNN.pcd  + lidar/index.csv   frames in the sensor frame, GPS stamps
    imu.csv                               IMU samples in the IMU's own frame
    truth_span.txt                        SPAN-style truth table with heading
    heading.csv                           INS heading per time (``fgnlos record``)
    building_heights.csv / building_footprints.geojson   the city's buildings

and a ``drive.yaml`` whose ``lidar:`` / ``ins:`` sections name them
(:data:`DRIVE_KEYS`). Public surface:

* :func:`open_frames` -> :class:`FrameProvider` (``time_s``, ``points(i)``,
  ``body_T_lidar``) from ``lidar/index.csv`` or a bag and topic;
* :func:`read_imu` -> :class:`fgnlos.ins.imu.ImuData` rotated into the body
  frame by ``body_T_imu``, rate checked;
* :func:`heading_source` -> :class:`HeadingTable` (``at(t_s)``) for
  ``lidar.heading: truth|ins|track``; ``estimate`` is made by the run from
  its own positions (:func:`heading_from_track`);
* :func:`facades_per_epoch`: perception (Algorithms 1-2) on the frame
  nearest each GNSS epoch, optionally in worker processes.

Every bad input raises one-line :class:`InputError` / :class:`ConfigError`
naming the file and line or the key.
"""

from __future__ import annotations

import csv
import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError, InputError

log = logging.getLogger(__name__)

# drive.yaml keys the readers take (section -> key -> meaning)
DRIVE_KEYS = {
    "lidar": {
        "frames": "lidar/index.csv of a drive folder, or a ROS bag (then lidar.topic)",
        "topic": "PointCloud2 topic when lidar.frames is a bag (default /velodyne_points)",
        "body_T_lidar": "4x4 extrinsic (list of rows) or an extrinsic YAML path (key body_T_LiDAR)",
        "heading": "heading of each frame: estimate | ins | truth | track",
        "heading_file": "INS heading table (heading.csv) for lidar.heading: ins",
        "height_list": "building height list (CSV lat,lon,height_m or GeoJSON footprints)",
    },
    "ins": {
        "imu": "imu.csv (time_s GPS, ax..az m/s^2, wx..wz rad/s in the IMU frame)",
        "imu_rate_hz": "expected IMU rate, checked against the file",
        "body_T_imu": "4x4 rotation of IMU-frame samples into the body frame (x forward, y left, z up)",
    },
}
HEADING_SOURCES = ("estimate", "ins", "truth", "track")
INDEX_COLUMNS = ("frame", "time_s", "gps_week", "gps_tow_s", "n_points", "file", "bag_index")
FRAME_MARGIN_S = 60.0  # a frame farther than this outside the GNSS span is a clock error, not a spare frame


# --------------------------------------------------------------------------- matrices

def as_transform(value, key: str, base_dir: Path | None = None) -> np.ndarray:
    """A 4x4 rigid transform from a config value: nested list, flat 16 numbers, or an extrinsic YAML path."""
    if value is None:
        return np.eye(4)
    if isinstance(value, (str, Path)):
        from fgnlos.lidar.extrinsics import load_extrinsic

        p = Path(value)
        if not p.is_absolute() and base_dir is not None:
            p = base_dir / p
        if not p.exists():
            raise InputError(p, f"extrinsic file does not exist (config key '{key}')")
        m = np.asarray(load_extrinsic(p), float)
    else:
        try:
            m = np.asarray(value, float)
        except (TypeError, ValueError):
            raise ConfigError(key, f"expected a 4x4 matrix (list of 4 rows), got {value!r}") from None
        if m.shape == (16,):
            m = m.reshape(4, 4)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise ConfigError(key, f"expected a finite 4x4 matrix, got shape {m.shape}")
    R = m[:3, :3]
    if not (np.allclose(R @ R.T, np.eye(3), atol=1e-6) and abs(np.linalg.det(R) - 1.0) < 1e-6
            and np.allclose(m[3], [0, 0, 0, 1])):
        raise ConfigError(key, "is not a rigid transform (rotation block not orthonormal with det +1, or last row not 0 0 0 1)")
    return m


# --------------------------------------------------------------------------- LiDAR frames

@dataclass
class FrameProvider:
    """LiDAR frames of a drive: GPS stamps, points by index (sensor frame, float64 metres), extrinsic."""

    time_s: np.ndarray  # (n,) GPS seconds, strictly increasing
    body_T_lidar: np.ndarray  # 4x4: sensor-frame points -> body frame
    source: str
    _load: object = field(default=None, repr=False)

    def __len__(self) -> int:
        return len(self.time_s)

    def points(self, i: int) -> np.ndarray:
        """(N,3) float64 points of frame ``i`` in the sensor frame [m]."""
        if not 0 <= int(i) < len(self.time_s):
            raise IndexError(f"frame {i} of {len(self.time_s)}")
        return self._load(int(i))

    def nearest(self, epoch_time_s, max_age_s: float) -> tuple[np.ndarray, np.ndarray]:
        """(index of the frame nearest each epoch, whether it lies within ``max_age_s``)."""
        from fgnlos.lidar.workers import nearest_frames

        return nearest_frames(self.time_s, epoch_time_s, max_age_s)


def _check_times(t: np.ndarray, where, lines, gnss_span_s, margin_s: float) -> None:
    d = np.diff(t)
    if np.any(d <= 0):
        j = int(np.flatnonzero(d <= 0)[0]) + 1
        raise InputError(where, f"frame stamps out of order: {t[j]:.6f} s after {t[j - 1]:.6f} s (stamps must increase)",
                         lines[j] if lines is not None else None)
    if gnss_span_s is not None and len(t):
        g0, g1 = float(gnss_span_s[0]), float(gnss_span_s[1])
        out = (t < g0 - margin_s) | (t > g1 + margin_s)
        if out.any():
            j = int(np.flatnonzero(out)[0])
            off = t[j] - g0 if t[j] < g0 else t[j] - g1
            raise InputError(where, f"frame stamp {t[j]:.3f} s lies {off:+.1f} s outside the GNSS span "
                             f"{g0:.3f}..{g1:.3f} s (more than {margin_s:g} s: a clock or leap-second error?)",
                             lines[j] if lines is not None else None)


def read_frame_index(index_csv, gnss_span_s=None, margin_s: float = FRAME_MARGIN_S):
    """(GPS times, PCD paths) of ``lidar/index.csv``; every named file must exist, stamps increase."""
    p = Path(index_csv)
    if not p.exists():
        raise InputError(p, "LiDAR frame index does not exist (config key 'lidar.frames')")
    times, files, lines = [], [], []
    with open(p, newline="") as fh:
        rd = csv.reader(fh)
        header = next(rd, None)
        if header is None:
            raise InputError(p, "empty frame index (expected a header 'frame,time_s,...,file')", 1)
        cols = [c.strip() for c in header]
        for need in ("time_s", "file"):
            if need not in cols:
                raise InputError(p, f"frame index header lacks column '{need}' (has {','.join(cols)})", 1)
        it, ifile = cols.index("time_s"), cols.index("file")
        for ln, row in enumerate(rd, start=2):
            if not row or not "".join(row).strip():
                continue
            try:
                t = float(row[it])
                name = row[ifile].strip()
            except (ValueError, IndexError):
                raise InputError(p, f"malformed frame index line {','.join(row)[:60]!r}", ln) from None
            if not np.isfinite(t) or not name:
                raise InputError(p, f"frame index line without a finite time and a file: {','.join(row)[:60]!r}", ln)
            f = (p.parent / name) if not Path(name).is_absolute() else Path(name)
            if not f.exists():
                raise InputError(p, f"names frame file '{name}', which does not exist in {p.parent}", ln)
            times.append(t)
            files.append(f)
            lines.append(ln)
    if not times:
        raise InputError(p, "frame index lists no frame")
    t = np.array(times, float)
    _check_times(t, p, lines, gnss_span_s, margin_s)
    return t, files


def open_frames(frames, body_T_lidar=None, topic: str = "/velodyne_points", gnss_span_s=None,
                margin_s: float = FRAME_MARGIN_S, time_reference_topic: str | None = "/time_reference") -> FrameProvider:
    """Frames from a drive folder's ``lidar/index.csv`` (or its folder), or from a ROS bag and ``topic``.

    ``gnss_span_s``: (first, last) GNSS epoch [GPS s]; a frame more than
    ``margin_s`` outside it is an error (a clock error, not a spare frame).
    """
    p = Path(frames)
    T = as_transform(body_T_lidar, "lidar.body_T_lidar")
    if p.is_dir() and (p / "index.csv").exists():
        p = p / "index.csv"
    if p.suffix.lower() == ".csv" or p.name == "index.csv":
        t, files = read_frame_index(p, gnss_span_s, margin_s)
        return FrameProvider(t, T, str(p), _PcdFrames(files))
    return _bag_frames(p, topic, T, gnss_span_s, margin_s, time_reference_topic)


class _PcdFrames:
    """Frame i -> its PCD file's points (picklable, for worker processes)."""

    def __init__(self, files):
        self.files = list(files)

    def __call__(self, i: int) -> np.ndarray:
        from fgnlos.lidar.pcd import read_pcd

        return read_pcd(self.files[i]).xyz_m


class _BagScans:
    """Sequential access to a bag's PointCloud2 messages; a backwards jump reopens the bag."""

    def __init__(self, path: Path, topic: str):
        self.path, self.topic = path, topic
        self._bag = self._it = None
        self._next = 0

    def _reopen(self):
        from fgnlos.io.rosbag import open_bag

        if self._bag is not None:
            self._bag.close()
        self._bag = open_bag(self.path)
        self._it = iter(self._bag.raw_messages(self.topic, "sensor_msgs/msg/PointCloud2"))
        self._next = 0

    def __call__(self, i: int) -> np.ndarray:
        from fgnlos.io.lidar_bag import pointcloud2_to_cloud

        if self._bag is None or i < self._next:
            self._reopen()
        while True:
            conn, _t, raw = next(self._it)
            k = self._next
            self._next += 1
            if k == i:
                return pointcloud2_to_cloud(self._bag.deserialize(raw, conn.msgtype), self.path).xyz_m

    def __getstate__(self):  # picklable for worker processes: the open reader stays behind
        return {"path": self.path, "topic": self.topic}

    def __setstate__(self, s):
        self.__init__(s["path"], s["topic"])


def _bag_frames(p: Path, topic: str, T, gnss_span_s, margin_s, time_reference_topic) -> FrameProvider:
    from fgnlos.io.bag_drive import CLOUD, read_clock
    from fgnlos.io.rosbag import open_bag

    with open_bag(p) as bag:
        bag.connection(topic, CLOUD)
        clock = read_clock(bag, time_reference_topic)
        stamps = []
        for conn, _t, raw in bag.raw_messages(topic, CLOUD):
            h = bag.deserialize(raw, conn.msgtype).header.stamp
            stamps.append(float(h.sec) + 1e-9 * float(h.nanosec))
    if not stamps:
        raise InputError(p, f"LiDAR topic '{topic}' has no messages")
    t = np.asarray(clock.to_gps_s(np.array(stamps)), float)
    _check_times(t, f"{p}:{topic}", None, gnss_span_s, margin_s)
    return FrameProvider(t, T, f"{p}:{topic}", _BagScans(p, topic))


# --------------------------------------------------------------------------- perception over frames


def facades_per_epoch(frames: FrameProvider, epoch_time_s, heading: HeadingTable, prior_ecef_m, params=None,
                      height_list=None, max_age_s: float = 0.15, workers: int = 1, progress: bool = False) -> list:
    """Facades (antenna ENU) per GNSS epoch from the frame nearest it (None: no frame within ``max_age_s``).

    Algorithms 1-2 (:func:`fgnlos.lidar.perception.detect_facades`) on frame
    ``k`` with the heading at the frame's own stamp and Algorithm 2's height
    lookup at ``prior_ecef_m[epoch]`` (the previous fix, as the paper).
    ``workers`` > 1 runs the frames in that many processes (frames are
    independent; results come back in epoch order).
    """
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad

    k, ok = frames.nearest(epoch_time_s, max_age_s)
    hd = heading.at(frames.time_s[k[ok]]) if ok.any() else np.zeros(0)
    jobs = []
    for j, e in enumerate(np.flatnonzero(ok)):
        la, lo, h = ecef_to_geodetic_rad(np.asarray(prior_ecef_m[e], float))
        jobs.append((int(k[e]), float(hd[j]), (float(np.degrees(la)), float(np.degrees(lo)), float(h))))
    from fgnlos.lidar.workers import perceive_frames

    res = perceive_frames(frames.points, frames.body_T_lidar, jobs, params, height_list, workers, progress)
    out: list = [None] * len(ok)
    for e, f in zip(np.flatnonzero(ok), res):
        out[int(e)] = f
    return out


# --------------------------------------------------------------------------- IMU

def read_imu(path, rate_hz: float | None = None, body_T_imu=None):
    """imu.csv -> ImuData in the body frame: accel and gyro rotated by ``body_T_imu[:3, :3]``.

    The translation of ``body_T_imu`` is not applied to the samples (the IMU
    is the INS body point; the antenna lever arm is ``ins.imu_T_antenna``).
    A median rate off ``rate_hz`` by more than 5 % is an InputError naming the file.
    """
    from fgnlos.ins.imu import ImuData, read_imu_csv

    imu = read_imu_csv(path, rate_hz)
    R = as_transform(body_T_imu, "ins.body_T_imu")[:3, :3]
    if np.allclose(R, np.eye(3), atol=0.0):
        return imu
    return ImuData(imu.time_s, imu.accel_mps2 @ R.T, imu.gyro_radps @ R.T, imu.source)


# --------------------------------------------------------------------------- heading

@dataclass
class HeadingTable:
    """Heading over time [rad, clockwise from north], interpolated on the unwrapped angle."""

    time_s: np.ndarray
    heading_rad: np.ndarray
    source: str
    max_gap_s: float = 1.5  # an instant farther than this from every record has no heading

    def at(self, t_s) -> np.ndarray:
        """Heading at ``t_s`` [rad, clockwise from north, in [0, 2pi)]; InputError outside the table."""
        t = np.atleast_1d(np.asarray(t_s, float))
        k = np.clip(np.searchsorted(self.time_s, t), 0, len(self.time_s) - 1)
        k0 = np.clip(k - 1, 0, len(self.time_s) - 1)
        gap = np.minimum(np.abs(self.time_s[k] - t), np.abs(self.time_s[k0] - t))
        if np.any(gap > self.max_gap_s):
            j = int(np.flatnonzero(gap > self.max_gap_s)[0])
            raise InputError(self.source, f"no heading within {self.max_gap_s:g} s of GPS time {t[j]:.3f} s "
                             f"(table spans {self.time_s[0]:.3f}..{self.time_s[-1]:.3f} s)")
        h = np.interp(t, self.time_s, np.unwrap(self.heading_rad))
        return np.mod(h, 2.0 * np.pi)

    def corrected(self, at_s, correction_rad) -> HeadingTable:
        """This heading plus ``correction_rad`` [rad] given at the instants ``at_s`` [GPS s]
        (e.g. ``lidar.heading_filter``'s per-epoch correction at each epoch's frame stamp): exact at
        those instants, the correction interpolated between them (held beyond the ends) at the
        table's own records. Non-finite corrections are left out; a repeated instant takes the mean."""
        at = np.asarray(at_s, float)
        c = np.asarray(correction_rad, float)
        ok = np.isfinite(at) & np.isfinite(c)
        if not ok.any():
            return self
        at, inv = np.unique(at[ok], return_inverse=True)
        c = np.bincount(inv, c[ok]) / np.bincount(inv)  # a frame nearest two epochs: the mean correction
        t = np.union1d(self.time_s, at)
        h = self.at(t) + np.interp(t, at, c)
        return HeadingTable(t, np.mod(h, 2.0 * np.pi), f"{self.source} (lidar.heading_filter)", self.max_gap_s)


def read_heading_csv(path) -> HeadingTable:
    """``heading.csv``: columns ``time_s`` (GPS s) and ``heading_deg`` (clockwise from north)."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "heading table does not exist (config key 'lidar.heading_file')")
    with open(p, newline="") as fh:
        rd = csv.reader(fh)
        cols = [c.strip() for c in next(rd, [])]
        for need in ("time_s", "heading_deg"):
            if need not in cols:
                raise InputError(p, f"heading table header lacks column '{need}' (has {','.join(cols) or 'nothing'})", 1)
        it, ih = cols.index("time_s"), cols.index("heading_deg")
        rows = []
        for ln, row in enumerate(rd, start=2):
            if not row:
                continue
            try:
                rows.append((float(row[it]), float(row[ih])))
            except (ValueError, IndexError):
                raise InputError(p, f"malformed heading line {','.join(row)[:60]!r}", ln) from None
            if not all(np.isfinite(rows[-1])):
                raise InputError(p, "non-finite time or heading", ln)
            if len(rows) > 1 and rows[-1][0] <= rows[-2][0]:
                raise InputError(p, f"heading times must increase ({rows[-1][0]:.3f} after {rows[-2][0]:.3f} s)", ln)
    if len(rows) < 1:
        raise InputError(p, "heading table has no rows")
    a = np.array(rows, float)
    return HeadingTable(a[:, 0], np.radians(a[:, 1]), str(p))


def write_heading_csv(path, time_s, heading_rad) -> None:
    """Write what :func:`read_heading_csv` reads (GPS time, heading clockwise from north in degrees)."""
    from fgnlos.gnss.gpstime import gps_s_to_week_tow

    week, tow = gps_s_to_week_tow(np.asarray(time_s, float))
    with open(path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["time_s", "gps_week", "gps_tow_s", "heading_deg"])
        for t, wk, tw, h in zip(time_s, week, tow, np.degrees(np.mod(heading_rad, 2 * np.pi))):
            w.writerow([repr(float(t)), int(wk), f"{tw:.6f}", repr(float(h))])


def heading_from_track(time_s, lat_deg, lon_deg, source: str = "track") -> HeadingTable:
    """Heading of travel from positions (central differences in a local ENU frame).

    Standstills (< 0.2 m between neighbours) keep the previous heading."""
    import pymap3d

    t = np.asarray(time_s, float)
    if len(t) < 2:
        raise InputError(source, "a track heading needs at least two positions")
    e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, 0.0, float(lat_deg[0]), float(lon_deg[0]), 0.0)
    de = np.gradient(np.asarray(e, float))
    dn = np.gradient(np.asarray(n, float))
    h = np.arctan2(de, dn)
    moving = np.hypot(de, dn) > 0.2
    if not moving.any():
        raise InputError(source, "the track never moves: no heading can be derived from it")
    first = int(np.argmax(moving))
    h[:first] = h[first]
    for k in range(first + 1, len(h)):
        if not moving[k]:
            h[k] = h[k - 1]
    return HeadingTable(t, np.mod(h, 2 * np.pi), source)


def heading_source(kind: str, truth_path=None, heading_file=None) -> HeadingTable | None:
    """The heading table for ``lidar.heading = kind``; None for 'estimate' (the run's own track).

    'truth' needs ``data.truth`` to be a SPAN-style table with a Heading column,
    'ins' a heading table (``lidar.heading_file``), 'track' any truth file with
    positions. A source the drive does not have is a ConfigError naming the key.
    """
    if kind not in HEADING_SOURCES:
        raise ConfigError("lidar.heading", f"unknown heading source {kind!r} (choose from {', '.join(HEADING_SOURCES)})")
    if kind == "estimate":
        return None
    if kind == "ins":
        if not heading_file:
            raise ConfigError("lidar.heading", "is 'ins' but the drive has no INS heading table (set lidar.heading_file)")
        return read_heading_csv(heading_file)
    if not truth_path:
        raise ConfigError("lidar.heading", f"is '{kind}' but the drive has no truth file (data.truth)")
    from fgnlos.evaluation.truth import read_truth

    tr = read_truth(truth_path)
    if kind == "track":
        return heading_from_track(tr.time_s, tr.lat_deg, tr.lon_deg, f"{truth_path} (track)")
    hd = getattr(tr, "heading_rad", None)
    if hd is None or not np.any(np.isfinite(hd)):
        raise ConfigError("lidar.heading", f"is 'truth' but the truth file {truth_path} has no Heading column "
                                           "(use 'track' to derive it from the positions)")
    ok = np.isfinite(hd)
    order = np.argsort(tr.time_s[ok], kind="stable")
    return HeadingTable(tr.time_s[ok][order], np.mod(hd[ok][order], 2 * np.pi), str(truth_path))


__all__ = ["FrameProvider", "HeadingTable", "open_frames", "facades_per_epoch", "read_frame_index", "read_imu", "read_heading_csv",
           "write_heading_csv", "heading_source", "heading_from_track", "as_transform", "DRIVE_KEYS", "HEADING_SOURCES"]
