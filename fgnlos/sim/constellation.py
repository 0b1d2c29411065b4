"""Satellite positions for simulated drives.

Built-in: a nominal GPS + BeiDou constellation of circular orbits (no RINEX
needed), hand-written because no well-kept library propagates nominal
constellation slots without an almanac or TLEs; a circular Kepler orbit is
five lines. Orbits (radius a, inclination i, right ascension of the node,
argument of latitude at ``T_REF_GPS_S``):

* GPS: 30 satellites G01-G30, Walker 30/6/1 at 55 deg, a = 26,559.7 km
  (6 planes as the 24-slot baseline plus one extra per plane; 31 were in
  use in 2019).
* BeiDou MEO: Walker 24/3/1 at 55 deg, a = 27,906.1 km, the BDS-3 MEO ids
  C19-C30, C32-C37, C41-C46.
* BeiDou IGSO: C06-C08, geosynchronous, 55 deg, one ground track crossing
  the equator at 118 E, phased 120 deg.
* BeiDou GEO: C01-C05 at 140, 80, 110.5, 160 and 58.75 E.

With ``sim.nav`` set, positions come from broadcast ephemeris through
``fgnlos.gnss.rinex_nav.read_nav`` / ``fgnlos.gnss.orbits.satellite_states``
(:func:`nav_satellite_states`).

All positions are ECEF of the *transmit* time, as :class:`SatStates` requires
(the Sagnac term is applied in the range model, not here).
"""

from __future__ import annotations

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.gnss.constants import MU_BDS, MU_GPS, OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.types import SatStates

T_REF_GPS_S = 2051 * 604800.0  # orbit phases are given at the start of GPS week 2051 (2019-04-28)
A_GPS_M = 26_559_700.0
A_BDS_MEO_M = 27_906_100.0
A_GEOSYNC_M = (MU_BDS / OMEGA_EARTH_RADPS**2) ** (1.0 / 3.0)
BDS_MEO_IDS = [f"C{i:02d}" for i in list(range(19, 31)) + list(range(32, 38)) + list(range(41, 47))]
BDS_GEO_LON_DEG = {"C01": 140.0, "C02": 80.0, "C03": 110.5, "C04": 160.0, "C05": 58.75}


def _table():
    rows = {}  # sat -> (a, incl, raan_eci, u0, mu)
    d = np.deg2rad
    for p in range(6):
        for s in range(5):
            rows[f"G{p * 5 + s + 1:02d}"] = (A_GPS_M, d(55.0), d(60.0 * p), d(72.0 * s + 12.0 * p), MU_GPS)
    for k, sat in enumerate(BDS_MEO_IDS):
        p, s = divmod(k, 8)
        rows[sat] = (A_BDS_MEO_M, d(55.0), d(120.0 * p + 20.0), d(45.0 * s + 15.0 * p), MU_BDS)
    for j, sat in enumerate(["C06", "C07", "C08"]):
        u0 = d(120.0 * j)
        # node fixed at 118 E on the Earth: RAAN_eci = lon_node - u0 (n equals the Earth rate)
        rows[sat] = (A_GEOSYNC_M, d(55.0), d(118.0) - u0, u0, MU_BDS)
    for sat, lon in BDS_GEO_LON_DEG.items():
        rows[sat] = (A_GEOSYNC_M, 0.0, d(lon), 0.0, MU_BDS)
    return rows


ORBITS = _table()
BUILTIN_SATS = np.array(sorted(ORBITS), dtype="<U3")


