"""``fgnlos bag2drive BAG --out DRIVE``: a drive folder from a ROS bag, without ROS.

Reads (topics are options; UrbanNav-HK names by default):

==========================  ==============================  ==========================================
topic                       type                            becomes
==========================  ==============================  ==========================================
``/novatel_data/inspvax``   novatel_msgs/INSPVAX            ``truth_span.txt`` (SPAN table with heading)
``/imu/data``               sensor_msgs/Imu                 ``imu.csv`` (:func:`fgnlos.ins.imu.read_imu_csv`)
``/velodyne_points``        sensor_msgs/PointCloud2         ``lidar/NNNNNN.pcd`` + ``lidar/index.csv``
``/time_reference``         sensor_msgs/TimeReference       the PC clock correction (when present)
==========================  ==============================  ==========================================

plus GNSS raw from RINEX given with ``--rinex-obs/--rinex-nav`` or found
beside the bag, referenced from ``drive.yaml`` (a ``kind: rinex`` config for
``fgnlos run``). Its ``lidar:`` and ``ins:`` sections name the aids
(:data:`fgnlos.io.recording.DRIVE_KEYS`): the frames, the INS heading for
``lidar.heading: ins`` (a ``heading.csv`` beside the bag, else the INSPVAX
azimuth written as ``heading.csv``: on UrbanNav the SPAN unit is the INS),
``imu.csv`` and its measured rate, and, when found beside the bag, the
UrbanNav-style ``extrinsic.yaml`` (``body_T_LiDAR``, ``body_T_imu``,
``imu_T_antenna``) and a building height list (``building_heights.csv`` or
``building_footprints.geojson``). ``time_alignment.json`` records how bag time became GPS
time (:mod:`fgnlos.io.bag_time`) and the spans of every stream.

UrbanNav's 2019/2020 bags (and their RINEX) run longer than the truth:
with ``--span truth`` (default) LiDAR, IMU and the config's
``data.tow_start/tow_end`` are cut to the truth span (plus ``--margin-s``).

INSPVAX fields (NovAtel SPAN manual, INSPVAX log): time = header week +
header milliseconds of week; ``altitude`` is height above mean sea level,
so the ellipsoidal height is ``altitude + undulation``; ``azimuth`` is the
heading, clockwise from north [deg]; velocities are north, east, up.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import re
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError, InputError
from fgnlos.gnss.gpstime import gps_s_to_week_tow

from .bag_time import BagClock, clock_from_time_reference, gps_to_unix_s, leap_seconds_at_unix
from .rosbag import Bag, open_bag

log = logging.getLogger(__name__)

INSPVAX = "novatel_msgs/msg/INSPVAX"
IMU = "sensor_msgs/msg/Imu"
CLOUD = "sensor_msgs/msg/PointCloud2"
TIMEREF = "sensor_msgs/msg/TimeReference"
# RINEX 2/3 short names (.19o, .19n, .19b ...) and long names (..._MO.rnx, ..._MN.rnx)
_OBS_NAME = re.compile(r"(\.obs|\.\d\d[oO]|_MO\.rnx)$")
_NAV_NAME = re.compile(r"(\.nav|\.\d\d[nNbBgGlLpPqQ]|_[A-Z]N\.rnx)$")


@dataclass
class BagDriveParams:
    """What :func:`bag_to_drive` reads. A topic set to None is not read."""

    truth_topic: str | None = "/novatel_data/inspvax"
    imu_topic: str | None = "/imu/data"
    lidar_topic: str | None = "/velodyne_points"
    time_reference_topic: str | None = "/time_reference"  # used when the bag has it
    truth_file: str | None = None  # an external truth file (csv/span) instead of truth_topic
    rinex_obs: str | None = None
    rinex_nav: tuple[str, ...] = ()
    lidar_every: int = 1  # keep every N-th scan
    span: str = "truth"  # 'truth': cut streams and config to the truth span; 'bag': keep all
    margin_s: float = 1.0
    systems: tuple[str, ...] = ("G", "C")
    methods: tuple[str, ...] = ("wls", "fgo_snapshot", "fgo_window")


@dataclass
class InspvaxTable:
    """SPAN solutions from INSPVAX messages (GPS time, geodetic, ENU velocity, attitude)."""

    time_s: np.ndarray  # GPS seconds (from the message's own week + ms)
    record_gps_s: np.ndarray  # bag record time converted with the BagClock [GPS s]
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    h_ell_m: np.ndarray  # altitude (MSL) + undulation
    vel_neu_mps: np.ndarray  # (n,3) north, east, up
    rph_deg: np.ndarray  # (n,3) roll, pitch, heading (clockwise from north)
    ins_status: np.ndarray  # NovAtel INS status enum (3 = INS_SOLUTION_GOOD)
    gpssec_unit: str = "ms"


@dataclass
class BagDrive:
    """Paths and counts of a written drive folder."""

    out_dir: Path
    config: Path
    alignment: Path
    truth: Path | None = None
    imu: Path | None = None
    lidar_index: Path | None = None
    n_truth: int = 0
    n_imu: int = 0
    n_frames: int = 0
    clock: BagClock = field(default_factory=BagClock)
    span_gps_s: tuple[float, float] | None = None


def _ros_s(stamp) -> float:
    return float(stamp.sec) + 1e-9 * float(stamp.nanosec)


def read_clock(bag: Bag, topic: str | None) -> BagClock:
    """The bag's BagClock: from ``topic`` (TimeReference) when the bag has it, else ROS time = UTC."""
    if topic is None or topic not in bag.topics():
        log.info("clock: no %s in %s, ROS time taken as UTC (leap seconds from the table)", topic, bag.path.name)
        return BagClock()
    st, ref = [], []
    for _t, m in bag.messages(topic, TIMEREF):
        st.append(_ros_s(m.header.stamp))
        ref.append(_ros_s(m.time_ref))
    clock = clock_from_time_reference(st, ref, topic)
    log.info("clock: %s, PC offset %+.4f s (MAD %.4f s, %d references)", clock.source, clock.pc_offset_s, clock.spread_s, clock.n_references)
    return clock


