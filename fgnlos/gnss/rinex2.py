"""RINEX 2.xx observation and navigation records (versions 2.00-2.12).

The RINEX 2 layouts are read into the RINEX 3 forms the rest of
:mod:`fgnlos.gnss` works on, so that one extraction and one record decoder
serve both versions:

* Observations: the header's two-character types (``# / TYPES OF OBSERV``)
  become RINEX 3 codes per system by :func:`v3_code` (the table of RTKLIB
  2.4.3's ``rinex.c`` ``convcode``, RINEX 2.11 and 2.12 sections), and each
  satellite's record (5 fields of 16 characters a line, continuation lines
  for more than 5 types) becomes one line ``'G05' + fields`` in the RINEX 3
  layout. Epoch records: 12 satellites a line with continuation lines; flags
  0/1 carry data, 2-5 are followed by that many header lines (skipped), 6 by
  cycle-slip records (skipped). A blank satellite id character means GPS.
* Navigation: RINEX 2 GPS (``.YYn``) and GLONASS (``.YYg``) records have a
  2-digit PRN, a 2-digit year and 3-column indentation; they are rewritten
  as RINEX 3 record lines (``G05 2019 04 28 ...``, 4-column indentation),
  which :mod:`fgnlos.gnss.rinex_nav` decodes. The header's ``ION ALPHA`` /
  ``ION BETA`` are the Klobuchar coefficients.

Pseudorange priority in RINEX 2 files: the first of the system's
:data:`fgnlos.gnss.rinex_obs.SIGNAL_PRIORITY` codes (GPS ``C1`` -> C1C, then
``P1`` -> C1W) that has a value *in that record*, as RTKLIB does for
versions up to 2.11 (a receiver that logs C1 and P1 may leave either blank).
"""

from __future__ import annotations

import datetime as _dt

import numpy as np

from fgnlos.errors import InputError

from .rinex_header import approx_position, common_record, header_label

# Second character of a RINEX 2 type -> RINEX 3 band and attribute, per system
# (RTKLIB 2.4.3 src/rinex.c convcode). None: the type does not exist for the system.
_BAND_V211 = {
    "1": {"G": "1C", "R": "1C", "E": "1X", "J": "1C", "S": "1C", "C": "2I"},
    "2": {"G": "2W", "R": "2P", "J": "2X", "C": "2I"},
    "5": {"G": "5X", "E": "5X", "J": "5X", "S": "5X"},
    "6": {"E": "6X", "J": "6X", "C": "6I"},
    "7": {"E": "7X", "C": "7I"},
    "8": {"E": "8X"},
}
# Code types whose attribute differs from the carrier's (RTKLIB convcode)
_CODE_SPECIAL = {
    "P1": {"G": "C1W", "R": "C1P"},
    "P2": {"G": "C2W", "R": "C2P"},
    "C1": {"G": "C1C", "R": "C1C", "E": "C1X", "J": "C1C", "S": "C1C", "C": "C2I"},
    "C2": {"G": "C2X", "R": "C2C", "J": "C2X", "C": "C2I"},
}
# RINEX 2.12 spells L1 C/A as 'CA', 'LA', 'DA', 'SA'
_V212_A = {"G": "1C", "R": "1C", "J": "1C", "S": "1C"}

V2_SYSTEMS = ("G", "R", "E", "J", "S", "C")
_NO_CODE = "   "  # placeholder for a type that does not exist for a system


def known_v2_type(t: str) -> bool:
    """A two-character RINEX 2 observation type fgnlos understands (C/P/L/D/S + band, or 2.12 'xA')."""
    if len(t) != 2:
        return False
    if t[0] == "P":
        return t[1] in "12"
    return t[0] in "CLDS" and (t[1] in _BAND_V211 or t[1] == "A")


def v3_code(t: str, sysl: str, version: float) -> str:
    """RINEX 3 code of a RINEX 2 type for one system; ``'   '`` when the system has no such signal."""
    if t in _CODE_SPECIAL and not (version >= 2.12 and t == "C1"):
        if version >= 2.12 and t == "C2" and sysl == "G":
            return "C2W"
        return _CODE_SPECIAL[t].get(sysl, _NO_CODE)
    if t[1] == "A":
        band = _V212_A.get(sysl) if version >= 2.12 else None
    else:
        band = _BAND_V211.get(t[1], {}).get(sysl)
    return _NO_CODE if band is None else t[0] + band


