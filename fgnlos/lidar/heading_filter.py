"""LiDAR-aided heading: the INS yaw fused with the scans' frame-to-frame yaw change.

The walls a scan sees are fixed in the world, so their directions in the body
frame change between two frames by minus the vehicle's yaw change (mod 180 deg:
a wall line has no sign). A frame's facades, detected with the INS heading h_k,
give each wall's body-frame direction as its ENU normal angle plus h_k
(:func:`body_wall_angles`); the yaw change between frames j < k is the common
difference of their walls' body angles (:func:`relative_yaw`), found as the mode
over all wall pairs within a gate around the INS's own change, so walls that
appear or disappear, cross streets (90 deg off) and turns do not need wall
identities: parallel walls (both sides of a street) give the same difference.

The smoother (:func:`smooth_heading`) solves, over the whole drive, for the
correction c_k = h_k - h_ins_k:

    c_k = 0                       +- sigma_ins   (the INS yaw, one per epoch)
    c_k - c_j = dh_lidar - dh_ins +- sigma_link  (one per LiDAR link j -> k)

a sparse linear least squares problem (for links between consecutive epochs
only, the Rauch-Tung-Striebel smoother of the scalar random walk). Like the
window prior (``lidar.prior: window``), it is a post-processing estimate: epoch
k's heading uses the frames after k. The noises
come from the data, never from the truth or the configured noise: a link's
sigma_link from the spread of the wall pairs that support it
(:func:`relative_yaw`), and sigma_ins from the link residuals
r = dh_lidar - dh_ins = -(e_k - e_j) + link noise, whose variance over the
links between consecutive epochs is 2 sigma_ins^2 + sigma_link^2 for white INS
yaw errors e (a robust MAD estimate). When the estimated INS noise does not
stand out (``HeadingFilterParams.min_ins_sigma_deg``, ``min_ratio``: an exact
INS, as in the simulation's presets, or a drive whose walls do not show it),
the INS yaw is returned unchanged. The scans cannot tell a constant or slowly
drifting yaw error from a turn of the world: tied together by the links, the
epochs keep one common error, the mean of the INS errors (sigma_ins / sqrt(n)
over n linked epochs). An optional course over ground (the GNSS Doppler
velocity's direction) adds c_k = course_k - h_ins_k +- sigma_course on epochs
of straight driving, an absolute reference that averages that offset down
(:func:`_course_terms`; sigma_course from its residuals, too). An INS yaw whose
error drifts slowly (an IMU's yaw: gyro bias, alignment) shows no white noise in
the links, so it would pass through, and where the links do show white noise the
white prior holds on to the slow error's level; the course terms show that level,
and where they stand out (``drift_z``) the same problem is solved with the INS
prior about a free common level (:func:`_drift_correction`).

:func:`rotate_facades` then moves a frame's facades to the corrected heading:
with p_enu = R_z(yaw) R_pitch R_roll (p_body - lever arm) (``fgnlos.frames.enu_R_body``,
``fgnlos.lidar.transform``), changing the heading by d turns every point of the
antenna-centred ENU frame by -d about its vertical axis through the antenna,
exactly, so this equals detecting again with the corrected heading except for
the height-list lookup (done at the INS-posed facade's place).
"""

from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np

from .types import Facades


