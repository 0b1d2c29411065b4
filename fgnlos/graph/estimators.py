"""The three graph configurations: snapshot, fixed-lag window, whole-drive batch."""

from __future__ import annotations

import time
from dataclasses import dataclass

import gtsam
import numpy as np

from fgnlos.gnss.types import RangeTable, Solution

from .engine import FINAL_STATE, C, Builder, Output, Prepared, State, median_clocks, prepare, read_state
from .params import GraphParams, resolve_params
from .smoother import first_line as _first_line
from .smoother import LAG_TOLERANCE_S, batch, batch_marginals, fixed_lag, fixed_lag_steps, gnc_optimize


@dataclass
class GraphResult:
    """Solution plus per-row diagnostics of a graph run."""

    solution: Solution
    row_used: np.ndarray  # (n,) bool pseudorange row in the graph
    row_weight: np.ndarray  # (n,) robust weight of the pseudorange factor at the final estimate (1 Gaussian, NaN unused)
    doppler_weight: np.ndarray  # (n,) same for the Doppler factors
    vel_ecef_mps: np.ndarray  # (E,3) NaN where not estimated
    drift_sps: np.ndarray  # (E,)
    params: GraphParams
    tdcp: object = None  # fgnlos.gnss.cycle_slip.TdcpPairs of a '_tdcp' method (slip causes, weights)
    tdcp_rows: np.ndarray | None = None  # (E,) TDCP rows put into the graph per epoch
    sources: dict | None = None  # factor source name -> engine.SourceCounts (rows used, down-weighted, rejected, excluded by cause)


def lm_params(max_iterations: int = 50) -> gtsam.LevenbergMarquardtParams:
    """LM settings for graphs whose clock states are in seconds.

    The clock columns of the Jacobian are c = 3e8 times the position
    columns. GTSAM's default damping ``lambda*I`` therefore leaves the clock
    (curvature c^2/sigma^2 ~ 1e16) practically undamped and damps only the
    position: Gauss-Newton on the clock, in which the pseudorange is linear,
    and LM on the position. That is what we want, and it is what we keep.
    Diagonal damping (``lambda*diag(J^T J)``), the textbook remedy for badly
    scaled states, was worse here: it stopped on "improvements" of 5e-8 in a
    chi^2 of 190, below the float noise of the residuals (|s - r| ~ 2e7 m),
    0.5 mm away from the WLS fix; plain LM lands within 1e-5 m of it.
    """
    lm = gtsam.LevenbergMarquardtParams()
    lm.setMaxIterations(max_iterations)
    lm.setRelativeErrorTol(1e-12)
    lm.setAbsoluteErrorTol(1e-12)
    return lm


def _snapshot(prep: Prepared, p: GraphParams, out: Output, sources) -> None:
    """Each epoch alone: pseudorange factors only, LM from the fix (or the Earth's centre, as WLS)."""
    b = Builder(prep, p, sources)
    lm = lm_params(p.max_iterations)
    for k in range(prep.table.n_epochs):
        reason = prep.enough(k)
        if reason:
            out.fail(k, reason)
            continue
        x0 = prep.init_pos[k] if np.all(np.isfinite(prep.init_pos[k])) else np.zeros(3)
        ctx, _ = b.epoch(k, State(x0, {}))
        try:
            opt = gtsam.LevenbergMarquardtOptimizer(ctx.graph, ctx.values, lm)
            res = opt.optimize()
        except RuntimeError as e:  # indeterminant system (degenerate geometry)
            out.fail(k, f"graph solve failed: {_first_line(e)}")
            continue
        out.record(ctx, read_state(res, ctx.keys), res)
        if out.want_covariance:
            out.covariance(k, _marginal(lambda: gtsam.Marginals(ctx.graph, res), ctx.keys.x))


def _chain_start(prep: Prepared, p: GraphParams, k: int, sources) -> tuple[State | None, str]:
    """Initial state of a chain's first epoch: the fix, or the snapshot graph's solution."""
    reason = prep.enough(k)
    if reason:
        return None, reason
    x0 = prep.init_pos[k]
    if not np.all(np.isfinite(x0)):
        x0, reason = _snapshot_one(prep, k)
        if x0 is None:
            return None, reason
    return State(np.asarray(x0, float), median_clocks(prep, k, x0)), ""


def _snapshot_one(prep, k):
    """Position of epoch k from the snapshot graph (no Output: that is two arrays per table row), or (None, why)."""
    ctx, _ = Builder(prep, GraphParams(mode="snapshot"), ()).epoch(k, State(np.zeros(3), {}))
    try:
        res = gtsam.LevenbergMarquardtOptimizer(ctx.graph, ctx.values, lm_params()).optimize()
    except RuntimeError as e:
        return None, f"graph solve failed: {_first_line(e)}"
    pos = read_state(res, ctx.keys).pos
    return (pos, "") if np.all(np.isfinite(pos)) else (None, "no initial fix")


