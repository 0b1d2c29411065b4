"""``fgnlos lidar FRAME [--yaw-deg Y] [--heights LIST] [--out DIR]``: one scan.

Writes DIR/surfaces.json, DIR/top_view.png and DIR/skyplot.png and prints
the time of each stage. FRAME is a PCD file, a .npy (n,3+) array in metres,
or a ROS1 bag / ROS2 bag folder (then ``--topic`` and ``--index`` pick the
message). User errors are raised as InputError/ConfigError for the CLI.
"""

from __future__ import annotations

import argparse
import json
import time
from dataclasses import asdict
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError, InputError


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("lidar", help="detect building surfaces and their top edges in one LiDAR scan")
    p.add_argument("frame", help="PCD file, .npy array, ROS1 .bag or ROS2 bag folder")
    p.add_argument("--yaw-deg", type=float, default=0.0, help="vehicle heading, clockwise from north [deg]")
    p.add_argument("--pitch-deg", type=float, default=0.0)
    p.add_argument("--roll-deg", type=float, default=0.0)
    p.add_argument("--heights", help="building height list: CSV lat,lon,height or GeoJSON footprints (height_m)")
    p.add_argument("--receiver-llh", help="antenna position 'lat_deg,lon_deg,h_m' (needed with --heights)")
    p.add_argument("--extrinsic", help="extrinsic.yaml with the LiDAR->body transform")
    p.add_argument("--extrinsic-key", default="body_T_LiDAR")
    p.add_argument("--lever-arm", default="0,0,0", help="antenna position in the body frame 'x,y,z' [m]")
    p.add_argument("--topic", default="/velodyne_points", help="PointCloud2 topic of a bag")
    p.add_argument("--index", type=int, default=0, help="message index in the bag topic")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override a PerceptionParams field, e.g. --set len_thres_m=8")
    p.add_argument("--out", default="out/lidar", help="output folder")
    p.set_defaults(func=run)
    return p


def _floats(text: str, n: int, key: str) -> np.ndarray:
    try:
        v = np.array([float(s) for s in text.split(",")])
    except ValueError:
        raise ConfigError(key, f"expected {n} comma-separated numbers, got {text!r}") from None
    if v.size != n or not np.isfinite(v).all():
        raise ConfigError(key, f"expected {n} comma-separated numbers, got {text!r}")
    return v


def load_frame(path, topic: str = "/velodyne_points", index: int = 0):
    """A PointCloud from a PCD, a .npy array or message ``index`` of a bag topic."""
    from fgnlos.lidar.pcd import PointCloud, read_pcd

    path = Path(path)
    if not path.exists():
        raise InputError(path, "no such file")
    if path.suffix.lower() == ".pcd":
        return read_pcd(path)
    if path.suffix.lower() == ".npy":
        try:
            a = np.load(path, allow_pickle=False)
        except (ValueError, OSError) as exc:
            raise InputError(path, f"not a numpy array file: {exc}") from None
        if a.ndim != 2 or a.shape[1] < 3:
            raise InputError(path, f"expected an (n,3) or wider array, got shape {a.shape}")
        return PointCloud(np.asarray(a[:, :3], float), None if a.shape[1] < 4 else a[:, 3].astype(np.float32))
    if path.is_dir() or path.suffix.lower() in (".bag", ".db3", ".mcap"):
        from fgnlos.io.lidar_bag import read_bag_clouds

        for cloud in read_bag_clouds(path, topic, start=index, stop=index + 1):
            return cloud
        raise InputError(path, f"topic '{topic}' has no message {index}")
    raise InputError(path, "unknown frame type (expected .pcd, .npy, .bag or a ROS2 bag folder)")


def _params(sets: list[str]):
    from fgnlos.lidar.perception import PerceptionParams

    fields = PerceptionParams.__dataclass_fields__
    kw = {}
    for item in sets:
        key, sep, val = item.partition("=")
        key = key.strip().removeprefix("lidar.")
        if not sep or key not in fields:
            raise ConfigError(f"lidar.{key}", f"unknown perception parameter (known: {', '.join(fields)})")
        typ = int if fields[key].type in (int, "int") else float
        try:
            kw[key] = typ(val)
        except ValueError:
            raise ConfigError(f"lidar.{key}", f"expected a number, got {val!r}") from None
    return PerceptionParams(**kw)


