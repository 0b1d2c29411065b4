"""Small drives for the io tests (simulated with fgnlos.sim.synthetic_ranges)."""

from __future__ import annotations

import numpy as np
import pymap3d

from fgnlos.gnss.types import Truth
from fgnlos.gnss.wls import WlsParams, solve_wls
from fgnlos.sim.synthetic_ranges import simulate_ranges


def small_drive(n_epochs: int = 40, seed: int = 3):
    """(drive, wls, truth): Doppler removed (the smartLoc format has none), ref_pos = WLS fix as in the RINEX path."""
    d = simulate_ranges(n_epochs=n_epochs, seed=seed)
    d.table.doppler_hz[:] = np.nan
    wls = solve_wls(d.table, WlsParams())
    d.table.ref_pos_ecef_m[:] = wls.pos_ecef_m
    p = d.pos_ecef_m
    lat, lon, h = pymap3d.ecef2geodetic(p[:, 0], p[:, 1], p[:, 2])
    truth = Truth(d.table.epoch_time_s.copy(), np.asarray(lat), np.asarray(lon), np.asarray(h), None, "sim")
    return d, wls, truth