def _new_smoother(p: GraphParams):
    if p.smoother == "batch":
        return gtsam.BatchFixedLagSmoother(p.lag_s + LAG_TOLERANCE_S, lm_params(20))
    isam = gtsam.ISAM2Params()
    # Positions relinearise when they move 1 cm; a clock (in seconds) enters
    # the pseudorange linearly, so its own threshold never matters.
    isam.setRelinearizeThreshold(0.01)
    # Check for relinearisation every 10th update (GTSAM's default), not every
    # update: a pseudorange is linear to 1e-6 m over 10 m of position error
    # (second-order term dx^2/2R), so what relinearising changes is only the
    # robust weights, and on the simulated drives skip 10 vs 1 moved the RMS
    # by < 2 cm (benchmarks/bench_graph.py) at a third less iSAM2 time, and
    # on the real TST drive Huber/Cauchy got 0.3-0.5 m better. Redescending
    # kernels (weight -> 0) need their weights refreshed every update: Tukey
    # went from 8.4 to 19.0 m 2D RMSE on the real drive with skip 10.
    auto = 1 if p.redescending else 10
    isam.relinearizeSkip = p.relinearize_skip or auto
    isam.findUnusedFactorSlots = True  # the fixed-lag smoother removes factors: reuse their slots
    return gtsam.IncrementalFixedLagSmoother(p.lag_s + LAG_TOLERANCE_S, isam)


def _estimate_state(smoother, keys) -> State:
    """State of one epoch from the smoother, key by key.

    The same numbers as ``read_state(smoother.calculateEstimate(), keys)``
    (iSAM2's theta + delta of each key), without building the whole
    window's Values (about 40 us per epoch for a 10 s lag).
    """
    pos = smoother.calculateEstimatePoint3(keys.x)
    clocks = {s: smoother.calculateEstimateDouble(key) for s, key in keys.clocks.items()}
    vel = smoother.calculateEstimatePoint3(keys.v) if keys.v is not None else np.zeros(3)
    drift = float(smoother.calculateEstimateVector(keys.d)[0])
    return State(np.asarray(pos, dtype=float), clocks, np.asarray(vel, dtype=float), drift)


def _marginal(make, key):
    """Marginal covariance (3,3) of ``key`` from ``make()`` (a gtsam.Marginals or a smoother), NaN when GTSAM cannot.

    GTSAM linearises a robust factor with its m-estimator weight at the
    estimate (the whitened row times sqrt(w)), so the covariance of a robust
    graph is that of the factors' effective sigmas ``sigma/sqrt(w)``.
    """
    try:
        src = make()
        return np.asarray(src.marginalCovariance(key), dtype=float)
    except RuntimeError:  # indeterminant or not positive definite
        return np.full((3, 3), np.nan)


class _WindowMarginals:
    """Marginal covariances of the fixed-lag smoother's current state.

    iSAM2 (``IncrementalFixedLagSmoother``) answers per key from its Bayes
    tree; GTSAM's Python ``BatchFixedLagSmoother`` has no such call, so for
    it one ``gtsam.Marginals`` of its factors (the lag's factors plus the
    marginal factor of what left) at its estimate is built per update, on
    the first request.
    """

    def __init__(self, smoother):
        self.smoother = smoother
        self.native = hasattr(smoother, "marginalCovariance")
        self._marg = None

    def updated(self) -> None:
        self._marg = None

    def marginalCovariance(self, key):
        if self.native:
            return self.smoother.marginalCovariance(key)
        if self._marg is None:
            self._marg = gtsam.Marginals(self.smoother.getFactors(), self.smoother.calculateEstimate())
        return self._marg.marginalCovariance(key)


def _needs_values(ctx) -> bool:
    """True when Output.record must evaluate GTSAM factors of ``ctx`` (a gtsam.Values of the estimate)."""
    return bool(ctx.records) or any(g.needs_values for g in ctx.diagnostics)


