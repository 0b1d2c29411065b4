"""Shared checks of the reliability suite: every reader outcome is either a
one-line FgnlosError naming the file, or data that satisfies its invariants."""

from __future__ import annotations

import re

import numpy as np

from fgnlos.errors import FgnlosError

SAT_ID = re.compile(r"^[GRECJ][0-9]{2}$")

OBS_HEADER = """\
     3.03           OBSERVATION DATA    M: Mixed            RINEX VERSION / TYPE
 -2419215.8865  5385498.5603  2405403.6314                  APPROX POSITION XYZ
G    4 C1C L1C D1C S1C                                      SYS / # / OBS TYPES
C    4 C2I L2I D2I S2I                                      SYS / # / OBS TYPES
                                                            END OF HEADER
"""


def obs_epoch(sec: float, sats=("G02", "G05", "C11"), flag: int = 0, code0: float = 21600712.022) -> str:
    """One epoch record of OBS_HEADER's layout at 2019-04-28 12:44:``sec`` GPST."""
    lines = [f"> 2019 04 28 12 44 {sec:10.7f}  {flag:d}{len(sats):3d}"]
    for k, s in enumerate(sats):
        lines.append(f"{s}{code0 + 1000.0 * k:14.3f}  {113512506.876 + k:14.3f}3 {445.146:14.3f}  {40.0 + k:14.3f}  ")
    return "\n".join(lines) + "\n"


def one_line_error(err: FgnlosError, path) -> str:
    msg = str(err)
    assert "\n" not in msg, msg
    if path is not None:
        assert str(path) in msg, msg
    return msg


def outcome(fn, path, *args, **kw):
    """Call a reader: return its data, or the FgnlosError (checked to be one line naming path).

    Any other exception type propagates and fails the test.
    """
    try:
        return fn(path, *args, **kw)
    except FgnlosError as err:
        one_line_error(err, path)
        return err


def check_obs(o) -> None:
    """Invariants of a valid ObsData."""
    n = len(o.sat)
    for name in ("epoch_idx", "code_m", "phase_cyc", "doppler_hz", "cn0_dbhz", "lli", "code_type"):
        assert len(getattr(o, name)) == n, name
    assert len(o.epoch_flag) == len(o.epoch_line) == o.n_epochs
    assert np.all(np.diff(o.epoch_time_s) > 0), "epochs must be strictly increasing"
    assert np.all(np.isfinite(o.epoch_time_s))
    if n:
        assert np.all(np.diff(o.epoch_idx) >= 0) and o.epoch_idx.min() >= 0 and o.epoch_idx.max() < o.n_epochs
        assert np.all(np.isfinite(o.code_m) & (o.code_m > 0))
        assert all(SAT_ID.match(s) for s in o.sat), set(o.sat)
    assert all(isinstance(w, str) and "\n" not in w for w in o.warnings)


def check_nav(nav) -> None:
    for tab in (nav.gps, nav.bds, nav.gal, nav.qzs, nav.glo):
        if tab is None:
            continue
        assert len(tab) > 0
        assert all(SAT_ID.match(s) for s in tab.sat), set(tab.sat)
        assert np.all(np.isfinite(tab.toe_s))
        if hasattr(tab, "sqrt_a"):
            for name in ("sqrt_a", "ecc", "af0_s", "toc_s"):
                assert np.all(np.isfinite(getattr(tab, name))), name


def check_cloud(pc) -> None:
    assert pc.xyz_m.ndim == 2 and pc.xyz_m.shape[1] == 3 and pc.xyz_m.dtype == np.float64
    assert pc.viewpoint_T.shape == (4, 4) and np.all(np.isfinite(pc.viewpoint_T))
    if pc.intensity is not None:
        assert len(pc.intensity) == pc.n
