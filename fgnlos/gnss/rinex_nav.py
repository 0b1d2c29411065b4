"""RINEX navigation reader: broadcast ephemerides into per-system numpy tables.

Reads RINEX 3.00-3.05 navigation files (single-system or mixed 'M', e.g.
``BRDC00WRD_R_...MN.rnx``), RINEX 4.00-4.02 files (their LNAV, I/NAV, F/NAV,
D1/D2 and FDMA frames and Klobuchar ION frames; CNAV and the other new
messages are skipped) and RINEX 2.00-2.12 GPS (``.YYn``), GLONASS
(``.YYg``) and SBAS (``.YYh``, skipped) files, plain or compressed (gzip,
.Z, bz2, zip), several merged into one :class:`NavData`. RINEX 2 records are
rewritten into the RINEX 3 layout by :mod:`fgnlos.gnss.rinex2` and decoded
by the same code. Records kept: GPS LNAV, QZSS LNAV, Galileo
I/NAV and F/NAV (with their data-source bits), BeiDou D1/D2 and GLONASS;
SBAS and NavIC records are skipped. The field layout and the time-scale
handling follow RTKLIB ``rinex.c`` (``decode_eph``/``decode_geph``), so that
:func:`fgnlos.gnss.orbits.satellite_states` can be checked against RTKLIB
to the millimetre.

Hand-written on purpose: georinex returns NaN for every record of a file with
blank 19-character fields (the shared ``hksc1180.19b``), and it is ~100x
slower; the format is fixed-width and small.

Times are converted at read time to GPS seconds since the GPS epoch:
BeiDou epochs/toe are in BDT (= GPST - 14 s); GLONASS epochs are UTC(SU)
(UTC + 3 h is not used in RINEX), converted with the leap-second table of
:mod:`fgnlos.gnss.gpstime`.
"""

from __future__ import annotations

import datetime as _dt
from dataclasses import fields
from pathlib import Path
from typing import Sequence

import numpy as np

from fgnlos.errors import InputError

from . import rinex2
from .compressed import read_rinex_text
from .constants import BDT_MINUS_GPST_S, SECONDS_PER_WEEK
from .gpstime import calendar_to_gps_s, leap_seconds_at_utc
from .nav_tables import GlonassEphemeris, KeplerEphemeris, NavData

__all__ = ["NavData", "KeplerEphemeris", "GlonassEphemeris", "read_nav"]

# GPS week of the BeiDou epoch (2006-01-01 00:00:00 BDT = GPS week 1356, TOW 14 s)
_BDS_WEEK0 = 1356
# Number of lines of one record (epoch line included), per system letter
_RECORD_LINES = {"G": 8, "J": 8, "E": 8, "C": 8, "I": 8, "R": 4, "S": 4}


# --------------------------------------------------------------------------- parsing

_MAX_ABS_VALUE = 1e15


def _num(text: str, path: str, line_no: int, what: str) -> float:
    """One fixed-width RINEX number; blank is 0.0 (RINEX 3 'spare' fields)."""
    s = text.strip()
    if not s:
        return 0.0
    try:
        v = float(s.replace("D", "E").replace("d", "e"))
    except ValueError:
        raise InputError(path, f"garbled number {s!r} in {what}", line_no) from None
    # 'nan', 'inf' and overflowing exponents parse as floats but are never
    # broadcast values; no ephemeris quantity comes near 1e15 in magnitude
    # (the largest, GLONASS positions in km and toe in s, are below 1e8).
    if not abs(v) < _MAX_ABS_VALUE:
        raise InputError(path, f"number {s!r} out of range in {what}", line_no)
    return v


def _int(text: str, path: str, line_no: int, what: str) -> int:
    try:
        return int(text)
    except ValueError:
        raise InputError(path, f"garbled {what} {text.strip()!r}", line_no) from None


