"""Constructed facade scenes for the NLOS tests (antenna at the ENU origin)."""

from __future__ import annotations

import numpy as np

from fgnlos.lidar.types import Facades


def walls(*specs) -> Facades:
    """Facades from (E_xy, F_xy, top_z[, bottom_z]) tuples; normals point to the origin."""
    e, f, bottom, normal, dist, alpha = [], [], [], [], [], []
    for spec in specs:
        exy, fxy, top = spec[:3]
        bot = spec[3] if len(spec) > 3 else -2.0
        E = np.array([exy[0], exy[1], top], float)
        F = np.array([fxy[0], fxy[1], top], float)
        a = F[:2] - E[:2]
        n = np.array([-a[1], a[0], 0.0])
        if np.linalg.norm(n) > 0:
            n /= np.linalg.norm(n)
            if n @ E > 0:  # make it point from the facade toward the antenna
                n = -n
        e.append(E)
        f.append(F)
        bottom.append(bot)
        normal.append(n)
        dist.append(-(n @ E))
        centre = np.array([(E[0] + F[0]) / 2, (E[1] + F[1]) / 2, (top + bot) / 2])
        alpha.append(np.linalg.norm(centre))
    k = len(specs)
    return Facades(np.array(e).reshape(k, 3), np.array(f).reshape(k, 3), np.array(bottom), np.array(normal).reshape(k, 3),
                   np.array(dist), np.array(alpha), np.zeros(k, bool))


def deg(*v):
    return np.radians(np.array(v, dtype=float))


def range_table(az_deg, el_deg, cn0, sats, epoch_idx, n_epochs, sigma_m=3.0, pr_m=2.2e7):
    """A minimal RangeTable for apply_nlos (geometry-free fields are filled with placeholders)."""
    from fgnlos.gnss.types import RangeTable

    n = len(az_deg)
    return RangeTable.build(
        epoch_time_s=np.arange(n_epochs, dtype=float) + 1.2e9,
        ref_pos_ecef_m=np.tile([-2418000.0, 5385000.0, 2405000.0], (n_epochs, 1)),
        epoch_idx=np.asarray(epoch_idx),
        sat=np.asarray(sats, dtype="<U3"),
        pseudorange_m=np.full(n, pr_m),
        sat_pos_ecef_m=np.zeros((n, 3)),
        elev_rad=np.radians(np.asarray(el_deg, float)),
        azim_rad=np.radians(np.asarray(az_deg, float)),
        cn0_dbhz=np.asarray(cn0, float),
        sigma_m=np.full(n, sigma_m),
        usable=np.ones(n, bool),
    )
