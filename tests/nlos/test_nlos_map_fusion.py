"""A wall seen in several frames is one merged facade whose pose averages the frames' yaw errors."""

import numpy as np
from nlos_scenes import walls

from fgnlos.lidar.types import Facades
from fgnlos.nlos.facade_map import FacadeMap, FacadeMapParams


def turned(fac: Facades, yaw_deg: float) -> Facades:
    """The frame as perceived with a heading error: every point turned about the antenna (up axis)."""
    a = np.radians(yaw_deg)
    R = np.array([[np.cos(a), -np.sin(a), 0.0], [np.sin(a), np.cos(a), 0.0], [0.0, 0.0, 1.0]])
    return Facades(fac.e_enu_m @ R.T, fac.f_enu_m @ R.T, fac.bottom_z_m, fac.normal_enu @ R.T, fac.normal_distance_m,
                   fac.alpha_m, fac.truncated, fac.ids)


def yaw_error_deg(fac: Facades, i: int = 0) -> float:
    n = fac.normal_enu[i, :2]
    return float(np.degrees(np.arctan2(-n[1], -n[0])))  # the true normal (-1, 0) turned by the yaw error


def test_two_noisy_views_of_a_wall_fuse_into_one_facade_with_a_smaller_yaw_error():
    wall = walls(((12, -20), (12, 30), 40.0))
    m = FacadeMap(FacadeMapParams(fuse_seen=True))
    first = m.update(0.0, np.zeros(2), turned(wall, 2.0))
    assert abs(yaw_error_deg(first) - 2.0) < 1e-9
    second = turned(wall, -1.5)
    out = m.update(0.5, np.zeros(2), second)
    assert out.n == 1  # one facade, not a copy per frame
    fused = abs(yaw_error_deg(out))
    assert fused < 1.5 and fused < 2.0
    assert abs(fused - 0.25) < 0.05  # the mean of +2 and -1.5 deg
    # the frame's own pose when fusion is off
    off = FacadeMap(FacadeMapParams(fuse_seen=False))
    off.update(0.0, np.zeros(2), turned(wall, 2.0))
    assert abs(yaw_error_deg(off.update(0.5, np.zeros(2), second)) + 1.5) < 1e-9
    # a third view far from the others in time and along the drive still fuses (ids stay the frame's)
    out3 = m.update(1.0, np.array([0.0, 5.0]), turned(walls(((12, -25), (12, 25), 40.0)), 0.5))
    assert out3.n == 1 and out3.ids[0] == 0
    assert abs(yaw_error_deg(out3)) < 0.5
