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
PERCEPTION_KEYS = ("source", "mode", "params")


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
    """Facades (antenna ENU) per GNSS epoch from the simulated scans, and the time spent [s]."""
    from tqdm import tqdm

    lcfg = cfg.get("lidar") or {}
    unknown = set(lcfg) - set(PERCEPTION_KEYS)
    if unknown:
        raise ConfigError(f"lidar.{sorted(unknown)[0]}", f"no such config key (known: {', '.join(PERCEPTION_KEYS)})")
    source = lcfg.get("source", "scan")
    n = sim.n_epochs
    t0 = time.perf_counter()
    if source == "truth":
        return [sim.truth_facades(k) for k in range(n)], time.perf_counter() - t0
    if source != "scan":
        raise ConfigError("lidar.source", f"must be 'scan' or 'truth', got {source!r}")
    from fgnlos.config import dataclass_from_dict
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.lidar.heights import PointHeightList
    from fgnlos.lidar.perception import PerceptionParams, detect_facades
    from fgnlos.lidar.transform import SensorPose

    params = dataclass_from_dict(PerceptionParams, lcfg.get("params") or {}, "lidar.params")
    ids, lat, lon, h = sim.height_list
    heights = PointHeightList(np.asarray(lat), np.asarray(lon), np.asarray(h))
    # the LiDAR frame closest to each GNSS epoch (simulated scans are taken at GNSS epochs by default)
    k_scan = np.clip(np.searchsorted(sim.lidar_times_s, sim.epoch_time_s), 0, len(sim.lidar_times_s) - 1)
    out = []
    last_fix = None
    for k in tqdm(range(n), desc="perception", disable=not progress, leave=False):
        if wls.solved[k]:
            last_fix = wls.pos_ecef_m[k]
        fix = last_fix if last_fix is not None else sim.origin_ecef_m  # prior: previous fix (Algorithm 2)
        la, lo, hh = ecef_to_geodetic_rad(fix)
        pose = SensorPose(heading_rad=float(sim.heading_meas_rad[k]), body_T_lidar=sim.body_T_lidar)
        fac, _, _ = detect_facades(sim.lidar_scan(int(k_scan[k])), params, pose=pose, height_list=heights,
                                   receiver_llh=(float(np.degrees(la)), float(np.degrees(lo)), float(hh)))
        out.append(fac)
    return out, time.perf_counter() - t0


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
    nparams = NlosParams.from_dict(ncfg, prefix="nlos")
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
        elif m.startswith("fgo_"):
            from fgnlos.graph import run_graph

            base, corr = _split_nlos_suffix(m)
            t = table if corr is None else nlos_table(corr).table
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
        sols.append(sol)

    labels_truth = sim.labels.kind != 0
    nlos_labels = {}
    for corr, a in applied.items():
        rows = table.usable
        name = {"exclude": "wls_ne", "paper": "wls_nc", "reflector": "wls_nc_reflector"}.get(corr, corr)
        nlos_labels[name] = (a.table.nlos_flag[rows], labels_truth[rows])
    dataset = f"sim-{sp.preset}-seed{sp.seed}"
    errors, metrics = evaluate(dataset, sols, sim.truth, 0.05, table, nlos_labels)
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
    """Error of the applied NLOS corrections against the true extra path, on true single-bounce NLOS rows."""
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
                     "rmse_m": round(float(np.sqrt(np.mean(e**2))), 3)}
    return out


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
