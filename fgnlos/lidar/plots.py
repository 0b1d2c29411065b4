"""Figures of one scan (matplotlib, Agg): top view with clusters and chosen
building surfaces, and a skyplot of the top edges (TEB)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fgnlos.frames import enu_to_az_el

from .perception import Perception


def _plt():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _box_corners(box: np.ndarray) -> np.ndarray:
    x, y, _, _, _, yaw, dl, dw, _ = box
    u = np.array([np.cos(yaw), np.sin(yaw)])
    v = np.array([-u[1], u[0]])
    c = np.array([x, y])
    pts = [c + sa * 0.5 * dl * u + sb * 0.5 * dw * v for sa, sb in ((1, 1), (-1, 1), (-1, -1), (1, -1), (1, 1))]
    return np.array(pts)


def plot_top_view(res: Perception, path, title: str = "", extent_m: float = 45.0) -> Path:
    """Top view in the sensor frame: non-ground voxels coloured by cluster, eq. 1
    boxes of the clusters (thin), building surfaces (thick red) with their
    normal distance and length."""
    plt = _plt()
    cl = res.clusters
    fig, ax = plt.subplots(figsize=(9, 9))
    pts = cl.points_m
    small = cl.labels < 0
    ax.scatter(pts[small, 0], pts[small, 1], s=0.5, c="0.75", lw=0, label="small clusters")
    big = ~small
    if big.any():
        ax.scatter(pts[big, 0], pts[big, 1], s=0.8, c=cl.labels[big] % 20, cmap="tab20", lw=0)
    for i, box in enumerate(cl.boxes):
        if cl.n_points[i] > 50:
            c = _box_corners(box)
            ax.plot(c[:, 0], c[:, 1], "-", c="0.35", lw=0.6)
    for s, why in zip(res.segments, res.reasons):
        if not why.startswith("ok"):
            ax.plot([s.p0_xy[0], s.p1_xy[0]], [s.p0_xy[1], s.p1_xy[1]], "--", c="0.2", lw=0.8)
            mid = 0.5 * (s.p0_xy + s.p1_xy)
            if s.length_m > 4:
                ax.annotate(why, mid, fontsize=6, color="0.3")
    for rec in res.surfaces:
        e, f = np.array(rec.e_lidar_m), np.array(rec.f_lidar_m)
        ax.plot([e[0], f[0]], [e[1], f[1]], "-", c="red", lw=3)
        ax.plot(*_box_corners(np.array(rec.box))[:, :2].T, "-", c="red", lw=1)
        mid = 0.5 * (e + f)
        txt = (f"#{rec.id} d={rec.normal_distance_m:.1f} m\nL={rec.length_m:.1f} m "
               f"h={rec.height_m:.1f} m{' (cut)' if rec.truncated else ''}")
        ax.annotate(txt, mid[:2], fontsize=8, color="darkred", xytext=(4, 4), textcoords="offset points",
                    bbox=dict(fc="white", ec="none", alpha=0.7))
    ax.plot(0, 0, "k^", ms=9)
    ax.annotate("LiDAR (x fwd)", (0, 0), fontsize=7, xytext=(5, -10), textcoords="offset points")
    ax.set_xlim(-extent_m, extent_m)
    ax.set_ylim(-extent_m, extent_m)
    ax.set_aspect("equal")
    ax.grid(alpha=0.3)
    ax.set_xlabel("x [m] (sensor frame)")
    ax.set_ylabel("y [m] (sensor frame)")
    ax.set_title(title or f"{res.clusters.k} clusters, {len(res.surfaces)} building surfaces")
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path


def plot_skyplot(res: Perception, path, title: str = "", sats=None) -> Path:
    """Skyplot (north up, azimuth clockwise, elevation 90 deg at the centre) of
    the top edges E-F, each drawn as the curve of its points (a straight edge
    is not straight in az/el). ``sats`` optional (ids, az_rad, el_rad)."""
    plt = _plt()
    fig = plt.figure(figsize=(6.5, 6.5))
    ax = fig.add_subplot(projection="polar")
    ax.set_theta_zero_location("N")
    ax.set_theta_direction(-1)
    ax.set_rlim(0, 90)
    ax.set_rticks([0, 15, 30, 45, 60, 75, 90])
    ax.set_yticklabels(["90", "75", "60", "45", "30", "15", "0"], fontsize=7)
    fac = res.facades
    s = np.linspace(0.0, 1.0, 50)[:, None]
    for i in range(fac.n):
        line = fac.e_enu_m[i] * (1 - s) + fac.f_enu_m[i] * s
        az, el = enu_to_az_el(line)
        # Unwrap so a segment across north is drawn as one curve.
        ax.plot(np.unwrap(az), 90 - np.degrees(el), "-", c="red", lw=2.5)
        ax.annotate(f"#{fac.ids[i]} E", (az[0], 90 - np.degrees(el[0])), fontsize=7)
        ax.annotate("F", (az[-1], 90 - np.degrees(el[-1])), fontsize=7)
    if sats is not None:
        ids, saz, sel = sats
        ax.scatter(saz, 90 - np.degrees(sel), s=30, c="tab:blue")
        for n, a, e in zip(ids, saz, sel):
            ax.annotate(str(n), (a, 90 - np.degrees(e)), fontsize=7)
    ax.set_title(title or "Top edges of buildings (skyplot)")
    path = Path(path)
    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return path
