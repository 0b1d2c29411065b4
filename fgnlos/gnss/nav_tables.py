"""Broadcast-ephemeris tables: one dataclass of numpy arrays per system.

Filled by :func:`fgnlos.gnss.rinex_nav.read_nav` (import them from there);
consumed, vectorised, by :func:`fgnlos.gnss.orbits.satellite_states`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np

__all__ = ["NavData", "KeplerEphemeris", "GlonassEphemeris"]


@dataclass
class KeplerEphemeris:
    """Keplerian broadcast ephemerides of one system (GPS, BeiDou, Galileo, QZSS).

    One row per record. Times ``toe_s``/``toc_s``/``ttr_s`` are GPS seconds since
    the GPS epoch (BeiDou converted from BDT). ``toes_s`` is the toe as written
    (seconds of the system's own week: BDT for BeiDou), needed by the
    longitude-of-node term ``-omega_e * toes`` of the orbit equations.
    """

    sat: np.ndarray  # (n,) '<U3'
    prn: np.ndarray  # (n,) int
    toe_s: np.ndarray  # (n,) GPS seconds
    toc_s: np.ndarray  # (n,) GPS seconds
    ttr_s: np.ndarray  # (n,) transmission time of message, GPS seconds
    toes_s: np.ndarray  # (n,) toe [s of the system week]
    week: np.ndarray  # (n,) week as written (GPS/GAL week, BDT week for BeiDou)
    sqrt_a: np.ndarray  # sqrt(semi-major axis) [sqrt(m)]
    ecc: np.ndarray  # eccentricity
    i0_rad: np.ndarray
    omega0_rad: np.ndarray  # longitude of ascending node at weekly epoch
    omega_rad: np.ndarray  # argument of perigee
    m0_rad: np.ndarray
    delta_n_radps: np.ndarray
    omega_dot_radps: np.ndarray
    idot_radps: np.ndarray
    crc_m: np.ndarray
    crs_m: np.ndarray
    cuc_rad: np.ndarray
    cus_rad: np.ndarray
    cic_rad: np.ndarray
    cis_rad: np.ndarray
    af0_s: np.ndarray
    af1_sps: np.ndarray
    af2_sps2: np.ndarray
    tgd1_s: np.ndarray  # GPS/QZS TGD, BeiDou TGD1 (B1/B3), Galileo BGD E5a/E1
    tgd2_s: np.ndarray  # BeiDou TGD2 (B2/B3), Galileo BGD E5b/E1, else 0
    iode: np.ndarray  # (n,) int: IODE (GPS/QZS), IODnav (GAL), AODE (BDS)
    iodc: np.ndarray  # (n,) int: IODC (GPS/QZS), AODC (BDS), -1 for Galileo
    health: np.ndarray  # (n,) int SV health word as written
    codes: np.ndarray  # (n,) int: L2 codes (GPS/QZS), data-source bits (GAL), 0 (BDS)
    accuracy_m: np.ndarray  # URA / SISA / URA [m]
    fit_h: np.ndarray  # fit interval [h] (GPS/QZS; 0 when blank), else 0
    line: np.ndarray  # (n,) 1-based line of the record in its file
    file_idx: np.ndarray  # (n,) index into NavData.paths

    def __len__(self) -> int:
        return len(self.sat)

    def take(self, idx) -> "KeplerEphemeris":
        return type(self)(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})


@dataclass
class GlonassEphemeris:
    """GLONASS broadcast ephemerides: PZ-90 state vectors at ``toe_s``.

    ``toe_s`` is the record epoch (UTC(SU) on a 15-minute grid, as RTKLIB
    rounds it) converted to GPS seconds; ``tof_s`` the message frame time.
    """

    sat: np.ndarray  # (n,) '<U3'
    prn: np.ndarray  # (n,) slot number
    toe_s: np.ndarray  # (n,) GPS seconds
    tof_s: np.ndarray  # (n,) GPS seconds
    minus_taun_s: np.ndarray  # (n,) -tau_n as written [s] (clock = -tau_n + gamma_n * dt)
    gamman: np.ndarray  # (n,) relative frequency bias gamma_n [s/s]
    pos_m: np.ndarray  # (n,3) PZ-90 ECEF position at toe [m]
    vel_mps: np.ndarray  # (n,3) [m/s]
    acc_mps2: np.ndarray  # (n,3) luni-solar acceleration [m/s^2]
    health: np.ndarray  # (n,) int Bn (0 = healthy)
    freq_num: np.ndarray  # (n,) int frequency channel number k (-7..+6)
    age_d: np.ndarray  # (n,) age of operational information E_n [days]
    iode: np.ndarray  # (n,) int tb index of the day (as RTKLIB) for diagnostics
    line: np.ndarray
    file_idx: np.ndarray

    def __len__(self) -> int:
        return len(self.sat)

    def take(self, idx) -> "GlonassEphemeris":
        return type(self)(**{f.name: getattr(self, f.name)[idx] for f in fields(self)})


@dataclass
class NavData:
    """Broadcast navigation data merged from one or more RINEX 3 files.

    Ephemeris tables per system (``None`` when the system is absent), header
    ionosphere coefficients (4-vectors [s, s/rad, s/rad^2, s/rad^3] and
    [s, s/rad, ...] as written, or ``None``) and the covered time span.
    """

    paths: list[str]
    gps: KeplerEphemeris | None = None
    bds: KeplerEphemeris | None = None
    gal: KeplerEphemeris | None = None
    qzs: KeplerEphemeris | None = None
    glo: GlonassEphemeris | None = None
    iono_gps_alpha: np.ndarray | None = None  # Klobuchar alpha0..3 (GPSA)
    iono_gps_beta: np.ndarray | None = None  # Klobuchar beta0..3 (GPSB)
    iono_bds_alpha: np.ndarray | None = None  # BDSA
    iono_bds_beta: np.ndarray | None = None  # BDSB
    iono_gal: np.ndarray | None = None  # NeQuick ai0, ai1, ai2 (GAL)
    leap_seconds: int | None = None  # GPST - UTC [s] from a header (BeiDou files' BDT-UTC converted)
    t_first_s: float = np.nan  # earliest toe/toc of any record, GPS seconds
    t_last_s: float = np.nan  # latest toe/toc of any record, GPS seconds
    warnings: list = field(default_factory=list)  # one line each, naming file:line

    @property
    def systems(self) -> tuple[str, ...]:
        """RINEX letters of the systems with at least one record, e.g. ('G', 'C')."""
        pairs = (("G", self.gps), ("R", self.glo), ("E", self.gal), ("C", self.bds), ("J", self.qzs))
        return tuple(s for s, tab in pairs if tab is not None and len(tab) > 0)

    @property
    def time_span_s(self) -> tuple[float, float]:
        """(first, last) ephemeris reference time of the records, GPS seconds."""
        return (self.t_first_s, self.t_last_s)

    def table(self, system: str) -> KeplerEphemeris | GlonassEphemeris | None:
        """Ephemeris table of a RINEX system letter ('G', 'C', 'E', 'J', 'R')."""
        return {"G": self.gps, "C": self.bds, "E": self.gal, "J": self.qzs, "R": self.glo}.get(system)

    def glonass_frequency_number(self, sat: str) -> int:
        """Frequency channel k of a GLONASS satellite ('R07'), from its latest record.

        Raises KeyError when the file holds no record of that satellite.
        """
        g = self.glo
        idx = np.flatnonzero(g.sat == sat) if g is not None else np.array([], int)
        if idx.size == 0:
            raise KeyError(f"no GLONASS ephemeris for {sat!r}")
        return int(g.freq_num[idx[np.argmax(g.toe_s[idx])]])

    @property
    def glo_freq_num(self) -> dict:
        """{'R05': frequency channel k} (the ObsData.glo_freq_num convention)."""
        g = self.glo
        if g is None:
            return {}
        order = np.argsort(g.toe_s, kind="stable")  # later records override earlier ones
        return {str(s): int(k) for s, k in zip(g.sat[order], g.freq_num[order])}
