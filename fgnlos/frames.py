"""Frame conventions shared by every stage (see docs/conventions.md).

* Heading / yaw from an INS: clockwise from north, radians.
* ENU yaw: counter-clockwise from east (math convention), radians.
* Skyplot azimuth: clockwise from north in [0, 2pi); elevation above the
  local horizontal.
* Body / LiDAR frame: x forward, y left, z up.

This module is the one place where heading and ENU yaw are converted; the
sign of that conversion is the most common bug in this field, so everything
else calls these functions.
"""

from __future__ import annotations

import numpy as np

TWO_PI = 2.0 * np.pi


def _wrap_2pi(angle_rad):
    """Angle in [0, 2pi): ``np.mod(-1e-300, 2pi)`` rounds to exactly 2pi, which the half-open range excludes."""
    a = np.mod(angle_rad, TWO_PI)
    return np.where(a >= TWO_PI, 0.0, a)


def heading_to_enu_yaw(heading_rad):
    """Heading (clockwise from north) -> ENU yaw (counter-clockwise from east) [rad]."""
    return np.mod(np.pi / 2.0 - np.asarray(heading_rad, dtype=float) + np.pi, TWO_PI) - np.pi


def enu_yaw_to_heading(yaw_rad):
    """ENU yaw (counter-clockwise from east) -> heading (clockwise from north) in [0, 2pi)."""
    return _wrap_2pi(np.pi / 2.0 - np.asarray(yaw_rad, dtype=float))


def rot_z(angle_rad: float) -> np.ndarray:
    c, s = np.cos(angle_rad), np.sin(angle_rad)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def enu_R_body(heading_rad: float, pitch_rad: float = 0.0, roll_rad: float = 0.0) -> np.ndarray:
    """Rotation mapping body (x forward, y left, z up) vectors into ENU.

    Body x points along the heading. Pitch is positive nose-up, roll positive
    right-side-down (rotation about body x), both small on a car.
    """
    yaw = float(heading_to_enu_yaw(heading_rad))
    cp, sp = np.cos(pitch_rad), np.sin(pitch_rad)
    cr, sr = np.cos(roll_rad), np.sin(roll_rad)
    # Body frame is z-up/y-left, so nose-up pitch is a negative rotation about +y.
    R_pitch = np.array([[cp, 0.0, -sp], [0.0, 1.0, 0.0], [sp, 0.0, cp]])
    R_roll = np.array([[1.0, 0.0, 0.0], [0.0, cr, -sr], [0.0, sr, cr]])
    return rot_z(yaw) @ R_pitch @ R_roll


def enu_to_az_el(enu):
    """ENU direction vectors (...,3) -> (azimuth clockwise from north in [0,2pi), elevation) [rad]."""
    v = np.asarray(enu, dtype=float)
    e, n, u = v[..., 0], v[..., 1], v[..., 2]
    az = _wrap_2pi(np.arctan2(e, n))
    el = np.arctan2(u, np.hypot(e, n))
    return az, el


def az_el_to_enu(az_rad, el_rad):
    """Unit ENU vectors (...,3) from azimuth (clockwise from north) and elevation [rad]."""
    az = np.asarray(az_rad, dtype=float)
    el = np.asarray(el_rad, dtype=float)
    ce = np.cos(el)
    return np.stack([ce * np.sin(az), ce * np.cos(az), np.sin(el)], axis=-1)


def ecef_R_enu(lat_rad: float, lon_rad: float) -> np.ndarray:
    """Rotation whose columns are the E, N, U unit vectors in ECEF."""
    sl, cl = np.sin(lat_rad), np.cos(lat_rad)
    so, co = np.sin(lon_rad), np.cos(lon_rad)
    return np.array([[-so, -sl * co, cl * co], [co, -sl * so, cl * so], [0.0, cl, sl]])
