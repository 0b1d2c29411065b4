"""``fgnlos record CONFIG --out DIR [--bag]``: a simulated drive written as a recording.

The layout is the one ``fgnlos bag2drive`` writes, so that a recorded run
reads the same files a real drive has::

    drive.obs, drive.nav        RINEX 3.03 observations (C, L, D, S + LLI) and broadcast ephemerides
                                (with ``sim.nav``: those files, copied, instead of drive.nav)
    lidar/NNNNNN.pcd, lidar/index.csv   the simulated HDL-32E frames (sensor frame, float32), GPS stamps
    imu.csv                     IMU samples in the IMU's own frame (mounted upside down: body_T_imu = diag(1,-1,-1))
    truth_span.txt              SPAN-style truth (position, velocity, heading)
    heading.csv                 the INS heading the perception uses (sim.noise.yaw_deg applied)
    building_heights.csv        the paper's height list (lat, lon, height above ground), full precision
    building_footprints.geojson footprints (WGS-84 lon/lat) with height_m above the ground and its datum
    extrinsic.yaml              UrbanNav-style body_T_LiDAR / body_T_imu / imu_T_antenna
    sim_params.yaml             every simulator parameter, seed included
    drive.yaml                  the ``kind: rinex`` job for ``fgnlos run`` (its lidar:/ins: sections name the aids)

With ``--bag`` the GNSS-free streams go into ``drive.bag`` (ROS1, UrbanNav's
topics and types: ``/novatel_data/inspvax`` novatel_msgs/INSPVAX,
``/imu/data`` sensor_msgs/Imu, ``/velodyne_points`` sensor_msgs/PointCloud2)
beside the RINEX files, for ``fgnlos bag2drive``.

The measurement model, so that the recorded run's corrected pseudoranges are
the in-memory run's (docs: "Recorded drives"):

* Receiver time. The RINEX epochs are the simulator's GPS times ``t``
  (whole seconds), its code carries the receiver clock ``c dt_G`` (up to
  ~0.4 ms). A receiver derives the transmit time ``epoch - P/c - dt_sat``,
  which then includes the clock; the satellite has moved by up to ~1.5 m
  along its orbit meanwhile. The code is written consistent with that
  transmit time: the range to the satellite at it replaces the simulator's
  geometric range (a change of up to ~0.3 m), so the real drive's residual
  ``P - range`` at the truth is the simulator's. This is the physics of a
  receiver whose true reception time is ``epoch - dt_G``, with the vehicle
  stamped at the epoch: at 6 m/s the truth is off by v dt_G <= 2.4 mm.
  (Stamping the epochs at ``t + dt_G`` instead is exact physics, but moves
  the epoch spacing by ~1e-7 s, which flips the fixed-lag window's
  boundary at exactly 10 s and changes ``fgo_window`` by decimetres.)
* Satellite clocks and group delay (:mod:`fgnlos.sim.broadcast`): written in
  the nav file and taken out of the code, ``P = pr - c (dt_sat - TGD)``
  (with ``sim.nav``: the broadcast clocks and TGDs of those files).
* Atmosphere. The simulator's pseudoranges hold only the residual after the
  broadcast models. The real drive subtracts Klobuchar (header GPSA/GPSB) and
  Saastamoinen evaluated at its WLS fix (``build_range_table``), so the
  recording adds those models at that fix: the in-memory WLS fix of the same
  ``gnss:`` settings (the previous fix for an unsolved epoch, as
  ``build_range_table``). The fix is a fixed point: at it both runs see the
  same corrected ranges. Evaluating the models at the true antenna instead
  leaves the Saastamoinen height term (~0.3 mm per metre of WLS height error
  at zenith) as a difference.
* Carrier phase (the in-memory simulator has none): geometry + clocks
  - ionosphere + troposphere + the path delay + N lambda + 3 mm noise, a new
  integer N and LLI bit 0 at every start of a tracking arc (first epoch,
  after a gap, or when the received path changes kind). The simulator keeps
  its residual atmosphere as one number, so it enters the phase with the
  code's sign.
* Doppler: the simulator's, plus the satellite clock drift's ``c af1 / lambda``.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import shutil
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS

log = logging.getLogger(__name__)

# IMU frame of the recording: x forward, y right, z down (an upside-down mount); body = diag(1,-1,-1) imu
BODY_T_IMU = np.diag([1.0, -1.0, -1.0, 1.0])
PHASE_SIGMA_M = 0.003
OBS_NAME, NAV_NAME = "drive.obs", "drive.nav"


@dataclass
class Recording:
    """Paths and counts of a written recording."""

    out_dir: Path
    config: Path
    obs: Path
    nav: Path
    truth: Path
    n_epochs: int
    n_rows: int
    n_frames: int
    n_imu: int
    bag: Path | None = None
    wall_s: dict = field(default_factory=dict)


# --------------------------------------------------------------------------- GNSS

def _inmemory_fix(sim, cfg):
    """The in-memory WLS of ``cfg``'s gnss settings on the simulated table (as ``fgnlos run`` solves it)."""
    from fgnlos.config import dataclass_from_dict
    from fgnlos.gnss.weights import WeightParams, pseudorange_variance_m2
    from fgnlos.gnss.wls import WlsParams, solve_wls

    g = cfg["gnss"]
    t = sim.ranges.take(np.arange(len(sim.ranges.epoch_idx)))
    wp = dataclass_from_dict(WeightParams, g["weights"], "gnss.weights")
    t.sigma_m = np.sqrt(pseudorange_variance_m2(wp, t.elev_rad, t.cn0_dbhz, t.system))
    t.usable = np.isfinite(t.pseudorange_m) & (t.elev_rad >= np.radians(float(g["elev_mask_deg"]))) & \
        np.isin(t.system, list(g["systems"]))
    return solve_wls(t, WlsParams(max_gdop=float(g["max_gdop"])), method="wls", x0_ecef_m=sim.origin_ecef_m)