@dataclass(frozen=True)
class HeadingFilterParams:
    """Settings of :func:`smooth_heading` (by reasoning, or measured on tuning seeds where said).

    max_lag 3: each frame is linked to the 3 frames before it (1-3 s at 1 Hz);
      the longer links tie the estimate over a frame without walls (longer lags
      leave more yaw change than the gate allows in a turn at 8 deg INS noise).
    gate_deg 30: a link's yaw change lies within 30 deg of the INS's own change
      (3 sigma of the difference of two 8 deg INS errors is 34 deg); walls 90 deg
      off (cross streets) fall outside it.
    tol_deg 1.0: pairs within 1 deg of the mode support it (a 6 m wall fitted to
      rms 0.15 m is known to ~1.4 deg at worst, a long one to 0.1 deg).
    min_support_m 20: the supporting walls (the shorter of each pair) sum to at
      least 20 m: one long wall or a few short ones.
    floor_deg 0.02: the least std of a link (a single wall pair shows no spread).
      On a drive with an exact yaw the link residuals' spread is all link noise:
      var(r) = 2 sigma_ins^2 + sigma_link^2 gave an "INS noise" of 0.009 deg on
      tuning seed 11 of canyon2, so the links are good to ~0.015 deg there; a
      looser floor lets the course terms bend the chain of links.
    min_links 10: fewer links between consecutive epochs than this estimate no
      noise: the INS yaw is kept.
    min_ins_sigma_deg 0.1, min_ratio 1.0: the correction is applied only when the
      estimated INS noise exceeds 0.1 deg and the median link std. A 0.1 deg yaw
      error moves an edge end 100 m away by 0.17 m across the line of sight, a third
      of the end's own std (``PerceptionParams.end_sigma_m`` 0.5 m): below it there is
      nothing to gain and the INS yaw passes through unchanged (an exact INS, as in
      the simulation's presets, gives results identical to no filter).
    course_min_speed_mps 2: slower, a few cm/s of Doppler velocity error turn the
      course by degrees (and a standing vehicle has none).
    course_max_turn_deg 1.0: the course over ground stands for the heading only where the
      vehicle drives straight (the smoothed heading turns by at most 1 deg per epoch;
      in a turn, the antenna's lever arm and the tyres' slip angle set them apart).
    outlier_sigma 4: links whose residual after the solve exceeds 4 robust stds of
      all links' residuals are dropped and the problem solved once more.
    drift_z 4: the course terms' weighted mean of (course - heading so far) farther from 0
      than 4 of its standard errors is an INS yaw off by a slowly drifting error (an IMU
      yaw's gyro bias, its alignment), which consecutive links cannot see
      (:func:`_drift_correction`). 4: on the presets' exact
      INS the statistic was 0.09-2.45 (seeds 1-5 and 11-15 of both presets, about 180
      course terms each), and at most 0.67 with white yaw noise of 1 or 8 deg (canyon2,
      seeds 11-15), so those results are unchanged; an offset of 0.1 deg stands out over
      180 straight epochs of a 0.26 deg course (standard error 0.02 deg). On real
      multipath (UrbanNav TST) the course is good to 6.3 deg per epoch, its mean to 0.64 deg.
    """

    max_lag: int = 3
    gate_deg: float = 30.0
    tol_deg: float = 1.0
    min_support_m: float = 20.0
    floor_deg: float = 0.02
    min_links: int = 10
    min_ins_sigma_deg: float = 0.1
    min_ratio: float = 1.0
    course_min_speed_mps: float = 2.0
    course_max_turn_deg: float = 1.0
    outlier_sigma: float = 4.0
    drift_z: float = 4.0


@dataclass
class HeadingFilterResult:
    """The smoothed heading and what the smoother measured.

    heading_rad: (n,) clockwise from north, [0, 2pi) (the INS yaw where not applied)
    ins_sigma_deg / link_sigma_deg: the noise estimates from the link residuals (NaN: too few links)
    n_links: LiDAR links used; applied: whether the correction was applied
    course_sigma_deg / n_course: the course terms' estimated std and number (NaN / 0: none used)
    """

    heading_rad: np.ndarray
    ins_sigma_deg: float
    link_sigma_deg: float
    n_links: int
    applied: bool
    course_sigma_deg: float = float("nan")
    n_course: int = 0


def _wrap_half_pi(a):
    """Angles to [-pi/2, pi/2) (lines: mod pi)."""
    return np.mod(np.asarray(a, float) + np.pi / 2, np.pi) - np.pi / 2


def _wrap_pi(a):
    return np.mod(np.asarray(a, float) + np.pi, 2 * np.pi) - np.pi


def body_wall_angles(fac: Facades | None, heading_rad: float) -> tuple[np.ndarray, np.ndarray]:
    """(body-frame direction of each building wall's normal, mod pi [rad]; its length [m]).

    The ENU normal's angle counterclockwise from east is pi/2 - heading + the body
    angle, so the body angle is that angle + heading - pi/2 (``fgnlos.frames``).
    Temporary blockers (buses) are left out: they move.
    """
    if fac is None or fac.n == 0:
        return np.zeros(0), np.zeros(0)
    keep = ~fac.temporary_mask
    n = np.asarray(fac.normal_enu, float)[keep]
    phi = np.arctan2(n[:, 1], n[:, 0])
    length = np.linalg.norm((np.asarray(fac.f_enu_m) - np.asarray(fac.e_enu_m))[keep, :2], axis=1)
    return _wrap_half_pi(phi + heading_rad - np.pi / 2), length


