"""The one fixed-lag smoother loop and the one whole-drive batch, parameterised by a state model.

The loop owns what every windowed estimator does: chains of epochs tied by
between-epoch factors, one smoother per chain, one ``update`` per epoch,
reporting each epoch with the estimate (and marginal covariance) it has
when it leaves the ``lag_s`` window, and losing only the un-reported epochs
of a chain when GTSAM fails. A *state model* says what the states are and
how an epoch's graph is built:

* :class:`fgnlos.graph.estimators.GnssStates`: ECEF position, velocity,
  clock bias per constellation and drift (``fgo_window*``);
* :class:`fgnlos.ins.estimator.InsStates`: Pose3/velocity/IMU bias and the
  clocks (``fgo_window_ins*``).

State model protocol (duck-typed):

* ``lag_s``, ``relin_iterations``: smoother settings;
* ``interrupt(k, chain) -> (end, reason)``: before epoch k; ``end`` closes
  the running chain (its epochs reported), ``reason`` (non-empty) fails
  epoch k and skips it;
* ``start(k) -> (ctx, reason)``: the first epoch of a chain (ctx None: fail
  k with ``reason``); ``step(k, chain) -> ctx``: a later epoch, from
  ``chain.last_ctx`` and ``chain.last_state``;
* ``new_smoother()`` (a GTSAM fixed-lag smoother of lag ``lag_s + LAG_TOLERANCE_S``); ``estimate(chain, ctx)``: the newest epoch's state
  after the update (what the next prediction starts from);
* ``report(out, chain, ctx)``: store an epoch that leaves the window (or the
  chain ends) into the estimator's Output.

A ctx has ``k``, ``t_s`` (seconds since the first epoch), ``rows``,
``graph``, ``values`` and ``stamps``.

:func:`batch` (``fgo_batch*``, ``fgo_batch_ins*``) needs three more:
``batch_step(k, chain) -> ctx`` (a later epoch with initial values for a
whole-drive graph), ``initial(ctx)`` (the state the next epoch predicts
from) and ``optimize(graph, values, ctxs, offsets) -> (values, weights)``.
"""

from __future__ import annotations

from collections import deque

import numpy as np

# Slack of the window boundary [s]. Receivers put epochs on whole seconds (or
# a few ms off them, as the TST drive's x.997 s); a time read or steered with
# 1e-7 s of jitter must not move an epoch exactly one lag older than the next
# in or out of the window (the window would change by one epoch). The
# smoother is given the same slack (``lag_s + LAG_TOLERANCE_S``), so GTSAM
# drops exactly the keys the loop has reported. Far below any epoch interval
# (50 ms at 20 Hz).
LAG_TOLERANCE_S = 1e-3


