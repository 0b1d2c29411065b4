"""A podium with a tower set back on it, on synthetic HDL-32E scans: the far frame sees the
podium's top and the tower face over it; the facade map gives the near, list-completed podium
wall that top and puts the listed height on an edge at the measured setback."""

from __future__ import annotations

import numpy as np
import pymap3d
import pytest

from fgnlos.lidar.heights import PointHeightList
from fgnlos.lidar.perception import PerceptionParams, far_tops, perceive
from fgnlos.lidar.transform import SensorPose
from fgnlos.nlos.facade_map import SETBACK_ID_OFFSET, FacadeMap, FacadeMapParams

from .conftest import SENSOR_H
from .synthetic import Box, scan

RX_LLH = (22.2975, 114.1722, 5.0)
PODIUM_TOP, TOWER_TOP, SETBACK, FACE_Y = 12.0, 80.0, 4.0, 9.0  # above the street; facade at y = +9 m
X0, X1, DEPTH = 0.0, 40.0, 24.0  # the building's extent along the street and its depth (sensor x at drive start)
DRIVE_M = 70.0  # the near frame is 70 m farther along


def _boxes(shift_x: float):
    """Podium (street line to DEPTH) and tower (SETBACK to DEPTH), x in the frame of a sensor at shift_x."""
    cx = 0.5 * (X0 + X1) - shift_x
    pod = Box(cx, FACE_Y + DEPTH / 2, -SENSOR_H, X1 - X0, DEPTH, PODIUM_TOP)
    tw = Box(cx, FACE_Y + SETBACK + (DEPTH - SETBACK) / 2, -SENSOR_H + PODIUM_TOP, X1 - X0, DEPTH - SETBACK,
             TOWER_TOP - PODIUM_TOP)
    # across the street and farther along, a plain 90 m building: the top beam cuts it everywhere,
    # out to where its slant range passes the sensor's 100 m
    plain = Box(37.5 - shift_x, -FACE_Y - 10.0, -SENSOR_H, 45.0, 20.0, 90.0)
    return [pod, tw, plain]


@pytest.fixture(scope="module")
def frames():
    far_x, near_x = -65.0, -65.0 + DRIVE_M  # sensor positions along the street (x)
    return {"far": scan(_boxes(far_x), SENSOR_H, seed=5), "near": scan(_boxes(near_x), SENSOR_H, seed=6),
            "far_x": far_x, "near_x": near_x}


def _heights(near_x: float) -> PointHeightList:
    """The list: one point per box at its footprint centre, roof heights (the tower's 80 m)."""
    pts = [(0.5 * (X0 + X1) - near_x, FACE_Y + DEPTH / 2, PODIUM_TOP),
           (0.5 * (X0 + X1) - near_x, FACE_Y + SETBACK + (DEPTH - SETBACK) / 2, TOWER_TOP)]
    lat, lon, h = [], [], []
    for x, y, hh in pts:  # heading 0: sensor x = north, y = west
        la, lo, _ = pymap3d.enu2geodetic(-y, x, 0.0, *RX_LLH)
        lat.append(la), lon.append(lo), h.append(hh)
    return PointHeightList(lat, lon, h)


def test_far_frame_sees_the_podium_top_and_the_tower_face(frames):
    t = far_tops(frames["far"], SensorPose(0.0), PerceptionParams())
    assert perceive(frames["far"], PerceptionParams(), pose=SensorPose(0.0)).facades.far_tops_enu_m is None  # off by default
    east = t[:, 0]
    on_podium = (np.abs(east + FACE_Y) < 0.5) & (t[:, 3] > 0.5)
    # ENU up is relative to the sensor (the antenna here): the podium top is PODIUM_TOP - SENSOR_H
    assert on_podium.sum() >= 3
    assert abs(t[on_podium, 2].max() - (PODIUM_TOP - SENSOR_H)) < 0.5
    north = t[:, 1]  # heading 0: along the street
    inside = (north > X0 - frames["far_x"] + 1.0) & (north < X1 - frames["far_x"] - 1.0)
    tower = (np.abs(east + FACE_Y + SETBACK) < 0.5) & inside  # the end faces at X0, X1 excluded
    assert tower.sum() >= 3 and t[tower, 2].min() > PODIUM_TOP - SENSOR_H
    # the plain building's top is never seen: the top beam cuts it; where that beam's return is
    # beyond the 100 m range its column is dropped, not taken as seen from the beams below
    tall = np.abs(east - FACE_Y) < 0.5
    assert tall.sum() >= 10 and not t[tall, 3].any()
    assert np.hypot(t[tall, 0], t[tall, 1]).max() > 90.0


def test_map_gives_the_podium_its_top_and_the_tower_edge_its_setback(frames):
    p = PerceptionParams(far_tops=True)
    far = perceive(frames["far"], p, pose=SensorPose(0.0)).facades
    near = perceive(frames["near"], p, pose=SensorPose(0.0), height_list=_heights(frames["near_x"]),
                    receiver_llh=RX_LLH).facades
    wall = int(np.argmin(np.abs(near.normal_distance_m - FACE_Y)))
    # the near wall is cut by the top beam: the list raised it to the tower's roof
    assert abs(near.e_enu_m[wall, 2] - (TOWER_TOP - SENSOR_H)) < 0.5 and np.isfinite(near.list_depth_m[wall])
    m = FacadeMap(FacadeMapParams(podium_tops=True))
    m.update(0.0, np.zeros(2), far)
    out = m.update(7.0, np.array([0.0, DRIVE_M]), near)
    pod = int(np.flatnonzero(np.asarray(out.ids) == near.ids[wall])[0])
    assert abs(out.e_enu_m[pod, 2] - (PODIUM_TOP - SENSOR_H)) < 0.6
    assert abs(out.f_enu_m[pod, 2] - (PODIUM_TOP - SENSOR_H)) < 0.6
    edge = np.flatnonzero(np.asarray(out.ids) == SETBACK_ID_OFFSET + near.ids[wall])
    assert len(edge) == 1
    j = int(edge[0])
    assert abs(out.normal_distance_m[j] - (FACE_Y + SETBACK)) < 0.7  # the measured setback
    assert abs(out.e_enu_m[j, 2] - (TOWER_TOP - SENSOR_H)) < 0.5
    assert abs(out.bottom_z_m[j] - (PODIUM_TOP - SENSOR_H)) < 0.6
    # without the far frame nothing tells the podium from a wall: the paper's list top stays
    m2 = FacadeMap(FacadeMapParams(podium_tops=True))
    out2 = m2.update(7.0, np.array([0.0, DRIVE_M]), near)
    assert out2.n == near.n and abs(out2.e_enu_m[wall, 2] - (TOWER_TOP - SENSOR_H)) < 0.5
    # the default keeps the paper's rule: the list top on the wall, no set-back edge
    out3 = FacadeMap(FacadeMapParams())
    out3.update(0.0, np.zeros(2), far)
    out3 = out3.update(7.0, np.array([0.0, DRIVE_M]), near)
    assert not np.any(np.asarray(out3.ids) >= SETBACK_ID_OFFSET)
