"""RINEX observation reader: versions 2.00-2.12 and 3.00-4.02, plain or compressed.

Hand-written because the well-known Python reader (georinex 1.16) needs 37 s
for the 1.9 MB UrbanNav file (facts.md); this one reads it in well under
0.3 s. The record layout is fixed-width: per satellite line a 3-character id
then 16 characters per observation type (F14.3 value, LLI digit, signal
strength digit), in the order of the header's ``SYS / # / OBS TYPES``.

Per system one signal is chosen for each observable by
:data:`SIGNAL_PRIORITY` (first present code wins): e.g. GPS L1 C/A ``C1C``,
BeiDou B1I as ``C2I`` (RINEX 3.02+) or ``C1I`` (the RINEX 3.01 spelling that
some converters still write).

Epoch flags: 0 OK and 1 (power failure since the previous epoch) carry
observations; 2-5 are event records whose following header lines are
skipped; 6 (cycle-slip records) are skipped. Flag 1 epochs are kept and
flagged so that estimators can reset what a power failure breaks.

Epoch records that go back in time are sorted and repeated epochs keep their
first record, each case reported in ``ObsData.warnings`` (downstream stages
assume strictly increasing time).

RINEX 2 files are read by :mod:`fgnlos.gnss.rinex2` into the RINEX 3 record
layout, then decoded here. Compressed files (gzip, .Z, bz2, zip, Hatanaka)
are unwrapped first (:mod:`fgnlos.gnss.compressed`). Epoch times are
converted to GPS time from the header's time system (``TIME OF FIRST OBS``;
by default GPS, GLONASS-only files UTC(SU), BeiDou-only files BDT).
"""

from __future__ import annotations

import functools
from pathlib import Path

import numpy as np

from fgnlos.errors import InputError
from fgnlos.parsing import is_float as _is_float

from . import rinex2
from .rinex_header import approx_position, common_record, header_label
from .compressed import read_rinex_text
from .gpstime import LEAP_SECONDS, calendar_to_gps_s
from .types import ObsData

# Pseudorange code types in order of preference, per system (primary band).
SIGNAL_PRIORITY = {
    "G": ("C1C", "C1W", "C1P", "C1X", "C1S", "C1L"),
    "C": ("C2I", "C1I", "C2X", "C2Q"),
    "E": ("C1C", "C1X", "C1B"),
    "R": ("C1C", "C1P"),
    "J": ("C1C", "C1X", "C1S", "C1L"),
}

_FIELD = 16


def _epoch_time(line: str, path, lineno: int) -> tuple[float, int, int]:
    try:
        year = int(line[2:6])
        month = int(line[7:9])
        day = int(line[10:12])
        hour = int(line[13:15])
        minute = int(line[16:18])
        sec = float(line[19:29])
        flag = int(line[31:32]) if line[31:32].strip() else 0
        nsat = int(line[32:35])
    except ValueError:
        raise InputError(path, f"garbled epoch record {line.rstrip()!r}", lineno) from None
    if nsat < 0:  # a negative count would move the reader backwards (an endless loop)
        raise InputError(path, f"negative satellite count {nsat} in epoch record", lineno)
    if not (1980 <= year <= 2100 and 1 <= month <= 12 and 1 <= day <= 31 and 0 <= hour < 24 and 0 <= minute < 60 and 0 <= sec < 61):
        raise InputError(path, f"epoch date out of range in {line.rstrip()!r}", lineno)
    try:  # seconds added after the calendar: 60.x (a leap second written as such) stays readable
        t = _day_start_gps_s(year, month, day) + (hour * 3600 + minute * 60) + sec
    except ValueError:  # e.g. 30 February
        raise InputError(path, f"invalid epoch date in {line.rstrip()!r}", lineno) from None
    return t, flag, nsat


@functools.lru_cache(maxsize=64)
def _day_start_gps_s(year: int, month: int, day: int) -> float:
    """GPS seconds of 00:00 of a GPS-time calendar day (a drive spans a few days: cached)."""
    return calendar_to_gps_s(year, month, day)