class GnssStates:
    """State model of ``fgo_window*`` for :func:`fgnlos.graph.smoother.fixed_lag`: ECEF position, velocity, clocks, drift."""

    def __init__(self, prep: Prepared, p: GraphParams, sources):
        self.prep, self.p, self.sources = prep, p, sources
        self.b = Builder(prep, p, sources)
        self.lag_s, self.relin_iterations = p.lag_s, p.relin_iterations
        self._reported: dict = {}  # epoch -> (keys, final State) of the last three epochs reported

    def _with_left_states(self, values):
        """``values`` plus the final states of reported epochs that already left the window (a copy when any is added)."""
        out = values
        for keys, st in self._reported.values():
            if values.exists(keys.x):
                continue
            if out is values:
                out = gtsam.Values(values)
            out.insertPoint3(keys.x, st.pos)
            for s, key in keys.clocks.items():
                out.insert(key, c=float(st.clocks[s]))
            if keys.v is not None:
                out.insertPoint3(keys.v, st.vel)
            out.insert(keys.d, np.array([st.drift]))
        return out

    def interrupt(self, k, chain):
        if chain is None:
            return False, ""
        t, p = self.prep.t_s, self.p
        if t[k] - t[chain.k_last] > p.gap_s:
            return True, ""
        if len(self.prep.rows[k]) == 0 and t[k] - t[chain.k_last_meas] > p.max_bridge_s:
            return True, f"no usable satellites for more than {p.max_bridge_s:g} s"
        return False, ""

    def start(self, k):
        state0, reason = _chain_start(self.prep, self.p, k, self.sources)
        if state0 is None:
            return None, reason
        return self.b.epoch(k, state0)[0], ""

    def step(self, k, chain):
        dt = self.prep.t_s[k] - self.prep.t_s[chain.k_last]
        last = chain.last_ctx
        return self.b.epoch(k, chain.last_state.predict(dt), last.keys, dt, last.init_state, last.values)[0]

    def new_smoother(self):
        return _new_smoother(self.p)

    def initial(self, ctx) -> State:
        return ctx.init_state

    def batch_step(self, k, chain):
        """Epoch k of a whole-drive graph: initial values from the per-epoch fix; velocity and drift by differences."""
        prep, p = self.prep, self.p
        dt = prep.t_s[k] - prep.t_s[chain.k_last]
        last, last_state = chain.last_ctx, chain.last_state
        guess = last_state.predict(dt)
        fix = prep.init_pos[k]
        if np.all(np.isfinite(fix)) and len(prep.rows[k]):
            guess = State(fix.copy(), guess.clocks, (fix - last_state.pos) / dt, guess.drift)
            measured = median_clocks(prep, k, fix)
            common = [s for s in measured if s in last_state.clocks and abs(measured[s] - guess.clocks[s]) * C < p.clock_jump_m]
            if common:
                guess.drift = (measured[common[0]] - last_state.clocks[common[0]]) / dt
                guess.clocks = {s: b + (guess.drift - last_state.drift) * dt for s, b in guess.clocks.items()}
        return self.b.epoch(k, guess, last.keys, dt, last_state, last.values)[0]

    def optimize(self, graph, values, ctxs, offsets):
        """LM over the whole drive, or GNC (its inliers: every factor but the pseudoranges); (values, GNC weights or None)."""
        p = self.p
        if not p.gnc:
            return gtsam.LevenbergMarquardtOptimizer(graph, values, lm_params(100)).optimize(), None
        return gnc_optimize(graph, values, ctxs, offsets, p.gnc_loss, lm_params(100))

    def estimate(self, chain, ctx) -> State:
        return _estimate_state(chain.smoother, ctx.keys)

    def report(self, out: Output, chain, ctx) -> None:
        w = chain.factor_weights(ctx)
        if w is not None or _needs_values(ctx):
            values = self._with_left_states(chain.values())
            state = read_state(values, ctx.keys)
            out.record(ctx, state, values, w)
        else:
            state = _estimate_state(chain.smoother, ctx.keys)
            out.record(ctx, state, FINAL_STATE)
        # the final states of the last epochs reported: factors of a later epoch reach back to them
        # (Doppler and motion rows to k-1, the odometry turn row to k-2) after they left the window
        self._reported[ctx.k] = (ctx.keys, state)
        self._reported.pop(ctx.k - 3, None)
        # the covariance of the estimate being reported: this key's marginal in the smoother now
        if not out.want_covariance:
            return
        if chain.marginals is None:
            chain.marginals = _WindowMarginals(chain.smoother)
        out.covariance(ctx.k, _marginal(lambda: chain.marginals, ctx.keys.x))


def _window(prep: Prepared, p: GraphParams, out: Output, sources) -> None:
    """Fixed-lag smoother; each epoch reports the estimate it has when it leaves the window."""
    fixed_lag(GnssStates(prep, p, sources), out, prep.table.n_epochs, prep.t_s)


