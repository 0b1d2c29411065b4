"""NLOS from a world-fixed building map, kept consistent with the position being estimated.

A map label is a function of the receiver position; computed at a wrong
position it is a wrong label. So every decision here is made where the
estimator currently is, over the positions that point may stand for:

1. Where: in the sliding window at each new epoch's linearisation point
   (the prediction from the window's latest estimate, :class:`MapNlosSource`);
   for the snapshot ``wls_ne`` at the best of the candidates around the fix
   (:func:`shadow_match`), or (``wls_init: relabel``) at each new fix.
2. Prior: the share of candidate positions (``step_m`` grid within
   ``radius_m``, outside footprints) from which the ray is blocked,
   :func:`fgnlos.maps.candidates.visibility`.
3. Decision (``model: mixture``, :func:`mixture_nlos`): a two-component
   max-mixture of the row's residual at the linearisation point, LOS
   N(0, s) against NLOS (positive delay up to ``max_delay_m``), weighted by
   that prior. ``model: fraction`` uses the prior alone (NLOS when
   >= ``nlos_fraction``).

Method names (conventions.md): ``wls_ne`` and the window methods with
``_ne`` (``fgo_window_ne_cauchy``, ``fgo_window_ne_tdcp_cauchy``): NLOS rows
are kept with sigma x ``inflate_factor`` under the method's kernel
(``nlos_action: inflate``, the default) or left out (``exclude``; an epoch
always keeps ``3 + systems + 1`` rows, so none is lost). ``_nc``
(``fgo_window_nc_tdcp_cauchy``): an NLOS row whose single bounce off a map
facade is valid at the linearisation point AND whose delay explains its
residual becomes a mirrored-satellite factor (:mod:`fgnlos.nlos.graph_factor`:
the delay follows the estimated position); the others are treated as in
``_ne``.

The candidates' height: the ground under the antenna plus the antenna height
(``map.ground_height_m`` + ``map.antenna_height_m``) when the ground is given:
a WLS height carries the NLOS bias (+17 m on average on the TST drive,
facts.md) and would see over a 20 m roof, and the window's is 15 m RMS off;
otherwise the estimate's own (``map.window_height: estimate`` forces that in
the window).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, replace

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.gnss.types import RangeTable, Solution
from fgnlos.maps.candidates import disc_offsets, visibility
from fgnlos.maps.model import BuildingMap

log = logging.getLogger(__name__)

NO_MAP_STATUS = "solved without the map: the map does not reach the drive"


@dataclass(frozen=True)
class MapNlosParams:
    """The ``map:`` config section's NLOS knobs (geometry, not fitted on a drive).

    radius_m / step_m / nlos_fraction: the candidate rule of the module docstring.
    nlos_action: 'exclude' or 'inflate' (sigma times ``inflate_factor``).
    antenna_height_m: antenna above the ground [m] (a car roof).
    """

    radius_m: float = 10.0
    step_m: float = 2.0
    nlos_fraction: float = 0.9
    nlos_action: str = "inflate"
    inflate_factor: float = 10.0
    antenna_height_m: float = 2.0
    ground_height_m: float | None = None  # ground, ELLIPSOIDAL [m] (the loader converts the config's datum)
    wls_iterations: int = 4
    # candidates' height in the window: 'ground' (map.ground_height_m + antenna_height_m, when given)
    # or 'estimate' (the linearisation point's own). Chosen in simulation (fgnlos.map_study, seeds 1-5 of
    # both canyons: window 0.68-0.78x of plain with 'ground', 0.71-0.81x with 'estimate'); the
    # snapshot always takes the ground when given (a WLS height carries the NLOS bias)
    window_height: str = "ground"
    wls_init: str = "shadow"  # 'shadow' (candidate scoring around the fix) | 'relabel' (labels re-evaluated at each fix)
    model: str = "mixture"  # 'fraction' (rule 2 alone) | 'mixture' (rule 2 as the prior of a LOS/NLOS max-mixture)
    map_error_rate: float = 0.05  # the prior never leaves [e, 1-e]: footprints 1-2 m off, missing buildings
    max_delay_m: float = 100.0
    reflector_sigma_m: float = 3.0  # _nc: delay error of a facade 1-2 m off (2 x 1.5 m)  # NLOS delay bound: eq. 7-9, 2 alpha cos(el) <= 2 x 50 m street-facing facade
    coverage_radius_m: float = 100.0  # an epoch is near the map when a building lies within this distance

    def __post_init__(self):
        if self.nlos_action not in ("exclude", "inflate"):
            raise ConfigError("map.nlos_action", f"'{self.nlos_action}' is not one of exclude, inflate")
        if not (0.0 < self.nlos_fraction <= 1.0):
            raise ConfigError("map.nlos_fraction", f"{self.nlos_fraction} is not in (0, 1]")
        if self.window_height not in ("estimate", "ground"):
            raise ConfigError("map.window_height", f"'{self.window_height}' is not one of estimate, ground")
        if self.model not in ("fraction", "mixture"):
            raise ConfigError("map.model", f"'{self.model}' is not one of fraction, mixture")
        if not (self.step_m > 0 and self.radius_m >= 0):
            raise ConfigError("map.step_m", "step_m must be positive and radius_m non-negative")


def split_method(method: str) -> tuple[str, str]:
    """'fgo_window_ne_cauchy' -> ('fgo_window_cauchy', 'ne'); 'wls_nc' -> ('wls', 'nc')."""
    parts = method.split("_")
    kinds = [p for p in parts if p in ("ne", "nc")]
    if len(kinds) != 1:
        raise ConfigError("methods", f"'{method}': a map-aided method carries exactly one of _ne, _nc")
    return "_".join(p for p in parts if p not in ("ne", "nc")), kinds[0]


class MapLabeler:
    """Blocked fractions of one epoch's rows around a position (map frame, candidate height rule)."""

    def __init__(self, bmap: BuildingMap, params: MapNlosParams):
        self.map = bmap
        self.p = params
        self.offsets = disc_offsets(params.radius_m, params.step_m)
        self.query_s = 0.0
        self.n_queries = 0

    def height_m(self, c_enu_m, estimator: str) -> float:
        """Candidates' height: the estimate's own, or the ground + antenna (see the module docstring)."""
        mode = self.p.window_height if estimator == "window" else "ground"
        if mode == "ground" and self.p.ground_height_m is not None:
            return self.p.ground_height_m + self.p.antenna_height_m
        return float(c_enu_m[2])

    def fraction(self, pos_ecef_m, sat_pos_ecef_m, estimator: str = "window") -> np.ndarray:
        t0 = time.perf_counter()
        c = self.map.enu(pos_ecef_m)[0]
        c[2] = self.height_m(c, estimator)
        az, el = self.map.direction_enu(sat_pos_ecef_m, pos_ecef_m)
        f = visibility(self.map, c, az, el, self.offsets).fraction
        self.query_s += time.perf_counter() - t0
        self.n_queries += 1
        return f

    def nlos(self, pos_ecef_m, sat_pos_ecef_m) -> np.ndarray:
        return self.fraction(pos_ecef_m, sat_pos_ecef_m) >= self.p.nlos_fraction


