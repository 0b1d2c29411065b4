"""Eq. 4-5: LiDAR frame -> body frame -> local ENU at the antenna -> skyplot.

The paper writes the skyplot projection as a 3x2 matrix G_T (eq. 4). A
direction's azimuth/elevation is not a linear function of its coordinates,
so the linear map stands for: rotate into ENU at the antenna (linear, done
here as one 3x3 rotation plus the lever arm) and then take az/el of each
corner (``fgnlos.frames.enu_to_az_el``). Heading/ENU conversions live in
``fgnlos.frames`` only.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fgnlos.frames import enu_R_body


@dataclass
class SensorPose:
    """Where the LiDAR sits and how the vehicle is oriented.

    heading_rad : vehicle heading, clockwise from north (INS yaw)
    pitch_rad, roll_rad : body attitude (0 when unknown)
    body_T_lidar : 4x4 extrinsic mapping LiDAR points into the body frame
        (x forward, y left, z up), e.g. UrbanNav's ``body_T_LiDAR``
    body_p_antenna_m : GNSS antenna phase centre in the body frame [m] (lever arm)
    """

    heading_rad: float
    pitch_rad: float = 0.0
    roll_rad: float = 0.0
    body_T_lidar: np.ndarray = field(default_factory=lambda: np.eye(4))
    body_p_antenna_m: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def enu_T_lidar(self) -> tuple[np.ndarray, np.ndarray]:
        """(R, t) with p_enu = R p_lidar + t, ENU at the antenna [m]."""
        R_eb = enu_R_body(self.heading_rad, self.pitch_rad, self.roll_rad)
        T = np.asarray(self.body_T_lidar, float)
        R = R_eb @ T[:3, :3]
        t = R_eb @ (T[:3, 3] - np.asarray(self.body_p_antenna_m, float))
        return R, t

    def lidar_to_enu(self, p_lidar_m) -> np.ndarray:
        R, t = self.enu_T_lidar()
        return np.asarray(p_lidar_m, float) @ R.T + t

    def lidar_dir_to_enu(self, v_lidar) -> np.ndarray:
        R, _ = self.enu_T_lidar()
        return np.asarray(v_lidar, float) @ R.T

    def antenna_in_lidar(self) -> np.ndarray:
        """Antenna position in the LiDAR frame [m]."""
        R, t = self.enu_T_lidar()
        return -R.T @ t
