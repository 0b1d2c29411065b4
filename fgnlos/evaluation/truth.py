"""Ground-truth readers and time matching.

Formats:

``csv``
    The headerless UrbanNav ``groundTruth_TST.csv``: ``week, tow_s, lat_deg,
    lon_deg, h_ell_m`` (GPS time, 1 Hz).
``span``
    A NovAtel SPAN-style table as UrbanNav's ``UrbanNav_TST_GT_raw.txt``:
    whitespace-separated, header lines, columns ``UTCTime Week GPSTime
    Latitude(D M S) Longitude(D M S) H-Ell ... Heading`` (latitude and
    longitude as three columns each: degrees, minutes, seconds).

``detect_format`` tells them apart from the first data line.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from fgnlos.errors import InputError
from fgnlos.parsing import is_float as _is_number
from fgnlos.gnss.gpstime import week_tow_to_gps_s
from fgnlos.gnss.types import Truth


def detect_format(path) -> str:
    path = Path(path)
    try:
        with open(path, "r", errors="replace") as fh:
            for line in fh:
                s = line.strip()
                if not s:
                    continue
                if "," in s:
                    return "csv"
                toks = s.split()
                if any(t.lower().startswith(("utctime", "week", "gpstime")) for t in toks):
                    return "span"
                if len(toks) >= 10:
                    return "span"
                break
    except OSError as err:
        raise InputError(path, f"cannot read truth file ({err.strerror})") from None
    raise InputError(path, "cannot detect the truth format (expected 'week,tow,lat,lon,h' CSV or a SPAN table); set data.truth_format")


def read_truth(path, fmt: str = "auto") -> Truth:
    """Read a ground-truth file; ``fmt`` is 'auto', 'csv' or 'span'."""
    path = Path(path)
    if not path.exists():
        raise InputError(path, "truth file does not exist")
    if fmt == "auto":
        fmt = detect_format(path)
    if fmt == "csv":
        return _read_csv(path)
    if fmt == "span":
        return _read_span(path)
    raise InputError(path, f"unknown truth format '{fmt}' (auto, csv, span)")


def _read_csv(path: Path) -> Truth:
    rows = []
    with open(path, "r", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            s = line.strip()
            if not s or s.startswith("#"):
                continue
            parts = s.split(",")
            if len(parts) < 5:
                raise InputError(path, f"expected 5 columns 'week,tow,lat,lon,h', got {len(parts)}", lineno)
            try:
                rows.append([float(p) for p in parts[:5]])
            except ValueError:
                raise InputError(path, f"non-numeric value in {s[:60]!r}", lineno) from None
    if not rows:
        raise InputError(path, "no truth records")
    a = np.array(rows)
    return Truth(time_s=week_tow_to_gps_s(a[:, 0], a[:, 1]), lat_deg=a[:, 2], lon_deg=a[:, 3], height_m=a[:, 4], source=str(path))


def _read_span(path: Path) -> Truth:
    rows = []
    heading_col = None
    with open(path, "r", errors="replace") as fh:
        for lineno, line in enumerate(fh, 1):
            toks = line.split()
            if not toks:
                continue
            if not _is_number(toks[0]):
                # header: locate the heading column among the names (lat/lon expand to 3 columns)
                names = []
                for t in toks:
                    names.extend([t] * 3 if t.lower().startswith(("latitude", "longitude")) else [t])
                for k, t in enumerate(names):
                    if t.lower().startswith("heading"):
                        heading_col = k
                continue
            if len(toks) < 10:
                raise InputError(path, f"expected at least 10 columns (UTCTime Week GPSTime lat(DMS) lon(DMS) H-Ell), got {len(toks)}", lineno)
            try:
                v = [float(t) for t in toks]
            except ValueError:
                raise InputError(path, f"non-numeric value in {line.strip()[:60]!r}", lineno) from None
            week, tow = v[1], v[2]
            lat = _dms(v[3], v[4], v[5])
            lon = _dms(v[6], v[7], v[8])
            h = v[9]
            hd = v[heading_col] if heading_col is not None and heading_col < len(v) else np.nan
            rows.append([week, tow, lat, lon, h, hd])
    if not rows:
        raise InputError(path, "no truth records")
    a = np.array(rows)
    return Truth(
        time_s=week_tow_to_gps_s(a[:, 0], a[:, 1]), lat_deg=a[:, 2], lon_deg=a[:, 3], height_m=a[:, 4],
        heading_rad=np.radians(a[:, 5]), source=str(path),
    )


def _dms(d, m, s):
    sign = -1.0 if d < 0 or (d == 0 and str(d).startswith("-")) else 1.0
    return sign * (abs(d) + m / 60.0 + s / 3600.0)



def match_truth(epoch_time_s: np.ndarray, truth: Truth, tolerance_s: float = 0.1) -> np.ndarray:
    """Index of the truth record nearest each epoch, -1 when farther than ``tolerance_s``.

    UrbanNav u-blox epochs are stamped at x.997 s against 1 Hz truth at whole
    seconds: the nearest second is 0.003 s away, well inside the default 0.1 s.
    """
    t = np.asarray(epoch_time_s, dtype=float)
    order = np.argsort(truth.time_s)
    ts = truth.time_s[order]
    if len(ts) == 0:
        return np.full(len(t), -1)
    k = np.clip(np.searchsorted(ts, t), 1, max(len(ts) - 1, 1))
    k0 = np.clip(k - 1, 0, len(ts) - 1)
    k1 = np.clip(k, 0, len(ts) - 1)
    pick = np.where(np.abs(ts[k0] - t) <= np.abs(ts[k1] - t), k0, k1)
    ok = np.abs(ts[pick] - t) <= tolerance_s
    return np.where(ok, order[pick], -1)
