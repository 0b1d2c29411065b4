"""Error statistics against ground truth, as conventions.md defines them.

Horizontal error is the east-north distance in the ENU frame at the truth
position; availability is solved epochs over epochs that have truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

from fgnlos.gnss.types import Solution, Truth

from .truth import match_truth


@dataclass
class ErrorSeries:
    """Per-epoch errors of one solution against truth (NaN where unsolved / no truth)."""

    truth_idx: np.ndarray  # (n_epochs,) matched truth record, -1 none
    enu_m: np.ndarray  # (n_epochs,3) estimate - truth in ENU at the truth
    err_h_m: np.ndarray  # (n_epochs,)
    err_3d_m: np.ndarray  # (n_epochs,)
    cov_enu_m2: np.ndarray | None = None  # (n_epochs,3,3) the solution's own ENU covariance, None when it has none


def truth_ecef(truth: Truth) -> np.ndarray:
    x, y, z = pymap3d.geodetic2ecef(truth.lat_deg, truth.lon_deg, truth.height_m)
    return np.stack([x, y, z], axis=1)


def errors_against_truth(sol: Solution, truth: Truth, tolerance_s: float = 0.1) -> ErrorSeries:
    idx = match_truth(sol.epoch_time_s, truth, tolerance_s)
    n = len(idx)
    enu = np.full((n, 3), np.nan)
    has = idx >= 0
    if has.any():
        t_ecef = truth_ecef(truth)[idx[has]]
        lat = np.radians(truth.lat_deg[idx[has]])
        lon = np.radians(truth.lon_deg[idx[has]])
        d = sol.pos_ecef_m[has] - t_ecef
        sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        enu[has, 0] = -so * d[:, 0] + co * d[:, 1]
        enu[has, 1] = -sl * co * d[:, 0] - sl * so * d[:, 1] + cl * d[:, 2]
        enu[has, 2] = cl * co * d[:, 0] + cl * so * d[:, 1] + sl * d[:, 2]
    err_h = np.hypot(enu[:, 0], enu[:, 1])
    err_3d = np.linalg.norm(enu, axis=1)
    return ErrorSeries(idx, enu, err_h, err_3d, sol.cov_enu_m2)


CHI2_2_95 = 5.991464547107979  # chi-square quantile, 2 degrees of freedom, 0.95: the 95% error ellipse


def horizontal_nees(err: ErrorSeries) -> np.ndarray:
    """(n_epochs,) horizontal NEES ``e^T P^-1 e`` of the EN error with the solution's 2x2 EN covariance.

    Expected value 2 (chi-square, 2 degrees of freedom) when the covariance
    is honest; NaN where there is no error, no covariance or a singular one.
    The covariance is in ENU at the solution, the error in ENU at the truth
    (the two frames differ by the error's angle at the Earth's centre, 1e-6
    rad for 10 m).
    """
    n = len(err.err_h_m)
    out = np.full(n, np.nan)
    if err.cov_enu_m2 is None:
        return out
    P = err.cov_enu_m2[:, :2, :2]
    e = err.enu_m[:, :2]
    det = P[:, 0, 0] * P[:, 1, 1] - P[:, 0, 1] * P[:, 1, 0]
    ok = np.all(np.isfinite(e), axis=1) & np.all(np.isfinite(P), axis=(1, 2)) & (det > 0) & (P[:, 0, 0] > 0)
    # e^T P^-1 e by the 2x2 inverse in closed form
    a, b, c, d = P[ok, 0, 0], P[ok, 0, 1], P[ok, 1, 0], P[ok, 1, 1]
    x, y = e[ok, 0], e[ok, 1]
    out[ok] = (d * x * x - (b + c) * x * y + a * y * y) / det[ok]
    return out


def consistency_stats(err: ErrorSeries) -> dict:
    """``h_in_95_ellipse`` (share of epochs with truth and a covariance whose EN error lies inside the
    95% ellipse, NEES <= 5.991) and ``nees_mean`` (mean horizontal NEES, 2 when honest); {} without covariance."""
    if err.cov_enu_m2 is None:
        return {}
    q = horizontal_nees(err)
    q = q[np.isfinite(q)]
    if not q.size:
        return {"h_in_95_ellipse": None, "nees_mean": None}
    return {"h_in_95_ellipse": round(float(np.mean(q <= CHI2_2_95)), 4), "nees_mean": round(float(np.mean(q)), 4)}


def error_stats(err: ErrorSeries, epochs_truth: int, wall_s: float) -> dict:
    """The ``metrics.json`` entry of one method (units in the key names)."""
    h = err.err_h_m[np.isfinite(err.err_h_m)]
    d3 = err.err_3d_m[np.isfinite(err.err_3d_m)]

    def r(x):
        return None if x is None or not np.isfinite(x) else round(float(x), 4)

    def stat(a, f):
        return r(f(a)) if a.size else None

    return {
        "epochs_solved": int(h.size),
        "availability": r(h.size / epochs_truth) if epochs_truth else 0.0,
        "h_mean_m": stat(h, np.mean),
        "h_std_m": stat(h, np.std),
        "h_rmse_m": stat(h, lambda a: np.sqrt(np.mean(a**2))),
        "h_p50_m": stat(h, lambda a: np.percentile(a, 50)),
        "h_p95_m": stat(h, lambda a: np.percentile(a, 95)),
        "h_max_m": stat(h, np.max),
        "d3_mean_m": stat(d3, np.mean),
        "d3_rmse_m": stat(d3, lambda a: np.sqrt(np.mean(a**2))),
        "up_mean_m": stat(err.enu_m[np.isfinite(err.enu_m[:, 2]), 2], np.mean),
        **consistency_stats(err),
        "wall_s": round(float(wall_s), 4),
    }


def nlos_detection_stats(detected: np.ndarray, truth: np.ndarray) -> dict:
    """Precision, recall and accuracy of NLOS labels over measurement rows."""
    d = np.asarray(detected, bool)
    t = np.asarray(truth, bool)
    tp = int(np.sum(d & t))
    fp = int(np.sum(d & ~t))
    fn = int(np.sum(~d & t))
    tn = int(np.sum(~d & ~t))
    prec = tp / (tp + fp) if tp + fp else None
    rec = tp / (tp + fn) if tp + fn else None
    acc = (tp + tn) / max(tp + fp + fn + tn, 1)
    return {"precision": prec, "recall": rec, "accuracy": acc, "tp": tp, "fp": fp, "fn": fn, "tn": tn}



# Truth path kinds of the simulation (fgnlos.sim.drive.SimLabels.kind): 0 LOS.
PATH_KIND_GROUPS = {1: "single", 2: "double", 3: "diffracted"}
OVER_M = 2.0  # extra path above which a missed NLOS row costs metres (a diffracted row costs centimetres)


def nlos_recall_groups(detected, kind, delay_m=None, over_m: float = OVER_M) -> dict:
    """Recall of NLOS detection per group of truth rows.

    detected : (n,) bool; kind : (n,) int truth path kind (0 LOS, 1 single
    bounce, 2 double bounce, 3 diffracted); delay_m : (n,) true extra path
    [m] or None. Keys: recall_reflected (kinds 1-2) with precision_reflected
    (the share of detections that are reflected rows), recall_<kind> per
    kind, and with ``delay_m`` recall_over_2m: over non-LOS rows whose extra
    path exceeds ``over_m`` (the rows whose miss biases the fix by metres),
    each with its row count n_*. A group without rows has recall None.
    """
    d = np.asarray(detected, bool)
    k = np.asarray(kind)

    def ratio(a, b):
        return round(a / b, 4) if b else None

    refl = (k == 1) | (k == 2)
    out = {"recall_reflected": ratio(int(np.sum(d & refl)), int(refl.sum())),
           "precision_reflected": ratio(int(np.sum(d & refl)), int(d.sum())),
           "n_reflected": int(refl.sum())}
    for kk, name in PATH_KIND_GROUPS.items():
        m = k == kk
        out[f"recall_{name}"] = ratio(int(np.sum(d & m)), int(m.sum()))
        out[f"n_{name}"] = int(m.sum())
    if delay_m is not None:
        big = (k != 0) & (np.asarray(delay_m, float) > over_m)
        out["recall_over_2m"] = ratio(int(np.sum(d & big)), int(big.sum()))
        out["precision_over_2m"] = ratio(int(np.sum(d & big)), int(d.sum()))
        out["n_over_2m"] = int(big.sum())
    return out