def _reference_positions(pos: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Each epoch's fix, else the previous fix, else the first (``build_range_table``'s rule)."""
    ok = np.all(np.isfinite(pos), axis=1)
    if not ok.any():
        return np.broadcast_to(fallback, pos.shape).copy()
    idx = np.where(ok, np.arange(len(pos)), -1)
    prev = np.maximum.accumulate(idx)
    prev[prev < 0] = int(np.argmax(ok))
    return pos[prev]


def _tracking_arcs(epoch_idx, sat, kind) -> np.ndarray:
    """True where a satellite's carrier starts a new arc: first epoch, after a gap, or a new path kind."""
    n = len(sat)
    start = np.ones(n, bool)
    order = np.lexsort((epoch_idx, sat))
    s, e, k = sat[order], epoch_idx[order], kind[order]
    same = (s[1:] == s[:-1]) & (e[1:] == e[:-1] + 1) & (k[1:] == k[:-1])
    start[order[1:]] = ~same
    return start


def gnss_observables(sim, cfg, sky, alpha, beta):
    """Receiver epochs and the RINEX observables of every row of ``sim.ranges`` (module docstring)."""
    from fgnlos.gnss.corrections import iono_scale, klobuchar_l1_m, saastamoinen_m
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad, elevation_azimuth
    from fgnlos.gnss.rinex_write import ObsRows

    from fgnlos.gnss.geometry import geometric_range

    r = sim.ranges
    lab = sim.labels
    ep = r.epoch_idx
    t_rx = r.epoch_time_s
    rx = sim.pos_ecef_m[ep]
    rho_sim, _ = geometric_range(r.sat_pos_ecef_m, rx)
    # broadcast atmosphere at the real drive's reference position (the WLS fix)
    wls = _inmemory_fix(sim, cfg)
    ref = _reference_positions(wls.pos_ecef_m, sim.origin_ecef_m)
    lat_e, lon_e, h_e = (np.atleast_1d(v) for v in ecef_to_geodetic_rad(ref))
    el, az = elevation_azimuth(r.sat_pos_ecef_m, ref[ep], lat_e[ep], lon_e[ep])
    freq = SPEED_OF_LIGHT_MPS / r.wavelength_m
    g = cfg["gnss"]
    iono = klobuchar_l1_m(t_rx[ep], lat_e[ep], lon_e[ep], el, az, alpha, beta) * iono_scale(freq) \
        if g.get("iono", "klobuchar") == "klobuchar" else np.zeros(len(ep))
    tropo = saastamoinen_m(lat_e[ep], h_e[ep], el) if g.get("tropo", "saastamoinen") == "saastamoinen" else np.zeros(len(ep))
    # code at the transmit time a receiver derives from it (fixed point; converged to < 1 um in two passes)
    _, dts, dts_dot, tgd = sky.at(r.sat, t_rx[ep] - rho_sim / SPEED_OF_LIGHT_MPS)
    code = r.pseudorange_m - SPEED_OF_LIGHT_MPS * (dts - tgd) + iono + tropo
    for _ in range(2):  # as build_range_table: t_tx = t_rx - P/c, then minus the satellite clock
        t_tx = t_rx[ep] - code / SPEED_OF_LIGHT_MPS
        _, dts, _, _ = sky.at(r.sat, t_tx)
        pos_tx, dts, dts_dot, tgd = sky.at(r.sat, t_tx - dts)
        rho_tx, _ = geometric_range(pos_tx, rx)
        code = r.pseudorange_m + (rho_tx - rho_sim) - SPEED_OF_LIGHT_MPS * (dts - tgd) + iono + tropo
    # carrier: the code's geometry and clocks, ionosphere advanced, plus an integer per arc
    delay = np.nan_to_num(lab.delay_m)
    geom_clk = r.pseudorange_m + (rho_tx - rho_sim) - delay - lab.multipath_m - lab.noise_m - lab.atmosphere_m
    arc = _tracking_arcs(ep, r.sat, lab.kind)
    rng = np.random.default_rng([int(sim.params.seed), 14])
    n_amb = np.where(arc, rng.integers(-500_000, 500_000, len(ep)), 0)
    order = np.lexsort((ep, r.sat))  # per satellite in time: an arc keeps its integer
    amb = np.empty(len(ep))
    amb_sorted = n_amb[order].astype(float)
    arc_sorted = arc[order]
    arc_id = np.cumsum(arc_sorted) - 1
    amb[order] = amb_sorted[np.flatnonzero(arc_sorted)][arc_id]
    phase_m = geom_clk - SPEED_OF_LIGHT_MPS * dts - iono + tropo + lab.atmosphere_m + delay \
        + rng.normal(0.0, PHASE_SIGMA_M, len(ep))
    phase = phase_m / r.wavelength_m + amb
    doppler = r.doppler_hz + SPEED_OF_LIGHT_MPS * dts_dot / r.wavelength_m
    rows = ObsRows(t_rx, ep, r.sat, code, phase, doppler, r.cn0_dbhz, arc.astype(int))
    return rows, wls, {"iono_m": iono, "tropo_m": tropo, "sat_clock_s": dts, "tgd_s": tgd}


