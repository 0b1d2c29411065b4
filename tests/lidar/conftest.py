"""Synthetic HDL-32E scenes shared by the LiDAR tests (made once per session)."""

from __future__ import annotations

import numpy as np
import pytest

from .synthetic import Box, scan, wall

SENSOR_H = 2.0  # sensor above the street [m]


@pytest.fixture(scope="session")
def canyon():
    """Straight canyon along the sensor x axis: a 30 m building on the left
    (facade y=+8) and a 20 m one on the right (facade y=-10), both x -25..25."""
    boxes = [wall(-25, 8, 25, 8, 30.0), wall(-25, -10, 25, -10, 20.0)]
    return scan(boxes, SENSOR_H, seed=1)


@pytest.fixture(scope="session")
def corner():
    """Concave corner: facade y=+8 (x -30..20) meets facade x=+20 (y -15..8)."""
    boxes = [wall(-30, 8, 20, 8, 18.0), wall(20, -15, 20, 8, 30.0)]
    return scan(boxes, SENSOR_H, seed=2)


@pytest.fixture(scope="session")
def bus_scene():
    """Facade y=-10 (x -40..40, 25 m tall) behind a 12 x 2.5 x 4.4 m double-decker
    bus at y=-6, and a car on the other side."""
    boxes = [wall(-40, -10, 40, -10, 25.0), Box(0.0, -6.0, -SENSOR_H, 12.0, 2.5, 4.4),
             Box(8.0, 4.0, -SENSOR_H, 4.5, 1.8, 1.5)]
    return scan(boxes, SENSOR_H, seed=3)


def enu_truth(p_body, heading_deg, lever=(0.0, 0.0, 0.0)):
    """Independent body -> ENU: x forward along the heading (clockwise from north), y left."""
    h = np.radians(heading_deg)
    p = np.asarray(p_body, float) - np.asarray(lever, float)
    east = p[..., 0] * np.sin(h) - p[..., 1] * np.cos(h)
    north = p[..., 0] * np.cos(h) + p[..., 1] * np.sin(h)
    return np.stack([east, north, p[..., 2]], axis=-1)


def az_el_deg(enu):
    enu = np.asarray(enu, float)
    az = np.degrees(np.arctan2(enu[..., 0], enu[..., 1])) % 360.0
    el = np.degrees(np.arctan2(enu[..., 2], np.hypot(enu[..., 0], enu[..., 1])))
    return az, el
