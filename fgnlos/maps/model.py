"""One world-fixed building model: footprints in a local ENU frame, ellipsoidal roofs, an STRtree.

Frame: ENU (x east, y north, z up, metres) at the map's origin (centroid
of the footprints, height 0 on the WGS-84 ellipsoid), through ``pymap3d``.
``z`` of a point is its ellipsoidal height to within the ENU frame's
curvature drop (d^2 / 2R: 2 cm at 500 m from the origin), so a roof keeps
its ellipsoidal height as ``z``.

Buildings are vertical prisms: footprint polygon, roof at ``roof_h_m``
(ellipsoidal). A ray from p along (az, el) is blocked when it crosses a
footprint edge at horizontal distance t > 0 below that building's roof,
``p_z + t tan(el) < roof``: the test of :meth:`BuildingMap.blocked`, one
numpy expression over rays x edges.
"""

from __future__ import annotations

import logging
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError, InputError

from .readers import HeightEntry, RawBuilding, read_geojson, read_height_csv, read_kml

log = logging.getLogger(__name__)

DATUMS = ("msl", "ellipsoid")


@dataclass
class Building:
    name: str
    ring_enu_m: np.ndarray  # (k,2) closed ring in the map's ENU frame
    roof_h_m: float  # ellipsoidal roof height [m]
    ground_h_m: float | None  # ellipsoidal ground height under the footprint [m], None when unknown
    source: str