def _parse_header(lines: list[str], path: str, out: dict) -> tuple[int, float, str]:
    """Parse the header; returns (index of first data line, version, file system)."""
    if not lines:
        raise InputError(path, "empty file, not a RINEX navigation file", 1)
    first = lines[0]
    if "RINEX VERSION / TYPE" not in first[60:]:
        raise InputError(path, "not a RINEX file: first line lacks 'RINEX VERSION / TYPE'", 1)
    try:
        version = float(first[:9])
    except ValueError:
        raise InputError(path, f"garbled RINEX version {first[:9].strip()!r}", 1) from None
    ftype = first[20:21]
    if 2.0 <= version < 3.0:
        if ftype not in rinex2.NAV_SYSTEM_OF_TYPE:
            kind = {"O": "an observation", "M": "a meteorological"}.get(ftype, f"a type '{ftype}'")
            raise InputError(path, f"{kind} file, not a RINEX 2 navigation file (type 'N', 'G' or 'H')", 1)
        fsys = rinex2.NAV_SYSTEM_OF_TYPE[ftype]
    else:
        if ftype != "N":
            kind = {"O": "an observation", "M": "a meteorological", "G": "a RINEX 2 GLONASS navigation"}.get(ftype, f"a type '{ftype}'")
            raise InputError(path, f"{kind} file, not a RINEX 3 navigation file (type 'N')", 1)
        if not 3.0 <= version < 4.1:
            raise InputError(path, f"RINEX version {version:.2f} not supported (2.00-2.12, 3.00-3.05, 4.00-4.02)", 1)
        fsys = first[40:41].strip() or "G"
    for i, ln in enumerate(lines[1:], start=1):
        label = ln[60:80].strip()
        if label == "END OF HEADER" or (ln.rstrip().endswith("END OF HEADER") and len(ln.rstrip()) < 80):
            return i + 1, version, fsys
        if label == "IONOSPHERIC CORR":
            key = ln[:4].strip()
            vals = np.array([_num(ln[5 + 12 * k : 17 + 12 * k], path, i + 1, "IONOSPHERIC CORR") for k in range(4)])
            name = {"GPSA": "iono_gps_alpha", "GPSB": "iono_gps_beta", "BDSA": "iono_bds_alpha", "BDSB": "iono_bds_beta"}.get(key)
            if name:
                out.setdefault(name, vals)
            elif key == "GAL":
                out.setdefault("iono_gal", vals[:3])
        elif label in ("ION ALPHA", "ION BETA"):  # RINEX 2 GPS: 2X, 4D12.4
            vals = np.array([_num(ln[2 + 12 * k : 14 + 12 * k], path, i + 1, label) for k in range(4)])
            out.setdefault("iono_gps_alpha" if label == "ION ALPHA" else "iono_gps_beta", vals)
        elif label == "LEAP SECONDS":
            ls = _int(ln[0:6], path, i + 1, "LEAP SECONDS")
            # RINEX 3.02 BeiDou-only files (and 3.04's 'BDS' identifier) give BDT-UTC
            is_bdt = fsys == "C" or ln[24:27] == "BDS"
            out.setdefault("leap_seconds", ls - int(BDT_MINUS_GPST_S) if is_bdt else ls)
    raise InputError(path, "no 'END OF HEADER' line", len(lines))


def _epoch_fields(ln: str, path: str, line_no: int):
    """Satellite id and calendar epoch of a record's first line."""
    sat = ln[0:3].replace(" ", "0")
    prn = _int(ln[1:3], path, line_no, "satellite number")
    parts = ln[4:23].split()
    if len(parts) != 6:
        raise InputError(path, f"garbled epoch {ln[4:23].strip()!r}", line_no)
    y, mo, d, h, mi, s = (_int(p, path, line_no, "epoch") for p in parts)
    try:
        _dt.datetime(y, mo, d, h, mi, s)
    except ValueError as err:
        raise InputError(path, f"invalid epoch {ln[4:23].strip()!r}: {err}", line_no) from None
    return sat, prn, (y, mo, d, h, mi, s)


def _record_values(rec: list[str], first_line: int, path: str) -> list[float]:
    """All numbers of a record: 3 on the epoch line, 4 per broadcast-orbit line."""
    vals = [_num(rec[0][23 + 19 * k : 42 + 19 * k], path, first_line, "SV clock field") for k in range(3)]
    for j, ln in enumerate(rec[1:], start=1):
        vals.extend(_num(ln[4 + 19 * k : 23 + 19 * k], path, first_line + j, f"broadcast orbit {j}") for k in range(4))
    return vals


