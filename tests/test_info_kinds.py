"""``fgnlos info`` on the non-RINEX inputs: ROS bag, PCD, building maps, smartLoc text."""

from __future__ import annotations

import json

from fgnlos.cli import main
from fgnlos.lidar.pcd import write_pcd
from tests.io.bagmaker import straight_drive, write_bag


def _json(capsys, *paths):
    rc = main(["info", "--json", *map(str, paths)])
    cap = capsys.readouterr()
    return rc, [json.loads(ln) for ln in cap.out.splitlines()], cap.err.strip().splitlines()


def test_bag_pcd_maps_and_smartloc(tmp_path, capsys):
    d = straight_drive(n_s=20, imu_hz=100.0, n_scans=5)
    bag = write_bag(tmp_path / "drive.bag", d)
    pcd = tmp_path / "frame.pcd"
    write_pcd(pcd, [[1.0, 2.0, 3.0], [4.0, 5.0, 6.0], [0.0, 0.0, 0.0]], [10.0, 20.0, 30.0], data="binary_compressed")
    kml = tmp_path / "city.kml"
    kml.write_text('<?xml version="1.0"?><kml xmlns="http://www.opengis.net/kml/2.2"><Document>'
                   + "".join(f"<Placemark><name>b{k}</name><LineString><coordinates>114.1,22.3,30 114.2,22.3,30</coordinates></LineString></Placemark>"
                             for k in range(3))
                   + "<Placemark><name>pin</name><Point><coordinates>114.1,22.3,0</coordinates></Point></Placemark></Document></kml>")
    geo = tmp_path / "city.geojson"
    poly = {"type": "Polygon", "coordinates": [[[114.1, 22.3], [114.2, 22.3], [114.2, 22.4], [114.1, 22.3]]]}
    geo.write_text(json.dumps({"type": "FeatureCollection", "features": [
        {"type": "Feature", "geometry": poly, "properties": {"height_m": 30}},
        {"type": "Feature", "geometry": poly, "properties": {}}]}))
    sl = tmp_path / "x_Input.txt"
    sl.write_text("pseudorange3 1.0 2.2e7 4 1e7 2e7 3e7 42 4 40 40\npseudorange3 2.0 2.2e7 4 1e7 2e7 3e7 5 1 40 40\n"
                  "odom3 1.0 5 0 0 0 0 0 1 1 1 1 1 1\n")
    rc, objs, errs = _json(capsys, bag, pcd, kml, geo, sl)
    assert rc == 0 and errs == []
    b, p, k, g, s = objs
    assert b["kind"] == "bag" and b["n_messages"] == sum(t["messages"] for t in b["topics"].values())
    assert b["topics"]["/imu/data"]["messages"] == 1900 and b["topics"]["/velodyne_points"]["messages"] == 5
    assert b["topics"]["/novatel_data/inspvax"]["type"] == "novatel_msgs/msg/INSPVAX"
    assert p["kind"] == "pcd" and p["points"] == 3 and p["fields"] == ["x", "y", "z", "intensity"]
    assert k["kind"] == "map" and k["buildings"] == 3 and k["placemarks"] == 4
    assert g["buildings"] == 2 and any("without 'height_m'" in w for w in g["warnings"])
    assert s["kind"] == "smartloc" and s["satellites"] == ["G05", "R10"] and s["n_epochs"] == 2 and s["n_odometry"] == 1


def test_a_broken_file_among_good_ones(tmp_path, capsys):
    pcd = tmp_path / "ok.pcd"
    write_pcd(pcd, [[1.0, 2.0, 3.0]], data="ascii")
    bad = tmp_path / "bad.kml"
    bad.write_text("<kml><Document><Placemark>")
    rc, objs, errs = _json(capsys, bad, pcd)
    assert rc == 2 and [o["path"] for o in objs] == [str(pcd)]
    assert len(errs) == 1 and errs[0].startswith(f"fgnlos: error: {bad}: malformed KML")
