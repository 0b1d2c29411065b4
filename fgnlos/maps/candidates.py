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


def visibility(bmap: BuildingMap, center_enu_m, az_rad, el_rad, offsets_m: np.ndarray) -> Visibility:
    """Blocked fraction of R rays (az/el, map ENU) over ``center + offsets`` (candidates at the centre's height).

    In each ray's frame (lateral q to its right, forward f) a candidate at
    (q_c, f_c) is blocked by an edge spanning [q_lo, q_hi] laterally when
    q_lo <= q_c <= q_hi and the edge's forward position there, f_e(q_c),
    lies ahead by 0 < f_e - f_c < (roof - z) / tan(el): the crossing below the
    roof of :meth:`BuildingMap.blocked`, all candidates sharing the height z.
    """
    c = np.asarray(center_enu_m, float)
    az = np.asarray(az_rad, float)
    el = np.asarray(el_rad, float)
    off = np.asarray(offsets_m, float)
    if len(bmap.buildings):
        keep = ~bmap.inside(c[:2] + off)
        if keep.any():
            off = off[keep]
    cand = np.column_stack([c[0] + off[:, 0], c[1] + off[:, 1], np.full(len(off), c[2])])
    R = len(az)
    if R == 0 or len(bmap.ax) == 0:
        return Visibility(np.zeros(R), np.zeros((len(cand), R), bool), cand)
    ux, uy = np.sin(az), np.cos(az)
    radius = float(np.max(np.hypot(off[:, 0], off[:, 1]))) + 1e-6
    # ray frames: lateral axis (uy, -ux), forward axis (ux, uy)
    ax, ay, bx, by = bmap.ax - c[0], bmap.ay - c[1], bmap.bx - c[0], bmap.by - c[1]
    qa = np.outer(uy, ax) - np.outer(ux, ay)
    qb = np.outer(uy, bx) - np.outer(ux, by)
    fa = np.outer(ux, ax) + np.outer(uy, ay)
    fb = np.outer(ux, bx) + np.outer(uy, by)
    L = np.maximum(bmap.edge_roof_m[None, :] - c[2], 0.0) / np.maximum(np.tan(el), 1e-3)[:, None]
    qlo, qhi = np.minimum(qa, qb), np.maximum(qa, qb)
    ok = (qlo <= radius) & (qhi >= -radius) & (np.maximum(fa, fb) > -radius) & (np.minimum(fa, fb) < L + radius) & (qhi > qlo)
    r, e = np.nonzero(ok)
    if len(r) == 0:
        return Visibility(np.zeros(R), np.zeros((len(cand), R), bool), cand)
    counts = np.bincount(r, minlength=R)
    J = int(counts.max())
    slot = np.arange(len(r)) - np.repeat(np.cumsum(counts) - counts, counts)
    # padded (R,J) edge parameters; an empty slot has q_lo > q_hi and never blocks
    QLO = np.full((R, J), 1.0); QHI = np.full((R, J), -1.0)
    A = np.zeros((R, J)); B = np.zeros((R, J)); LL = np.zeros((R, J))
    beta = (fb[r, e] - fa[r, e]) / (qb[r, e] - qa[r, e])
    QLO[r, slot], QHI[r, slot] = qlo[r, e], qhi[r, e]
    B[r, slot] = beta
    A[r, slot] = fa[r, e] - beta * qa[r, e]
    LL[r, slot] = L[r, e]
    qc = off @ np.stack([uy, -ux])  # (K,R) candidates' lateral coordinate in each ray frame
    fc = off @ np.stack([ux, uy])  # (K,R) forward
    q = qc[:, :, None]
    dt = A[None] + B[None] * q - fc[:, :, None]
    blocked = ((q >= QLO[None]) & (q <= QHI[None]) & (dt > 0.0) & (dt < LL[None])).any(axis=-1)
    return Visibility(blocked.mean(axis=0), blocked, cand)
