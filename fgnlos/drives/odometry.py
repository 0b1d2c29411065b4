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

The dead-reckoning odometer of a recorded drive (:func:`recorded_odometer`)
is a different input: the facade map (``lidar.map_s``) and the window height
prior (``lidar.prior: window``) move the vehicle between epochs by dead
reckoning (:func:`fgnlos.nlos.facade_map.dead_reckon`), which needs a speed
and a heading per epoch. A recording has no wheel-speed odometer, so the
speed comes from its GNSS Doppler: a velocity WLS per epoch
(:func:`doppler_velocity_wls`), projected on the heading. The heading is the
recording's INS heading table (``lidar.heading_file``), else the IMU's yaw
(``ins.imu``: the body-z gyro integrated and aligned to the Doppler course). Neither comes from the truth file. It feeds no graph factor
(the graphs have the Doppler rows themselves).
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError, InputError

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


# --------------------------------------------------------------------------- dead-reckoning odometer

DOPPLER_MIN_ROWS = 5  # velocity (3) + the receiver clock drift, and one redundant row to check them
DOPPLER_REJECT_MPS = 1.0  # a range-rate residual above this is a bad Doppler (cycle slip, wrong satellite velocity)
COURSE_MIN_SPEED_MPS = 1.0  # below this the Doppler velocity's direction is no heading


def doppler_velocity_wls(table, pos_ecef_m, min_rows: int = DOPPLER_MIN_ROWS,
                         reject_mps: float = DOPPLER_REJECT_MPS) -> np.ndarray:
    """(E,3) receiver velocity [m/s, ECEF] per epoch from the Doppler rows alone; NaN where unsolved.

    Model (GTSAM 4.3 ``DopplerFactor``'s, conventions.md), equal weights, one
    receiver clock drift ``d`` [m/s] for all constellations (one oscillator:
    the inter-system biases are offsets in range, not in range rate; RTKLIB's
    velocity estimate does the same), so 4 rows solve an epoch::

        -lambda D = u.(v_sat - v) + w_e/c (vs_x r_y + s_x v_y - vs_y r_x - s_y v_x) + d - c drift_sat

    with ``u`` the unit line of sight from ``pos_ecef_m[epoch]`` (the WLS
    fix: a 20 m position error turns ``u`` by 1e-6 rad, < 1 cm/s of range
    rate). The largest residual above ``reject_mps`` is dropped and the epoch
    solved again while the rows stay above ``min_rows``.
    """
    from fgnlos.gnss.constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS

    n_ep = table.n_epochs
    out = np.full((n_ep, 3), np.nan)
    pos = np.asarray(pos_ecef_m, float)
    drift = table.sat_clock_drift_sps
    ok = (table.usable & np.isfinite(table.doppler_hz) & np.isfinite(table.wavelength_m)
          & np.all(np.isfinite(table.sat_vel_ecef_mps), axis=1) & np.all(np.isfinite(table.sat_pos_ecef_m), axis=1))
    k_sag = OMEGA_EARTH_RADPS / SPEED_OF_LIGHT_MPS
    for k, rows in enumerate(table.epoch_rows()):
        rows = rows[ok[rows]]
        r = pos[k]
        if len(rows) < min_rows or not np.all(np.isfinite(r)):
            continue
        s, vs = table.sat_pos_ecef_m[rows], table.sat_vel_ecef_mps[rows]
        d = s - r
        u = d / np.linalg.norm(d, axis=1, keepdims=True)
        A_v = -u + k_sag * np.stack([-s[:, 1], s[:, 0], np.zeros(len(s))], axis=1)
        dr = np.where(np.isfinite(drift[rows]), drift[rows], 0.0)
        const = np.einsum("ij,ij->i", u, vs) + k_sag * (vs[:, 0] * r[1] - vs[:, 1] * r[0]) - SPEED_OF_LIGHT_MPS * dr
        rhs = -table.doppler_hz[rows] * table.wavelength_m[rows] - const
        keep = np.ones(len(rows), bool)
        while True:
            A = np.column_stack([A_v[keep], np.ones(int(keep.sum()))])
            x, *_ = np.linalg.lstsq(A, rhs[keep], rcond=None)
            res = np.abs(A @ x - rhs[keep])
            worst = int(np.argmax(res))
            if res[worst] <= reject_mps:
                out[k] = x[:3]
                break
            if keep.sum() - 1 < min_rows:
                break
            keep[np.flatnonzero(keep)[worst]] = False
    return out


