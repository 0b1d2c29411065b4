"""The simulator's built-in sky as broadcast ephemerides, and the satellite clocks a recording states.

:mod:`fgnlos.sim.constellation` moves its satellites on circular Kepler
orbits. Each is exactly a broadcast orbit with e = 0, omega = 0, no
harmonic terms and no IDOT, so :func:`nominal_records` writes records that
:func:`fgnlos.gnss.orbits.satellite_states` (IS-GPS-200 / BDS-SIS-ICD)
turns back into the same positions (to ~0.1 mm: 13 significant digits per
field, with Delta n absorbing the rounding of sqrt(A)):

* node: the built-in longitude of the node is ``raan - w_gps (t - T_REF)``;
  the broadcast one is ``Omega0 + (OmegaDot - w_e) tk - w_e toe``, with
  ``w_e`` the system's Earth rate (BeiDou's CGCS2000 rate differs from
  WGS-84's by 1.5e-14 rad/s, 2 cm over a week): ``OmegaDot = w_e - w_gps``
  and ``Omega0 = raan - w_gps (toe - T_REF) + w_e toe``;
* argument of latitude: ``M0 = u0 + n (toe - T_REF)``;
* BeiDou GEO (C01-C05, fixed over their longitude): the ICD rotates the
  orbit by ``Rz(w_e tk) Rx(-5 deg)``; an orbit inclined 5 deg with a
  constant node at 180 deg, ``M0 = lon + 180 deg`` and mean motion ``w_e``
  stays over ``lon``.

Records are written every 2 h (GPS) / 1 h (BeiDou) over the drive, as the
systems broadcast them, each reproducing the same orbit and clock.

Satellite clocks (:func:`satellite_clocks`): the in-memory simulator's
pseudoranges carry none (``RangeTable.sat_clock_s`` = 0, as if already
corrected). A recording states a clock per satellite (af0 within +-0.3 ms,
af1 within +-1e-11, GPS TGD / BeiDou TGD1 within +-10 ns, drawn from the
seed's own stream) and removes it from the written code, so that the real
drive's correction ``P + c (dt_sat - TGD)`` gives back the simulator's range.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.gnss.constants import OMEGA_EARTH_BDS_RADPS, OMEGA_EARTH_RADPS, SECONDS_PER_WEEK
from fgnlos.gnss.rinex_write import KeplerRecord, bdt_week_sow, d19

from .constellation import ORBITS, T_REF_GPS_S

GEO_TILT_RAD = np.deg2rad(5.0)
_STEP_S = {"G": 7200.0, "C": 3600.0}


def _wrap(x: float) -> float:
    return float(np.mod(x + np.pi, 2 * np.pi) - np.pi)


@dataclass
class SatClocks:
    """Broadcast clock polynomial per satellite, referred to ``t_ref_s`` [GPS s]."""

    sats: np.ndarray
    af0_s: np.ndarray
    af1_sps: np.ndarray
    tgd_s: np.ndarray
    t_ref_s: float

    def clock_s(self, sats, t_gps_s) -> tuple[np.ndarray, np.ndarray]:
        """(offset [s], drift [s/s]) of satellites ``sats`` at ``t_gps_s`` (as the broadcast polynomial gives it)."""
        i = np.searchsorted(self.sats, np.asarray(sats))
        return self.af0_s[i] + self.af1_sps[i] * (np.asarray(t_gps_s, float) - self.t_ref_s), self.af1_sps[i]

    def tgd(self, sats) -> np.ndarray:
        return self.tgd_s[np.searchsorted(self.sats, np.asarray(sats))]


def satellite_clocks(sats, seed: int, t_ref_s: float) -> SatClocks:
    """Per-satellite clocks from the seed's own stream (module docstring)."""
    sats = np.array(sorted(np.asarray(sats).tolist()), dtype="<U3")
    rng = np.random.default_rng([int(seed), 13])
    n = len(sats)
    af0 = rng.uniform(-3e-4, 3e-4, n)
    af1 = rng.uniform(-1e-11, 1e-11, n)
    tgd = rng.uniform(-1e-8, 1e-8, n)
    # the written fields are what the reader sees: keep exactly those
    af0 = np.array([d19(v) for v in af0])
    af1 = np.array([d19(v) for v in af1])
    tgd = np.array([d19(v) for v in tgd])
    return SatClocks(sats, af0, af1, tgd, float(t_ref_s))