def read_inspvax(bag: Bag, topic: str, clock: BagClock) -> InspvaxTable:
    """Every INSPVAX message of ``topic`` (record order), with GPS times checked against the bag clock."""
    rows, rec = [], []
    for t_ns, m in bag.messages(topic, INSPVAX):
        st = np.frombuffer(bytes(bytearray(np.asarray(m.status, np.uint8))), "<u4")[0] if len(m.status) == 4 else 0
        rows.append((m.header.week, m.header.gpssec, m.latitude, m.longitude, m.altitude + m.undulation,
                     m.velx, m.vely, m.velz, m.roll, m.pitch, m.azimuth, st))
        rec.append(t_ns * 1e-9)
    if not rows:
        raise InputError(bag.path, f"topic '{topic}' has no messages")
    a = np.array(rows, float)
    keep = a[:, 0] > 0  # week 0: the receiver had no time yet
    if not keep.any():
        raise InputError(bag.path, f"topic '{topic}': no INSPVAX message carries a GPS week")
    a, rec_gps = a[keep], clock.to_gps_s(np.array(rec)[keep])
    # NovAtel's header carries milliseconds of week; accept seconds if that is what agrees with the bag clock
    t_ms = a[:, 0] * 604800.0 + a[:, 1] * 1e-3
    t_s = a[:, 0] * 604800.0 + a[:, 1]
    d_ms, d_s = np.median(np.abs(rec_gps - t_ms)), np.median(np.abs(rec_gps - t_s))
    unit, t = ("ms", t_ms) if d_ms <= d_s else ("s", t_s)
    lag = float(np.median(rec_gps - t))
    if abs(lag) > 60.0:
        log.warning("%s: INSPVAX times differ from the bag record times by %.1f s (PC clock or leap seconds?)", bag.path, lag)
    log.info("truth: %d INSPVAX records from %s (gpssec in %s, record latency %.3f s)", len(t), topic, unit, lag)
    order = np.argsort(t, kind="stable")
    a, t, rec_gps = a[order], t[order], rec_gps[order]
    return InspvaxTable(t, rec_gps, a[:, 2], a[:, 3], a[:, 4], a[:, 5:8], a[:, 8:11], a[:, 11].astype(int), unit)


def _dms(v: np.ndarray) -> list[str]:
    """Degrees -> 'D M S.SSSSSSSS' strings as SPAN tables print them (sign on the degrees, '-0' kept)."""
    out = []
    for x in np.asarray(v, float):
        a = abs(x)
        d = int(a)
        m = int((a - d) * 60.0)
        s = (a - d - m / 60.0) * 3600.0
        out.append(f"{'-' if x < 0 else ''}{d:d} {m:02d} {s:011.8f}")
    return out


