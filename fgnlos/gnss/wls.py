"""Weighted least squares snapshot positioning (paper eq. 11), batched.

Every epoch is solved by Gauss-Newton at once: the rows of all epochs form
one set of arrays, per-row normal-matrix contributions are summed per epoch
(``np.add.reduceat``) and the small (3 + n_systems) systems are solved as one
stacked ``np.linalg.solve``. This keeps Python out of the per-epoch loop: the
cost is a few vectorised passes per iteration for the whole drive.

State per epoch: ECEF position and one receiver clock c*dt [m] per
constellation. A constellation with no row in an epoch has its clock pinned
by a pseudo-observation (as RTKLIB does), so it neither counts as a state nor
makes the system singular. An epoch is solved only when its used rows number
at least 3 + (constellations present): otherwise its status says why.

The range model is :func:`fgnlos.gnss.geometry.geometric_range` (Sagnac
included), the same as GTSAM's ``PseudorangeFactor``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from .geometry import geometric_range
from .types import RangeTable, Solution

_PIN_WEIGHT = 1e6  # [1/m^2] pseudo-observation pinning an absent clock to 0


def _system_index(system: np.ndarray, sys_list) -> np.ndarray:
    """Index of each row's system letter in ``sys_list`` (vectorised)."""
    letters, inverse = np.unique(np.asarray(system), return_inverse=True)
    pos = {s: k for k, s in enumerate(sys_list)}
    return np.array([pos[s] for s in letters], dtype=int)[inverse] if len(letters) else np.zeros(0, int)


def sum_by_epoch(values: np.ndarray, epoch_idx: np.ndarray, n_epochs: int) -> np.ndarray:
    """Sum row values (n, ...) per epoch -> (n_epochs, ...); rows sorted by epoch.

    ``np.add.reduceat`` over the non-empty epochs: much faster than ``np.add.at``.
    """
    out = np.zeros((n_epochs,) + values.shape[1:])
    if len(epoch_idx) == 0:
        return out
    starts = np.searchsorted(epoch_idx, np.arange(n_epochs), side="left")
    ends = np.searchsorted(epoch_idx, np.arange(n_epochs), side="right")
    nonempty = ends > starts
    out[nonempty] = np.add.reduceat(values, starts[nonempty], axis=0)
    return out


@dataclass
class WlsParams:
    max_iter: int = 10
    tol_m: float = 1e-4  # convergence on the position/clock update norm [m]
    max_gdop: float = 30.0  # RTKLIB's default GDOP limit
    min_extra_sats: int = 0  # extra redundancy beyond 3 + n_clocks


@dataclass
class WlsResult:
    solution: Solution
    residual_m: np.ndarray  # (n,) post-fit residual of each row (NaN where unused)
    used: np.ndarray  # (n,) bool rows used at convergence
    iterations: np.ndarray  # (n_epochs,) iterations taken


# model(pos_per_epoch (n_epochs,3), rows) -> for the rows ``rows`` (an index array into the n rows,
# or None for all of them): (pseudorange_m, variance_m2, usable bool)
RowModel = Callable[[np.ndarray, "np.ndarray | None"], tuple[np.ndarray, np.ndarray, np.ndarray]]


