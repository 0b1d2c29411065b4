"""Synthetic RangeTables with known truth for estimator tests."""

from __future__ import annotations

import numpy as np
import pymap3d

from fgnlos.frames import az_el_to_enu, ecef_R_enu
from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.types import RangeTable

ORIGIN_LLH = (22.3, 114.17, 10.0)


def make_table(n_epochs=5, sats=None, clock_m=None, noise_m=0.0, seed=0, speed_mps=0.0, sigma_m=1.0):
    """Static or straight-line receiver, satellites at fixed az/el 20,200 km away."""
    rng = np.random.default_rng(seed)
    if sats is None:
        sats = [("G01", 10, 60), ("G02", 100, 40), ("G03", 200, 25), ("G04", 300, 70), ("G05", 45, 30),
                ("C01", 150, 50), ("C02", 250, 35), ("C03", 330, 20)]
    clock_m = clock_m or {"G": 1500.0, "C": -800.0}
    lat, lon, h = ORIGIN_LLH
    o = np.array(pymap3d.geodetic2ecef(lat, lon, h))
    R = ecef_R_enu(np.radians(lat), np.radians(lon))
    rows = {k: [] for k in ("epoch_idx", "sat", "pr", "sp")}
    truth = np.zeros((n_epochs, 3))
    for e in range(n_epochs):
        rx = o + R @ np.array([speed_mps * e, 0.0, 0.0])
        truth[e] = rx
        for sid, az, el in sats:
            d = az_el_to_enu(np.radians(az + 0.01 * e), np.radians(el))
            sp = o + R @ (d * 2.02e7)
            r, _ = geometric_range(sp, rx)
            rows["epoch_idx"].append(e)
            rows["sat"].append(sid)
            rows["sp"].append(sp)
            rows["pr"].append(r + clock_m[sid[0]] + noise_m * rng.standard_normal())
    n = len(rows["sat"])
    table = RangeTable.build(
        epoch_time_s=1.24e9 + np.arange(n_epochs, dtype=float),
        ref_pos_ecef_m=np.tile(o, (n_epochs, 1)),
        epoch_idx=np.array(rows["epoch_idx"]),
        sat=np.array(rows["sat"], dtype="<U3"),
        pseudorange_m=np.array(rows["pr"]),
        raw_code_m=np.array(rows["pr"]),
        sat_pos_ecef_m=np.array(rows["sp"]),
        sat_vel_ecef_mps=np.zeros((n, 3)),
        sat_clock_s=np.zeros(n),
        sat_clock_drift_sps=np.zeros(n),
        iono_m=np.zeros(n),
        tropo_m=np.zeros(n),
        elev_rad=np.zeros(n),
        azim_rad=np.zeros(n),
        cn0_dbhz=np.full(n, 40.0),
        doppler_hz=np.zeros(n),
        phase_cyc=np.full(n, np.nan),
        lli=np.zeros(n, np.int8),
        wavelength_m=np.full(n, SPEED_OF_LIGHT_MPS / 1575.42e6),
        sigma_m=np.full(n, sigma_m),
        usable=np.ones(n, bool),
    )
    return table, truth
