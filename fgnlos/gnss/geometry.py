"""Range model and receiver-satellite geometry.

The Earth-rotation (Sagnac) term lives here and inside GTSAM's pseudorange
factors, nowhere else: satellite positions are in the ECEF frame of the
transmit time and the range model adds

    sagnac = OMEGA_E * (x_s * y_r - y_s * x_r) / c

exactly as RTKLIB's ``geodist`` and GTSAM 4.3's ``PseudorangeFactor`` do
(checked numerically in tests/gnss/test_geometry.py), so a hand-written WLS and
the snapshot graph agree to millimetres.
"""

from __future__ import annotations

import numpy as np
import pymap3d

from fgnlos.frames import ecef_R_enu, enu_to_az_el

from .constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS


def sagnac_m(sat_pos_ecef_m, rx_pos_ecef_m):
    """Earth-rotation correction of the range [m] (broadcasts over rows)."""
    s = np.asarray(sat_pos_ecef_m, dtype=float)
    r = np.asarray(rx_pos_ecef_m, dtype=float)
    return OMEGA_EARTH_RADPS * (s[..., 0] * r[..., 1] - s[..., 1] * r[..., 0]) / SPEED_OF_LIGHT_MPS


def geometric_range(sat_pos_ecef_m, rx_pos_ecef_m):
    """Range including the Sagnac term and the unit line-of-sight vectors.

    Returns
    -------
    range_m : (...,) |sat - rx| + sagnac [m]
    los_unit : (...,3) unit vector from receiver to satellite (ECEF)
    """
    s = np.asarray(sat_pos_ecef_m, dtype=float)
    r = np.asarray(rx_pos_ecef_m, dtype=float)
    d = s - r
    dist = np.linalg.norm(d, axis=-1)
    return dist + sagnac_m(s, r), d / dist[..., None]


def ecef_to_geodetic_rad(pos_ecef_m):
    """ECEF (...,3) -> (lat_rad, lon_rad, height_m) on WGS-84 via pymap3d."""
    p = np.asarray(pos_ecef_m, dtype=float)
    lat, lon, h = pymap3d.ecef2geodetic(p[..., 0], p[..., 1], p[..., 2], deg=False)
    return np.asarray(lat), np.asarray(lon), np.asarray(h)


def elevation_azimuth(sat_pos_ecef_m, rx_pos_ecef_m, rx_lat_rad=None, rx_lon_rad=None):
    """Elevation and azimuth (clockwise from north) [rad] of satellites seen from receivers.

    ``rx_pos_ecef_m`` may be one (3,) position or one per row (n,3); pass the
    receivers' geodetic latitude/longitude when known to save the conversion.
    """
    s = np.asarray(sat_pos_ecef_m, dtype=float)
    r = np.broadcast_to(np.asarray(rx_pos_ecef_m, dtype=float), s.shape)
    if rx_lat_rad is None or rx_lon_rad is None:
        lat, lon, _ = ecef_to_geodetic_rad(r)
    else:
        lat, lon = rx_lat_rad, rx_lon_rad
    lat = np.atleast_1d(lat)
    lon = np.atleast_1d(lon)
    d = s - r
    # ENU components by the rows of ecef_R_enu^T, vectorised over rows
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    e = -so * d[..., 0] + co * d[..., 1]
    n = -sl * co * d[..., 0] - sl * so * d[..., 1] + cl * d[..., 2]
    u = cl * co * d[..., 0] + cl * so * d[..., 1] + sl * d[..., 2]
    az, el = enu_to_az_el(np.stack([e, n, u], axis=-1))
    return el, az


def ecef_to_enu(pos_ecef_m, origin_ecef_m):
    """ECEF points (...,3) -> ENU [m] at an origin, via the rotation of frames.ecef_R_enu."""
    o = np.asarray(origin_ecef_m, dtype=float)
    lat, lon, _ = ecef_to_geodetic_rad(o)
    R = ecef_R_enu(float(lat), float(lon))
    return (np.asarray(pos_ecef_m, dtype=float) - o) @ R


def enu_to_ecef(enu_m, origin_ecef_m):
    o = np.asarray(origin_ecef_m, dtype=float)
    lat, lon, _ = ecef_to_geodetic_rad(o)
    R = ecef_R_enu(float(lat), float(lon))
    return np.asarray(enu_m, dtype=float) @ R.T + o