# --------------------------------------------------------------------------- files

def _matrix_list(T) -> list:
    return [[float(v) for v in row] for row in np.asarray(T, float)]


def write_extrinsic_yaml(path, matrices: dict) -> None:
    """UrbanNav-style OpenCV YAML with one 4x4 ``!!opencv-matrix`` per name (read by load_extrinsic)."""
    out = ["%YAML:1.0", "# extrinsics of a drive written by 'fgnlos record'; the body frame is the antenna's (x forward, y left, z up)"]
    for name, T in matrices.items():
        data = ", ".join(repr(float(v)) for v in np.asarray(T, float).ravel())
        out += [f"{name}: !!opencv-matrix", "   rows: 4", "   cols: 4", "   dt: d", f"   data: [ {data} ]"]
    Path(path).write_text("\n".join(out) + "\n")


def write_buildings(out: Path, sim) -> tuple[Path, Path]:
    """The city's height list (CSV) and footprints (GeoJSON), heights at full precision with their datum."""
    import pymap3d

    city = sim.city
    sp = sim.params
    ids, lat, lon, h = sim.height_list
    csv_path = out / "building_heights.csv"
    with open(csv_path, "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(["lat", "lon", "height_m"])
        for a, o, x in zip(lat, lon, h):
            w.writerow([repr(float(a)), repr(float(o)), repr(float(x))])
    feats = []
    for i, bid in enumerate(ids):
        lo, hi = city.lo_m[bid], city.hi_m[bid]
        ring = city.to_enu(np.array([lo[0], hi[0], hi[0], lo[0], lo[0]]), np.array([lo[1], lo[1], hi[1], hi[1], lo[1]]), 0.0)
        la, lo_, _ = pymap3d.enu2geodetic(ring[:, 0], ring[:, 1], ring[:, 2], city.origin_lat_deg, city.origin_lon_deg,
                                          city.origin_height_m)
        coords = [[float(x), float(y)] for x, y in zip(lo_, la)]
        area = 0.5 * sum(coords[k][0] * coords[k + 1][1] - coords[k + 1][0] * coords[k][1] for k in range(len(coords) - 1))
        if area < 0:  # RFC 7946: exterior rings counter-clockwise
            coords = coords[::-1]
        feats.append({"type": "Feature",
                      "properties": {"id": int(bid), "height_m": float(h[i]),
                                     "ground_height_m": float(sp.origin_height_m + lo[2]),
                                     "centre_lat_deg": float(lat[i]), "centre_lon_deg": float(lon[i])},
                      "geometry": {"type": "Polygon", "coordinates": [coords]}})
    geo = out / "building_footprints.geojson"
    geo.write_text(json.dumps({
        "type": "FeatureCollection",
        "height_datum": "height_m: roof above the building's ground; ground_height_m: WGS-84 ellipsoidal height of "
                        "that ground (street level). Footprints: WGS-84 longitude, latitude [deg].",
        "noise_sigma_m": float(sp.noise.building_height_m), "features": feats}))
    return csv_path, geo


def _truth_table(sim):
    """The simulator's truth as an INSPVAX-like table (what a SPAN system would log)."""
    from fgnlos.io.bag_drive import InspvaxTable

    t = sim.epoch_time_s
    hd = np.degrees(np.mod(sim.heading_rad, 2 * np.pi))
    v = np.stack([np.cos(sim.heading_rad), np.sin(sim.heading_rad), np.zeros(len(t))], 1) * sim.speed_mps[:, None]
    tr = sim.truth
    return InspvaxTable(t, t.copy(), np.asarray(tr.lat_deg), np.asarray(tr.lon_deg), np.asarray(tr.height_m), v,
                        np.column_stack([np.zeros(len(t)), np.zeros(len(t)), hd]), np.full(len(t), 3))


def simulated_imu(sim, cfg):
    """IMU samples (body frame) as the in-memory ``fgo_window_ins`` run makes them, and the lever arm used."""
    from fgnlos.ins.imu import ImuNoise
    from fgnlos.ins.params import ins_params
    from fgnlos.ins.params import ins_section
    from fgnlos.sim.imu import simulate_imu

    sec, _src, so = ins_section(cfg)
    sec = dict(sec)
    sec.setdefault("imu_T_antenna", np.eye(4).tolist())
    p = ins_params("fgo_window_ins", sec)
    sp = sim.params
    imu, _ = simulate_imu(sim.trajectory, (sp.origin_lat_deg, sp.origin_lon_deg, sp.origin_height_m), p.imu_T_antenna,
                          float(so["rate_hz"]), None if so["perfect"] else (p.noise if "noise" in sec else ImuNoise()),
                          seed=int(sp.seed) + int(so["seed_offset"]), earth_rotation=bool(so["earth_rotation"]))
    return imu, np.asarray(p.imu_T_antenna, float), float(so["rate_hz"]), sec


def _drive_config(cfg, sim, paths: dict, imu_rate_hz: float, ins_sec: dict, lidar_frames: str) -> dict:
    from fgnlos.gnss.gpstime import gps_s_to_week_tow

    w0, tow0 = gps_s_to_week_tow(float(sim.epoch_time_s[0]))
    w1, tow1 = gps_s_to_week_tow(float(sim.epoch_time_s[-1]))
    # lidar.map_s and lidar.prior: window run on the recording with its own odometer (Doppler speed,
    # heading.csv: fgnlos.drives.odometry.recorded_odometer); the simulator's odometer noise is not one of its keys
    lidar = {k: v for k, v in (cfg.get("lidar") or {}).items() if k != "source"}
    if isinstance(lidar.get("map"), dict):
        odo = sorted(k for k in lidar["map"] if k.startswith("odo_"))
        if odo:
            log.warning("recording: lidar.map.%s not written to drive.yaml (the simulator's odometer noise; the "
                        "recorded job's odometer is its Doppler speed)", ", lidar.map.".join(odo))
        lidar["map"] = {k: v for k, v in lidar["map"].items() if not k.startswith("odo_")}
    lidar.update({"frames": lidar_frames, "body_T_lidar": _matrix_list(sim.body_T_lidar), "heading": "ins",
                  "heading_file": str(paths["heading"]), "height_list": str(paths["heights"])})
    ins = {k: v for k, v in ins_sec.items() if k not in ("imu", "sim_imu")}
    ins["imu_T_antenna"] = _matrix_list(ins["imu_T_antenna"])
    ins.update({"imu": str(paths["imu"]), "imu_rate_hz": imu_rate_hz, "body_T_imu": _matrix_list(BODY_T_IMU),
                "nav_origin_llh": [sim.params.origin_lat_deg, sim.params.origin_lon_deg, sim.params.origin_height_m]})
    return {
        "dataset": f"{cfg.get('dataset') or 'sim'}-recorded",
        "kind": "rinex",
        "data": {"obs": str(paths["obs"]), "nav": [str(n) for n in paths["nav"]], "truth": str(paths["truth"]),
                 "truth_format": "span", "truth_tolerance_s": 0.1,
                 "tow_start": round(float(tow0), 3) if w0 == w1 else None, "tow_end": round(float(tow1), 3) if w0 == w1 else None},
        "gnss": {k: cfg["gnss"][k] for k in ("systems", "elev_mask_deg", "cn0_mask_dbhz", "iono", "tropo", "weights", "max_gdop")},
        "methods": list(cfg["methods"]),
        "graph": cfg.get("graph") or {},
        "nlos": cfg.get("nlos") or {},
        "lidar": lidar,
        "ins": ins,
    }


def record_drive(cfg: dict, out_dir, bag: bool = False, progress: bool = True) -> Recording:
    """Simulate ``cfg`` (``kind: sim``) and write it as a recording in ``out_dir`` (module docstring).

    Written into ``out_dir.partial`` and renamed at the end: an interrupted
    recording leaves no folder that looks complete.
    """
    import yaml
    from fgnlos.progress import progress_bar

    from fgnlos.gnss.corrections import KLOBUCHAR_DEFAULT_ALPHA, KLOBUCHAR_DEFAULT_BETA
    from fgnlos.gnss.rinex_write import write_nav, write_obs
    from fgnlos.io.bag_drive import write_span_table
    from fgnlos.io.bag_time import leap_seconds_at_unix, gps_to_unix_s
    from fgnlos.io.recording import write_heading_csv
    from fgnlos.ins.imu import ImuData, write_imu_csv
    from fgnlos.lidar.pcd import write_pcd

    from .broadcast import BuiltinSky, NavSky, nominal_records, satellite_clocks
    from .drive import simulate_drive
    from .params import SimParams

    if cfg.get("kind") != "sim":
        raise ConfigError("kind", f"'fgnlos record' writes simulated drives: needs kind: sim, got {cfg.get('kind')!r}")
    out = Path(out_dir)
    if out.exists() and any(out.iterdir()):
        raise ConfigError("--out", f"{out} exists and is not empty (a recording is written into a new folder)")
    sp = SimParams.from_dict(cfg.get("sim") or {})
    wall = {}
    t0 = time.perf_counter()
    sim = simulate_drive(sp)
    wall["simulate_s"] = time.perf_counter() - t0
    tmp = out.with_name(out.name + ".partial")
    if tmp.exists():
        shutil.rmtree(tmp)
    tmp.mkdir(parents=True)
    final = {k: out / v for k, v in {"obs": OBS_NAME, "nav": NAV_NAME, "truth": "truth_span.txt", "imu": "imu.csv",
                                     "heading": "heading.csv", "heights": "building_heights.csv",
                                     "index": "lidar/index.csv"}.items()}
    try:
        # ---- GNSS ----
        t1 = time.perf_counter()
        sats = np.unique(sim.ranges.sat)
        if sp.nav:  # the drive's own broadcast files: copied as they are, their clocks and Klobuchar apply
            from fgnlos.gnss.rinex_nav import read_nav

            nav = read_nav(sp.nav)
            sky = NavSky(nav)
            alpha, beta = nav.iono_gps_alpha, nav.iono_gps_beta
            if alpha is None or beta is None or not np.any(alpha):  # build_range_table's rule
                alpha, beta = KLOBUCHAR_DEFAULT_ALPHA, KLOBUCHAR_DEFAULT_BETA
            nav_names = []
            for src in sp.nav:
                shutil.copyfile(src, tmp / Path(src).name)
                nav_names.append(Path(src).name)
        else:
            alpha = np.array([float(f"{v:12.4E}") for v in KLOBUCHAR_DEFAULT_ALPHA])
            beta = np.array([float(f"{v:12.4E}") for v in KLOBUCHAR_DEFAULT_BETA])
            clocks = satellite_clocks(sats, sp.seed, float(sim.epoch_time_s[0]))
            sky = BuiltinSky(clocks)
            nav_names = [NAV_NAME]
        final["nav"] = [out / n for n in nav_names]
        rows, _wls, _parts = gnss_observables(sim, cfg, sky, alpha, beta)
        note = [f"simulated drive {sp.preset} seed {sp.seed} by fgnlos record", "code consistent with t_tx = epoch - P/c - dt_sat"]
        write_obs(tmp / OBS_NAME, rows, sim.origin_ecef_m, marker=f"SIM{sp.preset.upper()}", comments=note)
        leap = int(leap_seconds_at_unix(gps_to_unix_s(float(sim.epoch_time_s[0]))))
        if not sp.nav:
            write_nav(tmp / NAV_NAME, nominal_records(sats, float(sim.epoch_time_s[0]) - 1.0, float(sim.epoch_time_s[-1]) + 1.0,
                                                      clocks), alpha, beta, leap,
                      comments=["built-in nominal orbits of fgnlos.sim.constellation"])
        wall["gnss_s"] = time.perf_counter() - t1
        # ---- truth, heading, IMU, buildings, extrinsics ----
        write_span_table(tmp / "truth_span.txt", _truth_table(sim))
        write_heading_csv(tmp / "heading.csv", sim.epoch_time_s, sim.heading_meas_rad)
        imu, imu_T_antenna, imu_rate, ins_sec = simulated_imu(sim, cfg)
        R = BODY_T_IMU[:3, :3]  # body = R imu  ->  imu = R^T body
        write_imu_csv(tmp / "imu.csv", ImuData(imu.time_s, imu.accel_mps2 @ R, imu.gyro_radps @ R, imu.source))
        write_buildings(tmp, sim)
        write_extrinsic_yaml(tmp / "extrinsic.yaml", {"body_T_LiDAR": sim.body_T_lidar, "body_T_imu": BODY_T_IMU,
                                                      "imu_T_antenna": imu_T_antenna})
        (tmp / "sim_params.yaml").write_text(yaml.safe_dump(sp.to_dict(), sort_keys=False))
        # ---- LiDAR ----
        t2 = time.perf_counter()
        scans = progress_bar(sim.lidar_scans(), total=len(sim.lidar_times_s), desc="record scans", unit="scan",
                     disable=not progress, leave=False)
        n_frames = 0
        if bag:
            from fgnlos.io.rosbag import write_drive_bag

            write_drive_bag(tmp / "drive.bag", _truth_table(sim), ImuData(imu.time_s, imu.accel_mps2 @ R, imu.gyro_radps @ R),
                            sim.lidar_times_s, scans)
            n_frames = len(sim.lidar_times_s)
        else:
            from fgnlos.gnss.gpstime import gps_s_to_week_tow

            (tmp / "lidar").mkdir()
            idx = []
            for i, pts in enumerate(scans):
                name = f"{i:06d}.pcd"
                write_pcd(tmp / "lidar" / name, pts)
                t = float(sim.lidar_times_s[i])
                wk, tow = gps_s_to_week_tow(t)
                idx.append((i, repr(t), wk, f"{tow:.6f}", len(pts), name, i))
            with open(tmp / "lidar" / "index.csv", "w", newline="") as fh:
                w = csv.writer(fh)
                w.writerow(["frame", "time_s", "gps_week", "gps_tow_s", "n_points", "file", "bag_index"])
                w.writerows(idx)
            n_frames = len(idx)
        wall["lidar_s"] = time.perf_counter() - t2
        # ---- the job ----
        frames = str(out / "drive.bag") if bag else str(final["index"])
        dcfg = _drive_config(cfg, sim, {k: [p.resolve() for p in v] if isinstance(v, list) else v.resolve() for k, v in final.items()}, imu_rate, ins_sec, frames)
        if bag:
            dcfg["lidar"]["topic"] = "/velodyne_points"
        head = (f"# Drive written by 'fgnlos record' ({sp.preset}, seed {sp.seed}); run with: fgnlos run {out / 'drive.yaml'}\n"
                "# lidar:/ins: name the aids (fgnlos.io.recording.DRIVE_KEYS); truth heading only for lidar.heading: truth\n")
        (tmp / "drive.yaml").write_text(head + yaml.safe_dump(dcfg, sort_keys=False, default_flow_style=None))
        if out.exists():
            out.rmdir()
        tmp.rename(out)
    except BaseException:  # an error or Ctrl-C: no half-written recording stays behind
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    wall["total_s"] = time.perf_counter() - t0
    rec = Recording(out, out / "drive.yaml", out / OBS_NAME, final["nav"][0], out / "truth_span.txt", sim.n_epochs,
                    len(rows.sat), n_frames, len(imu), out / "drive.bag" if bag else None, wall)
    log.info("recording %s: %d epochs, %d rows, %d frames, %d IMU samples in %.1f s", out, rec.n_epochs, rec.n_rows,
             rec.n_frames, rec.n_imu, wall["total_s"])
    return rec


def add_parser(subparsers) -> argparse.ArgumentParser:
    sp = subparsers.add_parser("record", help="write a simulated drive (kind: sim config) as a recording on disk")
    sp.add_argument("config", help="kind: sim config, e.g. configs/sim_canyon1.yaml")
    sp.add_argument("--out", required=True, help="folder to write (must not exist or be empty)")
    sp.add_argument("--bag", action="store_true", help="write truth, IMU and LiDAR as a ROS1 bag (UrbanNav topics) beside the RINEX")
    sp.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key (dotted)")
    sp.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    sp.set_defaults(func=run)
    return sp


def run(args) -> int:
    from fgnlos.config import load_config

    cfg = load_config(args.config, args.set)
    rec = record_drive(cfg, args.out, bag=args.bag, progress=not args.quiet)
    what = f"drive.bag ({rec.n_frames} scans, {rec.n_imu} IMU samples)" if rec.bag else \
        f"{rec.n_frames} LiDAR frames, {rec.n_imu} IMU samples"
    print(f"recording in {rec.out_dir}/: {rec.n_epochs} epochs, {rec.n_rows} observations, {what} "
          f"in {rec.wall_s['total_s']:.1f} s")
    if rec.bag:
        print(f"turn it into a drive folder with: fgnlos bag2drive {rec.bag} --out DIR")
    else:
        print(f"run it with: fgnlos run {rec.config}")
    return 0