def first_line(e: Exception) -> str:
    """First non-empty line of a GTSAM exception (its messages start with a newline), at most 80 characters."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    return (lines[0] if lines else type(e).__name__)[:80]


class Chain:
    """A run of epochs tied by between-factors in one smoother (ends at a gap, an outage or a failure)."""

    def __init__(self, smoother, k: int):
        self.smoother = smoother
        self.window: deque = deque()  # contexts still in the smoother, oldest first
        self.last_ctx = None
        self.last_state = None
        self.k_last = k  # last epoch put into the smoother
        self.k_last_meas = k  # last epoch with measurements
        self._values = None
        self.marginals = None  # set by the state model (its covariance source), reset per update
        self.weights: dict | None = None  # batch with GNC: epoch -> its factors' weights

    def factor_weights(self, ctx):
        """GNC's weights of ``ctx``'s factors (in its graph's order), None without GNC."""
        return None if self.weights is None else self.weights[ctx.k]

    def updated(self) -> None:
        self._values = None
        if self.marginals is not None and hasattr(self.marginals, "updated"):
            self.marginals.updated()

    def values(self):
        """``smoother.calculateEstimate()`` of the current update (computed once, on request)."""
        if self._values is None:
            self._values = self.smoother.calculateEstimate()
        return self._values


def fixed_lag(model, out, n_epochs: int, t_s: np.ndarray) -> None:
    """Run ``model`` over epochs 0..n_epochs-1 (times ``t_s`` [s]) into ``out`` (see the module docstring)."""
    for _ in fixed_lag_steps(model, out, n_epochs, t_s):
        pass


def fixed_lag_steps(model, out, n_epochs: int, t_s: np.ndarray):
    """:func:`fixed_lag` one epoch at a time: yields ``(k, chain)`` after epoch k (``chain`` None when none runs).

    An epoch j <= k is final in ``out`` (reported or failed) unless it is
    still in ``chain.window``; after the last yield every epoch is.
    """
    chain: Chain | None = None

    def flush():
        while chain is not None and chain.window:
            model.report(out, chain, chain.window.popleft())

    for k in range(n_epochs):
        end, reason = model.interrupt(k, chain)
        if end:
            flush()
            chain = None
        if reason:
            out.fail(k, reason)
            yield k, chain
            continue
        if chain is None:
            ctx, reason = model.start(k)
            if ctx is None:
                out.fail(k, reason)
                yield k, chain
                continue
            chain = Chain(model.new_smoother(), k)
        else:
            ctx = model.step(k, chain)
        sm = chain.smoother
        try:
            sm.update(ctx.graph, ctx.values, ctx.stamps)
            for _ in range(model.relin_iterations):
                sm.update()
            chain.updated()
            state = model.estimate(chain, ctx)
        except RuntimeError as e:
            # The smoother is unusable: lose the un-reported epochs of this chain, restart.
            msg = f"graph solve failed: {first_line(e)}"
            for c in list(chain.window) + [ctx]:
                out.fail(c.k, msg)
            chain = None
            yield k, chain
            continue
        chain.window.append(ctx)
        chain.last_ctx, chain.last_state, chain.k_last = ctx, state, k
        if len(ctx.rows):
            chain.k_last_meas = k
        # Report the epochs the next update will marginalise, with the value
        # they have now (GTSAM drops keys with stamp < newest - its lag, model.lag_s + LAG_TOLERANCE_S).
        t_next = t_s[k + 1] if k + 1 < n_epochs else np.inf
        while chain.window and chain.window[0].t_s < t_next - model.lag_s - LAG_TOLERANCE_S:
            model.report(out, chain, chain.window.popleft())
        if k + 1 < n_epochs:
            yield k, chain
    flush()
    if n_epochs:
        yield n_epochs - 1, None

class Solved:
    """A solved whole-drive graph behind the smoother calls a state model's ``report`` makes.

    ``calculateEstimate*`` read the optimiser's Values; ``marginalCovariance``
    comes from one ``gtsam.Marginals`` of the whole graph, built on the
    first request (:func:`batch_marginals`).
    """

    def __init__(self, graph, values, weights=None):
        self.graph, self.values, self.weights = graph, values, weights
        self._marg = None

    def calculateEstimate(self):
        return self.values

    def calculateEstimatePoint3(self, key):
        return self.values.atPoint3(key)

    def calculateEstimatePose3(self, key):
        return self.values.atPose3(key)

    def calculateEstimateDouble(self, key):
        return self.values.atDouble(key)

    def calculateEstimateVector(self, key):
        return self.values.atVector(key)

    def calculateEstimateConstantBias(self, key):
        return self.values.atConstantBias(key)

    def marginalCovariance(self, key):
        if self._marg is None:
            self._marg = batch_marginals(self.graph, self.values, self.weights) or False
        if self._marg is False:
            raise RuntimeError("the whole-drive graph cannot be factored for marginals")
        return self._marg.marginalCovariance(key)


def batch_marginals(graph, res, weights=None):
    """gtsam.Marginals of the whole-drive graph at ``res``; None when GTSAM cannot factor it.

    With GNC ``weights`` (one per factor, the pseudorange ones in [0, 1])
    the marginals are those of the graph GNC converged to: each factor's
    linearisation scaled by sqrt(w), a weight-0 factor left out (GNC's own
    weighted graph; its factors are Gaussian inside GNC).
    """
    import gtsam

    try:
        if weights is None:
            return gtsam.Marginals(graph, res)
        lin = graph.linearize(res)
        dims = res.dims()
        gfg = gtsam.GaussianFactorGraph()
        for i in range(lin.size()):
            w = float(weights[i])
            f = lin.at(i)
            if w >= 1.0:
                gfg.push_back(f)
            elif w > 0.0:  # a pseudorange factor (two keys: the JacobianFactor wrapper takes at most three)
                A, b = f.jacobian()
                sw = np.sqrt(w)
                args, c0 = [], 0
                for key in f.keys():
                    args += [key, sw * A[:, c0 : c0 + dims[key]]]
                    c0 += dims[key]
                gfg.add(gtsam.JacobianFactor(*args, sw * b, gtsam.noiseModel.Unit.Create(len(b))))
        return gtsam.Marginals(gfg, res)
    except RuntimeError:
        return None


def gnc_optimize(graph, values, ctxs, offsets, loss: str, lm_params, robust=(), from_least_squares: bool = False):
    """GTSAM's ``GncLMOptimizer`` over a whole-drive graph; (values, one GNC weight per factor).

    The robust-capable factors are the rows the sources reported as kind
    ``pseudorange`` (their diagnostics' ``index``, and legacy ``ctx.records``,
    offset by their epoch's first factor in ``graph``) and the factor
    indices ``robust`` (in ``graph``); every other factor (motion, clock and
    IMU models, the stacked linear factors) is a known inlier, which GNC
    keeps at weight 1. ``loss``: 'gm' (Geman-McClure) or 'tls'. Inlier
    threshold: the chi-square 99% point of the factor's dimension (about
    2.58 sigma for a 1-D residual).

    ``from_least_squares``: start GNC from the LM solution of the whole
    graph. GNC's first surrogate is that least-squares problem, but GTSAM
    sets its initial scale from the largest residual at the given values:
    from dead-reckoned initial values (the INS batch, initial cost 2e9 on a
    30 s drive) the scale is so large that GNC's relative-cost test stops it
    while every weight is still 1 (measured: min weight 0.99998, the
    least-squares answer).
    """
    import gtsam

    gp = gtsam.GncLMParams(lm_params)
    gp.setAllowNonNoiseModelFactors(True)  # the LinearContainerFactor motion/clock models
    gp.setLossType(gtsam.GncLossType.GM if loss == "gm" else gtsam.GncLossType.TLS)
    meas = set(robust)
    for ctx, off in zip(ctxs, offsets):
        meas.update(off + r.index for r in ctx.records if r.kind == "pseudorange")
        for g in ctx.diagnostics:
            if g.kind == "pseudorange":
                meas.update((off + g.index).tolist())
    gp.setKnownInliers([i for i in range(graph.size()) if i not in meas])
    if from_least_squares:
        values = gtsam.LevenbergMarquardtOptimizer(graph, values, lm_params).optimize()
    gnc = gtsam.GncLMOptimizer(graph, values, gp)
    gnc.setInlierCostThresholdsAtProbability(0.99)
    res = gnc.optimize()
    return res, np.asarray(gnc.getWeights())


def batch(model, out, n_epochs: int, t_s: np.ndarray) -> None:
    """Run ``model`` over epochs 0..n_epochs-1 as one whole-drive graph into ``out``.

    The same chains, interrupts and per-epoch graphs as :func:`fixed_lag`
    (``interrupt``, ``start``), but a later epoch's initial values come from
    ``model.batch_step(k, chain)`` (there is no smoother estimate to predict
    from: ``chain.last_state`` is the previous epoch's initial state,
    ``model.initial(ctx)``). All epochs' factors go into one graph, solved
    once by ``model.optimize(graph, values, ctxs, offsets) -> (values,
    weights)`` (``weights``: one per factor, or None); each epoch is then
    reported with ``model.report`` through a chain whose ``smoother`` is the
    solved graph (:class:`Solved`). A GTSAM failure fails every epoch.
    """
    import gtsam

    chain: Chain | None = None
    chains: list[Chain] = []
    for k in range(n_epochs):
        end, reason = model.interrupt(k, chain)
        if end:
            chain = None
        if reason:
            out.fail(k, reason)
            continue
        if chain is None:
            ctx, reason = model.start(k)
            if ctx is None:
                out.fail(k, reason)
                continue
            chain = Chain(None, k)
            chains.append(chain)
        else:
            ctx = model.batch_step(k, chain)
        chain.window.append(ctx)
        chain.last_ctx, chain.last_state, chain.k_last = ctx, model.initial(ctx), k
        if len(ctx.rows):
            chain.k_last_meas = k
    ctxs = [c for ch in chains for c in ch.window]
    if not ctxs:
        return
    graph, values, offsets = gtsam.NonlinearFactorGraph(), gtsam.Values(), []
    for ctx in ctxs:
        offsets.append(graph.size())
        graph.push_back(ctx.graph)
        values.insert(ctx.values)
    try:
        res, weights = model.optimize(graph, values, ctxs, offsets)
    except RuntimeError as e:
        msg = f"graph solve failed: {first_line(e)}"
        for ctx in ctxs:
            out.fail(ctx.k, msg)
        return
    solved = Solved(graph, res, weights)
    off = iter(offsets)
    for ch in chains:
        ch.smoother = solved
        if weights is not None:
            ch.weights = {}
            for ctx in ch.window:
                o = next(off)
                ch.weights[ctx.k] = weights[o : o + ctx.graph.size()]
        for ctx in ch.window:
            model.report(out, ch, ctx)


# Widest band :func:`window_marginal` factors itself. Above 64 sub-diagonals
# OpenBLAS's dpbtrf switches to its blocked, multi-threaded code, which
# stalled 25-110 ms per call on the shared 2-core machine (64: 0.1 ms).
_MAX_BAND = 64

# Per (n, band): True where the last ``band`` rows of the (n, band + 1) band read by window_marginal lie outside
# the matrix (row j, sub-diagonal r: j + r >= n), where the strided read ran past its last row
_BAND_MASK: dict = {}
_TRIL: dict = {}


def _band_mask(n: int, band: int) -> np.ndarray:
    m = _BAND_MASK.get((n, band))
    if m is None:
        j = np.arange(n - band, n)[:, None]
        m = _BAND_MASK[(n, band)] = j + np.arange(band + 1)[None, :] >= n
    return m


def _tril(n: int, dim: int):
    """(columns, sub-diagonals) of the last (dim, dim) lower triangle of an (n, n) matrix in LAPACK's lower band storage, and (rows, columns) in the block."""
    t = _TRIL.get((n, dim))
    if t is None:
        i, j = np.tril_indices(dim)
        t = _TRIL[(n, dim)] = (n - dim + j, i - j, i, j)
    return t


def window_marginal(smoother, key, dim: int) -> np.ndarray:
    """(dim, dim) marginal covariance of ``key`` in a GTSAM fixed-lag smoother: ``smoother.marginalCovariance(key)``, computed banded.

    The same linear system as iSAM2's (every factor of the window linearised
    at iSAM2's linearisation point, which is what its Bayes tree factors),
    eliminated newest state first and ``key`` last, by one banded Cholesky
    (LAPACK dpbtrf) of the information matrix. For the oldest
    epoch of a window that is a chain in time (what the fixed-lag loop
    reports after each update) the band is about two epochs' states wide.
    Why not GTSAM's own query: on the first query after each update iSAM2
    rebuilds the cached separator marginals of every clique from the root
    down to the oldest epoch (19 small eliminations in a 10 s INS window,
    0.84 ms); this takes about 0.5 ms (benchmarks/bench_ins.py's drive),
    mostly GTSAM's linearisation and its dense (augmented) Hessian. It
    agrees with GTSAM's to rounding (tests/ins/test_ins_covariance.py).

    The band is read from the Hessian itself: its lower band up to
    ``_MAX_BAND`` sub-diagonals holds every non-zero of the lower triangle
    (counted), and its last non-zero sub-diagonal is the band LAPACK gets.
    GTSAM's query answers instead when a non-zero lies outside
    ``_MAX_BAND`` (``key`` is not the oldest state, as for the epochs a
    chain reports together at its end, or states linked across the
    window). Raises RuntimeError, as GTSAM, when the information is not
    positive definite.
    """
    import gtsam
    from numpy.lib.stride_tricks import as_strided
    from scipy.linalg.lapack import dpbtrf, dtrtri

    isam = smoother.getISAM2()
    lin = isam.getFactorsUnsafe().linearize(isam.getLinearizationPoint())
    # newest first (a stable sort: one epoch's keys in key order, as the smoother's map holds them), ``key`` last
    stamps = smoother.timestamps()
    order = sorted(stamps, key=stamps.__getitem__, reverse=True)
    order.remove(key)
    order.append(key)
    # [[H, g], [g^T, f]]: one dense matrix fewer than hessian(), which copies H out of it
    A = lin.augmentedHessian(gtsam.Ordering(order))
    n = A.shape[0] - 1
    if n < dim:
        return np.asarray(smoother.marginalCovariance(key), dtype=float)
    if not (A.flags.f_contiguous or A.flags.c_contiguous):
        A = np.asfortranarray(A)
    # H's lower band by columns, read as rows: element (j, r) is H[j + r, j] = H[j, j + r], at j (n + 2) + r in
    # the (n + 1)^2 buffer of the symmetric A whatever its order (in bounds for band <= n + 2). The last band rows
    # run past H's last row (into A's last row or the next column) and are masked.
    band = min(_MAX_BAND, n - 1)
    g = np.array(as_strided(A, shape=(n, band + 1), strides=((n + 2) * A.itemsize, A.itemsize)))
    np.copyto(g[n - band :], 0.0, where=_band_mask(n, band))
    nz = g != 0.0
    n_in = int(np.count_nonzero(nz))
    n_diag = int(np.count_nonzero(nz[:, 0]))
    # every non-zero of H inside the band (H is exactly symmetric: GTSAM fills it from one triangle)
    n_all = int(np.count_nonzero(A != 0.0)) - int(np.count_nonzero(A[n] != 0.0)) - int(np.count_nonzero(A[:n, n] != 0.0))
    if n_all != 2 * n_in - n_diag:
        return np.asarray(smoother.marginalCovariance(key), dtype=float)
    b = int(np.flatnonzero(nz.any(axis=0))[-1])
    # Unscaled: Cholesky's rounding is invariant to the diagonal scaling (seconds vs metres) of the states.
    # (b + 1, n) in Fortran order, LAPACK's lower band storage, factored in place
    L, info = dpbtrf(np.ascontiguousarray(g[:, : b + 1]).T, lower=1, overwrite_ab=1)
    if info != 0:
        raise RuntimeError("the window's information matrix is not positive definite")
    # the last dim x dim block of the Cholesky factor (key eliminated last): P = (L_x L_x^T)^-1
    c, r, i, j = _tril(n, dim)
    Lx = np.zeros((dim, dim))
    Lx[i, j] = L[r, c]
    Li, info = dtrtri(Lx, lower=1)
    return Li.T @ Li
