"""The chain on the real UrbanNav HDL-32E frames."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.lidar.pcd import read_pcd
from fgnlos.lidar.perception import PerceptionParams, perceive


from fgnlos.datasets import LIDAR_FRAMES

from ..conftest import require_shared


@pytest.fixture(scope="module")
def frame2():
    return perceive(read_pcd(require_shared(LIDAR_FRAMES, "2.pcd")).xyz_m, PerceptionParams(), 0.0)


def test_frame2_finds_the_long_facade(frame2):
    res = frame2
    assert res.n_input == 64672
    # Street level: the sensor is ~2.0 m up and the street slopes < 3 deg.
    assert res.ground.plane[2] == pytest.approx(-2.0, abs=0.15) and res.ground.slope_deg < 3.0
    assert 1 <= len(res.surfaces) <= 3
    wall = max(res.surfaces, key=lambda s: s.length_m)
    assert wall.length_m == pytest.approx(36.9, abs=1.5)
    assert wall.normal_distance_m == pytest.approx(6.9, abs=0.3)
    # The facade runs along the sensor y axis on the +x side, normal toward -x.
    assert wall.normal_lidar[0] < -0.99
    assert wall.truncated and wall.height_source == "scan"
    assert 4.0 < wall.height_m < 6.5
    assert wall.extra["tilt_deg"] < 3.0 and wall.rms_m < 0.15
    for s in res.surfaces:  # nothing short, low or leaning is called a building
        assert s.length_m > 13.0 and s.extra["tilt_deg"] < 12.0


def test_frame2_roadside_row_rejected(frame2):
    """The 33 m row of railings and vehicles 2 m beside the sensor is a plane
    but not a building: its top is seen along most of its length."""
    near = [(s, w) for s, w in zip(frame2.segments, frame2.reasons) if s.offset_m < 3.5 and s.length_m > 20]
    assert near and all(not w.startswith("ok") for _, w in near)
    assert max(s.cut_fraction for s, _ in near) < 0.2


def test_pillar_and_car_are_not_buildings(lidar_dir):
    c = read_pcd(lidar_dir / "2_pillar_car.pcd")
    res = perceive(c.xyz_m, PerceptionParams(), 0.0)
    assert res.clusters.k >= 2  # both objects are segmented ...
    assert len(res.surfaces) == 0 and res.facades.n == 0  # ... and neither is a building
    # The same objects inside the full scan are not buildings either.
    full = read_pcd(lidar_dir / "2.pcd")
    res_full = perceive(full.xyz_m, PerceptionParams(), 0.0)
    lo, hi = c.xyz_m.min(0)[:2], c.xyz_m.max(0)[:2]
    for s in res_full.surfaces:
        mid = 0.5 * (np.array(s.e_lidar_m[:2]) + np.array(s.f_lidar_m[:2]))
        assert not ((mid > lo - 1).all() and (mid < hi + 1).all())
