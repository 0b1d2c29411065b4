"""The full LiDAR -> NLOS -> estimator chain on a simulated drive with known truth.

Per GNSS epoch: the simulated HDL-32E scan is segmented into building
facades (``fgnlos.lidar``, Algorithms 1-2) using the *measured* heading (with
``sim.noise.yaw_deg``), the exported building height list (with
``sim.noise.building_height_m``) and the previous WLS fix; NLOS detection and
correction (``fgnlos.nlos``, Algorithm 3, eq. 7-9 and the reflector-aware
model) turn the RangeTable into one table per method; WLS and the GTSAM
graphs solve them. Nothing here looks at the simulation's truth except the
evaluation (positions, NLOS labels) and the optional ``lidar.source: truth``
switch that replaces perception by the city's exact facades (to separate
perception errors from NLOS-model errors).
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.gnss.types import RangeTable, Solution

NLOS_METHOD_CORRECTION = {"wls_ne": "exclude", "wls_nc": "paper", "wls_nc_reflector": "reflector"}
PERCEPTION_KEYS = ("source", "mode", "params", "prior", "map_s", "map", "max_age_s")
NO_FRAME_STATUS = "degraded: no LiDAR frame within lidar.max_age_s, NLOS not checked"
PRIORS = ("wls", "window")
# Evaluation only (``python -m fgnlos.nlos.map_eval``): when a dict, perceive_drive keeps the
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
    if t.nlos_delay_m is None:
        t.nlos_delay_m = np.zeros(len(t.epoch_idx))
    if t.nlos_flag is None:
        t.nlos_flag = np.zeros(len(t.epoch_idx), bool)
    return t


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
    """
    from fgnlos.config import dataclass_from_dict
    from fgnlos.lidar.perception import PerceptionParams
    from fgnlos.nlos.facade_map import FacadeMapParams, map_facades

    lcfg = cfg.get("lidar") or {}
    unknown = set(lcfg) - set(PERCEPTION_KEYS)
    if unknown:
        raise ConfigError(f"lidar.{sorted(unknown)[0]}", f"no such config key (known: {', '.join(PERCEPTION_KEYS)})")
    source = lcfg.get("source", "scan")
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
    n = sim.n_epochs
    t0 = time.perf_counter()
    if source == "truth":
        return [sim.truth_facades(k) for k in range(n)], time.perf_counter() - t0
    if source != "scan":
        raise ConfigError("lidar.source", f"must be 'scan' or 'truth', got {source!r}")
    params = dataclass_from_dict(PerceptionParams, lcfg.get("params") or {}, "lidar.params")
    try:
        max_age_s = float(lcfg.get("max_age_s", 0.15))
    except (TypeError, ValueError):
        max_age_s = float("nan")
    if not (np.isfinite(max_age_s) and max_age_s >= 0):
        raise ConfigError("lidar.max_age_s", f"must be a number of seconds >= 0, got {lcfg.get('max_age_s')!r}")
    key = None
    if FRAME_CACHE is not None:
        import json

        key = (json.dumps(sim.params.to_dict(), sort_keys=True, default=str), prior, repr(params),
               json.dumps(cfg.get("graph") or {}, sort_keys=True, default=str), repr(mparams) if prior == "window" else "")
    if key is not None and key in FRAME_CACHE:
        frames = FRAME_CACHE[key]
    else:
        priors = _height_priors(sim, wls, cfg, prior, mparams)
        frames = _perceive_frames(sim, params, priors, progress, max_age_s)
        if key is not None:
            FRAME_CACHE[key] = frames
    if map_s > 0:
        # a missing frame contributes nothing new, but the map still carries the remembered facades
        from fgnlos.lidar.types import Facades

        frames = [Facades.empty() if f is None else f for f in frames]
        frames = map_facades(frames, sim.epoch_time_s, sim.speed_mps, sim.heading_meas_rad, mparams, sim.params.seed)
    return frames, time.perf_counter() - t0