def write_span_table(path, tab: InspvaxTable) -> None:
    """Write a SPAN-style table that :func:`fgnlos.evaluation.truth.read_truth` reads (format 'span')."""
    week, tow = gps_s_to_week_tow(tab.time_s)
    utc = gps_to_unix_s(tab.time_s)
    lat, lon = _dms(tab.lat_deg), _dms(tab.lon_deg)
    lines = ["UTCTime Week GPSTime Latitude Longitude H-Ell VelN VelE VelU Roll Pitch Heading InsStatus",
             "(sec) (weeks) (sec) (+/-D M S) (+/-D M S) (m) (m/s) (m/s) (m/s) (deg) (deg) (deg) (enum)"]
    for k in range(len(tab.time_s)):
        v, r = tab.vel_neu_mps[k], tab.rph_deg[k]
        lines.append(f"{utc[k]:.3f} {int(week[k])} {tow[k]:.3f} {lat[k]} {lon[k]} {tab.h_ell_m[k]:.4f} "
                     f"{v[0]:.4f} {v[1]:.4f} {v[2]:.4f} {r[0]:.8f} {r[1]:.8f} {r[2]:.8f} {tab.ins_status[k]}")
    Path(path).write_text("\n".join(lines) + "\n")


def read_imu(bag: Bag, topic: str, clock: BagClock, span=None):
    """sensor_msgs/Imu of ``topic`` -> ImuData (header stamps through ``clock``), sorted, repeats dropped."""
    from fgnlos.ins.imu import ImuData

    t, v = [], []
    for _t, m in bag.messages(topic, IMU):
        a, w = m.linear_acceleration, m.angular_velocity
        t.append(_ros_s(m.header.stamp))
        v.append((a.x, a.y, a.z, w.x, w.y, w.z))
    if not t:
        raise InputError(bag.path, f"topic '{topic}' has no messages")
    tg = clock.to_gps_s(np.array(t))
    v = np.array(v, float)
    order = np.argsort(tg, kind="stable")
    tg, v = tg[order], v[order]
    new = np.concatenate([[True], np.diff(tg) > 0])
    if (~new).any():
        log.warning("%s: %d IMU messages of %s repeat a stamp; dropped", bag.path, int((~new).sum()), topic)
    tg, v = tg[new], v[new]
    if span is not None:
        keep = (tg >= span[0]) & (tg <= span[1])
        tg, v = tg[keep], v[keep]
    log.info("imu: %d samples from %s (%.1f Hz)", len(tg), topic, 1.0 / np.median(np.diff(tg)) if len(tg) > 1 else float("nan"))
    return ImuData(tg, v[:, :3], v[:, 3:], f"{bag.path}:{topic}")


def read_imu_rosbag(path, topic: str, rate_hz: float | None = None, time_offset_s: float = 0.0):
    """Read ``sensor_msgs/Imu`` messages of ``topic`` from a ROS1 bag / ROS2 folder.

    The bag is opened with :func:`open_bag` (one-line errors,
    UrbanNav's custom message definitions registered) and header stamps go to
    GPS time through :class:`BagClock`: the recording PC's
    clock plus ``time_offset_s`` is taken as UTC, and GPS - UTC comes from the
    leap-second table. Orientation fields are ignored.
    """
    from fgnlos.ins.imu import check_imu

    p = Path(path)
    with open_bag(p) as bag:
        imu = read_imu(bag, topic, BagClock(pc_offset_s=float(time_offset_s), source="bag clock + time_offset_s as UTC"))
    check_imu(imu, rate_hz, path=str(p))
    return imu


