"""The pipeline: compose the stages from a config and write the run outputs.

Stages (one package each): ``gnss`` (RINEX -> RangeTable -> WLS), ``lidar``
(scans -> facades), ``nlos`` (facades + satellites -> labels, corrections),
``graph`` (GTSAM estimators), ``sim`` (simulated drives with truth),
``evaluation`` (truth, metrics, outputs, figures). This module only wires
them; it holds no algorithm.
"""

from __future__ import annotations

import logging
import platform
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgnlos.config import dataclass_from_dict
from fgnlos.errors import ConfigError, InputError
from fgnlos.evaluation.metrics import ErrorSeries, error_stats, errors_against_truth, nlos_detection_stats
from fgnlos.evaluation.outputs import write_json, write_solution_csv
from fgnlos.gnss.gpstime import gps_s_to_week_tow
from fgnlos.gnss.types import RangeTable, Solution, Truth

log = logging.getLogger(__name__)


@dataclass
class RunResult:
    dataset: str
    solutions: list[Solution]
    errors: dict[str, ErrorSeries]
    metrics: dict
    table: RangeTable | None = None
    truth: Truth | None = None
    extras: dict = field(default_factory=dict)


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


def _check_file(path, key: str) -> Path:
    if path in (None, ""):
        raise ConfigError(key, "is required for this job")
    p = Path(path)
    if not p.exists():
        raise InputError(p, f"does not exist (config key '{key}')")
    return p


def load_rinex_drive(cfg: dict):
    """Read obs, nav and truth of a RINEX drive and build its RangeTable + WLS."""
    from fgnlos.evaluation.truth import read_truth
    from fgnlos.gnss.measurements import build_range_table
    from fgnlos.gnss.rinex_nav import read_nav
    from fgnlos.gnss.rinex_obs import read_obs
    from fgnlos.gnss.wls import WlsParams

    d = cfg["data"]
    obs_path = _check_file(d["obs"], "data.obs")
    if not d["nav"]:
        raise ConfigError("data.nav", "at least one navigation file is required")
    nav_paths = [_check_file(p, "data.nav") for p in d["nav"]]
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
        truth = read_truth(_check_file(d["truth"], "data.truth"), d["truth_format"])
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


def solve_methods(cfg: dict, table: RangeTable, wls: Solution, extras: dict | None = None, progress: bool = True) -> list[Solution]:
    """Run every method the config lists on one RangeTable."""
    from tqdm import tqdm

    methods = list(cfg["methods"])
    if not methods:
        raise ConfigError("methods", "no method listed")
    if (cfg.get("map") or {}).get("buildings"):
        from fgnlos.nlos.map_methods import check_map_methods

        check_map_methods(cfg)
    out: list[Solution] = []
    bar = tqdm(methods, desc="methods", disable=not progress or len(methods) < 2, leave=False, delay=2.0)
    for m in bar:
        bar.set_postfix_str(m)
        t0 = time.perf_counter()
        if _is_map_method(cfg, m):
            from fgnlos.nlos.map_methods import facade_map, solve_map_method

            sol = solve_map_method(cfg, table, wls, m, facade_map(cfg, extras))
        elif m == "wls":
            sol = wls
        elif m.startswith("fgo_"):
            from fgnlos.graph import run_graph

            sol = run_graph(table, m, cfg.get("graph") or {}, init=wls)
        elif m.startswith("wls_"):
            sol = _nlos_wls(cfg, table, m, extras)
        else:
            raise ConfigError("methods", f"unknown method '{m}'")
        if not sol.wall_s:
            sol.wall_s = time.perf_counter() - t0
        log.info("method %s: %d/%d epochs solved in %.3f s", m, int(sol.solved.sum()), len(sol.solved), sol.wall_s)
        out.append(sol)
    return out


def _is_map_method(cfg, method):
    from fgnlos.nlos.map_methods import is_map_method

    return is_map_method(cfg, method)


def _nlos_wls(cfg, table, method, extras):
    if not extras or "nlos_tables" not in extras:
        raise ConfigError("methods", f"method '{method}' needs NLOS labels from LiDAR (a simulated drive or a drive with scans); this drive has none")
    from fgnlos.gnss.wls import WlsParams, solve_wls

    t = extras["nlos_tables"].get(method)
    if t is None:
        raise ConfigError("methods", f"unknown NLOS method '{method}'")
    return solve_wls(t, WlsParams(max_gdop=float(cfg["gnss"]["max_gdop"])), method=method)


