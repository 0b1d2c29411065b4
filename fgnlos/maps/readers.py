"""Building-map readers: KML (lxml), GeoJSON footprints, the paper's CSV height list.

Every reader returns :class:`RawBuilding` records: a closed footprint ring in
longitude/latitude and a height that is either a roof altitude in the map's
height datum (``height_kind='roof'``) or a height above the ground
(``'above_ground'``). :func:`fgnlos.maps.model.load_building_map` turns them
into one world-fixed model with ellipsoidal heights.

KML (OGC KML 2.2): ``Placemark`` with ``LineString``, ``LinearRing`` or
``Polygon`` (outer boundary), alone or in a ``MultiGeometry``, extruded
(``<extrude>1</extrude>``). ``altitudeMode``:

* ``absolute``: vertex altitudes are the roof, above mean sea level (KML's
  definition; ``map.height_datum: ellipsoid`` declares a file that used
  ellipsoidal heights instead);
* ``relativeToGround``: vertex altitudes are the height above the ground;
* ``clampToGround`` (KML's default): vertex altitudes are ignored, so the
  height must come from ``ExtendedData`` (``height_m`` or ``height``) or a
  CSV height list.

GeoJSON: ``Polygon``/``MultiPolygon`` features with ``height_m`` [m above
ground], or the OSM tags ``height`` ("35", "35 m") / ``building:levels``
(times :data:`LEVEL_HEIGHT_M`).

CSV height list (the paper's ``H_build`` of Algorithm 2): header
``name,height_m`` with optional ``lat_deg,lon_deg``; a row gives the height
above ground of the footprint with that name, or, with a position, of the
footprint containing it.
"""

from __future__ import annotations

import csv
import json
import logging
import re
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgnlos.errors import InputError

log = logging.getLogger(__name__)

# Storey height used to turn OSM ``building:levels`` into metres (the value
# OSM's own 3D renderers use; stated, not fitted).
LEVEL_HEIGHT_M = 3.0


@dataclass
class RawBuilding:
    name: str
    ring_lonlat_deg: np.ndarray  # (k,2) closed ring (first vertex repeated last)
    height_m: float | None  # None: to be supplied by a height list
    height_kind: str  # 'roof' (altitude in the map datum) | 'above_ground'
    source: str  # 'file:line' or 'file feature N'


@dataclass
class HeightEntry:
    name: str
    height_m: float
    lat_deg: float | None
    lon_deg: float | None
    source: str


def _local(el) -> str:
    tag = el.tag
    return tag.rsplit("}", 1)[-1] if isinstance(tag, str) else ""


def _child(el, name):
    for c in el:
        if _local(c) == name:
            return c
    return None


def _text(el, name, default=None):
    c = _child(el, name)
    return c.text.strip() if c is not None and c.text and c.text.strip() else default


def _close_ring(ring: np.ndarray, name: str, where: str, warnings: list) -> np.ndarray:
    if len(ring) >= 2 and np.array_equal(ring[0], ring[-1]):
        return ring
    gap_m = float(np.hypot((ring[-1, 0] - ring[0, 0]) * 111320.0 * np.cos(np.radians(ring[0, 1])), (ring[-1, 1] - ring[0, 1]) * 110540.0))
    warnings.append(f"{where}: placemark '{name}': footprint not closed (last vertex {gap_m:.2f} m from the first); closed")
    return np.vstack([ring, ring[:1]])


def _check_ring(ring: np.ndarray, name: str, path, line) -> None:
    if len(np.unique(ring[:-1], axis=0)) < 3:
        raise InputError(path, f"placemark '{name}': a footprint needs at least 3 distinct vertices, has {len(np.unique(ring[:-1], axis=0))}", line)


def _height_value(raw, name: str, path, line, what: str) -> float:
    try:
        h = float(raw)
    except (TypeError, ValueError):
        raise InputError(path, f"'{name}': {what} {raw!r} is not a number", line) from None
    if not np.isfinite(h) or h < 0:
        raise InputError(path, f"'{name}': {what} {h:g} m is negative or not finite", line)
    return h


