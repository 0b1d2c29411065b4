"""RINEX drives: obs + nav (+ truth) -> RangeTable + WLS, with the aids a recording adds.

A recording (``fgnlos bag2drive`` or ``fgnlos record``) is a RINEX drive
whose config also names its LiDAR frames (``lidar.frames``: the
``lidar/index.csv``), its IMU (``ins.imu``: ``imu.csv``) and the extrinsics;
each becomes a provider of the :class:`~fgnlos.drives.Drive`.
"""

from __future__ import annotations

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


def load_rinex(cfg: dict, needs: set[str]) -> Drive:
    """The :class:`Drive` of a RINEX job, with the providers its methods need."""
    t0 = time.perf_counter()
    obs, nav, table, wls, truth = load_rinex_drive(cfg)
    drive = Drive(cfg["dataset"] or Path(cfg["data"]["obs"]).name, cfg.get("kind", "rinex"), table, wls, truth,
                  float(cfg["data"]["truth_tolerance_s"]), warnings=list(obs.warnings), source=obs)
    drive.preprocess_s["read_and_wls_s"] = time.perf_counter() - t0
    if "imu" in needs:
        drive.imu = _imu_file_provider(cfg)
    if "facades" in needs:
        from . import FACADE_SOURCES, facade_source_name

        name = facade_source_name(cfg)
        factory = FACADE_SOURCES.get(name)
        if factory is None:
            raise ConfigError("lidar.frames" if name == "lidar" else "map.buildings",
                              f"no '{name}' facade provider is installed in this build")
        drive.facades, drive.facade_source = factory(cfg, drive), name
    return drive


def _imu_file_provider(cfg: dict):
    path = (cfg.get("ins") or {}).get("imu")
    p = check_file(path, "ins.imu")

    def provide(ins_params):
        from fgnlos.ins.imu import read_imu_csv

        return read_imu_csv(p, ins_params.imu_rate_hz)

    return provide
