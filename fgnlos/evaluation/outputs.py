"""Writers of the run outputs (conventions.md): ``solution.csv``, ``metrics.json``.

Every file is written to a temporary name in the same folder and renamed, so
an interrupted run never leaves a file that looks complete.
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pymap3d

from fgnlos.gnss.gpstime import gps_s_to_week_tow
from fgnlos.gnss.types import Solution

from .metrics import ErrorSeries

SOLUTION_COLUMNS = [
    "method", "gps_week", "gps_tow_s", "x_m", "y_m", "z_m", "lat_deg", "lon_deg", "height_m",
    "n_used", "n_nlos", "n_corrected",
]
TRUTH_COLUMNS = ["err_h_m", "err_3d_m"]
SIGMA_COLUMNS = ["sigma_e_m", "sigma_n_m", "sigma_u_m"]  # 1-sigma ENU, from the estimator's own covariance
EXTRA_COLUMNS = ["n_downweighted", "hdop", "status"]


def atomic_write_text(path: Path, text: str) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
    try:
        with os.fdopen(fd, "w", newline="") as fh:
            fh.write(text)
        os.replace(tmp, path)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise


def _fmt_col(values, nd: int) -> list[str]:
    """Each value with ``nd`` decimals, "" where not finite."""
    f = f"{{:.{nd}f}}".format
    return [f(v) if math.isfinite(v) else "" for v in np.asarray(values, dtype=float).tolist()]


def _int_col(values) -> list[int]:
    return [int(v) for v in np.asarray(values).tolist()]


def solution_csv_text(solutions: list[Solution], errors: dict[str, ErrorSeries] | None) -> str:
    """CSV text: one row per epoch and method, header included.

    Columns are the conventions' list, then ``err_h_m, err_3d_m`` when truth
    exists, then ``sigma_e_m, sigma_n_m, sigma_u_m`` when any solution
    carries a covariance (empty for a method without one, or an unsolved
    epoch), then the diagnostics ``n_downweighted, hdop, status`` (empty
    status = solved; otherwise the per-epoch reason).
    """
    has_truth = bool(errors)
    has_sigma = any(sol.cov_enu_m2 is not None for sol in solutions)
    buf = io.StringIO()
    w = csv.writer(buf, lineterminator="\n")
    w.writerow(SOLUTION_COLUMNS + (TRUTH_COLUMNS if has_truth else []) + (SIGMA_COLUMNS if has_sigma else []) + EXTRA_COLUMNS)
    for sol in solutions:
        week, tow = gps_s_to_week_tow(sol.epoch_time_s)
        p = sol.pos_ecef_m
        lat, lon, h = pymap3d.ecef2geodetic(p[:, 0], p[:, 1], p[:, 2])
        err = errors.get(sol.method) if errors else None
        sig = sol.sigma_enu_m
        n = len(sol.epoch_time_s)
        empty = [""] * n
        # column by column (one format call per value, no per-row Python indexing of arrays)
        cols = [
            [sol.method] * n, _int_col(week), [f"{v:.3f}" for v in np.asarray(tow, float).tolist()],
            _fmt_col(p[:, 0], 3), _fmt_col(p[:, 1], 3), _fmt_col(p[:, 2], 3),
            _fmt_col(lat, 9), _fmt_col(lon, 9), _fmt_col(h, 3),
            _int_col(sol.n_used), _int_col(sol.n_nlos), _int_col(sol.n_corrected),
        ]
        if has_truth:
            cols += [_fmt_col(err.err_h_m, 3), _fmt_col(err.err_3d_m, 3)] if err else [empty, empty]
        if has_sigma:
            cols += [_fmt_col(sig[:, j], 3) for j in range(3)] if sig is not None else [empty, empty, empty]
        cols += [_int_col(sol.n_downweighted), _fmt_col(sol.hdop, 2), [str(v or "") for v in sol.status]]
        w.writerows(zip(*cols))
    return buf.getvalue()


def write_solution_csv(path: Path, solutions: list[Solution], errors: dict[str, ErrorSeries] | None) -> None:
    atomic_write_text(path, solution_csv_text(solutions, errors))


def write_json(path: Path, obj) -> None:
    atomic_write_text(path, json.dumps(obj, indent=2, sort_keys=False, default=_json_default) + "\n")


def _json_default(o):
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return None if not np.isfinite(o) else float(o)
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, Path):
        return str(o)
    raise TypeError(f"not JSON serialisable: {type(o)}")
