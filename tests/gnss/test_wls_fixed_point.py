"""The batched WLS of the real drive against a per-epoch recomputation written here.

``build_range_table`` solves all 1,760 epochs of the TST drive at once, re-evaluating
the position-dependent model (elevation, Klobuchar, Saastamoinen, eq. 12 weights) at each
Gauss-Newton iterate and modelling only the rows of epochs still iterating. The
reference below solves each epoch alone: its own ENU elevation and Sagnac range, the
model re-evaluated at each iterate, the weighted problem solved by ``lstsq`` on the
whitened rows, iterated to a 1e-9 m step. The batched fixes must sit on that fixed
point to 1 um (the batched stop rule, a step below 1e-4 m, leaves them far closer:
Gauss-Newton on pseudoranges converges quadratically).
"""

from __future__ import annotations

import numpy as np

from fgnlos.gnss.constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.corrections import iono_scale, klobuchar_l1_m, saastamoinen_m
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.gnss.measurements import MeasurementParams, build_range_table
from fgnlos.gnss.rinex_nav import read_nav
from fgnlos.gnss.rinex_obs import read_obs
from fgnlos.gnss.weights import pseudorange_variance_m2


def _solve_epoch(sat_pos, pr_sat, t_rx, freq_hz, cn0, system, use, x0, nav, params, max_iter=40):
    """One epoch's WLS fixed point: position [m] and the last step norm [m]."""
    systems = sorted(set(system[use].tolist()))
    x = np.concatenate([x0, np.zeros(len(systems))])
    step = np.inf
    for _ in range(max_iter):
        lat, lon, h = (float(v) for v in ecef_to_geodetic_rad(x[:3]))
        d = sat_pos - x[:3]
        dist = np.linalg.norm(d, axis=1)
        rng = dist + OMEGA_EARTH_RADPS * (sat_pos[:, 0] * x[1] - sat_pos[:, 1] * x[0]) / SPEED_OF_LIGHT_MPS
        u = d / dist[:, None]
        east = np.array([-np.sin(lon), np.cos(lon), 0.0])
        north = np.array([-np.sin(lat) * np.cos(lon), -np.sin(lat) * np.sin(lon), np.cos(lat)])
        up = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)])
        el = np.arcsin(np.clip(u @ up, -1.0, 1.0))
        az = np.arctan2(u @ east, u @ north) % (2 * np.pi)
        n = len(el)
        iono = klobuchar_l1_m(np.full(n, t_rx), np.full(n, lat), np.full(n, lon), el, az,
                              nav.iono_gps_alpha, nav.iono_gps_beta) * iono_scale(freq_hz)
        tropo = saastamoinen_m(np.full(n, lat), np.full(n, h), el)
        var = pseudorange_variance_m2(params.weights, el, cn0, system, iono)
        k = use & (el >= np.radians(params.elev_mask_deg))
        clk_col = np.array([systems.index(s) for s in system[k]])
        H = np.zeros((k.sum(), 3 + len(systems)))
        H[:, :3] = -u[k]
        H[np.arange(k.sum()), 3 + clk_col] = 1.0
        v = pr_sat[k] - iono[k] - tropo[k] - (rng[k] + x[3 + clk_col])
        sw = 1.0 / np.sqrt(var[k])
        dx = np.linalg.lstsq(H * sw[:, None], v * sw, rcond=None)[0]
        x = x + dx
        step = float(np.linalg.norm(dx))
        if step < 1e-9:
            break
    return x[:3], step


def test_batched_wls_is_the_per_epoch_fixed_point(tst_dir):
    obs = read_obs(tst_dir / "COM3_190428_124409.obs")
    nav = read_nav([tst_dir / "hksc1180.19n", tst_dir / "hksc1180.19b"])
    params = MeasurementParams()
    table, res = build_range_table(obs, nav, params)
    pos = res.solution.pos_ecef_m
    solved = np.nonzero(np.all(np.isfinite(pos), axis=1))[0]
    assert len(solved) >= 1700  # 1740 of 1760 epochs (GDOP and satellite count refuse the rest)
    # the satellite-side corrected pseudorange: the table's, with its frozen atmosphere added back
    pr_sat = table.pseudorange_m + table.iono_m + table.tropo_m
    freq = SPEED_OF_LIGHT_MPS / table.wavelength_m
    x0 = np.asarray(obs.approx_pos_ecef_m, float)
    worst = 0.0
    for e in solved[::7]:  # 249 epochs across the drive
        r = np.nonzero(table.epoch_idx == e)[0]
        # rows with an ephemeris and a corrected range (the elevation mask is applied at each iterate)
        use = np.isfinite(pr_sat[r]) & np.all(np.isfinite(table.sat_pos_ecef_m[r]), axis=1)
        p, step = _solve_epoch(table.sat_pos_ecef_m[r], pr_sat[r], table.epoch_time_s[e], freq[r], table.cn0_dbhz[r],
                               table.system[r], use, x0, nav, params)
        assert step < 1e-6, f"reference did not converge at epoch {e}"
        worst = max(worst, float(np.linalg.norm(pos[e] - p)))
    # measured 4.7e-8 m (print `worst` and run: python -m pytest -s tests/gnss/test_wls_fixed_point.py).
    # The bound is the micrometre to which the WLS fixes must not move, not a fit: a model
    # frozen after the second iterate moves them 0.14 mm, a 3 cm stop rule 0.02 mm.
    assert worst < 1e-6, f"batched WLS {worst * 1e6:.2f} um off the per-epoch fixed point"