def _height_priors(sim, wls: Solution, cfg: dict, prior: str, mparams) -> np.ndarray:
    """(n,3) ECEF receiver prior per epoch for the height lookup (``perceive_drive`` doc)."""
    n = sim.n_epochs
    out = np.empty((n, 3))
    last_fix = None
    for k in range(n):
        if wls.solved[k]:
            last_fix = wls.pos_ecef_m[k]
        out[k] = last_fix if last_fix is not None else sim.origin_ecef_m  # prior: previous fix (Algorithm 2)
    if prior == "wls":
        return out
    from fgnlos.frames import ecef_R_enu
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.graph import run_graph
    from fgnlos.nlos.facade_map import dead_reckon, noisy_odometer

    win = run_graph(_weighted(sim.ranges, cfg), "fgo_window_huber", cfg.get("graph") or {}, init=wls)
    v = noisy_odometer(sim.speed_mps, sim.params.seed, mparams.odo_scale_sigma, mparams.odo_white_sigma_mps,
                       mparams.odo_seed)
    dr = dead_reckon(sim.epoch_time_s, v, sim.heading_meas_rad)
    ok = win.solved
    for k in range(1, n):
        if ok[k - 1]:
            la, lo, _ = ecef_to_geodetic_rad(win.pos_ecef_m[k - 1])
            step = np.r_[dr[k] - dr[k - 1], 0.0]
            out[k] = win.pos_ecef_m[k - 1] + ecef_R_enu(float(la), float(lo)) @ step
    return out


def nearest_frames(frame_times_s, epoch_times_s, max_age_s: float):
    """Index of the frame nearest each epoch and whether it is within ``max_age_s``."""
    ft = np.asarray(frame_times_s, dtype=float)
    et = np.asarray(epoch_times_s, dtype=float)
    if len(ft) == 0:
        return np.zeros(len(et), int), np.zeros(len(et), bool)
    k = np.clip(np.searchsorted(ft, et), 1, max(len(ft) - 1, 1)) if len(ft) > 1 else np.zeros(len(et), int)
    if len(ft) > 1:
        k = np.where(np.abs(ft[k - 1] - et) <= np.abs(ft[k] - et), k - 1, k)
    return k, np.abs(ft[k] - et) <= max_age_s


def _perceive_frames(sim, params, priors_ecef_m: np.ndarray, progress: bool, max_age_s: float = 0.15) -> list:
    """Algorithms 1-2 on the scan nearest each GNSS epoch, heights looked up at ``priors_ecef_m``.

    An epoch without a scan within ``max_age_s`` gets None (no detection there;
    the NLOS methods flag it in solution.csv's status)."""
    from tqdm import tqdm

    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.lidar.heights import PointHeightList
    from fgnlos.lidar.perception import detect_facades
    from fgnlos.lidar.transform import SensorPose

    ids, lat, lon, h = sim.height_list
    heights = PointHeightList(np.asarray(lat), np.asarray(lon), np.asarray(h))
    # the LiDAR frame nearest each GNSS epoch; none within max_age_s -> None (a missing frame)
    k_scan, has_frame = nearest_frames(sim.lidar_times_s, sim.epoch_time_s, max_age_s)
    out = []
    for k in tqdm(range(sim.n_epochs), desc="perception", disable=not progress, leave=False):
        if not has_frame[k]:
            out.append(None)
            continue
        la, lo, hh = ecef_to_geodetic_rad(priors_ecef_m[k])
        pose = SensorPose(heading_rad=float(sim.heading_meas_rad[k]), body_T_lidar=sim.body_T_lidar)
        fac, _, _ = detect_facades(sim.lidar_scan(int(k_scan[k])), params, pose=pose, height_list=heights,
                                   receiver_llh=(float(np.degrees(la)), float(np.degrees(lo)), float(hh)))
        out.append(fac)
    return out