def _adjweek(t_s: float, ref_s: float) -> float:
    """Put a week-ambiguous time within half a week of a reference (RTKLIB adjweek)."""
    dt = t_s - ref_s
    if dt < -SECONDS_PER_WEEK / 2:
        return t_s + SECONDS_PER_WEEK
    if dt > SECONDS_PER_WEEK / 2:
        return t_s - SECONDS_PER_WEEK
    return t_s


def _kepler_row(sysl: str, sat: str, prn: int, ep, d: list[float], line: int, fidx: int) -> dict:
    """One Kepler record into named values (indices as RTKLIB decode_eph)."""
    toc = calendar_to_gps_s(*ep)
    toes, wk = d[11], int(d[21])
    if sysl == "C":
        toc -= BDT_MINUS_GPST_S  # BDT -> GPST
        gps_week = wk + _BDS_WEEK0
        toe = _adjweek(gps_week * SECONDS_PER_WEEK + toes - BDT_MINUS_GPST_S, toc)
        ttr = _adjweek(gps_week * SECONDS_PER_WEEK + d[27] - BDT_MINUS_GPST_S, toc)
    else:
        toe = _adjweek(wk * SECONDS_PER_WEEK + toes, toc)
        ttr = _adjweek(wk * SECONDS_PER_WEEK + d[27], toc)
    fit = d[28] if sysl == "G" else ((1.0 if d[28] == 0.0 else 2.0) if sysl == "J" else 0.0)
    return dict(
        sat=sat, prn=prn, toe_s=toe, toc_s=toc, ttr_s=ttr, toes_s=toes, week=wk,
        sqrt_a=d[10], ecc=d[8], i0_rad=d[15], omega0_rad=d[13], omega_rad=d[17], m0_rad=d[6],
        delta_n_radps=d[5], omega_dot_radps=d[18], idot_radps=d[19],
        crc_m=d[16], crs_m=d[4], cuc_rad=d[7], cus_rad=d[9], cic_rad=d[12], cis_rad=d[14],
        af0_s=d[0], af1_sps=d[1], af2_sps2=d[2], tgd1_s=d[25],
        tgd2_s=d[26] if sysl in ("C", "E") else 0.0,
        iode=int(d[3]), iodc=int(d[28]) if sysl == "C" else (int(d[26]) if sysl in ("G", "J") else -1),
        health=int(d[24]), codes=int(d[20]) if sysl != "C" else 0, accuracy_m=d[23], fit_h=fit,
        line=line, file_idx=fidx,
    )


def _glonass_row(sat: str, prn: int, ep, d: list[float], line: int, fidx: int) -> dict:
    """One GLONASS record (as RTKLIB decode_geph, RINEX 3: frame time is UTC time of week)."""
    # The epoch is UTC(SU); RTKLIB rounds it to the 15-minute tb grid before conversion.
    toc_utc = calendar_to_gps_s(*ep)  # UTC calendar read as a plain second count
    week = np.floor(toc_utc / SECONDS_PER_WEEK)
    tow = toc_utc - week * SECONDS_PER_WEEK
    toc_utc = week * SECONDS_PER_WEEK + np.floor((tow + 450.0) / 900.0) * 900.0
    dow = np.floor(tow / 86400.0)
    tof_utc = week * SECONDS_PER_WEEK + dow * 86400.0 + np.fmod(d[2], 86400.0)
    if tof_utc < toc_utc - 43200.0:  # RTKLIB adjday: the frame time lies within half a day
        tof_utc += 86400.0
    elif tof_utc > toc_utc + 43200.0:
        tof_utc -= 86400.0
    leap = leap_seconds_at_utc(_dt.datetime(*ep))
    freq = int(d[10])
    if freq > 128:  # some receivers write k + 256 for negative channels
        freq -= 256
    return dict(
        sat=sat, prn=prn, toe_s=toc_utc + leap, tof_s=tof_utc + leap,
        minus_taun_s=d[0], gamman=d[1],
        pos_m=(d[3] * 1e3, d[7] * 1e3, d[11] * 1e3),
        vel_mps=(d[4] * 1e3, d[8] * 1e3, d[12] * 1e3),
        acc_mps2=(d[5] * 1e3, d[9] * 1e3, d[13] * 1e3),
        health=int(d[6]), freq_num=freq, age_d=d[14],
        iode=int(np.fmod(tow + 10800.0, 86400.0) / 900.0 + 0.5),
        line=line, file_idx=fidx,
    )


