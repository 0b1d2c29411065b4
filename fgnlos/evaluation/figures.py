"""Run figures (PNG): horizontal error and satellite count over time, track over truth."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fgnlos.gnss.geometry import ecef_to_enu
from fgnlos.gnss.types import Solution, Truth

from .metrics import ErrorSeries, truth_ecef


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_errors(path: Path, solutions: list[Solution], errors: dict[str, ErrorSeries], title: str = "") -> None:
    """Top: satellites used per epoch; bottom: horizontal error per method (paper Fig. 8/9 style)."""
    plt = _plt()
    fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(10, 6), sharex=True, gridspec_kw={"height_ratios": [1, 2]})
    t0 = min(s.epoch_time_s[0] for s in solutions if len(s.epoch_time_s))
    for sol in solutions:
        t = sol.epoch_time_s - t0
        ax0.step(t, sol.n_used, where="mid", lw=0.8, label=sol.method)
        if sol.method in errors:
            ax1.plot(t, errors[sol.method].err_h_m, lw=0.8, label=sol.method)
    ax0.set_ylabel("satellites used")
    ax1.set_ylabel("horizontal error [m]")
    ax1.set_xlabel("time since start [s]")
    ax1.legend(fontsize=7, ncol=3)
    ax0.grid(alpha=0.3)
    ax1.grid(alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_track(path: Path, solutions: list[Solution], truth: Truth | None, origin_ecef_m: np.ndarray, title: str = "") -> None:
    """Track of each method over the truth, in ENU at ``origin_ecef_m`` [m]."""
    plt = _plt()
    fig, ax = plt.subplots(figsize=(7, 7))
    if truth is not None and len(truth.time_s):
        enu = ecef_to_enu(truth_ecef(truth), origin_ecef_m)
        ax.plot(enu[:, 0], enu[:, 1], "k-", lw=2, label="truth")
    for sol in solutions:
        ok = sol.solved
        if ok.any():
            enu = ecef_to_enu(sol.pos_ecef_m[ok], origin_ecef_m)
            ax.plot(enu[:, 0], enu[:, 1], ".", ms=2, label=sol.method)
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)
    if title:
        ax.set_title(title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
