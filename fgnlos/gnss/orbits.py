"""Broadcast orbits and clocks, vectorised over (satellite, time) rows.

:func:`satellite_states` reproduces RTKLIB 2.4.3's ``satpos(..., EPHOPT_BRDC)``
(ephemeris.c: ``seleph``/``selgeph``, ``eph2pos``, ``geph2pos``) on numpy
arrays: the same ephemeris selection, the same Kepler solution, the same
BeiDou GEO rotation and the same GLONASS Runge-Kutta integration, so that
positions agree with RTKLIB to well below a millimetre (tests/gnss/test_orbits.py).

Hand-written because no maintained Python library does this vectorised and
correctly for BeiDou and GLONASS (see docs/facts.md on gnss_lib_py); cssrlib
and pyrtklib are per-satellite loops, used here only as test references.

Differences from RTKLIB, on purpose:

* Velocity and clock drift are analytic derivatives (RTKLIB differences two
  positions 1 ms apart); they agree to ~1e-4 m/s.
* The ephemeris is selected at the given (transmit) time, not at the
  receive time; this only matters for a time within 0.1 s of the midpoint
  between two toe's.
"""

from __future__ import annotations

import numpy as np

from .constants import (
    MU_BDS,
    MU_GAL,
    MU_GLO,
    MU_GPS,
    OMEGA_EARTH_BDS_RADPS,
    OMEGA_EARTH_GLO_RADPS,
    OMEGA_EARTH_RADPS,
    SPEED_OF_LIGHT_MPS,
)
from .nav_tables import GlonassEphemeris, KeplerEphemeris, NavData
from .types import SatStates

__all__ = ["satellite_states", "MAX_AGE_S"]

# Maximum |t - toe| of a usable ephemeris [s], as RTKLIB seleph/selgeph
# (MAXDTOE* with its +1 s margins; Galileo has none).
MAX_AGE_S = {"G": 7201.0, "J": 7201.0, "E": 14400.0, "C": 21601.0, "R": 1800.0}

_SYSTEM_CONST = {  # (mu [m^3/s^2], Earth rotation [rad/s]) of each Kepler system's ICD
    "G": (MU_GPS, OMEGA_EARTH_RADPS),
    "J": (MU_GPS, OMEGA_EARTH_RADPS),
    "E": (MU_GAL, OMEGA_EARTH_RADPS),
    "C": (MU_BDS, OMEGA_EARTH_BDS_RADPS),
}

# BeiDou GEO: the orbit is broadcast in a frame tilted by -5 deg about x
# (BDS-SIS-ICD-B1I 3.0, table 5-11)
_SIN_5 = -0.0871557427476582
_COS_5 = 0.9961946980917456

# GLONASS ICD 5.1 A.3.1.2 constants
_J2_GLO = 1.0826257e-3
_RE_GLO_M = 6378136.0
_GLO_STEP_S = 60.0

_KEPLER_TOL_RAD = 1e-13
_KEPLER_MAX_ITER = 30

# Galileo data-source bits (RINEX 3.04 table A8): bit 9 = clock for E5b,E1 (I/NAV),
# bit 8 = clock for E5a,E1 (F/NAV)
_GAL_INAV_BIT = 1 << 9
_GAL_FNAV_BIT = 1 << 8


