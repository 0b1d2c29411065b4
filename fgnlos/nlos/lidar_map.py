"""LiDAR + building map: one facade set per epoch from the scan and a (noisy) map.

The paper completes LiDAR surfaces with a building height list (Algorithm 2)
and sees only what the scan sees. A city map adds what the scan cannot see
(beyond its 80 m range, behind a bus, across a cross street), but it is
1-2 m off per building and incomplete. Per GNSS epoch:

1. Height extension (Algorithm 2's getHeight): the map is the height list.
   Each map footprint becomes one entry (centroid, height above its ground)
   of a :class:`fgnlos.lidar.heights.PointHeightList`, looked up at the
   smoothed position (``lidar.prior``, by default the previous window fix
   moved by dead reckoning) exactly as the LiDAR-only path looks its list up.
2. Alignment (:func:`align_to_map`): the facades the LiDAR measured relative
   to the antenna (the frame's and those remembered over ``lidar.map_s``) are
   registered against the map's footprint edges: the 2D antenna position
   p + d and a heading correction r minimise, over points sampled every
   ``sample_m`` along each LiDAR top edge, the distance to the line of the
   map edge associated with it (parallel within ``match_angle_deg``, facing
   the same way, within a gate that shrinks over ``iterations``), under a
   Huber loss (``huber_m``: the per-building map offsets of 1-2 m are
   outliers of a common offset) plus the priors d ~ N(0, prior_sigma_m^2),
   r ~ N(0, heading_sigma_deg^2): a wall along the street fixes only the
   cross-street offset, the prior holds the along-street one.
   ``scipy.optimize.least_squares`` solves it; the association (an ICP on
   segments: a few tens of walls against a few hundred edges) is written
   here with numpy because no maintained library registers 2D segments
   against polygon edges with per-pair normal gates.
3. Map facades (:func:`map_facades_at`): every footprint edge within
   ``max_range_m`` of the aligned position that faces it becomes a facade,
   posed relative to the antenna at that position, heights from the map.
   LiDAR facades take precedence: a map edge is cut where a LiDAR facade lies
   on it (parallel, within ``cover_dist_m``), and only pieces longer than
   ``min_piece_m`` are kept.

Detection (Algorithm 3) and correction (eq. 7-9, the reflector) then run on
the union, unchanged (:func:`fgnlos.nlos.apply_nlos`).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.lidar.types import Facades

MAP_EDGE_ID_OFFSET = 200_000  # ids of map facades: offset + footprint-edge index
LIDAR_MAP_STATUS = "LiDAR only: the building map does not reach the drive"


@dataclass(frozen=True)
class LidarMapParams:
    """Alignment and map-facade settings (config ``map.lidar``; geometry, not fitted).

    prior_sigma_m : sigma of the smoothed position's error [m] (window fixes in a canyon: 3-5 m)
    heading_sigma_deg : sigma of the heading correction [deg]
    huber_m : Huber threshold of a point-to-line distance [m] (map offsets 1-2 m)
    gates_m : association gate of each iteration [m], widest first
    match_angle_deg : a LiDAR facade and a map edge are parallel within this [deg]
    sample_m : spacing of the points sampled along a LiDAR top edge [m]
    min_matched : fewer matched LiDAR facades than this: the prior is kept
    max_range_m : map facades farther than this horizontally are not added [m] (the truth set uses 100 m)
    cover_dist_m, cover_margin_m : a LiDAR facade covers a map edge (parallel) within this distance
        of its line, over its extent plus this margin at each end [m]
    min_piece_m : uncovered map-edge pieces shorter than this are dropped [m]
    snap_m : a map-facade end within this of a LiDAR facade end is moved onto it [m], so that the
        outline is continuous there (a joint of Algorithm 3, ``nlos.joint_gap_m``) and not a free end
        with its theta_thres margin; the map is 1-2 m off, the LiDAR end is the measured one
    all_edges : every footprint edge within range is a facade, also the ones facing away from the
        antenna: a prism blocks a ray wherever it crosses a wall below the roof, and a building's
        far walls end its front walls at its corners (joints, not free ends with a theta_thres gap:
        a map's corners are known to its 1-2 m, not uncertain like a scanned surface's cut end)
    track_gain : the prior of epoch k is the aligned position of k-1 moved by dead reckoning,
        pulled toward the smoothed GNSS position by this share (1: the GNSS prior alone each
        epoch). Tracking keeps the registration locked where a GNSS prior 10 m off would match the
        wrong walls; the pull bounds a wrong lock and lets GNSS fix the along-street position
        that walls along the street cannot
    search_radius_m, search_step_m : where no registration is tracked (the first epoch, or the
        tracked one matched fewer than ``min_inlier_share`` of the LiDAR facades), the start of
        the registration is the best of a grid of candidate positions within this radius of the
        prior (outside footprints, scored by the truncated point-to-edge distances), not the prior
        itself: in a canyon the smoothed GNSS position is 10-20 m off across the street for
        minutes, farther than any association gate reaches
    min_inlier_share : share of LiDAR facades a tracked registration must match
    antenna_height_m : antenna above the street [m] (the map facades' bottom and tops)
    """

    prior_sigma_m: float = 5.0
    heading_sigma_deg: float = 1.0
    huber_m: float = 0.5
    gates_m: tuple = (8.0, 4.0, 2.5)
    match_angle_deg: float = 10.0
    sample_m: float = 2.0
    min_matched: int = 1
    max_range_m: float = 100.0
    cover_dist_m: float = 3.0
    cover_margin_m: float = 0.5
    min_piece_m: float = 3.0
    snap_m: float = 2.0
    all_edges: bool = True
    track_gain: float = 0.1
    search_radius_m: float = 20.0
    search_step_m: float = 2.0
    min_inlier_share: float = 0.5
    antenna_height_m: float = 2.0

    def __post_init__(self):
        if not (isinstance(self.track_gain, (int, float)) and 0.0 < self.track_gain <= 1.0):
            raise ConfigError("map.lidar.track_gain", f"must be in (0, 1], got {self.track_gain!r}")
        if not (0.0 <= self.min_inlier_share <= 1.0 and self.search_step_m > 0):
            raise ConfigError("map.lidar.min_inlier_share", "must be in [0, 1] (and search_step_m > 0)")
        for k in ("search_radius_m", "prior_sigma_m", "heading_sigma_deg", "huber_m", "match_angle_deg", "sample_m", "max_range_m",
                  "cover_dist_m", "cover_margin_m", "min_piece_m", "antenna_height_m"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise ConfigError(f"map.lidar.{k}", f"must be a finite number >= 0, got {v!r}")
        g = self.gates_m
        if not isinstance(self.all_edges, (bool, np.bool_)):
            raise ConfigError("map.lidar.all_edges", f"must be true or false, got {self.all_edges!r}")
        if not (isinstance(g, (list, tuple)) and len(g) >= 1 and all(isinstance(x, (int, float)) and x > 0 for x in g)):
            raise ConfigError("map.lidar.gates_m", f"must be a list of positive distances [m], got {g!r}")


@dataclass
class Alignment:
    """Result of :func:`align_to_map` at one epoch."""

    offset_m: np.ndarray  # (2,) east/north correction d of the prior [m]
    heading_rad: float  # heading correction r [rad] (LiDAR facades rotated by it)
    n_matched: int  # LiDAR facades associated with a map edge at the last gate
    matched_edge: np.ndarray = field(default_factory=lambda: np.zeros(0, int))  # (k,) map edge per LiDAR facade, -1


def _rot(theta: float) -> np.ndarray:
    """Rotation of ENU (east, north) vectors by ``theta`` counter-clockwise (a heading error of -theta)."""
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s], [s, c]])


class _Edges:
    """Footprint edges of a BuildingMap as lines: start a, unit direction u, length, normal m, building."""

    def __init__(self, bmap):
        self.map = bmap
        self.a = np.column_stack([bmap.ax, bmap.ay])
        d = np.column_stack([bmap.bx - bmap.ax, bmap.by - bmap.ay])
        self.length = np.linalg.norm(d, axis=1)
        ok = self.length > 1e-6
        self.u = np.where(ok[:, None], d / np.maximum(self.length, 1e-12)[:, None], 0.0)
        self.m = np.column_stack([self.u[:, 1], -self.u[:, 0]])  # a unit normal (either side)
        self.roof = bmap.edge_roof_m
        self.building = bmap.edge_building
        self.ground = np.array([b.ground_h_m if b.ground_h_m is not None else np.nan for b in bmap.buildings])[self.building] \
            if len(self.building) else np.zeros(0)
        self.valid = ok

    def near(self, xy, radius_m: float) -> np.ndarray:
        """Edges whose segment lies within ``radius_m`` of a point."""
        rel = np.asarray(xy, float)[None] - self.a
        s = np.clip(np.einsum("ij,ij->i", rel, self.u), 0.0, self.length)
        d = np.linalg.norm(rel - s[:, None] * self.u, axis=1)
        return np.flatnonzero(self.valid & (d <= radius_m))


def _samples(fac: Facades, step_m: float):
    """Points every ``step_m`` along each facade's top edge (antenna ENU xy) and their facade index."""
    pts, owner = [], []
    for i in range(fac.n):
        e, f = fac.e_enu_m[i, :2], fac.f_enu_m[i, :2]
        n = max(2, int(np.ceil(np.linalg.norm(f - e) / max(step_m, 1e-3))) + 1)
        s = np.linspace(0.0, 1.0, n)
        pts.append(e[None] + s[:, None] * (f - e)[None])
        owner.append(np.full(n, i))
    if not pts:
        return np.zeros((0, 2)), np.zeros(0, int)
    return np.vstack(pts), np.concatenate(owner)


def _associate(fac: Facades, edges: _Edges, cand: np.ndarray, pos_xy, theta: float, gate_m: float, cos_tol: float) -> np.ndarray:
    """Map edge (index into ``edges``) of each LiDAR facade at pose (pos, theta), -1 where none passes the gates."""
    out = np.full(fac.n, -1, int)
    if len(cand) == 0 or fac.n == 0:
        return out
    R = _rot(theta)
    e = fac.e_enu_m[:, :2] @ R.T + pos_xy
    f = fac.f_enu_m[:, :2] @ R.T + pos_xy
    nl = fac.normal_enu[:, :2] @ R.T
    nl /= np.maximum(np.linalg.norm(nl, axis=1, keepdims=True), 1e-12)
    a, u, m, L = edges.a[cand], edges.u[cand], edges.m[cand], edges.length[cand]
    side = np.einsum("ij,ij->i", pos_xy[None] - a, m)
    mt = m * np.where(side >= 0, 1.0, -1.0)[:, None]  # map normal toward the antenna
    mid = 0.5 * (e + f)
    same = (nl @ mt.T) >= cos_tol  # (k, M) parallel and facing the same way
    dist = np.abs(np.einsum("kmj,mj->km", mid[:, None, :] - a[None], mt))
    s0 = np.einsum("kmj,mj->km", e[:, None, :] - a[None], u)
    s1 = np.einsum("kmj,mj->km", f[:, None, :] - a[None], u)
    lo, hi = np.minimum(s0, s1), np.maximum(s0, s1)
    overlap = np.minimum(hi, L[None]) - np.maximum(lo, 0.0)
    ok = same & (dist <= gate_m) & (overlap > -1.0)
    score = np.where(ok, dist, np.inf)
    j = np.argmin(score, axis=1)
    has = np.isfinite(score[np.arange(fac.n), j])
    out[has] = cand[j[has]]
    return out


def coarse_start(fac: Facades, edges: _Edges, prior_xy, p: LidarMapParams) -> np.ndarray:
    """The best start of the registration on a grid around the prior (``search_radius_m``, see the params).

    Score of a candidate antenna position c: over the points sampled along the LiDAR top
    edges, placed at c, the sum of min(d, g)^2 with d the distance to the nearest map edge
    parallel to the point's facade and facing c the same way, g the last association gate.
    Candidates inside a footprint are skipped (a car is not inside a building).
    """
    from fgnlos.maps.candidates import disc_offsets

    prior_xy = np.asarray(prior_xy, float)
    cands = prior_xy + disc_offsets(p.search_radius_m, p.search_step_m)
    cands = cands[~edges.map.inside(cands)]
    ecand = edges.near(prior_xy, p.max_range_m + p.search_radius_m)
    if len(cands) == 0 or len(ecand) == 0 or fac.n == 0:
        return prior_xy
    pts, owner = _samples(fac, p.sample_m)
    nl = fac.normal_enu[:, :2] / np.maximum(np.linalg.norm(fac.normal_enu[:, :2], axis=1, keepdims=True), 1e-12)
    a, u, m, L = edges.a[ecand], edges.u[ecand], edges.m[ecand], edges.length[ecand]
    cos_tol = np.cos(np.radians(p.match_angle_deg))
    nm = nl[owner] @ m.T  # (P,M) cosine with the edge's normal m (either sign)
    par = np.abs(nm) >= cos_tol
    g = float(p.gates_m[-1])
    score = np.empty(len(cands))
    for i, c in enumerate(cands):
        side = np.sign(np.einsum("ij,ij->i", c[None] - a, m))  # which side of each edge c is on
        ok = par & (nm * side[None] > 0)  # the LiDAR normal points from the wall toward c: same side
        w = pts + c
        rel = w[:, None, :] - a[None]  # (P,M,2)
        d = np.abs(np.einsum("pmj,mj->pm", rel, m))
        sa = np.einsum("pmj,mj->pm", rel, u)
        ok &= (sa >= -1.0) & (sa <= L[None] + 1.0)
        dmin = np.where(ok, d, np.inf).min(axis=1)
        score[i] = np.sum(np.minimum(dmin, g) ** 2)
    return cands[int(np.argmin(score))]


def align_to_map(fac: Facades, edges: _Edges, prior_xy, p: LidarMapParams) -> Alignment:
    """Register the LiDAR facades (antenna ENU) against the map edges near the prior (module doc, step 2)."""
    from scipy.optimize import least_squares

    prior_xy = np.asarray(prior_xy, float)
    if fac is None or fac.n == 0:
        return Alignment(np.zeros(2), 0.0, 0, np.zeros(0, int))
    cand = edges.near(prior_xy, p.max_range_m)
    pts, owner = _samples(fac, p.sample_m)
    cos_tol = np.cos(np.radians(p.match_angle_deg))
    sig_h = max(np.radians(p.heading_sigma_deg), 1e-6)
    x = np.zeros(3)  # d_east, d_north, theta
    match = np.full(fac.n, -1, int)
    for gate in p.gates_m:
        match = _associate(fac, edges, cand, prior_xy + x[:2], x[2], float(gate), cos_tol)
        if np.sum(match >= 0) < p.min_matched:
            return Alignment(np.zeros(2), 0.0, int(np.sum(match >= 0)), match)
        use = match[owner] >= 0
        q, j = pts[use], match[owner[use]]
        a, m = edges.a[j], edges.m[j]

        def resid(v, q=q, a=a, m=m):
            w = q @ _rot(v[2]).T + prior_xy + v[:2]
            r = np.einsum("ij,ij->i", w - a, m)
            return np.concatenate([r, v[:2] / p.prior_sigma_m * p.huber_m, [v[2] / sig_h * p.huber_m]])

        # priors scaled into the Huber's quadratic zone (|r| <= huber_m for 1 sigma), so they act as Gaussians
        x = least_squares(resid, x, loss="huber", f_scale=p.huber_m, method="trf", x_scale=[1.0, 1.0, 0.01]).x
    match = _associate(fac, edges, cand, prior_xy + x[:2], x[2], float(p.gates_m[-1]), cos_tol)
    return Alignment(x[:2].copy(), float(x[2]), int(np.sum(match >= 0)), match)


def rotate_facades(fac: Facades, theta: float) -> Facades:
    """The facades turned by a heading correction ``theta`` about the antenna (vertical axis)."""
    if fac.n == 0 or theta == 0.0:
        return fac
    R = _rot(theta)
    e, f, n = fac.e_enu_m.copy(), fac.f_enu_m.copy(), fac.normal_enu.copy()
    e[:, :2] = e[:, :2] @ R.T
    f[:, :2] = f[:, :2] @ R.T
    n[:, :2] = n[:, :2] @ R.T
    return Facades(e, f, fac.bottom_z_m.copy(), n, fac.normal_distance_m.copy(), fac.alpha_m.copy(), fac.truncated.copy(), fac.ids)


def extend_heights(fac: Facades, match: np.ndarray, edges: _Edges, heights, llh) -> Facades:
    """Algorithm 2's height extension with the map as the height list, at the aligned position.

    A LiDAR facade takes the larger of the height (above its ground) of the building whose
    edge the registration matched it to and of the tallest map building behind it
    (``PointHeightList.lookup`` with its scanned extent, at ``llh`` = the aligned antenna: a
    tower set back on the matched podium bounds the sky above the podium's facade), never
    below its scanned top (a lower map entry is a neighbour, as in
    :mod:`fgnlos.lidar.perception`). A facade that finds no height keeps its scanned one and
    its ``truncated`` flag.
    """
    if fac.n == 0:
        return fac
    h = np.full(fac.n, np.nan)
    has = match >= 0
    h[has] = edges.roof[match[has]] - edges.ground[match[has]]
    if heights is not None:
        # the tallest building behind (a tower set back on the matched podium bounds the sky above it)
        c = np.column_stack([0.5 * (fac.e_enu_m[:, :2] + fac.f_enu_m[:, :2]), fac.bottom_z_m])
        half = 0.5 * np.linalg.norm(fac.f_enu_m[:, :2] - fac.e_enu_m[:, :2], axis=1)
        h = np.fmax(h, heights.lookup(c, fac.normal_enu, llh, half_length_m=half))
    ok = np.isfinite(h)
    e, f = fac.e_enu_m.copy(), fac.f_enu_m.copy()
    scanned_e, scanned_f = e[:, 2] - fac.bottom_z_m, f[:, 2] - fac.bottom_z_m
    e[ok, 2] = fac.bottom_z_m[ok] + np.fmax(h[ok], scanned_e[ok])
    f[ok, 2] = fac.bottom_z_m[ok] + np.fmax(h[ok], scanned_f[ok])
    return Facades(e, f, fac.bottom_z_m.copy(), fac.normal_enu.copy(), fac.normal_distance_m.copy(), fac.alpha_m.copy(),
                   fac.truncated & ~ok, fac.ids)


def _subtract(lo: float, hi: float, cuts: list) -> list:
    """[lo, hi] minus the union of intervals ``cuts``: the remaining pieces."""
    pieces = [(lo, hi)]
    for c0, c1 in sorted(cuts):
        nxt = []
        for a, b in pieces:
            if c1 <= a or c0 >= b:
                nxt.append((a, b))
                continue
            if c0 > a:
                nxt.append((a, c0))
            if c1 < b:
                nxt.append((c1, b))
        pieces = nxt
    return pieces


def map_facades_at(edges: _Edges, pos_xy, antenna_z_m: float, lidar: Facades | None, p: LidarMapParams) -> Facades:
    """Map footprint edges facing ``pos_xy`` within range, as facades relative to the antenna, minus the LiDAR's.

    ``antenna_z_m``: the antenna's height in the map frame (ellipsoidal); ``lidar``: the
    (aligned) LiDAR facades in antenna ENU, which take precedence where they lie on an edge.
    """
    pos_xy = np.asarray(pos_xy, float)
    cand = edges.near(pos_xy, p.max_range_m)
    if len(cand) == 0:
        return Facades.empty()
    a, u, m, L = edges.a[cand], edges.u[cand], edges.m[cand], edges.length[cand]
    side = np.einsum("ij,ij->i", pos_xy[None] - a, m)
    keep = np.abs(side) >= 1.0  # the antenna in front of the plane (not on it: an alignment error)
    # a footprint edge is a facade on its outer side only: the antenna must be outside the footprint
    outside = ~edges.map.inside(pos_xy[None])[0]
    if not outside:
        return Facades.empty()
    mt = m * np.where(side >= 0, 1.0, -1.0)[:, None]
    if not p.all_edges:
        # outer side only: a point just in front of the edge's midpoint (toward the antenna) lies outside its footprint
        probe = a + 0.5 * L[:, None] * u + 0.2 * mt
        keep &= ~edges.map.inside(probe)
    cuts: list = [[] for _ in range(len(cand))]
    if lidar is not None and lidar.n:
        e = lidar.e_enu_m[:, :2] + pos_xy
        f = lidar.f_enu_m[:, :2] + pos_xy
        nl = lidar.normal_enu[:, :2] / np.maximum(np.linalg.norm(lidar.normal_enu[:, :2], axis=1, keepdims=True), 1e-12)
        cos_tol = np.cos(np.radians(p.match_angle_deg))
        par = (nl @ mt.T) >= cos_tol
        d0 = np.einsum("kmj,mj->km", e[:, None, :] - a[None], mt)
        d1 = np.einsum("kmj,mj->km", f[:, None, :] - a[None], mt)
        on = par & (np.abs(0.5 * (d0 + d1)) <= p.cover_dist_m)
        s0 = np.einsum("kmj,mj->km", e[:, None, :] - a[None], u)
        s1 = np.einsum("kmj,mj->km", f[:, None, :] - a[None], u)
        for k, j in zip(*np.nonzero(on)):
            lo, hi = min(s0[k, j], s1[k, j]) - p.cover_margin_m, max(s0[k, j], s1[k, j]) + p.cover_margin_m
            cuts[j].append((lo, hi))
    E, F, idx = [], [], []
    for j in np.flatnonzero(keep):
        for lo, hi in _subtract(0.0, float(L[j]), cuts[j]):
            if hi - lo >= p.min_piece_m:
                E.append(a[j] + lo * u[j])
                F.append(a[j] + hi * u[j])
                idx.append(j)
    if not idx:
        return Facades.empty()
    idx = np.asarray(idx)
    E, F = np.asarray(E) - pos_xy, np.asarray(F) - pos_xy
    if lidar is not None and lidar.n and p.snap_m > 0:
        ends = np.vstack([lidar.e_enu_m[:, :2], lidar.f_enu_m[:, :2]])
        for X in (E, F):
            d = np.linalg.norm(X[:, None, :] - ends[None], axis=-1)
            j = np.argmin(d, axis=1)
            near = d[np.arange(len(X)), j] <= p.snap_m
            X[near] = ends[j[near]]
    ej = cand[idx]
    top = edges.roof[ej] - antenna_z_m
    # the plane through the (snapped) top edge, its normal toward the antenna
    dv = F - E
    nrm = np.column_stack([dv[:, 1], -dv[:, 0]]) / np.maximum(np.linalg.norm(dv, axis=1, keepdims=True), 1e-12)
    nrm *= np.where(np.einsum("ij,ij->i", E, nrm) > 0, -1.0, 1.0)[:, None]
    n3 = np.column_stack([nrm, np.zeros(len(idx))])
    dist = np.abs(np.einsum("ij,ij->i", E, nrm))
    bottom = np.full(len(idx), -p.antenna_height_m)
    mid = 0.5 * (E + F)
    alpha = np.sqrt(np.einsum("ij,ij->i", mid, mid) + (0.5 * (top + bottom)) ** 2)
    return Facades(np.column_stack([E, top]), np.column_stack([F, top]), bottom, n3, dist, alpha,
                   np.zeros(len(idx), bool), MAP_EDGE_ID_OFFSET + ej)


def concat_facades(a: Facades, b: Facades) -> Facades:
    if b.n == 0:
        return a
    if a.n == 0:
        return b
    return Facades(np.vstack([a.e_enu_m, b.e_enu_m]), np.vstack([a.f_enu_m, b.f_enu_m]), np.r_[a.bottom_z_m, b.bottom_z_m],
                   np.vstack([a.normal_enu, b.normal_enu]), np.r_[a.normal_distance_m, b.normal_distance_m],
                   np.r_[a.alpha_m, b.alpha_m], np.r_[a.truncated, b.truncated], np.r_[a.ids, b.ids])


def map_height_list(bmap):
    """The map as the paper's height list (Algorithm 2's getHeight): one entry per footprint,
    at its centroid, height above its ground [m] (:class:`fgnlos.lidar.heights.PointHeightList`)."""
    import pymap3d

    from fgnlos.lidar.heights import PointHeightList

    cen, h = [], []
    for b in bmap.buildings:
        if b.ground_h_m is None:
            continue
        cen.append(b.ring_enu_m[:-1].mean(axis=0))
        h.append(max(b.roof_h_m - b.ground_h_m, 0.1))
    if not cen:
        raise ConfigError("map.ground_height_m", "the map as a height list needs the ground height under its footprints")
    c = np.asarray(cen)
    lat, lon, _ = pymap3d.enu2geodetic(c[:, 0], c[:, 1], 0.0, bmap.origin_lat_deg, bmap.origin_lon_deg, 0.0)
    return PointHeightList(np.asarray(lat), np.asarray(lon), np.asarray(h), path=",".join(bmap.sources))


@dataclass
class LidarMapResult:
    """Per-epoch facades of the LiDAR+map source and what the alignment did."""

    facades: list
    offset_m: np.ndarray  # (E,2) alignment correction of the prior [m] (NaN where no frame)
    heading_rad: np.ndarray  # (E,)
    n_matched: np.ndarray  # (E,) LiDAR facades matched to a map edge
    n_lidar: np.ndarray  # (E,) LiDAR facades
    n_map: np.ndarray  # (E,) map facades added
    aligned_ecef_m: np.ndarray  # (E,3) aligned antenna position (NaN where no frame)

    def summary(self) -> dict:
        ok = np.isfinite(self.offset_m[:, 0])
        return {"epochs_aligned": int(np.sum(ok & (self.n_matched > 0))),
                "offset_median_m": round(float(np.median(np.linalg.norm(self.offset_m[ok], axis=1))), 3) if ok.any() else None,
                "lidar_facades_mean": round(float(np.mean(self.n_lidar[ok])), 2) if ok.any() else 0.0,
                "map_facades_mean": round(float(np.mean(self.n_map[ok])), 2) if ok.any() else 0.0,
                "matched_mean": round(float(np.mean(self.n_matched[ok])), 2) if ok.any() else 0.0}


def combine(frames: list, priors_ecef_m: np.ndarray, bmap, p: LidarMapParams, antenna_z_m: float,
            dr_xy_m: np.ndarray | None = None, heights=None) -> LidarMapResult:
    """Steps 2-3 of the module doc over a drive: per epoch align the LiDAR facades at the prior, add the map's.

    ``frames``: per-epoch LiDAR facades (antenna ENU; None: no frame, stays None);
    ``priors_ecef_m``: (E,3) smoothed positions; ``antenna_z_m``: antenna height in the map frame;
    ``dr_xy_m``: (E,2) dead-reckoning positions (odometer and heading) for the tracking of
    ``track_gain``; None aligns every epoch at its GNSS prior. ``heights``: the map as a height
    list (:func:`map_height_list`) for :func:`extend_heights` at the aligned position; None
    keeps the frames' heights (extended by perception already).
    """
    import pymap3d

    n = len(frames)
    edges = _Edges(bmap)
    out: list = [None] * n
    off = np.full((n, 2), np.nan)
    head = np.full(n, np.nan)
    nm, nl, nmap = np.zeros(n, int), np.zeros(n, int), np.zeros(n, int)
    aligned = np.full((n, 3), np.nan)
    track = None  # (aligned position, epoch) of the last registered epoch
    for k, fac in enumerate(frames):
        if fac is None or not np.all(np.isfinite(priors_ecef_m[k])):
            continue
        prior = bmap.enu(priors_ecef_m[k])[0][:2]
        al = None
        if track is not None and dr_xy_m is not None:
            pred = track[0] + (dr_xy_m[k] - dr_xy_m[track[1]])
            start = pred + p.track_gain * (prior - pred)
            al = align_to_map(fac, edges, start, p)
            if al.n_matched < max(p.min_matched, p.min_inlier_share * fac.n):
                al = None  # lost: search again around the GNSS prior
        if al is None:
            start = coarse_start(fac, edges, prior, p) if p.search_radius_m > 0 else prior
            al = align_to_map(fac, edges, start, p)
        pos = start + al.offset_m
        al.offset_m = pos - prior  # the correction of the GNSS prior, whatever the start
        track = (pos, k) if al.n_matched >= max(p.min_matched, 1) else None
        lid = rotate_facades(fac, al.heading_rad)
        if heights is not None:
            llh = pymap3d.ecef2geodetic(*bmap.ecef(np.r_[pos, antenna_z_m])[0])
            lid = extend_heights(lid, al.matched_edge, edges, heights, tuple(float(v) for v in llh))
        mf = map_facades_at(edges, pos, antenna_z_m, lid, p)
        out[k] = concat_facades(lid, mf)
        off[k], head[k], nm[k], nl[k], nmap[k] = al.offset_m, al.heading_rad, al.n_matched, fac.n, mf.n
        aligned[k] = bmap.ecef(np.r_[pos, antenna_z_m])[0]
    return LidarMapResult(out, off, head, nm, nl, nmap, aligned)


# ---------------------------------------------------------------- configuration (the provider itself: fgnlos.drives.lidar_map)

SIM_MAP = "sim"  # map.buildings: sim -> the simulated city's own footprints (with map.sim_noise)


def lidar_map_params(cfg: dict, antenna_height_m: float | None = None) -> LidarMapParams:
    """LidarMapParams from ``map.lidar`` (unknown keys refused by name)."""
    from dataclasses import replace

    from fgnlos.config import dataclass_from_dict

    sec = (cfg.get("map") or {}).get("lidar") or {}
    if not isinstance(sec, dict):
        raise ConfigError("map.lidar", f"must be a mapping of alignment settings, got {sec!r}")
    sec = dict(sec)
    if "gates_m" in sec:
        sec["gates_m"] = tuple(sec["gates_m"]) if isinstance(sec["gates_m"], (list, tuple)) else sec["gates_m"]
    p = dataclass_from_dict(LidarMapParams, sec, "map.lidar")
    if antenna_height_m is not None and "antenna_height_m" not in sec:
        p = replace(p, antenna_height_m=float(antenna_height_m))
    return p


def check_lidar_map_config(cfg: dict) -> None:
    """Refuse a bad ``map:`` section of the LiDAR+map source before any work (one line naming the key)."""
    from pathlib import Path

    from fgnlos.errors import InputError

    from .map_methods import MAP_FILE_KEYS, MapNlosParams

    m = cfg.get("map") or {}
    noise = m.get("sim_noise", "exact")
    from fgnlos.maps.noise import SIM_NOISE

    if noise not in SIM_NOISE:
        raise ConfigError("map.sim_noise", f"must be one of {', '.join(SIM_NOISE)}, got {noise!r}")
    files = m["buildings"] if isinstance(m["buildings"], list) else str(m["buildings"]).split(",")
    files = [str(f).strip() for f in files if str(f).strip()]
    if files != [SIM_MAP]:
        if SIM_MAP in files:
            raise ConfigError("map.buildings", "'sim' (the simulated city) stands alone, not in a list of files")
        if noise != "exact":
            raise ConfigError("map.sim_noise", "applies to map.buildings: sim (the simulated city), not to map files")
        for f in files:
            if not Path(f).exists():
                raise InputError(f, "does not exist (config key 'map.buildings')")
    lidar_map_params(cfg)
    from fgnlos.config import dataclass_from_dict

    dataclass_from_dict(MapNlosParams, {k: v for k, v in m.items() if k not in MAP_FILE_KEYS}, "map")
