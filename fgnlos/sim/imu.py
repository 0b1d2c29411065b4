"""Simulated IMU (specific force, angular rate) along a simulated drive's trajectory.

The body (IMU) frame is x forward, y left, z up, yawed along the path
heading (the simulated streets are flat: no pitch or roll). The antenna
sits at ``imu_T_antenna[:3, 3]`` in the body frame, so the IMU moves on
``p_imu = p_antenna - R(yaw) l``.

Derivation (hand-written because the trajectory is a table, not a model):
the antenna ENU positions and the unwrapped ENU yaw on the trajectory's
fine grid (0.05 s) are interpolated by cubic splines (scipy), which pass
exactly through the grid, hence through every GNSS epoch's truth. Then, in
the origin ENU frame (the navigation frame of fgnlos.ins),

    a_imu = P'' - (Y'' Rz'(Y) + Y'^2 Rz''(Y)) l
    f_n   = a_imu + 2 w_ie x v_imu - g_n(p_imu)       (specific force)
    w_b   = R^T w_ie + (0, 0, Y')                      (angular rate)

with ``w_ie`` the Earth rate in the frame (``earth_rotation``) and ``g_n``
WGS-84 normal gravity (centrifugal term included) along the local vertical
at ``p_imu`` -- which tilts by distance / 6371 km against the origin's
vertical -- or, with ``flat_gravity``, the origin's gravity everywhere.
Sample ``i`` is the value at the middle of ``[t_i, t_i + dt)`` (2nd-order
accurate for GTSAM's sample-and-hold integration). Noise per axis: white
``density*sqrt(rate)``, bias random walk ``rw*sqrt(dt)`` per step, and an
initial bias drawn from ``ImuNoise.*_bias_init_*``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pymap3d

from fgnlos.frames import ecef_R_enu, enu_R_body, heading_to_enu_yaw
from fgnlos.ins.imu import ImuData, ImuNoise, earth_rate_enu, normal_gravity_mps2


@dataclass
class ImuTruth:
    """What the simulated IMU really did (origin ENU frame)."""

    time_s: np.ndarray  # (n,) sample start times [GPS s]
    pos_enu_m: np.ndarray  # (n,3) IMU position at time_s
    vel_enu_mps: np.ndarray  # (n,3)
    yaw_enu_rad: np.ndarray  # (n,) counter-clockwise from east
    accel_bias_mps2: np.ndarray  # (n,3)
    gyro_bias_radps: np.ndarray  # (n,3)


def _rz(y):
    c, s, z, o = np.cos(y), np.sin(y), np.zeros_like(y), np.ones_like(y)
    R = np.stack([np.stack([c, -s, z], -1), np.stack([s, c, z], -1), np.stack([z, z, o], -1)], -2)
    dR = np.stack([np.stack([-s, -c, z], -1), np.stack([c, -s, z], -1), np.stack([z, z, z], -1)], -2)
    return R, dR, -np.concatenate([R[..., :2, :], np.zeros_like(R[..., 2:, :])], -2)


def simulate_imu(trajectory, origin_llh: tuple, imu_T_antenna=None, rate_hz: float = 100.0,
                 noise: ImuNoise | None = ImuNoise(), seed: int = 0, earth_rotation: bool = True,
                 flat_gravity: bool = False, t_end_s: float | None = None) -> tuple[ImuData, ImuTruth]:
    """IMU samples along ``trajectory`` (a :class:`fgnlos.sim.trajectory.Trajectory`).

    ``origin_llh``: (lat_deg, lon_deg, height_m) of the ENU frame the
    trajectory lives in. ``noise=None`` gives perfect data (no noise, no
    bias). Returns (ImuData, ImuTruth); see the module docstring.
    """
    from scipy.interpolate import CubicSpline

    if not 50.0 <= rate_hz <= 1000.0:
        raise ValueError(f"simulate_imu: rate_hz {rate_hz} outside 50..1000 Hz")
    l = np.zeros(3) if imu_T_antenna is None else np.asarray(imu_T_antenna, float)[:3, 3]
    tg = np.asarray(trajectory.t_grid_s, float)
    enu_g, head_g, _ = trajectory.at(tg)
    yaw_g = np.unwrap(heading_to_enu_yaw(head_g))
    P = CubicSpline(tg, enu_g, axis=0)
    Y = CubicSpline(tg, yaw_g)
    dt = 1.0 / rate_hz
    t_end = tg[-1] if t_end_s is None else min(float(t_end_s), tg[-1])
    n = int(np.floor((t_end - tg[0]) * rate_hz + 1e-9))
    t = tg[0] + np.arange(n) * dt
    lat0, lon0, h0 = (float(v) for v in origin_llh)
    w_ie = earth_rate_enu(np.deg2rad(lat0)) if earth_rotation else np.zeros(3)

    def kinematics(tt):
        y, yd, ydd = Y(tt), Y(tt, 1), Y(tt, 2)
        R, dR, ddR = _rz(y)
        pos = P(tt) - R @ l
        vel = P(tt, 1) - yd[:, None] * (dR @ l)
        acc = P(tt, 2) - ydd[:, None] * (dR @ l) - (yd**2)[:, None] * (ddR @ l)
        return y, yd, R, pos, vel, acc

    tm = t + 0.5 * dt
    y, yd, R, pos, vel, acc = kinematics(tm)
    if flat_gravity:
        g_n = np.tile([0.0, 0.0, -float(normal_gravity_mps2(np.deg2rad(lat0), h0))], (n, 1))
    else:
        lat, lon, h = pymap3d.enu2geodetic(pos[:, 0], pos[:, 1], pos[:, 2], lat0, lon0, h0)  # degrees in and out
        lat, lon = np.deg2rad(lat), np.deg2rad(lon)
        up_ecef = np.stack([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], -1)
        up_n = up_ecef @ ecef_R_enu(np.deg2rad(lat0), np.deg2rad(lon0))  # rows: local up in origin ENU
        g_n = -normal_gravity_mps2(lat, h)[:, None] * up_n
    f_n = acc + 2.0 * np.cross(w_ie, vel) - g_n
    accel = np.einsum("nji,nj->ni", R, f_n)  # R^T f
    gyro = np.einsum("nji,j->ni", R, w_ie) + np.stack([np.zeros(n), np.zeros(n), yd], -1)

    ba = np.zeros((n, 3))
    bg = np.zeros((n, 3))
    if noise is not None:
        rng = np.random.default_rng([seed, 21])
        ba = noise.accel_bias_init_mps2 * rng.standard_normal(3) + np.cumsum(
            noise.accel_bias_rw_mps3_rthz * np.sqrt(dt) * rng.standard_normal((n, 3)), 0)
        bg = noise.gyro_bias_init_radps * rng.standard_normal(3) + np.cumsum(
            noise.gyro_bias_rw_radps2_rthz * np.sqrt(dt) * rng.standard_normal((n, 3)), 0)
        accel = accel + ba + noise.accel_noise_mps2_rthz * np.sqrt(rate_hz) * rng.standard_normal((n, 3))
        gyro = gyro + bg + noise.gyro_noise_radps_rthz * np.sqrt(rate_hz) * rng.standard_normal((n, 3))
    y0, _, _, pos0, vel0, _ = kinematics(t)
    imu = ImuData(t, accel, gyro, f"sim:imu:{rate_hz:g}Hz:seed={seed}")
    return imu, ImuTruth(t, pos0, vel0, y0, ba, bg)


def body_pose_at(trajectory, t_s, imu_T_antenna=None):
    """(IMU position (n,3) in origin ENU, enu_R_body (n,3,3)) at ``t_s`` from the trajectory's grid values."""
    enu, head, _ = trajectory.at(t_s)
    l = np.zeros(3) if imu_T_antenna is None else np.asarray(imu_T_antenna, float)[:3, 3]
    R = np.stack([enu_R_body(float(h)) for h in head])
    return enu - R @ l, R
