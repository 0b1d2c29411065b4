"""Test-side writers of RINEX 2.11 files, formatted from the RINEX 2.11 specification
(Gurtner & Estey 2007, tables A1-A4, A10-A12) independently of the readers under test."""

from __future__ import annotations

import numpy as np


def _hdr(text: str, label: str) -> str:
    return f"{text:<60.60}{label}"


def obs_header_v211(types: list[str], file_sys: str = "G", time_system: str = "GPS", first=(2019, 4, 28, 12, 44, 33.997),
                    approx=(-2419215.8865, 5385498.5603, 2405403.6314), extra: list[str] = ()) -> list[str]:
    sys_name = {"G": "G (GPS)", "R": "R (GLONASS)", "M": "M (MIXED)"}[file_sys]
    out = [_hdr(f"     2.11           OBSERVATION DATA    {sys_name}", "RINEX VERSION / TYPE"),
           _hdr("fgnlos tests        fgnlos              20261216 000000 UTC", "PGM / RUN BY / DATE"),
           _hdr("                    UBLOX M8T           1.00", "REC # / TYPE / VERS"),
           _hdr(f"{approx[0]:14.4f}{approx[1]:14.4f}{approx[2]:14.4f}", "APPROX POSITION XYZ")]
    # '# / TYPES OF OBSERV': I6 then 9 x (4X,A2) per line, continuation lines 6X
    for k in range(0, max(len(types), 1), 9):
        chunk = "".join(f"    {t:>2}" for t in types[k : k + 9])
        out.append(_hdr((f"{len(types):6d}" if k == 0 else " " * 6) + chunk, "# / TYPES OF OBSERV"))
    y, mo, d, h, mi, s = first
    out.append(_hdr(f"{y:6d}{mo:6d}{d:6d}{h:6d}{mi:6d}{s:13.7f}     {time_system:3}", "TIME OF FIRST OBS"))
    out.extend(extra)
    out.append(_hdr("", "END OF HEADER"))
    return out


def epoch_lines_v211(cal, sats: list[str], flag: int = 0) -> list[str]:
    """Epoch record: 1X,I2.2,4(1X,I2),F11.7,2X,I1,I3, 12 satellites (A1,I2) a line, continuation 32X."""
    y, mo, d, h, mi, s = cal
    head = f" {y % 100:02d} {mo:2d} {d:2d} {h:2d} {mi:2d}{s:11.7f}  {flag:1d}{len(sats):3d}"
    out = []
    for k in range(0, max(len(sats), 1), 12):
        ids = "".join(sats[k : k + 12])
        out.append((head if k == 0 else " " * 32) + ids)
    return out


def data_lines_v211(values: list[float | None], lli: list[int | None] | None = None) -> list[str]:
    """One satellite: 5 x (F14.3, I1 LLI, I1 SSI) a line; blank fields for missing values; trailing blanks stripped."""
    lli = lli or [None] * len(values)
    fields = []
    for v, f in zip(values, lli):
        if v is None or not np.isfinite(v):  # a loss-of-lock flag may stand without a value (u-blox files do that)
            fields.append(" " * 14 + (" " if f is None or f == 0 else str(int(f))) + " ")
        else:
            fields.append(f"{v:14.3f}{' ' if f is None else str(int(f))} ")
    return ["".join(fields[k : k + 5]).rstrip() for k in range(0, max(len(fields), 1), 5)]


def v3_epoch_calendar(line: str):
    """(y, m, d, h, mi, s) of a RINEX 3 epoch line '> 2019  4 28 12 44 33.9970000  0  8'."""
    p = line[1:29].split()
    return int(p[0]), int(p[1]), int(p[2]), int(p[3]), int(p[4]), float(p[5])


def gps_nav_v211_from_v3(v3_lines: list[str]) -> list[str]:
    """A RINEX 3 GPS navigation file's records rewritten in the RINEX 2.11 layout (table A4)."""
    out = [_hdr("     2.11           N: GPS NAV DATA", "RINEX VERSION / TYPE"),
           _hdr("fgnlos tests        fgnlos              20261216 000000 UTC", "PGM / RUN BY / DATE")]
    i = 0
    while "END OF HEADER" not in v3_lines[i]:
        ln = v3_lines[i]
        if ln[60:].strip() == "IONOSPHERIC CORR" and ln[:4] in ("GPSA", "GPSB"):
            out.append(_hdr("  " + ln[5:53], "ION ALPHA" if ln[:4] == "GPSA" else "ION BETA"))
        elif ln[60:].strip() == "LEAP SECONDS":
            out.append(_hdr(ln[:6], "LEAP SECONDS"))
        i += 1
    out.append(_hdr("", "END OF HEADER"))
    i += 1
    while i < len(v3_lines):
        ln = v3_lines[i]
        if not ln.strip():
            i += 1
            continue
        prn = int(ln[1:3])
        y, mo, d, h, mi, s = (int(x) for x in ln[4:23].split())
        out.append(f"{prn:2d} {y % 100:02d} {mo:2d} {d:2d} {h:2d} {mi:2d}{float(s):5.1f}{ln[23:]}")
        out.extend(x[1:] for x in v3_lines[i + 1 : i + 8])
        i += 8
    return out