def relative_yaw(ang_j, len_j, ang_k, len_k, dh_ins_rad: float, p: HeadingFilterParams) -> tuple[float, float] | None:
    """(yaw change h_k - h_j the walls of two frames show, its std) [rad], or None (no consistent walls).

    Every pair (wall of j, wall of k) proposes the change ang_k - ang_j taken mod pi
    nearest the INS's change ``dh_ins_rad``; pairs beyond ``gate_deg`` are dropped. The
    proposal with the most support (sum of the shorter wall's length over pairs within
    ``tol_deg``) wins, its supporters' length-weighted mean is the result. Its std is the
    supporters' weighted spread over the square root of their number (the walls' angle
    errors are independent), at least ``floor_deg`` (a single pair shows no spread).
    """
    if len(ang_j) == 0 or len(ang_k) == 0:
        return None
    res = _wrap_half_pi(np.subtract.outer(ang_k, ang_j) - dh_ins_rad).ravel()
    w = np.minimum.outer(len_k, len_j).ravel()
    ok = np.abs(res) <= np.radians(p.gate_deg)
    res, w = res[ok], w[ok]
    if len(res) == 0:
        return None
    tol = np.radians(p.tol_deg)
    near = np.abs(res[:, None] - res[None, :]) <= tol
    support = near @ w
    best = int(np.argmax(support))
    if support[best] < p.min_support_m:
        return None
    sel = near[best]
    ws, rs = w[sel], res[sel]
    mean = float(np.sum(ws * rs) / np.sum(ws))
    spread = float(np.sqrt(np.sum(ws * (rs - mean) ** 2) / np.sum(ws)))
    return dh_ins_rad + mean, max(spread / np.sqrt(len(rs)), np.radians(p.floor_deg))


def _mad_var(x) -> float:
    x = np.asarray(x, float)
    return float((1.4826 * np.median(np.abs(x - np.median(x)))) ** 2)


def _solve(n: int, links: list, sig_ins: float, course=None, free_offset: bool = False) -> np.ndarray:
    """Corrections c (n,) of the least squares in the module doc (links: (j, k, r, sigma);
    course: (epochs, course - INS yaw, sigma) or None). ``free_offset``: the INS prior is
    c_k = o +- sigma_ins with o one unknown level (an INS error that is not zero-mean:
    the level then comes from the course terms alone, which must be given)."""
    from scipy.sparse import coo_matrix
    from scipy.sparse.linalg import spsolve

    wi = 1.0 / sig_ins**2
    rows, cols, vals = list(range(n)), list(range(n)), [wi] * n
    m = n + 1 if free_offset else n
    if free_offset:
        rows += list(range(n)) + [n] * n + [n]
        cols += [n] * n + list(range(n)) + [n]
        vals += [-wi] * (2 * n) + [wi * n]
    b = np.zeros(m)
    if course is not None:
        ks, q, sig = course
        rows += list(ks)
        cols += list(ks)
        vals += list(1.0 / sig**2)
        np.add.at(b, ks, q / sig**2)
    for j, k, r, sig in links:
        wl = 1.0 / sig**2
        rows += [j, k, j, k]
        cols += [j, k, k, j]
        vals += [wl, wl, -wl, -wl]
        b[k] += wl * r
        b[j] -= wl * r
    A = coo_matrix((vals, (rows, cols)), shape=(m, m)).tocsc()
    return np.asarray(spsolve(A, b))[:n]