def _read_one(path: Path, fidx: int, rows: dict, out: dict, info: dict | None = None) -> None:
    text, layers = read_rinex_text(path, "navigation file")
    p = str(path)
    lines = text.splitlines()
    i, version, fsys = _parse_header(lines, p, out)
    if info is not None:
        info.update(version=version, file_system=fsys, compression=layers)
    if version < 3.0:
        lines = rinex2.nav_to_v3_lines(lines, i, fsys, p)
    n_lines = len(lines)
    while i < n_lines:
        ln = lines[i]
        if not ln.strip():
            i += 1
            continue
        if ln[0] == ">" and version >= 4.0:
            i = _v4_frame(lines, i, p, out)
            continue
        sysl = ln[0]
        if sysl == " " or sysl not in _RECORD_LINES:
            if sysl == " " or not sysl.isalpha():
                raise InputError(p, "expected a record's first line (system letter and satellite number)", i + 1)
            raise InputError(p, f"unknown satellite system '{sysl}'", i + 1)
        n_rec = _RECORD_LINES[sysl] + (1 if sysl == "R" and version >= 3.05 else 0)
        rec = lines[i : i + n_rec]
        for j in range(1, n_rec):
            if i + j >= n_lines or not rec[j].startswith("    ") or not rec[j].strip():
                raise InputError(p, f"truncated {sysl} record starting at line {i + 1}: expected {n_rec} lines", min(i + j, n_lines - 1) + 1)
        if sysl in ("S", "I"):  # SBAS / NavIC: not used by fgnlos
            i += n_rec
            continue
        sat, prn, ep = _epoch_fields(ln, p, i + 1)
        d = _record_values(rec[:n_rec], i + 1, p)
        if sysl == "R":
            rows["R"].append(_glonass_row(sat, prn, ep, d, i + 1, fidx))
        else:
            rows[sysl].append(_kepler_row(sysl, sat, prn, ep, d, i + 1, fidx))
        i += n_rec


# RINEX 4 ephemeris frames whose record is the RINEX 3 layout that fgnlos decodes
# (RINEX 4.00 tables A6-A17: GPS/QZSS LNAV, Galileo I/NAV and F/NAV, BeiDou D1/D2, GLONASS FDMA).
_V4_EPH = {("G", "LNAV"), ("J", "LNAV"), ("E", "INAV"), ("E", "FNAV"), ("C", "D1"), ("C", "D2"), ("R", "FDMA")}
# Klobuchar ION frames (RINEX 4.00 table A29): GPS/QZSS LNAV, BeiDou D1/D2
_V4_KLOBUCHAR = {("G", "LNAV"): "gps", ("J", "LNAV"): "gps", ("C", "D1"): "bds", ("C", "D2"): "bds"}


def _v4_frame(lines: list[str], i: int, path: str, out: dict) -> int:
    """Handle a RINEX 4 '> EPH|STO|EOP|ION SVN MSG' frame line; returns the next line to read.

    A supported EPH frame hands its record to the RINEX 3 decoder (the next
    line); a Klobuchar ION frame fills the ionosphere coefficients; every
    other frame (CNAV, CNAV-2, BeiDou CNAV-1/2/3, SBAS, STO, EOP, NeQuick ...)
    is skipped to the next frame line.
    """
    parts = lines[i][1:].split()
    if len(parts) < 2:
        raise InputError(path, f"garbled RINEX 4 frame line {lines[i].strip()!r}", i + 1)
    kind, sat = parts[0], parts[1]
    msg = parts[2] if len(parts) > 2 else ""
    key = (sat[:1], msg)
    if kind == "EPH" and key in _V4_EPH:
        return i + 1
    if kind == "ION" and key in _V4_KLOBUCHAR:
        rec = lines[i + 1 : i + 4]
        if len(rec) < 3:
            raise InputError(path, f"truncated ION frame starting at line {i + 1}: expected 3 lines", len(lines))
        vals = [_num(rec[0][23 + 19 * k : 42 + 19 * k], path, i + 2, "ION frame") for k in range(3)]
        vals += [_num(rec[1][4 + 19 * k : 23 + 19 * k], path, i + 3, "ION frame") for k in range(4)]
        vals += [_num(rec[2][4:23], path, i + 4, "ION frame")]
        name = _V4_KLOBUCHAR[key]
        out.setdefault(f"iono_{name}_alpha", np.array(vals[:4]))
        out.setdefault(f"iono_{name}_beta", np.array(vals[4:8]))
        return i + 4
    i += 1
    while i < len(lines) and lines[i][:1] != ">":
        i += 1
    return i