def _version_line(lines: list[str], path) -> tuple[float, str]:
    """(version, file system letter) from the 'RINEX VERSION / TYPE' line of an observation file."""
    if not lines:
        raise InputError(path, "empty file, expected a RINEX observation header", 1)
    first = lines[0]
    if "RINEX VERSION / TYPE" not in first:
        raise InputError(path, "not a RINEX file (no 'RINEX VERSION / TYPE' on the first line)", 1)
    try:
        version = float(first[:9])
    except ValueError:
        raise InputError(path, f"unreadable RINEX version {first[:9]!r}", 1) from None
    if first[20:21] != "O":
        raise InputError(path, f"RINEX file type {first[20:21]!r} is not 'O' (observation)", 1)
    if not (2.0 <= version < 2.2 or 3.0 <= version < 4.1):
        raise InputError(path, f"RINEX version {version} not supported (2.00-2.12, 3.00-4.02 are)", 1)
    return version, first[40:41].strip() or "G"


def _parse_header(lines: list[str], path, version: float) -> tuple[int, dict, dict, np.ndarray | None, dict]:
    obs_types: dict[str, list[str]] = {}
    glo_freq: dict[str, int] = {}
    approx = None
    pending_sys = None
    declared: dict[str, tuple[int, int]] = {}  # system -> (declared count, line)
    meta: dict = {"version": version, "file_system": lines[0][40:41].strip() or "G"}
    for i, line in enumerate(lines):
        label = header_label(line)
        if label == "END OF HEADER":
            for sysl, (count, at) in declared.items():
                if len(obs_types[sysl]) != count:
                    raise InputError(path, f"'SYS / # / OBS TYPES' of {sysl} declares {count} types but lists {len(obs_types[sysl])}", at)
            return i + 1, obs_types, glo_freq, approx, meta
        if label == "SYS / # / OBS TYPES":
            if line[0] != " ":
                pending_sys = line[0]
                try:
                    declared[line[0]] = (int(line[3:6]), i + 1)
                except ValueError:
                    raise InputError(path, "garbled 'SYS / # / OBS TYPES' count", i + 1) from None
                obs_types[pending_sys] = []
            if pending_sys is None:
                raise InputError(path, "continuation of 'SYS / # / OBS TYPES' without a system", i + 1)
            types = line[7:60].split()
            bad = next((t for t in types if len(t) != 3), None)
            if bad is not None:  # RINEX 3 observation codes are 3 characters, e.g. C1C
                raise InputError(path, f"garbled observation code {bad!r} in 'SYS / # / OBS TYPES'", i + 1)
            obs_types[pending_sys].extend(types)
        elif label == "APPROX POSITION XYZ":
            approx = approx_position(line)
        else:
            common_record(label, line, meta, glo_freq, path, i + 1)
    raise InputError(path, "truncated header: no 'END OF HEADER'", len(lines))


def _choose(types: list[str], sysletter: str) -> dict:
    """Column indices of the chosen code/phase/Doppler/C/N0 for one system.

    ``code_cols``: every present pseudorange code of the priority list, best
    first (RINEX 2 records fall back to the next one where a value is blank).
    """
    present = [c for c in SIGNAL_PRIORITY.get(sysletter, ()) if c in types]
    code = present[0] if present else None
    out: dict = {"code": None, "phase": None, "doppler": None, "cn0": None, "code_type": code,
                 "code_cols": [(types.index(c), c) for c in present]}
    if code is None:
        return out
    band_attr = code[1:]
    out["code"] = types.index(code)
    for key, letter in (("phase", "L"), ("doppler", "D"), ("cn0", "S")):
        name = letter + band_attr
        if name in types:
            out[key] = types.index(name)
        else:  # same band, any attribute
            alt = next((t for t in types if t[0] == letter and t[1] == band_attr[0]), None)
            out[key] = None if alt is None else types.index(alt)
    return out


# Time systems of 'TIME OF FIRST OBS' -> offset to GPS time: 'UTC' means GLONASS time (UTC(SU)) minus its 3 h.
_TIME_SYSTEM_OFFSET_S = {"GPS": 0.0, "GAL": 0.0, "QZS": 0.0, "IRN": 0.0, "BDT": 14.0, "GLO": "UTC", "UTC": "UTC"}
_DEFAULT_TIME_SYSTEM = {"R": "GLO", "C": "BDT", "E": "GAL", "J": "QZS", "I": "IRN"}


