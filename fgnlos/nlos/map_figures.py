"""Figures of a map-aided run: skyplots with the map's roof edges, the track over the footprints,
and the horizontal error over time with and without the map (matplotlib, imported on use)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fgnlos.maps.model import BuildingMap


def roof_edges_skyplot(bmap: BuildingMap, rx_enu_m, samples: int = 12, max_range_m: float = 400.0):
    """(az_rad, el_rad) polylines of every roof edge seen from ``rx_enu_m`` (one array pair per edge)."""
    out = []
    rx = np.asarray(rx_enu_m, float)
    s = np.linspace(0.0, 1.0, samples)
    for i in range(len(bmap.ax)):
        x = bmap.ax[i] + s * (bmap.bx[i] - bmap.ax[i]) - rx[0]
        y = bmap.ay[i] + s * (bmap.by[i] - bmap.ay[i]) - rx[1]
        d = np.hypot(x, y)
        if d.min() > max_range_m:
            continue
        el = np.arctan2(bmap.edge_roof_m[i] - rx[2], d)
        out.append((np.mod(np.arctan2(x, y), 2 * np.pi), el))
    return out


def write_map_figures(out_dir: Path, cfg: dict, result, written: list | None = None) -> list[Path]:
    """skyplots_map.png, track_map.png, errors_map.png in ``out_dir``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from fgnlos.evaluation.metrics import truth_ecef

    from .map_methods import facade_map

    Path(out_dir).mkdir(parents=True, exist_ok=True)
    bmap = facade_map(cfg, result.extras)
    table, truth = result.table, result.truth
    paths: list[Path] = []
    any_err = next(iter(result.errors.values()), None) if result.errors else None
    tp = None
    if truth is not None and any_err is not None:
        tp = np.full((table.n_epochs, 3), np.nan)
        has = any_err.truth_idx >= 0
        tp[has] = truth_ecef(truth)[any_err.truth_idx[has]]
    # 1. skyplots: four epochs with the most rows blocked at the truth (labels: blocked at the truth)
    if tp is not None:
        rows_of = table.epoch_rows()
        counts = []
        for k, rows in enumerate(rows_of):
            rows = rows[table.usable[rows]]
            ok = len(rows) and np.all(np.isfinite(tp[k]))
            counts.append(int(bmap.blocked_rows(tp[k], table.sat_pos_ecef_m[rows]).sum()) if ok else -1)
        pick = sorted(np.argsort(counts)[::-1][:: max(1, len(counts) // 40)][:4].tolist())
        fig, axes = plt.subplots(1, len(pick), figsize=(4.2 * len(pick), 4.6), subplot_kw={"projection": "polar"})
        for ax, k in zip(np.atleast_1d(axes), pick):
            rows = rows_of[k][table.usable[rows_of[k]]]
            p = bmap.enu(tp[k])[0]
            for az, el in roof_edges_skyplot(bmap, p):
                ax.plot(az, 90 - np.degrees(np.clip(el, 0, np.pi / 2)), "-", color="0.35", lw=0.8)
            az, el = bmap.direction_enu(table.sat_pos_ecef_m[rows], tp[k])
            blk = bmap.blocked(p[None, :], az, el)
            for b, c, lab in ((False, "tab:green", "LOS"), (True, "tab:red", "NLOS (map)")):
                m = blk == b
                ax.scatter(az[m], 90 - np.degrees(el[m]), c=c, s=28, label=lab, zorder=3)
            for a, e, sname in zip(az, el, table.sat[rows]):
                ax.annotate(str(sname), (a, 90 - np.degrees(e)), fontsize=6)
            ax.set_theta_zero_location("N")
            ax.set_theta_direction(-1)
            ax.set_rlim(0, 90)
            ax.set_yticks([0, 30, 60, 90], ["90", "60", "30", "0"], fontsize=6)
            ax.set_title(f"TOW {table.epoch_time_s[k] % 604800:.0f} (at truth)", fontsize=8)
        np.atleast_1d(axes)[0].legend(fontsize=7, loc="lower left", bbox_to_anchor=(-0.15, -0.15))
        fig.suptitle("Skyplots with the map's roof edges (grey) and the map's labels")
        fig.tight_layout()
        paths.append(Path(out_dir) / "skyplots_map.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    # 2. track over the footprints
    fig, ax = plt.subplots(figsize=(8, 8))
    for b in bmap.buildings:
        ax.fill(b.ring_enu_m[:, 0], b.ring_enu_m[:, 1], color="0.8", ec="0.4", lw=0.6)
    if tp is not None:
        te = bmap.enu(tp[np.all(np.isfinite(tp), axis=1)])
        ax.plot(te[:, 0], te[:, 1], "k-", lw=2, label="truth")
    for sol in result.solutions:
        ok = sol.solved
        if ok.any():
            e = bmap.enu(sol.pos_ecef_m[ok])
            ax.plot(e[:, 0], e[:, 1], ".", ms=2.5, label=sol.method)
    ax.set_aspect("equal")
    ax.set_xlabel("east [m]")
    ax.set_ylabel("north [m]")
    ax.legend(fontsize=7, markerscale=4)
    ax.set_title("Track over the building footprints")
    fig.tight_layout()
    paths.append(Path(out_dir) / "track_map.png")
    fig.savefig(paths[-1], dpi=110)
    plt.close(fig)
    # 3. error over time, with (solid) and without (dashed) the map
    if result.errors:
        fig, ax = plt.subplots(figsize=(11, 4.5))
        t0 = table.epoch_time_s[0]
        for sol in result.solutions:
            e = result.errors.get(sol.method)
            if e is None:
                continue
            aided = any(x in ("ne", "nc") for x in sol.method.split("_"))
            ax.plot(sol.epoch_time_s - t0, e.err_h_m, "-" if aided else "--", lw=0.9, label=sol.method)
        ax.set_xlabel("time since start [s]")
        ax.set_ylabel("horizontal error [m]")
        ax.set_ylim(0, None)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, ncol=3)
        ax.set_title("Horizontal error with (solid) and without (dashed) the building map")
        fig.tight_layout()
        paths.append(Path(out_dir) / "errors_map.png")
        fig.savefig(paths[-1], dpi=110)
        plt.close(fig)
    if written is not None:
        written.extend(paths)
    return paths