def write_lidar(bag: Bag, topic: str, clock: BagClock, out_dir: Path, every: int = 1, span=None) -> tuple[Path, int]:
    """PointCloud2 scans of ``topic`` -> ``out_dir/NNNNNN.pcd`` (sensor frame) + ``index.csv`` (GPS stamps)."""
    from fgnlos.io.lidar_bag import pointcloud2_to_cloud
    from fgnlos.lidar.pcd import write_pcd

    from fgnlos.progress import progress_bar

    out_dir.mkdir(parents=True, exist_ok=True)
    rows = []
    total = sum(int(getattr(c, "msgcount", 0) or 0) for c in bag.connection(topic, CLOUD)) or None
    bar = progress_bar(bag.raw_messages(topic, CLOUD), total=total, desc=f"scans {topic}", unit="scan", delay=2.0, leave=False)
    for i, (_conn, _t, raw) in enumerate(bar):
        if i % every:
            continue
        msg = bag.deserialize(raw, CLOUD)
        t = float(clock.to_gps_s(_ros_s(msg.header.stamp)))
        if span is not None and not (span[0] <= t <= span[1]):
            continue
        cloud = pointcloud2_to_cloud(msg, bag.path)
        name = f"{len(rows):06d}.pcd"
        write_pcd(out_dir / name, cloud.xyz_m, cloud.intensity)
        week, tow = gps_s_to_week_tow(t)
        rows.append((len(rows), f"{t:.6f}", week, f"{tow:.6f}", cloud.n, name, i))
    index = out_dir / "index.csv"
    with open(index, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["frame", "time_s", "gps_week", "gps_tow_s", "n_points", "file", "bag_index"])
        w.writerows(rows)
    log.info("lidar: %d scans from %s written to %s", len(rows), topic, out_dir)
    return index, len(rows)


def find_rinex_beside(bag_path: Path) -> tuple[Path | None, list[Path]]:
    """(obs, nav files) in the bag's folder, or (None, []) when there are none."""
    folder = bag_path if bag_path.is_dir() else bag_path.parent
    files = sorted(p for p in folder.iterdir() if p.is_file())
    obs = [p for p in files if _OBS_NAME.search(p.name)]
    nav = [p for p in files if _NAV_NAME.search(p.name)]
    if len(obs) > 1:
        raise ConfigError("--rinex-obs", f"{len(obs)} RINEX observation files beside {bag_path} ({', '.join(p.name for p in obs)}): pick one")
    return (obs[0] if obs else None), nav


def aids_beside(bag_path: Path) -> dict:
    """Extrinsics and a building height list found beside the bag (``aids`` of :func:`_write_config`)."""
    from fgnlos.lidar.extrinsics import read_opencv_yaml

    folder = bag_path if bag_path.is_dir() else bag_path.parent
    out: dict = {}
    ext = folder / "extrinsic.yaml"
    if ext.exists():
        entries = read_opencv_yaml(ext)
        for key, name in (("body_T_LiDAR", "body_T_lidar"), ("body_T_imu", "body_T_imu"), ("imu_T_antenna", "imu_T_antenna")):
            if key in entries:
                out[name] = [[float(v) for v in row] for row in np.asarray(entries[key], float)]
    if (folder / "heading.csv").exists():  # the vehicle's INS heading, logged apart from the SPAN truth
        out["heading_file"] = str((folder / "heading.csv").resolve())
    for name in ("building_heights.csv", "building_footprints.geojson"):
        if (folder / name).exists():
            out["height_list"] = str((folder / name).resolve())
            break
    return out


def _write_config(path: Path, name: str, obs, nav, truth, span, p: BagDriveParams, aids: dict | None = None) -> None:
    import yaml

    tow0 = tow1 = None
    if span is not None:
        (w0, t0), (w1, t1) = gps_s_to_week_tow(span[0]), gps_s_to_week_tow(span[1])
        if w0 == w1:
            tow0, tow1 = round(float(t0), 3), round(float(t1), 3)
        else:
            log.warning("the truth span crosses a GPS week: data.tow_start/tow_end left unset")
    cfg = {
        "dataset": name,
        "kind": "rinex",
        "data": {"obs": None if obs is None else str(Path(obs).resolve()),
                 "nav": [str(Path(n).resolve()) for n in nav],
                 "truth": None if truth is None else str(Path(truth).resolve()),
                 "truth_format": "auto", "truth_tolerance_s": 0.1, "tow_start": tow0, "tow_end": tow1},
        "gnss": {"systems": list(p.systems)},
        "methods": list(p.methods),
    }
    a = aids or {}
    lidar = {k: a[k] for k in ("frames", "body_T_lidar", "heading", "heading_file", "height_list") if a.get(k) is not None}
    ins = {k: a[k] for k in ("imu", "imu_rate_hz", "body_T_imu", "imu_T_antenna") if a.get(k) is not None}
    if lidar:
        cfg["lidar"] = lidar
    if ins:
        cfg["ins"] = ins
    head = (f"# Drive written by 'fgnlos bag2drive' from {name}; run with: fgnlos run {path}\n"
            "# LiDAR scans: lidar/index.csv (PCD, sensor frame); IMU: imu.csv; clock: time_alignment.json\n")
    path.write_text(head + yaml.safe_dump(cfg, sort_keys=False, default_flow_style=None))