def gauss_newton_batch(
    epoch_idx: np.ndarray,
    n_epochs: int,
    system: np.ndarray,
    sat_pos_ecef_m: np.ndarray,
    model: RowModel,
    x0_ecef_m: np.ndarray,
    params: WlsParams,
    systems: tuple[str, ...] | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list[str]]:
    """Solve all epochs. Rows must be sorted by ``epoch_idx``.

    Returns ``(pos (E,3), clocks (E,S) [m], status (E,), used (n,), residual (n,),
    iterations (E,), systems)``; unsolved epochs have NaN position.
    """
    n = len(epoch_idx)
    if n and np.any(np.diff(epoch_idx) < 0):
        raise ValueError("rows must be sorted by epoch")
    sys_list = list(systems) if systems else sorted(set(system.tolist()))
    S = len(sys_list)
    sys_idx = _system_index(system, sys_list)
    nx = 3 + S
    x = np.zeros((n_epochs, nx))
    x[:, :3] = x0_ecef_m
    active = np.ones(n_epochs, dtype=bool)
    converged = np.zeros(n_epochs, dtype=bool)
    iters = np.zeros(n_epochs, dtype=int)
    status = np.array([""] * n_epochs, dtype=object)
    sat_ok = np.all(np.isfinite(sat_pos_ecef_m), axis=1)
    sat_pos_ecef_m = np.where(sat_ok[:, None], sat_pos_ecef_m, 0.0)
    row_onehot = np.zeros((n, S))
    row_onehot[np.arange(n), sys_idx] = 1.0
    for it in range(params.max_iter):
        if not active.any():
            break
        # Only the rows of epochs still iterating are modelled and summed: an epoch's normal
        # equations are built from all of its own rows in the same order as over the whole
        # set, so every epoch's iterates are the same as when all rows are evaluated.
        rs = np.nonzero(active[epoch_idx])[0]
        ei = epoch_idx[rs]
        pr, var, ok = model(x[:, :3], rs)
        ok = ok & sat_ok[rs] & np.isfinite(pr) & np.isfinite(var) & (var > 0)
        rng, los = geometric_range(sat_pos_ecef_m[rs], x[ei, :3])
        clk = x[ei, 3 + sys_idx[rs]]
        onehot = row_onehot[rs]
        v = np.where(ok, pr - (rng + clk), 0.0)
        w = np.where(ok, 1.0 / np.where(ok, var, 1.0), 0.0)
        H = np.concatenate([-np.where(ok[:, None], los, 0.0), onehot], axis=1)  # (rows, nx)
        Hw = H * w[:, None]
        N_rows = Hw[:, :, None] * H[:, None, :]
        b_rows = Hw * v[:, None]
        N = sum_by_epoch(N_rows, ei, n_epochs)
        b = sum_by_epoch(b_rows, ei, n_epochs)
        n_used = np.bincount(ei, weights=ok.astype(float), minlength=n_epochs)
        sys_present = sum_by_epoch(onehot * ok[:, None], ei, n_epochs)
        present = sys_present > 0
        n_clk = present.sum(axis=1)
        enough = n_used >= 3 + n_clk + params.min_extra_sats
        # pin absent clocks
        for s in range(S):
            N[:, 3 + s, 3 + s] += np.where(present[:, s], 0.0, _PIN_WEIGHT)
        newly_short = active & ~enough
        for e in np.nonzero(newly_short)[0]:
            status[e] = f"too few satellites: {int(n_used[e])} usable for {3 + int(n_clk[e])} states"
        active &= enough
        if not active.any():
            break
        idx = np.nonzero(active)[0]
        try:
            dx = np.linalg.solve(N[idx], b[idx][:, :, None])[:, :, 0]
        except np.linalg.LinAlgError:
            dx = np.zeros((len(idx), nx))
            for k, e in enumerate(idx):
                try:
                    dx[k] = np.linalg.solve(N[e], b[e])
                except np.linalg.LinAlgError:
                    status[e] = "singular geometry"
                    active[e] = False
        x[idx] += dx
        iters[idx] += 1
        done = np.linalg.norm(dx, axis=1) < params.tol_m
        converged[idx[done]] = True
        active[idx[done]] = False
    # final residuals / used rows at the converged states
    pos_rows = x[epoch_idx, :3]
    pr, var, ok = model(x[:, :3], None)
    ok = ok & sat_ok & np.isfinite(pr) & np.isfinite(var)
    rng, los = geometric_range(sat_pos_ecef_m, pos_rows)
    clk = x[epoch_idx, 3:][np.arange(n), sys_idx] if n else np.zeros(0)
    good = converged[epoch_idx] & ok
    used = good
    resid = np.where(good, pr - rng - clk, np.nan)
    for e in np.nonzero(~converged)[0]:
        if not status[e]:
            status[e] = f"no convergence in {params.max_iter} iterations"
    pos = np.where(converged[:, None], x[:, :3], np.nan)
    clocks = np.where(converged[:, None], x[:, 3:], np.nan)
    return pos, clocks, status, used, resid, iters, sys_list