def parse_obs_header(lines: list[str], path, version: float, file_sys: str) -> tuple[int, dict, dict, np.ndarray | None, dict]:
    """RINEX 2 observation header -> (first data line index, {system: [RINEX 3 codes]}, glo_freq, approx, meta)."""
    types_v2: list[str] = []
    declared = None
    approx = None
    glo_freq: dict[str, int] = {}
    meta: dict = {"version": version, "file_system": file_sys}
    for i, line in enumerate(lines):
        label = header_label(line)
        if label == "END OF HEADER":
            if declared is None:
                raise InputError(path, "RINEX 2 header has no '# / TYPES OF OBSERV' line", i + 1)
            count, at = declared
            if len(types_v2) != count:
                raise InputError(path, f"'# / TYPES OF OBSERV' declares {count} types but lists {len(types_v2)}", at)
            obs_types = {s: [v3_code(t, s, version) for t in types_v2] for s in V2_SYSTEMS}
            meta["obs_types_v2"] = types_v2
            return i + 1, obs_types, glo_freq, approx, meta
        if label == "# / TYPES OF OBSERV":
            if line[:6].strip():
                try:
                    declared = (int(line[:6]), i + 1)
                except ValueError:
                    raise InputError(path, f"garbled '# / TYPES OF OBSERV' count {line[:6].strip()!r}", i + 1) from None
            elif declared is None:
                raise InputError(path, "continuation of '# / TYPES OF OBSERV' before its first line", i + 1)
            for t in line[6:60].split():
                if not known_v2_type(t):
                    raise InputError(path, f"unknown RINEX 2 observation type {t!r} in '# / TYPES OF OBSERV'", i + 1)
                types_v2.append(t)
        elif label == "APPROX POSITION XYZ":
            approx = approx_position(line)
        else:
            common_record(label, line, meta, glo_freq, path, i + 1)
    raise InputError(path, "truncated header: no 'END OF HEADER'", len(lines))


def _epoch_v2(line: str, path, lineno: int):
    """(calendar tuple, flag, nsat) of a RINEX 2 epoch line; calendar None for event records."""
    try:
        flag = int(line[28:29]) if line[28:29].strip() else 0
        nsat = int(line[29:32]) if line[29:32].strip() else 0
    except ValueError:
        raise InputError(path, f"garbled epoch record {line.rstrip()!r}", lineno) from None
    if nsat < 0:
        raise InputError(path, f"negative satellite count {nsat} in epoch record", lineno)
    if flag > 6:
        raise InputError(path, f"unknown epoch flag {flag}", lineno)
    if 2 <= flag <= 5 and not line[:26].strip():
        return None, flag, nsat  # event records may leave the time blank
    parts = line[:26].split()
    try:
        if len(parts) != 6:
            raise ValueError
        yy, mo, dd, hh, mi = (int(p) for p in parts[:5])
        sec = float(parts[5])
    except ValueError:
        raise InputError(path, f"garbled epoch record {line.rstrip()!r}", lineno) from None
    year = yy + (2000 if yy < 80 else 1900) if yy < 100 else yy
    if not (1980 <= year <= 2100 and 1 <= mo <= 12 and 1 <= dd <= 31 and 0 <= hh < 24 and 0 <= mi < 60 and 0 <= sec < 61):
        raise InputError(path, f"epoch date out of range in {line.rstrip()!r}", lineno)
    try:
        _dt.date(year, mo, dd)
    except ValueError:  # e.g. 30 February
        raise InputError(path, f"invalid epoch date in {line.rstrip()!r}", lineno) from None
    return (year, mo, dd, hh, mi, sec), flag, nsat


def _looks_like_epoch(line: str) -> bool:
    """A RINEX 2 epoch line (where a satellite's data line was expected): 5 integers and a decimal in columns 1-26."""
    if line[18:19] != "." or not line[28:29].isdigit():  # F11.7 seconds put a '.' in column 19; data fields never do
        return False
    parts = line[:26].split()
    return len(parts) == 6 and all(p.isdigit() for p in parts[:5])