def run_sim_config(cfg: dict, progress: bool = True):
    """Simulate, perceive, detect/correct NLOS, solve every listed method, evaluate."""
    from fgnlos.gnss.wls import WlsParams, solve_wls
    from fgnlos.nlos import NlosParams, apply_nlos
    from fgnlos.pipeline import RunResult, evaluate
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
    methods = list(cfg["methods"])
    needs_nlos = [m for m in methods if m in NLOS_METHOD_CORRECTION or _split_nlos_suffix(m)[1] is not None]
    facades, perception_s = (None, 0.0)
    if needs_nlos:
        facades, perception_s = perceive_drive(sim, wls, cfg, progress)
    ncfg = dict(cfg.get("nlos") or {})
    mode = ncfg.pop("mode", "skyplot")
    position_dependent = _as_bool(ncfg.pop("position_dependent", False), "nlos.position_dependent")
    nparams = NlosParams.from_dict(ncfg, prefix="nlos")
    if position_dependent and (cfg.get("lidar") or {}).get("source", "scan") != "truth":
        # LiDAR facades are measured relative to the antenna: anchoring them at an erroneous
        # prior and letting the delay follow the estimate feeds the prior's error back
        # (fgnlos.nlos.graph_factor docstring); only world-fixed planes make it consistent
        raise ConfigError("nlos.position_dependent", "needs world-anchored facades: set lidar.source: truth")
    applied: dict[str, object] = {}

    def nlos_table(correction):
        if correction not in applied:
            applied[correction] = apply_nlos(table, facades, correction, nparams, mode=mode)
        return applied[correction]

    sols: list[Solution] = []
    for m in methods:
        t_m = time.perf_counter()
        if m == "wls":
            sol = wls
        elif m in NLOS_METHOD_CORRECTION:
            a = nlos_table(NLOS_METHOD_CORRECTION[m])
            sol = solve_wls(a.table, wls_params, method=m, x0_ecef_m=sim.origin_ecef_m)
            if m == "wls_ne":
                # exclusion: an epoch left with too few satellites is unavailable (paper Tables 2-3)
                sol.pos_ecef_m[~a.available] = np.nan
        elif m.startswith("fgo_window_ins"):
            from fgnlos.ins.pipeline import run_ins_sim

            base, corr = _split_nlos_suffix(m)
            sol = run_ins_sim(sim, table if corr is None else nlos_table(corr).table, base, cfg, wls)
            sol.method = m
        elif m.startswith("fgo_"):
            from fgnlos.graph import run_graph

            base, corr = _split_nlos_suffix(m)
            t = table if corr is None else nlos_table(corr).table
            if corr == "reflector" and position_dependent:
                sol = _run_graph_position_dependent(nlos_table(corr), base, cfg.get("graph") or {}, wls, sim)
            else:
                sol = run_graph(t, base, cfg.get("graph") or {}, init=wls)
            sol.method = m
        else:
            raise ConfigError("methods", f"unknown method '{m}' for a simulated drive")
        if m != "wls":
            sol.wall_s = time.perf_counter() - t_m
        corr = NLOS_METHOD_CORRECTION.get(m) or (_split_nlos_suffix(m)[1] if m.startswith("fgo_") else None)
        if corr is not None:
            a = nlos_table(corr)
            sol.n_nlos = a.n_nlos.astype(int)
            sol.n_corrected = a.n_corrected.astype(int)
            if facades is not None:
                # nothing silently wrong: an epoch whose NLOS could not be checked says so
                missing = np.array([f is None for f in facades])
                status = np.asarray(sol.status, dtype=object)
                for k in np.nonzero(missing & (status == ""))[0]:
                    status[k] = NO_FRAME_STATUS
                sol.status = status
        sols.append(sol)

    from fgnlos.nlos.diagnosis import label_stats

    labels_truth = sim.labels.kind != 0
    nlos_labels, extra_labels = {}, {}
    for corr, a in applied.items():
        rows = table.usable
        name = {"exclude": "wls_ne", "paper": "wls_nc", "reflector": "wls_nc_reflector"}.get(corr, corr)
        nlos_labels[name] = (a.table.nlos_flag[rows], labels_truth[rows])
        # precision/recall/accuracy stay over all non-LOS rows; diffracted rows (cm delays)
        # are split out so that recall over reflected rows can be read beside them
        extra_labels[name] = label_stats(a.table.nlos_flag[rows], sim.labels.kind[rows])
    dataset = f"sim-{sp.preset}-seed{sp.seed}"
    errors, metrics = evaluate(dataset, sols, sim.truth, 0.05, table, nlos_labels)
    for name, extra in extra_labels.items():
        metrics["nlos"][name].update(extra)
    if position_dependent:
        metrics["nlos_position_dependent"] = True
    metrics["sim"] = {"stats": sim.stats(float(cfg["gnss"]["elev_mask_deg"])), "simulate_s": round(sim_s, 3),
                      "perception_s": round(perception_s, 3)}
    metrics["nlos_delay_error"] = _delay_errors(applied, sim, table)
    result = RunResult(dataset, sols, errors, metrics, table, sim.truth, extras={"sim": sim, "applied": applied, "facades": facades})
    return result


def _split_nlos_suffix(method: str):
    """Graph method with an NLOS tag -> (graph method, correction).

    'fgo_window_nc_huber' -> ('fgo_window_huber', 'paper');
    'fgo_window_nc_reflector_huber' -> ('fgo_window_huber', 'reflector');
    'fgo_window_ne_huber' -> ('fgo_window_huber', 'exclude'); no tag -> (method, None).
    """
    parts = method.split("_")
    head, tail = parts[:2], parts[2:]
    corr = None
    if "reflector" in tail and "nc" in tail:
        corr = "reflector"
        tail = [p for p in tail if p not in ("nc", "reflector")]
    elif "nc" in tail:
        corr = "paper"
        tail = [p for p in tail if p != "nc"]
    elif "ne" in tail:
        corr = "exclude"
        tail = [p for p in tail if p != "ne"]
    return "_".join(head + tail), corr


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
        e = a.table.nlos_delay_m[rows] - truth[rows]
        out[corr] = {"n": int(rows.sum()), "mean_m": round(float(np.mean(e)), 3), "mae_m": round(float(np.mean(np.abs(e))), 3),
                     "rmse_m": round(float(np.sqrt(np.mean(e**2))), 3),
                     "by_kind": correction_errors(a, sim.labels.kind, truth)}
    return out


