"""Recovered walls and top edges on synthetic HDL-32E scans with known truth."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.lidar.heights import FootprintHeightList, PointHeightList
from fgnlos.lidar.perception import PerceptionParams, detect_facades, perceive
from fgnlos.lidar.transform import SensorPose

from .conftest import SENSOR_H, az_el_deg, enu_truth

RX_LLH = (22.2975, 114.1722, 5.0)  # Tsim Sha Tsui


def _by_plane(surfaces, normal_xy, offset_m):
    """The surface whose plane n.x = -offset matches (normal toward the sensor)."""
    best = None
    for s in surfaces:
        n = np.array(s.normal_lidar[:2])
        off = -np.dot(n, s.e_lidar_m[:2])
        if np.dot(n, normal_xy) > 0.9 and abs(off - offset_m) < 1.0:
            best = s
    assert best is not None, f"no surface with normal {normal_xy} at {offset_m} m"
    return best


def _plane_errors(s, normal_xy, offset_m):
    n = np.array(s.normal_lidar[:2])
    ang = np.degrees(np.arccos(np.clip(np.dot(n, normal_xy), -1, 1)))
    # Distance of both ends from the true plane.
    d = [abs(np.dot(normal_xy, np.array(p[:2])) + offset_m) for p in (s.e_lidar_m, s.f_lidar_m)]
    return ang, max(d)


def test_canyon_walls_planes_and_scanned_heights(canyon):
    fac, surf, _ = detect_facades(canyon, PerceptionParams(), 0.0)
    assert fac.n == 2 and len(surf) == 2
    left = _by_plane(surf, np.array([0.0, -1.0]), 8.0)
    right = _by_plane(surf, np.array([0.0, 1.0]), 10.0)
    for s, n, off in ((left, [0, -1.0], 8.0), (right, [0, 1.0], 10.0)):
        ang, dist = _plane_errors(s, np.array(n), off)
        assert ang < 1.0 and dist < 0.2
        assert s.length_m == pytest.approx(50.0, abs=0.6)
        # No height list: the scan's own height, cut by the top beam.
        assert s.truncated and s.height_source == "scan"
        assert s.normal_distance_m == pytest.approx(off, abs=0.2)
    # E is the left end seen from the sensor: for the right-hand facade (y=-10)
    # that is +x.
    assert right.e_lidar_m[0] == pytest.approx(25.0, abs=0.3)
    assert right.f_lidar_m[0] == pytest.approx(-25.0, abs=0.3)
    assert right.e_lidar_m[2] == right.f_lidar_m[2]


def test_wall_due_east_of_north_heading_vehicle_is_at_azimuth_90(canyon):
    fac, surf, _ = detect_facades(canyon, PerceptionParams(), heading_rad=0.0)
    i = int(np.argmax(fac.normal_distance_m))  # the 10 m facade on the right
    mid = 0.5 * (fac.e_enu_m[i] + fac.f_enu_m[i])
    az, _ = az_el_deg(mid)
    assert az == pytest.approx(90.0, abs=0.5)
    # Its normal points from the facade back to the antenna: west.
    np.testing.assert_allclose(fac.normal_enu[i], [-1.0, 0.0, 0.0], atol=0.02)
    assert fac.normal_distance_m[i] == pytest.approx(10.0, abs=0.2)
    # Same scan with the vehicle heading east: the facade is due south.
    fac2, _, _ = detect_facades(canyon, PerceptionParams(), heading_rad=np.pi / 2)
    i2 = int(np.argmax(fac2.normal_distance_m))
    az2, _ = az_el_deg(0.5 * (fac2.e_enu_m[i2] + fac2.f_enu_m[i2]))
    assert az2 == pytest.approx(180.0, abs=0.5)


def _height_lists():
    """A CSV-style point list and a footprint list for the two canyon buildings."""
    import pymap3d

    def geo(e, n):
        lat, lon, _ = pymap3d.enu2geodetic(np.asarray(e, float), np.asarray(n, float), 0.0, *RX_LLH)
        return np.asarray(lat), np.asarray(lon)

    # Heading north: left facade y=+8 is 8 m west, right facade y=-10 is 10 m east.
    lat, lon = geo([-13.0, 15.0], [0.0, 0.0])
    points = PointHeightList(lat, lon, [30.0, 20.0])
    rings = []
    for e0, e1 in ((-18.0, -8.0), (10.0, 20.0)):
        la, lo = geo([e0, e1, e1, e0, e0], [-25.0, -25.0, 25.0, 25.0, -25.0])
        rings.append([np.c_[lo, la]])
    return points, FootprintHeightList(rings, [30.0, 20.0])


@pytest.mark.parametrize("heading_deg,lever", [(0.0, (0, 0, 0)), (0.0, (0.4, -0.3, 0.25)), (37.0, (0.4, -0.3, 0.25))])
def test_top_edge_az_el_with_height_list(canyon, heading_deg, lever):
    """E/F azimuth and elevation within 0.5 deg of truth for a known yaw and height.

    The height lists are laid out for a north heading; with another heading
    the list is rotated with the scan (the buildings stay in the vehicle frame).
    """
    import pymap3d

    points, footprints = _height_lists()
    if heading_deg != 0.0:
        # Rebuild the point list around the rotated building centres.
        h = np.radians(heading_deg)
        ctr_body = np.array([[0.0, 13.0, 0.0], [0.0, -15.0, 0.0]])
        enu = enu_truth(ctr_body, heading_deg, lever)
        lat, lon, _ = pymap3d.enu2geodetic(enu[:, 0], enu[:, 1], 0.0, *RX_LLH)
        points = PointHeightList(lat, lon, [30.0, 20.0])
        footprints = None
        del h
    pose = SensorPose(np.radians(heading_deg), body_p_antenna_m=np.array(lever, float))
    truth = {8.0: (30.0, [-25.0, 8.0], [25.0, 8.0]), 10.0: (20.0, [25.0, -10.0], [-25.0, -10.0])}
    for hl in (points, footprints):
        if hl is None:
            continue
        res = perceive(canyon, PerceptionParams(), pose=pose, height_list=hl, receiver_llh=RX_LLH)
        assert len(res.surfaces) == 2
        for s in res.surfaces:
            off = round(abs(np.dot(s.normal_lidar[:2], s.e_lidar_m[:2])))
            H, e_xy, f_xy = truth[float(off)]
            assert s.height_source == hl.source and not s.truncated
            assert s.height_m == pytest.approx(H, abs=0.1)
            for got_az, got_el, xy in ((s.e_az_deg, s.e_el_deg, e_xy), (s.f_az_deg, s.f_el_deg, f_xy)):
                az, el = az_el_deg(enu_truth([xy[0], xy[1], H - SENSOR_H], heading_deg, lever))
                assert abs((got_az - az + 180) % 360 - 180) < 0.5
                assert got_el == pytest.approx(el, abs=0.5)
        # The Facades container carries the same corners.
        e_az, e_el, _, _ = res.facades.top_edge_az_el()
        np.testing.assert_allclose(np.degrees(e_el), [s.e_el_deg for s in res.surfaces], atol=1e-6)


def test_corner_two_walls(corner):
    _, surf, _ = detect_facades(corner, PerceptionParams(), 0.0)
    assert len(surf) == 2
    a = _by_plane(surf, np.array([0.0, -1.0]), 8.0)
    b = _by_plane(surf, np.array([-1.0, 0.0]), 20.0)
    for s, n, off in ((a, [0.0, -1.0], 8.0), (b, [-1.0, 0.0], 20.0)):
        ang, dist = _plane_errors(s, np.array(n), off)
        assert ang < 1.0 and dist < 0.2
    # Both meet at the corner (20, 8); their far ends are the buildings' ends.
    assert a.length_m == pytest.approx(50.0, abs=0.5)
    assert b.length_m == pytest.approx(23.0, abs=0.5)
    ends_a = sorted([a.e_lidar_m[0], a.f_lidar_m[0]])
    assert ends_a == pytest.approx([-30.0, 20.0], abs=0.3)
    ends_b = sorted([b.e_lidar_m[1], b.f_lidar_m[1]])
    assert ends_b == pytest.approx([-15.0, 8.0], abs=0.3)


def test_wall_behind_bus_found_and_bus_rejected(bus_scene):
    res = perceive(bus_scene, PerceptionParams(), 0.0)
    assert len(res.surfaces) >= 1
    for s in res.surfaces:  # every surface is the facade, none the bus (4.75 m) or the car
        ang, dist = _plane_errors(s, np.array([0.0, 1.0]), 10.0)
        assert ang < 1.0 and dist < 0.2
    # The bus side was seen as a plane and rejected (12 m < len_thres_truncated_m).
    bus = [(sg, why) for sg, why in zip(res.segments, res.reasons) if abs(sg.offset_m - 4.75) < 0.3]
    assert bus and all(not why.startswith("ok") for _, why in bus)
    assert max(sg.length_m for sg, _ in bus) == pytest.approx(12.0, abs=0.5)
    # The bus's shadow splits the facade: the visible pieces end where the
    # rays over the bus's ends meet the wall (x = +-6 * 10 / 4.75 = +-12.6 m).
    inner = sorted(min(abs(s.e_lidar_m[0]), abs(s.f_lidar_m[0])) for s in res.surfaces)
    assert inner[0] == pytest.approx(12.63, abs=0.3)


def test_attitude_and_extrinsic_go_through_enu_R_body(canyon):
    """With pitch, roll and an extrinsic, the ENU corners are enu_R_body @ body_T_lidar @ E_lidar."""
    from fgnlos.frames import enu_R_body

    T = np.eye(4)
    T[:3, :3] = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]]  # UrbanNav-like 90 deg mount
    T[2, 3] = -0.28
    pose = SensorPose(np.radians(200.0), np.radians(2.0), np.radians(-1.5), T, np.array([0.1, 0.2, 0.3]))
    res = perceive(canyon, PerceptionParams(), pose=pose)
    R = enu_R_body(np.radians(200.0), np.radians(2.0), np.radians(-1.5))
    e_l = np.array([s.e_lidar_m for s in res.surfaces])
    want = (e_l @ T[:3, :3].T + T[:3, 3] - [0.1, 0.2, 0.3]) @ R.T
    np.testing.assert_allclose(res.facades.e_enu_m, want, atol=2e-4)  # records round to 0.1 mm
    np.testing.assert_allclose(pose.antenna_in_lidar(), np.linalg.solve(T[:3, :3], [0.1, 0.2, 0.3 + 0.28]), atol=1e-12)


def test_facades_carry_their_uncertainty(canyon):
    """A top taken from the height list is known to the list's sigma, a top cut by the top beam
    to the beam gap (decimetres); ends to end_sigma_m, widened by the heading's error."""
    points, _ = _height_lists()
    p = PerceptionParams()
    listed = perceive(canyon, p, pose=SensorPose(0.0), height_list=points, receiver_llh=RX_LLH).facades
    np.testing.assert_allclose(listed.top_sigma_m, p.top_sigma_list_m)
    scanned, _, _ = detect_facades(canyon, p, 0.0)
    assert scanned.has_sigma and np.all(scanned.top_sigma_m < 0.2) and np.all(scanned.top_sigma_m > 0.01)
    # walls 8 and 10 m off, tops ~5 m above the sensor: the next beam up, 1.333 deg higher at the
    # midpoint, is r (tan(el + 1.333 deg) - tan(el)) above the top; uniform -> / sqrt(12)
    r = np.linalg.norm(0.5 * (scanned.e_enu_m[:, :2] + scanned.f_enu_m[:, :2]), axis=1)
    el = np.arctan2(scanned.e_enu_m[:, 2], r)
    expect = r * (np.tan(el + np.radians(1.333)) - np.tan(el)) / np.sqrt(12)
    np.testing.assert_allclose(scanned.top_sigma_m, expect, rtol=0.1)  # sensor frame vs antenna (0.3 m lever)
    np.testing.assert_allclose(scanned.end_sigma_m, p.end_sigma_m)
    from dataclasses import replace

    yawed, _, _ = detect_facades(canyon, replace(p, yaw_sigma_deg=1.0), 0.0)
    r_e = np.linalg.norm(yawed.e_enu_m[:, :2], axis=1)
    np.testing.assert_allclose(yawed.end_sigma_m[:, 0], np.hypot(p.end_sigma_m, r_e * np.radians(1.0)))