def satellite_states(nav: NavData, sat: np.ndarray, t_tx_gps_s: np.ndarray, *, galileo_nav: str = "inav") -> SatStates:
    """Satellite position, velocity, clock and group delay at the transmit time.

    Parameters
    ----------
    nav : broadcast ephemerides from :func:`fgnlos.gnss.rinex_nav.read_nav`
    sat : (n,) RINEX 3 ids ('G02', 'C11', 'E07', 'R15', 'J01')
    t_tx_gps_s : (n,) signal transmit time by GPS time [s since the GPS epoch]
        (a scalar is broadcast)
    galileo_nav : 'inav' (default, as RTKLIB: E1/E5b clock) or 'fnav' (E1/E5a clock)

    Returns
    -------
    SatStates, one row per input row. Position/velocity are in the ECEF frame of
    the transmit time (WGS-84 for GPS/QZSS, CGCS2000 BeiDou, GTRF Galileo, PZ-90
    GLONASS: no datum shift applied, as RTKLIB); no Sagnac rotation.
    ``clock_s`` includes the relativistic term -2 sqrt(mu A) e sin(E) / c^2
    (GLONASS broadcasts it inside tau_n). ``group_delay_s`` is the delay to
    subtract from ``clock_s`` for the single-frequency signal:
    GPS/QZSS TGD (L1 C/A), BeiDou TGD1 (B1I), Galileo BGD E1/E5b for I/NAV
    or E1/E5a for F/NAV (matching the clock the record refers to), GLONASS 0
    (RINEX 3.02-3.04 carry no delta-tau_n; tau_n refers to L1).

    Selection (RTKLIB seleph): for each row the record of that satellite
    with toe closest to the time within :data:`MAX_AGE_S` (ties: the later
    record); Galileo only records of the chosen message type whose toe
    is before the time (age of data > 0). A row whose selected record is
    unhealthy (health word != 0; QZSS ignoring bit 0, the L1C/A-unrelated LEX
    bit, as RTKLIB), that has no record, or an unknown system gets
    ``valid=False``, NaN values and ``iode=-1``. Never raises for bad rows.
    """
    sat = np.asarray(sat).astype("<U3")
    n = len(sat)
    t = np.broadcast_to(np.asarray(t_tx_gps_s, dtype=float), (n,))
    if galileo_nav not in ("inav", "fnav"):
        raise ValueError(f"galileo_nav must be 'inav' or 'fnav', not {galileo_nav!r}")
    out = SatStates(
        pos_ecef_m=np.full((n, 3), np.nan),
        vel_ecef_mps=np.full((n, 3), np.nan),
        clock_s=np.full(n, np.nan),
        clock_drift_sps=np.full(n, np.nan),
        group_delay_s=np.full(n, np.nan),
        valid=np.zeros(n, bool),
        iode=np.full(n, -1, dtype=np.int64),
        ura_m=np.full(n, np.nan),
    )
    if n == 0:
        return out
    sysl = sat.astype("<U1")
    for letter in ("G", "C", "E", "J", "R"):
        rows = np.flatnonzero((sysl == letter) & np.isfinite(t))
        tab = nav.table(letter)
        if rows.size == 0 or tab is None or len(tab) == 0:
            continue
        usable = np.ones(len(tab), bool)
        if letter == "E":
            usable = (tab.codes & (_GAL_INAV_BIT if galileo_nav == "inav" else _GAL_FNAV_BIT)) != 0
        idx = _select(tab, usable, sat[rows], t[rows], letter)
        ok = idx >= 0
        rows, idx = rows[ok], idx[ok]
        if rows.size == 0:
            continue
        eph = tab.take(idx)
        health = eph.health & ~1 if letter == "J" else eph.health
        if letter == "R":
            pos, vel, clk, drift = _glonass(eph, t[rows])
            gd = np.zeros(rows.size)
        else:
            pos, vel, clk, drift = _kepler(eph, t[rows], letter)
            gd = eph.tgd2_s if (letter == "E" and galileo_nav == "inav") else eph.tgd1_s
        good = (health == 0) & np.all(np.isfinite(pos), axis=1) & np.isfinite(clk)
        r = rows[good]
        out.pos_ecef_m[r] = pos[good]
        out.vel_ecef_mps[r] = vel[good]
        out.clock_s[r] = clk[good]
        out.clock_drift_sps[r] = drift[good]
        out.group_delay_s[r] = gd[good]
        out.valid[r] = True
        out.iode[r] = eph.iode[good]
        if letter != "R":
            out.ura_m[r] = _ura_rtklib(eph.accuracy_m[good])
    return out


# RTKLIB's URA table: a broadcast accuracy maps to the first bin at or above it
_URA_BINS_M = np.array([2.4, 3.4, 4.85, 6.85, 9.65, 13.65, 24.0, 48.0, 96.0, 192.0, 384.0, 768.0, 1536.0, 3072.0, 6144.0])


def _ura_rtklib(accuracy_m: np.ndarray) -> np.ndarray:
    """URA [m] as RTKLIB uses it for the ephemeris variance (uraindex + var_uraeph)."""
    k = np.searchsorted(_URA_BINS_M, np.asarray(accuracy_m, dtype=float), side="left")
    return np.where(k < len(_URA_BINS_M), _URA_BINS_M[np.minimum(k, len(_URA_BINS_M) - 1)], 6144.0)


