"""Time-differenced carrier-phase (TDCP) factors between consecutive epochs.

Measurement (eq. 1 of :mod:`fgnlos.gnss.cycle_slip`): the corrected TDCP
``y`` of a satellite constrains ``rho_k(x_k) - rho_{k-1}(x_{k-1}) + delta_s``,
with ``delta_s`` the receiver clock change of constellation ``s`` [m] over
the pair.

Formulation, and why: one TDCP row touches four states (x_{k-1}, x_k,
b_{k-1}, b_k), but GTSAM's Python wrapper builds JacobianFactors of at most
three keys. So each pair's rows are written with one 1-D clock change
``delta_s`` [m] per constellation (key :func:`tdcp_clock_key`):

* ``J_k x_k - J_{k-1} x_{k-1} + delta_s = y - (rho_k - J_k x0_k) + (rho_{k-1} - J_{k-1} x0_{k-1})``
  (J = d rho / d x with the Sagnac term, linearised at the engine's initial
  values) with sigma ``tdcp_sigma_m / sin(elev)`` (divided by the square root
  of the robust weight), and
* the tie ``delta_s = c (b_k - b_{k-1})`` with sigma ``tdcp_clock_tie_sigma_m``,
  when the engine keeps the clock linked and the phase and code clock
  changes agree (a receiver clock step seen by code but not by phase leaves
  ``delta_s`` free),

and ``delta_s`` is then eliminated at once (GTSAM's own partial elimination
of the epoch's linear factor graph, :func:`fgnlos.factors.base.linear_factor`
with ``eliminate``): it appears in no other factor, so marginalising it
is exact, and the result is one native factor on
(x_{k-1}, x_k, b_{k-1}, b_k) -- the four-key factor the wrapper cannot build
directly. Without the tie that is the time-differenced rows with the clock
change projected out (the "between-satellite difference" of the rows, with
the correct correlations). Keeping ``delta_s`` as smoother states instead
cost iSAM2 an extra variable per constellation and epoch, 30% of its update
time (benchmarks/bench_tdcp.py). Linear is exact enough:
the range's second-order term is ``|x - x0|^2 / (2 rho)`` = 2e-5 m for a 30 m
linearisation error. No Python CustomFactor: its 0.1-0.5 ms per factor
(docs/facts.md) would be 10 TDCP rows x 0.3 ms = 3 ms per epoch, three
times the whole budget of 1,000 epochs/s.

The geometry of epoch k (range and line of sight at its initial position)
is the engine's (``ctx.rng``/``ctx.los``, computed once per epoch for the
pseudoranges); that of epoch k-1 is kept from the previous call.

Robust kernels: a linear factor carries no m-estimator, so the kernel is
applied by iteratively reweighted least squares on each epoch pair's TDCP
system (:func:`fgnlos.gnss.cycle_slip.detect_slips`) and the weights are
frozen into the sigmas. The pair's TDCP rows determine the position change
to cm by themselves, far more tightly than the pseudoranges and motion
model of the graph could move them, so the weights the graph would find are
the same (checked on the simulated drives).
"""

from __future__ import annotations

import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.cycle_slip import CAUSES, SlipParams, TdcpPairs, detect_slips, range_jacobian
from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.types import RangeTable

from .base import ExcludedRows, LinearRowDiagnostics, LinearRows, report_excluded

_SYSTEMS = "GCERJISL"  # index of a constellation in tdcp_clock_key


def tdcp_clock_key(system: str, k: int) -> int:
    """Key of the TDCP clock change ``delta_s`` [m] of pair (k-1, k): symbol 't', index 8k + system."""
    return (ord("t") << 56) | (8 * int(k) + _SYSTEMS.index(system))  # gtsam.symbol's layout


def slip_params(p) -> SlipParams:
    """The cycle-slip settings of a graph configuration (the ``tdcp_*`` fields of a GraphParams)."""
    from fgnlos.error_models import as_m_estimator_model

    em = as_m_estimator_model(p.error_model("tdcp"))  # Switchable: its Geman-McClure twin; a mixture is refused by the config
    kernel = em.kernel
    thr = em.threshold if kernel != "none" else None
    return SlipParams(
        sigma_m=p.tdcp_sigma_m, max_dt_s=p.tdcp_max_dt_s, doppler_tol_cyc=p.tdcp_doppler_tol_cyc,
        reject_sigma=p.tdcp_reject_sigma, use_half_cycle=p.tdcp_use_half_cycle, nlos=p.tdcp_nlos,
        kernel=kernel, kernel_threshold=thr, clock_jump_m=p.clock_jump_m,
        doppler_test=p.tdcp_slip_tests, residual_test=p.tdcp_slip_tests,
    )


