"""NLOS detection: Algorithm 3 of Wen, Zhang & Hsu (NAVIGATION 2019).

Reading of the printed Algorithm 3, line by line (the print is garbled; its
LOS/NLOS branches read inverted against the text and Figure 5). Skyplot
coordinates (Figure 5): polar, north up, azimuth clockwise, radius
r = 90 deg - elevation in DEGREES, O the centre (zenith); Cartesian
x = r sin(az), y = r cos(az). Areas are therefore deg^2, which is the only
unit in which Table 1's S_threshold = 10 is a sensible margin (the whole
skyplot is pi * 90^2 = 25,400 deg^2; in rad^2 it is 7.75, so 10 rad^2 would
swallow everything).

* lines 1-2, 24-25: every (edge, satellite) pair; here one numpy broadcast
  over (satellites x edges). A satellite is NLOS when ANY edge blocks it (the
  print would correct it once per blocking edge; we correct once, with the
  nearest blocking facade, smallest alpha).
* line 3: theta_1 = angle EOS, theta_2 = angle FOS at the zenith O, i.e. the
  azimuth separations of S from the edge ends E and F.
* lines 4-12: S = S_SEO + S_SFO + S_SEF - S_EOF. For S inside triangle EOF
  (between the zenith and the edge: higher than the building) the three
  small triangles tile EOF and S = 0; outside, S > 0. Inside the sector EOF
  and beyond the edge (lower than the building), S = 2 S_SEF = |EF| * h.
* lines 13-15 ("if SNR > thr or theta_1 < thr or theta_2 < thr: break"):
  read as "this satellite is LOS for this edge" (continue with the next edge,
  not a break out of the satellite loop). C/N0 strictly above
  SNR_threshold -> LOS; theta strictly below theta_thres -> LOS (an edge
  end's position is uncertain). A NaN C/N0 is not "strong": the geometry
  decides.
* line 16 ("if S > S_thr and (theta_1+theta_2) < angle EOF < 180: LOS"):
  read as the NLOS condition. (theta_1+theta_2) = angle EOF exactly when S
  lies in the edge's azimuth sector and is larger outside it, so the printed
  strict '<' can never hold; we test equality within 1e-9 rad. angle EOF <
  180 deg excludes an edge through the zenith's vertical (undefined sector).
  Then S > S_threshold means "beyond the edge by a margin" -> NLOS.
* lines 17-22: LOS / corrected sets -> ``NlosLabels`` here; the correction
  itself (line 20, eq. 7-9 with the edge's alpha) is in ``correction.py``.

``mode='exact'`` replaces the skyplot triangle test (a straight 3D edge maps
to a curve on the skyplot, so the chord EF is an approximation, worst for
long near edges) by the 3D test "the ray from the antenna toward the
satellite hits the facade rectangle"; the C/N0 rule and the theta_thres end
margins are the same. For pure geometry pass
``NlosParams(snr_threshold_dbhz=inf, theta_thres_deg=0)``.

Defined input behaviour: elevation outside [-90, 90] deg (in radians) or any
non-finite azimuth/elevation raises InputError (it usually means degrees were
passed as radians); satellites below the horizon (elevation < 0) are
labelled LOS with no blocking facade (they cannot be judged from top edges,
and the positioning mask removes them anyway). Zero-length edges never block.
An edge crossing north needs no special case: angles and areas are computed
in Cartesian skyplot coordinates, never by subtracting azimuths.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.errors import InputError
from fgnlos.frames import az_el_to_enu
from fgnlos.lidar.types import Facades

from .facade_geometry import FacadeGeometry, facade_geometry, ray_hits
from .params import NlosParams

MODES = ("skyplot", "exact")
_SECTOR_TOL_RAD = 1e-9


@dataclass
class NlosLabels:
    """Per-satellite result of detection.

    flag : (n,) bool, NLOS
    blocking_facade : (n,) int, index into the Facades of the nearest blocking
        facade (smallest alpha_m in 'skyplot' mode, nearest hit in 'exact'
        mode), -1 for LOS
    """

    flag: np.ndarray
    blocking_facade: np.ndarray


def skyplot_xy_deg(az_rad, el_rad):
    """Figure 5 skyplot coordinates [deg]: r = 90 - el, x = r sin az (east), y = r cos az (north)."""
    r = 90.0 - np.degrees(np.asarray(el_rad, dtype=float))
    az = np.asarray(az_rad, dtype=float)
    return np.stack([r * np.sin(az), r * np.cos(az)], axis=-1)


def joint_elevation_rad(facades: Facades, gap_m: float, end_el_rad=None):
    """Per facade end, the elevation [rad] up to which the outline continues past it.

    An end of facade i is a joint when an end of another facade lies within
    ``gap_m`` horizontally (the LiDAR cut one wall into segments, or two
    buildings / two walls of a corner meet). The wall is then continuous up to
    the lower of the two tops' elevations at the joint, and theta_thres (the
    uncertainty of where an edge ends) does not apply to a satellite below
    that. Returns (joint_el_e, joint_el_f), each (k,), -inf at a free end (and
    everywhere when ``gap_m`` <= 0: the literal per-facade margin).
    """
    k = facades.n
    if end_el_rad is None:
        _, e_el, _, f_el = facades.top_edge_az_el()
    else:
        e_el, f_el = end_el_rad
    out = np.full(2 * k, -np.inf)
    if gap_m <= 0 or k < 2:
        return out[:k], out[k:]
    ends = np.concatenate([np.asarray(facades.e_enu_m, float)[:, :2], np.asarray(facades.f_enu_m, float)[:, :2]])
    el = np.concatenate([np.asarray(e_el, float), np.asarray(f_el, float)])
    owner = np.concatenate([np.arange(k), np.arange(k)])
    d = np.linalg.norm(ends[:, None, :] - ends[None, :, :], axis=-1)
    near = (d <= gap_m) & (owner[:, None] != owner[None, :])
    both = np.minimum(el[:, None], el[None, :])
    out = np.where(near, both, -np.inf).max(axis=1)
    return out[:k], out[k:]


def facade_margins(facades: Facades, p: NlosParams, end_az_el_rad=None):
    """Per-facade margins of Algorithm 3: (theta_e_rad (k,), theta_f_rad (k,), s_threshold_deg2 (k,)).

    ``end_az_el_rad``: (e_az, e_el, f_az, f_el) when already computed.

    Facades without uncertainty (``Facades.has_sigma`` False: the city's truth, a
    building map) get Table 1's fixed theta_thres and S_threshold. With it
    (perception, the facade map), each end gets the angle its position error
    subtends, and the top edge an elevation margin from its height error:

        theta_end = max(theta_min, atan(z_end sigma_end / r_end))
        S_thr     = S_threshold + |EF| * degrees(z sigma_top r_mid / (r_mid^2 + H^2))

    r_end the end's horizontal distance (an end moved by d along the wall turns
    by at most d / r_end at O), r_mid and H the top edge midpoint's horizontal
    distance and height (the top's elevation moves by r / (r^2 + H^2) rad per
    metre of height), z =
    ``margin_z``, z_end = ``end_margin_z`` (a satellite within z_end sigma of an end or z sigma of the top is not
    judged by that edge), theta_min = ``theta_min_deg`` (the plane's and the
    heading's angular error, which no distance shrinks). S = |EF| h for a satellite
    h degrees beyond the chord EF (``NlosParams.s_threshold_deg2``), so
    the top margin is an area. Why not one theta: Table 1's 5 deg is the angle
    of a ~1.7 m end error at 20 m, right for one frame's bounding box at mid
    range but 2-10 x too wide for a wall whose end was seen sharply or many
    times, and too narrow for an end 5 m away; the same for a top seen by a
    beam (decimetres) against one taken from a height list (metres).
    """
    k = facades.n
    if not p.facade_margins or not facades.has_sigma:
        return (np.full(k, np.radians(p.theta_thres_deg)), np.full(k, np.radians(p.theta_thres_deg)),
                np.full(k, p.s_threshold_deg2))
    e_az, e_el, f_az, f_el = facades.top_edge_az_el() if end_az_el_rad is None else end_az_el_rad
    e = np.asarray(facades.e_enu_m, float)
    f = np.asarray(facades.f_enu_m, float)
    sig = np.asarray(facades.end_sigma_m, float).reshape(k, 2)
    r_e = np.maximum(np.linalg.norm(e[:, :2], axis=1), 1e-3)
    r_f = np.maximum(np.linalg.norm(f[:, :2], axis=1), 1e-3)
    t_min = np.radians(p.theta_min_deg)
    thr_e = np.maximum(t_min, np.arctan2(p.end_margin_z * sig[:, 0], r_e))
    thr_f = np.maximum(t_min, np.arctan2(p.end_margin_z * sig[:, 1], r_f))
    r_mid = np.maximum(np.linalg.norm(0.5 * (e[:, :2] + f[:, :2]), axis=1), 1e-3)
    # elevation of a top at height H and horizontal distance r moves by r / (r^2 + H^2) rad per metre
    H = 0.5 * (e[:, 2] + f[:, 2])
    h_deg = np.degrees(p.margin_z * np.asarray(facades.top_sigma_m, float) * r_mid / (r_mid**2 + H**2))
    chord_deg = np.linalg.norm(skyplot_xy_deg(e_az, e_el) - skyplot_xy_deg(f_az, f_el), axis=1)
    return thr_e, thr_f, p.s_threshold_deg2 + chord_deg * h_deg


def _check_sats(sat_az_rad, sat_el_rad, cn0_dbhz):
    az = np.atleast_1d(np.asarray(sat_az_rad, dtype=float))
    el = np.atleast_1d(np.asarray(sat_el_rad, dtype=float))
    cn0 = np.atleast_1d(np.asarray(cn0_dbhz, dtype=float))
    if not (az.shape == el.shape == cn0.shape) or az.ndim != 1:
        raise InputError(None, f"detect_nlos: azimuth {az.shape}, elevation {el.shape} and C/N0 {cn0.shape} must be equal 1-D shapes")
    bad = ~(np.isfinite(az) & np.isfinite(el))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(None, f"detect_nlos: satellite {i} has non-finite azimuth/elevation ({az[i]}, {el[i]})")
    out = np.abs(el) > np.pi / 2 + 1e-12
    if out.any():
        i = int(np.flatnonzero(out)[0])
        raise InputError(None, f"detect_nlos: satellite {i} elevation {el[i]:.6g} rad is outside [-pi/2, pi/2] (degrees passed as radians?)")
    return az, el, cn0


def _angle(a, b):
    """Unsigned angle [rad] between 2D vectors (broadcast), robust near 0 and pi."""
    cross = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    dot = a[..., 0] * b[..., 0] + a[..., 1] * b[..., 1]
    return np.arctan2(np.abs(cross), dot)


def _cross2(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


def detect_nlos(sat_az_rad, sat_el_rad, cn0_dbhz, facades: Facades, params: NlosParams | None = None, mode: str = "skyplot") -> NlosLabels:
    """Label satellites LOS/NLOS against the facades' top edges (Algorithm 3).

    sat_az_rad, sat_el_rad : (n,) azimuth clockwise from north, elevation [rad]
    cn0_dbhz : (n,) C/N0 [dB-Hz] (NaN allowed: the geometry decides)
    facades : the epoch's facades in antenna-local ENU
    mode : 'skyplot' (the paper's triangle-area test) or 'exact' (3D ray vs
        facade rectangle)
    """
    p = params or NlosParams()
    if mode not in MODES:
        raise InputError(None, f"detect_nlos: mode must be one of {MODES}, got {mode!r}")
    az, el, cn0 = _check_sats(sat_az_rad, sat_el_rad, cn0_dbhz)
    if len(az) == 0 or facades.n == 0:
        return NlosLabels(np.zeros(len(az), bool), np.full(len(az), -1, int))
    return _detect(az, el, cn0, facades, facade_geometry(facades), p, mode)


def _detect(az, el, cn0, facades: Facades, geom: FacadeGeometry, p: NlosParams, mode: str, los_cn0_dbhz=None) -> NlosLabels:
    """``los_cn0_dbhz``: (n,) the drive's LOS C/N0 level at each satellite's elevation
    (``cn0_template.fit_los_cn0``), None: Table 1's fixed SNR_threshold alone."""
    e_az, e_el, f_az, f_el = facades.top_edge_az_el()

    s_xy = skyplot_xy_deg(az, el)[:, None, :]  # (n,1,2)
    e_xy = skyplot_xy_deg(e_az, e_el)[None]  # (1,k,2)
    f_xy = skyplot_xy_deg(f_az, f_el)[None]
    theta1 = _angle(e_xy, s_xy)  # angle EOS
    theta2 = _angle(f_xy, s_xy)  # angle FOS
    eof = _angle(e_xy, f_xy)  # angle EOF
    thr_e, thr_f, s_thr = facade_margins(facades, p, (e_az, e_el, f_az, f_el))
    strong = cn0 > p.snr_threshold_dbhz  # NaN -> False
    if los_cn0_dbhz is not None:
        # too strong to be reflected: within the least reflection loss of the LOS level
        strong |= cn0 > np.asarray(los_cn0_dbhz, float) - p.min_reflection_loss_db
    # theta_thres is the uncertainty of an edge END; where another facade continues the
    # outline from that end (a joint), a satellite below both tops there is not near an end
    j_e, j_f = joint_elevation_rad(facades, p.joint_gap_m, (e_el, f_el))
    end_e_ok = (theta1 >= thr_e[None, :]) | (el[:, None] < j_e[None, :])
    end_f_ok = (theta2 >= thr_f[None, :]) | (el[:, None] < j_f[None, :])
    eligible = (~strong & (el >= 0.0))[:, None] & end_e_ok & end_f_ok & geom.valid

    if mode == "skyplot":
        # triangle areas (line 4-12); O is the origin so S_SEO = |E x S| / 2 etc.
        s_seo = 0.5 * np.abs(_cross2(e_xy, s_xy))
        s_sfo = 0.5 * np.abs(_cross2(f_xy, s_xy))
        s_sef = 0.5 * np.abs(_cross2(e_xy - s_xy, f_xy - s_xy))
        s_eof = 0.5 * np.abs(_cross2(e_xy, f_xy))
        area = s_seo + s_sfo + s_sef - s_eof
        in_sector = (theta1 + theta2 <= eof + _SECTOR_TOL_RAD) & (eof < np.pi - _SECTOR_TOL_RAD)
        blocks = eligible & in_sector & (area > s_thr[None, :])
        rank = np.where(blocks, np.asarray(facades.alpha_m, dtype=float)[None, :], np.inf)
    else:
        t = ray_hits(np.zeros(3), az_el_to_enu(az, el), geom, top_margin_m=1e-9)  # (n,k), unit direction so t is metres
        blocks = eligible & np.isfinite(t)
        rank = np.where(blocks, t, np.inf)
    flag = blocks.any(axis=1)
    blocking = np.where(flag, np.argmin(rank, axis=1), -1)
    return NlosLabels(flag, blocking)