def _select(tab, usable: np.ndarray, sat: np.ndarray, t: np.ndarray, letter: str) -> np.ndarray:
    """Index into ``tab`` of the record used for each row, -1 when none (RTKLIB seleph).

    Vectorised over rows; a short loop over the satellites of the table.
    Among records with equal |t - toe| the later one in (ttr, file order)
    wins, as RTKLIB's ``t <= tmin`` keeps the last of a file in time order.
    """
    max_age = MAX_AGE_S[letter]
    out = np.full(len(sat), -1, dtype=np.int64)
    # rows of each satellite by integer compares on the inverse index, not string compares
    sats, sat_k = np.unique(sat, return_inverse=True)
    for k, s in enumerate(sats):
        rows = np.flatnonzero(sat_k == k)
        cand = np.flatnonzero((tab.sat == s) & usable)
        if cand.size == 0:
            continue
        # candidates x rows distance matrix: a satellite has at most a few
        # dozen records per day, so this stays small
        dt = t[rows][None, :] - tab.toe_s[cand][:, None]
        age = np.abs(dt)
        bad = age > max_age
        if letter == "E":
            bad |= dt <= 0.0  # RTKLIB: Galileo records only after their toe
        age = np.where(bad, np.inf, age)
        # prefer minimal age, then latest ttr / file position: sort the
        # candidates so that argmin's first hit is the preferred record
        ttr = tab.ttr_s[cand] if hasattr(tab, "ttr_s") else tab.tof_s[cand]
        order = np.lexsort((-cand, -ttr))  # latest transmission first, then later in file
        best = np.argmin(age[order], axis=0)
        found = np.isfinite(age[order][best, np.arange(rows.size)])
        out[rows[found]] = cand[order][best[found]]
    return out


def _kepler(eph: KeplerEphemeris, t: np.ndarray, letter: str):
    """Kepler orbit and clock (IS-GPS-200 table 20-IV; BDS-SIS-ICD 5.2.4.12), per row."""
    mu, omge = _SYSTEM_CONST[letter]
    a = eph.sqrt_a**2
    e = eph.ecc
    tk = t - eph.toe_s
    n_rad = np.sqrt(mu / a**3) + eph.delta_n_radps
    m = eph.m0_rad + n_rad * tk
    ecc_anom = m.copy()
    # Newton on E - e sinE = M, each row stops at RTKLIB's tolerance
    active = np.ones(len(m), bool)
    for _ in range(_KEPLER_MAX_ITER):
        step = (ecc_anom - e * np.sin(ecc_anom) - m) / (1.0 - e * np.cos(ecc_anom))
        ecc_anom = np.where(active, ecc_anom - step, ecc_anom)
        active &= np.abs(step) > _KEPLER_TOL_RAD
        if not active.any():
            break
    sin_e, cos_e = np.sin(ecc_anom), np.cos(ecc_anom)
    e_dot = n_rad / (1.0 - e * cos_e)
    phi = np.arctan2(np.sqrt(1.0 - e**2) * sin_e, cos_e - e) + eph.omega_rad
    phi_dot = np.sqrt(1.0 - e**2) * e_dot / (1.0 - e * cos_e)
    s2, c2 = np.sin(2.0 * phi), np.cos(2.0 * phi)
    u = phi + eph.cus_rad * s2 + eph.cuc_rad * c2
    r = a * (1.0 - e * cos_e) + eph.crs_m * s2 + eph.crc_m * c2
    inc = eph.i0_rad + eph.idot_radps * tk + eph.cis_rad * s2 + eph.cic_rad * c2
    u_dot = phi_dot * (1.0 + 2.0 * (eph.cus_rad * c2 - eph.cuc_rad * s2))
    r_dot = a * e * sin_e * e_dot + 2.0 * phi_dot * (eph.crs_m * c2 - eph.crc_m * s2)
    inc_dot = eph.idot_radps + 2.0 * phi_dot * (eph.cis_rad * c2 - eph.cic_rad * s2)
    xo, yo = r * np.cos(u), r * np.sin(u)
    xo_dot = r_dot * np.cos(u) - yo * u_dot
    yo_dot = r_dot * np.sin(u) + xo * u_dot

    geo = np.zeros(len(t), bool)
    if letter == "C":  # BeiDou GEO: C01-C05 and C59-C63
        geo = (eph.prn <= 5) | (eph.prn >= 59)
    # longitude of the node: inertial-like for GEO (rotated below), Earth-fixed otherwise
    om_dot = np.where(geo, eph.omega_dot_radps, eph.omega_dot_radps - omge)
    om = eph.omega0_rad + om_dot * tk - omge * eph.toes_s
    so, co, ci, si = np.sin(om), np.cos(om), np.cos(inc), np.sin(inc)
    x = xo * co - yo * ci * so
    y = xo * so + yo * ci * co
    z = yo * si
    x_dot = xo_dot * co - yo_dot * ci * so + yo * si * inc_dot * so - om_dot * y
    y_dot = xo_dot * so + yo_dot * ci * co - yo * si * inc_dot * co + om_dot * x
    z_dot = yo_dot * si + yo * ci * inc_dot
    pos = np.stack([x, y, z], axis=1)
    vel = np.stack([x_dot, y_dot, z_dot], axis=1)
    if geo.any():
        pos[geo], vel[geo] = _bds_geo_rotation(pos[geo], vel[geo], tk[geo], omge)

    dtc = t - eph.toc_s
    rel = -2.0 * np.sqrt(mu * a) * e * sin_e / SPEED_OF_LIGHT_MPS**2
    rel_dot = -2.0 * np.sqrt(mu * a) * e * cos_e * e_dot / SPEED_OF_LIGHT_MPS**2
    clk = eph.af0_s + eph.af1_sps * dtc + eph.af2_sps2 * dtc**2 + rel
    drift = eph.af1_sps + 2.0 * eph.af2_sps2 * dtc + rel_dot
    bad = ~(a > 0.0)  # RTKLIB: A <= 0 means no orbit
    pos[bad] = np.nan
    clk = np.where(bad, np.nan, clk)
    return pos, vel, clk, drift