@dataclass
class BuildingMap:
    """World-fixed facades of a set of buildings (see the module docstring)."""

    origin_lat_deg: float
    origin_lon_deg: float
    buildings: list[Building]
    sources: list[str] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    origin_undulation_m: float = 0.0  # EGM2008 N at the origin (for config heights given in MSL)

    def __post_init__(self):
        import pymap3d

        # ENU <-> ECEF as one rotation about the origin (pymap3d's conversion, hoisted: 30 us a call less)
        la, lo = np.radians(self.origin_lat_deg), np.radians(self.origin_lon_deg)
        self._o_ecef = np.array(pymap3d.geodetic2ecef(self.origin_lat_deg, self.origin_lon_deg, 0.0), float)
        self._R = np.array([[-np.sin(lo), np.cos(lo), 0.0],
                            [-np.sin(la) * np.cos(lo), -np.sin(la) * np.sin(lo), np.cos(la)],
                            [np.cos(la) * np.cos(lo), np.cos(la) * np.sin(lo), np.sin(la)]])
        from shapely import STRtree
        from shapely.geometry import Polygon

        ax, ay, bx, by, roof, bid = [], [], [], [], [], []
        self.polygons = []
        for i, b in enumerate(self.buildings):
            r = b.ring_enu_m
            poly = Polygon(r)
            if not poly.is_valid:
                poly = poly.buffer(0)
            self.polygons.append(poly)
            ax.append(r[:-1, 0]); ay.append(r[:-1, 1]); bx.append(r[1:, 0]); by.append(r[1:, 1])
            roof.append(np.full(len(r) - 1, b.roof_h_m)); bid.append(np.full(len(r) - 1, i))
        cat = (lambda v: np.concatenate(v) if v else np.zeros(0))
        self.ax, self.ay, self.bx, self.by = cat(ax), cat(ay), cat(bx), cat(by)
        self.edge_roof_m = cat(roof)
        self.edge_building = cat(bid).astype(int)
        self.tree = STRtree(self.polygons)
        self.all_edges = np.arange(len(self.ax))
        if len(self.ax):
            xs, ys = np.concatenate([self.ax, self.bx]), np.concatenate([self.ay, self.by])
            self._corners = np.array([[xs.min(), ys.min()], [xs.min(), ys.max()], [xs.max(), ys.min()], [xs.max(), ys.max()]])
        else:
            self._corners = np.zeros((0, 2))
        self.roof_h_m = np.array([b.roof_h_m for b in self.buildings])
        self._edges_of = [np.flatnonzero(self.edge_building == i) for i in range(len(self.buildings))]

    # ---- frames
    def enu(self, pos_ecef_m) -> np.ndarray:
        """(n,3) ENU [m] of ECEF positions (n,3)."""
        p = np.atleast_2d(np.asarray(pos_ecef_m, dtype=float))
        return (p - self._o_ecef) @ self._R.T

    def ecef(self, pos_enu_m) -> np.ndarray:
        p = np.atleast_2d(np.asarray(pos_enu_m, dtype=float))
        return p @ self._R + self._o_ecef

    def direction_enu(self, sat_pos_ecef_m, rx_pos_ecef_m) -> tuple[np.ndarray, np.ndarray]:
        """Azimuth (clockwise from north) and elevation [rad] in the MAP's ENU frame of each satellite seen from rx."""
        d = (np.asarray(sat_pos_ecef_m, float) - np.asarray(rx_pos_ecef_m, float)) @ self._R.T
        e, n, u = d[..., 0], d[..., 1], d[..., 2]
        az = np.mod(np.arctan2(e, n), 2 * np.pi)
        el = np.arctan2(u, np.hypot(e, n))
        return az, el

    # ---- queries
    @property
    def extent_enu_m(self) -> tuple[float, float, float, float]:
        x = np.concatenate([self.ax, self.bx]); y = np.concatenate([self.ay, self.by])
        return float(x.min()), float(y.min()), float(x.max()), float(y.max())

    def edges_near(self, xy_m, radius_m: float) -> np.ndarray:
        """Indices of the edges of the buildings within ``radius_m`` of a point (STRtree).

        When the whole map lies within the radius, all edges (no tree query: 40 us saved per epoch).
        """
        from shapely.geometry import Point

        if len(self._corners) and np.max(np.hypot(self._corners[:, 0] - xy_m[0], self._corners[:, 1] - xy_m[1])) <= radius_m:
            return self.all_edges

        idx = self.tree.query(Point(float(xy_m[0]), float(xy_m[1])), predicate="dwithin", distance=float(radius_m))
        if len(idx) == 0:
            return np.zeros(0, int)
        return np.concatenate([self._edges_of[i] for i in np.sort(idx)])

    def reach_m(self, z_m: float, elev_min_rad: float) -> float:
        """Horizontal distance beyond which no roof can block a ray from height z above ``elev_min_rad``."""
        top = float(self.roof_h_m.max()) - float(z_m) if len(self.roof_h_m) else 0.0
        return max(top, 0.0) / max(np.tan(elev_min_rad), 1e-3)

    def inside(self, xy_m) -> np.ndarray:
        """(n,) bool: points inside a footprint (one prepared MultiPolygon, vectorised)."""
        import shapely

        xy = np.atleast_2d(np.asarray(xy_m, float))
        if not self.polygons:
            return np.zeros(len(xy), bool)
        if getattr(self, "_union", None) is None:
            self._union = shapely.union_all(self.polygons)
            shapely.prepare(self._union)
        return shapely.contains_xy(self._union, xy[:, 0], xy[:, 1])

    def blocked(self, pos_enu_m, az_rad, el_rad, edges: np.ndarray | None = None) -> np.ndarray:
        """Ray-blocking test: ``pos`` (..., 3), ``az``/``el`` broadcastable to pos[..., 0]. Returns bool of that shape.

        ``edges``: restrict to these edge indices (e.g. :meth:`edges_near`).
        """
        p = np.asarray(pos_enu_m, float)
        az = np.asarray(az_rad, float)
        el = np.asarray(el_rad, float)
        shape = np.broadcast_shapes(p.shape[:-1], az.shape, el.shape)
        if edges is None:
            edges = slice(None)
        ax, ay, bx, by, roof = self.ax[edges], self.ay[edges], self.bx[edges], self.by[edges], self.edge_roof_m[edges]
        if len(ax) == 0:
            return np.zeros(shape, bool)
        ox = np.broadcast_to(p[..., 0], shape)[..., None]
        oy = np.broadcast_to(p[..., 1], shape)[..., None]
        oz = np.broadcast_to(p[..., 2], shape)[..., None]
        ux = np.broadcast_to(np.sin(az), shape)[..., None]
        uy = np.broadcast_to(np.cos(az), shape)[..., None]
        te = np.broadcast_to(np.tan(el), shape)[..., None]
        dx, dy = bx - ax, by - ay
        wx, wy = ax - ox, ay - oy
        den = ux * dy - uy * dx
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (wx * dy - wy * dx) / den
            s = (wx * uy - wy * ux) / den
            hit = (s >= 0.0) & (s <= 1.0) & (t > 0.0) & (oz + t * te < roof)
        return hit.any(axis=-1)

    def blocked_at(self, p_enu_m, az_rad, el_rad, edges: np.ndarray | None = None) -> np.ndarray:
        """(R,) bool: the ray test of :meth:`blocked` from ONE position, in O(R x edges) cheap steps.

        A ray from p at azimuth az crosses a segment exactly when az lies in
        the segment's azimuth span seen from p (the shorter arc); only those
        (ray, edge) pairs get their crossing distance t and the roof test.
        ``edges`` default: those within the highest roof's reach above the
        lowest ray (:meth:`edges_near`).
        """
        p = np.asarray(p_enu_m, float)
        az = np.asarray(az_rad, float)
        el = np.asarray(el_rad, float)
        out = np.zeros(len(az), bool)
        if len(az) == 0 or len(self.ax) == 0:
            return out
        if edges is None:
            edges = self.edges_near(p[:2], self.reach_m(p[2], float(el.min())))
        ax, ay = self.ax[edges] - p[0], self.ay[edges] - p[1]
        bx, by = self.bx[edges] - p[0], self.by[edges] - p[1]
        two_pi = 2 * np.pi
        ea, eb = np.arctan2(ax, ay), np.arctan2(bx, by)  # clockwise from north
        w = np.mod(eb - ea, two_pi)
        flip = w > np.pi
        lo = np.where(flip, eb, ea)
        width = np.where(flip, two_pi - w, w)
        lo = np.mod(lo, two_pi)  # [0, 2pi) like az; np.mod over rays x edges would cost 30 ns an element
        x = np.mod(az, two_pi)[:, None] - lo[None, :]  # (-2pi, 2pi)
        x += two_pi * (x < 0.0)
        r, j = np.nonzero(x <= width[None, :])
        if len(r) == 0:
            return out
        ux, uy = np.sin(az[r]), np.cos(az[r])
        dx, dy = bx[j] - ax[j], by[j] - ay[j]
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (ax[j] * dy - ay[j] * dx) / (ux * dy - uy * dx)
            hit = (t > 0.0) & (p[2] + t * np.tan(el[r]) < self.edge_roof_m[edges][j])
        out[r[hit]] = True
        return out

    def blocked_rows(self, rx_pos_ecef_m, sat_pos_ecef_m, radius_m: float | None = None) -> np.ndarray:
        """NLOS test of (n,) satellites seen from one receiver position (ECEF), in the map's frame."""
        p = self.enu(rx_pos_ecef_m)[0]
        az, el = self.direction_enu(sat_pos_ecef_m, rx_pos_ecef_m)
        edges = None if radius_m is None else self.edges_near(p[:2], radius_m)
        return self.blocked_at(p, az, el, edges)

    def covers(self, pos_ecef_m, radius_m: float) -> np.ndarray:
        """(n,) bool: a building of the map lies within ``radius_m`` of each position."""
        import shapely

        p = self.enu(pos_ecef_m)
        ok = np.all(np.isfinite(p), axis=1)
        out = np.zeros(len(p), bool)
        if ok.any():
            pts = shapely.points(p[ok, 0], p[ok, 1])
            hit = self.tree.query(pts, predicate="dwithin", distance=float(radius_m))
            out[np.flatnonzero(ok)[np.unique(hit[0])]] = True
        return out

    def height_at(self, lat_deg: float, lon_deg: float) -> float | None:
        """Roof height (ellipsoidal) of the footprint containing a point (Algorithm 2's getHeight), else None."""
        import pymap3d
        from shapely.geometry import Point

        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, 0.0, self.origin_lat_deg, self.origin_lon_deg, 0.0)
        idx = self.tree.query(Point(e, n), predicate="within")
        return float(self.roof_h_m[idx[0]]) if len(idx) else None


