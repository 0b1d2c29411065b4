"""Velodyne HDL-32E scans of the simulated city (Open3D ``cast_rays``).

32 beams evenly spaced from +10.67 to -30.67 deg (1.333 deg apart), a full
turn of azimuth steps (0.16 deg at 10 Hz on the real sensor), returns up to
``max_range_m`` with Gaussian range noise. Tall facades are therefore cut
at the top beam, as with the real sensor. Motion during one 0.1 s sweep is
not simulated (the whole scan is taken from one pose).

Sensor frame: x forward, y left, z up. The sensor sits
``height_above_antenna_m`` straight above the GNSS antenna with its x axis
along the vehicle heading; ``body_T_lidar`` of a SimDrive states the same
as a 4x4 matrix with the antenna as the body origin. (UrbanNav's
``body_T_LiDAR`` has the LiDAR 0.28 m from the IMU and rotated 90 deg about
z; the antenna is not in that file, so the simulated lever arm is a stated
choice, default 0.30 m straight up.)
"""

from __future__ import annotations

import numpy as np

from fgnlos.frames import enu_R_body

HDL32_ELEV_DEG = np.linspace(-30.67, 10.67, 32)


def beam_directions(azimuth_step_deg: float = 0.16) -> np.ndarray:
    """Unit beam directions (n,3) in the sensor frame, azimuth-major order."""
    az = np.deg2rad(np.arange(0.0, 360.0, azimuth_step_deg))
    el = np.deg2rad(HDL32_ELEV_DEG)
    A, E = np.meshgrid(az, el, indexing="ij")
    ce = np.cos(E)
    return np.stack([ce * np.cos(A), ce * np.sin(A), np.sin(E)], -1).reshape(-1, 3)


def scan(scene, sensor_enu_m, heading_rad: float, lidar_params, rng: np.random.Generator, dirs=None) -> np.ndarray:
    """One scan: (N,3) float32 points in the sensor frame.

    ``sensor_enu_m`` is the sensor origin in the scene's ENU frame and
    ``heading_rad`` the vehicle heading (clockwise from north).
    """
    import open3d as o3d

    if dirs is None:
        dirs = beam_directions(lidar_params.azimuth_step_deg)
    R = enu_R_body(heading_rad)
    d_enu = dirs @ R.T
    rays = np.hstack([np.broadcast_to(np.asarray(sensor_enu_m, float), d_enu.shape), d_enu]).astype(np.float32)
    t = scene.cast_rays(o3d.core.Tensor(rays))["t_hit"].numpy().astype(float)
    ok = np.isfinite(t) & (t <= lidar_params.max_range_m) & (t >= lidar_params.min_range_m)
    rng_m = t[ok] + rng.normal(0.0, lidar_params.range_sigma_m, int(ok.sum()))
    return (dirs[ok] * rng_m[:, None]).astype(np.float32)