def bag_to_drive(bag_path, out_dir, params: BagDriveParams | None = None) -> BagDrive:
    """Turn ``bag_path`` into the drive folder ``out_dir`` (see module docstring)."""
    p = params or BagDriveParams()
    if p.span not in ("truth", "bag"):
        raise ConfigError("--span", f"must be 'truth' or 'bag', got {p.span!r}")
    if int(p.lidar_every) < 1:
        raise ConfigError("--lidar-every", f"must be >= 1, got {p.lidar_every}")
    bag_path, out = Path(bag_path), Path(out_dir)
    t_start = time.perf_counter()
    obs, nav = (Path(p.rinex_obs), [Path(n) for n in p.rinex_nav]) if p.rinex_obs else find_rinex_beside(bag_path)
    if p.rinex_obs and not p.rinex_nav:
        nav = find_rinex_beside(bag_path)[1]
    for f, key in [(obs, "--rinex-obs")] + [(n, "--rinex-nav") for n in nav]:
        if f is not None and not Path(f).exists():
            raise InputError(f, f"does not exist ({key})")
    with open_bag(bag_path) as bag:
        topics = bag.topics()
        log.info("bag %s: %d topics: %s", bag_path.name, len(topics), ", ".join(f"{t} ({m})" for t, m in sorted(topics.items())))
        # check every requested topic before writing anything
        for topic, typ in ((p.truth_topic if not p.truth_file else None, INSPVAX), (p.imu_topic, IMU), (p.lidar_topic, CLOUD)):
            if topic is not None:
                conns = bag.connection(topic, typ)
                counts = [getattr(c, "msgcount", None) for c in conns]
                if typ == CLOUD and all(n == 0 for n in counts):
                    raise InputError(bag_path, f"LiDAR topic '{topic}' has no messages (--no-lidar to convert without scans)")
        if p.time_reference_topic in topics:
            bag.connection(p.time_reference_topic, TIMEREF)
        out.mkdir(parents=True, exist_ok=True)
        clock = read_clock(bag, p.time_reference_topic)
        drive = BagDrive(out, out / "drive.yaml", out / "time_alignment.json", clock=clock)
        align: dict = {"bag": str(bag_path.resolve()), "clock": clock.to_dict(),
                       "rule": "gps_s = ros_s + pc_offset_s - 315964800 + leap_s(utc)", "topics": topics}
        truth_span = None
        aids = aids_beside(bag_path)
        if p.truth_file:
            from fgnlos.evaluation.truth import read_truth

            tr = read_truth(p.truth_file)
            drive.truth, drive.n_truth = Path(p.truth_file).resolve(), len(tr.time_s)
            truth_span = (float(tr.time_s.min()), float(tr.time_s.max()))
        elif p.truth_topic is not None:
            tab = read_inspvax(bag, p.truth_topic, clock)
            drive.truth, drive.n_truth = out / "truth_span.txt", len(tab.time_s)
            write_span_table(drive.truth, tab)
            from .recording import write_heading_csv

            write_heading_csv(out / "heading.csv", tab.time_s, np.radians(tab.rph_deg[:, 2]))
            truth_span = (float(tab.time_s[0]), float(tab.time_s[-1]))
            align["inspvax"] = {"topic": p.truth_topic, "gpssec_unit": tab.gpssec_unit,
                                "record_latency_s": float(np.median(tab.record_gps_s - tab.time_s)),
                                "n_not_good": int(np.sum(tab.ins_status != 3))}
        cut = None
        if truth_span is not None and p.span == "truth":
            cut = (truth_span[0] - p.margin_s, truth_span[1] + p.margin_s)
        drive.span_gps_s = truth_span
        align["truth_span_gps_s"] = truth_span
        if truth_span is not None:
            align["leap_s_at_truth_start"] = float(leap_seconds_at_unix(gps_to_unix_s(truth_span[0])))
        align["cut_gps_s"] = cut
        if p.imu_topic is not None:
            from fgnlos.ins.imu import write_imu_csv

            imu = read_imu(bag, p.imu_topic, clock, cut)
            drive.imu, drive.n_imu = out / "imu.csv", len(imu)
            write_imu_csv(drive.imu, imu)
            align["imu_span_gps_s"] = [float(imu.time_s[0]), float(imu.time_s[-1])] if len(imu) else None
            if len(imu) > 1:
                aids["imu"], aids["imu_rate_hz"] = str(drive.imu.resolve()), round(imu.rate_hz, 1)
        if p.lidar_topic is not None:
            drive.lidar_index, drive.n_frames = write_lidar(bag, p.lidar_topic, clock, out / "lidar", int(p.lidar_every), cut)
            if drive.n_frames:
                aids["frames"] = str(drive.lidar_index.resolve())
    if obs is None:
        log.warning("no RINEX observation file given or beside %s: drive.yaml has data.obs unset", bag_path)
    align["rinex"] = {"obs": None if obs is None else str(Path(obs).resolve()), "nav": [str(Path(n).resolve()) for n in nav]}
    drive.alignment.write_text(json.dumps(align, indent=2) + "\n")
    if aids.get("frames") and (aids.get("heading_file") or (out / "heading.csv").exists()):
        aids["heading"] = "ins"
        aids.setdefault("heading_file", str((out / "heading.csv").resolve()))
    _write_config(drive.config, bag_path.stem, obs, nav, drive.truth, truth_span if p.span == "truth" else None, p, aids)
    log.info("drive written to %s in %.2f s", out, time.perf_counter() - t_start)
    return drive


