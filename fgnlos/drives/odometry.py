"""Odometry of a RINEX drive from a CSV of forward speed and yaw rate (``data.odometry``).

Columns (header, order free): ``time_s`` (GPS seconds, the pseudoranges'
clock), ``speed_mps`` (forward, body x), ``yaw_rate_radps`` (about body z
up, counter-clockwise positive: a left turn is positive, the heading then
decreases), ``speed_sigma_mps`` and ``yaw_rate_sigma_radps`` (1-sigma per
sample). A car does not slide: the lateral and vertical body speeds are
zero with the speed's sigma. The records become the same
:class:`fgnlos.io.smartloc.Odometry` as smartLoc's ``odom3`` lines, so the
graphs use them through :class:`fgnlos.io.odometry.OdometrySource` when
``graph.odometry`` is true.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

from fgnlos.errors import InputError

COLUMNS = ("time_s", "speed_mps", "yaw_rate_radps", "speed_sigma_mps", "yaw_rate_sigma_radps")


def read_odometry_csv(path):
    """The CSV (module docstring) -> Odometry; a bad line is an InputError naming the file and line."""
    from fgnlos.io.smartloc import Odometry

    p = Path(path)
    if not p.exists():
        raise InputError(p, "odometry file does not exist (config key 'data.odometry')")
    rows = []
    with open(p, newline="") as fh:
        rd = csv.reader(fh)
        cols = [c.strip() for c in next(rd, [])]
        missing = [c for c in COLUMNS if c not in cols]
        if missing:
            raise InputError(p, f"odometry header lacks column(s) {', '.join(missing)} (expected {','.join(COLUMNS)})", 1)
        idx = [cols.index(c) for c in COLUMNS]
        for ln, row in enumerate(rd, start=2):
            if not row or not "".join(row).strip():
                continue
            try:
                v = [float(row[i]) for i in idx]
            except (ValueError, IndexError):
                raise InputError(p, f"malformed odometry line {','.join(row)[:60]!r}", ln) from None
            if not all(np.isfinite(v)):
                raise InputError(p, "non-finite odometry value", ln)
            if v[3] < 0 or v[4] < 0:
                raise InputError(p, "negative odometry sigma", ln)
            if rows and v[0] <= rows[-1][0]:
                raise InputError(p, f"odometry times must increase ({v[0]!r} after {rows[-1][0]!r} s)", ln)
            rows.append(v)
    if len(rows) < 2:
        raise InputError(p, f"{len(rows)} odometry rows; the graphs need at least two")
    a = np.asarray(rows, float)
    z = np.zeros(len(a))
    var_v = a[:, 3] ** 2
    return Odometry(a[:, 0], np.column_stack([a[:, 1], z, z]), np.column_stack([z, z, a[:, 2]]),
                    np.column_stack([var_v, var_v, var_v]), np.column_stack([z, z, a[:, 4] ** 2]))