def _enu_normal(epoch_idx, n_epochs, system, sat_pos_ecef_m, pos_ecef_m, used, sys_list, weight=None):
    """Per-epoch normal matrices ``H^T W H`` of the used rows, position columns in ENU at ``pos_ecef_m``.

    ``H`` row: ``[-los_enu, one-hot(system)]`` (clocks in metres); ``weight``
    (n,) is ``W`` (1/sigma^2 [1/m^2]), None for unit weights (the DOPs). A
    constellation without a used row has its clock pinned (``_PIN_WEIGHT``).
    Returns ``(N (E, 3+S, 3+S), present (E, S))``.
    """
    from .geometry import ecef_to_geodetic_rad

    n = len(epoch_idx)
    S = len(sys_list)
    pos_rows = pos_ecef_m[epoch_idx]
    ok = used & np.all(np.isfinite(pos_rows), axis=1)
    _, los = geometric_range(sat_pos_ecef_m, np.where(np.isfinite(pos_rows), pos_rows, 0.0))
    lat_e, lon_e, _ = ecef_to_geodetic_rad(np.where(np.isfinite(pos_ecef_m), pos_ecef_m, 1.0))
    lat, lon = np.atleast_1d(lat_e)[epoch_idx], np.atleast_1d(lon_e)[epoch_idx]
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    e = -so * los[:, 0] + co * los[:, 1]
    nn = -sl * co * los[:, 0] - sl * so * los[:, 1] + cl * los[:, 2]
    u = cl * co * los[:, 0] + cl * so * los[:, 1] + sl * los[:, 2]
    sys_idx = _system_index(system, sys_list)
    onehot = np.zeros((n, S))
    onehot[np.arange(n), sys_idx] = 1.0
    H = np.where(ok[:, None], np.concatenate([-np.stack([e, nn, u], axis=1), onehot], axis=1), 0.0)  # NaN-safe
    Hw = H if weight is None else H * np.where(ok, weight, 0.0)[:, None]
    N = sum_by_epoch(Hw[:, :, None] * H[:, None, :], epoch_idx, n_epochs)
    present = sum_by_epoch(onehot * ok[:, None], epoch_idx, n_epochs)
    for s in range(S):
        N[:, 3 + s, 3 + s] += np.where(present[:, s] > 0, 0.0, _PIN_WEIGHT)
    return N, present


def _inverse(N: np.ndarray) -> np.ndarray:
    try:
        return np.linalg.inv(N)
    except np.linalg.LinAlgError:
        return np.stack([np.linalg.pinv(m) for m in N])


def dops(epoch_idx, n_epochs, system, sat_pos_ecef_m, pos_ecef_m, used, sys_list):
    """HDOP, PDOP and GDOP per epoch from the used rows (unit weights, ENU)."""
    hdop = np.full(n_epochs, np.nan)
    pdop = np.full(n_epochs, np.nan)
    gdop = np.full(n_epochs, np.nan)
    if len(epoch_idx) == 0:
        return hdop, pdop, gdop
    N, present = _enu_normal(epoch_idx, n_epochs, system, sat_pos_ecef_m, pos_ecef_m, used, sys_list)
    solved = np.nonzero(np.all(np.isfinite(pos_ecef_m), axis=1))[0]
    if solved.size:
        Q = _inverse(N[solved])
        # an ill-conditioned inverse can give tiny negative variances: NaN DOP, not a warning
        d = np.where(np.diagonal(Q, axis1=1, axis2=2) >= 0, np.diagonal(Q, axis1=1, axis2=2), np.nan)
        hdop[solved] = np.sqrt(d[:, 0] + d[:, 1])
        pdop[solved] = np.sqrt(d[:, 0] + d[:, 1] + d[:, 2])
        gdop[solved] = np.sqrt(d[:, :3].sum(axis=1) + (d[:, 3:] * (present[solved] > 0)).sum(axis=1))
    return hdop, pdop, gdop


def enu_covariance(epoch_idx, n_epochs, system, sat_pos_ecef_m, pos_ecef_m, used, sys_list, sigma_m) -> np.ndarray:
    """(E,3,3) ENU position covariance [m^2] of the weighted LS fix: the position block of ``(H^T W H)^-1``.

    ``W = 1/sigma_m^2`` of the used rows, ``H`` at the solution (eq. 11's
    geometry; the clocks are estimated with it, so their uncertainty is in
    the position block). NaN for unsolved epochs. This is the formal
    covariance: it is right when ``sigma_m`` is the rows' true noise.
    """
    cov = np.full((n_epochs, 3, 3), np.nan)
    if len(epoch_idx) == 0:
        return cov
    with np.errstate(divide="ignore", invalid="ignore"):
        w = 1.0 / np.asarray(sigma_m, dtype=float) ** 2
    use = used & np.isfinite(w)
    N, _ = _enu_normal(epoch_idx, n_epochs, system, sat_pos_ecef_m, pos_ecef_m, use, sys_list, w)
    solved = np.nonzero(np.all(np.isfinite(pos_ecef_m), axis=1))[0]
    if solved.size:
        cov[solved] = _inverse(N[solved])[:, :3, :3]
    return cov


