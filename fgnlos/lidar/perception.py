"""One scan -> building facades with top edges in the antenna ENU frame.

Stages (each timed in ``StageTimes``): clean (finite + range limits),
ground (grid-of-lowest-points model), voxel (0.3 m centroids), cluster
(Algorithm 1 + eq. 1 boxes), surfaces (vertical planar segments and
Algorithm 2's tests), heights (getHeight), transform (eq. 2-5).
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.frames import enu_to_az_el

from .preprocess import GroundModel, clean_points, fit_split_ground, voxel_centroids
from .segmentation import Clusters, euclidean_clusters, oriented_box
from .surfaces import Segment, SurfaceRecord, extract_segments, is_building
from .transform import SensorPose
from .types import Facades


@dataclass
class PerceptionParams:
    """Every threshold of the LiDAR chain. The paper leaves the values open;
    these were chosen for a roof-mounted Velodyne HDL-32E (32 beams from
    +10.67 to -30.67 deg, 1.33 deg apart) in Hong Kong streets.

    Range and grid
      min_range_m 2.5: drops the own vehicle and its roof rack.
      max_range_m 80: beyond it, the 1.33 deg ring spacing (1.9 m on a wall)
        leaves too few rings to see a plane.
      ground_cell_m 2, ground_tol_m 0.25: column size of the ground model and
        the height above the local ground below which a point is ground
        (curbs are 0.15 m).
      voxel_m 0.3: facts.md measured 10-66 ms clustering after a 0.2-0.3 m grid.
    Algorithm 1
      r_search_m 0.9: a wall 35 m away has rings 0.8 m apart; a smaller
        radius cuts distant walls into single-ring strips of no height.
      min_cluster_points 20, max_cluster_points 10**6 (no upper bound).
    Algorithm 2
      num_thres 80 raw points: a 10 m wall at 50 m gets 5 rings of ~70 points.
      len_thres_m 6: longer than a car or a van (4.5-5.5 m).
      hei_thres_m 6: taller than any road vehicle (a Hong Kong double-decker
        is 4.4 m, the legal limit 4.6 m); trees that tall are rejected by
        the planarity tests.
      len_thres_truncated_m 13, hei_min_truncated_m 2.5: the top beam cuts a
        facade 10 m away at 2.15 + 1.9 = 4 m, below hei_thres; a surface
        whose points reach the top of the field of view is accepted when it
        is longer than the longest bus (12.8 m) and taller than 2.5 m.
      plane_tol_m 0.3: inlier distance to the plane (window sills, 2 cm noise).
      band_m 1.5, min_fill 0.7: at least 70 % of the cluster's points within
        1.5 m of the plane lie on it (walls ~0.9, tree crowns < 0.5).
      max_rms_m 0.15, max_tilt_deg 12: planarity and verticality.
      gap_m 2.5: a segment is cut where its points leave a longer gap.
      end_step_m 0.6: its ends then grow through raw points closer than this
        (the scan spacing of 0.2 deg at 80 m is 0.28 m).
      fov_top_deg 10.67, fov_margin_deg 0.6: top beam; the next beam is at 9.33.
      min_cut_fraction 0.5: a surface counts as cut by the field of view when
        the top beam is its highest return in at least half of its 1 m
        columns (real frame 2.pcd: the 37 m facade 0.65; a 33 m row of railings
        and cars beside the road 0.06, which the planarity tests reject too).
    getHeight
      skyline_heights True: a point height list gives each facade the tallest
        building behind its scanned extent (a tower set back on a podium
        bounds the sky above the podium's facade), not the one nearest a probe
        point (``heights.PointHeightList.skyline``); False: the nearest.
    Uncertainty handed to Algorithm 3 (``Facades.end_sigma_m`` / ``top_sigma_m``)
      end_sigma_m 0.5: an end is the last raw point reached through gaps below
        end_step_m (0.6 m: uniform, std 0.17 m) of a wall voxelised at 0.3 m,
        and the wall's plane carries its own fit error to the end: measured
        against the city's true ends on tuning seeds 11-13 (canyon 1 11, 12,
        canyon 2 13), the rms error of a frame's ends is 0.37-0.58 m.
      beam_spacing_deg 1.333: a top seen by the scan lies between its highest
        return and the next beam up, a gap of r (tan(el + spacing) - tan(el))
        at horizontal distance r; uniform, so std gap / sqrt(12). A top cut by
        the top beam and not completed is a lower bound of the real top, so the
        wall surely reaches it: the same std.
      yaw_sigma_deg 0: the heading's error turns the whole frame, moving an end
        r_end from the antenna by r_end * sigma_yaw across the line of sight;
        it adds in quadrature to end_sigma_m. 0 fits the simulation's presets,
        whose INS yaw is exact (sim.noise.yaw_deg 0), and the yaw sweep (Table 7),
        whose noisy INS yaw the heading filter (``lidar.heading_filter``) replaces
        with one the scans hold to a few hundredths of a degree; a drive posed by
        an unfiltered INS yaw sets it to that INS's.
      top_sigma_list_m 3.0: a top completed from the height list is only as good
        as the lookup: the list entry picked at a position 5-10 m off (the
        smoothed prior) may be the neighbouring block's (story heights 3 m).
    Walls cut in pieces (``_join_walls``): two facades of one frame on one plane,
    whose tops agree (one wall, not two buildings of different heights), with
    a gap between their facing ends, are extended to meet in its middle (a
    joint, which Algorithm 3 does not treat as an edge end,
    ``nlos.joint_gap_m``), when the scan shows the gap is occluded, not an
    opening.
      join_angle_deg 3: normals within the angle the plane fit leaves a 6 m
        wall (rms 0.15 m over 6 m: 1.4 deg, at 2 sigma ~3 deg).
      join_offset_m 0.3: each piece's midpoint within plane_tol_m of the other's
        plane (one plane, not a set-back neighbour).
      join_gap_m 12: longest gap bridged. The shadow of an occluder of width w
        at distance d_o on a wall at d_w is w d_w / d_o: a 3 m tree crown at
        6 m on a wall at 12-20 m casts 6-10 m; a parked bus casts longer ones,
        but those are seen open on the frames before and after (facade map).
      join_behind_m 1.0, join_open_fraction 0.2, join_min_points 10: the gap
        is occluded when, of the returns in its azimuth wedge, at least
        join_min_points non-ground returns lie in front of the wall plane (by
        more than plane_tol_m) and at most join_open_fraction lie more than
        join_behind_m behind it (seen through an opening; deeper than a window
        recess). A real gap between buildings shows the ground or the buildings
        behind through it, or nothing (sky), and is never bridged.
      corner_gap_m 1.5: two facades whose lines meet at >= 45 deg, each with an
        end short of the lines' intersection by at most this, are extended to it
        (one corner; the corner's voxels went to the plane extracted first,
        leaving the other wall short by up to gap_m / 2 + a voxel). An end
        reaching past the other's line is never cut back: that is no corner of
        the two (a T-junction, a tower's side wall above a podium); cutting it
        made wls_nc_reflector worse on tuning seed 13 of canyon 2 (15.3 -> 15.8 m).
    Far tops (``Facades.far_tops_enu_m``, kept by the facade map to give a podium its own top
    when ``lidar.map.podium_tops`` is on, which needs them)
      far_tops False: True outputs the highest return of every far_top_cell_m 1 m ground cell
        between far_top_min_range_m 40 and far_top_max_range_m 100 (horizontal,
        returns above the sensor's horizontal only) is output with whether its top
        is seen: seen when that return came from a beam below the top one
        (elevation below fov_top_deg - fov_margin_deg), so the next beam up passed
        over the cell; a return of the top beam is a lower bound. Why so far: the
        top beam (+10.67 deg) reaches 2 + 0.19 r m at horizontal distance r, so a
        10-25 m podium's top is seen from 40-100 m only, beyond the 80 m the walls
        are segmented to (max_range_m); 100 m is the HDL-32E's rated range, 40 m
        the distance below which the top beam stays under 10 m. Off by default, as
        lidar.map.podium_tops is (``FacadeMapParams``): they cost 0.9 ms on a 70k-point
        frame (benchmarks/bench_lidar.py: ratio to the baseline 1.46 -> 1.56).
    Temporary blockers (``Facades.temporary``)
      blockers True: a cluster that gave no building surface and whose eq. 1 box
        is bus-sized (length blocker_len_m 8-15, width <= blocker_wid_m 3.5,
        height above the ground blocker_hei_m 2.5-5.0: a Hong Kong double-decker
        is 11.3-12.8 x 2.55 x 4.4 m, a single-decker 3.2 m high; cars and vans
        are shorter than 8 m) is output as its box faces that face the sensor,
        with their scanned tops; they block in this frame only.
    """

    min_range_m: float = 2.5
    max_range_m: float = 80.0
    ground_cell_m: float = 2.0
    ground_tol_m: float = 0.25
    voxel_m: float = 0.3
    r_search_m: float = 0.9
    min_cluster_points: int = 20
    max_cluster_points: int = 1_000_000
    num_thres: int = 80
    len_thres_m: float = 6.0
    hei_thres_m: float = 6.0
    len_thres_truncated_m: float = 13.0
    hei_min_truncated_m: float = 2.5
    plane_tol_m: float = 0.3
    band_m: float = 1.5
    min_fill: float = 0.7
    max_rms_m: float = 0.15
    max_tilt_deg: float = 12.0
    gap_m: float = 2.5
    end_step_m: float = 0.6
    max_planes_per_cluster: int = 4
    ransac_hypotheses: int = 64
    fov_top_deg: float = 10.67
    fov_margin_deg: float = 0.6
    min_cut_fraction: float = 0.5
    skyline_heights: bool = True
    end_sigma_m: float = 0.5
    beam_spacing_deg: float = 1.333
    top_sigma_list_m: float = 3.0
    yaw_sigma_deg: float = 0.0
    join_angle_deg: float = 3.0
    join_offset_m: float = 0.3
    join_gap_m: float = 12.0
    join_behind_m: float = 1.0
    join_open_fraction: float = 0.2
    join_min_points: int = 10
    corner_gap_m: float = 1.5
    far_tops: bool = False
    far_top_min_range_m: float = 40.0
    far_top_max_range_m: float = 100.0
    far_top_cell_m: float = 1.0
    blockers: bool = True
    blocker_len_min_m: float = 8.0
    blocker_len_max_m: float = 15.0
    blocker_wid_m: float = 3.5
    blocker_hei_min_m: float = 2.5
    blocker_hei_max_m: float = 5.0
    seed: int = 0

    def __post_init__(self):
        for k, v in asdict(self).items():
            if k in ("skyline_heights", "blockers", "far_tops"):
                if not isinstance(v, (bool, np.bool_)):
                    raise ConfigError(f"lidar.params.{k}", f"must be true or false, got {v!r}")
                continue
            if k in ("yaw_sigma_deg", "join_gap_m", "corner_gap_m") and np.isfinite(v) and v >= 0:
                continue  # 0 switches that part off
            if not np.isfinite(v) or (v <= 0 and k not in ("seed",)):
                raise ConfigError(f"lidar.{k}", f"must be a positive number, got {v!r}")
        if self.min_range_m >= self.max_range_m:
            raise ConfigError("lidar.min_range_m", "must be below lidar.max_range_m")
        if self.join_open_fraction > 1:
            raise ConfigError("lidar.join_open_fraction", f"must be in (0, 1], got {self.join_open_fraction!r}")
        if self.far_top_min_range_m >= self.far_top_max_range_m:
            raise ConfigError("lidar.params.far_top_min_range_m", "must be below lidar.params.far_top_max_range_m")
        if self.blocker_len_min_m >= self.blocker_len_max_m or self.blocker_hei_min_m >= self.blocker_hei_max_m:
            raise ConfigError("lidar.blocker_len_min_m", "the blocker ranges need min < max (blocker_len_*, blocker_hei_*)")


@dataclass
class StageTimes:
    """Wall time of each stage [s]."""

    clean_s: float = 0.0
    ground_s: float = 0.0
    voxel_s: float = 0.0
    cluster_s: float = 0.0
    surfaces_s: float = 0.0
    heights_s: float = 0.0
    transform_s: float = 0.0

    @property
    def total_s(self) -> float:
        return sum(asdict(self).values())

    def as_dict(self) -> dict:
        return dict(asdict(self), total_s=self.total_s)


@dataclass
class Perception:
    """Everything one scan produced (the figures use the intermediate parts)."""

    facades: Facades
    surfaces: list[SurfaceRecord]
    times: StageTimes
    clusters: Clusters
    ground: GroundModel
    segments: list[Segment] = field(default_factory=list)
    reasons: list[str] = field(default_factory=list)  # per segment: why kept/rejected
    n_input: int = 0
    n_nonfinite: int = 0
    n_ground: int = 0


def _receiver_llh(receiver_llh, receiver_ecef_m):
    if receiver_llh is not None:
        return tuple(float(v) for v in receiver_llh)
    if receiver_ecef_m is not None:
        import pymap3d

        x, y, z = (float(v) for v in receiver_ecef_m)
        lat, lon, h = pymap3d.ecef2geodetic(x, y, z)
        return float(lat), float(lon), float(h)
    return None


def perceive(points_xyz, params: PerceptionParams | None = None, heading_rad: float = 0.0, *,
             pose: SensorPose | None = None, height_list=None, receiver_llh=None,
             receiver_ecef_m=None) -> Perception:
    """The whole chain on one scan (sensor-frame points, metres).

    heading_rad : vehicle heading clockwise from north (ignored if ``pose`` is given)
    pose : full SensorPose (attitude, extrinsic, lever arm)
    height_list : PointHeightList / FootprintHeightList or None (then the scanned height is kept)
    receiver_llh : (lat_deg, lon_deg, h_m) of the antenna (previous fix), or receiver_ecef_m
    """
    p = params or PerceptionParams()
    pose = pose or SensorPose(heading_rad)
    llh = _receiver_llh(receiver_llh, receiver_ecef_m)
    if height_list is not None and llh is None:
        raise ConfigError("receiver_llh", "a building height list needs the receiver position")
    times = StageTimes()
    t0 = time.perf_counter()
    xyz, n_bad = clean_points(points_xyz, p.min_range_m, p.max_range_m)
    n_input = int(np.asarray(points_xyz).shape[0]) if np.size(points_xyz) else 0
    t1 = time.perf_counter()
    times.clean_s = t1 - t0
    ground, is_ground = fit_split_ground(xyz, p.ground_cell_m, p.ground_tol_m, seed=p.seed)
    obj = xyz[~is_ground]
    t2 = time.perf_counter()
    times.ground_s = t2 - t1
    cent, cnt, vox_of_point = voxel_centroids(obj, p.voxel_m)
    t3 = time.perf_counter()
    times.voxel_s = t3 - t2
    cl = euclidean_clusters(cent, cnt, p.r_search_m, p.min_cluster_points, p.max_cluster_points)
    t4 = time.perf_counter()
    times.cluster_s = t4 - t3
    # Algorithm 2 lines 3 and 5 on the cluster boxes U_i: no segment of a
    # cluster can be longer than its box's diagonal. The hull-free bound on
    # that diagonal spares the boxes of clusters that cannot pass.
    pre = np.nonzero((cl.n_points > p.num_thres) & (cl.footprint_diagonal_bound_m() > p.len_thres_m))[0]
    cand = np.array([i for i in pre if np.hypot(*cl.box(i)[6:8]) > p.len_thres_m], dtype=np.int64)
    segs = extract_segments(cl, ground, p, cand)
    verdict = [is_building(s, p) for s in segs]
    kept = [s for s, (ok, _) in zip(segs, verdict) if ok]
    t5 = time.perf_counter()
    times.surfaces_s = t5 - t4
    _refine_ends(kept, cl, obj, vox_of_point, p)
    geo = _edges(kept, pose, p)
    t6 = time.perf_counter()
    times.transform_s = t6 - t5
    ext_h = np.full(len(kept), np.nan)
    list_depth = np.full(len(kept), np.nan)
    if height_list is not None and kept:
        ext_h, list_depth = _lookup_heights(height_list, geo, llh, p)
    t7 = time.perf_counter()
    times.heights_s = t7 - t6
    _join_walls(geo, xyz, is_ground, p, *_tops(kept, geo, ext_h, p))
    facades, records = _assemble(kept, cl, geo, ext_h, pose, p, getattr(height_list, "source", "list"), list_depth)
    if p.blockers:
        facades = _with_blockers(facades, cl, ground, pose, p, cand, {s.cluster for s in kept})
    if p.far_tops:
        facades.far_tops_enu_m = far_tops(points_xyz, pose, p)
    if height_list is not None and facades.n and hasattr(height_list, "columns_enu"):
        facades.list_columns_enu_m = list_columns(height_list, llh, facades)
    times.transform_s += time.perf_counter() - t7
    return Perception(facades, records, times, cl, ground, segs, [r for _, r in verdict],
                      n_input, n_bad, int(is_ground.sum()))


def detect_facades(points_xyz, params: PerceptionParams | None = None, heading_rad: float = 0.0, *,
                   pose: SensorPose | None = None, height_list=None, receiver_llh=None,
                   receiver_ecef_m=None) -> tuple[Facades, list[SurfaceRecord], StageTimes]:
    """(Facades in antenna ENU, per-surface records, stage times); see :func:`perceive`."""
    r = perceive(points_xyz, params, heading_rad, pose=pose, height_list=height_list,
                 receiver_llh=receiver_llh, receiver_ecef_m=receiver_ecef_m)
    return r.facades, r.surfaces, r.times


# The height list's buildings within this of the antenna go with a frame (``list_columns``): a
# reflection leg rising at the 15 deg elevation mask has climbed 80 m at 300 m, above most roofs.
LIST_COLUMN_RANGE_M = 300.0


def list_columns(height_list, llh, facades: Facades) -> np.ndarray:
    """(m,3) ``Facades.list_columns_enu_m``: the listed buildings around the antenna in its ENU
    frame, each at the street level its walls stand on (the median foot of the frame's
    facades, antenna-relative) plus its listed height [m]."""
    cols = height_list.columns_enu(llh, LIST_COLUMN_RANGE_M)
    walls = ~facades.temporary_mask
    street_z = float(np.median(np.asarray(facades.bottom_z_m, float)[walls])) if walls.any() else float(
        np.median(facades.bottom_z_m))
    return np.c_[cols[:, :2], street_z + cols[:, 2]]


def _lookup_heights(height_list, geo: dict, llh, p: PerceptionParams):
    """getHeight (Algorithm 2 line 6) per kept segment: (height [m], depth [m] of the list
    point behind the facade's plane, NaN where the list gives none or no depth). Lists that
    can use the scanned extent (``PointHeightList.skyline``) get it when ``skyline_heights``."""
    if hasattr(height_list, "skyline"):
        half = 0.5 * np.linalg.norm(geo["right"] - geo["left"], axis=1) if p.skyline_heights else None
        return height_list.lookup(geo["centre_enu"], geo["normal_enu"], llh, half_length_m=half, return_depth=True)
    h = height_list.lookup(geo["centre_enu"], geo["normal_enu"], llh)
    return h, np.full(len(h), np.nan)


def far_tops(points_xyz, pose: SensorPose, p: PerceptionParams) -> np.ndarray:
    """(m,5) far tops of one scan: (east, north, up) of the highest return per ground cell, seen, free_m.

    See ``PerceptionParams`` (far tops). Returns above the sensor's horizontal
    between far_top_min_range_m and far_top_max_range_m; per far_top_cell_m cell
    of the antenna ENU plane the highest one, with seen = 1 when it is not a
    return of the top beam (the beam above it passed over the cell). free_m: the
    horizontal range from the antenna up to which that beam above travels within
    far_top_max_range_m (its slant range); 0 where not seen.
    """
    a = np.asarray(points_xyz)  # float32 scans stay float32 until the few far returns are taken
    if a.ndim != 2 or len(a) == 0:
        return np.zeros((0, 5))
    x, y, z = a[:, 0], a[:, 1], a[:, 2]
    r2 = x * x + y * y
    # horizontal limit: the top beam's slant range r / cos(fov_top) within far_top_max_range_m, so a
    # column's lower beams never stand alone where the top beam's return is out of range; only
    # returns above the sensor's horizontal (the rest never shows a far top)
    r_max = p.far_top_max_range_m * np.cos(np.radians(p.fov_top_deg))
    idx = np.flatnonzero((z > 0) & (r2 >= p.far_top_min_range_m ** 2) & (r2 <= r_max * r_max))
    if len(idx) == 0:
        return np.zeros((0, 5))
    q = a[idx, :3].astype(float)
    r2 = r2[idx].astype(float)
    el_deg = np.degrees(np.arctan2(q[:, 2], np.sqrt(r2)))
    seen = el_deg < p.fov_top_deg - p.fov_margin_deg
    enu = pose.lidar_to_enu(q)
    cell = np.floor(enu[:, :2] / p.far_top_cell_m).astype(np.int64)
    key = cell[:, 0] * 1_000_003 + cell[:, 1]
    order = np.lexsort((enu[:, 2], key))
    k_sorted = key[order]
    last = np.r_[k_sorted[1:] != k_sorted[:-1], True]
    top = order[last]  # the highest return of each cell
    # seen only where no top-beam return lies in the cell or its 8 neighbours: range noise at a
    # grazing view spreads one column's returns along the wall (2 cm / sin 6 deg = 0.2 m), so its
    # top-beam return may land in the next cell while its lower beams stay in this one
    cut = ~seen
    if cut.any():
        cc = np.unique(cell[cut], axis=0)
        near = np.concatenate([(cc[:, 0] + dx) * 1_000_003 + (cc[:, 1] + dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1)])
        seen_top = seen[top] & ~np.isin(key[top], near)
    else:
        seen_top = seen[top]
    el_up = np.radians(np.minimum(el_deg[top] + p.beam_spacing_deg, p.fov_top_deg))
    free = np.where(seen_top, p.far_top_max_range_m * np.cos(el_up), 0.0)
    return np.c_[enu[top], seen_top.astype(float), free]


def _refine_ends(kept: list[Segment], cl: Clusters, obj: np.ndarray, vox_of_point: np.ndarray,
                 p: PerceptionParams) -> None:
    """Move each kept segment's ends to its extreme raw points along the line.

    Voxel centroids sit up to half a voxel inside the true end (0.15 m, i.e.
    0.4 deg of azimuth at 20 m), and at a corner the voxels shared with the
    other wall went to the plane extracted first. So the ends are grown
    through the raw points of the whole cluster that lie on this plane, as
    long as they continue without a gap longer than ``end_step_m``.
    """
    if not kept:
        return
    pt_cluster = cl.labels[vox_of_point]
    for s in kept:
        pts = obj[pt_cluster == s.cluster, :2]
        u = (s.p1_xy - s.p0_xy) / max(s.length_m, 1e-9)
        c = 0.5 * (s.p0_xy + s.p1_xy)
        d = pts - c
        t = d[np.abs(d @ s.normal_xy) < p.plane_tol_m] @ u
        half = 0.5 * s.length_m
        t_hi = _grow(np.sort(t[t > half]), half, p.end_step_m)
        t_lo = -_grow(np.sort(-t[t < -half]), half, p.end_step_m)
        s.p0_xy, s.p1_xy = c + t_lo * u, c + t_hi * u


def _grow(t_sorted: np.ndarray, start: float, step: float) -> float:
    """Last position reached from ``start`` through ``t_sorted`` without a gap > step."""
    if t_sorted.size == 0:
        return start
    gaps = np.diff(np.r_[start, t_sorted]) > step
    k = int(np.argmax(gaps)) if gaps.any() else t_sorted.size
    return float(t_sorted[k - 1]) if k > 0 else start


def _edges(kept: list[Segment], pose: SensorPose, p: PerceptionParams) -> dict:
    """Scanned geometry of each kept segment, in the LiDAR frame and in antenna ENU."""
    k = len(kept)
    left = np.zeros((k, 2))
    right = np.zeros((k, 2))
    for i, s in enumerate(kept):
        view = -s.normal_xy  # looking from the sensor at the wall
        lv = np.array([-view[1], view[0]])  # the viewer's left
        a, b = (s.p0_xy, s.p1_xy) if (s.p0_xy - s.p1_xy) @ lv > 0 else (s.p1_xy, s.p0_xy)
        left[i], right[i] = a, b
    bottom = np.array([s.bottom_z_m for s in kept]).reshape(k)
    top = np.array([s.top_z_m for s in kept]).reshape(k)
    mid_xy = 0.5 * (left + right)
    centre_l = np.c_[mid_xy, 0.5 * (bottom + top)]
    base_l = np.c_[mid_xy, bottom]
    n_l = np.array([np.r_[s.normal_xy, 0.0] for s in kept]).reshape(k, 3)
    n_e = pose.lidar_dir_to_enu(n_l)
    n_e[:, 2] = 0.0
    n_e /= np.maximum(np.linalg.norm(n_e, axis=1, keepdims=True), 1e-12)
    return dict(left=left, right=right, bottom=bottom, top=top, centre_l=centre_l,
                centre_enu=pose.lidar_to_enu(base_l), normal_l=n_l, normal_enu=n_e,
                box_centre_enu=pose.lidar_to_enu(centre_l))


def _beam_top_sigma_m(g: dict, p: PerceptionParams) -> np.ndarray:
    """Std [m] of a scanned top: uniform between the highest return and the next beam up."""
    r = np.maximum(np.linalg.norm(0.5 * (g["left"] + g["right"]), axis=1), 1.0)
    el = np.arctan2(g["top"], r)
    up = np.minimum(el + np.radians(p.beam_spacing_deg), np.radians(89.0))
    return r * (np.tan(up) - np.tan(el)) / np.sqrt(12.0)


def _tops(kept, g, ext_h, p: PerceptionParams):
    """(top z [m] in the LiDAR frame, its std [m], truncated) of each kept segment."""
    scanned_h = g["top"] - g["bottom"]
    has = np.isfinite(ext_h)
    # A list height below the scanned top means the list entry is a lower
    # neighbour; the scan is the better lower bound.
    height = np.where(has, np.fmax(ext_h, scanned_h), scanned_h)
    reaches = np.array([s.cut_fraction >= p.min_cut_fraction for s in kept], bool)
    top_sigma = np.where(has & (ext_h > scanned_h), p.top_sigma_list_m, _beam_top_sigma_m(g, p)) if kept else np.zeros(0)
    return g["bottom"] + height, top_sigma, ~has & reaches


def _assemble(kept, cl: Clusters, g, ext_h, pose: SensorPose, p: PerceptionParams, source: str, list_depth=None):
    k = len(kept)
    if k == 0:
        return Facades.empty(), []
    scanned_h = g["top"] - g["bottom"]
    has = np.isfinite(ext_h)
    top, top_sigma, truncated = _tops(kept, g, ext_h, p)
    height = top - g["bottom"]
    e_l = np.c_[g["left"], top]
    f_l = np.c_[g["right"], top]
    e_e, f_e = pose.lidar_to_enu(e_l), pose.lidar_to_enu(f_l)
    bl = pose.lidar_to_enu(np.c_[g["left"], g["bottom"]])
    br = pose.lidar_to_enu(np.c_[g["right"], g["bottom"]])
    bottom_u = 0.5 * (bl[:, 2] + br[:, 2])
    n_e = g["normal_enu"].copy()
    # Normal toward the antenna (the ENU origin).
    flip = (e_e[:, :2] * n_e[:, :2]).sum(1) > 0
    n_e[flip] *= -1
    dist = np.abs((e_e[:, :2] * n_e[:, :2]).sum(1))
    alpha = np.linalg.norm(g["box_centre_enu"], axis=1)
    alpha_l = np.linalg.norm(g["centre_l"], axis=1)
    e_az, e_el = enu_to_az_el(e_e)
    f_az, f_el = enu_to_az_el(f_e)
    r_ends = np.c_[np.linalg.norm(e_e[:, :2], axis=1), np.linalg.norm(f_e[:, :2], axis=1)]
    end_sigma = np.hypot(p.end_sigma_m, r_ends * np.radians(p.yaw_sigma_deg))
    facades = Facades(e_e, f_e, bottom_u, n_e, dist, alpha, truncated, np.arange(k), end_sigma, top_sigma)
    # the scanned top's up coordinate, and the list point's depth where the list raised the top
    facades.scanned_top_z_m = 0.5 * (pose.lidar_to_enu(np.c_[g["left"], g["top"]])[:, 2]
                                     + pose.lidar_to_enu(np.c_[g["right"], g["top"]])[:, 2])
    depth = np.full(k, np.nan) if list_depth is None else np.asarray(list_depth, float)
    facades.list_depth_m = np.where(has & (ext_h > scanned_h), depth, np.nan)
    recs = []
    for i, s in enumerate(kept):
        box = oriented_box(cl.points_m[s.idx])  # eq. 1 of the scanned part
        recs.append(SurfaceRecord(
            id=i, cluster=int(s.cluster), n_points=int(s.n_points), box=box.round(4).tolist(),
            e_lidar_m=e_l[i].round(4).tolist(), f_lidar_m=f_l[i].round(4).tolist(),
            normal_lidar=g["normal_l"][i].round(5).tolist(), length_m=float(s.length_m),
            height_m=float(height[i]), scanned_height_m=float(scanned_h[i]),
            height_source=source if has[i] else "scan", truncated=bool(truncated[i]),
            alpha_lidar_m=float(alpha_l[i]), alpha_m=float(alpha[i]), normal_distance_m=float(dist[i]),
            rms_m=float(s.rms_m), fill=float(s.fill),
            e_az_deg=float(np.degrees(e_az[i])), e_el_deg=float(np.degrees(e_el[i])),
            f_az_deg=float(np.degrees(f_az[i])), f_el_deg=float(np.degrees(f_el[i])),
            extra=dict(tilt_deg=round(s.normal_tilt_deg, 3), top_elev_deg=round(s.top_elev_deg, 3),
                       cut_fraction=round(s.cut_fraction, 3),
                       bottom_z_lidar_m=round(float(g["bottom"][i]), 4))))
    return facades, recs


def _join_walls(g: dict, xyz: np.ndarray, is_ground: np.ndarray, p: PerceptionParams, top=None, top_sigma=None,
                truncated=None) -> None:
    """Join the pieces of walls cut by occluders, and the two walls of a corner (params doc).

    Moves the facing ends in ``g['left']`` / ``g['right']`` (LiDAR frame, in place). Two
    pieces are one wall only when their tops agree: within 2 sigma of each other
    (``top_sigma``), or one is a lower bound (``truncated``: cut by the top beam) not above
    the other's top + 2 sigma. Coplanar neighbours of different heights keep their own ends
    (the step between their tops is a real edge end). The joined ends are a wall's interior,
    no end of Algorithm 3 (their sigma is not widened: ``nlos.joint_gap_m`` skips them).
    """
    k = len(g["left"])
    if k < 2:
        return
    if top is None:
        top, top_sigma, truncated = g["top"], np.zeros(k), np.zeros(k, bool)
    ends = np.stack([g["left"], g["right"]], axis=1)  # (k,2 ends,2 xy)
    n = g["normal_l"][:, :2]
    used = np.zeros((k, 2), bool)
    if p.join_gap_m > 0:
        cand = []
        cos_tol = np.cos(np.radians(p.join_angle_deg))
        for a in range(k):
            la = ends[a, 1] - ends[a, 0]
            length = np.linalg.norm(la)
            if length < 1e-6:
                continue
            u = la / length
            for b in range(a + 1, k):
                if n[a] @ n[b] < cos_tol:
                    continue
                mid_a, mid_b = ends[a].mean(0), ends[b].mean(0)
                if abs(n[a] @ (mid_b - ends[a, 0])) > p.join_offset_m or abs(n[b] @ (mid_a - ends[b, 0])) > p.join_offset_m:
                    continue
                tb = (ends[b] - ends[a, 0]) @ u
                if tb.min() > length:  # b beyond a's right end
                    gap, ea, eb = tb.min() - length, 1, int(np.argmin(tb))
                elif tb.max() < 0:  # b beyond a's left end
                    gap, ea, eb = -tb.max(), 0, int(np.argmax(tb))
                else:
                    continue  # overlapping: nothing between them to bridge
                if 0 < gap <= p.join_gap_m and _tops_agree(a, b, top, top_sigma, truncated):
                    cand.append((gap, a, ea, b, eb))
        for gap, a, ea, b, eb in sorted(cand):
            if used[a, ea] or used[b, eb]:
                continue
            if not _gap_occluded(ends[a, ea], ends[b, eb], n[a], float(-n[a] @ ends[a, ea]), xyz, is_ground, p):
                continue
            m = 0.5 * (ends[a, ea] + ends[b, eb])
            for i, e in ((a, ea), (b, eb)):
                u = ends[i, 1] - ends[i, 0]
                u /= np.linalg.norm(u)
                ends[i, e] = ends[i, 0] + ((m - ends[i, 0]) @ u) * u
                used[i, e] = True
    if p.corner_gap_m > 0:
        sin_min = np.sin(np.radians(45.0))
        for a in range(k):
            for b in range(a + 1, k):
                da, db = ends[a, 1] - ends[a, 0], ends[b, 1] - ends[b, 0]
                cross = da[0] * db[1] - da[1] * db[0]
                if abs(cross) < sin_min * np.linalg.norm(da) * np.linalg.norm(db):
                    continue
                w = ends[b, 0] - ends[a, 0]
                x = ends[a, 0] + (w[0] * db[1] - w[1] * db[0]) / cross * da  # the lines' intersection
                ea = int(np.argmin(np.linalg.norm(ends[a] - x, axis=1)))
                eb = int(np.argmin(np.linalg.norm(ends[b] - x, axis=1)))
                if used[a, ea] or used[b, eb]:
                    continue
                # only lengthen toward the corner: a wall reaching past the other's line is not
                # that corner's (a T-junction, a tower's side above a podium)
                if (x - ends[a, ea]) @ (ends[a, ea] - ends[a, 1 - ea]) < 0 or (x - ends[b, eb]) @ (ends[b, eb] - ends[b, 1 - eb]) < 0:
                    continue
                if np.linalg.norm(ends[a, ea] - x) <= p.corner_gap_m and np.linalg.norm(ends[b, eb] - x) <= p.corner_gap_m:
                    ends[a, ea] = x
                    ends[b, eb] = x
                    used[a, ea] = used[b, eb] = True
    g["left"], g["right"] = ends[:, 0].copy(), ends[:, 1].copy()


def _tops_agree(a: int, b: int, top, top_sigma, truncated) -> bool:
    """May walls ``a`` and ``b`` be one wall by their tops (see ``_join_walls``)?"""
    tol = 2.0 * float(np.hypot(top_sigma[a], top_sigma[b]))
    if truncated[a] and truncated[b]:
        return True
    if truncated[a]:
        return top[a] <= top[b] + tol
    if truncated[b]:
        return top[b] <= top[a] + tol
    return abs(top[a] - top[b]) <= tol


def _gap_occluded(pa, pb, normal_xy, offset_m: float, xyz: np.ndarray, is_ground: np.ndarray, p: PerceptionParams) -> bool:
    """Is the gap between wall ends ``pa`` and ``pb`` (sensor frame xy) hidden by something in front?

    The returns whose azimuth lies between the two ends' (the wedge from the sensor, < 180
    deg) are split by their signed distance to the wall plane n . x + offset (n toward the
    sensor): in front (non-ground, > plane_tol_m), or behind (any, < -join_behind_m: seen
    through an opening). See the params doc for the decision.
    """
    xy = xyz[:, :2]
    c_ab = pa[0] * pb[1] - pa[1] * pb[0]
    if abs(c_ab) < 1e-9:
        return False
    sgn = np.sign(c_ab)
    inside = (sgn * (pa[0] * xy[:, 1] - pa[1] * xy[:, 0]) > 0) & (sgn * (xy[:, 0] * pb[1] - xy[:, 1] * pb[0]) > 0)
    inside &= xy @ (pa + pb) > 0  # the wedge, not its opposite
    if not inside.any():
        return False
    s = xy[inside] @ np.asarray(normal_xy) + offset_m
    front = int(np.sum((s > p.plane_tol_m) & ~is_ground[inside]))
    behind = int(np.sum(s < -p.join_behind_m))
    return front >= p.join_min_points and behind <= p.join_open_fraction * (front + behind)


def _with_blockers(fac: Facades, cl: Clusters, ground, pose: SensorPose, p: PerceptionParams, cand, building_clusters) -> Facades:
    """``fac`` followed by the temporary blockers: the sensor-facing box faces of bus-sized clusters."""
    rows = []
    for ci in cand:
        if int(ci) in building_clusters:
            continue
        box = cl.box(int(ci))
        cx, cy, cz, _, _, yaw, d_len, d_wid, d_hei = box
        if not (p.blocker_len_min_m <= d_len <= p.blocker_len_max_m and d_wid <= p.blocker_wid_m):
            continue
        g0 = float(ground.height_at(np.array([[cx, cy]]))[0])
        top = cz + 0.5 * d_hei
        if not (p.blocker_hei_min_m <= top - g0 <= p.blocker_hei_max_m):
            continue
        u = np.array([np.cos(yaw), np.sin(yaw)])
        v = np.array([-u[1], u[0]])
        c = np.array([cx, cy])
        for axis, half_n, half_t in ((v, d_wid / 2, d_len / 2), (u, d_len / 2, d_wid / 2)):
            for sgn in (1.0, -1.0):
                nrm = sgn * axis  # outward normal of that face
                mid = c + half_n * nrm
                if nrm @ (-mid) <= 0:  # faces away from the sensor
                    continue
                t = np.array([-nrm[1], nrm[0]])
                rows.append((mid - half_t * t, mid + half_t * t, g0, top, nrm))
    if not rows:
        return fac
    a = np.array([r[0] for r in rows])
    b = np.array([r[1] for r in rows])
    g0 = np.array([r[2] for r in rows])
    top = np.array([r[3] for r in rows])
    nrm = np.array([r[4] for r in rows])
    g = dict(left=a, right=b, top=top)
    a_e, b_e = pose.lidar_to_enu(np.c_[a, top]), pose.lidar_to_enu(np.c_[b, top])
    bottom_u = 0.5 * (pose.lidar_to_enu(np.c_[a, g0])[:, 2] + pose.lidar_to_enu(np.c_[b, g0])[:, 2])
    n_e = pose.lidar_dir_to_enu(np.c_[nrm, np.zeros(len(nrm))])
    n_e[:, 2] = 0.0
    n_e /= np.maximum(np.linalg.norm(n_e, axis=1, keepdims=True), 1e-12)
    flip = (a_e[:, :2] * n_e[:, :2]).sum(1) > 0
    n_e[flip] *= -1
    dist = np.abs((a_e[:, :2] * n_e[:, :2]).sum(1))
    alpha = np.linalg.norm(pose.lidar_to_enu(np.c_[0.5 * (a + b), 0.5 * (g0 + top)]), axis=1)
    kb = len(rows)
    blk = Facades(a_e, b_e, bottom_u, n_e, dist, alpha, np.zeros(kb, bool), np.arange(fac.n, fac.n + kb),
                  np.full((kb, 2), p.end_sigma_m), _beam_top_sigma_m(g, p), np.ones(kb, bool),
                  0.5 * (a_e[:, 2] + b_e[:, 2]), np.full(kb, np.nan))
    if fac.n == 0:
        return blk
    return Facades(np.vstack([fac.e_enu_m, blk.e_enu_m]), np.vstack([fac.f_enu_m, blk.f_enu_m]),
                   np.r_[fac.bottom_z_m, blk.bottom_z_m], np.vstack([fac.normal_enu, blk.normal_enu]),
                   np.r_[fac.normal_distance_m, blk.normal_distance_m], np.r_[fac.alpha_m, blk.alpha_m],
                   np.r_[fac.truncated, blk.truncated], np.r_[fac.ids, blk.ids],
                   np.vstack([fac.end_sigma_m, blk.end_sigma_m]), np.r_[fac.top_sigma_m, blk.top_sigma_m],
                   np.r_[fac.temporary_mask, blk.temporary], _cat_opt(fac.scanned_top_z_m, blk.scanned_top_z_m, fac.n, kb),
                   _cat_opt(fac.list_depth_m, blk.list_depth_m, fac.n, kb))


def _cat_opt(a, b, na: int, nb: int):
    """Concatenate two optional (n,) arrays, NaN for a missing one."""
    return np.r_[np.full(na, np.nan) if a is None else a, np.full(nb, np.nan) if b is None else b]
