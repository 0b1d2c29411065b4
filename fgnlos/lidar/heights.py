"""Building height lists for Algorithm 2's getHeight.

Two forms:

* ``PointHeightList``: the paper's simple list, CSV ``latitude, longitude,
  height`` (degrees, degrees, metres above the street), one building per
  row; a facade takes the height of the nearest building within
  ``radius_m`` of a probe point set ``behind_m`` behind the facade centre
  (building positions are roughly their centroids, which lie behind the
  facade, not on it).
* ``FootprintHeightList``: GeoJSON Polygon/MultiPolygon footprints with a
  ``height_m`` property; a facade takes the height of the footprint that
  contains a probe ``probe_m`` behind its centre, else of the nearest
  footprint within ``max_dist_m`` of the centre (shapely STRtree).

Both convert their positions once, at load, into a local ENU frame at the
list's own centre (pymap3d); a query converts the probes (antenna ENU ->
geodetic -> list ENU) the same way. Heights are above the street, so the
top edge is at the facade's street level plus the height.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pymap3d

from fgnlos.errors import InputError


# ``PointHeightList.skyline``: list points are footprint centres, half a building
# depth behind the street front; Hong Kong blocks run up to ~70 m deep, so a
# building's centre lies within 35 m behind its front. A point beyond a
# scanned end by more than 5 m belongs to the neighbour: street fronts are
# 20-60 m per building, so the neighbour's centre is >= 10 m past a shared end.
SKYLINE_DEPTH_M = 35.0
SKYLINE_END_MARGIN_M = 5.0


class _LocalFrame:
    def __init__(self, lat0_deg: float, lon0_deg: float):
        self.lat0, self.lon0 = float(lat0_deg), float(lon0_deg)

    def from_geodetic(self, lat_deg, lon_deg):
        e, n, _ = pymap3d.geodetic2enu(lat_deg, lon_deg, 0.0, self.lat0, self.lon0, 0.0)
        return np.stack([np.asarray(e, float), np.asarray(n, float)], axis=-1)

    def from_antenna_enu(self, enu_m, receiver_llh):
        lat, lon, h = receiver_llh
        e = np.asarray(enu_m, float)
        la, lo, _ = pymap3d.enu2geodetic(e[..., 0], e[..., 1], e[..., 2], lat, lon, h)
        return self.from_geodetic(la, lo)


class PointHeightList:
    """The paper's list: building (latitude, longitude) -> height [m]."""

    source = "list"

    def __init__(self, lat_deg, lon_deg, height_m, radius_m: float = 40.0, behind_m: float = 8.0,
                 path=None):
        from scipy.spatial import cKDTree

        self.lat_deg = np.asarray(lat_deg, float)
        self.lon_deg = np.asarray(lon_deg, float)
        self.height_m = np.asarray(height_m, float)
        self.radius_m, self.behind_m, self.path = radius_m, behind_m, path
        if self.height_m.size == 0:
            raise InputError(path, "height list is empty")
        self.frame = _LocalFrame(self.lat_deg.mean(), self.lon_deg.mean())
        self._xy = self.frame.from_geodetic(self.lat_deg, self.lon_deg)
        self._tree = cKDTree(self._xy)

    @staticmethod
    def from_csv(path, **kw) -> "PointHeightList":
        path = Path(path)
        rows = []
        try:
            fh = path.open(newline="", encoding="utf-8")
        except OSError as exc:
            raise InputError(path, f"cannot read: {exc.strerror}") from None
        with fh:
            for lineno, row in enumerate(csv.reader(fh), start=1):
                cells = [c.strip() for c in row]
                if not cells or not any(cells) or cells[0].startswith("#"):
                    continue
                try:
                    lat, lon, h = (float(c) for c in cells[:3])  # ValueError if < 3 cells
                except ValueError:
                    if lineno == 1 and not rows:  # a header line
                        continue
                    raise InputError(path, f"expected 'latitude, longitude, height' numbers, got {','.join(cells)!r}",
                                     lineno) from None
                if not (-90 <= lat <= 90 and -180 <= lon <= 180 and np.isfinite(h) and h > 0):
                    raise InputError(path, f"latitude/longitude out of range or height not > 0: {lat}, {lon}, {h}",
                                     lineno)
                rows.append((lat, lon, h))
        if not rows:
            raise InputError(path, "height list has no rows")
        a = np.array(rows)
        return PointHeightList(a[:, 0], a[:, 1], a[:, 2], path=path, **kw)

    def lookup(self, centre_enu_m, normal_enu, receiver_llh, half_length_m=None, return_depth: bool = False):
        """Height [m] per facade (NaN where no building lies within radius_m).

        centre_enu_m, normal_enu : (k,3) facade centres and normals (toward the
        antenna) in the antenna ENU frame; receiver_llh : (lat_deg, lon_deg, h_m).
        half_length_m : (k,) half the scanned facade length. When given, a
        facade takes the tallest list building behind it (``skyline``); the
        nearest-probe rule remains for facades with none behind them.
        return_depth : also return (k,) how far behind the facade's plane the
        chosen building's point lies [m] (NaN where none), as ``(height, depth)``.
        """
        c = np.asarray(centre_enu_m, float).reshape(-1, 3)
        if len(c) == 0:
            return (np.zeros(0), np.zeros(0)) if return_depth else np.zeros(0)
        nrm = np.asarray(normal_enu, float).reshape(-1, 3)
        probe = c - self.behind_m * nrm
        xy = self.frame.from_antenna_enu(probe, receiver_llh)
        d, i = self._tree.query(xy, distance_upper_bound=self.radius_m)
        ok = np.isfinite(d)
        out = np.full(len(c), np.nan)
        out[ok] = self.height_m[i[ok]]
        depth = np.full(len(c), np.nan)
        if return_depth and ok.any():
            cxy, nxy = self._plane_frame(c, nrm, receiver_llh)
            depth[ok] = np.einsum("ij,ij->i", self._xy[i[ok]] - cxy[ok], nxy[ok])
        if half_length_m is not None:
            sky, sky_depth = self.skyline(c, nrm, np.asarray(half_length_m, float).reshape(-1), receiver_llh,
                                          return_depth=True)
            out = np.where(np.isfinite(sky), sky, out)
            depth = np.where(np.isfinite(sky), sky_depth, depth)
        return (out, depth) if return_depth else out

    def columns_enu(self, receiver_llh, max_range_m: float) -> np.ndarray:
        """(m,3) the listed buildings within ``max_range_m`` [m] of the antenna (horizontally):
        the east and north of each one's point in the antenna's ENU frame [m] and its height
        above the street [m]. receiver_llh : (lat_deg, lon_deg, h_m)."""
        lat, lon, _ = (float(v) for v in receiver_llh)
        here = self.frame.from_geodetic(lat, lon).reshape(2)
        idx = np.asarray(self._tree.query_ball_point(here, float(max_range_m)), dtype=np.int64)
        if len(idx) == 0:
            return np.zeros((0, 3))
        idx.sort()
        e, n, _ = pymap3d.geodetic2enu(self.lat_deg[idx], self.lon_deg[idx], 0.0, lat, lon, 0.0)
        return np.c_[np.asarray(e, float), np.asarray(n, float), self.height_m[idx]]

    def _plane_frame(self, c, normal, receiver_llh):
        """Facade centres and unit normals (pointing behind the facade) in the list frame."""
        n = np.asarray(normal, float).reshape(-1, 3)[:, :2]
        n = n / np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-12)
        cxy = self.frame.from_antenna_enu(c, receiver_llh)
        # the normal in the list frame: the antenna ENU and list ENU axes differ by
        # the meridian convergence (1e-4 rad over km), so one probe 1 m away gives it
        nxy = self.frame.from_antenna_enu(c - np.c_[n, np.zeros(len(n))], receiver_llh) - cxy
        nxy /= np.maximum(np.linalg.norm(nxy, axis=1, keepdims=True), 1e-12)
        return cxy, nxy

    def skyline(self, centre_enu_m, normal_enu, half_length_m, receiver_llh,
                max_depth_m: float = SKYLINE_DEPTH_M, end_margin_m: float = SKYLINE_END_MARGIN_M,
                return_depth: bool = False):
        """Tallest list building behind each facade [m], NaN where none.

        A list point is a footprint centre, half a building depth behind the
        street front; a podium at the street line and the tower set back on it
        are two points behind one facade. From the street the taller one
        bounds the sky above the facade (the tower's top seen over the
        podium), so the facade takes the tallest point whose position is
        behind its plane by at most ``max_depth_m`` and along it within the
        scanned extent plus ``end_margin_m``. ``return_depth``: also the depth
        of that point behind the plane [m], as ``(height, depth)``.
        """
        c = np.asarray(centre_enu_m, float).reshape(-1, 3)
        cxy, nxy = self._plane_frame(c, normal_enu, receiver_llh)
        along = np.stack([-nxy[:, 1], nxy[:, 0]], axis=1)
        out = np.full(len(c), np.nan)
        out_depth = np.full(len(c), np.nan)
        reach = np.hypot(half_length_m + end_margin_m, max_depth_m)
        for k, idx in enumerate(self._tree.query_ball_point(cxy, reach)):
            if not idx:
                continue
            rel = self._xy[idx] - cxy[k]
            depth = rel @ nxy[k]  # nxy points away from the antenna (behind the facade)
            s = rel @ along[k]
            sel = (depth > 0) & (depth <= max_depth_m) & (np.abs(s) <= half_length_m[k] + end_margin_m)
            if sel.any():
                hs = self.height_m[np.asarray(idx)[sel]]
                j = int(np.argmax(hs))
                out[k] = float(hs[j])
                out_depth[k] = float(depth[sel][j])
        return (out, out_depth) if return_depth else out