class WindowSteps:
    """``fgo_window*`` run only as far as asked: :meth:`need` runs the loop until epoch j is final.

    For a consumer that needs a few epochs' states, not the whole run (the
    INS alignment needs those near each chain start). ``pos``/``vel``
    [m, m/s, ECEF] and ``drift`` [s/s] hold, at every epoch :meth:`need`
    was called for, the numbers :func:`run_graph_detailed` gives (the same
    loop, paused); no covariances, DOPs or Solution are made.
    """

    def __init__(self, table: RangeTable, method: str, params=None, init: Solution | None = None):
        p = resolve_params(method, params)
        if p.mode != "window" or p.use_tdcp:
            raise ValueError(f"WindowSteps runs fgo_window[_<kernel>], not {p.method}")
        prep = prepare(table, p, init)
        self.n_epochs = E = table.n_epochs
        self.out = out = Output(prep, per_row=True, covariance=False)
        self.pos, self.vel, self.drift = out.pos, out.vel, out.drift
        self._steps = fixed_lag_steps(GnssStates(prep, p, []), out, E, prep.t_s)
        self._k, self._chain, self._done = -1, None, E == 0

    def _final(self, j: int) -> bool:
        if self._done:
            return True
        ch = self._chain
        return self._k >= j and (ch is None or not ch.window or ch.window[0].k > j)

    def need(self, j: int) -> None:
        """Run until epoch j is reported or failed."""
        while not self._final(j):
            try:
                self._k, self._chain = next(self._steps)
            except StopIteration:
                self._done = True

    def solved(self, j: int) -> bool:
        self.need(j)
        return bool(np.all(np.isfinite(self.pos[j])))

    def status(self, j: int) -> str:
        """Why epoch j is unsolved ('' when solved), as the Solution's status."""
        self.need(j)
        return self.out.status[j] or ("" if self.solved(j) else "unsolved")


def _batch(prep: Prepared, p: GraphParams, out: Output, sources) -> None:
    """Whole drive in one graph (:func:`fgnlos.graph.smoother.batch`): LM, or GncLMOptimizer (pseudoranges Gaussian inside GNC)."""
    batch(GnssStates(prep, p, sources), out, prep.table.n_epochs, prep.t_s)


_batch_marginals = batch_marginals


_RUNNERS = {"snapshot": _snapshot, "window": _window, "batch": _batch}


def run_graph_detailed(
    table: RangeTable, method: str, params: dict | GraphParams | None = None, init: Solution | None = None, extra_sources=(),
    per_row: bool = True, covariance: bool = True,
) -> GraphResult:
    """Like :func:`run_graph`, also returning per-row weights and the velocity/drift states.

    ``extra_sources`` are :class:`fgnlos.graph.sources.FactorSource` objects
    run before the built-in ones at every epoch. ``per_row=False`` leaves
    ``row_weight``/``doppler_weight`` None (:func:`run_graph` does not need
    them: 16 bytes per table row less). ``covariance=False`` skips the
    per-epoch marginal covariances (a pre-pass that only needs the states).
    """
    p = resolve_params(method, params)
    t0 = time.perf_counter()
    prep = prepare(table, p, init)
    out = Output(prep, per_row, covariance)
    # config-enabled sources (graph.factors) first, one new instance per run, then the caller's
    sources = [spec.make() for spec in p.factors] + list(extra_sources)
    tdcp = None
    if p.use_tdcp:
        from fgnlos.factors.tdcp import TdcpSource

        ref = prep.init_pos
        if not np.all(np.isfinite(ref)):
            # the slip tests linearise at per-epoch fixes: take the snapshot graph's where none was given
            snap = run_graph_detailed(table, "fgo_snapshot", GraphParams(mode="snapshot"), init, per_row=False).solution.pos_ecef_m
            ref = np.where(np.isfinite(ref), ref, snap)
        tdcp = TdcpSource(table, p, ref_pos_ecef_m=ref)
        sources.append(tdcp)
    _RUNNERS[p.mode](prep, p, out, sources)
    sol = out.solution(p.method, time.perf_counter() - t0, p.max_gdop if p.mode == "snapshot" else None)
    return GraphResult(sol, out.row_used, out.row_weight, out.doppler_weight, out.vel, out.drift, p,
                       tdcp.pairs if tdcp else None, tdcp.n_rows if tdcp else None, out.sources)


def run_graph(table: RangeTable, method: str, params: dict | None = None, init: Solution | None = None) -> Solution:
    """Run the graph estimator ``method`` (see :func:`fgnlos.graph.params.parse_method`).

    Parameters
    ----------
    table : the estimator input (pseudoranges corrected, sigma_m, usable).
    method : ``fgo_snapshot``, ``fgo_window[_tdcp][_<kernel>]``, ``fgo_batch[_tdcp][_<kernel>|_gnc]``.
    params : overrides of :class:`GraphParams` fields (the YAML ``graph:``
        section); an unknown key or value raises ConfigError naming it.
    init : per-epoch fixes (e.g. ``wls``) used as initial values; default
        ``table.ref_pos_ecef_m``, else the snapshot graph's own solution.

    Returns a :class:`Solution`: positions, clocks c*dt [m] per constellation,
    n_used, n_downweighted (robust weight < 0.5 at the final estimate),
    HDOP/PDOP of the used rows, and a status string for unsolved epochs.
    """
    return run_graph_detailed(table, method, params, init, per_row=False).solution