def _to_table(cls, recs: list[dict]):
    if not recs:
        return None
    kw = {}
    for f in fields(cls):
        vals = [r[f.name] for r in recs]
        if f.name == "sat":
            kw[f.name] = np.array(vals, dtype="<U3")
        elif isinstance(vals[0], int) and not isinstance(vals[0], bool):
            kw[f.name] = np.array(vals, dtype=np.int64)
        else:
            kw[f.name] = np.array(vals, dtype=float)
    return cls(**kw)


def read_nav(paths: Sequence[str | Path] | str | Path, file_info: dict | None = None) -> NavData:
    """Read and merge RINEX 3 navigation files.

    Parameters
    ----------
    paths : one path or a sequence of paths (GPS, BeiDou, mixed ... files).
        Header values (ionosphere, leap seconds) are taken from the first
        file that has them.
    file_info : optional dict filled with the version, file system and
        compression layers of each file (the last one read wins; ``fgnlos
        info`` passes one file).

    Returns
    -------
    NavData with one table per system present. Exact duplicate records
    (same satellite, toe and issue, e.g. from a mixed and a single-system
    file) are kept once.

    Raises
    ------
    InputError naming the file and line of a missing file, a wrong version
    line, a non-navigation file, a truncated record or a garbled number.
    """
    if isinstance(paths, (str, Path)):
        paths = [paths]
    paths = [Path(x) for x in paths]
    if not paths:
        raise InputError(None, "no navigation file given")
    rows = {s: [] for s in ("G", "C", "E", "J", "R")}
    header: dict = {}
    for k, path in enumerate(paths):
        _read_one(path, k, rows, header, file_info)
    nav = NavData(paths=[str(x) for x in paths], **header)
    for sysl, name in (("G", "gps"), ("C", "bds"), ("E", "gal"), ("J", "qzs")):
        setattr(nav, name, _dedupe(_to_table(KeplerEphemeris, rows[sysl])))
    nav.glo = _dedupe(_to_table(GlonassEphemeris, rows["R"]))
    times = [t for tab in (nav.gps, nav.bds, nav.gal, nav.qzs, nav.glo) if tab is not None for t in (tab.toe_s.min(), tab.toe_s.max())]
    times += [t for tab in (nav.gps, nav.bds, nav.gal, nav.qzs) if tab is not None for t in (tab.toc_s.min(), tab.toc_s.max())]
    if times:
        nav.t_first_s, nav.t_last_s = float(min(times)), float(max(times))
    else:
        nav.warnings.append(f"{paths[0]}: no GPS/GLONASS/Galileo/BeiDou/QZSS record")
    _check_leap(nav)
    return nav


def _dedupe(tab):
    """Drop exact repeats (sat, toe, iode, clock) keeping the first; keep read order otherwise."""
    if tab is None:
        return None
    clock = tab.af0_s if isinstance(tab, KeplerEphemeris) else tab.minus_taun_s
    key = np.rec.fromarrays([tab.sat, tab.toe_s, tab.iode, clock])
    _, first = np.unique(key, return_index=True)
    return tab if len(first) == len(tab) else tab.take(np.sort(first))


def _check_leap(nav: NavData) -> None:
    """Warn when a header's leap seconds disagree with the table used for GLONASS."""
    if nav.leap_seconds is None or not np.isfinite(nav.t_first_s):
        return
    from .gpstime import gps_s_to_datetime

    table = leap_seconds_at_utc(gps_s_to_datetime(nav.t_first_s))
    if table != nav.leap_seconds:
        nav.warnings.append(
            f"{nav.paths[0]}: header LEAP SECONDS {nav.leap_seconds} differs from the table ({table}); the table is used"
        )
