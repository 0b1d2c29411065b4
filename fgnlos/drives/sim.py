"""The simulator as a drive source: a seeded drive with scans, IMU, odometer and every truth.

:func:`load_sim` simulates the drive (``fgnlos.sim``) and yields the same
providers as a recorded drive: the weighted RangeTable and its WLS, a facade
provider (Algorithms 1-2 on the simulated HDL-32E scan nearest each GNSS epoch,
with the measured heading of ``lidar.heading`` smoothed with the scans' own
yaw changes (``lidar.heading_filter``), the exported building height
list and the previous WLS fix; or, with ``lidar.source: truth``, the city's
exact facades), an IMU provider (:func:`fgnlos.sim.imu.simulate_imu`), truth
and the per-row NLOS truth. Nothing here looks at the simulation's truth
except the evaluation (positions, NLOS labels), ``lidar.heading: truth`` and
the optional ``lidar.source: truth`` switch that replaces perception by the
city's exact facades (to separate perception errors from NLOS-model errors).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.gnss.types import RangeTable, Solution
from fgnlos.lidar.workers import nearest_frames

from . import Drive, NlosTruth

# lidar: the perception keys of simulated and recorded drives (a recording adds its files: fgnlos.drives.rinex)
PERCEPTION_KEYS = ("source", "mode", "params", "prior", "map_s", "map", "max_age_s", "heading", "workers",
                   "heading_filter")
HEADINGS = ("estimate", "ins", "truth", "track")
# lidar.heading_filter: how the measured heading is fused with the scans' frame-to-frame yaw change
# (fgnlos.lidar.heading_filter) before the walls go to ENU, the heights are looked up and the facade
# map is posed. 'lidar': the frames are detected once with the measured heading, the smoothed
# heading estimated from them, and, where the smoother applies a correction, detected again with it
# (heights looked up at the facades' corrected places; a second perception pass only on a noisy
# heading). 'lidar+doppler' (default): the same, with the GNSS Doppler velocity's course over ground
# on straight stretches as an absolute reference, which the scans lack (they leave the mean INS
# error over the drive). 'rotate': as 'lidar', but the first detection's facades are turned to the
# smoothed heading instead of a second pass (heights stay those looked up at the INS-posed places).
# 'off': the measured heading as it is. The default filters because the smoother passes the heading
# through unchanged when its own noise estimate says the heading is exact (below 0.1 deg: the
# simulation's presets, sim.noise.yaw_deg 0, give identical results at no extra cost) and removes
# white yaw noise where there is some (the Table 7 sweep). lidar.heading: truth is never filtered.
# Recorded drives filter their heading the same way (fgnlos.drives.rinex.lidar_facades).
HEADING_FILTERS = ("lidar+doppler", "lidar", "rotate", "off")
DEFAULT_HEADING_FILTER = "lidar+doppler"
PRIORS = ("wls", "window")
# Evaluation only (``python -m fgnlos.facade_map_study``): when a dict, perceive_drive keeps the
# per-frame facades of each (drive, prior, params) so that runs differing only in the map reuse them.
FRAME_CACHE: dict | None = None


def _weighted(table: RangeTable, cfg: dict) -> RangeTable:
    """Elevation mask and eq. 12 (or configured) weights on a simulated table."""
    from fgnlos.config import dataclass_from_dict
    from fgnlos.gnss.weights import WeightParams, pseudorange_variance_m2

    g = cfg["gnss"]
    wp = dataclass_from_dict(WeightParams, g["weights"], "gnss.weights")
    t = table.take(np.arange(len(table.epoch_idx)))
    var = pseudorange_variance_m2(wp, t.elev_rad, t.cn0_dbhz, t.system)
    t.sigma_m = np.sqrt(var)
    mask = np.radians(float(g["elev_mask_deg"]))
    t.usable = np.isfinite(t.pseudorange_m) & (t.elev_rad >= mask) & np.isin(t.system, list(g["systems"]))
    return t


@dataclass(frozen=True)
class PerceptionSettings:
    """The ``lidar:`` section of a drive with scans, checked (see :func:`perceive_drive`)."""

    source: str
    prior: str
    map_s: float
    mparams: object
    params: object
    max_age_s: float
    heading: str
    workers: int = 1
    heading_filter: str = "lidar+doppler"


def perception_settings(lcfg: dict) -> PerceptionSettings:
    """Check the ``lidar:`` section; a bad key or value is a ConfigError naming it (no drive needed)."""
    from fgnlos.config import dataclass_from_dict
    from fgnlos.lidar.perception import PerceptionParams
    from fgnlos.nlos.facade_map import FacadeMapParams

    unknown = set(lcfg) - set(PERCEPTION_KEYS)
    if unknown:
        raise ConfigError(f"lidar.{sorted(unknown)[0]}", f"no such config key (known: {', '.join(PERCEPTION_KEYS)})")
    source = lcfg.get("source", "scan")
    if source not in ("scan", "truth"):
        raise ConfigError("lidar.source", f"must be 'scan' or 'truth', got {source!r}")
    heading = lcfg.get("heading", "estimate")
    if heading not in HEADINGS:
        raise ConfigError("lidar.heading", f"must be one of {', '.join(HEADINGS)}, got {heading!r}")
    prior = lcfg.get("prior", "wls")
    if prior not in PRIORS:
        raise ConfigError("lidar.prior", f"must be one of {', '.join(PRIORS)}, got {prior!r}")
    try:
        map_s = float(lcfg.get("map_s", 0.0))
    except (TypeError, ValueError):
        raise ConfigError("lidar.map_s", f"must be a number of seconds >= 0, got {lcfg.get('map_s')!r}") from None
    if not (np.isfinite(map_s) and map_s >= 0):
        raise ConfigError("lidar.map_s", f"must be a number of seconds >= 0, got {lcfg.get('map_s')!r}")
    mcfg = lcfg.get("map") or {}
    if not isinstance(mcfg, dict):
        raise ConfigError("lidar.map", f"must be a mapping of facade map settings, got {mcfg!r}")
    if "horizon_s" in mcfg:
        raise ConfigError("lidar.map.horizon_s", "set the horizon with lidar.map_s")
    mparams = dataclass_from_dict(FacadeMapParams, {**mcfg, "horizon_s": map_s}, "lidar.map")
    params = dataclass_from_dict(PerceptionParams, lcfg.get("params") or {}, "lidar.params")
    try:
        max_age_s = float(lcfg.get("max_age_s", 0.15))
    except (TypeError, ValueError):
        max_age_s = float("nan")
    if not (np.isfinite(max_age_s) and max_age_s >= 0):
        raise ConfigError("lidar.max_age_s", f"must be a number of seconds >= 0, got {lcfg.get('max_age_s')!r}")
    heading_filter = lcfg.get("heading_filter", DEFAULT_HEADING_FILTER)
    if heading_filter is False:  # YAML reads a bare `off` as false
        heading_filter = "off"
    if heading_filter not in HEADING_FILTERS:
        raise ConfigError("lidar.heading_filter", f"must be one of {', '.join(HEADING_FILTERS)}, got {heading_filter!r}")
    workers = lcfg.get("workers", 1)
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ConfigError("lidar.workers", f"must be a positive integer (perception processes), got {workers!r}")
    return PerceptionSettings(source, prior, map_s, mparams, params, max_age_s, heading, workers, heading_filter)


def smoothed_heading(frames: list, heading_rad, st: PerceptionSettings, heading_src: str | None = None, course=None):
    """The LiDAR-smoothed heading of frames detected with ``heading_rad``
    (:class:`fgnlos.lidar.heading_filter.HeadingFilterResult`), or None with
    ``lidar.heading_filter: off`` or ``lidar.heading: truth``; for simulated and recorded
    drives alike (``heading_rad`` NaN where an epoch has no frame). ``course``: a callable
    giving the (course_rad, speed_mps) of :func:`fgnlos.drives.odometry.doppler_course`,
    called with 'lidar+doppler' (an absolute reference, which also shows a drifting INS yaw)."""
    if st.heading_filter == "off" or (heading_src or st.heading) == "truth":
        return None
    from fgnlos.lidar.heading_filter import smooth_heading

    if st.heading_filter == "lidar+doppler" and course is not None:
        # the course also shows a drifting INS yaw the links pass (HeadingFilterParams.drift_z)
        return smooth_heading(heading_rad, frames, None, *course())
    return smooth_heading(heading_rad, frames)


def sim_doppler_course(sim, wls: Solution, cfg: dict):
    """(course [rad], speed [m/s]) per epoch of the Doppler velocity at the previous WLS fix
    (``fgnlos.drives.odometry.doppler_course``)."""
    from .odometry import doppler_course
    from .rinex import previous_fixes

    table = _weighted(sim.ranges, cfg)
    return doppler_course(table, previous_fixes(wls, table, sim.origin_ecef_m))


def perceive_drive(sim, wls: Solution, cfg: dict, progress: bool = True):
    """Facades (antenna ENU) per GNSS epoch from the simulated scans, and the time spent [s].

    ``lidar.prior``: receiver position at which Algorithm 2 looks facade heights up:
    'wls' (the paper: the epoch's WLS fix) or 'window' (the previous epoch's
    ``fgo_window_huber`` fix on the uncorrected table, moved to this epoch by the
    odometer dead reckoning of ``fgnlos.nlos.facade_map``). Note that the window's
    fix of epoch k-1 is the one it reports when k-1 leaves the 10 s lag, so it has
    seen pseudoranges up to k-1+lag: a post-processing prior, not a real-time one.
    ``lidar.map_s`` > 0: feed detection the union of the frame's facades and those
    remembered over the last map_s seconds (``fgnlos.nlos.facade_map``,
    settings ``lidar.map``). Both apply to ``lidar.source: scan`` only.
    ``lidar.heading_filter`` (see :data:`HEADING_FILTERS`): where the smoother finds
    the heading noisy, the frames are perceived again with (or turned to) the smoothed
    heading, which then also dead-reckons the window prior and poses the map.
    """
    from fgnlos.nlos.facade_map import map_facades

    st = perception_settings(cfg.get("lidar") or {})
    source, prior, map_s, mparams, params, max_age_s = st.source, st.prior, st.map_s, st.mparams, st.params, st.max_age_s
    heading_src = st.heading
    n = sim.n_epochs
    t0 = time.perf_counter()
    if source == "truth":
        return [sim.truth_facades(k) for k in range(n)], time.perf_counter() - t0
    heading = sim_heading_rad(sim, wls, heading_src)
    key, win = None, None
    if FRAME_CACHE is not None:
        import json

        key = (json.dumps(sim.params.to_dict(), sort_keys=True, default=str), prior, heading_src, repr(params),
               json.dumps(cfg.get("graph") or {}, sort_keys=True, default=str), repr(mparams) if prior == "window" else "")
    if key is not None and key in FRAME_CACHE:
        frames = FRAME_CACHE[key]
    else:
        win = window_fix(sim, wls, cfg) if prior == "window" else None
        priors = _height_priors(sim, wls, cfg, prior, mparams, None, win)
        frames = _perceive_frames(sim, params, priors, heading, progress, max_age_s, st.workers)
        if key is not None:
            FRAME_CACHE[key] = frames
    # lidar.heading_filter: the walls to ENU, the height lookups and the map's pose with the
    # LiDAR-smoothed heading (its dead reckoning too, where the heading is the INS yaw)
    map_heading = sim.heading_meas_rad
    res = smoothed_heading(frames, heading, st, heading_src, lambda: sim_doppler_course(sim, wls, cfg))
    if res is not None and res.applied:
        from fgnlos.lidar.heading_filter import turn_frames

        if st.heading_filter == "rotate":
            frames = turn_frames(frames, heading, res.heading_rad)
        else:
            ins_yaw = heading_src in ("estimate", "ins")
            if prior == "window" and win is None:
                win = window_fix(sim, wls, cfg)
            priors = _height_priors(sim, wls, cfg, prior, mparams, res.heading_rad if ins_yaw else None, win)
            frames = _perceive_frames(sim, params, priors, res.heading_rad, progress, max_age_s, st.workers)
        heading = res.heading_rad
        if heading_src in ("estimate", "ins"):
            map_heading = heading
    if map_s > 0:
        # a missing frame contributes nothing new, but the map still carries the remembered facades
        from fgnlos.lidar.types import Facades

        frames = [Facades.empty() if f is None else f for f in frames]
        frames = map_facades(frames, sim.epoch_time_s, sim.speed_mps, map_heading, mparams, sim.params.seed)
    return frames, time.perf_counter() - t0


def _height_priors(sim, wls: Solution, cfg: dict, prior: str, mparams, heading_rad=None, win=None) -> np.ndarray:
    """(n,3) ECEF receiver prior per epoch for the height lookup (``perceive_drive`` doc).

    ``heading_rad``: the heading of the 'window' prior's dead reckoning (default the INS
    yaw ``sim.heading_meas_rad``); ``win``: the window's solution when already computed
    (:func:`window_fix`; it does not depend on the heading)."""
    n = sim.n_epochs
    out = np.empty((n, 3))
    last_fix = None
    for k in range(n):
        if wls.solved[k]:
            last_fix = wls.pos_ecef_m[k]
        out[k] = last_fix if last_fix is not None else sim.origin_ecef_m  # prior: previous fix (Algorithm 2)
    if prior == "wls":
        return out
    from fgnlos.nlos.facade_map import dead_reckon, noisy_odometer

    from .odometry import dead_reckoned_priors

    win = window_fix(sim, wls, cfg) if win is None else win
    v = noisy_odometer(sim.speed_mps, sim.params.seed, mparams.odo_scale_sigma, mparams.odo_white_sigma_mps,
                       mparams.odo_seed)
    dr = dead_reckon(sim.epoch_time_s, v, sim.heading_meas_rad if heading_rad is None else heading_rad)
    return dead_reckoned_priors(win.pos_ecef_m, win.solved, dr, out)


def window_fix(sim, wls: Solution, cfg: dict) -> Solution:
    """``fgo_window_huber`` on the drive's uncorrected table: the 'window' prior's fixes."""
    from fgnlos.graph import run_graph

    return run_graph(_weighted(sim.ranges, cfg), "fgo_window_huber", cfg.get("graph") or {}, init=wls)


def _perceive_frames(sim, params, priors_ecef_m: np.ndarray, heading_rad: np.ndarray, progress: bool, max_age_s: float = 0.15,
                     workers: int = 1) -> list:
    """Algorithms 1-2 on the scan nearest each GNSS epoch, heights looked up at ``priors_ecef_m``.

    An epoch without a scan within ``max_age_s`` gets None (no detection there;
    the NLOS methods flag it in solution.csv's status). ``workers`` > 1 scans
    and perceives the epochs in that many forked processes (epochs are
    independent; the result is the same list)."""
    from fgnlos.lidar.workers import perceive_frames
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.lidar.heights import PointHeightList

    ids, lat, lon, h = sim.height_list
    heights = PointHeightList(np.asarray(lat), np.asarray(lon), np.asarray(h))
    # the LiDAR frame nearest each GNSS epoch; none within max_age_s -> None (a missing frame)
    k_scan, has_frame = nearest_frames(sim.lidar_times_s, sim.epoch_time_s, max_age_s)
    epochs = np.flatnonzero(has_frame)
    jobs = []
    for k in epochs:
        la, lo, hh = ecef_to_geodetic_rad(priors_ecef_m[k])
        jobs.append((int(k_scan[k]), float(heading_rad[k]), (float(np.degrees(la)), float(np.degrees(lo)), float(hh))))
    res = perceive_frames(sim.lidar_scan, sim.body_T_lidar, jobs, params, heights, workers, progress)
    out: list = [None] * sim.n_epochs
    for k, fac in zip(epochs, res):
        out[int(k)] = fac
    return out


def sim_heading_rad(sim, wls: Solution, source: str) -> np.ndarray:
    """Heading per epoch (clockwise from north) the perception uses: ``lidar.heading``.

    'ins' and 'estimate': the simulated INS yaw (with ``sim.noise.yaw_deg``);
    'truth': the true heading (only when asked); 'track': the course of the WLS fixes.
    """
    if source in ("estimate", "ins"):
        return sim.heading_meas_rad
    if source == "truth":
        return sim.heading_rad
    if source == "track":
        from .heading import track_heading_rad

        return track_heading_rad(sim.epoch_time_s, wls.pos_ecef_m)
    raise ConfigError("lidar.heading", f"must be one of {', '.join(HEADINGS)}, got {source!r}")


def load_sim(cfg: dict, needs: set[str], progress: bool = True) -> Drive:
    """Simulate the configured drive and set up the providers the methods need."""
    from fgnlos.gnss.wls import WlsParams, solve_wls
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.params import SimParams

    t0 = time.perf_counter()
    sp = SimParams.from_dict(cfg.get("sim") or {})
    sim = simulate_drive(sp)
    sim_s = time.perf_counter() - t0
    table = _weighted(sim.ranges, cfg)
    wls_params = WlsParams(max_gdop=float(cfg["gnss"]["max_gdop"]))
    t1 = time.perf_counter()
    wls = solve_wls(table, wls_params, method="wls", x0_ecef_m=sim.origin_ecef_m)
    wls.wall_s = time.perf_counter() - t1
    drive = Drive(f"sim-{sp.preset}-seed{sp.seed}", "sim", table, wls, sim.truth, 0.05, x0_ecef_m=sim.origin_ecef_m,
                  nav_origin_ecef_m=sim.origin_ecef_m, nlos_truth=NlosTruth(sim.labels.kind, sim.labels.delay_m),
                  source=sim, metrics_hook=_sim_metrics, outputs_hook=_sim_outputs)
    drive.preprocess_s["simulate_s"] = sim_s
    lcfg = cfg.get("lidar") or {}
    if "facades" in needs:
        from . import facade_source_name

        if facade_source_name(cfg) == "map":  # a building map replaces the simulator's facades,
            # queried by the loop's map methods at the estimator's linearisation point
            drive.facade_source, drive.facades = "map", None
        elif facade_source_name(cfg) == "lidar+map":  # the scans' facades aligned with and completed by the map
            from .lidar_map import sim_provider

            drive.facade_source, drive.facades = "lidar+map", sim_provider(sim, cfg, drive)
        else:
            drive.facade_source = "sim"
            drive.facades = lambda d, progress=True: perceive_drive(sim, d.wls, cfg, progress)[0]
            if lcfg.get("source", "scan") == "truth":
                drive.facade_anchor_ecef_m = sim.pos_ecef_m
    if "imu" in needs:
        drive.imu = _sim_imu_provider(sim, cfg)
    return drive


def _sim_imu_provider(sim, cfg: dict):
    """IMU from the drive's trajectory (``ins.imu: sim``, the default) or a CSV file; ``imu_T_antenna`` places it."""
    from fgnlos.ins.params import ins_section

    sec, src, so = ins_section(cfg)

    def provide(p):
        from fgnlos.ins.imu import ImuNoise, read_imu_csv

        if src != "sim":
            return read_imu_csv(src, p.imu_rate_hz)
        from fgnlos.sim.imu import simulate_imu

        sp = sim.params
        imu, _ = simulate_imu(sim.trajectory, (sp.origin_lat_deg, sp.origin_lon_deg, sp.origin_height_m), p.imu_T_antenna,
                              float(so["rate_hz"]), None if so["perfect"] else (p.noise if "noise" in sec else ImuNoise()),
                              seed=int(sp.seed) + int(so["seed_offset"]), earth_rotation=bool(so["earth_rotation"]))
        return imu

    return provide


def _sim_metrics(drive: Drive, applied: dict, cfg: dict, preprocess_s: dict) -> dict:
    """metrics.json entries of a simulated drive: simulation statistics, diffracted-row label split, delay errors."""
    from fgnlos.nlos.diagnosis import label_stats

    sim = drive.source
    out: dict = {"nlos_extra": {}}
    for corr, a in applied.items():
        rows = drive.table.usable
        out["nlos_extra"][correction_name(corr)] = label_stats(a.table.nlos.flag[rows], sim.labels.kind[rows], sim.labels.delay_m[rows])
        if a.weak is not None and corr in ("paper", "reflector"):
            # the rows called LOS but down-weighted as weak (NlosParams.weak_sigma_scale), by true path kind
            k = sim.labels.kind[a.weak]
            out["nlos_extra"][correction_name(corr)]["weak_rows"] = {
                "n": int(a.weak.sum()), **{sim.labels.KIND_NAMES[i]: int(np.sum(k == i)) for i in range(4)},
                "mean_true_delay_m": round(float(np.nanmean(sim.labels.delay_m[a.weak])), 3) if a.weak.any() else None}
    out["sim"] = {"stats": sim.stats(float(cfg["gnss"]["elev_mask_deg"])), "simulate_s": round(drive.preprocess_s["simulate_s"], 3),
                  "perception_s": round(preprocess_s.get("perception_s", 0.0), 3)}
    out["nlos_delay_error"] = _delay_errors(applied, sim, drive.table)
    return out


def correction_name(corr: str) -> str:
    """The WLS method of a correction (the name its NLOS detection statistics are reported under)."""
    return {"exclude": "wls_ne", "paper": "wls_nc", "reflector": "wls_nc_reflector"}.get(corr, corr)


def _sim_outputs(drive: Drive, out_dir: Path, applied: dict, facades, figures: bool) -> list:
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    if figures:
        write_sim_figures(out_dir, applied, facades)
    drive.source.write(out_dir)
    return []


def _delay_errors(applied, sim, table) -> dict:
    """Error of the applied NLOS corrections against the true extra path on corrected true-NLOS rows,
    plus ``by_kind`` (LOS = false corrections, single, double, diffracted)."""
    from fgnlos.nlos.diagnosis import correction_errors

    out = {}
    truth = sim.labels.delay_m
    for corr, a in applied.items():
        if corr not in ("paper", "reflector"):
            continue
        rows = a.corrected & (sim.labels.kind != 0)
        if not rows.any():
            out[corr] = {"n": 0}
            continue
        e = a.table.nlos.delay_m[rows] - truth[rows]
        out[corr] = {"n": int(rows.sum()), "mean_m": round(float(np.mean(e)), 3), "mae_m": round(float(np.mean(np.abs(e))), 3),
                     "rmse_m": round(float(np.sqrt(np.mean(e**2))), 3),
                     "by_kind": correction_errors(a, sim.labels.kind, truth)}
    return out


def write_sim_figures(out_dir: Path, applied: dict, facades) -> None:
    """Paper Figure 5 skyplots for a few epochs of a simulated drive."""
    if not applied or facades is None:
        return
    from fgnlos.nlos.figures import save_skyplot_strip

    a = applied.get("paper") or next(iter(applied.values()))
    n = a.table.n_epochs
    epochs = sorted(set(int(k) for k in np.linspace(0, n - 1, 6)))
    save_skyplot_strip(Path(out_dir) / "skyplots.png", a, facades, epochs)


def keep_correction_in_band(applied, base: RangeTable, elev_lo_rad: float, elev_hi_rad: float) -> RangeTable:
    """Paper section 5.4's manual test: NLOS handling kept only for rows with elevation in [lo, hi).

    ``applied`` is the NlosApplied of ``base`` (the weighted, uncorrected
    table given to ``apply_nlos``). Rows outside the band get back
    everything of ``base`` (pseudorange, sigma, usable, no delay, no flag),
    so only in-band rows differ from ``base``.
    """
    t = applied.table.take(np.arange(len(applied.table.epoch_idx)))
    out = ~((base.elev_rad >= elev_lo_rad) & (base.elev_rad < elev_hi_rad))
    t.pseudorange_m[out] = base.pseudorange_m[out]
    t.sigma_m[out] = base.sigma_m[out]
    t.usable[out] = base.usable[out]
    t.nlos.delay_m[out] = 0.0
    t.nlos.flag[out] = False
    return t