def _parse_coords(text: str, name: str, path, line) -> np.ndarray:
    pts = []
    for tok in text.split():
        parts = tok.split(",")
        if len(parts) < 2:
            raise InputError(path, f"placemark '{name}': coordinate '{tok}' is not lon,lat[,alt]", line)
        try:
            vals = [float(v) for v in parts[:3]]
        except ValueError:
            raise InputError(path, f"placemark '{name}': coordinate '{tok}' is not numeric", line) from None
        pts.append(vals + [np.nan] * (3 - len(vals)))
    return np.asarray(pts, dtype=float).reshape(-1, 3)


def read_kml(path, warnings: list | None = None) -> list[RawBuilding]:
    """Footprints and heights of a KML file (see the module docstring)."""
    from lxml import etree

    path = Path(path)
    warnings = [] if warnings is None else warnings
    try:
        tree = etree.parse(str(path), etree.XMLParser(resolve_entities=False, no_network=True, huge_tree=False))
    except OSError:
        raise InputError(path, "cannot be read") from None
    except etree.XMLSyntaxError as err:
        raise InputError(path, f"invalid XML ({err.msg})", err.lineno) from None
    out: list[RawBuilding] = []
    placemarks = [el for el in tree.iter() if _local(el) == "Placemark"]
    if not placemarks:
        raise InputError(path, "no Placemark in this KML file")
    for i, pm in enumerate(placemarks):
        name = _text(pm, "name") or f"placemark {i + 1}"
        line = pm.sourceline
        ext = {}
        for d in pm.iter():
            if _local(d) == "Data" and d.get("name"):
                ext[d.get("name")] = _text(d, "value")
            elif _local(d) == "SimpleData" and d.get("name"):
                ext[d.get("name")] = (d.text or "").strip()
        geoms = [g for g in pm.iter() if _local(g) in ("LineString", "LinearRing", "Polygon")]
        # a LinearRing inside a Polygon is read through its Polygon
        geoms = [g for g in geoms if not (_local(g) == "LinearRing" and any(_local(a) == "Polygon" for a in g.iterancestors()))]
        if not geoms:
            raise InputError(path, f"placemark '{name}' has no LineString/Polygon geometry", line)
        for j, g in enumerate(geoms):
            gname = name if len(geoms) == 1 else f"{name}#{j + 1}"
            if _local(g) == "Polygon":
                outer = next((b for b in g.iter() if _local(b) == "outerBoundaryIs"), None)
                ring_el = next((r for r in outer.iter() if _local(r) == "LinearRing"), None) if outer is not None else None
                coord_el = _child(ring_el, "coordinates") if ring_el is not None else None
            else:
                coord_el = _child(g, "coordinates")
            gline = g.sourceline
            if coord_el is None or not (coord_el.text or "").strip():
                raise InputError(path, f"placemark '{gname}' has no coordinates", gline)
            xyz = _parse_coords(coord_el.text, gname, path, coord_el.sourceline)
            # kml:altitudeMode or gx:altitudeMode (matched by local name); KML's default is clampToGround
            mode = _text(g, "altitudeMode", "clampToGround")
            if _text(g, "extrude", "0") != "1":
                warnings.append(f"{path}:{gline}: placemark '{gname}' is not extruded (no walls); skipped")
                continue
            where = f"{path}:{coord_el.sourceline}"
            ring = _close_ring(xyz[:, :2], gname, where, warnings)
            _check_ring(ring, gname, path, coord_el.sourceline)
            alts = xyz[:, 2]
            if mode in ("absolute", "relativeToGround"):
                if not np.all(np.isfinite(alts)):
                    raise InputError(path, f"placemark '{gname}': altitudeMode {mode} but a vertex has no altitude (missing height)", coord_el.sourceline)
                h = _height_value(float(np.max(alts)), gname, path, coord_el.sourceline, "height")
                if np.ptp(alts) > 1.0:
                    warnings.append(f"{where}: placemark '{gname}': vertex altitudes span {np.ptp(alts):.1f} m; the highest is taken as the roof")
                kind = "roof" if mode == "absolute" else "above_ground"
            elif mode == "clampToGround":
                raw = ext.get("height_m", ext.get("height"))
                h = None if raw is None else _height_value(raw, gname, path, line, "ExtendedData height")
                kind = "above_ground"
            else:
                raise InputError(path, f"placemark '{gname}': unknown altitudeMode '{mode}' (absolute, relativeToGround, clampToGround)", gline)
            out.append(RawBuilding(gname, ring, h, kind, where))
    return out