def evaluate(dataset: str, solutions: list[Solution], truth: Truth | None, tolerance_s: float, table: RangeTable | None = None, nlos_labels: dict | None = None) -> tuple[dict, dict]:
    errors: dict[str, ErrorSeries] = {}
    metrics: dict = {"dataset": dataset, "epochs_truth": 0, "methods": {}}
    if truth is not None and solutions:
        t = solutions[0].epoch_time_s
        from fgnlos.evaluation.truth import match_truth

        epochs_truth = int(np.sum(match_truth(t, truth, tolerance_s) >= 0))
        if epochs_truth == 0:
            raise InputError(truth.source, f"no truth record within {tolerance_s} s of any solved epoch (no time overlap)")
        metrics["epochs_truth"] = epochs_truth
        log.info("evaluation: %d solved epochs within %.3f s of a truth record", epochs_truth, tolerance_s)
        for sol in solutions:
            errors[sol.method] = errors_against_truth(sol, truth, tolerance_s)
            metrics["methods"][sol.method] = error_stats(errors[sol.method], epochs_truth, sol.wall_s)
    else:
        for sol in solutions:
            metrics["methods"][sol.method] = {"epochs_solved": int(sol.solved.sum()), "wall_s": round(sol.wall_s, 4)}
    if nlos_labels:
        metrics["nlos"] = {m: nlos_detection_stats(det, tru) for m, (det, tru) in nlos_labels.items()}
    return errors, metrics


