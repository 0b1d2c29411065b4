"""Figure 5 of the paper: skyplot with satellites (LOS / NLOS / corrected) and top edges.

Polar, north up, azimuth clockwise, radius 90 deg - elevation. Each top edge
is drawn twice: solid, the true projection of the 3D edge (a curve), and
dotted, the chord EF that Algorithm 3's triangle test uses. Uses the Agg
canvas through ``matplotlib.figure.Figure`` (no pyplot global state).
"""

from __future__ import annotations

from pathlib import Path
from typing import Sequence

import numpy as np

from fgnlos.frames import enu_to_az_el
from fgnlos.lidar.types import Facades

from .correction import NlosApplied
from .detection import skyplot_xy_deg

STYLE = {
    "los": ("tab:green", "o", "LOS"),
    "nlos": ("tab:red", "X", "NLOS excluded"),
    "downweighted": ("tab:orange", "s", "NLOS down-weighted"),
    "corrected": ("tab:blue", "D", "NLOS corrected"),
    "nlos_kept": ("tab:purple", "v", "NLOS (not handled)"),
    "weak": ("tab:olive", "P", "weak, no wall: down-weighted"),
}


def _setup(ax):
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(0, 90)
    ax.set_rticks([0, 30, 60, 90])
    ax.set_yticklabels(["90", "60", "30", "0"], fontsize=7)
    ax.set_xticks(np.radians([0, 90, 180, 270]))
    ax.set_xticklabels(["N", "E", "S", "W"])


def plot_skyplot(ax, sat_az_rad, sat_el_rad, status, facades: Facades | None = None, sat_ids=None, title: str = ""):
    """Draw one epoch on a polar ``ax``; status (n,) entries are keys of STYLE."""
    _setup(ax)
    if facades is not None and facades.n:
        w = np.linspace(0.0, 1.0, 48)[:, None, None]
        pts = facades.e_enu_m[None] + w * (facades.f_enu_m - facades.e_enu_m)[None]  # (48,k,3)
        az, el = enu_to_az_el(pts)
        ax.plot(az, 90.0 - np.degrees(el), color="0.25", lw=1.6)
        e_az, e_el, f_az, f_el = facades.top_edge_az_el()
        exy, fxy = skyplot_xy_deg(e_az, e_el), skyplot_xy_deg(f_az, f_el)
        chord = exy[None] + w[..., :1] * (fxy - exy)[None]  # straight in skyplot coordinates
        ax.plot(np.arctan2(chord[..., 0], chord[..., 1]), np.hypot(chord[..., 0], chord[..., 1]), color="0.4", lw=0.8, ls=":")
    status = np.asarray(status)
    az = np.asarray(sat_az_rad, float)
    r = 90.0 - np.degrees(np.asarray(sat_el_rad, float))
    for key, (color, marker, label) in STYLE.items():
        m = status == key
        if m.any():
            ax.scatter(az[m], r[m], c=color, marker=marker, s=46, label=label, zorder=3, edgecolors="k", linewidths=0.4)
    if sat_ids is not None:
        for a, rr, s in zip(az, r, sat_ids):
            ax.annotate(str(s), (a, rr), xytext=(4, 4), textcoords="offset points", fontsize=6)
    if title:
        ax.set_title(title, fontsize=9)


def row_status(applied: NlosApplied) -> np.ndarray:
    """(n,) STYLE key of each row of an NlosApplied."""
    t = applied.table
    st = np.full(len(t.epoch_idx), "los", dtype=object)
    st[t.nlos.flag] = "nlos_kept"
    st[applied.corrected] = "corrected"
    st[applied.downweighted] = "downweighted"
    if applied.weak is not None:
        st[applied.weak] = "weak"
    st[applied.excluded] = "nlos"
    return st


def _epoch_axes(fig, ax, applied, facades_per_epoch, epoch, rows):
    t = applied.table
    rows = rows[t.usable[rows] | applied.excluded[rows]]
    st = row_status(applied)[rows]
    title = f"GPS {t.epoch_time_s[epoch]:.0f} s  NLOS {int(t.nlos.flag[rows].sum())}/{len(rows)}"
    plot_skyplot(ax, t.azim_rad[rows], t.elev_rad[rows], st, facades_per_epoch[epoch], t.sat[rows], title)


def save_epoch_skyplot(path, applied: NlosApplied, facades_per_epoch: Sequence[Facades | None], epoch: int) -> Path:
    """Figure 5 for one epoch of a drive, written as PNG."""
    from matplotlib.figure import Figure

    fig = Figure(figsize=(5.2, 5.2))
    ax = fig.add_subplot(projection="polar")
    _epoch_axes(fig, ax, applied, facades_per_epoch, epoch, applied.table.epoch_rows()[epoch])
    ax.legend(loc="lower left", bbox_to_anchor=(-0.15, -0.12), fontsize=7, frameon=False)
    fig.savefig(path, dpi=120, bbox_inches="tight")
    return Path(path)


def save_skyplot_strip(path, applied: NlosApplied, facades_per_epoch: Sequence[Facades | None], epochs: Sequence[int], ncols: int = 4) -> Path:
    """Skyplots of selected epochs of a drive side by side, written as PNG."""
    from matplotlib.figure import Figure

    epochs = list(epochs)
    ncols = max(1, min(ncols, len(epochs)))
    nrows = max(1, -(-len(epochs) // ncols))
    fig = Figure(figsize=(3.3 * ncols, 3.5 * nrows))
    all_rows = applied.table.epoch_rows()
    for i, ep in enumerate(epochs):
        ax = fig.add_subplot(nrows, ncols, i + 1, projection="polar")
        _epoch_axes(fig, ax, applied, facades_per_epoch, ep, all_rows[ep])
    handles = [fig.axes[0].scatter([], [], c=c, marker=m, label=lab, edgecolors="k", linewidths=0.4) for c, m, lab in STYLE.values()] if fig.axes else []
    if handles:
        fig.legend(handles=handles, loc="lower center", ncol=len(handles), fontsize=7, frameon=False)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    return Path(path)