def ecef_to_enu_cov(pos_ecef_m: np.ndarray, cov_ecef_m2: np.ndarray) -> np.ndarray:
    """(E,3,3) covariances rotated from ECEF into ENU at ``pos_ecef_m`` (E,3): ``R C R^T``. NaN in, NaN out."""
    from .geometry import ecef_to_geodetic_rad

    pos = np.asarray(pos_ecef_m, dtype=float)
    lat, lon, _ = ecef_to_geodetic_rad(np.where(np.isfinite(pos), pos, 1.0))
    lat, lon = np.atleast_1d(lat), np.atleast_1d(lon)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    z = np.zeros_like(sl)
    R = np.stack([np.stack([-so, co, z], -1), np.stack([-sl * co, -sl * so, cl], -1), np.stack([cl * co, cl * so, sl], -1)], 1)
    out = R @ cov_ecef_m2 @ np.swapaxes(R, 1, 2)
    out[~np.all(np.isfinite(pos), axis=1)] = np.nan
    return out


def solve_wls(table: RangeTable, params: WlsParams | None = None, method: str = "wls", x0_ecef_m=None) -> Solution:
    """WLS on a :class:`RangeTable` with its corrections frozen (eq. 11, W = 1/sigma^2).

    This is the exact counterpart of the ``fgo_snapshot`` graph: same rows,
    same weights, same range model. Unusable rows (``table.usable`` False)
    are ignored. ``x0_ecef_m`` defaults to the table's reference positions.
    """
    import time

    params = params or WlsParams()
    t0 = time.perf_counter()
    order = np.argsort(table.epoch_idx, kind="stable")
    t = table.take(order)
    pr = t.pseudorange_m  # NLOS corrections, if any, are already subtracted (RangeTable.nlos.delay_m)
    var = t.sigma_m**2
    usable = t.usable.copy()

    def model(_pos, rows):
        return (pr, var, usable) if rows is None else (pr[rows], var[rows], usable[rows])

    if x0_ecef_m is None:
        x0 = np.where(np.isfinite(table.ref_pos_ecef_m), table.ref_pos_ecef_m, 0.0)
    else:
        x0 = np.broadcast_to(np.asarray(x0_ecef_m, dtype=float), (table.n_epochs, 3))
    pos, clocks, status, used, resid, iters, sys_list = gauss_newton_batch(
        t.epoch_idx, table.n_epochs, t.system, t.sat_pos_ecef_m, model, x0, params
    )
    return _solution(method, table.epoch_time_s, t, pos, clocks, status, used, sys_list, params, time.perf_counter() - t0)


def _solution(method, epoch_time_s, t, pos, clocks, status, used, sys_list, params, wall_s) -> Solution:
    n_epochs = len(epoch_time_s)
    hdop, pdop, gdop = dops(t.epoch_idx, n_epochs, t.system, t.sat_pos_ecef_m, pos, used, sys_list)
    solved = np.all(np.isfinite(pos), axis=1)
    bad_dop = solved & ~(np.isfinite(gdop) & (gdop <= params.max_gdop))
    for e in np.nonzero(bad_dop)[0]:
        status[e] = f"GDOP {gdop[e]:.1f} above limit {params.max_gdop:g}" if np.isfinite(gdop[e]) else "ill-conditioned geometry (DOP undefined)"
    pos = pos.copy()
    pos[bad_dop] = np.nan
    cov = enu_covariance(t.epoch_idx, n_epochs, t.system, t.sat_pos_ecef_m, pos, used, sys_list, t.sigma_m)
    n_used = np.bincount(t.epoch_idx[used], minlength=n_epochs)
    n_nlos = np.bincount(t.epoch_idx[used & t.nlos.flag], minlength=n_epochs)
    n_corr = np.bincount(t.epoch_idx[used & t.nlos.flag & (t.nlos.delay_m > 0)], minlength=n_epochs)
    return Solution(
        method=method,
        epoch_time_s=np.asarray(epoch_time_s, dtype=float),
        pos_ecef_m=pos,
        clock_m={s: clocks[:, k] for k, s in enumerate(sys_list)},
        n_used=n_used,
        n_nlos=n_nlos,
        n_corrected=n_corr,
        hdop=hdop,
        pdop=pdop,
        status=status,
        wall_s=wall_s,
        cov_enu_m2=cov,
    )