def add_parser(subparsers) -> argparse.ArgumentParser:
    sp = subparsers.add_parser("bag2drive", help="turn a ROS bag (+ RINEX) into a drive folder for 'fgnlos run'")
    sp.add_argument("bag", help="ROS1 .bag file or ROS2 bag folder")
    sp.add_argument("--out", required=True, help="drive folder to write")
    sp.add_argument("--rinex-obs", help="RINEX observation file (default: the one beside the bag)")
    sp.add_argument("--rinex-nav", nargs="+", default=[], help="RINEX navigation file(s) (default: those beside the bag)")
    sp.add_argument("--truth", help="truth file (csv or SPAN table) instead of the INSPVAX topic")
    d = BagDriveParams()
    sp.add_argument("--truth-topic", default=d.truth_topic, help="novatel_msgs/INSPVAX topic")
    sp.add_argument("--imu-topic", default=d.imu_topic, help="sensor_msgs/Imu topic")
    sp.add_argument("--lidar-topic", default=d.lidar_topic, help="sensor_msgs/PointCloud2 topic")
    sp.add_argument("--time-reference-topic", default=d.time_reference_topic, help="sensor_msgs/TimeReference topic (used when present)")
    sp.add_argument("--no-imu", action="store_true", help="do not read IMU")
    sp.add_argument("--no-lidar", action="store_true", help="do not write LiDAR scans")
    sp.add_argument("--lidar-every", type=int, default=1, help="keep every N-th scan (10 Hz -> 1 Hz with 10)")
    sp.add_argument("--span", choices=("truth", "bag"), default="truth", help="cut streams and config to the truth span (default) or keep the whole bag")
    sp.add_argument("--systems", default="G,C", help="gnss.systems of the written config")
    sp.add_argument("--methods", default=",".join(d.methods), help="methods of the written config")
    sp.set_defaults(func=run)
    return sp


def run(args) -> int:
    p = BagDriveParams(
        truth_topic=None if args.truth else args.truth_topic, imu_topic=None if args.no_imu else args.imu_topic,
        lidar_topic=None if args.no_lidar else args.lidar_topic, time_reference_topic=args.time_reference_topic,
        truth_file=args.truth, rinex_obs=args.rinex_obs, rinex_nav=tuple(args.rinex_nav), lidar_every=args.lidar_every,
        span=args.span, systems=tuple(s.strip() for s in args.systems.split(",") if s.strip()),
        methods=tuple(s.strip() for s in args.methods.split(",") if s.strip()))
    d = bag_to_drive(args.bag, args.out, p)
    print(f"drive in {d.out_dir}/: {d.n_truth} truth records, {d.n_imu} IMU samples, {d.n_frames} LiDAR scans; "
          f"clock {d.clock.source} (offset {d.clock.pc_offset_s:+.3f} s)")
    print(f"run it with: fgnlos run {d.config}")
    return 0
