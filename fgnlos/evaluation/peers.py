"""Reference solutions from peer software, run in-process for cross-checks.

RTKLIB through ``pyrtklib`` (a dev/test dependency, RTKLIB 2.4.3's
``pntpos``). Note that this RTKLIB version rejects a fix whose post-fit
chi-square test fails (``valsol``); in a deep canyon that rejects most
epochs, so :func:`rtklib_spp` returns the converged position of every epoch
with the chi-square verdict beside it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

# Unix time of the GPS epoch (1980-01-06): RTKLIB's gtime_t counts Unix seconds
_GPS_EPOCH_UNIX_S = 315964800.0


@dataclass
class RtklibSpp:
    epoch_time_s: np.ndarray  # (n,) GPS seconds
    pos_ecef_m: np.ndarray  # (n,3), NaN where RTKLIB did not converge
    valid: np.ndarray  # (n,) bool: RTKLIB accepted the fix (chi-square and GDOP tests)
    n_sat: np.ndarray  # (n,)
    message: list  # (n,) RTKLIB's message for rejected epochs
    read_s: float
    solve_s: float


def rtklib_spp(obs_path, nav_paths, elev_mask_deg=15.0, systems=("G", "C")) -> RtklibSpp:
    """RTKLIB single-point positioning (broadcast iono, Saastamoinen) over a whole file."""
    import pyrtklib as rk

    t0 = time.perf_counter()
    obs, nav, sta = rk.obs_t(), rk.nav_t(), rk.sta_t()
    rk.readrnx(str(obs_path), 1, "", obs, nav, sta)
    for p in nav_paths:
        rk.readrnx(str(p), 1, "", obs, nav, sta)
    rk.sortobs(obs)
    rk.uniqnav(nav)
    t1 = time.perf_counter()
    opt = rk.prcopt_default
    opt.mode = rk.PMODE_SINGLE
    sysmask = {"G": rk.SYS_GPS, "C": rk.SYS_CMP, "E": rk.SYS_GAL, "R": rk.SYS_GLO, "J": rk.SYS_QZS}
    opt.navsys = int(np.bitwise_or.reduce([sysmask[s] for s in systems]))
    opt.elmin = float(np.radians(elev_mask_deg))
    opt.ionoopt = rk.IONOOPT_BRDC
    opt.tropopt = rk.TROPOPT_SAAS
    opt.sateph = rk.EPHOPT_BRDC
    times, pos, valid, ns, msgs = [], [], [], [], []
    i = 0
    while i < obs.n:
        m = 0
        while i + m < obs.n and rk.timediff(obs.data[i + m].time, obs.data[i].time) <= 0.05:
            m += 1
        sol = rk.sol_t()
        sat = rk.Arr1Dssat_t(rk.MAXSAT)
        azel = rk.Arr1Ddouble(2 * m)
        msg = rk.Arr1Dchar(100)
        stat = rk.pntpos(obs.data[i : i + m].ptr, m, nav, opt, sol, azel, sat.ptr, msg)
        t = obs.data[i].time
        times.append(t.time + t.sec - _GPS_EPOCH_UNIX_S)
        rr = np.array([sol.rr[0], sol.rr[1], sol.rr[2]])
        pos.append(rr if np.linalg.norm(rr) > 1e6 else np.full(3, np.nan))
        valid.append(bool(stat))
        ns.append(int(sol.ns))
        first = msg[0]  # pyrtklib returns the C string from an offset as str
        text = first.split("\x00")[0] if isinstance(first, str) else ""
        msgs.append(text)
        i += m
    t2 = time.perf_counter()
    return RtklibSpp(np.array(times), np.array(pos), np.array(valid), np.array(ns), msgs, t1 - t0, t2 - t1)
