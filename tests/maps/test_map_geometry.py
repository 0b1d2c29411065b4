"""Ray blocking and candidate visibility on hand-made prisms (ENU frame of the map)."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.maps.candidates import disc_offsets, visibility
from fgnlos.maps.model import Building, BuildingMap


def _box_map(x0, x1, y0, y1, roof_m):
    ring = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], float)
    return BuildingMap(22.3, 114.17, [Building("box", ring, roof_m, 0.0, "test")])


def test_building_due_east_blocks_east_only():
    # a 40 m roof 10-30 m east of a receiver at 2 m height: azimuth 90 deg (clockwise from north) is east
    m = _box_map(10, 30, -20, 20, 40.0)
    p = np.array([[0.0, 0.0, 2.0]])
    az = np.radians([90, 270, 0, 90, 90])
    el = np.radians([30, 30, 30, 74, 76])  # roof edge seen at atan(38/10) = 75.3 deg
    assert m.blocked(p, az, el).tolist() == [True, False, False, True, False]


def test_inside_and_behind_the_receiver():
    m = _box_map(10, 30, -20, 20, 40.0)
    # from inside the footprint every ray below the roof is blocked
    assert m.blocked(np.array([[20.0, 0.0, 2.0]]), np.radians([0, 180]), np.radians([20, 20])).all()
    # a building behind the receiver (west of it, ray to the east) does not block
    m2 = _box_map(-30, -10, -20, 20, 40.0)
    assert not m2.blocked(np.array([[0.0, 0.0, 2.0]]), np.radians([90.0]), np.radians([20.0]))[0]


def test_visibility_fraction_across_a_shadow_edge():
    # the shadow's northern edge for a ray due east is y = 20: a disc of 10 m centred on it is half blocked
    m = _box_map(20, 60, -100, 20, 200.0)
    off = disc_offsets(10.0, 1.0)
    v = visibility(m, np.array([0.0, 20.0, 2.0]), np.radians([90.0, 270.0]), np.radians([30.0, 30.0]), off)
    assert v.fraction[0] == pytest.approx(0.5, abs=0.05)
    assert v.fraction[1] == 0.0
    # candidates inside the footprint are dropped (a vehicle is not inside a building)
    v2 = visibility(m, np.array([25.0, 0.0, 2.0]), np.radians([0.0]), np.radians([30.0]), off)
    assert np.all(v2.candidates_enu_m[:, 0] < 20.0 + 1e-9)


def test_visibility_equals_the_brute_force_test_in_a_random_city():
    rng = np.random.default_rng(5)
    bs = []
    for i in range(30):
        c = rng.uniform(-60, 60, 2)
        ang = np.sort(rng.uniform(0, 2 * np.pi, 6))
        ring = c + rng.uniform(3, 9) * np.stack([np.cos(ang), np.sin(ang)], 1)
        bs.append(Building(f"b{i}", np.vstack([ring, ring[:1]]), float(rng.uniform(10, 90)), 0.0, "test"))
    m = BuildingMap(22.3, 114.17, bs)
    az = rng.uniform(0, 2 * np.pi, 25)
    el = np.radians(rng.uniform(10, 80, 25))
    v = visibility(m, np.array([0.31, -0.17, 2.0]), az, el, disc_offsets(10.0, 2.0))
    brute = m.blocked(v.candidates_enu_m[:, None, :], az[None, :], el[None, :])
    assert np.array_equal(brute, v.blocked)
    assert 0.05 < v.blocked.mean() < 0.95


def test_single_position_test_equals_the_brute_force_one():
    rng = np.random.default_rng(3)
    bs = []
    for i in range(30):
        c = rng.uniform(-80, 80, 2)
        ang = np.sort(rng.uniform(0, 2 * np.pi, 6))
        ring = c + rng.uniform(3, 9) * np.stack([np.cos(ang), np.sin(ang)], 1)
        bs.append(Building(f"b{i}", np.vstack([ring, ring[:1]]), float(rng.uniform(10, 90)), 0.0, "test"))
    m = BuildingMap(22.3, 114.17, bs)
    az = rng.uniform(0, 2 * np.pi, 400)
    el = np.radians(rng.uniform(5, 85, 400))
    for p in ([0.0, 0.0, 2.0], [10.0, -20.0, 5.0]):
        fast = m.blocked_at(np.array(p), az, el)
        assert np.array_equal(fast, m.blocked(np.array([p]), az, el))
        assert 0.1 < fast.mean() < 0.9