def smooth_heading(ins_heading_rad, frames: list, params: HeadingFilterParams | None = None,
                   course_rad=None, speed_mps=None) -> HeadingFilterResult:
    """The drive's heading from the INS yaw and the LiDAR links (module doc).

    ``frames[k]`` are epoch k's facades detected with ``ins_heading_rad[k]`` (None: no frame).
    ``course_rad`` (n,), optional: the course over ground (e.g. of the GNSS Doppler
    velocity; NaN where unknown), an absolute reference of the heading where the
    vehicle drives straight (module doc), with ``speed_mps`` (n,) the speed it was
    taken at (a velocity error of sigma_v turns the course by sigma_v / speed).
    """
    p = params or HeadingFilterParams()
    h = np.asarray(ins_heading_rad, float)
    n = len(h)
    if len(frames) != n:
        raise ValueError("smooth_heading: one frame (or None) per heading")
    angles = [body_wall_angles(f, float(h[k])) if np.isfinite(h[k]) else (np.zeros(0), np.zeros(0))
              for k, f in enumerate(frames)]
    links = []  # (j, k, residual r = dh_lidar - dh_ins, its std)
    for k in range(n):
        for j in range(max(0, k - p.max_lag), k):
            if not (np.isfinite(h[j]) and np.isfinite(h[k])):
                continue
            dh_ins = float(_wrap_pi(h[k] - h[j]))
            d = relative_yaw(angles[j][0], angles[j][1], angles[k][0], angles[k][1], dh_ins, p)
            if d is not None:
                links.append((j, k, d[0] - dh_ins, d[1]))
    keep = HeadingFilterResult(h.copy(), float("nan"), float("nan"), len(links), False)
    lag1 = np.array([(r, sig) for j, k, r, sig in links if k - j == 1]).reshape(-1, 2)
    if len(lag1) < p.min_links:
        return keep
    # var(r) = 2 sigma_ins^2 + sigma_link^2 on the links between consecutive epochs (module doc)
    var_link = float(np.median(lag1[:, 1] ** 2))
    sig_ins = float(np.sqrt(max((_mad_var(lag1[:, 0]) - var_link) / 2.0, 0.0)))
    keep.ins_sigma_deg, keep.link_sigma_deg = float(np.degrees(sig_ins)), float(np.degrees(np.sqrt(var_link)))
    if not sig_ins > max(np.radians(p.min_ins_sigma_deg), p.min_ratio * np.sqrt(var_link)):
        drift = None if course_rad is None else _drift_correction(keep, h, links, course_rad, speed_mps, p)
        return keep if drift is None else drift
    c, good = _solve_links(n, links, sig_ins, p)
    res = HeadingFilterResult(np.where(np.isfinite(h), np.mod(h + c, 2 * np.pi), h), keep.ins_sigma_deg,
                              keep.link_sigma_deg, len(good), True)
    if course_rad is not None:
        spd = np.ones(n) if speed_mps is None else np.asarray(speed_mps, float)
        cr = _course_terms(np.asarray(course_rad, float), spd, h, c, p)
        if cr is not None:
            c = _solve(n, good, sig_ins, cr)
            res.heading_rad = np.where(np.isfinite(h), np.mod(h + c, 2 * np.pi), h)
            res.course_sigma_deg, res.n_course = float(np.degrees(np.median(cr[2]))), len(cr[0])
            # an IMU yaw: white noise the links see, and a slow error the white prior holds on to
            drift = _drift_correction(res, h, good, course_rad, speed_mps, p, c, sig_ins)
            if drift is not None:
                return drift
    return res


def _solve_links(n: int, links: list, sig_ins: float, p: HeadingFilterParams, course=None, free_offset: bool = False):
    """(corrections c, the links kept): solved, links beyond ``outlier_sigma`` robust stds
    of the residuals dropped, solved again."""
    c = _solve(n, links, sig_ins, course, free_offset)
    if not links:
        return c, []
    post = np.array([r - (c[k] - c[j]) for j, k, r, _ in links])
    lim = p.outlier_sigma * max(np.sqrt(_mad_var(post)), np.radians(p.floor_deg))
    good = [lk for lk, e in zip(links, post) if abs(e) <= lim]
    if len(good) < len(links):
        c = _solve(n, good, sig_ins, course, free_offset)
    return c, good


