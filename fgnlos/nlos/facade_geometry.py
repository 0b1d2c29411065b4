"""Vectorised ray / segment tests against facade rectangles (antenna-local ENU).

Hand-written with numpy rather than Open3D's RaycastingScene because the
scenes here are tiny (tens of rectangles) and rebuilt every epoch: building a
BVH and calling into Open3D costs more than the (sats x facades [x facades])
broadcast below, and it keeps open3d out of the NLOS path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.errors import InputError
from fgnlos.lidar.types import Facades

MIN_EDGE_LENGTH_M = 1e-6  # shorter top edges are degenerate: they never block or reflect
_T_EPS = 1e-9  # ray parameter below which a hit is the ray's own start point


@dataclass
class FacadeGeometry:
    """Derived per-facade arrays, shape (k,) or (k,3).

    The plane passes through E with the container's unit horizontal normal n
    (toward the antenna), so the antenna (origin) is at signed distance
    ``distance_m = -n . E`` > 0 in front of it. ``along`` is the horizontal unit
    vector E -> F; the facade covers 0 <= (p-E).along <= length_m and
    bottom_z_m <= z <= top z, the top interpolated linearly from E to F.
    """

    e: np.ndarray
    normal: np.ndarray
    along: np.ndarray
    length_m: np.ndarray
    bottom_z_m: np.ndarray
    top_e_z_m: np.ndarray
    top_f_z_m: np.ndarray
    distance_m: np.ndarray
    valid: np.ndarray
    # (m,3) ``Facades.list_columns_enu_m`` (listed buildings: east, north, roof up [m]), None: none
    columns: np.ndarray | None = None

    @property
    def n(self) -> int:
        return len(self.length_m)


def facade_geometry(facades: Facades) -> FacadeGeometry:
    """Check a Facades container and derive the arrays the tests need.

    Non-finite corners/normals raise InputError; zero-length edges and
    facades whose plane passes through the antenna are marked invalid (they
    never block or reflect) rather than raising, since a LiDAR stage can
    legitimately emit them.
    """
    e = np.asarray(facades.e_enu_m, dtype=float).reshape(-1, 3)
    f = np.asarray(facades.f_enu_m, dtype=float).reshape(-1, 3)
    nrm = np.asarray(facades.normal_enu, dtype=float).reshape(-1, 3)
    bottom = np.asarray(facades.bottom_z_m, dtype=float).reshape(-1)
    k = len(bottom)
    if not (len(e) == len(f) == len(nrm) == k):
        raise InputError(None, f"Facades arrays disagree in length: E {len(e)}, F {len(f)}, normal {len(nrm)}, bottom {k}")
    bad = ~(np.isfinite(e).all(1) & np.isfinite(f).all(1) & np.isfinite(nrm).all(1) & np.isfinite(bottom))
    if bad.any():
        raise InputError(None, f"Facades: non-finite corner, normal or bottom in facade {int(np.flatnonzero(bad)[0])}")
    d_xy = f[:, :2] - e[:, :2]
    length = np.hypot(d_xy[:, 0], d_xy[:, 1])
    along = np.zeros((k, 3))
    ok_len = length > MIN_EDGE_LENGTH_M
    along[ok_len, :2] = d_xy[ok_len] / length[ok_len, None]
    # the facade is vertical: keep only the horizontal part of the normal
    n_xy = np.hypot(nrm[:, 0], nrm[:, 1])
    normal = np.zeros((k, 3))
    ok_n = n_xy > 1e-9
    normal[ok_n, :2] = nrm[ok_n, :2] / n_xy[ok_n, None]
    dist = -np.einsum("ij,ij->i", normal, e)
    valid = ok_len & ok_n & (dist > MIN_EDGE_LENGTH_M)
    cols = facades.list_columns_enu_m
    if cols is not None:
        cols = np.asarray(cols, float).reshape(-1, 3)
        cols = cols[np.isfinite(cols).all(axis=1)]
    return FacadeGeometry(e, normal, along, length, bottom, e[:, 2].copy(), f[:, 2].copy(), dist, valid, cols)


def ray_hits(origin_m, dir_vec, geom: FacadeGeometry, t_max=np.inf, top_margin_m: float = 0.0):
    """Ray parameter t of the hit of rays o + t*d (t > 0) with each facade.

    origin_m, dir_vec : (...,3) broadcastable; t_max : (...) broadcastable.
    Returns t of shape (..., k), ``inf`` where the ray misses the rectangle
    (or hits beyond t_max, or the facade is invalid). Walls are opaque from
    both sides. A hit must be at least ``top_margin_m`` below the top edge
    (detection passes 1 nm so that a ray grazing the edge is LOS, as a
    satellite on the skyplot chord is).
    """
    o = np.asarray(origin_m, dtype=float)[..., None, :]
    d = np.asarray(dir_vec, dtype=float)[..., None, :]
    # misses are inf/nan here and masked below
    with np.errstate(divide="ignore", invalid="ignore"):
        denom = np.sum(d * geom.normal, axis=-1)
        num = np.sum((geom.e - o) * geom.normal, axis=-1)
        t = num / denom
        p = o + t[..., None] * d
        s = np.sum((p - geom.e) * geom.along, axis=-1)
        frac = s / np.where(geom.length_m > 0, geom.length_m, 1.0)
    top = geom.top_e_z_m + (geom.top_f_z_m - geom.top_e_z_m) * frac
    z = p[..., 2]
    t_max = np.asarray(t_max, dtype=float)[..., None]
    hit = (
        geom.valid
        & (np.abs(denom) > 1e-12)
        & (t > _T_EPS)
        & (t < t_max)
        & (s >= 0.0)
        & (s <= geom.length_m)
        & (z >= geom.bottom_z_m)
        & (z <= top - top_margin_m)
    )
    return np.where(hit, t, np.inf)
