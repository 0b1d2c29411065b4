"""A small HDL-32E-like scan simulator for the LiDAR tests and the benchmark.

32 beams from +10.67 to -30.67 deg (1.33 deg apart), a configurable
azimuth step, 2 cm range noise, rays cast against boxes and a flat street
with Open3D's RaycastingScene. The sensor sits at the origin of its frame
(x forward, y left, z up), ``sensor_height_m`` above the street.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

BEAMS_DEG = np.linspace(10.67, -30.67, 32)


@dataclass
class Box:
    """An upright box: centre (x, y) [m], base z [m], size (length along yaw, width, height) [m], yaw [rad]."""

    cx: float
    cy: float
    z0: float
    length: float
    width: float
    height: float
    yaw: float = 0.0


def hdl32_directions(az_step_deg: float = 0.2) -> np.ndarray:
    az = np.radians(np.arange(0.0, 360.0, az_step_deg))
    el = np.radians(BEAMS_DEG)
    A, E = np.meshgrid(az, el)
    return np.stack([np.cos(E) * np.cos(A), np.cos(E) * np.sin(A), np.sin(E)], axis=-1).reshape(-1, 3)


def _box_mesh(b: Box):
    import open3d as o3d

    m = o3d.geometry.TriangleMesh.create_box(b.length, b.width, b.height)
    m.translate((-b.length / 2, -b.width / 2, 0.0))
    c, s = np.cos(b.yaw), np.sin(b.yaw)
    m.rotate(np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]), center=(0, 0, 0))
    m.translate((b.cx, b.cy, b.z0))
    return o3d.t.geometry.TriangleMesh.from_legacy(m)


def scan(boxes: list[Box], sensor_height_m: float = 2.0, az_step_deg: float = 0.2,
         noise_m: float = 0.02, max_range_m: float = 100.0, seed: int = 0) -> np.ndarray:
    """Points (n,3) [m] in the sensor frame: rays hitting the boxes or the street."""
    import open3d as o3d

    scene = o3d.t.geometry.RaycastingScene()
    for b in boxes:
        scene.add_triangles(_box_mesh(b))
    ground = Box(0.0, 0.0, -sensor_height_m - 1.0, 2 * max_range_m, 2 * max_range_m, 1.0)
    scene.add_triangles(_box_mesh(ground))
    d = hdl32_directions(az_step_deg)
    rays = o3d.core.Tensor(np.hstack([np.zeros_like(d), d]).astype(np.float32))
    t = scene.cast_rays(rays)["t_hit"].numpy().astype(float)
    ok = np.isfinite(t) & (t < max_range_m)
    rng = np.random.default_rng(seed)
    r = t[ok] + rng.normal(0.0, noise_m, ok.sum())
    return d[ok] * r[:, None]


def wall(x0: float, y0: float, x1: float, y1: float, height_m: float, depth_m: float = 10.0,
         sensor_height_m: float = 2.0, toward=(0.0, 0.0)) -> Box:
    """A building whose facade is the vertical face from (x0,y0) to (x1,y1) facing ``toward``."""
    p0, p1 = np.array([x0, y0]), np.array([x1, y1])
    u = (p1 - p0) / np.linalg.norm(p1 - p0)
    n = np.array([-u[1], u[0]])
    if (np.asarray(toward) - p0) @ n < 0:
        n = -n
    c = 0.5 * (p0 + p1) - n * depth_m / 2
    return Box(c[0], c[1], -sensor_height_m, float(np.linalg.norm(p1 - p0)), depth_m, height_m,
               float(np.arctan2(u[1], u[0])))
