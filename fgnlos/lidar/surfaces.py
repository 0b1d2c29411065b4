"""Algorithm 2: building surfaces among the clusters, and their top edges (eq. 2-3).

A cluster can hold more than one facade (two walls meeting at a corner are
one connected cluster), so each candidate cluster is first split into
vertical planar segments: vertical planes are lines in the top view, found
by a vectorised 2D RANSAC on the footprint of the cluster's voxels, then cut
where the points along the line leave a gap. Each segment gets its own eq. 1
box aligned with its plane, and the thresholds of Algorithm 2 (num_thres,
len_thres, hei_thres) plus planarity and verticality checks decide whether
it is a building surface. Everything is in the sensor (LiDAR) frame.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from .segmentation import Clusters


@dataclass
class Segment:
    """A vertical planar piece of one cluster (sensor frame, metres)."""

    cluster: int
    idx: np.ndarray  # voxel indices into Clusters.points_m
    n_points: int  # raw points
    p0_xy: np.ndarray  # (2,) one end of the footprint line
    p1_xy: np.ndarray  # (2,) the other end
    normal_xy: np.ndarray  # (2,) unit horizontal normal, towards the sensor origin
    offset_m: float  # distance sensor origin -> plane (horizontal)
    rms_m: float  # RMS distance of the points to the plane
    fill: float  # fraction of the points near the line (within band_m) that lie on the plane
    normal_tilt_deg: float  # 3D PCA normal's angle from the horizontal
    bottom_z_m: float  # ground height under the segment centre
    top_z_m: float  # highest scanned point
    top_elev_deg: float  # highest elevation angle of its points seen from the sensor
    cut_fraction: float  # fraction of its occupied 1 m columns whose top is the top beam

    @property
    def length_m(self) -> float:
        return float(np.linalg.norm(self.p1_xy - self.p0_xy))


@dataclass
class SurfaceRecord:
    """One building surface (Algorithm 2 output B_i) with its top edge (eq. 3).

    Sensor-frame values (``*_lidar_m``) are metres in the LiDAR frame; angles
    of E and F are skyplot degrees (azimuth clockwise from north) seen from
    the antenna for the given heading. E is the left end and F the right end
    of the top edge as seen from the sensor facing the wall.
    """

    id: int
    cluster: int
    n_points: int
    box: list  # eq. 1: x_c, y_c, z_c [m], roll, pitch, yaw [rad], d_len, d_wid, d_hei [m] (scanned part)
    e_lidar_m: list
    f_lidar_m: list
    normal_lidar: list  # unit horizontal normal toward the sensor
    length_m: float
    height_m: float  # extended height above street level (top edge - bottom edge)
    scanned_height_m: float  # highest scanned point above street level
    height_source: str  # 'list', 'footprint' or 'scan'
    truncated: bool  # height not extended and the scan reached the top of the FOV
    alpha_lidar_m: float  # eq. 2 literally: |box centre| in the LiDAR frame
    alpha_m: float  # eq. 2 from the antenna (box centre after eq. 4-5 transformation)
    normal_distance_m: float  # perpendicular distance antenna -> facade plane
    rms_m: float
    fill: float
    e_az_deg: float = float("nan")
    e_el_deg: float = float("nan")
    f_az_deg: float = float("nan")
    f_el_deg: float = float("nan")
    extra: dict = field(default_factory=dict)

    def to_json(self) -> dict:
        d = asdict(self)
        for k, v in d.items():
            if isinstance(v, float):
                d[k] = round(v, 4)
        return d


def _fit_line(xy: np.ndarray, w: np.ndarray):
    """Weighted total-least-squares line: (centre, unit direction)."""
    c = (xy * w[:, None]).sum(0) / w.sum()
    d = xy - c
    cov = (d * w[:, None]).T @ d
    _, vec = np.linalg.eigh(cov)
    return c, vec[:, 1]


def _ransac_line(xy: np.ndarray, w: np.ndarray, tol_m: float, rng, n_hyp: int):
    """Best line through ``xy`` by weighted inlier count; all hypotheses at once.

    Hand-written: no kept library offers a vectorised 2D line RANSAC with
    weights (skimage is not a dependency and loops over trials).
    """
    m = len(xy)
    i = rng.integers(0, m, size=(n_hyp, 2))
    a, b = xy[i[:, 0]], xy[i[:, 1]]
    d = b - a
    nd = np.linalg.norm(d, axis=1)
    ok = nd > 0.5  # short baselines give poor directions
    if not ok.any():
        return None
    a, d = a[ok], d[ok] / nd[ok, None]
    nrm = np.stack([-d[:, 1], d[:, 0]], axis=1)
    # Score the hypotheses on at most 1,000 points (one matrix product); the
    # winner is refined on all of them below.
    sub = rng.choice(m, 1000, replace=False) if m > 1000 else slice(None)
    dist = np.abs(xy[sub] @ nrm.T - (a * nrm).sum(1))
    score = w[sub] @ (dist < tol_m)
    j = int(np.argmax(score))
    inl = np.abs((xy - a[j]) @ nrm[j]) < tol_m
    # Two refinement passes: fit on inliers, re-select inliers.
    for _ in range(2):
        if inl.sum() < 2:
            return None
        c, u = _fit_line(xy[inl], w[inl])
        n = np.array([-u[1], u[0]])
        inl = np.abs((xy - c) @ n) < tol_m
    return c, u, inl


def _runs(t: np.ndarray, gap_m: float):
    """Split sorted-able positions ``t`` along a line into runs without gaps > gap_m."""
    order = np.argsort(t)
    cut = np.nonzero(np.diff(t[order]) > gap_m)[0] + 1
    return np.split(order, cut)


def extract_segments(cl: Clusters, ground, params, candidates) -> list[Segment]:
    """Vertical planar segments of the clusters ``candidates`` (see module docstring)."""
    rng = np.random.default_rng(params.seed)
    segs: list[Segment] = []
    for ci in candidates:
        idx_all = cl.members(ci)
        remaining = idx_all
        for _ in range(params.max_planes_per_cluster):
            if cl.weight[remaining].sum() < params.num_thres or len(remaining) < 8:
                break
            xy = cl.points_m[remaining, :2]
            w = cl.weight[remaining].astype(float)
            fit = _ransac_line(xy, w, params.plane_tol_m, rng, params.ransac_hypotheses)
            if fit is None:
                break
            c, u, inl = fit
            if inl.sum() < 8:
                break
            n = np.array([-u[1], u[0]])
            t_all = (xy - c) @ u
            s_all = (xy - c) @ n
            inl_idx = np.nonzero(inl)[0]
            for run in _runs(t_all[inl_idx], params.gap_m):
                sel = inl_idx[run]
                seg = _make_segment(cl, ground, params, ci, remaining, sel, c, u, n, t_all, s_all)
                if seg is not None:
                    segs.append(seg)
            remaining = remaining[~inl]
    return segs


def _make_segment(cl, ground, params, ci, remaining, sel, c, u, n, t_all, s_all):
    idx = remaining[sel]
    w = cl.weight[idx].astype(float)
    if w.sum() < params.num_thres:
        return None
    pts = cl.points_m[idx]
    # Refit the plane on this run alone (a gap may separate two parallel walls).
    c2, u2 = _fit_line(pts[:, :2], w)
    n2 = np.array([-u2[1], u2[0]])
    t = (pts[:, :2] - c2) @ u2
    t0, t1 = t.min(), t.max()
    s = (pts[:, :2] - c2) @ n2
    rms = float(np.sqrt((w * s * s).sum() / w.sum()))
    # Fill: of the cluster's voxels in a band of +-band_m around this run,
    # which weighted fraction lies on the plane? A wall ~1, a slice through
    # a tree crown or a bush much less.
    t_r = (cl.points_m[remaining, :2] - c2) @ u2
    s_r = (cl.points_m[remaining, :2] - c2) @ n2
    band = (np.abs(s_r) < params.band_m) & (t_r >= t0) & (t_r <= t1)
    wb = cl.weight[remaining][band].astype(float)
    on = np.abs(s_r[band]) < params.plane_tol_m
    fill = float((wb * on).sum() / max(wb.sum(), 1e-9))
    # Verticality from a 3D PCA of the segment (smallest eigenvector = normal).
    d3 = pts - (pts * w[:, None]).sum(0) / w.sum()
    ev, vec = np.linalg.eigh((d3 * w[:, None]).T @ d3)
    tilt = float(np.degrees(np.arcsin(min(1.0, abs(vec[2, 0])))))
    p0, p1 = c2 + t0 * u2, c2 + t1 * u2
    off = float(-c2 @ n2)
    if off < 0:  # orient the normal toward the sensor origin
        n2, off = -n2, -off
    mid = 0.5 * (p0 + p1)
    # Street level just in front of the facade: the ground column that holds
    # the wall's own base may only have its lowest ring, a ring spacing up.
    bottom = float(ground.height_at((mid + n2 * ground.cell_m)[None])[0])
    elev = np.degrees(np.arctan2(pts[:, 2], np.hypot(pts[:, 0], pts[:, 1])))
    # Is the surface cut by the top of the field of view along most of its
    # length (a facade), or only where it is nearest (a bus, a row of cars)?
    col = np.floor(t - t0).astype(np.int64)
    col_top = np.full(col.max() + 1, -np.inf)
    np.maximum.at(col_top, col, elev)
    occ = np.isfinite(col_top)
    cut = float((col_top[occ] >= params.fov_top_deg - params.fov_margin_deg).mean())
    return Segment(ci, idx, int(w.sum()), p0, p1, n2, abs(off), rms, fill, tilt, bottom,
                   float(pts[:, 2].max()), float(elev.max()), cut)


def is_building(seg: Segment, params) -> tuple[bool, str]:
    """Algorithm 2's test (lines 3-5) plus planarity/verticality; returns (ok, reason)."""
    scanned_h = seg.top_z_m - seg.bottom_z_m
    reaches_top = seg.cut_fraction >= params.min_cut_fraction
    if seg.n_points <= params.num_thres:
        return False, "num"
    if seg.length_m <= params.len_thres_m:
        return False, "len"
    if seg.fill < params.min_fill or seg.rms_m > params.max_rms_m:
        return False, "planarity"
    if seg.normal_tilt_deg > params.max_tilt_deg:
        return False, "verticality"
    if scanned_h > params.hei_thres_m:
        return True, "ok"
    # Facades nearer than ~20 m are cut by the top beam below hei_thres; such
    # a surface is taken when the top beam cuts it along most of its length
    # and it is longer than any road vehicle.
    if reaches_top and scanned_h > params.hei_min_truncated_m and seg.length_m > params.len_thres_truncated_m:
        return True, "ok-truncated"
    return False, "hei"