def read_records(lines: list[str], start: int, path, n_types: int, keep: set, warnings: list):
    """RINEX 2 epochs -> (epoch calendars, flags, epoch lines, row epoch, row sat, row line, RINEX 3 layout lines).

    ``keep``: system letters whose rows are returned; other satellites are
    skipped (their lines still consumed).
    """
    per_sat = max(1, -(-n_types // 5))
    ep_cal, ep_flag, ep_line = [], [], []
    row_epoch, row_sat, row_line, sat_lines = [], [], [], []
    n_lines = len(lines)
    i = start
    while i < n_lines:
        line = lines[i]
        if not line.strip():  # blank lines between epochs (RTKLIB skips them too)
            i += 1
            continue
        cal, flag, nsat = _epoch_v2(line, path, i + 1)
        if 2 <= flag <= 5:
            i += 1 + nsat
            continue
        n_sat_lines = max(1, -(-nsat // 12))
        ids = []
        for k in range(n_sat_lines):
            if i + k >= n_lines:
                break
            sl = lines[i + k]
            ids.extend(sl[32 + 3 * m : 35 + 3 * m] for m in range(min(12, nsat - 12 * k)))
        first_data = i + n_sat_lines
        end = first_data + nsat * per_sat
        if flag == 6:
            i = end
            continue
        if end > n_lines:
            warnings.append(f"{path}:{i + 1}: file ends inside this epoch ({nsat} satellites); epoch dropped")
            break
        ep_idx = len(ep_cal)
        ep_cal.append(cal)
        ep_flag.append(flag)
        ep_line.append(i + 1)
        short = next((k for k, sid in enumerate(ids) if not sid.strip()), len(ids))
        if short < nsat:
            raise InputError(path, f"epoch declares {nsat} satellites but its record lists {short}", i + 1)
        for k, sid in enumerate(ids):
            j = first_data + k * per_sat
            if _looks_like_epoch(lines[j]):
                raise InputError(path, f"epoch declares {nsat} satellites but only {k} follow", i + 1)
            sid = sid.rjust(3)
            s = sid[0] if sid[0] != " " else "G"
            try:
                prn = int(sid[1:3])
            except ValueError:
                prn = -1
            if not 1 <= prn <= 99 or not (s.isalpha() and s.isupper()):
                raise InputError(path, f"garbled satellite id {sid!r} in the epoch record", i + 1)
            if s not in keep:
                continue
            row_epoch.append(ep_idx)
            row_sat.append(f"{s}{prn:02d}")
            row_line.append(j + 1)
            if per_sat == 1:
                sat_lines.append(f"{s}{prn:02d}{lines[j][:80]}")
            else:
                sat_lines.append(f"{s}{prn:02d}" + "".join(lines[j + m][:80].ljust(80) for m in range(per_sat)))
        i = end
    return ep_cal, ep_flag, ep_line, row_epoch, row_sat, row_line, sat_lines


# ------------------------------------------------------------------ navigation

# RINEX 2 file type -> satellite system ('L' Galileo and 'J' QZSS are RINEX 2.12's, as RTKLIB reads them)
NAV_SYSTEM_OF_TYPE = {"N": "G", "G": "R", "H": "S", "L": "E", "J": "J"}


def nav_to_v3_lines(lines: list[str], start: int, sysl: str, path) -> list[str]:
    """RINEX 2 navigation records rewritten in place as RINEX 3 record lines.

    First line ``PP YY MM DD HH MM SS.S`` + 3 x D19.12 (column 22) becomes
    ``SPP YYYY MM DD HH MM SS`` + the values (column 23); broadcast-orbit lines
    gain one column of indentation (3X -> 4X). Line positions are kept, so
    errors found later name the file's own lines. Seconds are kept to the
    integer RINEX 3 carries (broadcast epochs are whole seconds).
    """
    n_rec = 4 if sysl in ("R", "S") else 8
    out = list(lines)
    i = start
    n_lines = len(lines)
    while i < n_lines:
        ln = lines[i]
        if not ln.strip():
            i += 1
            continue
        parts = ln[:22].split()
        try:
            if len(parts) != 7:
                raise ValueError
            prn = int(parts[0])
            yy, mo, dd, hh, mi = (int(p) for p in parts[1:6])
            sec = float(parts[6])
            if not np.isfinite(sec):  # float() reads 'nan' and 'inf'
                raise ValueError
        except ValueError:
            raise InputError(path, f"garbled RINEX 2 navigation record start {ln[:22].strip()!r}", i + 1) from None
        year = yy + (2000 if yy < 80 else 1900) if yy < 100 else yy
        if sysl == "S" and prn >= 100:  # SBAS PRN 120-158 is S20-S58
            prn -= 100
        elif sysl == "J" and prn >= 193:  # QZSS PRN 193-202 is J01-J10
            prn -= 192
        out[i] = f"{sysl}{prn:02d} {year:04d} {mo:02d} {dd:02d} {hh:02d} {mi:02d} {int(round(sec)):02d}{ln[22:]}"
        for j in range(i + 1, min(i + n_rec, n_lines)):
            out[j] = " " + lines[j] if lines[j].strip() else lines[j]
        i += n_rec
    return out