@dataclass(frozen=True)
class Odometer:
    """Speed and heading per GNSS epoch for dead reckoning.

    speed_mps : (E,) forward speed [m/s]; heading_rad : (E,) clockwise from north;
    source : what they were derived from (for the log and error messages).
    """

    time_s: np.ndarray
    speed_mps: np.ndarray
    heading_rad: np.ndarray
    source: str


def doppler_course(table, pos_ecef_m) -> tuple[np.ndarray, np.ndarray]:
    """(course over ground [rad, clockwise from north], horizontal speed [m/s]) per epoch from the
    Doppler velocity WLS (:func:`doppler_velocity_wls`) at ``pos_ecef_m``; NaN where unsolved."""
    vel = doppler_velocity_wls(table, pos_ecef_m)
    venu = _ecef_to_enu_rows(vel, pos_ecef_m)
    return np.mod(np.arctan2(venu[:, 0], venu[:, 1]), 2 * np.pi), np.hypot(venu[:, 0], venu[:, 1])


def heading_inputs(cfg: dict) -> str | None:
    """Where the recorded drive's dead-reckoning heading comes from (config alone), or None."""
    if (cfg.get("lidar") or {}).get("heading_file"):
        return "lidar.heading_file"
    ins_src = (cfg.get("ins") or {}).get("imu")
    if ins_src not in (None, "", "sim"):
        return "ins.imu"
    return None


def _ecef_to_enu_rows(vel_ecef, pos_ecef):
    from fgnlos.frames import ecef_R_enu
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad

    out = np.full_like(vel_ecef, np.nan)
    for k in np.flatnonzero(np.isfinite(vel_ecef).all(axis=1) & np.isfinite(pos_ecef).all(axis=1)):
        la, lo, _ = ecef_to_geodetic_rad(pos_ecef[k])
        out[k] = ecef_R_enu(float(la), float(lo)).T @ vel_ecef[k]
    return out


def _fill_in_time(t, x, what: str, where: str):
    """Linear interpolation of the NaN entries of ``x`` over time (ends held); InputError when all are NaN."""
    ok = np.isfinite(x)
    if not ok.any():
        raise InputError(where, f"no epoch gives {what}")
    return np.interp(t, t[ok], x[ok])


COURSE_FIT_HALF_S = 20.0  # half width of the window aligning the gyro's yaw to the Doppler course [s]: chosen on canyon1 seed 2 (300 s; 10/20/30/45 s gave max errors 20.7/0.66/0.78/0.87 deg)


def imu_heading_rad(imu, time_s, vel_enu, lat_rad: float, half_s: float = COURSE_FIT_HALF_S) -> np.ndarray:
    """Heading per epoch from the IMU's body-z gyro, aligned to the Doppler course over ground.

    The gyro's z (body z up, counter-clockwise positive) less the Earth rate's
    vertical part ``w_e sin(lat)`` is the heading rate with the opposite sign;
    integrated (trapezoid) it is the yaw up to an offset and the gyro's
    turn-on bias (a consumer MEMS unit: ~0.3 deg/s, 18 deg a minute). Both are
    taken out by a straight line fitted to ``course - yaw`` over the epochs
    moving faster than ``COURSE_MIN_SPEED_MPS`` within ``half_s`` of each
    epoch (course = atan2(v_e, v_n) of the Doppler velocity, ~0.2 deg at 6 m/s):
    the gyro keeps the heading through turns and standstills, the course
    holds it over minutes.
    """
    from fgnlos.gnss.constants import OMEGA_EARTH_RADPS

    t_imu = np.asarray(imu.time_s, float)
    t = np.asarray(time_s, float)
    rate = -(np.asarray(imu.gyro_radps, float)[:, 2] - OMEGA_EARTH_RADPS * np.sin(lat_rad))
    yaw = np.r_[0.0, np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(t_imu))]
    yaw_ep = np.interp(t, t_imu, yaw)
    hspeed = np.hypot(vel_enu[:, 0], vel_enu[:, 1])
    moving = np.flatnonzero(np.isfinite(hspeed) & (hspeed > COURSE_MIN_SPEED_MPS))
    if len(moving) < 2:
        raise InputError(imu.source or "ins.imu", "the Doppler velocity exceeds "
                         f"{COURSE_MIN_SPEED_MPS:g} m/s at fewer than two epochs: no course aligns the IMU heading")
    course = np.arctan2(vel_enu[moving, 0], vel_enu[moving, 1])
    off = np.unwrap(np.angle(np.exp(1j * (course - yaw_ep[moving]))))
    tm = t[moving]
    out = np.empty(len(t))
    for k in range(len(t)):
        near = np.abs(tm - t[k]) <= half_s
        if near.sum() < 2:  # no course nearby: the nearest two moving epochs
            near = np.zeros(len(tm), bool)
            near[np.argsort(np.abs(tm - t[k]))[:2]] = True
        x = tm[near] - t[k]
        A = np.column_stack([np.ones(near.sum()), x])
        c, *_ = np.linalg.lstsq(A, off[near], rcond=None)
        out[k] = yaw_ep[k] + c[0]
    return np.mod(out, 2.0 * np.pi)


