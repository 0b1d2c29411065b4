"""Heading sources of the LiDAR frames (``lidar.heading``): the course over ground of a track."""

from __future__ import annotations

import numpy as np

from fgnlos.frames import ecef_R_enu, enu_yaw_to_heading
from fgnlos.gnss.geometry import ecef_to_geodetic_rad


def track_heading_rad(epoch_time_s, pos_ecef_m, min_step_m: float = 1.0) -> np.ndarray:
    """Course over ground (clockwise from north, [0, 2pi)) from per-epoch fixes.

    Each epoch takes the direction from the previous to the next fix, both
    expressed in the ENU frame at the epoch's fix; a step shorter than
    ``min_step_m`` (standstill, noise) or an unsolved epoch keeps the last
    course (the first one known is carried back to the start). All NaN when
    the track never moves.
    """
    pos = np.asarray(pos_ecef_m, float)
    n = len(pos)
    out = np.full(n, np.nan)
    ok = np.flatnonzero(np.isfinite(pos).all(axis=1))
    for j, k in enumerate(ok):
        a, b = ok[max(j - 1, 0)], ok[min(j + 1, len(ok) - 1)]
        la, lo, _ = ecef_to_geodetic_rad(pos[k])
        d = ecef_R_enu(float(la), float(lo)).T @ (pos[b] - pos[a])
        if np.hypot(d[0], d[1]) >= min_step_m:
            out[k] = float(enu_yaw_to_heading(np.arctan2(d[1], d[0])))
    known = np.flatnonzero(np.isfinite(out))
    if len(known) == 0:
        return out
    last = out[known[0]]
    for k in range(n):
        if np.isfinite(out[k]):
            last = out[k]
        else:
            out[k] = last
    return out
