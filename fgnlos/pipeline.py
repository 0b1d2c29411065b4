"""The pipeline: a config -> validated job -> drive -> the one loop -> run outputs.

Stages (one package each): ``gnss`` (RINEX -> RangeTable -> WLS), ``lidar``
(scans -> facades), ``nlos`` (facades + satellites -> labels, corrections),
``graph`` and ``ins`` (GTSAM estimators), ``sim`` (simulated drives with
truth), ``evaluation`` (truth, metrics, outputs, figures). A drive
(:mod:`fgnlos.drives`) is one GNSS source plus its providers; the loop
(:mod:`fgnlos.run`) runs the configured methods (:mod:`fgnlos.methods`) on
it. This module validates, runs and writes; it holds no algorithm.
"""

from __future__ import annotations

import functools
import logging
import platform
from pathlib import Path

import numpy as np

from fgnlos.drives.rinex import load_rinex_drive, measurement_params  # noqa: F401  (public: tests, benchmarks)
from fgnlos.evaluation.outputs import write_json, write_solution_csv
from fgnlos.run import RunResult, evaluate, run_drive, validate_config

log = logging.getLogger(__name__)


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
    """Versions of Python and the main packages (a fresh dict each call)."""
    return dict(_software_versions())


@functools.lru_cache(maxsize=1)
def _software_versions() -> dict:
    import importlib.metadata as md  # 15 ms to import, 10 ms per look-up round: read once per process

    out = {"python": platform.python_version()}
    for pkg in ("fgnlos", "numpy", "scipy", "gtsam", "open3d-cpu", "pymap3d"):
        try:
            out[pkg] = md.version(pkg)
        except md.PackageNotFoundError:
            pass
    return out


def run_config(cfg: dict, out_dir: Path | None, progress: bool = True, written: list | None = None) -> RunResult:
    """Validate ``cfg`` (before any work or output folder), run its drive through the loop, write the outputs."""
    job = validate_config(cfg)
    for w in job.warnings:
        print(f"warning: {w}")
    log.info("job: dataset %s, kind %s, methods %s", cfg.get("dataset") or "-", cfg.get("kind", "rinex"), ", ".join(s.name for s in job.specs))
    result, drive = run_drive(job, progress)
    if out_dir is not None:
        if drive.outputs_hook is not None:
            written_extra = drive.outputs_hook(drive, Path(out_dir), result.extras["applied"], result.extras["facades"],
                                               bool(cfg["output"]["figures"]))
            if written is not None:
                written += written_extra
        if "facade_map" in result.extras and cfg["output"]["figures"]:
            from fgnlos.nlos.map_figures import write_map_figures

            write_map_figures(Path(out_dir), cfg, result, written)
        write_outputs(Path(out_dir), cfg, result, written=written)
    return result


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


__all__ = ["run_config", "format_table", "write_outputs", "RunResult", "load_rinex_drive", "evaluate", "validate_config"]
