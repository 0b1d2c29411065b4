"""Time-differenced carrier-phase (TDCP) factors between consecutive epochs (issue 10).

Measurement (eq. 1 of :mod:`fgnlos.gnss.cycle_slip`): the corrected TDCP
``y`` of a satellite constrains ``rho_k(x_k) - rho_{k-1}(x_{k-1}) + delta_s``,
with ``delta_s`` the receiver clock change of constellation ``s`` [m] over
the pair.

Formulation, and why: one TDCP row touches four states (x_{k-1}, x_k,
b_{k-1}, b_k), but GTSAM's Python wrapper builds JacobianFactors of at most
three keys. So each pair gets one extra 1-vector state per constellation,
``delta_s`` [m] (key :func:`tdcp_clock_key`), and the rows

* ``J_k x_k - J_{k-1} x_{k-1} + delta_s = y - (rho_k - J_k x0_k) + (rho_{k-1} - J_{k-1} x0_{k-1})``
  (J = d rho / d x with the Sagnac term, linearised at the engine's initial
  values) with sigma ``tdcp_sigma_m / sin(elev)`` (divided by the square root
  of the robust weight), and
* the tie ``delta_s = c (b_k - b_{k-1})`` with sigma ``tdcp_clock_tie_sigma_m``,
  when the engine keeps the clock linked and the phase and code clock
  changes agree (a receiver clock step seen by code but not by phase leaves
  ``delta_s`` free),

all whitened into the epoch's single native linear factor, as the Doppler
rows (:func:`fgnlos.graph.sources.linear_factor`). Linear is exact enough:
the range's second-order term is ``|x - x0|^2 / (2 rho)`` = 2e-5 m for a 30 m
linearisation error. No Python CustomFactor: its 0.1-0.5 ms per factor
(docs/facts.md) would be 10 TDCP rows x 0.3 ms = 3 ms per epoch, three
times the whole budget of 1,000 epochs/s.

Robust kernels: a linear factor carries no m-estimator, so the kernel is
applied by iteratively reweighted least squares on each epoch pair's TDCP
system (:func:`fgnlos.gnss.cycle_slip.detect_slips`) and the weights are
frozen into the sigmas. The pair's TDCP rows determine the position change
to cm by themselves, far more tightly than the pseudoranges and motion
model of the graph could move them, so the weights the graph would find are
the same (checked on the simulated drives).
"""

from __future__ import annotations

import gtsam
import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.cycle_slip import SlipParams, TdcpPairs, detect_slips, range_jacobian
from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.types import RangeTable

from .params import GraphParams
from .sources import EpochContext, LinearRows

_SYSTEMS = "GCERJISL"  # index of a constellation in tdcp_clock_key


def tdcp_clock_key(system: str, k: int) -> int:
    """Key of the TDCP clock change ``delta_s`` [m] of pair (k-1, k): symbol 't', index 8k + system."""
    return gtsam.symbol("t", 8 * int(k) + _SYSTEMS.index(system))


def slip_params(p: GraphParams) -> SlipParams:
    """The cycle-slip settings of a graph configuration (``tdcp_*`` fields)."""
    kernel = p.kernel if p.tdcp_kernel == "auto" else p.tdcp_kernel
    thr = p.threshold(kernel) if kernel != "none" else None
    return SlipParams(
        sigma_m=p.tdcp_sigma_m, max_dt_s=p.tdcp_max_dt_s, doppler_tol_cyc=p.tdcp_doppler_tol_cyc,
        reject_sigma=p.tdcp_reject_sigma, use_half_cycle=p.tdcp_use_half_cycle, nlos=p.tdcp_nlos,
        kernel=kernel, kernel_threshold=thr, clock_jump_m=p.clock_jump_m,
        doppler_test=p.tdcp_slip_tests, residual_test=p.tdcp_slip_tests,
    )


class TdcpSource:
    """FactorSource of the TDCP rows of pair (k-1, k) (see the module docstring)."""

    name = "tdcp"

    def __init__(self, table: RangeTable, params: GraphParams, pairs: TdcpPairs | None = None, ref_pos_ecef_m: np.ndarray | None = None):
        self.p = params
        self.pairs = pairs if pairs is not None else detect_slips(table, slip_params(params), ref_pos_ecef_m)
        rows = np.nonzero(self.pairs.valid)[0]
        rows = rows[np.argsort(table.epoch_idx[rows], kind="stable")]
        bounds = np.searchsorted(table.epoch_idx[rows], np.arange(table.n_epochs + 1))
        self._rows = [rows[bounds[e] : bounds[e + 1]] for e in range(table.n_epochs)]
        self.n_rows = np.zeros(table.n_epochs, dtype=int)  # TDCP rows put into the graph per epoch

    def add(self, ctx: EpochContext) -> None:
        if ctx.prev is None or ctx.prev.k != ctx.k - 1 or ctx.prev_state is None:
            return
        rows = self._rows[ctx.k]
        if len(rows) == 0:
            return
        t, pr, c = ctx.table, self.pairs, SPEED_OF_LIGHT_MPS
        prev_rows = pr.prev_row[rows]
        x0k = ctx.lin_pos_ecef_m
        x0j = np.asarray(ctx.prev_state.pos, dtype=float)
        rng_k, los_k = geometric_range(t.sat_pos_ecef_m[rows], x0k)
        rng_j, los_j = geometric_range(t.sat_pos_ecef_m[prev_rows], x0j)
        Jk = range_jacobian(t.sat_pos_ecef_m[rows], los_k)
        Jj = range_jacobian(t.sat_pos_ecef_m[prev_rows], los_j)
        rhs = pr.y_m[rows] - (rng_k - Jk @ x0k) + (rng_j - Jj @ x0j)
        w = 1.0 / pr.sigma_m[rows]
        sys = t.system[rows]
        one = np.ones((1, 1))
        for s in sorted(set(sys.tolist())):
            m = sys == s
            if m.sum() < 2 or s not in ctx.keys.clocks:
                continue
            key = tdcp_clock_key(s, ctx.k)
            d0 = float(np.mean(pr.y_m[rows[m]] - (rng_k[m] - rng_j[m])))  # any value: the rows are linear
            ctx.values.insert(key, np.array([d0]))
            ctx.x0[key] = d0
            ctx.stamps[key] = ctx.t_s
            wm = w[m][:, None]
            # pre-whitened rows (sigma 1): each row has its own elevation sigma
            ctx.linear.append(LinearRows([(ctx.keys.x, Jk[m] * wm), (ctx.prev.x, -Jj[m] * wm), (key, wm)], rhs[m] * w[m], 1.0))
            if (
                self.p.tdcp_clock_tie
                and ctx.linked.get(s, False)
                and s in ctx.prev.clocks
                and pr.clock_consistent(s, ctx.k, self.p.clock_jump_m)
            ):
                ctx.linear.append(LinearRows([(key, one), (ctx.keys.clocks[s], -c * one), (ctx.prev.clocks[s], c * one)], np.zeros(1), self.p.tdcp_clock_tie_sigma_m))
            self.n_rows[ctx.k] += int(m.sum())