def _as_bool(v, key: str) -> bool:
    if isinstance(v, bool):
        return v
    s = str(v).strip().lower()
    if s in ("true", "1", "yes", "on"):
        return True
    if s in ("false", "0", "no", "off"):
        return False
    raise ConfigError(key, f"must be true or false, got {v!r}")


def _run_graph_position_dependent(applied, method: str, graph_cfg: dict, wls: Solution, sim) -> Solution:
    """Graph with the reflected rows as mirrored-satellite factors (delay follows the estimate).

    The facades of ``lidar.source: truth`` are the city's planes expressed at the true
    antenna (``SimDrive.truth_facades``), so that antenna position is only the anchor that
    puts the map's planes back into ECEF (world-fixed planes), not an input to the estimate.
    The Earth-rotation adjustment is evaluated at the WLS fix (constant to < 0.2 mm over
    20 m, graph_factor docstring).
    """
    from fgnlos.graph import run_graph_detailed
    from fgnlos.graph.params import resolve_params
    from fgnlos.nlos.graph_factor import nlos_factor_rows
    from fgnlos.nlos.graph_source import MirroredNlosSource

    t = applied.table
    prior = np.where(np.isfinite(wls.pos_ecef_m).all(axis=1)[:, None], wls.pos_ecef_m, t.ref_pos_ecef_m)
    rows = nlos_factor_rows(applied, anchor_ecef_m=sim.pos_ecef_m, rx_prior_ecef_m=prior)
    src = MirroredNlosSource(rows, len(t.epoch_idx), resolve_params(method, graph_cfg))
    return run_graph_detailed(t, method, graph_cfg, init=wls, extra_sources=[src]).solution


def write_sim_figures(out_dir: Path, result) -> None:
    """Paper Figure 5 skyplots for a few epochs of a simulated drive."""
    applied = result.extras.get("applied") or {}
    facades = result.extras.get("facades")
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
    t.nlos_delay_m[out] = 0.0
    t.nlos_flag[out] = False
    return t


def perceive_variants(sim, wls: Solution, cfg: dict, headings_rad: list, height_lists: list,
                      progress: bool = False) -> tuple[list, float]:
    """Facades per epoch for several (measured heading, height list) variants of one drive.

    The sensitivity studies (paper Tables 6-7) change only the INS yaw or the
    building height list, never the scan: each epoch is scanned once and
    perceived once per variant. ``headings_rad[i]`` is (n_epochs,) clockwise
    from north, ``height_lists[i]`` a SimDrive.height_list tuple. Returns
    (one facade list per variant, wall time [s]).
    """
    from tqdm import tqdm

    from fgnlos.config import dataclass_from_dict
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.lidar.heights import PointHeightList
    from fgnlos.lidar.perception import PerceptionParams, detect_facades
    from fgnlos.lidar.transform import SensorPose

    if len(headings_rad) != len(height_lists):
        raise ValueError("perceive_variants: one heading series per height list")
    lcfg = cfg.get("lidar") or {}
    params = dataclass_from_dict(PerceptionParams, lcfg.get("params") or {}, "lidar.params")
    lists = [PointHeightList(np.asarray(la), np.asarray(lo), np.asarray(h)) for _, la, lo, h in height_lists]
    k_scan = np.clip(np.searchsorted(sim.lidar_times_s, sim.epoch_time_s), 0, len(sim.lidar_times_s) - 1)
    t0 = time.perf_counter()
    out = [[] for _ in lists]
    last_fix = None
    for k in tqdm(range(sim.n_epochs), desc="perception", disable=not progress, leave=False):
        if wls.solved[k]:
            last_fix = wls.pos_ecef_m[k]
        fix = last_fix if last_fix is not None else sim.origin_ecef_m  # prior: previous fix (Algorithm 2)
        la, lo, hh = ecef_to_geodetic_rad(fix)
        llh = (float(np.degrees(la)), float(np.degrees(lo)), float(hh))
        scan = sim.lidar_scan(int(k_scan[k]))
        for i, heights in enumerate(lists):
            pose = SensorPose(heading_rad=float(headings_rad[i][k]), body_T_lidar=sim.body_T_lidar)
            fac, _, _ = detect_facades(scan, params, pose=pose, height_list=heights, receiver_llh=llh)
            out[i].append(fac)
    return out, time.perf_counter() - t0
