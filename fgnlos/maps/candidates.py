"""Satellite visibility over a set of candidate receiver positions (a disc around an estimate).

A label computed at one wrong position is a wrong label (a 10 m error moves a
receiver across a street). Evaluated over every candidate position the
estimate may stand for, the map gives instead the fraction of those
positions from which each satellite is blocked. Candidates that fall inside
a footprint are dropped: a vehicle is not inside a building.

Speed: for each ray only the edges a parallel ray within the disc can cross
are tested (lateral offset of the edge within the disc radius, ahead of the
disc, nearer than the highest roof's reach at that elevation), found in one
(rays x edges) pass; the full test then runs on candidates x rays x
(at most a few tens of) edges.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .model import BuildingMap


def disc_offsets(radius_m: float, step_m: float) -> np.ndarray:
    """(K,2) grid offsets [m] of spacing ``step_m`` within ``radius_m`` (centre included)."""
    n = int(np.floor(radius_m / step_m))
    g = np.arange(-n, n + 1) * step_m
    x, y = np.meshgrid(g, g)
    keep = x**2 + y**2 <= radius_m**2 + 1e-9
    return np.stack([x[keep], y[keep]], axis=1)


@dataclass
class Visibility:
    """Blocked fraction of each ray over the candidates."""

    fraction: np.ndarray  # (R,) share of candidates from which the ray is blocked
    blocked: np.ndarray  # (K,R) bool per candidate
    candidates_enu_m: np.ndarray  # (K,3) candidates used (outside footprints)


def _ray_edges(bmap: BuildingMap, c, ux, uy, tan_el, radius_m):
    """(R, J) edge indices per ray (padded with -1) that a ray from the disc can cross."""
    ax, ay, bx, by = bmap.ax, bmap.ay, bmap.bx, bmap.by
    la = (ax - c[0])[None, :] * uy[:, None] - (ay - c[1])[None, :] * ux[:, None]  # lateral offset (right of the ray)
    lb = (bx - c[0])[None, :] * uy[:, None] - (by - c[1])[None, :] * ux[:, None]
    fa = (ax - c[0])[None, :] * ux[:, None] + (ay - c[1])[None, :] * uy[:, None]  # forward distance
    fb = (bx - c[0])[None, :] * ux[:, None] + (by - c[1])[None, :] * uy[:, None]
    reach = np.maximum(bmap.edge_roof_m[None, :] - c[2], 0.0) / np.maximum(tan_el[:, None], 1e-3)
    ok = (np.minimum(la, lb) <= radius_m) & (np.maximum(la, lb) >= -radius_m)
    ok &= (np.maximum(fa, fb) > -radius_m) & (np.minimum(fa, fb) < reach + radius_m)
    counts = ok.sum(axis=1)
    J = int(counts.max()) if len(counts) else 0
    idx = np.full((len(ux), max(J, 1)), -1, dtype=int)
    r, e = np.nonzero(ok)
    pos = np.arange(len(r)) - np.repeat(np.cumsum(counts) - counts, counts)
    idx[r, pos] = e
    return idx


def visibility(bmap: BuildingMap, center_enu_m, az_rad, el_rad, offsets_m: np.ndarray) -> Visibility:
    """Blocked fraction of R rays (az/el, map ENU) over ``center + offsets`` (candidates at the centre's height)."""
    c = np.asarray(center_enu_m, float)
    az = np.asarray(az_rad, float)
    el = np.asarray(el_rad, float)
    cand = np.column_stack([c[0] + offsets_m[:, 0], c[1] + offsets_m[:, 1], np.full(len(offsets_m), c[2])])
    out_side = ~bmap.inside(cand[:, :2]) if len(bmap.buildings) else np.ones(len(cand), bool)
    if out_side.any():
        cand = cand[out_side]
    R = len(az)
    if R == 0 or len(bmap.ax) == 0:
        return Visibility(np.zeros(R), np.zeros((len(cand), R), bool), cand)
    ux, uy, te = np.sin(az), np.cos(az), np.tan(el)
    radius = float(np.max(np.hypot(offsets_m[:, 0], offsets_m[:, 1]))) if len(offsets_m) else 0.0
    idx = _ray_edges(bmap, c, ux, uy, te, radius + 1e-6)
    valid = idx >= 0
    e = np.where(valid, idx, 0)
    ax, ay = bmap.ax[e], bmap.ay[e]  # (R,J)
    dx, dy = bmap.bx[e] - ax, bmap.by[e] - ay
    roof = np.where(valid, bmap.edge_roof_m[e], -np.inf)
    ox, oy, oz = cand[:, 0, None, None], cand[:, 1, None, None], cand[:, 2, None, None]  # (K,1,1)
    wx, wy = ax[None] - ox, ay[None] - oy  # (K,R,J)
    uxr, uyr, ter = ux[None, :, None], uy[None, :, None], te[None, :, None]
    den = uxr * dy[None] - uyr * dx[None]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (wx * dy[None] - wy * dx[None]) / den
        s = (wx * uyr - wy * uxr) / den
        hit = (s >= 0.0) & (s <= 1.0) & (t > 0.0) & (oz + t * ter < roof[None])
    blocked = hit.any(axis=-1)
    return Visibility(blocked.mean(axis=0), blocked, cand)