def _keep_minimum(nlos: np.ndarray, frac: np.ndarray, n_systems: int) -> np.ndarray:
    """Rows to EXCLUDE among ``nlos``, leaving at least 3 + systems + 1 rows (the least blocked NLOS rows stay)."""
    need = 3 + n_systems + 1
    room = len(nlos) - need
    if nlos.sum() <= max(room, 0):
        return nlos
    out = np.zeros_like(nlos)
    if room > 0:
        idx = np.flatnonzero(nlos)
        out[idx[np.argsort(-frac[idx], kind="stable")[:room]]] = True
    return out


def ndtr(x) -> np.ndarray:
    """Standard normal CDF, Abramowitz & Stegun 7.1.26 erf (|error| < 1.5e-7; vectorised, no scipy.special import)."""
    z = np.asarray(x, float) / math.sqrt(2.0)
    a = np.abs(z)
    t = 1.0 / (1.0 + 0.3275911 * a)
    poly = t * (0.254829592 + t * (-0.284496736 + t * (1.421413741 + t * (-1.453152027 + t * 1.061405429))))
    erf = 1.0 - poly * np.exp(-a * a)
    return 0.5 * (1.0 + np.sign(z) * erf)


def mixture_nlos(frac: np.ndarray, residual_m: np.ndarray, sigma_m: np.ndarray, p: MapNlosParams) -> np.ndarray:
    """Max-mixture decision of each row at a linearisation point: NLOS when that component is the larger.

    LOS: residual ~ N(0, s), s^2 = sigma^2 + (radius/2)^2 (the pseudorange
    noise and the linearisation point's own error, the candidate disc being
    about 2 sigma). NLOS: residual = delay + N(0, s), delay uniform on
    [0, max_delay_m] (delays are positive, conventions.md). Prior P(NLOS) =
    the blocked fraction clipped to [e, 1 - e].
    """
    s = np.sqrt(sigma_m**2 + (0.5 * p.radius_m) ** 2)
    z = residual_m / s
    los = np.exp(-0.5 * z * z) / (np.sqrt(2 * np.pi) * s)
    nlos = (ndtr(z) - ndtr((residual_m - p.max_delay_m) / s)) / p.max_delay_m
    prior = np.clip(frac, p.map_error_rate, 1.0 - p.map_error_rate)
    return prior * nlos > (1.0 - prior) * los