def run(args) -> int:
    from fgnlos.lidar.extrinsics import load_extrinsic
    from fgnlos.lidar.heights import load_height_list
    from fgnlos.lidar.perception import perceive
    from fgnlos.lidar.plots import plot_skyplot, plot_top_view
    from fgnlos.lidar.transform import SensorPose

    # First use of scipy.spatial/sparse costs ~0.3 s of imports; load them
    # before the clock so that the printed stage times are per-frame costs.
    import scipy.sparse.csgraph  # noqa: F401
    import scipy.spatial  # noqa: F401

    t0 = time.perf_counter()
    params = _params(args.set)
    cloud = load_frame(args.frame, args.topic, args.index)
    t_read = time.perf_counter() - t0
    body_T_lidar = np.eye(4) if not args.extrinsic else load_extrinsic(args.extrinsic, args.extrinsic_key)
    pose = SensorPose(np.radians(args.yaw_deg), np.radians(args.pitch_deg), np.radians(args.roll_deg),
                      body_T_lidar, _floats(args.lever_arm, 3, "--lever-arm"))
    heights, llh = None, None
    if args.heights:
        if not args.receiver_llh:
            raise ConfigError("--receiver-llh", "--heights needs the antenna position 'lat,lon,h'")
        heights = load_height_list(args.heights)
    if args.receiver_llh:
        llh = _floats(args.receiver_llh, 3, "--receiver-llh")
    res = perceive(cloud.xyz_m, params, pose=pose, height_list=heights, receiver_llh=llh)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    doc = {
        "frame": str(args.frame), "stamp_gps_s": None if np.isnan(cloud.stamp_s) else cloud.stamp_s,
        "heading_deg": args.yaw_deg, "pitch_deg": args.pitch_deg, "roll_deg": args.roll_deg,
        "body_T_lidar": body_T_lidar.tolist(), "lever_arm_m": pose.body_p_antenna_m.tolist(),
        "receiver_llh": None if llh is None else llh.tolist(), "heights": args.heights,
        "n_points": res.n_input, "n_nonfinite": res.n_nonfinite, "n_ground": res.n_ground,
        "n_clusters": res.clusters.k, "params": asdict(params),
        "times_ms": {k: round(v * 1e3, 2) for k, v in res.times.as_dict().items()},
        "surfaces": [r.to_json() for r in res.surfaces],
    }
    # Written to a temporary name first so a failure never leaves half a file.
    tmp = out / "surfaces.json.tmp"
    tmp.write_text(json.dumps(doc, indent=1))
    tmp.replace(out / "surfaces.json")
    t1 = time.perf_counter()
    name = Path(args.frame).name
    plot_top_view(res, out / "top_view.png", title=f"{name}: {len(res.surfaces)} building surfaces")
    plot_skyplot(res, out / "skyplot.png", title=f"{name}: top edges, heading {args.yaw_deg:.1f} deg")
    t_fig = time.perf_counter() - t1
    print(f"read        {t_read * 1e3:8.1f} ms  ({res.n_input} points, {res.n_nonfinite} non-finite)")
    for k, v in res.times.as_dict().items():
        print(f"{k[:-2]:<11} {v * 1e3:8.1f} ms")
    print(f"figures     {t_fig * 1e3:8.1f} ms")
    for r in res.surfaces:
        print(f"surface {r.id}: length {r.length_m:.1f} m, height {r.height_m:.1f} m ({r.height_source}"
              f"{', cut by FOV' if r.truncated else ''}), normal distance {r.normal_distance_m:.2f} m, "
              f"alpha {r.alpha_m:.2f} m, E az/el {r.e_az_deg:.1f}/{r.e_el_deg:.1f} deg, "
              f"F az/el {r.f_az_deg:.1f}/{r.f_el_deg:.1f} deg")
    print(f"wrote {out / 'surfaces.json'}, top_view.png, skyplot.png")
    return 0