def _drift_correction(base: HeadingFilterResult, h, links: list, course, speed, p: HeadingFilterParams,
                      c0=None, sig_floor_rad: float = 0.0):
    """The heading corrected where the course over ground shows the INS yaw off by a slowly
    varying error (``HeadingFilterParams.drift_z``), or None where it does not.

    ``base``: the result so far, with corrections ``c0`` (None: the INS yaw unchanged).
    Consecutive links see the INS error's changes only, so a gyro bias or an alignment
    error, whose change per second is hundredths of a degree, passes the white-noise
    test, and where the links do show white noise its prior (sigma_ins per epoch, on
    every epoch) outweighs a few course terms. The course terms see the error itself:
    where their weighted mean about ``c0`` stands out, the problem of the module doc is
    solved with the INS prior about a free common level (``_solve``'s ``free_offset``), its
    sigma the robust std of (course - INS yaw) (the size of the INS error's changes the course
    shows: a weak prior; at least ``sig_floor_rad``), so the links carry the shape of the
    error and the course alone its level; the course terms are
    then taken again about that solution (their noise re-estimated) and solved once more.
    """
    n = len(h)
    spd = np.ones(n) if speed is None else np.asarray(speed, float)
    course = np.asarray(course, float)
    c0 = np.zeros(n) if c0 is None else np.asarray(c0, float)
    cr = _course_terms(course, spd, h, c0, p)
    if cr is None:
        return None
    ks, q, sig = cr
    w = 1.0 / sig**2
    if not abs(np.sum(w * (q - c0[ks])) / np.sum(w)) > p.drift_z / np.sqrt(np.sum(w)):
        return None
    sig_drift = max(float(np.sqrt(_mad_var(q))), sig_floor_rad)
    c, good = _solve_links(n, links, sig_drift, p, cr, free_offset=True)
    cr2 = _course_terms(course, spd, h, c, p)
    if cr2 is not None:
        c, good = _solve_links(n, links, sig_drift, p, cr2, free_offset=True)
        cr = cr2
    return HeadingFilterResult(np.where(np.isfinite(h), np.mod(h + c, 2 * np.pi), h), float(np.degrees(sig_drift)),
                               base.link_sigma_deg, len(good), True, float(np.degrees(np.median(cr[2]))), len(cr[0]))


def _course_terms(course, speed, h, c, p: HeadingFilterParams):
    """(epochs, course - INS yaw, sigma per epoch) of the course terms, or None (too few).

    Only epochs faster than ``course_min_speed_mps`` where the smoothed heading (``h + c``)
    turns less than ``course_max_turn_deg`` from the epoch before and to the one after
    (straight driving: no lever-arm or slip difference between course and heading). An
    epoch's sigma is sigma_v / speed, sigma_v the robust spread of (course minus the
    LiDAR-smoothed heading) x speed (the smoothed heading's own error is a constant and
    hundredths of a degree); terms beyond ``outlier_sigma`` of it (a multipath-bent
    Doppler fix) are dropped."""
    hs = h + c
    turn = np.abs(_wrap_pi(np.diff(hs)))
    straight = np.zeros(len(h), bool)
    lim = np.radians(p.course_max_turn_deg)
    straight[1:-1] = (turn[:-1] <= lim) & (turn[1:] <= lim)
    ks = np.flatnonzero(straight & np.isfinite(course) & np.isfinite(h) & (speed >= p.course_min_speed_mps))
    if len(ks) < p.min_links:
        return None
    q = _wrap_pi(course[ks] - h[ks])  # the correction c_k the course asks for
    d = (q - c[ks]) * speed[ks]  # velocity-scaled residual [m/s rad]
    sig_v = max(np.sqrt(_mad_var(d)), 1e-6)
    ok = np.abs(d - np.median(d)) <= p.outlier_sigma * sig_v
    if ok.sum() < p.min_links:
        return None
    return ks[ok], q[ok], sig_v / speed[ks[ok]]


def rotate_facades(fac: Facades | None, dheading_rad: float) -> Facades | None:
    """``fac`` as detected with a heading larger by ``dheading_rad`` (clockwise): every corner and
    normal turned by -dheading about the antenna's vertical (module doc); distances, heights,
    sigmas and flags unchanged."""
    if fac is None or fac.n == 0 or dheading_rad == 0.0:
        return fac
    a = -float(dheading_rad)  # ENU yaw is counterclockwise
    c, s = np.cos(a), np.sin(a)
    R = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
    return replace(fac, e_enu_m=np.asarray(fac.e_enu_m, float) @ R.T, f_enu_m=np.asarray(fac.f_enu_m, float) @ R.T,
                   normal_enu=np.asarray(fac.normal_enu, float) @ R.T)


def turn_frames(frames: list, from_heading_rad, to_heading_rad) -> list:
    """Each frame's facades (detected with ``from_heading_rad[k]``) as detected with ``to_heading_rad[k]`` (:func:`rotate_facades`)."""
    d = _wrap_pi(np.asarray(to_heading_rad, float) - np.asarray(from_heading_rad, float))
    return [rotate_facades(f, float(d[k])) for k, f in enumerate(frames)]


def apply_heading_filter(ins_heading_rad, frames: list, params: HeadingFilterParams | None = None):
    """(frames turned to the smoothed heading, HeadingFilterResult)."""
    res = smooth_heading(ins_heading_rad, frames, params)
    if not res.applied:
        return list(frames), res
    return turn_frames(frames, ins_heading_rad, res.heading_rad), res
