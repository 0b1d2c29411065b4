"""Building-map readers, datums and bad input (small files written by the tests)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fgnlos.errors import ConfigError, InputError
from fgnlos.maps import load_building_map
from fgnlos.maps.geoid import undulation_m

# a 20 m x 20 m square block near TST (lon, lat), about 0.0002 deg = 20 m
LON0, LAT0 = 114.1780, 22.3000
SQ = [(LON0, LAT0), (LON0 + 0.0002, LAT0), (LON0 + 0.0002, LAT0 + 0.00018), (LON0, LAT0 + 0.00018)]


def _kml(tmp_path, body: str, name="m.kml"):
    p = tmp_path / name
    p.write_text(f'<?xml version="1.0"?>\n<kml xmlns="http://www.opengis.net/kml/2.2"><Document>\n{body}\n</Document></kml>\n')
    return p


def _ls(name, pts, alt, mode="absolute", geom="LineString"):
    coords = " ".join(f"{lo},{la},{alt}" for lo, la in pts)
    if geom == "Polygon":
        return (f"<Placemark><name>{name}</name><Polygon><extrude>1</extrude><altitudeMode>{mode}</altitudeMode>"
                f"<outerBoundaryIs><LinearRing><coordinates>{coords}</coordinates></LinearRing></outerBoundaryIs></Polygon></Placemark>")
    return f"<Placemark><name>{name}</name><LineString><extrude>1</extrude><altitudeMode>{mode}</altitudeMode><coordinates>{coords}</coordinates></LineString></Placemark>"


def test_geoid_hong_kong_and_equator():
    # EGM2008 (tide-free): about -2.2 m at TST, +17.2 m at (0, 0) (published 17.16 m mean-tide)
    n = undulation_m([22.30, 0.0], [114.178, 0.0])
    assert n[0] == pytest.approx(-2.23, abs=0.05)
    assert n[1] == pytest.approx(17.2, abs=0.15)


def test_kml_absolute_msl_to_ellipsoid_and_unclosed_warning(tmp_path):
    closed = SQ + [SQ[0]]
    p = _kml(tmp_path, _ls("a", closed, 50.0) + _ls("b7a", SQ, 30.0))  # b7a not closed
    warnings = []
    m = load_building_map(p, "msl", None, warnings)
    assert [b.name for b in m.buildings] == ["a", "b7a"]
    n = undulation_m(LAT0 + 0.00009, LON0 + 0.0001)[0]
    assert m.buildings[0].roof_h_m == pytest.approx(50.0 + n, abs=0.01)
    assert len(warnings) == 1 and "'b7a'" in warnings[0] and "not closed" in warnings[0]
    assert np.array_equal(m.buildings[1].ring_enu_m[0], m.buildings[1].ring_enu_m[-1])
    # declared ellipsoidal: no geoid applied
    m2 = load_building_map(p, "ellipsoid", None)
    assert m2.buildings[0].roof_h_m == pytest.approx(50.0, abs=1e-9)


def test_kml_relative_clamp_multigeometry(tmp_path):
    closed = SQ + [SQ[0]]
    shifted = [(lo + 0.001, la) for lo, la in closed]
    multi = ("<Placemark><name>mg</name><MultiGeometry>"
             + _ls("x", closed, 20.0, "relativeToGround", "Polygon").split("<Placemark><name>x</name>")[1].replace("</Placemark>", "")
             + _ls("y", shifted, 40.0, "relativeToGround").split("<Placemark><name>y</name>")[1].replace("</Placemark>", "")
             + "</MultiGeometry></Placemark>")
    clamp = ('<Placemark><name>c</name><ExtendedData><Data name="height_m"><value>12</value></Data></ExtendedData>'
             + _ls("c", [(lo, la + 0.001) for lo, la in closed], 0, "clampToGround").split("<Placemark><name>c</name>")[1])
    p = _kml(tmp_path, multi + clamp)
    with pytest.raises(ConfigError, match="map.ground_height_m"):
        load_building_map(p, "msl", None)
    m = load_building_map(p, "ellipsoid", 5.0)
    assert [b.name for b in m.buildings] == ["mg#1", "mg#2", "c"]
    assert [round(b.roof_h_m, 6) for b in m.buildings] == [25.0, 45.0, 17.0]


def test_kml_bad_input_one_line(tmp_path):
    p = _kml(tmp_path, "<Placemark><name>nocoord</name><LineString><extrude>1</extrude><altitudeMode>absolute</altitudeMode><coordinates> </coordinates></LineString></Placemark>")
    with pytest.raises(InputError, match=r"m.kml:\d+: placemark 'nocoord' has no coordinates"):
        load_building_map(p)
    p = _kml(tmp_path, _ls("neg", SQ + [SQ[0]], -4.0), "neg.kml")
    with pytest.raises(InputError, match="'neg': height -4 m is negative"):
        load_building_map(p)
    p = _kml(tmp_path, _ls("clamp", SQ + [SQ[0]], 0, "clampToGround"), "clamp.kml")
    with pytest.raises(InputError, match="'clamp': missing height"):
        load_building_map(p, "msl", 5.0)
    for err in (InputError,):
        with pytest.raises(err) as e:
            load_building_map(p, "msl", 5.0)
        assert "\n" not in str(e.value)


def test_geojson_heights_and_csv_list(tmp_path):
    ring = [list(v) for v in SQ + [SQ[0]]]
    feats = [
        {"type": "Feature", "properties": {"name": "h", "height_m": 30}, "geometry": {"type": "Polygon", "coordinates": [ring]}},
        {"type": "Feature", "properties": {"name": "osm", "height": "35 m"}, "geometry": {"type": "Polygon", "coordinates": [[[lo + 0.001, la] for lo, la in ring]]}},
        {"type": "Feature", "properties": {"name": "lv", "building:levels": "10"}, "geometry": {"type": "Polygon", "coordinates": [[[lo, la + 0.001] for lo, la in ring]]}},
        {"type": "Feature", "properties": {"name": "none"}, "geometry": {"type": "Polygon", "coordinates": [[[lo + 0.001, la + 0.001] for lo, la in ring]]}},
    ]
    g = tmp_path / "b.geojson"
    g.write_text(json.dumps({"type": "FeatureCollection", "features": feats}))
    with pytest.raises(InputError, match="'none': missing height"):
        load_building_map(g, "ellipsoid", 2.0)
    c = tmp_path / "h.csv"
    c.write_text(f"name,height_m,lat_deg,lon_deg\nnone,22,,\nbypos,44,{LAT0 + 0.00009},{LON0 + 0.0001}\n")
    m = load_building_map(f"{g},{c}", "ellipsoid", 2.0)
    assert {b.name: round(b.roof_h_m, 6) for b in m.buildings} == {"h": 46.0, "osm": 37.0, "lv": 32.0, "none": 24.0}
    c.write_text("name,height_m\nnone,\n")
    with pytest.raises(InputError, match=r"h.csv:2: 'none': missing height"):
        load_building_map(f"{g},{c}", "ellipsoid", 2.0)