class FootprintHeightList:
    """GeoJSON building footprints with a ``height_m`` property."""

    source = "footprint"

    def __init__(self, rings_lonlat: list, height_m, probe_m: float = 1.0, max_dist_m: float = 3.0,
                 path=None):
        import shapely

        self.height_m = np.asarray(height_m, float)
        self.probe_m, self.max_dist_m, self.path = probe_m, max_dist_m, path
        if len(rings_lonlat) == 0:
            raise InputError(path, "no building footprints")
        allpts = np.vstack([np.asarray(r[0]) for r in rings_lonlat])
        self.frame = _LocalFrame(allpts[:, 1].mean(), allpts[:, 0].mean())
        polys = []
        for rings in rings_lonlat:
            xy = [self.frame.from_geodetic(np.asarray(r)[:, 1], np.asarray(r)[:, 0]) for r in rings]
            polys.append(shapely.Polygon(xy[0], xy[1:]))
        self.polygons = np.array(polys, dtype=object)
        self._tree = shapely.STRtree(self.polygons)

    @staticmethod
    def from_geojson(path, **kw) -> "FootprintHeightList":
        path = Path(path)
        try:
            doc = json.loads(path.read_text(encoding="utf-8"))
        except OSError as exc:
            raise InputError(path, f"cannot read: {exc.strerror}") from None
        except json.JSONDecodeError as exc:
            raise InputError(path, f"not valid JSON: {exc.msg}", exc.lineno) from None
        feats = doc.get("features") if isinstance(doc, dict) else None
        if not isinstance(feats, list):
            raise InputError(path, "expected a GeoJSON FeatureCollection with a 'features' list")
        rings_all, heights = [], []
        for i, f in enumerate(feats):
            key = f"features[{i}]"
            geom = (f or {}).get("geometry") or {}
            props = (f or {}).get("properties") or {}
            h = props.get("height_m")
            if not isinstance(h, (int, float)) or not np.isfinite(h) or h <= 0:
                raise InputError(path, f"{key}.properties.height_m must be a number > 0, got {h!r}")
            gtype = geom.get("type")
            coords = geom.get("coordinates")
            if gtype == "Polygon":
                polys = [coords]
            elif gtype == "MultiPolygon":
                polys = coords
            else:
                raise InputError(path, f"{key}.geometry.type must be Polygon or MultiPolygon, got {gtype!r}")
            for j, rings in enumerate(polys or []):
                checked = []
                for r, ring in enumerate(rings or []):
                    where = f"{key}.geometry.coordinates" + (f"[{j}]" if gtype == "MultiPolygon" else "") + f"[{r}]"
                    try:
                        a = np.asarray(ring, dtype=float)[:, :2]
                    except (ValueError, IndexError, TypeError):
                        raise InputError(path, f"{where}: not a list of [lon, lat] positions") from None
                    if len(a) < 4:
                        raise InputError(path, f"{where}: a ring needs at least 4 positions, has {len(a)}")
                    if not np.array_equal(a[0], a[-1]):
                        raise InputError(path, f"{where}: ring does not close (first position {a[0].tolist()} "
                                         f"!= last {a[-1].tolist()})")
                    checked.append(a)
                if not checked:
                    raise InputError(path, f"{key}.geometry has an empty polygon")
                rings_all.append(checked)
                heights.append(float(h))
        return FootprintHeightList(rings_all, heights, path=path, **kw)

    def lookup(self, centre_enu_m, normal_enu, receiver_llh) -> np.ndarray:
        """Height [m] per facade (NaN where no footprint contains/lies near it); see class doc."""
        import shapely

        c = np.asarray(centre_enu_m, float).reshape(-1, 3)
        if len(c) == 0:
            return np.zeros(0)
        nrm = np.asarray(normal_enu, float).reshape(-1, 3)
        probe = self.frame.from_antenna_enu(c - self.probe_m * nrm, receiver_llh)
        centre = self.frame.from_antenna_enu(c, receiver_llh)
        out = np.full(len(c), np.nan)
        pi, gi = self._tree.query(shapely.points(probe), predicate="within")
        # Several containing footprints (a podium and its tower): take the
        # tallest, the conservative choice for NLOS.
        np.fmax.at(out, pi, self.height_m[gi])
        miss = np.isnan(out)
        if miss.any():
            qi, gj = self._tree.query_nearest(shapely.points(centre[miss]), max_distance=self.max_dist_m)
            sub = np.full(miss.sum(), np.nan)
            np.fmax.at(sub, qi, self.height_m[gj])
            out[miss] = sub
        return out


def load_height_list(path, **kw):
    """A height list by file type: .geojson/.json footprints, anything else the CSV list."""
    p = Path(path)
    if not p.exists():
        raise InputError(p, "no such height list file")
    if p.suffix.lower() in (".geojson", ".json"):
        return FootprintHeightList.from_geojson(p, **kw)
    return PointHeightList.from_csv(p, **kw)
