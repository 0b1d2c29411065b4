"""RINEX drives: obs + nav (+ truth) -> RangeTable + WLS, with the aids a recording adds.

A recording (``fgnlos bag2drive`` or ``fgnlos record``) is a RINEX drive
whose config also names its LiDAR frames (``lidar.frames``: the
``lidar/index.csv``), its IMU (``ins.imu``: ``imu.csv``) and the extrinsics;
each becomes a provider of the :class:`~fgnlos.drives.Drive`.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np

from fgnlos.config import dataclass_from_dict
from fgnlos.errors import ConfigError, InputError
from fgnlos.gnss.gpstime import gps_s_to_week_tow

from . import Drive

log = logging.getLogger(__name__)


def measurement_params(cfg: dict):
    from fgnlos.gnss.measurements import MeasurementParams
    from fgnlos.gnss.weights import WeightParams

    g = cfg["gnss"]
    return MeasurementParams(
        systems=tuple(g["systems"]),
        elev_mask_deg=float(g["elev_mask_deg"]),
        cn0_mask_dbhz=float(g["cn0_mask_dbhz"]),
        iono=g["iono"],
        tropo=g["tropo"],
        weights=dataclass_from_dict(WeightParams, g["weights"], "gnss.weights"),
    )


def check_file(path, key: str) -> Path:
    if path in (None, ""):
        raise ConfigError(key, "is required for this job")
    p = Path(path)
    if not p.exists():
        raise InputError(p, f"does not exist (config key '{key}')")
    return p


def load_rinex_drive(cfg: dict):
    """Read obs, nav and truth of a RINEX drive and build its RangeTable + WLS -> (obs, nav, table, wls, truth)."""
    from fgnlos.evaluation.truth import read_truth
    from fgnlos.gnss.measurements import build_range_table
    from fgnlos.gnss.rinex_nav import read_nav
    from fgnlos.gnss.rinex_obs import read_obs
    from fgnlos.gnss.wls import WlsParams

    d = cfg["data"]
    obs_path = check_file(d["obs"], "data.obs")
    if not d["nav"]:
        raise ConfigError("data.nav", "at least one navigation file is required")
    nav_paths = [check_file(p, "data.nav") for p in d["nav"]]
    params = measurement_params(cfg)
    t0 = time.perf_counter()
    obs = read_obs(obs_path, systems=params.systems)
    if obs.n_epochs == 0:
        raise InputError(obs_path, "no observation epochs")
    log.info("reading: %s, %d epochs (systems %s) in %.2f s", obs_path.name, obs.n_epochs, ",".join(params.systems), time.perf_counter() - t0)
    t0 = time.perf_counter()
    nav = read_nav(nav_paths)
    log.info("reading: navigation %s in %.2f s", ", ".join(p.name for p in nav_paths), time.perf_counter() - t0)
    week, tow = gps_s_to_week_tow(obs.epoch_time_s)
    keep = np.ones(obs.n_epochs, bool)
    if d["tow_start"] is not None:
        keep &= tow >= float(d["tow_start"]) - 0.5
    if d["tow_end"] is not None:
        keep &= tow <= float(d["tow_end"]) + 0.5
    if not keep.any():
        raise ConfigError("data.tow_start", f"no epoch of {obs_path} lies in TOW {d['tow_start']}..{d['tow_end']} (file spans {tow.min():.0f}..{tow.max():.0f})")
    _check_nav_covers(nav, obs.epoch_time_s[keep], nav_paths)
    truth = None
    if d["truth"]:
        truth = read_truth(check_file(d["truth"], "data.truth"), d["truth_format"])
        log.info("reading: truth %s, %d records", Path(d["truth"]).name, len(truth.time_s))
    wls_params = WlsParams(max_gdop=float(cfg["gnss"]["max_gdop"]))
    t0 = time.perf_counter()
    table, wls = build_range_table(obs, nav, params, wls_params, epoch_mask=keep)
    log.info("orbits, corrections and WLS: %d epochs, %d satellite rows (%d usable), %d epochs solved in %.2f s",
             int(keep.sum()), len(table.epoch_idx), int(np.sum(table.usable)), int(wls.solution.solved.sum()), time.perf_counter() - t0)
    return obs, nav, table, wls.solution, truth


def _check_nav_covers(nav, epoch_time_s, nav_paths):
    span = getattr(nav, "time_span_s", None)
    if span is None:
        return
    t0, t1 = span
    if not (np.isfinite(t0) and np.isfinite(t1)):
        return
    # ephemerides are valid for hours around their reference times
    if epoch_time_s.max() < t0 - 4 * 3600 or epoch_time_s.min() > t1 + 4 * 3600:
        from fgnlos.gnss.gpstime import gps_s_to_datetime

        raise InputError(
            nav_paths[0],
            f"navigation data covers {gps_s_to_datetime(t0):%Y-%m-%d %H:%M}..{gps_s_to_datetime(t1):%Y-%m-%d %H:%M} GPST "
            f"but the observations are at {gps_s_to_datetime(epoch_time_s.min()):%Y-%m-%d %H:%M}: wrong day?",
        )


# lidar: keys of a recorded drive (fgnlos.io.recording.DRIVE_KEYS) besides the perception settings
RECORDED_LIDAR_KEYS = ("frames", "topic", "body_T_lidar", "heading", "heading_file", "height_list")


def recorded_lidar_settings(cfg: dict):
    """The ``lidar:`` section of a recording, checked from the config alone -> PerceptionSettings."""
    from .sim import PERCEPTION_KEYS, perception_settings

    lcfg = dict(cfg.get("lidar") or {})
    unknown = sorted(set(lcfg) - set(RECORDED_LIDAR_KEYS) - set(PERCEPTION_KEYS))
    if unknown:
        raise ConfigError(f"lidar.{unknown[0]}", f"no such config key (known: {', '.join(RECORDED_LIDAR_KEYS + PERCEPTION_KEYS)})")
    st = perception_settings({k: v for k, v in lcfg.items() if k in PERCEPTION_KEYS})
    if st.source != "scan":
        raise ConfigError("lidar.source", "a recorded drive has only its scans (source: truth is the simulator's city)")
    if st.map_s > 0 or st.prior == "window":
        from . import available_inputs

        key = "lidar.map_s" if st.map_s > 0 else "lidar.prior"
        if "odometer" not in available_inputs(cfg):  # Doppler is checked on reading (recorded_odometer)
            raise ConfigError(key, "needs a heading for dead reckoning: this drive has neither lidar.heading_file "
                                   "(an INS heading table) nor ins.imu")
        odo_keys = sorted(k for k in (lcfg.get("map") or {}) if k.startswith("odo_"))
        if odo_keys:
            raise ConfigError(f"lidar.map.{odo_keys[0]}", "is the simulator's odometer noise; a recorded drive's "
                                                         "odometer is its Doppler speed (no noise is added)")
    if st.heading == "ins" and not lcfg.get("heading_file") and not _given_imu(cfg):
        raise ConfigError("lidar.heading", "is 'ins' but the drive has no INS heading table (set lidar.heading_file) "
                                           "and no IMU (ins.imu)")
    if st.heading in ("truth", "track") and not cfg["data"].get("truth"):
        raise ConfigError("lidar.heading", f"is '{st.heading}' but the drive has no truth file (data.truth)")
    if not lcfg.get("height_list"):
        raise ConfigError("lidar.height_list", "Algorithm 2 needs the building height list (CSV lat,lon,height_m or GeoJSON)")
    return st


def _given_imu(cfg: dict) -> bool:
    from .odometry import heading_inputs

    return heading_inputs({"ins": cfg.get("ins")}) == "ins.imu"


def lidar_facades(cfg: dict, drive: Drive):
    """Facade provider of recorded LiDAR frames: Algorithms 1-2 on the frame nearest each epoch.

    Frames, heading table and height list are opened here (bad files fail
    before any method runs); the heading of ``lidar.heading: estimate`` is
    the course of the drive's own WLS track, that of ``ins`` the heading
    table (``lidar.heading_file``), else the IMU's yaw aligned to the Doppler
    course (:func:`fgnlos.drives.odometry.imu_heading_rad`). Heights are looked up at
    ``lidar.prior`` (as the simulated drive, :func:`fgnlos.drives.sim.perceive_drive`):
    the previous WLS fix, or the previous epoch's ``fgo_window_huber`` fix
    moved by dead reckoning. ``lidar.map_s`` > 0 feeds detection the frame's
    facades and those remembered over the last map_s seconds
    (:func:`fgnlos.nlos.facade_map.map_facades`). Dead reckoning uses the
    recording's own odometer (:func:`fgnlos.drives.odometry.recorded_odometer`:
    Doppler speed, INS or IMU heading), to which no simulated odometer noise
    is added. ``lidar.heading_filter`` (:data:`fgnlos.drives.sim.HEADING_FILTERS`, default
    'lidar+doppler') smooths the heading of each epoch's frame as on a simulated drive
    (:func:`_filter_heading`).
    """
    from fgnlos.io.recording import facades_per_epoch, heading_from_track, heading_source, open_frames
    from fgnlos.lidar.heights import load_height_list

    st = recorded_lidar_settings(cfg)
    lcfg = cfg["lidar"]
    t = drive.table.epoch_time_s
    frames = open_frames(lcfg["frames"], lcfg.get("body_T_lidar"), lcfg.get("topic") or "/velodyne_points", gnss_span_s=(t[0], t[-1]))
    # lidar.heading: ins without a heading table is the IMU's yaw (made in provide, with the Doppler course)
    imu_yaw = st.heading == "ins" and not lcfg.get("heading_file")
    heading = None if imu_yaw else heading_source(st.heading, cfg["data"].get("truth"), lcfg.get("heading_file"))
    # dead reckoning takes the INS heading table whatever lidar.heading is (never the truth's)
    ins_heading = heading_source("ins", None, lcfg["heading_file"]) if lcfg.get("heading_file") and st.heading != "ins" else None
    heights = load_height_list(lcfg["height_list"])
    workers = st.workers

    def provide(d: Drive, progress: bool = True):
        from fgnlos.gnss.geometry import ecef_to_geodetic_rad

        from fgnlos.io.recording import HeadingTable

        from .odometry import doppler_course

        wls = d.wls
        hd = heading
        odo = None
        if st.map_s > 0 or st.prior == "window" or imu_yaw:
            from .odometry import recorded_odometer

            odo = recorded_odometer(cfg, d, heading if st.heading == "ins" else ins_heading)
            log.info("dead reckoning: %s, mean speed %.2f m/s", odo.source, float(np.mean(odo.speed_mps)))
        if imu_yaw:
            hd = HeadingTable(odo.time_s, odo.heading_rad, odo.source)
        if hd is None:  # estimate: the course over ground of the WLS fixes
            ok = wls.solved & np.isfinite(wls.pos_ecef_m).all(axis=1)
            la, lo = [], []
            for p in wls.pos_ecef_m[ok]:
                a, b, _ = ecef_to_geodetic_rad(p)
                la.append(np.degrees(a))
                lo.append(np.degrees(b))
            hd = heading_from_track(wls.epoch_time_s[ok], np.array(la), np.array(lo), "the WLS track (lidar.heading: estimate)")
        start = getattr(d.source, "approx_pos_ecef_m", None)  # the RINEX header's position, before the first fix
        fixes = previous_fixes(wls, d.table, start)
        win = window_fix(d, cfg) if st.prior == "window" else None
        priors = fixes if win is None else window_priors(win, odo, fixes)
        out = facades_per_epoch(frames, t, hd, priors, st.params, heights, st.max_age_s, workers, progress)
        # lidar.heading_filter: perceived again with (or turned to) the LiDAR-smoothed heading, which also
        # dead-reckons the window prior and the map where their heading is the one filtered (lidar.heading: ins)
        filt = _filter_heading(out, frames, t, hd, st, lambda: doppler_course(d.table, fixes))
        if filt is not None:
            raw, smoothed, hd = filt
            if odo is not None and st.heading == "ins":
                odo = dataclasses.replace(odo, heading_rad=hd.at(odo.time_s))
            if st.heading_filter == "rotate":
                from fgnlos.lidar.heading_filter import turn_frames

                out = turn_frames(out, raw, smoothed)
            else:
                if win is not None and st.heading == "ins":
                    priors = window_priors(win, odo, fixes)
                out = facades_per_epoch(frames, t, hd, priors, st.params, heights, st.max_age_s, workers, progress)
        if st.map_s > 0:
            from fgnlos.lidar.types import Facades
            from fgnlos.nlos.facade_map import map_facades

            # a missing frame contributes nothing new, but the map still carries the remembered facades
            out = [Facades.empty() if f is None else f for f in out]
            exact = dataclasses.replace(st.mparams, odo_scale_sigma=0.0, odo_white_sigma_mps=0.0)
            out = map_facades(out, t, odo.speed_mps, odo.heading_rad, exact, 0)
        return out

    return provide


def _filter_heading(facades: list, frames, epoch_time_s, heading, st, course):
    """``lidar.heading_filter`` after a recording's first perception pass: None (off, ``lidar.heading:
    truth``, or the smoother left the heading as it is), else (the heading each epoch's frame was
    detected with, the smoothed one [rad, clockwise from north; NaN for an epoch without a frame],
    ``heading`` corrected by the smoother: a HeadingTable).

    A frame was detected with the table at its own stamp (:func:`fgnlos.io.recording.facades_per_epoch`),
    so the corrected table adds epoch k's correction (smoothed - raw) exactly at k's frame stamp and
    interpolates it between stamps. The smoother is the simulated drive's
    (:func:`fgnlos.drives.sim.smoothed_heading`; ``course``: the drive's Doppler course)."""
    from .sim import smoothed_heading

    k, ok = frames.nearest(epoch_time_s, st.max_age_s)
    raw = np.full(len(ok), np.nan)
    if ok.any():
        raw[ok] = heading.at(frames.time_s[k[ok]])
    res = smoothed_heading(facades, raw, st, None, course)
    if res is None or not res.applied:
        return None
    corr = np.mod(res.heading_rad - raw + np.pi, 2 * np.pi) - np.pi  # NaN without a frame
    return raw, res.heading_rad, heading.corrected(np.where(ok, frames.time_s[k], np.nan), corr)


def previous_fixes(wls, table, start=None) -> np.ndarray:
    """(E,3) the last WLS fix at or before each epoch; before the first fix ``start`` (default: the first fix)."""
    out = np.empty((table.n_epochs, 3))
    last = None
    first = np.flatnonzero(wls.solved)
    if start is None or not np.all(np.isfinite(start)):
        start = wls.pos_ecef_m[first[0]] if len(first) else np.nanmedian(table.ref_pos_ecef_m, axis=0)
    for k in range(table.n_epochs):
        if wls.solved[k]:
            last = wls.pos_ecef_m[k]
        out[k] = last if last is not None else start
    return out


def window_fix(drive: Drive, cfg: dict):
    """``fgo_window_huber`` on the drive's uncorrected table: the 'window' prior's fixes (Solution)."""
    from fgnlos.graph import run_graph

    return run_graph(drive.table, "fgo_window_huber", cfg.get("graph") or {}, init=drive.wls)


def window_priors(win, odo, fallback_ecef_m: np.ndarray) -> np.ndarray:
    """(E,3) height-lookup priors of ``lidar.prior: window``: the previous epoch's fix of ``win``
    (:func:`window_fix`), moved to this epoch by the odometer's dead-reckoned step
    (``fallback_ecef_m`` where the window has no previous fix); see :func:`fgnlos.drives.sim.perceive_drive`."""
    from fgnlos.nlos.facade_map import dead_reckon

    from .odometry import dead_reckoned_priors

    dr = dead_reckon(odo.time_s, odo.speed_mps, odo.heading_rad)
    return dead_reckoned_priors(win.pos_ecef_m, win.solved, dr, fallback_ecef_m)


def load_rinex(cfg: dict, needs: set[str]) -> Drive:
    """The :class:`Drive` of a RINEX job, with the providers its methods need."""
    t0 = time.perf_counter()
    obs, nav, table, wls, truth = load_rinex_drive(cfg)
    drive = Drive(cfg["dataset"] or Path(cfg["data"]["obs"]).name, cfg.get("kind", "rinex"), table, wls, truth,
                  float(cfg["data"]["truth_tolerance_s"]), warnings=list(obs.warnings), source=obs)
    drive.preprocess_s["read_and_wls_s"] = time.perf_counter() - t0
    if "imu" in needs:
        drive.imu = _imu_file_provider(cfg)
        drive.nav_origin_ecef_m = nav_origin_ecef_m(cfg)
    if "odometry" in needs:
        from .odometry import read_odometry_csv

        drive.odometry = read_odometry_csv(cfg["data"]["odometry"])
    if "facades" in needs:
        from . import facade_factory, facade_source_name

        name = facade_source_name(cfg)
        # a building map is not frozen into per-epoch facades: the loop's map methods query it at
        # the estimator's own linearisation point (fgnlos.nlos.map_methods)
        drive.facades = None if name == "map" else facade_factory(name)(cfg, drive)
        drive.facade_source = name
    return drive


def _imu_file_provider(cfg: dict):
    """IMU of a recording: ``ins.imu`` (imu.csv) rotated into the body frame by ``ins.body_T_imu``."""
    sec = cfg.get("ins") or {}
    p = check_file(sec.get("imu"), "ins.imu")
    body_T_imu = sec.get("body_T_imu")

    def provide(ins_params):
        from fgnlos.io.recording import read_imu

        return read_imu(p, ins_params.imu_rate_hz, body_T_imu)

    return provide


def nav_origin_ecef_m(cfg: dict):
    """``ins.nav_origin_llh`` (lat deg, lon deg, height m) as ECEF, or None (the INS then starts at its first fix)."""
    llh = (cfg.get("ins") or {}).get("nav_origin_llh")
    if llh is None:
        return None
    try:
        lat, lon, h = (float(v) for v in llh)
    except (TypeError, ValueError):
        raise ConfigError("ins.nav_origin_llh", f"expected [lat_deg, lon_deg, height_m], got {llh!r}") from None
    import pymap3d

    return np.array(pymap3d.geodetic2ecef(lat, lon, h))
