"""RINEX 3.03 writers: observations (code, phase, Doppler, C/N0, LLI) and Kepler broadcast ephemerides.

What :func:`fgnlos.gnss.rinex_obs.read_obs` and
:func:`fgnlos.gnss.rinex_nav.read_nav` read back (RINEX 3.03 section 5 and
appendix tables A2-A3 / A13-A14): fixed-width fields, observation values
F14.3 followed by the LLI and signal-strength digits, ephemeris values
D19.12 (written as ``%19.12E``: 13 significant digits).

Resolution on disk: code 1 mm, phase 0.001 cycle, Doppler 0.001 Hz, C/N0
0.001 dB-Hz, epoch 0.1 us; ephemeris values to 13 significant digits.
:func:`d19` returns the value exactly as a reader will see it, so that a
writer can compensate one rounded field with another (e.g. a rounded
sqrt(A) by Delta n).
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .constants import BDT_MINUS_GPST_S, SECONDS_PER_WEEK
from .gpstime import GPS_EPOCH

# observation types written per system (primary band): code, phase, Doppler, C/N0
OBS_TYPES = {"G": ("C1C", "L1C", "D1C", "S1C"), "C": ("C2I", "L2I", "D2I", "S2I"),
             "E": ("C1C", "L1C", "D1C", "S1C"), "J": ("C1C", "L1C", "D1C", "S1C")}
_BDS_WEEK0 = 1356  # GPS week of the BDT origin


def d19(v: float) -> float:
    """The value a reader gets back from the D19.12 field written for ``v``."""
    return float(f"{float(v):19.12E}")


def _f19(v: float) -> str:
    s = f"{float(v):19.12E}"
    if len(s) != 19:
        raise ValueError(f"value {v!r} does not fit a D19.12 field")
    return s


def _label(text: str, label: str) -> str:
    return f"{text:<60.60}{label:<20}"


def _calendar(t_gps_s: float, resolution_s: float = 1e-7):
    """GPS seconds -> (y, mo, d, h, mi, seconds float) with the fraction rounded to ``resolution_s``."""
    whole = np.floor(t_gps_s)
    frac = round((t_gps_s - whole) / resolution_s) * resolution_s
    if frac >= 1.0:
        whole, frac = whole + 1.0, frac - 1.0
    c = GPS_EPOCH + _dt.timedelta(seconds=int(whole))
    return c.year, c.month, c.day, c.hour, c.minute, c.second + frac


def _obs_field(v: float, lli: int = 0, ssi: int = 0) -> str:
    if not np.isfinite(v):
        return " " * 16
    s = f"{v:14.3f}"
    if len(s) != 14:
        raise ValueError(f"observation {v!r} does not fit F14.3")
    return s + (str(int(lli)) if lli else " ") + (str(int(ssi)) if ssi else " ")


def signal_strength_digit(cn0_dbhz):
    """RINEX 3 signal strength indicator 1-9 from C/N0 (section 5.7: 1 < 12 dB-Hz ... 9 >= 54 dB-Hz)."""
    c = np.asarray(cn0_dbhz, float)
    return np.where(np.isfinite(c), np.clip(np.floor(c / 6.0), 1, 9), 0).astype(int)


@dataclass
class ObsRows:
    """Observation rows to write, epoch-major (rows of one epoch together, epochs in time order)."""

    epoch_time_s: np.ndarray  # (n_epochs,) receiver time of each epoch, GPS seconds
    epoch_idx: np.ndarray  # (n,)
    sat: np.ndarray  # (n,) RINEX ids
    code_m: np.ndarray
    phase_cyc: np.ndarray
    doppler_hz: np.ndarray
    cn0_dbhz: np.ndarray
    lli: np.ndarray  # (n,) int, loss-of-lock bits of the phase


def write_obs(path, rows: ObsRows, approx_pos_ecef_m=None, marker: str = "FGNLOS", comments=()) -> Path:
    """Write a mixed RINEX 3.03 observation file (GPS time) of ``rows``."""
    path = Path(path)
    sysl = np.asarray(rows.sat).astype("<U1")
    systems = [s for s in ("G", "C", "E", "J") if np.any(sysl == s)]
    unknown = sorted(set(sysl.tolist()) - set(OBS_TYPES))
    if unknown:
        raise ValueError(f"write_obs: no observation types for system(s) {unknown}")
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d %H%M%S UTC")
    head = [_label(f"{3.03:9.2f}{'':11}{'OBSERVATION DATA':<20}{'M':<20}", "RINEX VERSION / TYPE"),
            _label(f"{'fgnlos record':<20}{'fgnlos':<20}{now:<20}", "PGM / RUN BY / DATE")]
    head += [_label(c, "COMMENT") for c in comments]
    head += [_label(marker, "MARKER NAME"), _label("simulated", "MARKER TYPE"),
             _label(f"{'fgnlos':<20}{'fgnlos':<40}", "OBSERVER / AGENCY"),
             _label(f"{'0':<20}{'FGNLOS SIM':<20}{'1':<20}", "REC # / TYPE / VERS"),
             _label(f"{'0':<20}{'FGNLOS SIM':<20}", "ANT # / TYPE")]
    x = np.zeros(3) if approx_pos_ecef_m is None else np.asarray(approx_pos_ecef_m, float)
    head.append(_label(f"{x[0]:14.4f}{x[1]:14.4f}{x[2]:14.4f}", "APPROX POSITION XYZ"))
    head.append(_label(f"{0.0:14.4f}{0.0:14.4f}{0.0:14.4f}", "ANTENNA: DELTA H/E/N"))
    for s in systems:
        types = OBS_TYPES[s]
        head.append(_label(f"{s}  {len(types):3d} " + " ".join(types), "SYS / # / OBS TYPES"))
    y, mo, d, h, mi, sec = _calendar(float(rows.epoch_time_s[0]))
    head.append(_label(f"{y:6d}{mo:6d}{d:6d}{h:6d}{mi:6d}{sec:13.7f}     GPS", "TIME OF FIRST OBS"))
    y, mo, d, h, mi, sec = _calendar(float(rows.epoch_time_s[-1]))
    head.append(_label(f"{y:6d}{mo:6d}{d:6d}{h:6d}{mi:6d}{sec:13.7f}     GPS", "TIME OF LAST OBS"))
    head.append(_label("", "END OF HEADER"))
    out = [ln.rstrip() if ln.strip() == "END OF HEADER" else ln for ln in head]
    ep = np.asarray(rows.epoch_idx)
    bounds = np.searchsorted(ep, np.arange(len(rows.epoch_time_s) + 1))
    if np.any(np.diff(ep) < 0):
        raise ValueError("write_obs: rows must be grouped by epoch in time order")
    ssi = signal_strength_digit(rows.cn0_dbhz)
    for k, t in enumerate(rows.epoch_time_s):
        r0, r1 = bounds[k], bounds[k + 1]
        y, mo, d, h, mi, sec = _calendar(float(t))
        out.append(f"> {y:4d} {mo:02d} {d:02d} {h:02d} {mi:02d}{sec:11.7f}  0{r1 - r0:3d}")
        for r in range(r0, r1):
            out.append(f"{rows.sat[r]}" + _obs_field(rows.code_m[r], 0, ssi[r]) + _obs_field(rows.phase_cyc[r], rows.lli[r], ssi[r])
                       + _obs_field(rows.doppler_hz[r], 0, ssi[r]) + _obs_field(rows.cn0_dbhz[r]))
    path.write_text("\n".join(out) + "\n")
    return path


@dataclass
class KeplerRecord:
    """One GPS LNAV / BeiDou D1 broadcast record (RINEX 3 field names, SI units, GPS time for ``toc_gps_s``)."""

    sat: str
    toc_gps_s: float  # clock reference time [GPS s]; BeiDou records are written in BDT (toc - 14 s)
    af0_s: float
    af1_sps: float
    af2_sps2: float
    iode: int
    crs_m: float
    delta_n_radps: float
    m0_rad: float
    cuc_rad: float
    ecc: float
    cus_rad: float
    sqrt_a: float
    toes_s: float  # toe, seconds of the system's week (GPS week / BDT week)
    cic_rad: float
    omega0_rad: float
    cis_rad: float
    i0_rad: float
    crc_m: float
    omega_rad: float
    omega_dot_radps: float
    idot_radps: float
    week: int  # GPS week, or BDT week for BeiDou
    accuracy_m: float = 2.0
    health: int = 0
    tgd1_s: float = 0.0
    tgd2_s: float = 0.0  # BeiDou TGD2
    iodc: int = 0  # GPS IODC / BeiDou AODC
    ttr_s: float = 0.0  # transmission time, seconds of the week
    fit_h: float = 4.0


def _nav_record(r: KeplerRecord) -> list[str]:
    s = r.sat[0]
    t_cal = r.toc_gps_s + (BDT_MINUS_GPST_S if s == "C" else 0.0)  # BDT = GPST - 14 s
    y, mo, d, h, mi, sec = _calendar(t_cal, 1.0)
    first = f"{r.sat} {y:4d} {mo:02d} {d:02d} {h:02d} {mi:02d} {int(round(sec)):02d}" + "".join(
        _f19(v) for v in (r.af0_s, r.af1_sps, r.af2_sps2))
    if s == "C":
        orbit = [(r.iode, r.crs_m, r.delta_n_radps, r.m0_rad), (r.cuc_rad, r.ecc, r.cus_rad, r.sqrt_a),
                 (r.toes_s, r.cic_rad, r.omega0_rad, r.cis_rad), (r.i0_rad, r.crc_m, r.omega_rad, r.omega_dot_radps),
                 (r.idot_radps, 0.0, r.week, 0.0), (r.accuracy_m, r.health, r.tgd1_s, r.tgd2_s), (r.ttr_s, r.iodc)]
    else:
        orbit = [(r.iode, r.crs_m, r.delta_n_radps, r.m0_rad), (r.cuc_rad, r.ecc, r.cus_rad, r.sqrt_a),
                 (r.toes_s, r.cic_rad, r.omega0_rad, r.cis_rad), (r.i0_rad, r.crc_m, r.omega_rad, r.omega_dot_radps),
                 (r.idot_radps, 1.0, r.week, 0.0), (r.accuracy_m, r.health, r.tgd1_s, r.iodc), (r.ttr_s, r.fit_h)]
    return [first] + ["    " + "".join(_f19(v) for v in vals) for vals in orbit]


def write_nav(path, records: list[KeplerRecord], iono_alpha=None, iono_beta=None, leap_seconds: int | None = None,
              comments=()) -> Path:
    """Write a mixed RINEX 3.03 navigation file of Kepler records (GPS / BeiDou)."""
    path = Path(path)
    now = _dt.datetime.now(_dt.timezone.utc).strftime("%Y%m%d %H%M%S UTC")
    head = [_label(f"{3.03:9.2f}{'':11}{'N: GNSS NAV DATA':<20}{'M: MIXED':<20}", "RINEX VERSION / TYPE"),
            _label(f"{'fgnlos record':<20}{'fgnlos':<20}{now:<20}", "PGM / RUN BY / DATE")]
    head += [_label(c, "COMMENT") for c in comments]
    if iono_alpha is not None and iono_beta is not None:
        for key, vals in (("GPSA", iono_alpha), ("GPSB", iono_beta)):
            head.append(_label(f"{key} " + "".join(f"{float(v):12.4E}" for v in vals), "IONOSPHERIC CORR"))
    if leap_seconds is not None:
        head.append(_label(f"{int(leap_seconds):6d}", "LEAP SECONDS"))
    head.append(f"{'':60}END OF HEADER")
    body = []
    for r in sorted(records, key=lambda r: (r.sat[0] != "G", r.sat, r.toc_gps_s)):
        body += _nav_record(r)
    path.write_text("\n".join(head + body) + "\n")
    return path


def gps_week_of(t_gps_s: float) -> int:
    return int(np.floor(t_gps_s / SECONDS_PER_WEEK))


def bdt_week_sow(t_gps_s: float) -> tuple[int, float]:
    """(BDT week, BDT seconds of week) of a GPS time."""
    t = t_gps_s + BDT_MINUS_GPST_S - _BDS_WEEK0 * SECONDS_PER_WEEK
    w = int(np.floor(t / SECONDS_PER_WEEK))
    return w, t - w * SECONDS_PER_WEEK