def write_outputs(out_dir: Path, cfg: dict, result: RunResult, figures: bool = True, written: list | None = None) -> list[Path]:
    """Write the run's files, metrics.json last; ``written`` (if given) is filled as files land."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = [] if written is None else written
    write_solution_csv(out_dir / "solution.csv", result.solutions, result.errors)
    written.append(out_dir / "solution.csv")
    write_json(out_dir / "config_used.json", {"config": cfg, "software": software_versions()})
    written.append(out_dir / "config_used.json")
    if figures and cfg["output"]["figures"]:
        from fgnlos.evaluation.figures import plot_errors, plot_track

        if result.errors:
            plot_errors(out_dir / "errors.png", result.solutions, result.errors, title=result.dataset)
            written.append(out_dir / "errors.png")
        origin = None
        if result.table is not None and np.isfinite(result.table.ref_pos_ecef_m).any():
            origin = np.nanmedian(result.table.ref_pos_ecef_m, axis=0)
        if origin is not None:
            plot_track(out_dir / "track.png", result.solutions, result.truth, origin, title=result.dataset)
            written.append(out_dir / "track.png")
    from fgnlos.io import write_exports, write_report

    written += write_exports(out_dir, result.solutions, result.truth, result.dataset)
    written.append(write_report(out_dir, cfg, result, software_versions()))
    # metrics.json last: its presence means the run completed
    write_json(out_dir / "metrics.json", result.metrics)
    written.append(out_dir / "metrics.json")
    log.info("outputs: %d files in %s", len(written), out_dir)
    log.debug("outputs: %s", ", ".join(p.name for p in written))
    return written


def software_versions() -> dict:
    import importlib.metadata as md

    out = {"python": platform.python_version()}
    for pkg in ("fgnlos", "numpy", "scipy", "gtsam", "open3d-cpu", "pymap3d"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def run_config(cfg: dict, out_dir: Path | None, progress: bool = True, written: list | None = None) -> RunResult:
    kind = cfg.get("kind", "rinex")
    log.info("job: dataset %s, kind %s, methods %s", cfg.get("dataset") or "-", kind, ", ".join(cfg.get("methods") or []))
    if kind == "rinex":
        obs, nav, table, wls, truth = load_rinex_drive(cfg)
        extras: dict = {}
        for w in obs.warnings:
            print(f"warning: {w}")
        sols = solve_methods(cfg, table, wls, extras, progress)
        errors, metrics = evaluate(cfg["dataset"] or Path(cfg["data"]["obs"]).name, sols, truth, float(cfg["data"]["truth_tolerance_s"]), table)
        if (cfg.get("map") or {}).get("buildings"):
            from fgnlos.nlos.map_methods import map_subsets

            metrics["subsets"] = map_subsets(cfg, table, truth, sols, errors, metrics["epochs_truth"], extras)
        result = RunResult(cfg["dataset"], sols, errors, metrics, table, truth, extras)
    elif kind == "sim":
        from fgnlos.pipeline_sim import run_sim_config, write_sim_figures

        result = run_sim_config(cfg, progress)
        if out_dir is not None and cfg["output"]["figures"]:
            Path(out_dir).mkdir(parents=True, exist_ok=True)
            write_sim_figures(Path(out_dir), result)
            result.extras["sim"].write(out_dir)
    elif kind == "smartloc":
        from fgnlos.io.smartloc import load_smartloc_drive

        table, wls, truth = load_smartloc_drive(cfg)
        sols = _solve_smartloc(cfg, table, wls, progress)
        errors, metrics = evaluate(cfg["dataset"] or Path(cfg["data"]["input"]).name, sols, truth, float(cfg["data"]["truth_tolerance_s"]), table)
        result = RunResult(cfg["dataset"], sols, errors, metrics, table, truth)
    else:
        raise ConfigError("kind", f"unknown job kind '{kind}' (rinex, sim, smartloc)")
    if out_dir is not None:
        if kind == "rinex" and (cfg.get("map") or {}).get("buildings") and cfg["output"]["figures"]:
            from fgnlos.nlos.map_figures import write_map_figures

            write_map_figures(Path(out_dir), cfg, result, written)
        write_outputs(Path(out_dir), cfg, result, written=written)
    return result


def _solve_smartloc(cfg: dict, table: RangeTable, wls: Solution, progress: bool) -> list[Solution]:
    """The smartloc job's methods: ``graph.odometry`` adds the odom3 rows to fgo_window*/fgo_batch*.

    The ``odometry*`` keys are taken out of the ``graph`` section before it
    reaches GraphParams (see :func:`fgnlos.io.odometry.split_graph_config`);
    every other method runs through :func:`solve_methods` unchanged.
    """
    from fgnlos.io.odometry import split_graph_config

    graph, odo_params = split_graph_config(cfg.get("graph"))
    cfg = {**cfg, "graph": graph}
    if odo_params is None:
        return solve_methods(cfg, table, wls, {}, progress)
    from fgnlos.io.odometry import OdometrySource, read_odometry

    odometry = read_odometry(cfg["data"]["input"])
    if odometry.n < 2:
        print(f"warning: {cfg['data']['input']}: graph.odometry is true but the file has {odometry.n} odom3 lines; graphs run without odometry")
        return solve_methods(cfg, table, wls, {}, progress)
    sols = []
    for m in cfg["methods"]:
        if not (m.startswith("fgo_window") or m.startswith("fgo_batch")):
            sols += solve_methods({**cfg, "methods": [m]}, table, wls, {}, False)
            continue
        from fgnlos.graph import run_graph_detailed

        t0 = time.perf_counter()
        src = OdometrySource(odometry, table.epoch_time_s, wls.pos_ecef_m, odo_params)
        sol = run_graph_detailed(table, m, graph, init=wls, extra_sources=[src]).solution
        sol.wall_s = time.perf_counter() - t0
        n = src.n_rows.sum(axis=0)
        log.info("method %s: odometry rows: %d speed/standstill, %d turn, %d vertical; %d/%d epochs solved in %.3f s",
                 m, n[0], n[1], n[2], int(sol.solved.sum()), len(sol.solved), sol.wall_s)
        sols.append(sol)
    return sols


def format_table(metrics: dict) -> str:
    """The comparison table printed at the end of a run."""
    cols = [("epochs_solved", "solved", "{:d}"), ("availability", "avail", "{:.1%}"), ("h_mean_m", "2D mean", "{:.2f}"),
            ("h_rmse_m", "2D RMSE", "{:.2f}"), ("h_p95_m", "2D p95", "{:.2f}"), ("d3_rmse_m", "3D RMSE", "{:.2f}"),
            ("up_mean_m", "up mean", "{:+.2f}"), ("wall_s", "wall s", "{:.3f}")]
    lines = [f"{metrics.get('dataset', '')}: {metrics.get('epochs_truth', 0)} epochs with truth"]
    head = f"{'method':<28}" + "".join(f"{c[1]:>10}" for c in cols)
    lines.append(head)
    for name, m in metrics["methods"].items():
        row = f"{name:<28}"
        for key, _, fmt in cols:
            v = m.get(key)
            row += f"{(fmt.format(v) if v is not None else '-'):>10}"
        lines.append(row)
    if "nlos" in metrics:
        lines.append("NLOS detection (rows): " + "; ".join(
            f"{k}: precision {v['precision'] if v['precision'] is None else round(v['precision'], 3)}, recall {v['recall'] if v['recall'] is None else round(v['recall'], 3)}, accuracy {v['accuracy']:.3f}"
            for k, v in metrics["nlos"].items()))
    return "\n".join(lines)


__all__ = ["run_config", "format_table", "write_outputs", "RunResult", "load_rinex_drive", "evaluate"]