_OSM_HEIGHT = re.compile(r"^\s*([0-9]+(?:\.[0-9]+)?)\s*(m|meters|metres)?\s*$")


def read_geojson(path, warnings: list | None = None) -> list[RawBuilding]:
    """Footprints of a GeoJSON FeatureCollection (heights above ground)."""
    path = Path(path)
    warnings = [] if warnings is None else warnings
    try:
        doc = json.loads(path.read_text())
    except OSError:
        raise InputError(path, "cannot be read") from None
    except json.JSONDecodeError as err:
        raise InputError(path, f"invalid JSON ({err.msg})", err.lineno) from None
    feats = doc.get("features") if isinstance(doc, dict) else None
    if doc.get("type") == "Feature":
        feats = [doc]
    if not isinstance(feats, list):
        raise InputError(path, "expected a GeoJSON FeatureCollection")
    out = []
    for i, f in enumerate(feats):
        props = f.get("properties") or {}
        name = str(props.get("name") or f.get("id") or props.get("id") or f"feature {i + 1}")
        where = f"{path} feature {i + 1}"
        geom = f.get("geometry") or {}
        gtype = geom.get("type")
        if gtype not in ("Polygon", "MultiPolygon"):
            raise InputError(path, f"feature {i + 1} '{name}': geometry {gtype!r} is not a Polygon/MultiPolygon (no coordinates)")
        polys = [geom.get("coordinates")] if gtype == "Polygon" else (geom.get("coordinates") or [])
        h = None
        if props.get("height_m") is not None:
            h = _height_value(props["height_m"], name, path, None, f"feature {i + 1} height_m")
        elif props.get("height") is not None:
            m = _OSM_HEIGHT.match(str(props["height"]))
            if not m:
                raise InputError(path, f"feature {i + 1} '{name}': OSM height {props['height']!r} is not a height in metres")
            h = _height_value(m.group(1), name, path, None, f"feature {i + 1} height")
        elif props.get("building:levels") is not None:
            h = LEVEL_HEIGHT_M * _height_value(props["building:levels"], name, path, None, f"feature {i + 1} building:levels")
        for j, poly in enumerate(polys):
            if not poly or not poly[0]:
                raise InputError(path, f"feature {i + 1} '{name}' has no coordinates")
            ring = np.asarray([p[:2] for p in poly[0]], dtype=float)
            pname = name if len(polys) == 1 else f"{name}#{j + 1}"
            ring = _close_ring(ring, pname, where, warnings)
            _check_ring(ring, pname, path, None)
            out.append(RawBuilding(pname, ring, h, "above_ground", where))
    return out


def read_height_csv(path) -> list[HeightEntry]:
    """The paper's building height list: ``name,height_m[,lat_deg,lon_deg]`` per line."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError:
        raise InputError(path, "cannot be read") from None
    rows = list(csv.reader(text.splitlines()))
    if not rows:
        raise InputError(path, "empty height list")
    head = [h.strip() for h in rows[0]]
    if "height_m" not in head or ("name" not in head and not {"lat_deg", "lon_deg"} <= set(head)):
        raise InputError(path, "header must name height_m and name (or lat_deg,lon_deg)", 1)
    col = {h: i for i, h in enumerate(head)}
    out = []
    for n, r in enumerate(rows[1:], start=2):
        if not r or not "".join(r).strip():
            continue
        if len(r) != len(head):
            raise InputError(path, f"{len(r)} fields, header has {len(head)}", n)
        name = r[col["name"]].strip() if "name" in col else f"line {n}"
        raw = r[col["height_m"]].strip()
        if not raw:
            raise InputError(path, f"'{name}': missing height", n)
        h = _height_value(raw, name, path, n, "height_m")
        lat = lon = None
        if "lat_deg" in col and r[col["lat_deg"]].strip():
            try:
                lat, lon = float(r[col["lat_deg"]]), float(r[col["lon_deg"]])
            except ValueError:
                raise InputError(path, f"'{name}': lat_deg/lon_deg not numeric", n) from None
        out.append(HeightEntry(name, h, lat, lon, f"{path}:{n}"))
    return out