def _bds_geo_rotation(g: np.ndarray, g_dot: np.ndarray, tk: np.ndarray, omge: float):
    """BeiDou GEO: rs = Rz(omega_e tk) Rx(-5 deg) g (BDS-SIS-ICD 5.2.4.12), with its time derivative."""
    xg, yg, zg = g.T
    sin_t, cos_t = np.sin(omge * tk), np.cos(omge * tk)
    p = yg * _COS_5 + zg * _SIN_5
    pos = np.stack([xg * cos_t + p * sin_t, -xg * sin_t + p * cos_t, -yg * _SIN_5 + zg * _COS_5], axis=1)
    xd, yd, zd = g_dot.T
    pd = yd * _COS_5 + zd * _SIN_5
    vel = np.stack(
        [xd * cos_t + pd * sin_t + omge * pos[:, 1], -xd * sin_t + pd * cos_t - omge * pos[:, 0], -yd * _SIN_5 + zd * _COS_5],
        axis=1,
    )
    return pos, vel


def _glonass_deriv(x: np.ndarray, acc: np.ndarray) -> np.ndarray:
    """GLONASS equations of motion in PZ-90 (ICD 5.1 A.3.1.2, RTKLIB's corrected form)."""
    pos, vel = x[:, :3], x[:, 3:]
    r2 = np.einsum("ij,ij->i", pos, pos)
    r3 = r2 * np.sqrt(r2)
    w2 = OMEGA_EARTH_GLO_RADPS**2
    a = 1.5 * _J2_GLO * MU_GLO * _RE_GLO_M**2 / r2 / r3
    b = 5.0 * pos[:, 2] ** 2 / r2
    c = -MU_GLO / r3 - a * (1.0 - b)
    d = np.empty_like(x)
    d[:, :3] = vel
    d[:, 3] = (c + w2) * pos[:, 0] + 2.0 * OMEGA_EARTH_GLO_RADPS * vel[:, 1] + acc[:, 0]
    d[:, 4] = (c + w2) * pos[:, 1] - 2.0 * OMEGA_EARTH_GLO_RADPS * vel[:, 0] + acc[:, 1]
    d[:, 5] = (c - 2.0 * a) * pos[:, 2] + acc[:, 2]
    return d


def _glonass(eph: GlonassEphemeris, t: np.ndarray):
    """RK4 integration from toe in 60 s steps, then the remainder (RTKLIB geph2pos)."""
    dt = t - eph.toe_s
    x = np.concatenate([eph.pos_m, eph.vel_mps], axis=1)
    acc = eph.acc_mps2
    remaining = dt.copy()
    while True:
        active = np.abs(remaining) > 1e-9
        if not active.any():
            break
        h = np.where(np.abs(remaining) < _GLO_STEP_S, remaining, np.sign(remaining) * _GLO_STEP_S)
        h = np.where(active, h, 0.0)[:, None]
        k1 = _glonass_deriv(x, acc)
        k2 = _glonass_deriv(x + k1 * h / 2.0, acc)
        k3 = _glonass_deriv(x + k2 * h / 2.0, acc)
        k4 = _glonass_deriv(x + k3 * h, acc)
        x = x + (k1 + 2.0 * k2 + 2.0 * k3 + k4) * h / 6.0
        remaining = remaining - h[:, 0]
    clk = eph.minus_taun_s + eph.gamman * dt
    return x[:, :3].copy(), x[:, 3:].copy(), clk, eph.gamman.astype(float).copy()
