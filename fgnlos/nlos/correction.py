"""NLOS correction: the paper's model (eq. 7-9), a reflector-aware variant,
and exclusion, applied to a RangeTable.

Methods (conventions.md names -> ``correction``):
  wls / fgo_*          'none'       labels only
  wls_ne               'exclude'    every detected NLOS row unusable
  wls_nc               'paper'      delay = 2 alpha cos(el), alpha of the blocking facade
  wls_nc_reflector     'reflector'  delay of the geometrically chosen reflector
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np

from fgnlos.errors import ConfigError, InputError
from fgnlos.frames import az_el_to_enu
from fgnlos.gnss.types import NlosDecisions, RangeTable
from fgnlos.lidar.types import Facades

from .detection import MODES, _check_sats, _detect
from .facade_geometry import FacadeGeometry, facade_geometry, ray_hits
from .params import NlosParams

CORRECTIONS = ("none", "exclude", "paper", "reflector")


def paper_delay_m(alpha_m, el_rad):
    """NLOS delay of the paper's model [m], eq. 7-9.

    gamma = gamma_1 + gamma_2 = alpha sec(el) (1 + cos 2 el) = 2 alpha cos(el),
    since 1 + cos 2el = 2 cos^2 el. alpha [m] is eq. 2's distance from the
    receiver to the (blocking) facade; el [rad].
    """
    return 2.0 * np.asarray(alpha_m, dtype=float) * np.cos(np.asarray(el_rad, dtype=float))


def nlos_sigma_m(sigma_m, delay_m, k: float):
    """Noise of a corrected NLOS pseudorange: sqrt(sigma^2 + (k * delay)^2) [m]."""
    s = np.asarray(sigma_m, dtype=float)
    return np.sqrt(s * s + (k * np.asarray(delay_m, dtype=float)) ** 2)


def correction_for_method(method: str) -> str:
    """The NLOS correction a method name implies (grammar: :mod:`fgnlos.methods`)."""
    from fgnlos.methods import parse_method

    return parse_method(method).nlos


@dataclass
class Reflection:
    """Chosen reflector per satellite (all arrays (n,) or (n,3)).

    reflector_idx : index into the Facades, -1 when none is valid
    delay_m : far-field extra path 2 d cos(el) cos(daz) [m], NaN when invalid
    valid : a reflector was found
    specular_enu_m : reflection point on the facade (antenna-local ENU) [m]
    """

    reflector_idx: np.ndarray
    delay_m: np.ndarray
    valid: np.ndarray
    specular_enu_m: np.ndarray


def choose_reflector(sat_dir_enu, facades: Facades, exclude_idx=None, column_radius_m: float = 0.0) -> Reflection:
    """Facade that can reflect each satellite's signal into the antenna (image method).

    For facade i (plane n.p = -d, antenna at the origin, satellite at infinity
    in unit direction u): the reflected ray reaches the antenna as if it came
    straight from the antenna's mirror image r' = -2 d n, so the specular
    point is P = r' + (d / n.u) u, and the extra path over the direct one is
    -u . r' = 2 d (n.u) = 2 d cos(el) cos(daz), daz = azimuth(sat) - azimuth(n).
    Facade i is valid when n.u > 0 (the satellite is in front of it), P lies
    inside the rectangle, and neither leg (P toward the satellite, P to the
    antenna) hits another facade. Among valid facades the shortest extra path
    wins. ``exclude_idx`` (n,) optionally forbids one facade per satellite.
    ``column_radius_m`` > 0: the leg toward the satellite must also clear the
    height list's buildings (``Facades.list_columns_enu_m``, :func:`_column_blocked`).

    Where it goes wrong on perceived facades (simulator truth, canyon2 at 16 m,
    tuning seeds 11-13, 1052 reflected rows it corrected): 667 of the 879 true
    single bounces lie on the chosen plane (error ~0 m); the rest fall short:
    150 off a tower set back 3-20 m behind a list-extended podium (-4.6 m on
    average), 60 off another wall (-62 m), and 173 true double bounces (-25 m).
    The C/N0 deficit under the drive's LOS level tells most of them apart
    (canyon2: above 18 dB 84 % are not single bounces), but not in a way that
    carries over (canyon1's walls lose up to 18 dB: at 20-22 dB 54 % are still
    single), and acting on it did not pay (tuning seeds 14-17, wls_nc_reflector /
    wls, canyon2 16 m 0.741): sigma x3 above 16-22 dB 0.765-0.805; the double
    bounce's delay instead above 16-22 dB 0.741-0.750; nor did scaling every delay
    (x1.15-1.5: canyon1 0.642 -> 0.666-0.780). As ``fallback_alpha_m`` found, the
    snapshot fix balances errors of one sign across the row groups.

    sat_dir_enu : (n,3) unit ENU directions antenna -> satellite
    """
    u = np.asarray(sat_dir_enu, dtype=float).reshape(-1, 3)
    n_sat, k = len(u), facades.n
    if n_sat == 0 or k == 0:
        return Reflection(np.full(n_sat, -1), np.full(n_sat, np.nan), np.zeros(n_sat, bool), np.full((n_sat, 3), np.nan))
    return _choose(u, facade_geometry(facades), exclude_idx, column_radius_m)


def _column_blocked(P, u, plane_normal, columns, radius_m: float) -> np.ndarray:
    """(c,) bool: whether the ray from each point P (c,3) toward the satellite u (c,3) passes
    under a listed building's roof, one that stands in front of the point's own plane
    (``plane_normal`` (c,3), toward the antenna; behind it is the reflecting building itself).

    A list gives each building as one point (its footprint centre) and a height, not its
    outline, so a building is taken as a column of radius ``radius_m`` about its point: the ray
    is blocked where its horizontal track passes within that of the point while still below
    the roof. Written here because no library tests rays against point-given buildings.
    columns : (m,3) east, north, roof up [m], the frame of P.
    """
    P = np.asarray(P, float).reshape(-1, 3)
    out = np.zeros(len(P), bool)
    if columns is None or len(columns) == 0 or len(P) == 0 or radius_m <= 0:
        return out
    u = np.asarray(u, float).reshape(-1, 3)
    h = np.linalg.norm(u[:, :2], axis=1)
    go = h > 1e-9  # a satellite at the zenith passes over every roof
    if not go.any():
        return out
    Pg, ug, hg, ng = P[go], u[go], h[go], np.asarray(plane_normal, float).reshape(-1, 3)[go]
    d = columns[None, :, :2] - Pg[:, None, :2]  # (c,m,2) point -> column
    dirh = ug[:, :2] / hg[:, None]
    s = np.einsum("cmj,cj->cm", d, dirh)  # along the ray's track
    perp = np.abs(d[..., 0] * dirh[:, None, 1] - d[..., 1] * dirh[:, None, 0])
    z = Pg[:, 2, None] + s * (ug[:, 2] / hg)[:, None]  # the ray's height abreast of the column
    front = np.einsum("cmj,cj->cm", d, ng[:, :2]) > 0
    out[go] = np.any(front & (s > 0) & (perp < radius_m) & (z < columns[None, :, 2]), axis=1)
    return out


def _choose(u, g: FacadeGeometry, exclude_idx=None, column_radius_m: float = 0.0) -> Reflection:
    n_sat, k = len(u), g.n
    nu = u @ g.normal.T  # (n,k) = cos(el) cos(daz)
    with np.errstate(divide="ignore", invalid="ignore"):
        t = np.where(nu > 1e-9, g.distance_m / nu, np.nan)
    image = -2.0 * g.distance_m[:, None] * g.normal  # (k,3) mirrored antenna
    P = image[None] + t[..., None] * u[:, None, :]  # (n,k,3)
    # P is in facade i's plane by construction; check it lies inside the rectangle
    s = np.einsum("nkj,kj->nk", P - g.e, g.along)
    top = g.top_e_z_m + (g.top_f_z_m - g.top_e_z_m) * np.divide(s, g.length_m, out=np.zeros_like(s), where=g.length_m > 0)
    inside = g.valid & (nu > 1e-9) & (s >= 0) & (s <= g.length_m) & (P[..., 2] >= g.bottom_z_m) & (P[..., 2] <= top)
    # obstruction of both legs, only for the (satellite, facade) pairs still in play
    si, fi = np.nonzero(inside)
    Pc = P[si, fi]  # (c,3)
    other = np.arange(k)[None, :] != fi[:, None]  # a facade never obstructs its own reflection
    leg_sat = np.isfinite(ray_hits(Pc, u[si], g)) & other  # (c,m)
    leg_rx = np.isfinite(ray_hits(Pc, -Pc, g, t_max=1.0)) & other
    ok = np.zeros_like(inside)
    ok[si, fi] = ~(leg_sat.any(1) | leg_rx.any(1) | _column_blocked(Pc, u[si], g.normal[fi], g.columns, column_radius_m))
    if exclude_idx is not None:
        ex = np.asarray(exclude_idx).reshape(-1)
        ok &= np.arange(k)[None, :] != ex[:, None]
    delay = np.where(ok, 2.0 * g.distance_m * nu, np.inf)
    best = np.argmin(delay, axis=1)
    valid = ok.any(axis=1)
    rows = np.arange(n_sat)
    idx = np.where(valid, best, -1)
    return Reflection(
        idx,
        np.where(valid, delay[rows, best], np.nan),
        valid,
        np.where(valid[:, None], P[rows, best], np.nan),
    )


def _inside(P, g: FacadeGeometry, fi):
    """Whether points P (m,3) lie on the rectangles of facades fi (m,) (P already in their planes)."""
    s = np.einsum("mj,mj->m", P - g.e[fi], g.along[fi])
    L = g.length_m[fi]
    top = g.top_e_z_m[fi] + (g.top_f_z_m[fi] - g.top_e_z_m[fi]) * np.divide(s, L, out=np.zeros_like(s), where=L > 0)
    return g.valid[fi] & (s >= 0) & (s <= L) & (P[:, 2] >= g.bottom_z_m[fi]) & (P[:, 2] <= top)


def double_bounce(u, g: FacadeGeometry):
    """Shortest valid double reflection (satellite -> facade i -> facade j -> antenna) per satellite.

    Image method twice: with plane j written n.x + d = 0, the antenna's image
    in j is I1 = -2 d_j n_j and that image's image in i is
    I2 = I1 - 2 (n_i.I1 + d_i) n_i. The incoming ray meets i at
    P_i = I2 + t u (t > 0, in plane i), leaves toward I1 and meets j at P_j on
    the segment P_i -> I1; the far-field extra path over the direct one is
    -u . I2 (for the two walls of a street, 2 (d_i + d_j)-ish cos(el) cos(daz):
    the width of the street, not the distance to one wall, sets the delay).
    Valid when u is in front of i, both points lie on their rectangles, and no
    other facade cuts the three legs. Returns (delay_m (n,), NaN when none;
    valid (n,)). Used for NLOS satellites that no single facade can reflect.
    """
    u = np.asarray(u, float).reshape(-1, 3)
    n_sat, k = len(u), g.n
    delay = np.full(n_sat, np.nan)
    if n_sat == 0 or k < 2:
        return delay, np.zeros(n_sat, bool)
    ii, jj = np.nonzero(~np.eye(k, dtype=bool))  # ordered pairs, first bounce i, last bounce j
    I1 = -2.0 * g.distance_m[jj, None] * g.normal[jj]  # (p,3)
    I2 = I1 - 2.0 * (np.einsum("pj,pj->p", g.normal[ii], I1) + g.distance_m[ii])[:, None] * g.normal[ii]
    # I1 must be in front of i (the reflection off i heads toward j's side)
    front = np.einsum("pj,pj->p", g.normal[ii], I1) + g.distance_m[ii] > 1e-6
    for q in range(n_sat):
        nu = g.normal[ii] @ u[q]
        ok = front & (nu > 1e-9) & g.valid[ii] & g.valid[jj]
        if not ok.any():
            continue
        p_idx = np.flatnonzero(ok)
        a, b = ii[p_idx], jj[p_idx]
        t = -(np.einsum("pj,pj->p", g.normal[a], I2[p_idx]) + g.distance_m[a]) / nu[p_idx]
        Pi = I2[p_idx] + t[:, None] * u[q]
        w = I1[p_idx] - Pi  # P_i -> I1
        den = np.einsum("pj,pj->p", g.normal[b], w)
        with np.errstate(divide="ignore", invalid="ignore"):
            tau = -(np.einsum("pj,pj->p", g.normal[b], Pi) + g.distance_m[b]) / den
        Pj = Pi + tau[:, None] * w
        good = (t > 0) & np.isfinite(tau) & (tau > 1e-6) & (tau < 1 - 1e-6) & _inside(Pi, g, a) & _inside(Pj, g, b)
        extra = -(I2[p_idx] @ u[q])
        good &= extra > 0
        if not good.any():
            continue
        c = np.flatnonzero(good)
        c = c[np.argsort(extra[c])]
        for r in c:  # shortest first; the first unobstructed pair wins
            # the wall of the last bounce can still cut the leg to the satellite (it is what blocks
            # the direct ray); the inner legs end on the two walls, which cannot cut them
            not_i = np.arange(k) != a[r]
            neither = not_i & (np.arange(k) != b[r])
            sat_leg = np.isfinite(ray_hits(Pi[r], u[q], g)) & not_i
            inner = np.isfinite(ray_hits(Pi[r], Pj[r] - Pi[r], g, t_max=1.0)) | np.isfinite(ray_hits(Pj[r], -Pj[r], g, t_max=1.0))
            if not (sat_leg.any() or (inner & neither).any()):
                delay[q] = extra[r]
                break
    return delay, np.isfinite(delay)


@dataclass
class NlosApplied:
    """A RangeTable after NLOS handling, with what was done to each row.

    ``table`` is a copy in which ``pseudorange_m`` has the delay subtracted
    (the frozen correction), ``nlos.delay_m`` holds that delay (so the
    uncorrected value is ``pseudorange_m + nlos.delay_m``), ``nlos.flag`` the
    detection, ``usable`` is False for excluded rows and ``sigma_m`` is
    inflated for corrected (nlos_sigma_m) and down-weighted rows.

    Per row (n,): blocking_facade / reflector_idx index that epoch's Facades
    (-1 none); reflector_point_enu_m / reflector_normal_enu give the chosen
    plane (E corner, unit normal) in the epoch's antenna-local ENU, NaN where
    none (the graph's position-dependent factor needs them); corrected,
    excluded, downweighted are bool; fallback (bool, None when not
    computed) marks rows that no facade reflects and the 'paper' fallback
    corrected (``NlosParams.no_reflector``); weak (bool, None when not
    computed) marks the rows Algorithm 3 calls LOS that are down-weighted as
    too weak for a direct signal (``NlosParams.weak_sigma_scale``; they are also
    in ``downweighted``). shortfall (an :class:`fgnlos.error_models.NlosShortfall`,
    None when off) is the error model the estimators give the rows
    ``shortfall_rows`` ((n,) bool: reflector-corrected rows on perceived facades,
    :mod:`fgnlos.nlos.shortfall`). Per epoch: n_nlos, n_corrected, n_excluded, n_usable,
    available (n_usable >= 3 + number of systems).
    """

    table: RangeTable
    correction: str
    blocking_facade: np.ndarray
    reflector_idx: np.ndarray
    reflector_point_enu_m: np.ndarray
    reflector_normal_enu: np.ndarray
    corrected: np.ndarray
    excluded: np.ndarray
    downweighted: np.ndarray
    fallback: np.ndarray | None = None
    weak: np.ndarray | None = None
    shortfall: object = None  # fgnlos.error_models.NlosShortfall of the rows ``shortfall_rows``, or None
    shortfall_rows: np.ndarray | None = None  # (n,) bool: the corrected rows on perceived facades it applies to

    def _per_epoch(self, mask):
        return np.bincount(self.table.epoch_idx[mask], minlength=self.table.n_epochs)

    @property
    def n_nlos(self):
        return self._per_epoch(self.table.nlos.flag)

    @property
    def n_corrected(self):
        return self._per_epoch(self.corrected)

    @property
    def n_excluded(self):
        return self._per_epoch(self.excluded)

    @property
    def n_usable(self):
        return self._per_epoch(self.table.usable)

    @property
    def available(self):
        return epoch_available(self.table)


def epoch_available(table: RangeTable) -> np.ndarray:
    """(n_epochs,) bool: enough usable rows for a fix (3 position + one clock per system).

    With GPS+BeiDou that is 5, the paper's count behind WLS-NE's availability
    loss (Tables 2-3).
    """
    u = table.usable.astype(bool)
    n_used = np.bincount(table.epoch_idx[u], minlength=table.n_epochs)
    sys_idx = np.unique(table.system, return_inverse=True)[1].reshape(-1)
    pairs = np.unique(table.epoch_idx[u].astype(np.int64) * 64 + sys_idx[u])
    n_sys = np.bincount(pairs // 64, minlength=table.n_epochs)
    return (n_used >= 3 + n_sys) & (n_sys > 0)


def edge_excess_m(sat_dir_enu, g: FacadeGeometry, facade_idx) -> np.ndarray:
    """Extra path [m] of the knife-edge path over each row's facade top edge (the
    diffracted signal's delay), NaN where ``facade_idx`` < 0.

    The edge point Q of shortest path satisfies Keller's cone condition (the
    angle of the incoming and outgoing rays to the edge are equal); for a
    straight edge from E along unit e with the antenna at the origin that is
    the point whose along-edge coordinate x obeys x / |w_perp| = c / sqrt(1 - c^2),
    c = e . u, clamped to the edge. The delay is |Q| - Q . u (far field).
    """
    u = np.asarray(sat_dir_enu, float).reshape(-1, 3)
    i = np.asarray(facade_idx, int)
    out = np.full(len(u), np.nan)
    ok = i >= 0
    if not ok.any():
        return out
    j, uu = i[ok], u[ok]
    A = np.c_[g.e[j, :2], g.top_e_z_m[j]]
    d = np.c_[g.along[j, :2] * g.length_m[j, None], g.top_f_z_m[j] - g.top_e_z_m[j]]
    L = np.maximum(np.linalg.norm(d, axis=1), 1e-9)
    eh = d / L[:, None]
    c = np.clip(np.einsum("ij,ij->i", eh, uu), -0.999999, 0.999999)
    w_par = np.einsum("ij,ij->i", A, eh)
    w_perp = np.linalg.norm(A - w_par[:, None] * eh, axis=1)
    x = c * w_perp / np.sqrt(1.0 - c * c)
    Q = A + (np.clip((x - w_par) / L, 0.0, 1.0) * L)[:, None] * eh
    out[ok] = np.linalg.norm(Q, axis=1) - np.einsum("ij,ij->i", Q, uu)
    return out


OPPOSITE_WALL_DEG = 20.0  # the two walls of a street are parallel within this (plane fits, bends)


def street_width_m(facades: Facades, g: FacadeGeometry | None = None) -> float:
    """Width [m] of the street the antenna stands in, as these facades show it; NaN when unseen.

    The nearest facade abreast of the antenna (its foot point on the wall's line lies
    between E and F; temporary blockers are not walls) plus the nearest abreast facade
    facing it (normals anti-parallel within OPPOSITE_WALL_DEG).
    """
    g = g or facade_geometry(facades)
    s0 = -np.einsum("kj,kj->k", g.e, g.along)  # the antenna's along-wall coordinate
    abreast = g.valid & ~facades.temporary_mask & (s0 >= 0) & (s0 <= g.length_m)
    if not abreast.any():
        return float("nan")
    near = np.flatnonzero(abreast)[np.argmin(g.distance_m[abreast])]
    opposite = abreast & (g.normal @ g.normal[near] < -np.cos(np.radians(OPPOSITE_WALL_DEG)))
    if not opposite.any():
        return float("nan")
    return float(g.distance_m[near] + g.distance_m[opposite].min())


def fallback_alpha_m(facades: Facades, blocking_idx, g: FacadeGeometry | None = None) -> np.ndarray:
    """alpha [m] of eq. 7-9 for NLOS rows that no facade reflects (the 'paper' fallback).

    Fig. 6 draws alpha as the perpendicular distance to a wall, and the signal blocked
    by wall B reaches the antenna off a wall facing the satellite, on the other side of
    the street: with the street's width W (``street_width_m``), that wall stands
    W - d_B away when B is one of the street's walls (d_B < W), and B's distance d_B
    stands in for it when the street is unseen (the paper's symmetric street). A
    blocking wall beyond the street (d_B >= W, across a junction) says nothing of the
    reflector, which the street bounds: alpha = W. Measured on tuning seeds 11-20
    (LiDAR only): on rows that no facade reflects, the true extra path was 15-20 m
    on average whatever d_B (d_B > 40 m: d_B gave 71 m on average against 15 m true).

    The image method gives a finer guess: the fewest bounces between the street's two
    walls (d + 2 (W - d), d + 2 W, ... of perpendicular run) that bring the ray over B's
    top, with the cos(daz) of the single-reflector model. On tuning seeds 11-13 it cut
    the fallback rows' absolute error on both presets and in 16 m streets (canyon2
    16.4 -> 15.4 m, the short double bounces' mean error -16.6 -> -7.6 m) and the
    window's ratio on canyon2 (0.491 -> 0.435), yet raised wls_nc_reflector / wls
    (at most 2 bounces, seeds 11-20: canyon1 0.637 -> 0.662, canyon2 0.811 -> 0.839;
    at most 4, seeds 14-20: 0.673 -> 0.697, 0.790 -> 0.811; LiDAR only): the snapshot
    fix also leans on the diffracted rows the fallback over-corrects and on the single
    reflectors that fall short, and a better fallback alone upsets that balance. Not used.
    """
    d = np.asarray(facades.normal_distance_m, float)[np.asarray(blocking_idx, int)]
    w = street_width_m(facades, g)
    if not np.isfinite(w):
        return d
    return np.where(d < w, w - d, w)


def flag_rows(table: RangeTable, rows_by_epoch, facades_per_epoch, p: NlosParams, mode: str, los_cn0_dbhz=None) -> np.ndarray:
    """(n,) bool: Algorithm 3's NLOS flag of the rows ``rows_by_epoch[k]`` of each epoch k against its facades
    (``los_cn0_dbhz``: (n,) LOS level per row for the relative C/N0 rule, or None)."""
    flag = np.zeros(len(table.epoch_idx), bool)
    for ep, rows in enumerate(rows_by_epoch):
        fac = facades_per_epoch[ep]
        if fac is None or fac.n == 0 or len(rows) == 0:
            continue
        lab = _detect(*_check_sats(table.azim_rad[rows], table.elev_rad[rows], table.cn0_dbhz[rows]), fac,
                      facade_geometry(fac), p, mode, None if los_cn0_dbhz is None else los_cn0_dbhz[rows])
        flag[rows] = lab.flag
    return flag


def los_cn0_rows(table: RangeTable, p: NlosParams, facades_per_epoch, mode: str = "skyplot") -> np.ndarray | None:
    """(n,) the drive's LOS C/N0 level [dB-Hz] at each row's elevation (``cn0_template``), None where
    ``NlosParams.min_reflection_loss_db`` is inf (the default) or the drive has too few LOS rows.

    The level is fitted on the usable rows that no facade blocks by geometry alone (Algorithm 3
    without its C/N0 rule), so the NLOS rows, weaker by their reflection loss, do not pull it down.
    """
    from .cn0_template import fit_los_cn0

    if not np.isfinite(p.min_reflection_loss_db):
        return None
    usable = table.usable.astype(bool)
    rows_by_epoch = [r[usable[r]] for r in table.epoch_rows()]
    clear = usable & ~flag_rows(table, rows_by_epoch, facades_per_epoch, replace(p, snr_threshold_dbhz=np.inf), mode)
    fit = fit_los_cn0(table.elev_rad, table.cn0_dbhz, clear, table.sat)
    return None if fit is None else fit.at(table.elev_rad)


def apply_nlos(
    table: RangeTable,
    facades_per_epoch: Sequence[Facades | None],
    correction: str,
    params: NlosParams | None = None,
    mode: str = "skyplot",
    los_cn0_dbhz="fit",
) -> NlosApplied:
    """Detect NLOS per epoch and correct / exclude / down-weight the rows.

    facades_per_epoch : one Facades (antenna-local ENU) or None per epoch of
        ``table``; None or empty means no detection at that epoch.
    correction : one of CORRECTIONS (see ``correction_for_method``).
    los_cn0_dbhz : "fit" (default): the LOS C/N0 level of :func:`los_cn0_rows`, fitted here;
        or its (n,) result [dB-Hz] or None, given by a caller that applies several
        corrections to one drive (the level depends on the facades, not on the correction).
    Only usable rows are labelled; the others keep nlos.flag False.
    """
    p = params or NlosParams()
    if correction not in CORRECTIONS:
        raise ConfigError("nlos.correction", f"must be one of {', '.join(CORRECTIONS)}, got {correction!r}")
    if mode not in MODES:
        raise ConfigError("nlos.mode", f"must be one of {', '.join(MODES)}, got {mode!r}")
    if len(facades_per_epoch) != table.n_epochs:
        raise InputError(None, f"apply_nlos: {len(facades_per_epoch)} facade sets for a table of {table.n_epochs} epochs")
    n = len(table.epoch_idx)
    if np.any(np.nan_to_num(table.nlos.delay_m) != 0):
        raise ValueError("apply_nlos expects a table without NLOS corrections (nlos.delay_m must be 0)")
    flag = np.zeros(n, bool)
    blocking = np.full(n, -1)
    refl = np.full(n, -1)
    delay = np.zeros(n)
    has_delay = np.zeros(n, bool)
    no_refl = np.zeros(n, bool)
    fallback = np.zeros(n, bool)
    implausible = np.zeros(n, bool)
    diffr = np.zeros(n, bool)
    plane_pt = np.full((n, 3), np.nan)
    plane_n = np.full((n, 3), np.nan)
    usable0 = table.usable.astype(bool)
    los_cn0 = los_cn0_rows(table, p, facades_per_epoch, mode) if isinstance(los_cn0_dbhz, str) else los_cn0_dbhz
    perceived = np.zeros(table.n_epochs, bool)  # epochs whose facades come from a scan (Facades.has_sigma)
    for ep, rows in enumerate(table.epoch_rows()):
        fac = facades_per_epoch[ep]
        rows = rows[usable0[rows]]
        perceived[ep] = fac is not None and fac.has_sigma
        if fac is None or fac.n == 0 or len(rows) == 0:
            continue
        g = facade_geometry(fac)
        lab = _detect(*_check_sats(table.azim_rad[rows], table.elev_rad[rows], table.cn0_dbhz[rows]), fac, g, p, mode,
                      None if los_cn0 is None else los_cn0[rows])
        flag[rows] = lab.flag
        blocking[rows] = lab.blocking_facade
        nl = rows[lab.flag]
        if len(nl) == 0 or correction in ("none", "exclude"):
            continue
        el = table.elev_rad[nl]
        if p.diffraction_excess_m > 0:
            # just behind the blocking top edge the receiver tracks the signal diffracted
            # over it, delayed by centimetres: correcting it as a reflection costs metres
            near = edge_excess_m(az_el_to_enu(table.azim_rad[nl], el), g, blocking[nl]) < p.diffraction_excess_m
            diffr[nl[near]] = True
            nl, el = nl[~near], el[~near]
            if len(nl) == 0:
                continue
        if correction == "paper":
            delay[nl] = paper_delay_m(fac.alpha_m[blocking[nl]], el)
            has_delay[nl] = True
            continue
        r = _choose(az_el_to_enu(table.azim_rad[nl], el), g, column_radius_m=p.list_column_radius_m)
        refl[nl] = r.reflector_idx
        ok = r.valid
        delay[nl[ok]] = r.delay_m[ok]
        has_delay[nl[ok]] = True
        plane_pt[nl[ok]] = g.e[r.reflector_idx[ok]]
        plane_n[nl[ok]] = g.normal[r.reflector_idx[ok]]
        bad = nl[~ok]
        w = street_width_m(fac, g) if (p.street_bound and fac.has_sigma) else np.nan
        if np.isfinite(w):
            # a perceived reflector whose path is longer than any path inside the street the scan
            # sees (2 W cos el: across both walls) stands beyond it, where a plane fit's small angle
            # error moves the mirror by metres and the walls between are unseen: an implausible
            # correction; the row is kept uncorrected and down-weighted (NlosParams.street_bound)
            far = ok & (r.delay_m > 2.0 * w * np.cos(el))
            delay[nl[far]] = 0.0
            has_delay[nl[far]] = False
            refl[nl[far]] = -1
            plane_pt[nl[far]] = np.nan
            plane_n[nl[far]] = np.nan
            implausible[nl[far]] = True
        if p.double_bounce and len(bad):
            # no single facade reflects it: a bounce between two facades (the two walls of
            # the street); a frozen correction, no single mirror plane for the graph's factor
            d2, ok2 = double_bounce(az_el_to_enu(table.azim_rad[bad], table.elev_rad[bad]), g)
            if np.isfinite(w):
                far2 = ok2 & (d2 > 2.0 * w * np.cos(table.elev_rad[bad]))
                implausible[bad[far2]] = True
                bad, d2, ok2 = bad[~far2], d2[~far2], ok2[~far2]
            delay[bad[ok2]] = d2[ok2]
            has_delay[bad[ok2]] = True
            bad = bad[~ok2]
        if p.no_reflector == "paper" or (p.no_reflector == "perceived" and fac.has_sigma):
            # eq. 7-9 with Fig. 6's alpha, a perpendicular distance (not eq. 2's distance to the facade's
            # centre, which a long mapped wall pushes far off): to the wall across the street from the
            # blocking one (fallback_alpha_m); its own noise (NlosParams.fallback_sigma_frac)
            delay[bad] = paper_delay_m(fallback_alpha_m(fac, blocking[bad], g), table.elev_rad[bad])
            has_delay[bad] = True
            fallback[bad] = True
        else:
            no_refl[bad] = True

    excluded = flag & (correction == "exclude")
    if correction == "reflector" and p.no_reflector == "exclude":
        excluded |= no_refl
    downweighted = (no_refl & (p.no_reflector in ("downweight", "perceived"))) | implausible
    weak = np.zeros(n, bool)
    if correction in ("paper", "reflector"):
        weak = weak_rows(table, flag, los_cn0, p) & perceived[table.epoch_idx]
    sigma = table.sigma_m.astype(float).copy()
    k_delay = np.where(fallback, p.fallback_sigma_frac, p.delay_sigma_frac)
    sigma[has_delay] = nlos_sigma_m(sigma[has_delay], delay[has_delay], k_delay[has_delay])
    sigma[downweighted] *= p.no_reflector_sigma_scale
    sigma[weak] *= p.weak_sigma_scale
    downweighted |= weak
    out = replace(
        table,
        pseudorange_m=table.pseudorange_m - delay,
        nlos=NlosDecisions(flag=flag, delay_m=delay),
        usable=usable0 & ~excluded,
        sigma_m=sigma,
    )
    # the delay-shortfall mixture (NlosParams.shortfall_weight) is the reflector's error model on
    # perceived facades, whose scan misses walls; exact geometry (the city's facades, a building map)
    # and the paper's eq. 7-9 correction keep plain eq. 12 weights
    short_rows = has_delay & perceived[table.epoch_idx] & out.usable if correction == "reflector" else np.zeros(n, bool)
    shortfall = p.shortfall if short_rows.any() else None
    return NlosApplied(out, correction, blocking, refl, plane_pt, plane_n, has_delay, excluded, downweighted, fallback, weak,
                       shortfall, short_rows if shortfall is not None else None)


def weak_rows(table: RangeTable, flag, los_cn0_dbhz, p: NlosParams) -> np.ndarray:
    """(n,) bool: usable rows Algorithm 3 calls LOS (``flag`` False) whose C/N0 lies more than
    ``NlosParams.min_reflection_loss_db`` under the drive's LOS level at their elevation
    (``los_cn0_dbhz``, (n,) [dB-Hz], from :func:`los_cn0_rows`): as weak as a reflection, though
    no facade explains it (``NlosParams.weak_sigma_scale`` says why they are down-weighted).
    None for ``los_cn0_dbhz`` (no level: the rule is off) gives none."""
    n = len(table.epoch_idx)
    if los_cn0_dbhz is None or p.weak_sigma_scale <= 1:
        return np.zeros(n, bool)
    deficit_db = np.asarray(los_cn0_dbhz, float) - np.asarray(table.cn0_dbhz, float)
    with np.errstate(invalid="ignore"):
        return table.usable.astype(bool) & ~np.asarray(flag, bool) & (deficit_db > p.min_reflection_loss_db)
