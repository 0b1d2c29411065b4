"""Procedural street-canyon city of boxes.

Layout: a main street along ``street_heading_deg`` crossing a perpendicular
cross street at the ENU origin (the intersection). Every solid is a box that is
axis-aligned in the *street frame* (a along the main street, c to its left, z
up), which covers extruded rectangular footprints, and is stored there; ENU
coordinates are ``a * u_a + c * u_c``. Buildings line both sides of both
streets (facade lengths, gaps, depths and heights drawn from the seed), parked
cars and a parked double-decker bus stand in the kerb lanes, pillars and trees
(trunk + crown boxes) on the sidewalks, and moving cars plus a moving
double-decker bus drive along the main street.

The world is the flat local ENU frame at the origin: "vertical" is the origin's
up (at 700 m from the origin the local vertical differs by 0.006 deg).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pymap3d

from .params import SimParams

KIND_BUILDING, KIND_CAR, KIND_BUS, KIND_PILLAR, KIND_TRUNK, KIND_CROWN, KIND_GROUND = range(7)
KIND_NAMES = ("building", "car", "bus", "pillar", "trunk", "crown", "ground")
BUS_SIZE_M = (11.3, 2.55, 4.4)  # Hong Kong double-decker (length, width, height)
CAR_SIZE_M = (4.5, 1.8, 1.5)


@dataclass
class Faces:
    """Vertical faces of boxes in the origin ENU frame (4 per box).

    A face runs horizontally from ``p0_m`` to ``p1_m`` (east, north) and
    vertically from ``z0_m`` to ``z1_m``; ``normal`` is the outward unit
    horizontal normal. ``face_id = box_id * 4 + side``.
    """

    p0_m: np.ndarray  # (k,2)
    p1_m: np.ndarray  # (k,2)
    z0_m: np.ndarray  # (k,)
    z1_m: np.ndarray  # (k,)
    normal: np.ndarray  # (k,2)
    face_id: np.ndarray  # (k,) int
    box_id: np.ndarray  # (k,) int
    kind: np.ndarray  # (k,) int8 KIND_*

    @property
    def n(self) -> int:
        return len(self.face_id)

    @property
    def length_m(self) -> np.ndarray:
        return np.linalg.norm(self.p1_m - self.p0_m, axis=1)

    def take(self, m) -> "Faces":
        return Faces(*(getattr(self, f)[m] for f in self.__dataclass_fields__))


@dataclass
class City:
    """Boxes in the street frame: ``lo_m``/``hi_m`` are (a, c, z) corners [m]."""

    origin_lat_deg: float
    origin_lon_deg: float
    origin_height_m: float
    street_heading_rad: float  # main street direction, clockwise from north
    street_width_m: float
    sidewalk_m: float
    lo_m: np.ndarray  # (n,3) static boxes
    hi_m: np.ndarray  # (n,3)
    kind: np.ndarray  # (n,) int8
    mov_lo_m: np.ndarray  # (m,3) moving boxes at t = t0_s
    mov_hi_m: np.ndarray  # (m,3)
    mov_kind: np.ndarray  # (m,)
    mov_speed_mps: np.ndarray  # (m,) signed speed along a
    t0_s: float  # GPS time at which the moving boxes are at mov_lo/hi
    reflection_loss_db: np.ndarray  # (4*(n+m),) per face id

    @property
    def u_a(self) -> np.ndarray:
        """ENU unit vector (east, north) along the main street."""
        return np.array([np.sin(self.street_heading_rad), np.cos(self.street_heading_rad)])

    @property
    def u_c(self) -> np.ndarray:
        """ENU unit vector to the left of the main street direction."""
        return np.array([-np.cos(self.street_heading_rad), np.sin(self.street_heading_rad)])

    @property
    def n_static(self) -> int:
        return len(self.kind)

    @property
    def buildings(self) -> np.ndarray:
        return np.flatnonzero(self.kind == KIND_BUILDING)

    def to_enu(self, a, c, z=None) -> np.ndarray:
        a = np.asarray(a, float)
        c = np.asarray(c, float)
        e = a * self.u_a[0] + c * self.u_c[0]
        n = a * self.u_a[1] + c * self.u_c[1]
        return np.stack([e, n] if z is None else [e, n, np.broadcast_to(np.asarray(z, float), e.shape)], axis=-1)

    def boxes_at(self, t_s: float):
        """(lo, hi, kind, box_id) of every solid at GPS time ``t_s`` (static then moving)."""
        shift = np.zeros_like(self.mov_lo_m)
        shift[:, 0] = self.mov_speed_mps * (t_s - self.t0_s)
        lo = np.vstack([self.lo_m, self.mov_lo_m + shift])
        hi = np.vstack([self.hi_m, self.mov_hi_m + shift])
        kind = np.concatenate([self.kind, self.mov_kind])
        return lo, hi, kind, np.arange(len(kind))

    def faces_at(self, t_s: float) -> Faces:
        lo, hi, kind, ids = self.boxes_at(t_s)
        return box_faces(self, lo, hi, kind, ids)

    def triangles_at(self, t_s: float):
        """Float32 vertices (ENU) and uint32 triangles of every solid plus the ground."""
        lo, hi, _, _ = self.boxes_at(t_s)
        v, f = _box_triangles(self, lo, hi)
        g = self._ground()
        return np.vstack([v, g[0]]), np.vstack([f, g[1] + len(v)])

    def _ground(self):
        lo = np.minimum(self.lo_m.min(axis=0), -500.0)
        hi = np.maximum(self.hi_m.max(axis=0), 500.0)
        corners = self.to_enu(np.array([lo[0], hi[0], hi[0], lo[0]]), np.array([lo[1], lo[1], hi[1], hi[1]]), 0.0)
        return corners.astype(np.float32), np.array([[0, 1, 2], [0, 2, 3]], np.uint32)

    def scene_at(self, t_s: float):
        """Open3D RaycastingScene of every solid at ``t_s`` (lazy import: open3d takes 1 s)."""
        import open3d as o3d

        v, f = self.triangles_at(t_s)
        scene = o3d.t.geometry.RaycastingScene()
        scene.add_triangles(o3d.core.Tensor(v), o3d.core.Tensor(f))
        return scene

    # ----- exports -----------------------------------------------------------------
    def height_list(self, noise_sigma_m: float = 0.0, seed: int = 0):
        """Building height list: (ids, lat_deg, lon_deg, height_m) at footprint centres.

        ``noise_sigma_m`` adds N(0, sigma^2) to each height (the paper's Table 6
        experiment), drawn from its own stream of ``seed``; heights stay >= 1 m.
        """
        b = self.buildings
        ca = 0.5 * (self.lo_m[b, 0] + self.hi_m[b, 0])
        cc = 0.5 * (self.lo_m[b, 1] + self.hi_m[b, 1])
        enu = self.to_enu(ca, cc, 0.0)
        lat, lon, _ = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], enu[:, 2], self.origin_lat_deg,
                                           self.origin_lon_deg, self.origin_height_m)
        # height above the street (z = 0), as a height list or an extruded footprint states it:
        # a tower set back on a podium is listed with its roof height, not its own storeys
        h = self.hi_m[b, 2].copy()
        if noise_sigma_m > 0:
            h = np.maximum(h + np.random.default_rng([seed, 7]).normal(0.0, noise_sigma_m, len(h)), 1.0)
        return b, np.asarray(lat), np.asarray(lon), h

    def write_height_csv(self, path, noise_sigma_m: float = 0.0, seed: int = 0) -> Path:
        """CSV ``lat,lon,height_m`` (header included), one row per building."""
        _, lat, lon, h = self.height_list(noise_sigma_m, seed)
        path = Path(path)
        rows = ["lat,lon,height_m"] + [f"{a:.8f},{o:.8f},{x:.2f}" for a, o, x in zip(lat, lon, h)]
        path.write_text("\n".join(rows) + "\n")
        return path

    def write_geojson(self, path, noise_sigma_m: float = 0.0, seed: int = 0) -> Path:
        """GeoJSON FeatureCollection of building footprints with a ``height_m`` property."""
        ids, _, _, h = self.height_list(noise_sigma_m, seed)
        feats = []
        for i, bid in enumerate(ids):
            lo, hi = self.lo_m[bid], self.hi_m[bid]
            ring = self.to_enu(np.array([lo[0], hi[0], hi[0], lo[0], lo[0]]),
                               np.array([lo[1], lo[1], hi[1], hi[1], lo[1]]), 0.0)
            lat, lon, _ = pymap3d.enu2geodetic(ring[:, 0], ring[:, 1], ring[:, 2], self.origin_lat_deg,
                                               self.origin_lon_deg, self.origin_height_m)
            coords = [[round(float(x), 8), round(float(y), 8)] for x, y in zip(lon, lat)]
            if _ring_area(coords) < 0:  # RFC 7946: exterior rings counter-clockwise
                coords = coords[::-1]
            feats.append({"type": "Feature", "properties": {"id": int(bid), "height_m": round(float(h[i]), 2)},
                          "geometry": {"type": "Polygon", "coordinates": [coords]}})
        path = Path(path)
        path.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
        return path


def _ring_area(coords) -> float:
    x = np.array([p[0] for p in coords])
    y = np.array([p[1] for p in coords])
    return 0.5 * float(np.sum(x[:-1] * y[1:] - x[1:] * y[:-1]))


def box_faces(city: City, lo, hi, kind, ids) -> Faces:
    """The 4 vertical faces of each box, in ENU, with outward normals."""
    n = len(lo)
    # sides in the street frame: 0 a=lo (normal -a), 1 a=hi (+a), 2 c=lo (-c), 3 c=hi (+c)
    a0 = np.stack([lo[:, 0], hi[:, 0], lo[:, 0], lo[:, 0]], 1)
    a1 = np.stack([lo[:, 0], hi[:, 0], hi[:, 0], hi[:, 0]], 1)
    c0 = np.stack([lo[:, 1], lo[:, 1], lo[:, 1], hi[:, 1]], 1)
    c1 = np.stack([hi[:, 1], hi[:, 1], lo[:, 1], hi[:, 1]], 1)
    na = np.array([-1.0, 1.0, 0.0, 0.0])
    nc = np.array([0.0, 0.0, -1.0, 1.0])
    p0 = city.to_enu(a0.ravel(), c0.ravel())
    p1 = city.to_enu(a1.ravel(), c1.ravel())
    normal = city.to_enu(np.tile(na, n), np.tile(nc, n))
    return Faces(p0, p1, np.repeat(lo[:, 2], 4), np.repeat(hi[:, 2], 4), normal,
                 (np.repeat(ids, 4) * 4 + np.tile(np.arange(4), n)).astype(np.int64),
                 np.repeat(ids, 4).astype(np.int64), np.repeat(kind, 4).astype(np.int8))


_BOX_TRIS = np.array([[0, 2, 1], [1, 2, 3], [4, 5, 6], [5, 7, 6], [0, 1, 4], [1, 5, 4],
                      [2, 6, 3], [3, 6, 7], [0, 4, 2], [2, 4, 6], [1, 3, 5], [3, 7, 5]], np.uint32)


def _box_triangles(city: City, lo, hi):
    n = len(lo)
    bits = np.array([[i & 1, (i >> 1) & 1, (i >> 2) & 1] for i in range(8)], bool)  # corner k: a,c,z bits
    corners = np.where(bits[None], hi[:, None, :], lo[:, None, :])  # (n,8,3)
    enu = city.to_enu(corners[..., 0], corners[..., 1], corners[..., 2]).reshape(-1, 3)
    tris = (_BOX_TRIS[None] + 8 * np.arange(n, dtype=np.uint32)[:, None, None]).reshape(-1, 3)
    return enu.astype(np.float32), tris


def _building(rng, cp, s0, s1, c_face, side, along_a, boxes):
    """One building on [s0, s1] along the street: a plain box, or a podium at the facade line
    with a tower set back behind it (Hong Kong's common form)."""
    depth = rng.uniform(*cp.depth_range_m)
    height = rng.uniform(*cp.height_range_m)
    hp = rng.uniform(*cp.podium_height_range_m)
    setback = rng.uniform(*cp.setback_range_m)
    parts = []
    if rng.random() < cp.podium_prob and height > hp + 10.0 and depth - setback >= 8.0:
        parts.append((c_face, c_face + side * depth, 0.0, hp))
        parts.append((c_face + side * setback, c_face + side * depth, hp, height))
    else:
        parts.append((c_face, c_face + side * depth, 0.0, height))
    for x0, x1, z0, z1 in parts:
        lo_c, hi_c = min(x0, x1), max(x0, x1)
        if along_a:
            boxes.append(([s0, lo_c, z0], [s1, hi_c, z1], KIND_BUILDING))
        else:
            boxes.append(([lo_c, s0, z0], [hi_c, s1, z1], KIND_BUILDING))


def _frontage(rng, c_face: float, side: int, s_from: float, s_to: float, cp, boxes, along_a: bool, openings=()):
    """Buildings along one street side from ``s_from`` to ``s_to``, leaving ``openings`` (side streets) free.

    ``c_face`` is the facade's across coordinate, ``side`` +1/-1 the direction
    the building extends away from the street. ``along_a`` True: the street
    runs along a (main street), else along c (cross street).
    """
    s = s_from
    while s < s_to:
        end = min(s + rng.uniform(*cp.facade_length_range_m), s_to)
        for o0, o1 in openings:  # stop at a side street, continue after it
            if s < o1 and end > o0:
                end = o0
                break
        if end - s >= 4.0:
            _building(rng, cp, s, end, c_face, side, along_a, boxes)
        s = end + rng.uniform(*cp.gap_range_m)
        for o0, o1 in openings:
            if o0 - 1e-9 <= s < o1 or (end >= o0 - 1e-9 and end < o1 and s < o1):
                s = o1
def _box(center_a, center_c, size, kind, z0=0.0):
    la, wc, h = size
    return ([center_a - la / 2, center_c - wc / 2, z0], [center_a + la / 2, center_c + wc / 2, z0 + h], kind)


def build_city(params: SimParams, main_range_m, cross_range_m, keep_clear=None) -> City:
    """Generate the city for a drive.

    ``main_range_m`` (a_min, a_max) and ``cross_range_m`` (c_min, c_max) are the
    street extents to line with buildings; ``keep_clear(a, c) -> bool`` marks
    the vehicle's own path so parked objects are not put on it.
    """
    cp = params.city
    rng = np.random.default_rng([params.seed, 1])
    w2 = cp.street_width_m / 2.0
    road_half = w2 - cp.sidewalk_m
    dmax = cp.depth_range_m[1]
    boxes: list = []
    # main street: both sides, from the intersection's edges outwards
    # side streets crossing the main street every block, outward from the intersection (distance |a|)
    openings = {}
    for sign in (+1, -1):
        ops, s = [], w2
        far = main_range_m[1] if sign > 0 else -main_range_m[0]
        while True:
            s += rng.uniform(*cp.block_length_range_m)
            if s >= far:
                break
            wdt = rng.uniform(*cp.side_street_width_range_m)
            ops.append((s, s + wdt))
            s += wdt
        openings[sign] = ops
    for side in (+1, -1):
        c_face = side * w2
        _frontage(rng, c_face, side, w2, main_range_m[1], cp, boxes, along_a=True, openings=openings[1])
        # the -a half is generated outward from the intersection too (mirror the a axis)
        tmp: list = []
        _frontage(rng, c_face, side, w2, -main_range_m[0], cp, tmp, along_a=True, openings=openings[-1])
        for lo, hi, k in tmp:
            boxes.append(([-hi[0], lo[1], lo[2]], [-lo[0], hi[1], hi[2]], k))
    # cross street: starts behind the main street's corner buildings
    start = w2 + dmax + 2.0
    for side in (+1, -1):
        a_face = side * w2
        for sign in (+1, -1):
            tmp = []
            far = cross_range_m[1] if sign > 0 else -cross_range_m[0]
            _frontage(rng, a_face, side, start, far, cp, tmp, along_a=False)
            for lo, hi, k in tmp:
                if sign < 0:
                    lo, hi = [lo[0], -hi[1], lo[2]], [hi[0], -lo[1], hi[2]]
                boxes.append((lo, hi, k))
    n_build = len(boxes)

    clear = keep_clear or (lambda a, c: False)
    # street furniture on the main street sidewalks: alternating pillars and trees
    sp = cp.furniture_spacing_m
    for side in (+1, -1):
        for a in np.arange(main_range_m[0] + sp / 2, main_range_m[1], sp):
            a = a + rng.uniform(-0.2, 0.2) * sp
            if abs(a) < w2 + 3.0:
                continue
            if rng.random() < 0.5:
                boxes.append(_box(a, side * (w2 - 0.6), (0.5, 0.5, 4.5), KIND_PILLAR))
            else:
                cc = side * (road_half + 1.0)
                boxes.append(_box(a, cc, (0.35, 0.35, 2.6), KIND_TRUNK))
                boxes.append(_box(a, cc, (3.0, 3.0, 3.0), KIND_CROWN, z0=2.6))
    # parked vehicles in the kerb lanes (c = +-3/4 road_half), off the vehicle's own path
    lane_w = road_half / 2.0
    placed = 0
    tries = 0
    while placed < cp.n_parked and tries < 50 * (cp.n_parked + 1):
        tries += 1
        side = rng.choice([1, -1])
        a = rng.uniform(main_range_m[0] + 10, main_range_m[1] - 10)
        c = side * (road_half - lane_w / 2)
        if abs(a) < w2 + 8.0 or clear(a, c):
            continue
        boxes.append(_box(a, c, CAR_SIZE_M, KIND_CAR))
        placed += 1
    # a parked double-decker at a bus stop on the vehicle's side, a third of the way in
    a_bus = main_range_m[0] + 0.35 * (0.0 - main_range_m[0])
    boxes.append(_box(a_bus, road_half - BUS_SIZE_M[1] / 2 - 0.3, BUS_SIZE_M, KIND_BUS))

    lo = np.array([b[0] for b in boxes], float)
    hi = np.array([b[1] for b in boxes], float)
    kind = np.array([b[2] for b in boxes], np.int8)
    # drop parked objects overlapping each other (placement is random)
    keep = np.ones(len(boxes), bool)
    for i in range(n_build, len(boxes)):
        ov = np.all((lo[n_build:i] < hi[i]) & (hi[n_build:i] > lo[i]), axis=1) & keep[n_build:i]
        if ov.any():
            keep[i] = False
    lo, hi, kind = lo[keep], hi[keep], kind[keep]

    # moving traffic on the oncoming lanes of the main street (c < 0), heading -a
    m_lo, m_hi, m_kind, m_v = [], [], [], []
    span = main_range_m[1] - main_range_m[0]
    for i in range(cp.n_moving + 1):
        is_bus = i == 0
        size = BUS_SIZE_M if is_bus else CAR_SIZE_M
        c = -lane_w / 2 if (is_bus or rng.random() < 0.5) else -(road_half - lane_w / 2)
        a0 = main_range_m[0] + rng.uniform(0.2, 1.2) * span
        b = _box(a0, c, size, KIND_BUS if is_bus else KIND_CAR)
        m_lo.append(b[0])
        m_hi.append(b[1])
        m_kind.append(b[2])
        m_v.append(-rng.uniform(3.0, 9.0))
    n_all = len(kind) + len(m_kind)
    loss = rng.uniform(*params.propagation.reflection_loss_range_db, size=4 * n_all)
    return City(params.origin_lat_deg, params.origin_lon_deg, params.origin_height_m,
                np.deg2rad(cp.street_heading_deg), cp.street_width_m, cp.sidewalk_m, lo, hi, kind,
                np.array(m_lo, float).reshape(-1, 3), np.array(m_hi, float).reshape(-1, 3),
                np.array(m_kind, np.int8), np.array(m_v, float), params.start_gps_s, loss)