def map_reflectors(bmap: BuildingMap, rx_enu_m, az_rad, el_rad):
    """Nearest valid single-bounce reflector on a map facade for each ray, at a receiver position.

    A facade is the vertical plane of a footprint edge, normal n (horizontal,
    toward the receiver). The signal from direction d (unit, receiver ->
    satellite) arrives after the bounce from d' = d - 2 (d.n) n; the bounce
    point P = r + tau d' (tau > 0) must lie on the edge (0 <= s <= 1) below
    its roof, and the satellite in front of the facade (d.n > 0). Of the
    valid facades the one giving the shortest extra path is taken (the
    nearest wall, as the paper's eq. 7-9 assume). Returns (edge index, -1
    none; extra path [m] at r, far-field tau (1 - d.d')).
    """
    r = np.asarray(rx_enu_m, float)
    az, el = np.asarray(az_rad, float), np.asarray(el_rad, float)
    d = np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=1)  # (R,3)
    ex, ey = bmap.bx - bmap.ax, bmap.by - bmap.ay
    ln = np.hypot(ex, ey)
    nx, ny = ey / ln, -ex / ln  # a horizontal unit normal of each edge
    side = (r[0] - bmap.ax) * nx + (r[1] - bmap.ay) * ny  # receiver's signed distance to each plane
    sg = np.where(side >= 0, 1.0, -1.0)
    nx, ny, dist = nx * sg, ny * sg, np.abs(side)  # normal toward the receiver
    dn = d[:, 0:1] * nx[None] + d[:, 1:2] * ny[None]  # (R,M) d.n
    # d' . n = -d.n: travelling from r along d' goes toward the wall when d.n > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        tau = dist[None] / dn  # distance r -> P along d'
        px = r[0] + tau * (d[:, 0:1] - 2 * dn * nx[None])
        py = r[1] + tau * (d[:, 1:2] - 2 * dn * ny[None])
        pz = r[2] + tau * d[:, 2:3]
        sfr = ((px - bmap.ax[None]) * ex[None] + (py - bmap.ay[None]) * ey[None]) / (ln[None] ** 2)
        extra = tau * (1.0 - (1.0 - 2 * dn * dn))  # tau (1 - d.d'), d.d' = 1 - 2 (d.n)^2
        ok = (dn > 1e-3) & (sfr >= 0) & (sfr <= 1) & (pz < bmap.edge_roof_m[None]) & (dist[None] > 0.5)
    extra = np.where(ok, extra, np.inf)
    best = np.argmin(extra, axis=1)
    val = extra[np.arange(len(az)), best]
    edge = np.where(np.isfinite(val), best, -1)
    normal = np.stack([nx[best], ny[best], np.zeros(len(best))], axis=1)
    return edge, np.where(np.isfinite(val), val, np.nan), normal


class _MapRows:
    """One epoch's rows of one map source kind, a native factor each, reported as ``source`` (``metrics.json`` ``factor_rows``).

    Kind = source name (``map_nlos``: kept with sigma x ``inflate_factor``;
    ``nlos_mirrored``: mirrored satellites): weighed at the final estimate by
    the method's kernel, not counted as plain pseudoranges.
    """

    def __init__(self, source: str, estimator):
        self.source, self.estimator = source, estimator
        self.rows, self.factors, self.sigma_m, self.index = [], [], [], []

    def append(self, row: int, factor, sigma_m: float, index: int) -> None:
        self.rows.append(row)
        self.factors.append(factor)
        self.sigma_m.append(sigma_m)
        self.index.append(index)

    def report(self, ctx) -> None:
        if not self.rows:
            return
        from fgnlos.factors.base import FactorRows

        g = FactorRows(self.source, self.source, self.rows, self.factors, self.sigma_m, self.estimator, self.index)
        g.needs_values = True  # the window reads its Values for these rows, Gaussian or not
        ctx.report(g)


