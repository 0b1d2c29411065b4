"""Atmospheric delay models, vectorised over measurement rows.

Both follow RTKLIB's ``ionmodel`` and ``tropmodel`` term for term, because
the WLS fix is validated against RTKLIB's single-point solution and a
different model would show up as a metre-level vertical offset.
"""

from __future__ import annotations

import numpy as np

from .constants import FREQ_L1_HZ, SPEED_OF_LIGHT_MPS

# Klobuchar defaults (RTKLIB ion_default, 2004/1/1) used when a file has none
KLOBUCHAR_DEFAULT_ALPHA = np.array([0.1118e-07, -0.7451e-08, -0.5961e-07, 0.1192e-06])
KLOBUCHAR_DEFAULT_BETA = np.array([0.1167e06, -0.2294e06, -0.1311e06, 0.1049e07])


def klobuchar_l1_m(gps_time_s, lat_rad, lon_rad, elev_rad, azim_rad, alpha, beta):
    """GPS broadcast (Klobuchar) ionospheric delay on L1 [m] (IS-GPS-200 20.3.3.5.2.5).

    All angle inputs in radians; arrays broadcast over rows. Rows with
    non-positive elevation get 0. Scale by (f_L1 / f)^2 for other frequencies
    (:func:`iono_scale`), as RTKLIB does for BeiDou B1I.
    """
    alpha = np.asarray(alpha, dtype=float)
    beta = np.asarray(beta, dtype=float)
    el = np.asarray(elev_rad, dtype=float)
    az = np.asarray(azim_rad, dtype=float)
    lat = np.asarray(lat_rad, dtype=float)
    lon = np.asarray(lon_rad, dtype=float)
    # earth-centred angle [semi-circles]
    psi = 0.0137 / (el / np.pi + 0.11) - 0.022
    phi = lat / np.pi + psi * np.cos(az)
    phi = np.clip(phi, -0.416, 0.416)
    lam = lon / np.pi + psi * np.sin(az) / np.cos(phi * np.pi)
    phi = phi + 0.064 * np.cos((lam - 1.617) * np.pi)  # geomagnetic latitude
    tow = np.mod(np.asarray(gps_time_s, dtype=float), 86400.0)
    t = np.mod(43200.0 * lam + tow, 86400.0)
    f = 1.0 + 16.0 * (0.53 - el / np.pi) ** 3  # slant factor
    amp = alpha[0] + phi * (alpha[1] + phi * (alpha[2] + phi * alpha[3]))
    per = beta[0] + phi * (beta[1] + phi * (beta[2] + phi * beta[3]))
    amp = np.maximum(amp, 0.0)
    per = np.maximum(per, 72000.0)
    x = 2.0 * np.pi * (t - 50400.0) / per
    delay_s = np.where(np.abs(x) < 1.57, 5e-9 + amp * (1.0 + x * x * (-0.5 + x * x / 24.0)), 5e-9)
    return np.where(el > 0, SPEED_OF_LIGHT_MPS * f * delay_s, 0.0)


def iono_scale(freq_hz):
    """Factor turning an L1 ionospheric delay into the delay at ``freq_hz``."""
    return (FREQ_L1_HZ / np.asarray(freq_hz, dtype=float)) ** 2


def saastamoinen_m(lat_rad, height_m, elev_rad, humidity=0.7):
    """Saastamoinen zenith delays with the 1/cos(z) mapping of RTKLIB ``tropmodel`` [m].

    Standard atmosphere at the receiver height (pressure, temperature from
    the height, relative humidity ``humidity``). Rows with non-positive
    elevation, or heights outside -100..1e4 m, get 0 (as RTKLIB).
    """
    lat = np.asarray(lat_rad, dtype=float)
    h = np.asarray(height_m, dtype=float)
    el = np.asarray(elev_rad, dtype=float)
    ok = (el > 0) & (h > -100.0) & (h < 1e4)
    hgt = np.where(h < 0.0, 0.0, h)
    pres = 1013.25 * (1.0 - 2.2557e-5 * hgt) ** 5.2568
    temp = 15.0 - 6.5e-3 * hgt + 273.16
    e = 6.108 * humidity * np.exp((17.15 * temp - 4684.0) / (temp - 38.45))
    z = np.pi / 2.0 - np.where(ok, el, np.pi / 2.0)
    trph = 0.0022768 * pres / (1.0 - 0.00266 * np.cos(2.0 * lat) - 0.00028 * hgt / 1e3) / np.cos(z)
    trpw = 0.002277 * (1255.0 / temp + 0.05) * e / np.cos(z)
    return np.where(ok, trph + trpw, 0.0)