def recorded_odometer(cfg: dict, drive, heading_table=None) -> Odometer:
    """The dead-reckoning odometer of a recorded drive (module section doc), from its data only.

    Speed: the Doppler velocity WLS at the previous WLS fixes, in the local
    ENU frame, projected on the heading (lateral noise does not bias it);
    epochs without a Doppler solution take the speed interpolated in time.
    Heading: ``heading_table`` (the INS heading, :class:`fgnlos.io.recording.HeadingTable`)
    when given, else the IMU yaw (:func:`imu_heading_rad`). A drive with
    Doppler at fewer than half its epochs is an InputError naming the obs
    file, one without a heading source a ConfigError on ``lidar.map_s``.
    """
    from .rinex import previous_fixes

    t = np.asarray(drive.table.epoch_time_s, float)
    obs_name = (cfg.get("data") or {}).get("obs") or drive.name
    pos = previous_fixes(drive.wls, drive.table, getattr(drive.source, "approx_pos_ecef_m", None))
    vel = doppler_velocity_wls(drive.table, pos)
    solved = np.isfinite(vel).all(axis=1)
    if solved.sum() < max(2, 0.5 * len(t)):
        lc = cfg.get("lidar") or {}
        key = "lidar.map_s" if float(lc.get("map_s") or 0) > 0 else \
            "lidar.prior: window" if lc.get("prior") == "window" else "lidar.heading: ins (the IMU yaw)"
        raise InputError(obs_name, f"only {int(solved.sum())} of {len(t)} epochs have {DOPPLER_MIN_ROWS}+ usable Doppler "
                         f"observations: {key} needs a Doppler-derived speed for dead reckoning")
    venu = _ecef_to_enu_rows(vel, pos)
    if heading_table is not None:
        heading = heading_table.at(t)
        src = f"Doppler velocity + INS heading ({heading_table.source})"
    elif heading_inputs(cfg) == "ins.imu":
        from fgnlos.io.recording import read_imu
        from fgnlos.gnss.geometry import ecef_to_geodetic_rad

        ins = cfg.get("ins") or {}
        imu = read_imu(ins["imu"], ins.get("imu_rate_hz"), ins.get("body_T_imu"))
        lat = float(ecef_to_geodetic_rad(pos[int(np.argmax(solved))])[0])
        heading = imu_heading_rad(imu, t, venu, lat)
        src = f"Doppler velocity + IMU yaw ({ins['imu']})"
    else:
        raise ConfigError("lidar.map_s", "needs a heading for dead reckoning: this drive has neither "
                          "lidar.heading_file (an INS heading table) nor ins.imu")
    speed = venu[:, 0] * np.sin(heading) + venu[:, 1] * np.cos(heading)
    speed = _fill_in_time(t, speed, "a Doppler speed", obs_name)
    return Odometer(t, speed, heading, src)


def dead_reckoned_priors(win_pos_ecef_m: np.ndarray, win_solved: np.ndarray, dr_enu_m: np.ndarray,
                         fallback_ecef_m: np.ndarray) -> np.ndarray:
    """(E,3) height-lookup priors of ``lidar.prior: window``, for simulated and recorded drives alike.

    Epoch k's prior is the previous epoch's smoothed fix ``win_pos_ecef_m[k-1]``
    moved by the odometer's dead-reckoned step ``dr_enu_m[k] - dr_enu_m[k-1]``
    (E,2 east/north [m]; the step is applied in the fix's local ENU frame, with no
    vertical step); ``fallback_ecef_m`` (E,3) where the window has no previous fix.
    """
    from fgnlos.frames import ecef_R_enu
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad

    out = np.array(fallback_ecef_m, float, copy=True)
    for k in range(1, len(out)):
        if win_solved[k - 1]:
            la, lo, _ = ecef_to_geodetic_rad(win_pos_ecef_m[k - 1])
            out[k] = win_pos_ecef_m[k - 1] + ecef_R_enu(float(la), float(lo)) @ np.r_[dr_enu_m[k] - dr_enu_m[k - 1], 0.0]
    return out