def _to_gps_time(ep_time: np.ndarray, time_system: str, path, warnings: list) -> np.ndarray:
    """Epoch times as written -> GPS time (leap seconds from the table for GLONASS/UTC files)."""
    off = _TIME_SYSTEM_OFFSET_S.get(time_system)
    if off is None:
        warnings.append(f"{path}: unknown time system {time_system!r} in 'TIME OF FIRST OBS'; epochs read as GPS time")
        return ep_time
    if off == "UTC":
        starts = np.array([calendar_to_gps_s(d.year, d.month, d.day) for d, _ in LEAP_SECONDS])
        values = np.array([0] + [v for _, v in LEAP_SECONDS], dtype=float)
        return ep_time + values[np.searchsorted(starts, ep_time, side="right")]
    return ep_time + off


def read_obs(path: str | Path, systems: tuple[str, ...] | None = None) -> ObsData:
    """Read a RINEX observation file (2.00-2.12, 3.00-4.02; gzip/Z/bz2/zip/Hatanaka compressed or plain).

    Parameters
    ----------
    path : observation file (mixed systems allowed)
    systems : keep only these system letters (e.g. ``('G', 'C')``); None = all known

    Returns
    -------
    ObsData with one row per (epoch, satellite) that has a pseudorange of the
    chosen signal, epoch times in GPS time. Raises :class:`InputError` (file
    and line) for a malformed header, epoch record or observation value, or a
    corrupt compressed stream. A file that ends inside an epoch keeps the
    complete epochs and records a warning.
    """
    path = Path(path)
    text, layers = read_rinex_text(path, "observation file")
    lines = text.splitlines()
    version, file_sys = _version_line(lines, path)
    if version < 3.0:
        start, obs_types, glo_freq, approx, meta = rinex2.parse_obs_header(lines, path, version, file_sys)
    else:
        start, obs_types, glo_freq, approx, meta = _parse_header(lines, path, version)
    meta["compression"] = layers
    meta["obs_types"] = {s: [t for t in types if t.strip()] for s, types in obs_types.items()}
    keep = set(systems) if systems else set(SIGNAL_PRIORITY)
    chosen = {s: _choose(t, s) for s, t in obs_types.items() if s in keep}
    warnings: list[str] = []
    for s in list(chosen):
        if chosen[s]["code"] is None:
            if version >= 3.0 or s == file_sys:
                warnings.append(f"{path}: system {s} has no supported pseudorange type in {obs_types[s] if version >= 3.0 else meta['obs_types_v2']}; skipped")
            del chosen[s]

    if version < 3.0:
        n_types = len(meta["obs_types_v2"])
        ep_cal, ep_flag, ep_line, row_epoch, row_sat, row_line, sat_lines = rinex2.read_records(lines, start, path, n_types, set(chosen), warnings)
        ep_time = [calendar_to_gps_s(*c[:5], 0.0) + c[5] for c in ep_cal]
    else:
        ep_time, ep_flag, ep_line, row_epoch, row_sat, row_line, sat_lines = _read_records_v3(lines, start, path, chosen, warnings)
    time_system = meta.get("time_system") or _DEFAULT_TIME_SYSTEM.get(file_sys, "GPS")
    meta["time_system"] = time_system
    if ep_time:
        ep_time = _to_gps_time(np.asarray(ep_time, dtype=float), time_system, path, warnings).tolist()

    order_ep = _time_order(ep_time, ep_line, path, warnings)
    if order_ep is not None:
        new_idx = np.full(len(ep_time), -1, dtype=np.int64)
        new_idx[order_ep] = np.arange(len(order_ep))
        ep_time = [ep_time[k] for k in order_ep]
        ep_flag = [ep_flag[k] for k in order_ep]
        ep_line = [ep_line[k] for k in order_ep]
        re = new_idx[np.array(row_epoch, dtype=np.int64)]
        rows = np.nonzero(re >= 0)[0]
        rows = rows[np.argsort(re[rows], kind="stable")]  # rows stay grouped by epoch, in time order
        row_epoch = re[rows].tolist()
        row_sat = [row_sat[j] for j in rows]
        row_line = [row_line[j] for j in rows]
        sat_lines = [sat_lines[j] for j in rows]

    n = len(row_sat)
    sat = np.array(row_sat, dtype="<U3")
    sysl = sat.astype("<U1")
    out = {k: np.full(n, np.nan) for k in ("code", "phase", "doppler", "cn0")}
    lli = np.zeros(n, dtype=np.int8)
    code_type = np.empty(n, dtype="<U3")
    line_no = np.array(row_line, dtype=np.int64)
    # all satellite records as one (n, width) byte matrix: fixed-width columns are then numpy slices
    width = max([3 + _FIELD * len(obs_types[s]) for s in chosen] + [3])
    buf = "".join([ln[:width].ljust(width) for ln in sat_lines]).encode("ascii", errors="replace")
    mat = np.frombuffer(buf, dtype="S1").reshape(n, width)
    for s, cols in chosen.items():
        idx = np.nonzero(sysl == s)[0]
        if idx.size == 0:
            continue
        code_type[idx] = cols["code_type"]
        rows_mat = mat[idx]

        def column(c):
            a = 3 + _FIELD * c
            field = np.ascontiguousarray(rows_mat[:, a : a + 14])
            present = ~(field == b" ").all(axis=1)
            vals = np.full(idx.size, np.nan)
            try:
                vals[present] = field.view("S14").ravel()[present].astype(float)
            except ValueError:
                bad = next(j for j in idx[present] if not _is_float(_field_at(sat_lines[j], a).strip()))
                raise InputError(path, f"garbled {obs_types[s][c]} value {_field_at(sat_lines[bad], a)!r}", int(line_no[bad])) from None
            return vals, a

        for key in ("code", "phase", "doppler", "cn0"):
            c = cols[key]
            if c is None:
                continue
            vals, a = column(c)
            if key == "code" and version < 3.0:
                for c_alt, name in cols["code_cols"][1:]:  # RINEX 2: next code where this record's is blank
                    missing = ~(np.isfinite(vals) & (vals > 0))
                    if not missing.any():
                        break
                    alt, _ = column(c_alt)
                    vals = np.where(missing, alt, vals)
                    code_type[idx[missing & np.isfinite(alt)]] = name
            out[key][idx] = vals
            if key == "phase":
                ch = rows_mat[:, a + 14].view(np.uint8).astype(np.int16) - ord("0")
                lli[idx] = np.where((ch >= 0) & (ch <= 9), ch, 0).astype(np.int8)
    has_code = np.isfinite(out["code"]) & (out["code"] > 0)
    sel = np.nonzero(has_code)[0]
    return ObsData(
        path=str(path),
        epoch_time_s=np.array(ep_time, dtype=float),
        epoch_flag=np.array(ep_flag, dtype=np.int8),
        epoch_line=np.array(ep_line, dtype=np.int64),
        epoch_idx=np.array(row_epoch, dtype=np.int64)[sel],
        sat=sat[sel],
        code_m=out["code"][sel],
        phase_cyc=out["phase"][sel],
        doppler_hz=out["doppler"][sel],
        cn0_dbhz=out["cn0"][sel],
        lli=lli[sel],
        code_type=code_type[sel],
        glo_freq_num=glo_freq,
        approx_pos_ecef_m=approx,
        warnings=warnings,
        header=meta,
    )


