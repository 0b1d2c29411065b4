"""A short local facade map: facades seen in the last T seconds, moved by dead reckoning.

The paper's Algorithm 3 uses only the facades of the current LiDAR frame. In a
canyon the frame misses facades that are occluded now (a bus, a podium) or
out of the top beam, although the same vehicle saw them a few seconds ago.
This module keeps those facades in a local, level dead-reckoning (DR) frame
and hands NLOS detection the union "current frame + remembered facades",
expressed in the current antenna ENU frame.

Dead reckoning: the measured INS heading (clockwise from north, with its yaw
noise) and a wheel-speed odometer, integrated with the trapezoid rule,

    p_k = p_{k-1} + 0.5 (v_{k-1} + v_k) dt_k * u(h_{k-1}, h_k),

u the mean unit direction (east = sin h, north = cos h) of the two headings.
The odometer is modelled by ``noisy_odometer``: a constant scale error
N(0, scale_sigma^2) per drive plus white N(0, white_sigma_mps^2) per sample
(defaults 1 % and 0.05 m/s, typical of a production wheel-speed sensor;
the simulation has no odometer, so its noise is made here from its own seed
stream). The DR frame's axes are the antenna ENU axes: over the few hundred
metres of a 20 s horizon the ENU frames of two antenna positions differ by
< 1e-4 rad (Earth curvature), far below the yaw noise, so facades move by
translation only. Up coordinates are kept relative to the antenna (a street
is level within a horizon of 20 s; the DR frame has no height). Hand-written
with numpy: a few tens of rectangles per epoch, no library does this
bookkeeping.

A frame facade that matches a map facade is output with the map's union
extent (its own plane and tops): the wall seen whole a few seconds ago and
cut now by a bus, a tree or the field of view keeps its ends.

Merging: a new facade and a map facade are the same plane when their normals
are within ``merge_angle_deg``, the new facade's midpoint lies within
``merge_dist_m`` of the map plane, and their horizontal extents overlap by at
least ``min_overlap`` of the shorter one (coplanar neighbouring buildings of
one street front touch but do not overlap, so they stay separate facades
with their own heights). The merged facade has the union of the extents, and
the observation-count-weighted mean of normal, plane offset and tops. A wall
that a frame saw cut by an occluder comes joined from perception
(``lidar.params.join_gap_m``). Temporary blockers (``Facades.temporary``: a
bus the scan sees) are output in their own frame and never kept.

Uncertainty: each map facade keeps the std of its ends' positions and of its
top (``Facades.end_sigma_m`` / ``top_sigma_m``, from perception). A merged end
or top is as sharp as its sharper observation (frames see an end from nearly
the same place: their errors are correlated, so no 1/sqrt(n)); a facade not in
this frame adds the odometer's scale error times the distance driven since it
was seen, and its ends never get a smaller margin than Table 1's theta
(``remembered_end_deg``). Algorithm 3 turns these into its margins
(``fgnlos.nlos.detection.facade_margins``).

Podiums (``podium_tops``, ``FacadeMapParams.podium_tops``, off by default): a height list gives a podium wall at the street
line the roof height of the tower set back behind it, so the list-completed
edge stands 40-150 m too high at the podium's plane and a ray passing over
the podium is called NLOS. The scan sees the podium's real top from afar
(``lidar.params.far_tops``: 40-100 m along the street the top beam clears a
10-25 m podium) before the wall is near enough to be segmented, where the top
beam cuts it. The map keeps those far tops (``Facades.far_tops_enu_m``, one
highest return per ground cell, over the horizon) and, for each facade whose
top the list raised (``Facades.list_depth_m``), reads the cells on its line:
where tops are seen on it well below the listed top, the facade gets the
seen top, and the listed top moves onto a set-back edge, parallel, behind it
by the setback the scan measures (returns above the podium top behind the
wall), or, unmeasured, by the list point's depth: that point is the
footprint centre of the building the height belongs to, and its face stands
in front of its centre, so the edge placed there is never higher on the sky
than the real face (no satellite it blocks is visible past the real one).

Public API:
  FacadeMapParams, noisy_odometer(speed_mps, seed, ...), dead_reckon(t_s, speed_mps, heading_rad),
  FacadeMap(params).update(t_s, pos_m, facades) -> Facades, map_facades(...) (whole drive)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.lidar.types import Facades

MAP_ID_OFFSET = 100_000  # ids of remembered facades: offset + map slot (frame facades keep their ids)
SETBACK_ID_OFFSET = 1_000_000  # ids of set-back edges (``podium_tops``): offset + the podium facade's id
_CELL_M = 1.0  # far-top cells of the map [m] (perception's lidar.params.far_top_cell_m default)


@dataclass(frozen=True)
class FacadeMapParams:
    """Local facade map settings (config ``lidar.map``; ``lidar.map_s`` is ``horizon_s``).

    horizon_s : a facade not seen for longer than this is forgotten [s]
    merge_angle_deg, merge_dist_m, min_overlap : same-plane test (module doc)
    max_range_m : remembered facades farther than this horizontally are not output [m]
        (the truth facade set of the simulation uses 100 m)
    min_distance_m : remembered facades whose plane is closer to the antenna than this
        (the vehicle is on or behind the plane: a DR error) are not output [m]
    odo_scale_sigma, odo_white_sigma_mps : odometer noise (``noisy_odometer``)
    odo_seed : extra seed of the odometer noise stream (combined with the drive seed)
    extend_seen : a frame facade that matches a map facade is output with the map's
        merged (union) extent along its own top edge (``FacadeMap._extend``);
        False outputs it as scanned
    fuse_seen : a frame facade that matches a map facade is output as the merged map
        facade itself (observation-weighted mean plane and tops, union extent,
        merged uncertainty): one wall seen over many frames is one facade whose
        pose averages the frames' yaw errors. Takes precedence over extend_seen.
    podium_tops : give a podium its seen far top and move the listed top onto a set-back
        edge (module doc, ``podium_tops``); needs the frames' far tops
        (``lidar.params.far_tops: true``); False (default): the listed top stays on the
        wall (the paper's Algorithm 2). Off by default because, measured on tuning seeds
        11-20 (LiDAR only, ``python -m fgnlos.map_study --lidar --sources lidar --seeds
        11,...,20 [--set lidar.map.podium_tops=true]``), it raises precision (mean canyon1
        0.986 -> 0.990, every seed up or equal; canyon2 0.994 -> 0.995) but lowers
        recall_over_2m (canyon1 0.883 -> 0.874, canyon2 0.854 -> 0.846): the podiums'
        tops are right (median error -0.07 m against the city, canyon2 seed 12) but the
        tower face over them is never seen from the street (the beams clearing a podium
        reach its plane beyond 100 m), so its edge stands where the scan saw free space,
        in front of the real face (median 8 m), and its ends get Algorithm 3's margins; the
        list height on the podium had also flagged rows that walls the scan never saw
        (across the street, a tower's side) truly block, 14 of the 24 lost on canyon2
        seed 13. wls_nc_reflector / wls 0.66 -> 0.64 (canyon1), 0.82 -> 0.83 (canyon2);
        fgo_window_nc_reflector_huber / fgo_window_huber 0.51 -> 0.50, 0.52 -> 0.50
    podium_line_tol_m : a far top is on a facade's line within this of its plane [m]:
        the plane fit's and the dead reckoning's error (0.1-0.5 m) plus the 1 m cells'
        half diagonal would be 1.2; 0.75 keeps the returns of a set-back face 1 m behind
        off the line while a wall's own returns (their exact positions, not cell
        centres, are kept) stay on it
    podium_min_cells : at least this many seen tops on the line (and within the facade's
        extent, 1 m in from each end) before its top is replaced: one cell can be a
        lamp post or a tree seen in front of the wall; 3 cells span 3 m of wall
    podium_drop_m : the seen top must lie this far below the listed top [m]; 6 m is
        2 x the list top's own sigma (``lidar.params.top_sigma_list_m`` 3 m), so a
        plain building whose list height is right is never cut
    far_top_sigma_m : std of a top seen from afar [m]: between the highest return and
        the next beam up lie r (tan(el + 1.33 deg) - tan(el)) = 0.9-2.3 m at 40-100 m,
        uniform: std 0.3-0.7 m; 0.7 the far end
    remembered_end_deg : the end of a remembered facade (not in this frame) is given
        at least the sigma that, at Algorithm 3's default 2 sigma, is Table 1's
        theta_thres (5 deg) at its distance: that end is not re-measured now, and
        it carries every merge and the dead reckoning since (its per-end margin
        then never drops below the paper's). 0: its own merged sigma only.
    """

    horizon_s: float = 20.0
    merge_angle_deg: float = 5.0
    merge_dist_m: float = 1.0
    min_overlap: float = 0.5
    max_range_m: float = 100.0
    min_distance_m: float = 1.0
    odo_scale_sigma: float = 0.01
    odo_white_sigma_mps: float = 0.05
    odo_seed: int = 0
    extend_seen: bool = True
    fuse_seen: bool = False
    remembered_end_deg: float = 5.0
    podium_tops: bool = False
    podium_line_tol_m: float = 0.75
    podium_min_cells: int = 3
    podium_drop_m: float = 6.0
    far_top_sigma_m: float = 0.7

    def __post_init__(self):
        for k in ("horizon_s", "merge_angle_deg", "merge_dist_m", "min_overlap", "max_range_m",
                  "min_distance_m", "odo_scale_sigma", "odo_white_sigma_mps", "remembered_end_deg",
                  "podium_line_tol_m", "podium_min_cells", "podium_drop_m", "far_top_sigma_m"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float, np.floating)) and np.isfinite(v) and v >= 0):
                raise ConfigError(f"lidar.map.{k}", f"must be a finite number >= 0, got {v!r}")
        for k in ("extend_seen", "fuse_seen", "podium_tops"):
            if not isinstance(getattr(self, k), (bool, np.bool_)):
                raise ConfigError(f"lidar.map.{k}", f"must be true or false, got {getattr(self, k)!r}")
        if self.podium_min_cells < 1:
            raise ConfigError("lidar.map.podium_min_cells", f"must be >= 1, got {self.podium_min_cells!r}")
        if self.min_overlap > 1:
            raise ConfigError("lidar.map.min_overlap", f"must be in [0, 1], got {self.min_overlap!r}")


def noisy_odometer(speed_mps, seed: int, scale_sigma: float = 0.01, white_sigma_mps: float = 0.05,
                   odo_seed: int = 0) -> np.ndarray:
    """Wheel-speed odometer [m/s]: v (1 + s) + w, s ~ N(0, scale_sigma^2) once, w ~ N(0, white^2) per sample."""
    v = np.asarray(speed_mps, float)
    rng = np.random.default_rng([int(seed), 9001, int(odo_seed)])  # own stream, not one of the simulation's
    s = rng.standard_normal() * scale_sigma
    return v * (1.0 + s) + rng.standard_normal(v.shape) * white_sigma_mps


def dead_reckon(t_s, speed_mps, heading_rad) -> np.ndarray:
    """(n,2) east/north position [m] of the vehicle in the DR frame (0 at the first epoch).

    t_s : (n,) epoch times [s]; speed_mps : (n,) forward speed; heading_rad : (n,)
    clockwise from north. Trapezoid rule with the mean direction of the two headings.
    """
    t = np.asarray(t_s, float)
    v = np.asarray(speed_mps, float)
    h = np.asarray(heading_rad, float)
    u = np.stack([np.sin(h), np.cos(h)], axis=-1)  # heading clockwise from north -> (east, north)
    if len(t) < 2:
        return np.zeros((len(t), 2))
    um = u[1:] + u[:-1]
    um /= np.maximum(np.linalg.norm(um, axis=1, keepdims=True), 1e-12)
    step = (0.5 * (v[1:] + v[:-1]) * np.diff(t))[:, None] * um
    return np.vstack([np.zeros((1, 2)), np.cumsum(step, axis=0)])


class FacadeMap:
    """Facades remembered in the DR frame; ``update`` adds one frame and returns the union."""

    def __init__(self, params: FacadeMapParams | None = None):
        self.p = params or FacadeMapParams()
        self._cos_tol = np.cos(np.radians(self.p.merge_angle_deg))
        z2, z = np.zeros((0, 2)), np.zeros(0)
        # per map facade: top-corner horizontal positions (DR frame), their up coordinates
        # (antenna-relative), bottom and squared box-centre heights, unit normal, observation count, last seen
        self.e_xy, self.f_xy, self.normal = z2, z2.copy(), z2.copy()
        self.e_z, self.f_z, self.bottom_z, self.centre_z2 = z, z.copy(), z.copy(), z.copy()
        self.n_obs, self.last_s = z.copy(), z.copy()
        self.truncated = np.zeros(0, bool)
        # uncertainty (``Facades.end_sigma_m`` / ``top_sigma_m``; NaN when the frame had none) and
        # the DR position at which each facade was last seen (dead-reckoning drift since then)
        self.end_sig, self.top_sig, self.seen_xy = z2.copy(), z.copy(), z2.copy()
        # where each map facade's top came from (``Facades.list_depth_m``, ``scanned_top_z_m``; NaN unknown)
        self.list_depth, self.scan_top = z.copy(), z.copy()
        # far tops (``Facades.far_tops_enu_m``): per DR-frame cell key, the highest return's
        # position (DR frame), up coordinate, seen flag, and when it was last observed
        self.top_key = np.zeros(0, np.int64)
        self.top_xy, self.top_z, self.top_seen, self.top_s = z2.copy(), z.copy(), np.zeros(0, bool), z.copy()
        # and, for the highest return, where the antenna was (DR frame) and the beam above's free range
        self.top_obs, self.top_free = z2.copy(), z.copy()

    @property
    def n(self) -> int:
        return len(self.n_obs)

    def update(self, t_s: float, pos_m, facades: Facades) -> Facades:
        """Add the frame's facades (antenna ENU at DR position ``pos_m`` (2,)), forget old ones,
        and return the frame's facades followed by the remembered ones not seen in this frame,
        all in the antenna ENU frame at ``pos_m``."""
        pos = np.asarray(pos_m, float).reshape(2)
        keep = self.last_s >= t_s - self.p.horizon_s
        self._select(keep)
        seen = np.zeros(self.n, bool)
        new_rows, pairs = [], []
        temporary = facades.temporary_mask
        for i in range(facades.n):
            if temporary[i]:
                continue  # a blocker of this frame only (a bus): never remembered
            j = self._match(facades, i, pos)
            if j < 0:
                new_rows.append(i)
            else:
                self._merge(j, facades, i, pos, t_s)
                seen[j] = True
                pairs.append((i, j))
        out_idx = np.flatnonzero(~seen)  # remembered, not in this frame (computed before appending)
        self._append(facades, np.asarray(new_rows, int), pos, t_s)
        if self.p.podium_tops:
            self._add_tops(facades.far_tops_enu_m, pos, t_s)
        if self.p.fuse_seen and pairs:
            # a wall seen again is output as the map's merged facade (the observation-weighted
            # mean of its planes and tops over the horizon, the union extent): the frame's own
            # yaw and fit errors average out instead of each frame's copy standing alone
            i_seen = np.array([i for i, _ in pairs])
            j_seen = np.array([j for _, j in pairs])
            rest = np.setdiff1d(np.arange(facades.n), i_seen)
            fused = self._facades_at(pos, j_seen, keep_all=True)
            fused.ids = np.asarray(facades.ids)[i_seen]
            frame = _concat(_take(facades, rest), fused)
        else:
            frame = self._extend(facades, pairs, pos) if self.p.extend_seen and pairs else facades
        out = _concat(frame, self._facades_at(pos, out_idx))
        if self.p.podium_tops and len(self.top_z):
            tops = np.c_[self.top_xy - pos, self.top_z, self.top_seen, self.top_free, self.top_obs - pos]
            out = podium_tops(out, tops, self.p)
        out.list_columns_enu_m = facades.list_columns_enu_m  # the frame's, in the same antenna frame
        return out

    def _add_tops(self, tops, pos, t_s: float):
        """Keep the frame's far tops (antenna ENU at ``pos``) in the DR frame: per cell the
        highest return over the horizon and its seen flag; forget cells older than the horizon."""
        keep = self.top_s >= t_s - self.p.horizon_s
        key, xy, z, sn, ts = self.top_key[keep], self.top_xy[keep], self.top_z[keep], self.top_seen[keep], self.top_s[keep]
        obs, free = self.top_obs[keep], self.top_free[keep]
        if tops is not None and len(tops):
            t = np.asarray(tops, float)
            txy = t[:, :2] + pos
            c = np.floor(txy / _CELL_M).astype(np.int64)
            key = np.r_[key, c[:, 0] * 1_000_003 + c[:, 1]]
            xy = np.vstack([xy, txy])
            z = np.r_[z, t[:, 2]]
            sn = np.r_[sn, t[:, 3] > 0.5]
            ts = np.r_[ts, np.full(len(t), float(t_s))]
            obs = np.vstack([obs, np.broadcast_to(pos, (len(t), 2))])
            free = np.r_[free, t[:, 4] if t.shape[1] > 4 else np.zeros(len(t))]
            order = np.lexsort((z, key))
            ks = key[order]
            last = np.r_[ks[1:] != ks[:-1], True]
            top = order[last]  # the highest return of each cell
            # a cell is as recent as its newest observation
            grp = np.cumsum(np.r_[True, ks[1:] != ks[:-1]]) - 1
            newest = np.zeros(int(grp[-1]) + 1)
            np.maximum.at(newest, grp, ts[order])
            key, xy, z, sn, ts, obs, free = key[top], xy[top], z[top], sn[top], newest, obs[top], free[top]
        self.top_key, self.top_xy, self.top_z, self.top_seen, self.top_s = key, xy, z, sn, ts
        self.top_obs, self.top_free = obs, free

    # ----- internals ------------------------------------------------------------------
    def _extend(self, fac: Facades, pairs, pos) -> Facades:
        """The frame's facades, each matched one lengthened along its own top edge to the
        merged extent of its map facade (the union of what earlier frames saw of that wall:
        a wall now cut by a bus or by the field of view keeps the ends seen before). Plane,
        tops and alpha stay the frame's own."""
        e, f = fac.e_enu_m.copy(), fac.f_enu_m.copy()
        es, ts = _sigmas(fac)
        es = es.copy()
        for i, j in pairs:
            d = f[i, :2] - e[i, :2]
            length = float(np.linalg.norm(d))
            if length < 1e-6:
                continue
            u = d / length
            s = np.array([(self.e_xy[j] - pos - e[i, :2]) @ u, (self.f_xy[j] - pos - e[i, :2]) @ u])
            lo, hi = min(0.0, float(s.min())), max(length, float(s.max()))
            # each end: the frame's own, or the map's when the map reaches farther (its merged
            # sigma, the map's E or F whichever is that end)
            m_lo, m_hi = (0, 1) if s[0] <= s[1] else (1, 0)
            es[i] = [self.end_sig[j, m_lo] if lo < 0.0 else es[i, 0], self.end_sig[j, m_hi] if hi > length else es[i, 1]]
            e0 = e[i, :2].copy()
            e[i, :2], f[i, :2] = e0 + lo * u, e0 + hi * u
        return Facades(e, f, fac.bottom_z_m, fac.normal_enu, fac.normal_distance_m, fac.alpha_m, fac.truncated,
                       fac.ids, *_out_sigmas(es, ts), fac.temporary, fac.scanned_top_z_m, fac.list_depth_m)

    def _select(self, m):
        for name in ("e_xy", "f_xy", "normal", "e_z", "f_z", "bottom_z", "centre_z2", "n_obs", "last_s", "truncated",
                     "end_sig", "top_sig", "seen_xy", "list_depth", "scan_top"):
            setattr(self, name, getattr(self, name)[m])

    def _match(self, fac: Facades, i: int, pos) -> int:
        if self.n == 0:
            return -1
        n_i = np.asarray(fac.normal_enu[i, :2], float)
        e_i, f_i = fac.e_enu_m[i, :2] + pos, fac.f_enu_m[i, :2] + pos
        same_dir = self.normal @ n_i >= self._cos_tol
        mid = 0.5 * (e_i + f_i)
        off = np.abs(np.einsum("ij,ij->i", mid[None] - self.e_xy, self.normal))
        along, lo, hi = self._axis()
        s0 = np.einsum("ij,ij->i", e_i[None] - self.e_xy, along)
        s1 = np.einsum("ij,ij->i", f_i[None] - self.e_xy, along)
        nlo, nhi = np.minimum(s0, s1), np.maximum(s0, s1)
        overlap = np.minimum(hi, nhi) - np.maximum(lo, nlo)
        shorter = np.maximum(np.minimum(hi - lo, nhi - nlo), 1e-6)
        ok = same_dir & (off <= self.p.merge_dist_m) & (overlap >= self.p.min_overlap * shorter)
        if not ok.any():
            return -1
        return int(np.flatnonzero(ok)[np.argmin(off[ok])])

    def _axis(self):
        d = self.f_xy - self.e_xy
        length = np.linalg.norm(d, axis=1)
        along = d / np.maximum(length, 1e-12)[:, None]
        return along, np.zeros(self.n), length

    def _merge(self, j: int, fac: Facades, i: int, pos, t_s: float):
        w0 = self.n_obs[j]
        w = w0 + 1.0
        n = self.normal[j] * w0 + np.asarray(fac.normal_enu[i, :2], float)
        n /= np.linalg.norm(n)
        e_i, f_i = fac.e_enu_m[i, :2] + pos, fac.f_enu_m[i, :2] + pos
        # plane offset: weighted mean of the map's and the new facade's (n . p = c)
        c = (w0 * (n @ (0.5 * (self.e_xy[j] + self.f_xy[j]))) + n @ (0.5 * (e_i + f_i))) / w
        along = np.array([-n[1], n[0]])
        if along @ (self.f_xy[j] - self.e_xy[j]) < 0:
            along = -along  # keep E -> F direction of the map facade
        s = np.array([self.e_xy[j] @ along, self.f_xy[j] @ along, e_i @ along, f_i @ along])
        zs = np.array([self.e_z[j], self.f_z[j], fac.e_enu_m[i, 2], fac.f_enu_m[i, 2]])
        # the map's E/F tops and the new one's, as weighted means at the union's ends
        sa, sb = s[:2], s[2:]
        sign = 1.0 if (sb[1] - sb[0]) >= 0 else -1.0
        if sign < 0:
            sb, zs[2:] = sb[::-1], zs[2:][::-1]
        lo, hi = min(sa[0], sb[0]), max(sa[1], sb[1])
        es_new, ts_new = _sigmas(fac)
        es_new = es_new[i] if sign > 0 else es_new[i][::-1]
        es_map = np.hypot(self.end_sig[j], self._drift_m(j, pos))
        self.end_sig[j] = [_end_sigma(sa[0], sb[0], es_map[0], es_new[0], w0, -1.0),
                           _end_sigma(sa[1], sb[1], es_map[1], es_new[1], w0, 1.0)]
        # a top's error is mostly the height lookup's, shared by the frames: no 1/sqrt(n)
        self.top_sig[j] = np.fmin(self.top_sig[j], ts_new[i])
        self.seen_xy[j] = pos
        top_lo = (w0 * zs[0] + zs[2]) / w
        top_hi = (w0 * zs[1] + zs[3]) / w
        base = c * n
        self.e_xy[j] = base + lo * along
        self.f_xy[j] = base + hi * along
        self.normal[j] = n
        self.e_z[j], self.f_z[j] = top_lo, top_hi
        self.bottom_z[j] = (w0 * self.bottom_z[j] + fac.bottom_z_m[i]) / w
        cz = _centre_z2(fac, i)
        self.centre_z2[j] = (w0 * self.centre_z2[j] + cz) / w
        self.n_obs[j] = w
        self.last_s[j] = t_s
        self.truncated[j] = bool(fac.truncated[i])
        ld, st = _origins(fac)
        if np.isfinite(ld[i]):
            self.list_depth[j] = ld[i]
        self.scan_top[j] = np.fmax(self.scan_top[j], st[i])

    def _append(self, fac: Facades, rows, pos, t_s: float):
        if len(rows) == 0:
            return
        self.e_xy = np.vstack([self.e_xy, fac.e_enu_m[rows, :2] + pos])
        self.f_xy = np.vstack([self.f_xy, fac.f_enu_m[rows, :2] + pos])
        nrm = np.asarray(fac.normal_enu[rows, :2], float)
        self.normal = np.vstack([self.normal, nrm / np.linalg.norm(nrm, axis=1, keepdims=True)])
        self.e_z = np.r_[self.e_z, fac.e_enu_m[rows, 2]]
        self.f_z = np.r_[self.f_z, fac.f_enu_m[rows, 2]]
        self.bottom_z = np.r_[self.bottom_z, fac.bottom_z_m[rows]]
        self.centre_z2 = np.r_[self.centre_z2, [_centre_z2(fac, i) for i in rows]]
        self.n_obs = np.r_[self.n_obs, np.ones(len(rows))]
        self.last_s = np.r_[self.last_s, np.full(len(rows), float(t_s))]
        self.truncated = np.r_[self.truncated, np.asarray(fac.truncated[rows], bool)]
        es, ts = _sigmas(fac)
        self.end_sig = np.vstack([self.end_sig, es[rows]])
        self.top_sig = np.r_[self.top_sig, ts[rows]]
        self.seen_xy = np.vstack([self.seen_xy, np.broadcast_to(pos, (len(rows), 2))])
        ld, st = _origins(fac)
        self.list_depth = np.r_[self.list_depth, ld[rows]]
        self.scan_top = np.r_[self.scan_top, st[rows]]

    def _facades_at(self, pos, idx, keep_all: bool = False) -> Facades:
        """Map facades ``idx`` in the antenna ENU frame at DR position ``pos``, range-filtered
        (``keep_all``: not filtered, for the facades of this frame)."""
        if len(idx) == 0:
            return Facades.empty()
        e = self.e_xy[idx] - pos
        f = self.f_xy[idx] - pos
        n = self.normal[idx].copy()
        flip = np.einsum("ij,ij->i", e, n) > 0  # normal toward the antenna (the origin), as perception does
        n[flip] *= -1
        dist = -np.einsum("ij,ij->i", e, n)
        # horizontal distance antenna -> segment EF
        d = f - e
        L2 = np.maximum(np.einsum("ij,ij->i", d, d), 1e-12)
        s = np.clip(-np.einsum("ij,ij->i", e, d) / L2, 0.0, 1.0)
        hd = np.linalg.norm(e + s[:, None] * d, axis=1)
        ok = (hd <= self.p.max_range_m) & (dist >= self.p.min_distance_m)
        if keep_all:
            ok[:] = True
        if not ok.any():
            return Facades.empty()
        e, f, n, dist, idx = e[ok], f[ok], n[ok], dist[ok], np.asarray(idx)[ok]
        e3 = np.c_[e, self.e_z[idx]]
        f3 = np.c_[f, self.f_z[idx]]
        mid = 0.5 * (e + f)
        alpha = np.sqrt(np.einsum("ij,ij->i", mid, mid) + self.centre_z2[idx])
        drift = self._drift_m(idx, pos)
        es = np.hypot(self.end_sig[idx], drift[:, None])
        if not keep_all and self.p.remembered_end_deg > 0:
            # an end not in this frame is not re-measured: at least the error that turns it by
            # remembered_end_deg at the antenna at 2 sigma (Table 1's theta at NlosParams.end_margin_z 2)
            r_end = np.c_[np.linalg.norm(e, axis=1), np.linalg.norm(f, axis=1)]
            es = np.fmax(es, r_end * np.tan(np.radians(self.p.remembered_end_deg)) / 2.0)
        return Facades(e3, f3, self.bottom_z[idx].copy(), np.c_[n, np.zeros(len(n))], dist, alpha, self.truncated[idx].copy(),
                       MAP_ID_OFFSET + idx, *_out_sigmas(es, self.top_sig[idx].copy()), None,
                       self.scan_top[idx].copy(), self.list_depth[idx].copy())

    def _drift_m(self, idx, pos):
        """Dead-reckoning error [m] accumulated since facade(s) ``idx`` were last seen: the
        odometer's scale error times the distance driven (straight-line bound of the path)."""
        return self.p.odo_scale_sigma * np.linalg.norm(np.asarray(pos, float) - self.seen_xy[idx], axis=-1)


def _centre_z2(fac: Facades, i: int) -> float:
    """Squared up offset [m^2] of the facade's box centre from the antenna, from alpha (eq. 2).

    alpha is the distance to the scanned box's centre, whose horizontal position is the
    top-edge midpoint; the remainder is vertical and does not change when the vehicle moves.
    """
    mid = 0.5 * (fac.e_enu_m[i, :2] + fac.f_enu_m[i, :2])
    return max(float(fac.alpha_m[i]) ** 2 - float(mid @ mid), 0.0)


def _take(fac: Facades, rows) -> Facades:
    rows = np.asarray(rows, int)
    sig = (None, None) if not fac.has_sigma else (np.asarray(fac.end_sigma_m)[rows], np.asarray(fac.top_sigma_m)[rows])
    tmp = None if fac.temporary is None else fac.temporary_mask[rows]
    ld, st = _origins(fac)
    return Facades(fac.e_enu_m[rows], fac.f_enu_m[rows], fac.bottom_z_m[rows], fac.normal_enu[rows],
                   fac.normal_distance_m[rows], fac.alpha_m[rows], fac.truncated[rows], np.asarray(fac.ids)[rows], *sig, tmp,
                   st[rows], ld[rows])


def _origins(fac: Facades):
    """(list_depth_m (k,), scanned_top_z_m (k,)) of a frame's facades, NaN where it carries none."""
    ld = np.full(fac.n, np.nan) if fac.list_depth_m is None else np.asarray(fac.list_depth_m, float).reshape(fac.n)
    st = np.full(fac.n, np.nan) if fac.scanned_top_z_m is None else np.asarray(fac.scanned_top_z_m, float).reshape(fac.n)
    return ld, st


def _sigmas(fac: Facades):
    """(end_sigma (k,2), top_sigma (k,)) of a frame's facades, NaN when it carries none."""
    if fac.has_sigma:
        return np.asarray(fac.end_sigma_m, float).reshape(fac.n, 2), np.asarray(fac.top_sigma_m, float).reshape(fac.n)
    return np.full((fac.n, 2), np.nan), np.full(fac.n, np.nan)


def _out_sigmas(es, ts):
    """Sigmas to hand detection: none at all when any is unknown (NaN)."""
    if not (np.all(np.isfinite(es)) and np.all(np.isfinite(ts))):
        return None, None
    return es, ts


def _end_sigma(s_map, s_new, sig_map, sig_new, w0, direction) -> float:
    """Sigma of one end of a merged facade.

    ``direction`` -1 for the low end, +1 for the high one. When the two
    observations put the end at the same place (within 2 sigma of each other)
    the merged end is known as well as the sharper of the two, not better:
    consecutive frames see the end from nearly the same place, through the same
    occluders, so their errors are not independent (tuning seeds 11-13: the
    remembered ends' rms error, 0.46-0.89 m, is no smaller than one frame's,
    0.37-0.58 m). Otherwise the observation reaching farther defines the end
    and keeps its sigma. (``w0`` the map's observation count, kept for callers.)
    """
    if abs(s_map - s_new) <= 2.0 * np.hypot(sig_map, sig_new):
        return float(min(sig_map, sig_new))
    return float(sig_new if direction * (s_new - s_map) > 0 else sig_map)


def _concat(a: Facades, b: Facades) -> Facades:
    if b.n == 0:
        return a
    if a.n == 0:
        return b
    sig = (None, None)
    if a.has_sigma and b.has_sigma:
        sig = (np.vstack([a.end_sigma_m, b.end_sigma_m]), np.r_[a.top_sigma_m, b.top_sigma_m])
    tmp = None if a.temporary is None and b.temporary is None else np.r_[a.temporary_mask, b.temporary_mask]
    (lda, sta), (ldb, stb) = _origins(a), _origins(b)
    return Facades(np.vstack([a.e_enu_m, b.e_enu_m]), np.vstack([a.f_enu_m, b.f_enu_m]),
                   np.r_[a.bottom_z_m, b.bottom_z_m], np.vstack([a.normal_enu, b.normal_enu]),
                   np.r_[a.normal_distance_m, b.normal_distance_m], np.r_[a.alpha_m, b.alpha_m],
                   np.r_[a.truncated, b.truncated], np.r_[a.ids, b.ids], *sig, tmp, np.r_[sta, stb], np.r_[lda, ldb])


def _free_depth(tops, e_xy, u, n, length: float) -> float:
    """Depth behind a wall [m] up to which the scan saw no set-back face over it.

    Each seen top's beam above passed over the wall at that cell and returned
    nothing (no return behind, else the setback is measured) up to its free
    range: from the cell on it runs behind the wall at the angle gamma between
    its ray and the wall, so over the wall's extent no face rises before depth
    (free - r1) sin(gamma), r1 the cell's range, the run cut where the ray
    leaves the extent. The largest over the seen tops (the tower is one face
    over the extent).
    """
    if len(tops) == 0 or tops.shape[1] < 7:
        return 0.0
    ray = tops[:, :2] - tops[:, 5:7]  # observer -> cell
    r1 = np.linalg.norm(ray, axis=1)
    w = ray / np.maximum(r1, 1e-9)[:, None]
    cos_g = w @ u
    sin_g = np.abs(w @ n)
    s = (tops[:, :2] - e_xy) @ u
    to_end = np.where(cos_g > 0, length - s, s)  # along the wall to the end the ray runs toward
    run = np.minimum(np.maximum(tops[:, 4] - r1, 0.0), to_end / np.maximum(np.abs(cos_g), 1e-9))
    return float(np.max(run * sin_g))


def podium_tops(fac: Facades, tops, p: FacadeMapParams) -> Facades:
    """Facades with podiums given their seen far tops, followed by the set-back edges (module doc).

    ``tops`` (m,7): far tops (east, north, up, seen, free_m, observer east, north)
    in the same antenna ENU frame as ``fac`` (``Facades.far_tops_enu_m`` with the
    antenna position of the frame that saw each one). A facade is a podium when its top came from the height list
    (``list_depth_m`` finite and behind its plane, top above its scanned one), at least
    ``podium_min_cells`` seen tops lie on its line within its extent (1 m in from
    each end), none of the tops there is a cut return above the highest seen one
    (the wall would rise there), and that seen top is at least ``podium_drop_m``
    below the listed top. Its top becomes max(seen, scanned) with sigma
    ``far_top_sigma_m``; the listed top moves onto a parallel edge behind it, at
    the setback the tops measure (the 10th percentile depth of the returns higher
    than the podium top + 1 m behind the wall and within its extent, when there
    are ``podium_min_cells`` of them), else at the depth the scan saw free
    (``_free_depth``), at most the list point's depth. The edge's
    face spans from the podium top to the listed top, with the podium's ends and
    their sigmas.
    """
    if fac.n == 0 or fac.list_depth_m is None or tops is None or len(tops) == 0:
        return fac
    ld, st = _origins(fac)
    # a list point in front of the wall's plane (the nearest-probe rule can pick one) is no building
    # standing behind it: its height is the wall's own or a neighbour's, not a set-back tower's
    cand = np.flatnonzero(np.isfinite(ld) & (ld > p.podium_line_tol_m) & ~fac.temporary_mask)
    if len(cand) == 0:
        return fac
    t = np.asarray(tops, float)
    e_all = np.asarray(fac.e_enu_m, float).copy()
    f_all = np.asarray(fac.f_enu_m, float).copy()
    top_sig = None if fac.top_sigma_m is None else np.asarray(fac.top_sigma_m, float).copy()
    rows = []
    for i in cand:
        e, f = e_all[i], f_all[i]
        d = f[:2] - e[:2]
        length = float(np.linalg.norm(d))
        if length < 2.0 + 1e-6:
            continue
        u = d / length
        n = np.asarray(fac.normal_enu[i, :2], float)
        n = n / max(float(np.linalg.norm(n)), 1e-12)
        rel = t[:, :2] - e[:2]
        s = rel @ u
        inside = (s >= 1.0) & (s <= length - 1.0)
        if not inside.any():
            continue
        o = rel @ n  # > 0 toward the antenna, < 0 behind the wall
        on_line = inside & (np.abs(o) <= p.podium_line_tol_m)
        seen = on_line & (t[:, 3] > 0.5)
        if np.count_nonzero(seen) < p.podium_min_cells:
            continue
        listed = 0.5 * (e[2] + f[2])
        seen_top = float(t[seen, 2].max())
        if np.any(t[on_line & ~seen, 2] > seen_top + 1.0):
            continue  # a cut return above: the wall rises higher somewhere along it
        if seen_top > listed - p.podium_drop_m:
            continue
        new_top = float(np.fmax(seen_top, st[i])) if np.isfinite(st[i]) else seen_top
        behind = inside & (o < -p.podium_line_tol_m) & (-o <= ld[i] + p.podium_line_tol_m) & (t[:, 2] > new_top + 1.0)
        if np.count_nonzero(behind) >= p.podium_min_cells:
            setback = float(np.percentile(-o[behind], 10))
        else:
            # no face seen: as deep as the scan saw free, never past a return seen behind or the list point
            setback = min(_free_depth(t[seen], e[:2], u, n, length), float(ld[i]))
            if np.count_nonzero(behind):
                setback = min(setback, float((-o[behind]).min()))
        e_all[i, 2] = f_all[i, 2] = new_top
        if top_sig is not None:
            top_sig[i] = p.far_top_sigma_m
        rows.append((i, setback, listed, new_top))
    if not rows:
        return fac
    idx = np.array([r[0] for r in rows])
    back = np.array([r[1] for r in rows])
    listed = np.array([r[2] for r in rows])
    base = np.array([r[3] for r in rows])
    n3 = np.asarray(fac.normal_enu, float)[idx].copy()
    n3[:, 2] = 0.0
    n3 /= np.maximum(np.linalg.norm(n3, axis=1, keepdims=True), 1e-12)
    e_t = e_all[idx] - back[:, None] * n3
    f_t = f_all[idx] - back[:, None] * n3
    e_t[:, 2] = f_t[:, 2] = listed
    centre = 0.5 * (e_t + f_t)
    centre[:, 2] = 0.5 * (base + listed)
    sig = (None, None)
    if fac.has_sigma:
        sig = (np.asarray(fac.end_sigma_m, float)[idx].copy(), np.asarray(fac.top_sigma_m, float)[idx].copy())
    k = len(idx)
    setback_edges = Facades(e_t, f_t, base, n3, np.asarray(fac.normal_distance_m, float)[idx] + back,
                            np.linalg.norm(centre, axis=1), np.zeros(k, bool), SETBACK_ID_OFFSET + np.asarray(fac.ids)[idx],
                            *sig, np.zeros(k, bool), np.full(k, np.nan), np.full(k, np.nan))
    ld_out = ld.copy()
    ld_out[idx] = np.nan  # resolved: the list height now stands on its own edge
    st_out = st.copy()
    sig0 = (None, None) if not fac.has_sigma else (fac.end_sigma_m, top_sig)
    podiums = Facades(e_all, f_all, fac.bottom_z_m, fac.normal_enu, fac.normal_distance_m, fac.alpha_m, fac.truncated,
                      fac.ids, *sig0, fac.temporary, st_out, ld_out)
    return _concat(podiums, setback_edges)


def map_facades(frames: list, t_s, speed_mps, heading_rad, params: FacadeMapParams, seed: int) -> list:
    """Whole drive: per-epoch frame facades -> per-epoch union with the map (``FacadeMap.update``).

    ``speed_mps`` is the true speed: the odometer noise is applied here (``noisy_odometer``);
    ``heading_rad`` is the measured heading. Epochs with ``None`` frames stay ``None``.
    """
    v = noisy_odometer(speed_mps, seed, params.odo_scale_sigma, params.odo_white_sigma_mps, params.odo_seed)
    pos = dead_reckon(t_s, v, heading_rad)
    m = FacadeMap(params)
    out = []
    for k, fac in enumerate(frames):
        out.append(None if fac is None else m.update(float(t_s[k]), pos[k], fac))
    return out