def _toes(sysl: str, t0_s: float, t1_s: float) -> list[float]:
    """Reference times (GPS s) on the system's broadcast grid covering [t0, t1]."""
    step = _STEP_S[sysl]
    if sysl == "C":
        w, sow = bdt_week_sow(t0_s)
        first = t0_s - (sow - np.floor(sow / step) * step)
    else:
        first = np.floor(t0_s / step) * step
    out = [float(first)]
    while out[-1] < t1_s:
        out.append(out[-1] + step)
    return out


def nominal_records(sats, t0_s: float, t1_s: float, clocks: SatClocks | None = None) -> list[KeplerRecord]:
    """Broadcast records reproducing the built-in orbits of ``sats`` over [t0_s, t1_s] (module docstring)."""
    recs = []
    for sat in sorted(np.asarray(sats).tolist()):
        a, inc, raan, u0, mu = ORBITS[sat]
        sysl = sat[0]
        w_e = OMEGA_EARTH_BDS_RADPS if sysl == "C" else OMEGA_EARTH_RADPS
        sqrt_a = d19(np.sqrt(a))
        n_kepler = np.sqrt(mu / sqrt_a**6)
        for j, toe in enumerate(_toes(sysl, t0_s, t1_s)):
            if sysl == "C":
                week, toes = bdt_week_sow(toe)
            else:
                week = int(np.floor(toe / SECONDS_PER_WEEK))
                toes = toe - week * SECONDS_PER_WEEK
            dt_ref = toe - T_REF_GPS_S
            geo = sysl == "C" and inc == 0.0
            if geo:
                n_target, i0, odot = w_e, GEO_TILT_RAD, 0.0
                omega0 = _wrap(np.pi + w_e * toes)
                m0 = _wrap(raan + np.pi)
            else:
                n_target = np.sqrt(mu / a**3)
                i0, odot = inc, w_e - OMEGA_EARTH_RADPS
                omega0 = _wrap(raan - OMEGA_EARTH_RADPS * dt_ref + w_e * toes)
                m0 = _wrap(u0 + n_target * dt_ref)
            af0, af1, tgd = 0.0, 0.0, 0.0
            if clocks is not None:
                c0, c1 = clocks.clock_s([sat], toe)
                af0, af1, tgd = d19(c0[0]), float(c1[0]), float(clocks.tgd([sat])[0])
            recs.append(KeplerRecord(
                sat=sat, toc_gps_s=toe, af0_s=af0, af1_sps=af1, af2_sps2=0.0, iode=j % 256, crs_m=0.0,
                delta_n_radps=d19(n_target - n_kepler), m0_rad=m0, cuc_rad=0.0, ecc=0.0, cus_rad=0.0, sqrt_a=sqrt_a,
                toes_s=toes, cic_rad=0.0, omega0_rad=omega0, cis_rad=0.0, i0_rad=i0, crc_m=0.0, omega_rad=0.0,
                omega_dot_radps=odot, idot_radps=0.0, week=int(week), tgd1_s=tgd, iodc=j % 256,
                ttr_s=toes - 30.0))
    return recs


class BuiltinSky:
    """The built-in sky as a recording states it: nominal orbits plus :class:`SatClocks`."""

    def __init__(self, clocks: SatClocks):
        self.clocks = clocks

    def at(self, sats, t_gps_s):
        """(position (n,3), clock [s], clock drift [s/s], group delay [s]) at transmit times ``t_gps_s``."""
        from .constellation import builtin_satellite_states

        c, d = self.clocks.clock_s(sats, t_gps_s)
        return builtin_satellite_states(sats, t_gps_s).pos_ecef_m, c, d, self.clocks.tgd(sats)


class NavSky:
    """A broadcast-ephemeris sky (``sim.nav``): orbits, clocks and group delays of the files themselves."""

    def __init__(self, nav):
        self.nav = nav

    def at(self, sats, t_gps_s):
        from fgnlos.gnss.orbits import satellite_states

        st = satellite_states(self.nav, np.asarray(sats), np.asarray(t_gps_s, float))
        return st.pos_ecef_m, st.clock_s, st.clock_drift_sps, st.group_delay_s