class MapNlosSource:
    """Graph FactorSource: map labels at each epoch's linearisation point (see the module docstring)."""

    name = "map_nlos"

    def __init__(self, labeler: MapLabeler, params, n_rows: int, kind: str = "ne"):
        from fgnlos.graph.robust import m_estimator

        self.lab = labeler
        self.kind = kind
        self.estimator = m_estimator(params.kernel, params.threshold(params.kernel))
        self.nlos = np.zeros(n_rows, bool)
        self.excluded = np.zeros(n_rows, bool)
        self.corrected = np.zeros(n_rows, bool)

    def add(self, ctx) -> None:
        import gtsam

        from fgnlos.factors.base import report_excluded
        from fgnlos.graph.robust import noise

        rows = ctx.rows[~ctx.claimed[ctx.rows]]
        if len(rows) == 0:
            return
        t = ctx.table
        frac = self.lab.fraction(ctx.lin_pos_ecef_m, t.sat_pos_ecef_m[rows])
        if self.lab.p.model == "mixture":
            nl = mixture_nlos(frac, self._residual(ctx, rows), t.sigma_m[rows].astype(float), self.lab.p)
        else:
            nl = frac >= self.lab.p.nlos_fraction
        if not nl.any():
            return
        self.nlos[rows[nl]] = True
        sysl = t.sat[rows].astype("<U1")
        if self.lab.p.nlos_action == "exclude":
            excl = _keep_minimum(nl, frac, len(set(sysl.tolist())))
        else:
            excl = np.zeros_like(nl)
        self.excluded[rows[excl]] = True
        ctx.claimed[rows[excl]] = True
        report_excluded(ctx, self.name, {"map_nlos_excluded": int(excl.sum())})
        infl = nl & ~excl
        if self.kind == "nc":
            infl &= ~self._reflected(ctx, rows, nl & ~excl)
        k = self.lab.p.inflate_factor
        group = _MapRows(self.name, self.estimator)
        for r, s in zip(rows[infl].tolist(), sysl[infl].tolist()):
            sigma = float(t.sigma_m[r]) * k
            f = gtsam.PseudorangeFactor(ctx.keys.x, ctx.keys.clocks[s], float(ctx.pr_m[r]), t.sat_pos_ecef_m[r], 0.0, noise(sigma, self.estimator))
            group.append(r, f, sigma, ctx.graph.size())
            ctx.graph.add(f)
            ctx.n_used += 1
        group.report(ctx)
        ctx.claimed[rows[infl]] = True

    def _reflected(self, ctx, rows, nl) -> np.ndarray:
        """Mirrored-satellite factors (fgnlos.nlos.graph_factor) for NLOS rows with a valid map reflector; returns those rows."""
        import gtsam

        from fgnlos.graph.robust import noise

        from .graph_factor import mirror_satellites

        done = np.zeros(len(rows), bool)
        idx = np.flatnonzero(nl)
        if len(idx) == 0:
            return done
        t, bmap, p = ctx.table, self.lab.map, self.lab.p
        lin = np.asarray(ctx.lin_pos_ecef_m, float)
        c = bmap.enu(lin)[0]
        c[2] = self.lab.height_m(c, "window")
        az, el = bmap.direction_enu(t.sat_pos_ecef_m[rows[idx]], lin)
        lin = bmap.ecef(c)[0]  # the mirror and its Earth-rotation term at the candidates' height
        edge, extra, normal = map_reflectors(bmap, c, az, el)
        has = edge >= 0
        if has.any():
            # max-mixture between "reflected off that facade" and "NLOS of unknown delay": the facade's
            # delay must explain the residual at the linearisation point (within 3 sigma of both errors)
            res = self._residual(ctx, rows[idx])
            s_m = np.sqrt(t.sigma_m[rows[idx]].astype(float) ** 2 + (0.5 * p.radius_m) ** 2 + p.reflector_sigma_m**2)
            has &= np.abs(res - np.nan_to_num(extra, nan=np.inf)) < 3.0 * s_m
        if not has.any():
            return done
        ii, ee = idx[has], edge[has]
        pt = bmap.ecef(np.column_stack([bmap.ax[ee], bmap.ay[ee], np.zeros(len(ee))]))
        nv = normal[has] @ bmap._R  # ENU vector -> ECEF
        rr = rows[ii]
        m = mirror_satellites(t.sat_pos_ecef_m[rr], pt, nv, lin)
        pr = ctx.pr_m[rr] - m.range_adjust_m
        sysl = t.sat[rr].astype("<U1")
        # facade position error of a city model (1-2 m) moves the delay by up to 2 x 1.5 m: sigma floor 3 m
        sig = np.sqrt(t.sigma_m[rr].astype(float) ** 2 + p.reflector_sigma_m**2)
        group = _MapRows("nlos_mirrored", self.estimator)
        for j, (r, sname) in enumerate(zip(rr.tolist(), sysl.tolist())):
            f = gtsam.PseudorangeFactor(ctx.keys.x, ctx.keys.clocks[sname], float(pr[j]), m.pos_ecef_m[j], 0.0, noise(float(sig[j]), self.estimator))
            group.append(r, f, float(sig[j]), ctx.graph.size())
            ctx.graph.add(f)
            ctx.n_used += 1
        group.report(ctx)
        ctx.claimed[rr] = True
        self.corrected[rr] = True
        done[ii] = True
        return done

    @staticmethod
    def _residual(ctx, rows) -> np.ndarray:
        """Pseudorange minus (range + Sagnac + clock) at the linearisation point.

        The clock is the predicted one (the window's estimate moved by its drift) where the
        epoch is tied to the previous one, else the median of the epoch's residuals.
        """
        from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
        from fgnlos.gnss.geometry import geometric_range

        t = ctx.table
        rng, _ = geometric_range(t.sat_pos_ecef_m[rows], np.asarray(ctx.lin_pos_ecef_m, float))
        res = ctx.pr_m[rows] - rng
        sysl = t.sat[rows].astype("<U1")
        out = np.empty(len(rows))
        clocks = ctx.init_state.clocks
        for sname in set(sysl.tolist()):
            m = sysl == sname
            out[m] = res[m] - (SPEED_OF_LIGHT_MPS * clocks[sname] if sname in clocks else np.median(res[m]))
        return out