def _read_records_v3(lines, start, path, chosen, warnings):
    """RINEX 3 epochs -> (epoch times as written, flags, lines, row epoch, row sat, row line, satellite lines).

    The epoch loop checks each record's block of satellite lines; the
    satellite ids of all blocks are then parsed at once.
    """
    ep_time: list[float] = []
    ep_flag: list[int] = []
    ep_line: list[int] = []
    blocks: list[list[str]] = []
    first_lines: list[int] = []
    i = start
    n_lines = len(lines)
    while i < n_lines:
        line = lines[i]
        if line[:1] != ">":
            if not line.strip():
                i += 1
                continue
            raise InputError(path, f"expected an epoch record starting with '>', got {line[:20].rstrip()!r}", i + 1)
        t, flag, nsat = _epoch_time(line, path, i + 1)
        if flag in (2, 3, 4, 5, 6):  # events: nsat header lines follow; 6: cycle-slip records
            i += 1 + nsat
            continue
        if flag > 6:
            raise InputError(path, f"unknown epoch flag {flag}", i + 1)
        if i + nsat >= n_lines:
            warnings.append(f"{path}:{i + 1}: file ends inside this epoch ({n_lines - i - 1} of {nsat} satellites); epoch dropped")
            break
        block = lines[i + 1 : i + 1 + nsat]
        for k, sl in enumerate(block):
            if sl[:1] == ">":
                raise InputError(path, f"epoch declares {nsat} satellites but only {k} follow", i + 1)
            if not sl.strip():
                raise InputError(path, f"blank line where satellite {k + 1} of {nsat} of the epoch at line {i + 1} should be", i + k + 2)
        ep_time.append(t)
        ep_flag.append(flag)
        ep_line.append(i + 1)
        blocks.append(block)
        first_lines.append(i + 2)
        i += nsat + 1
    counts = np.array([len(b) for b in blocks], dtype=np.int64)
    all_lines = [sl for b in blocks for sl in b]
    row_epoch = np.repeat(np.arange(len(blocks)), counts)
    row_line = np.repeat(np.array(first_lines, dtype=np.int64), counts) + (np.arange(len(all_lines)) - np.repeat(np.cumsum(counts) - counts, counts))
    if not all_lines:
        return ep_time, ep_flag, ep_line, [], [], [], []
    ids = np.array([sl[:3] for sl in all_lines], dtype="<U3")
    codes = ids.view(np.uint32).reshape(-1, 3)  # code points: system letter, two PRN digits
    letter = np.where(codes[:, 0] == 32, ord("G"), codes[:, 0])  # a blank system letter is GPS (RTKLIB satid2no does the same)
    keep = np.isin(letter, [ord(c) for c in chosen])
    idx = np.nonzero(keep)[0]
    c1, c2 = codes[idx, 1].astype(np.int64), codes[idx, 2].astype(np.int64)
    d1, d2 = (c1 >= 48) & (c1 <= 57), (c2 >= 48) & (c2 <= 57)
    # 'G05', 'G 5' and (as int() reads it) 'G5 '
    prn = np.where(d1 & d2, (c1 - 48) * 10 + c2 - 48, np.where((c1 == 32) & d2, c2 - 48, np.where(d1 & (c2 == 32), c1 - 48, -1)))
    ok = (prn >= 1) & (prn <= 99)
    if not ok.all():
        j = idx[np.argmin(ok)]
        raise InputError(path, f"garbled satellite id {all_lines[j][:3]!r}", int(row_line[j]))
    sat_codes = np.stack([letter[idx], 48 + prn // 10, 48 + prn % 10], axis=1).astype(np.uint32)
    row_sat = np.ascontiguousarray(sat_codes).view("<U3").ravel()
    return ep_time, ep_flag, ep_line, row_epoch[idx], row_sat, row_line[idx], [all_lines[j] for j in idx]


# Two epoch records closer than this are the same epoch written twice [s].
_DUPLICATE_TOL_S = 1e-3


def _time_order(ep_time, ep_line, path, warnings) -> list[int] | None:
    """Epoch order for a file whose epochs go back in time or repeat.

    Returns the indices of the epochs to keep, in time order, or None when the file is already strictly increasing (the
    normal case, no copy). A repeated epoch (same time within 1 ms, e.g. a
    logger that wrote a record twice) keeps its first record; epochs out of
    order (e.g. two logs concatenated) are sorted. Both are reported in
    ``warnings`` with the line of the first offender, never silently: the
    estimators downstream assume strictly increasing time.
    """
    t = np.asarray(ep_time, dtype=float)
    if t.size < 2 or np.all(np.diff(t) > _DUPLICATE_TOL_S):
        return None
    back = np.nonzero(np.diff(t) < -_DUPLICATE_TOL_S)[0]
    order = np.argsort(t, kind="stable")
    ts = t[order]
    dup = np.concatenate([[False], np.diff(ts) <= _DUPLICATE_TOL_S])
    if back.size:
        warnings.append(f"{path}:{ep_line[back[0] + 1]}: {back.size} epoch record(s) go back in time; epochs sorted by time")
    if dup.any():
        first = int(order[np.argmax(dup)])
        warnings.append(f"{path}:{ep_line[first]}: {int(dup.sum())} repeated epoch record(s) dropped (first record of each time kept)")
    return order[~dup].tolist()



def _field_at(line: str, a: int) -> str:
    return line[a : a + 14]
