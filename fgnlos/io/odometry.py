"""Reading odometry (``odom3`` lines: forward speed and yaw rate) and the ``graph.odometry*`` config keys.

The odometry factors themselves (chord rows between epochs, the dead-reckoned
track, the reference heading) are :mod:`fgnlos.factors.odometry`; their names
are re-exported here.
"""

from __future__ import annotations

from dataclasses import fields
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError, InputError
from fgnlos.factors.odometry import OdometryParams, OdometrySource, OdometryTrack, reference_yaw_offset
from fgnlos.parsing import is_float as _is_float
from fgnlos.io.smartloc import Odometry

__all__ = ["OdometryParams", "OdometrySource", "OdometryTrack", "read_odometry", "reference_yaw_offset", "split_graph_config"]

_ODOM_NUMBERS = 13  # t, v[3], w[3], var_v[3], var_w[3]


def split_graph_config(graph: dict | None) -> tuple[dict, OdometryParams | None]:
    """Split the YAML ``graph:`` section into (the GraphParams part, OdometryParams or None).

    ``odometry`` (true/false) switches the rows on; ``odometry_<name>`` keys
    set :class:`OdometryParams` fields. Both are removed from the returned
    dict (GraphParams rejects unknown keys). An unknown ``odometry_*`` key or
    a non-boolean ``odometry`` raises :class:`ConfigError`.
    """
    rest = dict(graph or {})
    on = rest.pop("odometry", False)
    if not isinstance(on, bool):
        raise ConfigError("graph.odometry", f"expected true/false, got {on!r}")
    names = {f.name for f in fields(OdometryParams)}
    kw = {}
    for key in [k for k in rest if str(k).startswith("odometry_")]:
        name = key[len("odometry_"):]
        if name not in names:
            raise ConfigError(f"graph.{key}", f"unknown key (known: {', '.join('odometry_' + n for n in sorted(names))})")
        kw[name] = rest.pop(key)
    return rest, (OdometryParams(**kw) if on else None)


def read_odometry(path) -> Odometry:
    """The ``odom3`` lines of a smartLoc/libRSF ``*_Input.txt`` file, checked.

    Same columns as :func:`fgnlos.io.smartloc.read_smartloc_input`; besides
    the column count it rejects a non-finite value, a negative variance and
    a time earlier than the previous line's, each as one :class:`InputError`
    naming the file and line. Other lines are skipped unread.
    """
    path = Path(path)
    if not path.exists():
        raise InputError(path, "does not exist")
    rows = []
    t_last = -np.inf
    with open(path, encoding="utf-8", errors="replace") as fh:
        for line_no, text in enumerate(fh, 1):
            if not text.startswith("odom3"):
                continue
            tok = text.split()
            if tok[0] != "odom3":
                continue
            if len(tok) < _ODOM_NUMBERS + 1:
                raise InputError(path, f"odom3 line has {len(tok)} columns, expected {_ODOM_NUMBERS + 1} (t v[3] w[3] var_v[3] var_w[3])", line_no)
            try:
                v = [float(x) for x in tok[1 : _ODOM_NUMBERS + 1]]
            except ValueError:
                bad = next(x for x in tok[1 : _ODOM_NUMBERS + 1] if not _is_float(x))
                raise InputError(path, f"odom3: '{bad}' is not a number", line_no) from None
            if not all(np.isfinite(v)):
                raise InputError(path, "odom3: value is not finite", line_no)
            var = v[7:]
            if min(var) < 0:
                i = int(np.argmin(var))
                what = ("var_vx", "var_vy", "var_vz", "var_wx", "var_wy", "var_wz")[i]
                raise InputError(path, f"odom3 variance {what} = {var[i]!r} is negative (column {9 + i})", line_no)
            if v[0] < t_last:
                raise InputError(path, f"odom3 time {v[0]!r} s is earlier than the previous odom3 line's {t_last!r} s", line_no)
            t_last = v[0]
            rows.append(v)
    o = np.asarray(rows, dtype=float).reshape(-1, _ODOM_NUMBERS)
    return Odometry(o[:, 0], o[:, 1:4], o[:, 4:7], o[:, 7:10], o[:, 10:13])
