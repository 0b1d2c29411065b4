"""Pre-processing of one scan: finite/range filter, voxel grid, ground model.

Ground model ("grid of lowest points"): RANSAC on the raw cloud once found
a tilted plane (facts.md) because facade and car points outnumber the
street far away. Here the lowest point of each 2 m column is taken first;
those few hundred column minima are dominated by the street, a vectorised
RANSAC plane through them gives the street's overall slope, and every
column whose minimum lies within ``ground_dev_m`` of that plane keeps its
own minimum as the local ground height (so a sloping or cambered street is
followed cell by cell). Columns whose minimum is far above the plane (car
roofs, walls whose base is hidden) fall back to the plane.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.errors import InputError


@dataclass
class GroundModel:
    """Ground height of a 2D grid in the sensor frame.

    plane : (a, b, c) of z = a x + b y + c [m], the street's overall slope
    cell_m : column size [m]; keys/ground_z_m : sorted column keys and their ground height
    """

    plane: np.ndarray
    cell_m: float
    keys: np.ndarray
    ground_z_m: np.ndarray

    def plane_z(self, xy) -> np.ndarray:
        xy = np.asarray(xy, dtype=float)
        return self.plane[0] * xy[..., 0] + self.plane[1] * xy[..., 1] + self.plane[2]

    def height_at(self, xy) -> np.ndarray:
        """Ground z [m] below sensor-frame points (...,2 or 3): the column's ground, else the plane."""
        xy = np.asarray(xy, dtype=float)[..., :2]
        k = _cell_keys(xy, self.cell_m)
        z = self.plane_z(xy)
        if self.keys.size:
            i = np.clip(np.searchsorted(self.keys, k), 0, self.keys.size - 1)
            hit = self.keys[i] == k
            z = np.where(hit, self.ground_z_m[i], z)
        return z

    @property
    def slope_deg(self) -> float:
        return float(np.degrees(np.arctan(np.hypot(self.plane[0], self.plane[1]))))


def _cell_keys(xy, cell_m: float) -> np.ndarray:
    # 2^20 cells per axis of cell_m: far beyond any LiDAR range, no collisions.
    ij = np.floor(np.asarray(xy)[..., :2] / cell_m).astype(np.int64) + (1 << 19)
    return ij[..., 0] * (1 << 20) + ij[..., 1]


def clean_points(xyz_m, min_range_m: float, max_range_m: float, path=None):
    """Drop non-finite points and points outside [min_range_m, max_range_m] (horizontal range).

    The minimum range removes the roof of the own vehicle. Returns
    (xyz (n,3) float64, number of non-finite points dropped). An array of
    the wrong shape is an InputError; an empty scan is a valid empty result.
    """
    a = np.asarray(xyz_m, dtype=float)
    if a.size == 0:
        return np.zeros((0, 3)), 0
    if a.ndim != 2 or a.shape[1] < 3:
        raise InputError(path, f"points must be an (n,3) array, got shape {a.shape}")
    a = a[:, :3]
    finite = np.isfinite(a[:, 0]) & np.isfinite(a[:, 1]) & np.isfinite(a[:, 2])
    # Squared horizontal range against squared limits (no square root).
    r2 = a[:, 0] * a[:, 0] + a[:, 1] * a[:, 1]
    keep = finite & (r2 >= min_range_m * min_range_m) & (r2 <= max_range_m * max_range_m)
    n_bad = int(finite.size - np.count_nonzero(finite))
    return np.ascontiguousarray(a[keep]), n_bad


def voxel_centroids(xyz_m: np.ndarray, voxel_m: float):
    """Mean point of every occupied voxel (Open3D's voxel_down_sample does the same,
    but it cannot return the point->voxel map this pipeline needs).

    Returns (centroids (m,3), points per voxel (m,), voxel index of every point (n,)).
    Centroids rather than voxel centres keep plane positions unbiased (a
    voxel centre would quantise a wall to +-voxel/2).
    """
    if len(xyz_m) == 0:
        return np.zeros((0, 3)), np.zeros(0, np.int64), np.zeros(0, np.int64)
    ijk = np.floor(xyz_m / voxel_m).astype(np.int64) + (1 << 20)
    key = (ijk[:, 0] << 42) | (ijk[:, 1] << 21) | ijk[:, 2]
    uniq, inv, counts = np.unique(key, return_inverse=True, return_counts=True)
    sums = np.zeros((len(uniq), 3))
    for d in range(3):
        sums[:, d] = np.bincount(inv, weights=xyz_m[:, d], minlength=len(uniq))
    return sums / counts[:, None], counts, inv


def _ransac_plane(p: np.ndarray, tol_m: float, max_tilt_deg: float, rng, n_hyp: int = 256):
    """Plane z = a x + b y + c through most of ``p`` (m,3), all hypotheses at once.

    Hand-written (vectorised) because Open3D's segment_plane would need a
    1.3 s import and runs its hypotheses one by one.
    """
    m = len(p)
    if m < 3:
        c = float(np.median(p[:, 2])) if m else 0.0
        return np.array([0.0, 0.0, c])
    idx = rng.integers(0, m, size=(n_hyp, 3))
    a, b, c = p[idx[:, 0]], p[idx[:, 1]], p[idx[:, 2]]
    nrm = np.cross(b - a, c - a)
    nn = np.linalg.norm(nrm, axis=1)
    ok = nn > 1e-9
    nrm[ok] /= nn[ok, None]
    ok &= np.abs(nrm[:, 2]) > np.cos(np.radians(max_tilt_deg))
    if not ok.any():
        return np.array([0.0, 0.0, float(np.median(p[:, 2]))])
    nrm, a = nrm[ok], a[ok]
    # |(p - a_h) . n_h| for every point and hypothesis as one (m, h) product.
    dist = np.abs(p @ nrm.T - (a * nrm).sum(axis=1))
    best = int(np.argmax((dist < tol_m).sum(axis=0)))
    inl = dist[:, best] < tol_m
    # Least-squares refinement on the inliers.
    A = np.c_[p[inl, 0], p[inl, 1], np.ones(inl.sum())]
    coef, *_ = np.linalg.lstsq(A, p[inl, 2], rcond=None)
    return coef