def _apply_heights(raws: list[RawBuilding], heights: list[HeightEntry], paths) -> None:
    """Heights of a CSV list onto footprints, by name or by the footprint containing the point."""
    from shapely.geometry import Point, Polygon

    by_name = {r.name: r for r in raws}
    polys = None
    for h in heights:
        if h.lat_deg is not None:
            if polys is None:
                polys = [Polygon(r.ring_lonlat_deg) for r in raws]
            hit = [r for r, pg in zip(raws, polys) if pg.contains(Point(h.lon_deg, h.lat_deg))]
            if not hit:
                raise InputError(h.source.rsplit(":", 1)[0], f"'{h.name}': no footprint contains {h.lat_deg:.6f}, {h.lon_deg:.6f}", int(h.source.rsplit(":", 1)[1]))
            target = hit[0]
        else:
            target = by_name.get(h.name)
            if target is None:
                raise InputError(h.source.rsplit(":", 1)[0], f"'{h.name}': no footprint of that name in {', '.join(map(str, paths))}", int(h.source.rsplit(":", 1)[1]))
        target.height_m = h.height_m
        target.height_kind = "above_ground"


def load_building_map(paths, height_datum: str = "msl", ground_height_m: float | None = None, warnings: list | None = None) -> BuildingMap:
    """Read KML / GeoJSON / CSV files into one :class:`BuildingMap` with ellipsoidal roofs.

    height_datum : datum of the files' roof altitudes and of ``ground_height_m``:
        'msl' (converted with EGM2008, :mod:`fgnlos.maps.geoid`) or 'ellipsoid'.
    ground_height_m : ground height in that datum, needed for heights given
        above the ground (KML relativeToGround/clampToGround, GeoJSON, CSV).
    """
    from .geoid import undulation_m

    if height_datum not in DATUMS:
        raise ConfigError("map.height_datum", f"'{height_datum}' is not one of {', '.join(DATUMS)}")
    if isinstance(paths, (str, Path)):
        paths = [p.strip() for p in str(paths).split(",") if p.strip()]
    paths = [Path(p) for p in paths]
    warnings = [] if warnings is None else warnings
    raws: list[RawBuilding] = []
    heights: list[HeightEntry] = []
    for p in paths:
        if not p.exists():
            raise InputError(p, "does not exist (config key 'map.buildings')")
        suf = p.suffix.lower()
        if suf == ".kml":
            raws += read_kml(p, warnings)
        elif suf in (".geojson", ".json"):
            raws += read_geojson(p, warnings)
        elif suf == ".csv":
            heights += read_height_csv(p)
        else:
            raise InputError(p, f"unknown building-map format '{suf}' (.kml, .geojson, .csv)")
    if not raws:
        raise InputError(paths[0] if paths else None, "no building footprints (a CSV height list needs footprints from a KML or GeoJSON file)")
    _apply_heights(raws, heights, paths)
    for r in raws:
        if r.height_m is None:
            raise InputError(r.source.split(" feature")[0].rsplit(":", 1)[0], f"'{r.name}': missing height (no height_m / height / building:levels, and no height-list entry)")
    if any(r.height_kind == "above_ground" for r in raws) and ground_height_m is None:
        raise ConfigError("map.ground_height_m", f"is required: {next(r.source for r in raws if r.height_kind == 'above_ground')} gives heights above the ground")
    allpts = np.vstack([r.ring_lonlat_deg[:-1] for r in raws])
    lon0, lat0 = float(allpts[:, 0].mean()), float(allpts[:, 1].mean())
    import pymap3d

    buildings = []
    cent = np.array([r.ring_lonlat_deg[:-1].mean(axis=0) for r in raws])
    # one grid read (HDF5 chunk) for every centroid and the origin
    und = undulation_m(np.append(cent[:, 1], lat0), np.append(cent[:, 0], lon0)) if height_datum == "msl" else np.zeros(len(raws) + 1)
    n0 = float(und[-1])
    und = und[:-1]
    for r, n_m in zip(raws, und.tolist()):
        ground = None if ground_height_m is None else float(ground_height_m) + n_m
        roof = r.height_m + n_m if r.height_kind == "roof" else ground + r.height_m
        e, nn, _ = pymap3d.geodetic2enu(r.ring_lonlat_deg[:, 1], r.ring_lonlat_deg[:, 0], 0.0, lat0, lon0, 0.0)
        buildings.append(Building(r.name, np.stack([e, nn], axis=1), float(roof), ground, r.source))
    return BuildingMap(lat0, lon0, buildings, [str(p) for p in paths], warnings, n0)