def builtin_satellite_states(sats, t_gps_s) -> SatStates:
    """States of built-in satellites ``sats`` (n,) at GPS times ``t_gps_s`` (n,) or scalar."""
    sats = np.asarray(sats, dtype="<U3")
    t = np.broadcast_to(np.asarray(t_gps_s, float), sats.shape)
    unknown = [s for s in np.unique(sats) if s not in ORBITS]
    if unknown:
        raise ValueError(f"no built-in orbit for {unknown}")
    par = np.array([ORBITS[s] for s in sats.ravel()], float).reshape(sats.shape + (5,))
    a, inc, raan, u0, mu = np.moveaxis(par, -1, 0)
    n = np.sqrt(mu / a**3)
    dt = t - T_REF_GPS_S
    u = u0 + n * dt
    cu, su, ci, si, co, so = np.cos(u), np.sin(u), np.cos(inc), np.sin(inc), np.cos(raan), np.sin(raan)
    r = a[..., None] * np.stack([cu * co - su * ci * so, cu * so + su * ci * co, su * si], -1)
    v = (a * n)[..., None] * np.stack([-su * co - cu * ci * so, -su * so + cu * ci * co, cu * si], -1)
    th = OMEGA_EARTH_RADPS * dt  # ECI frame = ECEF at T_REF
    ct, st = np.cos(th), np.sin(th)
    x = ct * r[..., 0] + st * r[..., 1]
    y = -st * r[..., 0] + ct * r[..., 1]
    vx = ct * v[..., 0] + st * v[..., 1] + OMEGA_EARTH_RADPS * y
    vy = -st * v[..., 0] + ct * v[..., 1] - OMEGA_EARTH_RADPS * x
    pos = np.stack([x, y, r[..., 2]], -1)
    vel = np.stack([vx, vy, v[..., 2]], -1)
    geo = inc == 0.0  # GEO: fixed on the Earth (their RAAN column holds the longitude)
    if np.any(geo):
        pos[geo] = a[geo, None] * np.stack([np.cos(raan[geo]), np.sin(raan[geo]), 0.0 * a[geo]], -1)
        vel[geo] = 0.0
    z = np.zeros(sats.shape)
    return SatStates(pos, vel, z, z.copy(), z.copy(), np.ones(sats.shape, bool), np.zeros(sats.shape, int))


class NavSource:
    """Broadcast-ephemeris satellite states for ``sim.nav`` (needs fgnlos.gnss.rinex_nav/orbits)."""

    CANDIDATES = np.array([f"G{i:02d}" for i in range(1, 33)] + [f"C{i:02d}" for i in range(1, 47)], dtype="<U3")

    def __init__(self, paths, t_start_s: float, t_end_s: float, key: str = "sim.nav"):
        try:
            from fgnlos.gnss.orbits import satellite_states
            from fgnlos.gnss.rinex_nav import read_nav
        except ImportError as exc:  # the hook: another part of fgnlos provides these
            raise ConfigError(key, f"RINEX nav input needs fgnlos.gnss.rinex_nav and fgnlos.gnss.orbits ({exc})")
        self._states = satellite_states
        self.nav = read_nav(paths)
        ok = []
        for t in (t_start_s, t_end_s):
            try:
                ok.append(np.asarray(self.states(self.CANDIDATES, np.full(len(self.CANDIDATES), t)).valid, bool))
            except (KeyError, ValueError, IndexError):  # no ephemeris at all for that time
                ok.append(np.zeros(len(self.CANDIDATES), bool))
        both = ok[0] & ok[1]
        if both.sum() < 4:
            raise ConfigError(key, f"ephemeris in {', '.join(map(str, paths))} does not cover the drive "
                                   f"(GPS s {t_start_s:.0f}..{t_end_s:.0f}): {int(both.sum())} satellites valid")
        self.sats = self.CANDIDATES[both]

    def states(self, sats, t_gps_s) -> SatStates:
        return self._states(self.nav, np.asarray(sats), np.asarray(t_gps_s, float))


def transmit_states(state_fn, sats, t_rx_s, rx_ecef_m, n_iter: int = 3):
    """Satellite states at the transmit time of a signal received at ``t_rx_s`` at ``rx_ecef_m``.

    Fixed-point iteration t_tx = t_rx - |s(t_tx) - r| / c (converges to um in 2-3 steps).
    Returns (SatStates, t_tx_s).
    """
    t_tx = np.asarray(t_rx_s, float) - 0.075
    for _ in range(n_iter):
        st = state_fn(sats, t_tx)
        rho = np.linalg.norm(st.pos_ecef_m - rx_ecef_m, axis=-1)
        t_tx = np.asarray(t_rx_s, float) - rho / SPEED_OF_LIGHT_MPS
    return state_fn(sats, t_tx), t_tx