def _mixture_loglik(blocked: np.ndarray, res: np.ndarray, sigma: np.ndarray, p: MapNlosParams) -> np.ndarray:
    """Log-likelihood of residuals (K,R) under the per-candidate map labels (K,R): the mixture of :func:`mixture_nlos`."""
    z = res / sigma
    los = np.exp(-0.5 * z * z) / (np.sqrt(2 * np.pi) * sigma)
    nlos = (ndtr(z) - ndtr((res - p.max_delay_m) / sigma)) / p.max_delay_m
    prior = np.where(blocked, 1.0 - p.map_error_rate, p.map_error_rate)
    return np.log(prior * nlos + (1.0 - prior) * los + 1e-300).sum(axis=1)


def _median_of_los(res: np.ndarray, blocked: np.ndarray) -> np.ndarray:
    """(K,) median of each row's residuals over its unblocked columns (all columns where every one is blocked)."""
    none = blocked.all(axis=1)
    v = np.sort(np.where(blocked & ~none[:, None], np.inf, res), axis=1)
    n = np.where(none, res.shape[1], (~blocked).sum(axis=1))
    k = np.arange(len(res))
    return 0.5 * (v[k, (n - 1) // 2] + v[k, n // 2])


def shadow_match(lab: MapLabeler, pos_ecef_m, sat_pos_ecef_m, pr_m, sigma_m, systems, radius_m: float, step_m: float):
    """Candidate scoring for an initial fix (shadow matching with ranging).

    Every candidate c on a ``step_m`` grid within ``radius_m`` of the fix
    (outside footprints) gets the map's labels AT c, each constellation's clock
    from the median residual of its rows predicted LOS there, and the
    log-likelihood of all residuals under those labels (the LOS/NLOS mixture).
    Returns (best candidate ECEF, its NLOS decisions, its log-likelihood).
    """
    from fgnlos.gnss.geometry import geometric_range

    bmap, p = lab.map, lab.p
    c0 = bmap.enu(pos_ecef_m)[0]
    c0[2] = lab.height_m(c0, "snapshot")
    x0 = bmap.ecef(c0)[0]
    az, el = bmap.direction_enu(sat_pos_ecef_m, x0)
    vis = visibility(bmap, c0, az, el, disc_offsets(radius_m, step_m))
    cand = vis.candidates_enu_m
    rng0, los = geometric_range(sat_pos_ecef_m, x0)
    d_ecef = bmap.ecef(cand) - x0  # (K,3)
    # range(c) ~= range(x0) - u.(c - x0) with u the unit vector receiver -> satellite
    res = pr_m[None, :] - (rng0[None, :] - d_ecef @ los.T)
    blk = vis.blocked
    out = np.empty_like(res)
    for s in set(systems.tolist()):
        m = systems == s
        out[:, m] = res[:, m] - _median_of_los(res[:, m], blk[:, m])[:, None]
    s_m = np.sqrt(sigma_m**2 + step_m**2 / 12.0)[None, :]
    ll = _mixture_loglik(blk, out, s_m, p)
    b = int(np.argmax(ll))
    dec = mixture_nlos(blk[b].astype(float), out[b], sigma_m, replace(p, radius_m=step_m))
    return bmap.ecef(cand[b : b + 1])[0], dec, float(ll[b])


def _wls_shadow(table: RangeTable, wls: Solution, lab: MapLabeler, max_gdop: float, radius_m: float = 30.0, step_m: float = 2.0):
    """WLS from the shadow-matching candidate: its NLOS rows left out (or inflated), solved from it."""
    from fgnlos.gnss.wls import WlsParams, solve_wls

    n = len(table.epoch_idx)
    excl = np.zeros(n, bool)
    infl = np.zeros(n, bool)
    x0 = np.where(np.isfinite(wls.pos_ecef_m), wls.pos_ecef_m, 0.0)
    for k, rows in enumerate(table.epoch_rows()):
        rows = rows[table.usable[rows]]
        if len(rows) < 5 or not np.all(np.isfinite(wls.pos_ecef_m[k])):
            continue
        sysl = table.sat[rows].astype("<U1")
        best, nl, _ = shadow_match(lab, wls.pos_ecef_m[k], table.sat_pos_ecef_m[rows], table.pseudorange_m[rows], table.sigma_m[rows].astype(float), sysl, radius_m, step_m)
        e = _keep_minimum(nl, nl.astype(float), len(set(sysl.tolist()))) if lab.p.nlos_action == "exclude" else np.zeros_like(nl)
        excl[rows[e]] = True
        infl[rows[nl & ~e]] = True
        x0[k] = best
    sigma0 = table.sigma_m.astype(float)
    t = replace(table, usable=table.usable & ~excl, sigma_m=np.where(infl, sigma0 * lab.p.inflate_factor, sigma0), nlos=replace(table.nlos, flag=excl | infl))
    sol = solve_wls(t, WlsParams(max_gdop=max_gdop), method="wls_ne", x0_ecef_m=x0)
    lost = wls.solved & ~sol.solved
    if lost.any():
        # no epoch lost to the map: where leaving rows out broke the geometry, they are kept inflated
        back = excl & lost[table.epoch_idx]
        t2 = replace(t, usable=t.usable | back, sigma_m=np.where(back, sigma0 * lab.p.inflate_factor, t.sigma_m))
        sol2 = solve_wls(t2, WlsParams(max_gdop=max_gdop), method="wls_ne", x0_ecef_m=x0)
        for name in ("pos_ecef_m", "n_used", "hdop", "pdop", "status"):
            getattr(sol, name)[lost] = getattr(sol2, name)[lost]
        for sname, v in sol2.clock_m.items():
            sol.clock_m.setdefault(sname, np.full(len(lost), np.nan))[lost] = v[lost]
        excl &= ~back
        infl |= back
        still = wls.solved & ~sol.solved
        for name in ("pos_ecef_m", "n_used", "hdop", "pdop"):
            getattr(sol, name)[still] = getattr(wls, name)[still]
        sol.status[still] = "map labels left no solvable geometry: the plain fix"
    return sol, excl | infl


def _wls_ne(table: RangeTable, wls: Solution, lab: MapLabeler, max_gdop: float) -> tuple[Solution, np.ndarray]:
    """Snapshot WLS with map labels re-evaluated at each new fix until they stop changing."""
    from fgnlos.gnss.wls import WlsParams, solve_wls

    rows_of = table.epoch_rows()
    pos = wls.pos_ecef_m.copy()
    sigma0 = table.sigma_m.astype(float)
    excl_prev = None
    sol = wls
    for _ in range(max(1, lab.p.wls_iterations)):
        excl = np.zeros(len(table.epoch_idx), bool)
        infl = np.zeros(len(table.epoch_idx), bool)
        for k, rows in enumerate(rows_of):
            rows = rows[table.usable[rows]]
            if len(rows) == 0 or not np.all(np.isfinite(pos[k])):
                continue
            frac = lab.fraction(pos[k], table.sat_pos_ecef_m[rows], "snapshot")
            nl = frac >= lab.p.nlos_fraction
            if lab.p.nlos_action == "exclude":
                e = _keep_minimum(nl, frac, len(set(table.sat[rows].astype("<U1").tolist())))
            else:
                e = np.zeros_like(nl)
            excl[rows[e]] = True
            infl[rows[nl & ~e]] = True
        if excl_prev is not None and np.array_equal(excl, excl_prev[0]) and np.array_equal(infl, excl_prev[1]):
            break
        excl_prev = (excl, infl)
        t = replace(table, usable=table.usable & ~excl, sigma_m=np.where(infl, sigma0 * lab.p.inflate_factor, sigma0),
                    nlos=replace(table.nlos, flag=excl | infl))
        x0 = np.where(np.isfinite(pos), pos, 0.0)
        sol = solve_wls(t, WlsParams(max_gdop=max_gdop), method="wls_ne", x0_ecef_m=x0)
        # an epoch the labels made unsolvable keeps the plain fix's labels next round
        pos = np.where(np.isfinite(sol.pos_ecef_m), sol.pos_ecef_m, pos)
    return sol, excl_prev[0] | excl_prev[1] if excl_prev is not None else np.zeros(len(table.epoch_idx), bool)


# keys of the map: section that are no MapNlosParams (files, datum; the LiDAR+map source's own, fgnlos.nlos.lidar_map)
MAP_FILE_KEYS = ("buildings", "height_datum", "ground_height_m", "sim_noise", "lidar")


def map_params(cfg: dict, bmap: BuildingMap) -> MapNlosParams:
    """MapNlosParams from the ``map:`` section (unknown keys rejected by name; ground made ellipsoidal)."""
    from fgnlos.config import dataclass_from_dict

    m = dict(cfg.get("map") or {})
    knobs = {k: v for k, v in m.items() if k not in MAP_FILE_KEYS}
    p = dataclass_from_dict(MapNlosParams, knobs, "map")
    ground = m.get("ground_height_m")
    kw = {}
    if ground is not None:
        kw["ground_height_m"] = float(ground) + (bmap.origin_undulation_m if m.get("height_datum", "msl") == "msl" else 0.0)
    return replace(p, **kw)


def is_map_method(cfg: dict, method: str) -> bool:
    """True for an ``_ne``/``_nc`` method when ``map.buildings`` is set (the map is then its facade source)."""
    return bool((cfg.get("map") or {}).get("buildings")) and any(p in ("ne", "nc") for p in method.split("_"))


def check_map_methods(cfg: dict) -> None:
    """Refuse, before any work, a map-aided method name this module cannot run (one line naming it)."""
    m = cfg.get("map") or {}
    for name in cfg.get("methods") or []:
        if not is_map_method(cfg, name):
            continue
        base, kind = split_method(name)
        if base == "wls" and kind == "nc":
            raise ConfigError("methods", f"'{name}': the map's NLOS correction runs in the window graph (fgo_window_nc...); use wls_ne for the snapshot")
        if base != "wls" and not base.startswith("fgo_window"):
            raise ConfigError("methods", f"'{name}': map labels follow the window's linearisation point; only wls_ne and fgo_window methods take _ne/_nc with a map")
    if m.get("buildings"):
        from pathlib import Path

        from fgnlos.config import dataclass_from_dict
        from fgnlos.errors import InputError

        dataclass_from_dict(MapNlosParams, {k: v for k, v in m.items() if k not in MAP_FILE_KEYS}, "map")
        files = m["buildings"] if isinstance(m["buildings"], list) else str(m["buildings"]).split(",")
        if any(str(f).strip() == "sim" for f in files):
            raise ConfigError("map.buildings", "'sim' (the simulated city) is a map for the LiDAR+map source: kind: sim with lidar.source: scan")
        for f in files:
            if not Path(str(f).strip()).exists():
                raise InputError(str(f).strip(), "does not exist (config key 'map.buildings')")


def facade_map(cfg: dict, cache: dict | None = None) -> BuildingMap:
    """The run's BuildingMap from ``map.*`` (read once per run when ``cache`` is given)."""
    from fgnlos.maps import load_building_map

    if cache is not None and "facade_map" in cache:
        return cache["facade_map"]
    m = cfg.get("map") or {}
    ground = m.get("ground_height_m")
    warnings: list = []
    bmap = load_building_map(m["buildings"], m.get("height_datum", "msl"), None if ground is None else float(ground), warnings)
    for w in warnings:
        print(f"warning: {w}")
    if cache is not None:
        cache["facade_map"] = bmap
    return bmap


def map_subsets(cfg: dict, table: RangeTable, truth, solutions: list, errors: dict, epochs_truth: int, cache: dict | None = None) -> dict:
    """``metrics.json`` ``subsets.map_covered``: the statistics on the epochs where the map blocks a satellite at the truth."""
    from fgnlos.evaluation.metrics import ErrorSeries, error_stats, truth_ecef

    if truth is None or not errors or not (cfg.get("map") or {}).get("buildings"):
        return {}
    bmap = facade_map(cfg, cache)
    any_err = next(iter(errors.values()))
    tp = np.full((table.n_epochs, 3), np.nan)
    has = any_err.truth_idx >= 0
    tp[has] = truth_ecef(truth)[any_err.truth_idx[has]]
    cov = map_covered_epochs(bmap, table, tp)
    out = {"epochs": int(cov.sum()), "methods": {}}
    for sol in solutions:
        e = errors[sol.method]
        keep = cov & (e.truth_idx >= 0)
        sub = ErrorSeries(e.truth_idx[keep], e.enu_m[keep], e.err_h_m[keep], e.err_3d_m[keep])
        out["methods"][sol.method] = error_stats(sub, int(cov.sum()), sol.wall_s)
    return {"map_covered": out}


def map_covered_epochs(bmap: BuildingMap, table: RangeTable, truth_pos_ecef_m: np.ndarray, params: MapNlosParams | None = None) -> np.ndarray:
    """(E,) bool: the map blocks at least one usable satellite at the truth position (``subsets.map_covered``)."""
    out = np.zeros(table.n_epochs, bool)
    for k, rows in enumerate(table.epoch_rows()):
        rows = rows[table.usable[rows]]
        if len(rows) and np.all(np.isfinite(truth_pos_ecef_m[k])):
            out[k] = bool(bmap.blocked_rows(truth_pos_ecef_m[k], table.sat_pos_ecef_m[rows]).any())
    return out


def solve_map_method(cfg: dict, table: RangeTable, wls: Solution, method: str, facade_map: BuildingMap | None,
                     factor_rows: dict | None = None) -> Solution:
    """Run one map-aided method (``wls_ne``, ``fgo_window_ne_cauchy``, ...) on a RangeTable.

    When the map does not reach the drive (no building within
    ``coverage_radius_m`` of any fix), the plain method runs and every
    epoch's ``status`` says so. ``factor_rows`` (if given) receives a graph
    method's row counts per factor source (``factor_rows[method]``, as
    :func:`fgnlos.run.solve_drive`): the map's own sources are ``map_nlos``
    (used: rows kept inflated; excluded: ``map_nlos_excluded``) and
    ``nlos_mirrored``.
    """
    base, kind = split_method(method)
    t0 = time.perf_counter()
    if facade_map is None:
        raise ConfigError("map.buildings", f"method '{method}' needs a building map (map.buildings)")
    p = map_params(cfg, facade_map)
    fixes = wls.pos_ecef_m[np.all(np.isfinite(wls.pos_ecef_m), axis=1)]
    near = facade_map.covers(fixes, p.coverage_radius_m + p.radius_m) if len(fixes) else np.zeros(0, bool)
    if not near.any():
        print(f"warning: {', '.join(facade_map.sources)}: the map does not reach the drive (no building within {p.coverage_radius_m:g} m of any fix); '{method}' runs as '{base}' without the map")
        sol = _plain(cfg, table, wls, base, method, factor_rows)
        sol.method = method
        sol.status = np.array([s if s else NO_MAP_STATUS for s in sol.status], dtype=object)
        return sol
    check_map_methods({**cfg, "methods": [method]})
    lab = MapLabeler(facade_map, p)
    if base == "wls":
        sol, flagged = (_wls_shadow if p.wls_init == "shadow" else _wls_ne)(table, wls, lab, float(cfg["gnss"]["max_gdop"]))
        sol.n_nlos = np.bincount(table.epoch_idx[flagged], minlength=table.n_epochs)
    elif base.startswith("fgo_"):
        from fgnlos.graph.estimators import run_graph_detailed
        from fgnlos.graph.params import resolve_params

        gp = resolve_params(base, cfg.get("graph") or {})
        src = MapNlosSource(lab, gp, len(table.epoch_idx), kind)
        res = run_graph_detailed(table, base, cfg.get("graph") or {}, init=wls, extra_sources=[src], per_row=False)
        sol = res.solution
        if factor_rows is not None:
            factor_rows[method] = res.sources
        sol.n_nlos = np.bincount(table.epoch_idx[src.nlos], minlength=table.n_epochs)
        sol.n_corrected = np.bincount(table.epoch_idx[src.corrected], minlength=table.n_epochs)
    else:
        raise ConfigError("methods", f"'{method}': no map-aided form of '{base}'")
    sol.method = method
    sol.wall_s = time.perf_counter() - t0
    log.info("method %s: %d map queries in %.3f s (%.0f us each)", method, lab.n_queries, lab.query_s, 1e6 * lab.query_s / max(lab.n_queries, 1))
    return sol


def _plain(cfg, table, wls, base, method: str, factor_rows: dict | None):
    if base == "wls":
        return replace(wls, status=wls.status.copy())
    from fgnlos.graph import run_graph_detailed

    res = run_graph_detailed(table, base, cfg.get("graph") or {}, init=wls, per_row=False)
    if factor_rows is not None:
        factor_rows[method] = res.sources
    return res.solution