def _columns(xyz_m: np.ndarray, cell_m: float):
    """Sorted keys of the occupied ``cell_m`` columns (as ``_cell_keys``) and each point's column.

    A scan spans at most 2 x max_range in x and y, so the columns are indexed
    on a dense grid over the occupied extent (no sort of the points); the
    dense index runs row-major over (i, j) like the keys, so the occupied
    columns come out in key order. An extent too large for a dense grid
    (bad input far away) falls back to np.unique on the keys.
    """
    # x and y separately: 1-D contiguous reductions are several times faster
    # than axis-0 reductions of an (n,2) array.
    i = np.floor(xyz_m[:, 0] / cell_m).astype(np.int64)
    j = np.floor(xyz_m[:, 1] / cell_m).astype(np.int64)
    i0, j0 = int(i.min()), int(j.min())
    ni, nj = int(i.max()) - i0 + 1, int(j.max()) - j0 + 1
    if ni * nj > (1 << 22):
        return np.unique(_cell_keys(xyz_m, cell_m), return_inverse=True)
    flat = (i - i0) * nj + (j - j0)
    occ = np.bincount(flat, minlength=ni * nj) > 0
    cells = np.flatnonzero(occ)
    compact = np.cumsum(occ) - 1
    ci, cj = np.divmod(cells, nj)
    keys = (ci + i0 + (1 << 19)) * (1 << 20) + (cj + j0 + (1 << 19))
    return keys, compact[flat]


def fit_ground(xyz_m: np.ndarray, cell_m: float = 2.0, fit_range_m: float = 40.0,
               plane_tol_m: float = 0.3, ground_dev_m: float = 0.6, max_slope_deg: float = 15.0,
               seed: int = 0) -> GroundModel:
    """Ground model from the lowest point of each ``cell_m`` column (see module docstring)."""
    return _fit_ground(xyz_m, cell_m, fit_range_m, plane_tol_m, ground_dev_m, max_slope_deg, seed)[0]


def fit_split_ground(xyz_m: np.ndarray, cell_m: float = 2.0, ground_tol_m: float = 0.25, seed: int = 0):
    """(``fit_ground``, the is_ground mask of ``split_ground``) in one pass over the
    points: each point's column is known from the fit, so its local ground
    height needs no second key lookup (same values as ``height_at``)."""
    ground, inv, ok, gz = _fit_ground(xyz_m, cell_m, seed=seed)
    if len(xyz_m) == 0:
        return ground, np.zeros(0, bool)
    z_g = np.where(ok[inv], gz[inv], ground.plane_z(xyz_m[:, :2]))
    return ground, xyz_m[:, 2] - z_g < ground_tol_m


def _fit_ground(xyz_m, cell_m, fit_range_m=40.0, plane_tol_m=0.3, ground_dev_m=0.6, max_slope_deg=15.0,
                seed=0):
    if len(xyz_m) == 0:
        z = np.zeros(0)
        return GroundModel(np.zeros(3), cell_m, np.zeros(0, np.int64), z), np.zeros(0, np.int64), z.astype(bool), z
    uniq, inv = _columns(xyz_m, cell_m)
    z = xyz_m[:, 2]
    zmin = np.full(len(uniq), np.inf)
    np.minimum.at(zmin, inv, z)
    zmin_pt = zmin[inv]
    # Position of each column's lowest point (for the plane fit).
    is_min = z == zmin_pt
    first = np.full(len(uniq), -1)
    first[inv[is_min][::-1]] = np.nonzero(is_min)[0][::-1]
    lows = xyz_m[first]
    near = lows[:, 0] * lows[:, 0] + lows[:, 1] * lows[:, 1] < fit_range_m * fit_range_m
    fit_pts = lows[near] if near.sum() >= 3 else lows
    plane = _ransac_plane(fit_pts, plane_tol_m, max_slope_deg, np.random.default_rng(seed))
    dev = lows[:, 2] - (plane[0] * lows[:, 0] + plane[1] * lows[:, 1] + plane[2])
    ok = np.abs(dev) < ground_dev_m
    # A column's minimum is biased low by the range noise (2-3 sigma); the
    # mean of its points within 0.1 m of the minimum is not.
    band = z < zmin_pt + 0.1
    zb = np.bincount(inv[band], weights=z[band], minlength=len(uniq))
    nb = np.bincount(inv[band], minlength=len(uniq))
    gz = zb / np.maximum(nb, 1)
    return GroundModel(plane, cell_m, uniq[ok], gz[ok]), inv, ok, gz


def split_ground(xyz_m: np.ndarray, ground: GroundModel, ground_tol_m: float = 0.25,
                 below_tol_m: float = 1.0):
    """Masks (is_ground, is_below): points within ``ground_tol_m`` above the local ground,
    and points more than ``below_tol_m`` below it (mirror reflections off glass
    and wet roads: the real frame has points 48 m below the street)."""
    h = xyz_m[:, 2] - ground.height_at(xyz_m)
    return h < ground_tol_m, h < -below_tol_m