class TdcpSource:
    """FactorSource of the TDCP rows of pair (k-1, k) (see the module docstring); ``params``: a GraphParams."""

    name = "tdcp"

    def __init__(self, table: RangeTable, params, pairs: TdcpPairs | None = None, ref_pos_ecef_m: np.ndarray | None = None):
        self.p = params
        self.pairs = pairs if pairs is not None else detect_slips(table, slip_params(params), ref_pos_ecef_m)
        pr = self.pairs
        E = table.n_epochs
        rows = np.nonzero(pr.valid)[0]
        sys = table.sat[rows].astype("<U1")
        s_idx = np.array([_SYSTEMS.index(x) for x in "".join(sys.tolist())], dtype=np.int64) if len(rows) else np.zeros(0, np.int64)
        ep = table.epoch_idx[rows].astype(np.int64)
        # valid rows sorted by (epoch, constellation): each pair's constellation is one slice
        o = np.lexsort((rows, s_idx, ep))
        rows, s_idx, ep, sys = rows[o], s_idx[o], ep[o], sys[o]
        self._rows = rows
        self._prev_rows = pr.prev_row[rows]
        self._y = pr.y_m[rows]
        self._w = 1.0 / pr.sigma_m[rows]
        sat = table.sat_pos_ecef_m
        self._sag_k = range_jacobian(sat[rows], np.zeros((len(rows), 3)))  # Sagnac part of d rho/dx (satellite only)
        self._sag_j = range_jacobian(sat[self._prev_rows], np.zeros((len(rows), 3)))
        # groups (epoch, constellation) of two rows or more (one row only feeds its own delta_s: no information)
        g_start = np.flatnonzero(np.r_[True, (ep[1:] != ep[:-1]) | (s_idx[1:] != s_idx[:-1])]) if len(rows) else np.zeros(0, np.int64)
        g_end = np.r_[g_start[1:], len(rows)].astype(np.int64)
        big = g_end - g_start >= 2
        self._single = np.bincount(ep[g_start[~big]], minlength=E) if len(rows) else np.zeros(E, np.int64)
        g_start, g_end = g_start[big], g_end[big]
        g_ep, g_sys = ep[g_start], sys[g_start]
        self._g = (g_start, g_end, g_sys, (ord("t") << 56) | (8 * g_ep + s_idx[g_start]))  # keys as gtsam.symbol('t', 8k + s)
        # phase and code clock changes agree (no one-sided clock step): the tie may be used
        tol = params.clock_jump_m
        cons = np.zeros(len(g_start), bool)
        for sname in set(g_sys.tolist()):
            m = g_sys == sname
            a_, b_ = pr.dclock_m.get(sname), pr.code_dclock_m.get(sname)
            if a_ is not None and b_ is not None:
                with np.errstate(invalid="ignore"):
                    cons[m] = np.abs(a_[g_ep[m]] - b_[g_ep[m]]) < tol
        self._g_tie = cons
        # excluded rows per epoch: the slip tests' causes (fgnlos.gnss.cycle_slip.CAUSES) of the epoch's table rows,
        # and valid rows alone in their constellation (a single row only determines its own clock change)
        cause = np.asarray(pr.cause, dtype=np.int64)
        bad = cause != 0
        self._excluded = np.zeros((E, len(CAUSES) + 1), dtype=np.int64)
        np.add.at(self._excluded, (table.epoch_idx[bad].astype(np.int64), cause[bad]), 1)
        self._excluded[:, -1] = self._single
        self._has_excluded = self._excluded.any(axis=1).tolist()
        self._row_bounds = np.searchsorted(ep, np.arange(E + 1))
        self._g_bounds = np.searchsorted(g_ep, np.arange(E + 1))
        self._last = None  # (k, rows, range, los) of the previous epoch's context
        self.n_rows = np.zeros(E, dtype=int)  # TDCP rows put into the graph per epoch

    def _geometry(self, rows, cached, sat_pos, x0):
        """(range, los) of ``rows`` at ``x0`` from ``cached`` = (rows, range, los) when they are all in it."""
        if cached is not None and cached[1] is not None and len(cached[0]):
            crows = cached[0]
            i = np.minimum(np.searchsorted(crows, rows), len(crows) - 1)
            if np.array_equal(crows[i], rows):
                return cached[1][i], cached[2][i]
        return geometric_range(sat_pos[rows], x0)

    def _report_excluded(self, ctx, k: int, chained: bool) -> None:
        names = CAUSES[1:] + ("single_in_system",)
        if chained:
            if self._has_excluded[k]:
                ctx.report(ExcludedRows(self.name, {c: v for c, v in zip(names, self._excluded[k, 1:].tolist()) if v}))
            return
        n = self._excluded[k]
        # no pair with the previous epoch in this graph: every valid row is left out (singles among them)
        counts = {c: v for c, v in zip(names[:-1], n[1:-1].tolist()) if v}
        counts["chain_break"] = int(self._row_bounds[k + 1] - self._row_bounds[k])
        report_excluded(ctx, self.name, counts)

    def add(self, ctx) -> None:
        last, here = self._last, (ctx.k, ctx.los_rows, ctx.rng, ctx.los)
        self._last = here
        k = ctx.k
        if ctx.prev is None or ctx.prev.k != k - 1 or ctx.prev_state is None:
            self._report_excluded(ctx, k, False)
            return
        self._report_excluded(ctx, k, True)
        ga, gb = self._g_bounds[k], self._g_bounds[k + 1]
        if ga == gb:
            return
        a, b = self._row_bounds[k], self._row_bounds[k + 1]
        sat = ctx.table.sat_pos_ecef_m
        x0k = ctx.lin_pos_ecef_m
        x0j = np.asarray(ctx.prev_state.pos, dtype=float)
        rng_k, los_k = self._geometry(self._rows[a:b], here[1:], sat, x0k)
        prev_cache = last[1:] if last is not None and last[0] == k - 1 else None
        rng_j, los_j = self._geometry(self._prev_rows[a:b], prev_cache, sat, x0j)
        w = self._w[a:b]
        Jk = (self._sag_k[a:b] - los_k) * w[:, None]  # pre-whitened rows (sigma 1): each row has its own elevation sigma
        Jj = (self._sag_j[a:b] - los_j) * w[:, None]
        rhs = (self._y[a:b] - rng_k + rng_j) * w + Jk @ x0k - Jj @ x0j
        g_start, g_end, g_sys, g_key = self._g
        tie_sigma = self.p.tdcp_clock_tie_sigma_m
        tie = self.p.tdcp_clock_tie
        n, used = 0, []
        for g in range(ga, gb):
            s = g_sys[g]
            if s not in ctx.keys.clocks:
                continue
            lo, hi, key = g_start[g] - a, g_end[g] - a, int(g_key[g])
            used.append(self._rows[a + lo : a + hi])
            ctx.x0[key] = 0.0  # eliminated before the smoother sees it (linear rows: any value)
            ctx.eliminate.append(key)
            ctx.linear.append(LinearRows([(ctx.keys.x, Jk[lo:hi]), (ctx.prev.x, -Jj[lo:hi]), (key, w[lo:hi, None])], rhs[lo:hi], 1.0))
            if tie and self._g_tie[g] and ctx.linked.get(s, False) and s in ctx.prev.clocks:
                ctx.linear.append(LinearRows([(key, _ONE), (ctx.keys.clocks[s], _MINUS_C), (ctx.prev.clocks[s], _PLUS_C)], _Z1, tie_sigma))
            n += hi - lo
        self.n_rows[k] += n
        if used:
            ctx.report(TdcpRows(self.name, np.concatenate(used), ctx.graph.size(), self.pairs.weight))


class TdcpRows(LinearRowDiagnostics):
    """The TDCP rows of an epoch: their robust weights are the IRLS weights frozen into their sigmas."""

    def __init__(self, source, rows, index, weight):
        super().__init__(source, "tdcp", rows, index)
        self._w = weight

    def weights(self, state, values) -> np.ndarray:
        return np.asarray(self._w[self.rows], dtype=float)


_ONE = np.ones((1, 1))
_MINUS_C = np.full((1, 1), -SPEED_OF_LIGHT_MPS)
_PLUS_C = np.full((1, 1), SPEED_OF_LIGHT_MPS)
_Z1 = np.zeros(1)
