"""What every factor source shares: the source protocol, stacked linear rows, and per-row diagnostics.

A *factor source* has a ``name`` and an ``add(ctx)`` method. Per epoch an
estimator (:mod:`fgnlos.graph` for position/velocity/clock states,
:mod:`fgnlos.ins` for NavState/bias states) builds a context holding the
epoch's state keys, the keys of the previous epoch of the chain, the
linearisation point and the table rows, and calls its sources. A source

* appends native GTSAM factors to ``ctx.graph`` (initial values of states of
  its own to ``ctx.values``, smoother timestamps to ``ctx.stamps``), or
  linear rows to ``ctx.linear`` (:class:`LinearRows`; the estimator stacks
  all of an epoch's rows into ONE native factor, :func:`linear_factor`),
* marks the table rows it consumed in ``ctx.claimed`` (a later source skips
  them) and counts pseudorange-type measurements in ``ctx.n_used``,
* reports its rows through ``ctx.report(...)``: one :class:`RowDiagnostics`
  per group of rows, which gives the robust weight of each row at the final
  estimate. The estimator's output only calls that interface
  (``kind``, ``rows``, ``index``, ``needs_values``, ``weights``); it knows
  nothing of a particular source.

The error model of a factor comes from :mod:`fgnlos.error_models`
(any model for any factor). No GTSAM import at module level.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np


class FactorSource(Protocol):
    """Adds one kind of factors to an epoch; see the module docstring."""

    name: str

    def add(self, ctx) -> None: ...


@dataclass
class LinearRows:
    """Rows of a linear model ``sum_i A_i x_i = rhs`` with per-row sigma (not yet whitened).

    ``blocks``: (key, A_i) pairs, at most three (the largest JacobianFactor
    GTSAM's Python wrapper builds); A_i is (m, dim x_i).
    """

    blocks: list
    rhs: np.ndarray  # (m,)
    sigma: float  # same for every row


@dataclass
class FactorRecord:
    """A measurement factor of one table row (for robust-weight diagnostics), kept in ``ctx.records``."""

    row: int
    factor: object
    sigma: float
    estimator: object  # gtsam mEstimator or None (Gaussian)
    kind: str = "pseudorange"
    index: int = -1  # position of the factor in its epoch's graph


class RowDiagnostics(Protocol):
    """One group of table rows a source put into an epoch, and how to weigh them at the final estimate.

    ``kind``: 'pseudorange' (counted in the used rows), 'doppler' (reported
    as Doppler weights) or any other measurement kind (reported as row
    weights, not as used pseudoranges). ``index``: position of each row's
    factor in the epoch's graph (where GNC reports its weights).
    ``needs_values``: ``weights`` evaluates GTSAM factors, so it needs a
    ``gtsam.Values`` of the estimate (else it works from the state alone).
    """

    source: str
    kind: str
    rows: np.ndarray
    index: np.ndarray
    needs_values: bool

    def weights(self, state, values) -> np.ndarray: ...


class FactorRows:
    """Rows with one native GTSAM factor each: weight = m-estimator weight of the whitened residual at ``values``."""

    def __init__(self, source: str, kind: str, rows, factors, sigma_m, estimator, index):
        self.source, self.kind = source, kind
        self.rows = np.asarray(rows, dtype=int)
        self.factors, self.sigma_m, self.estimator = factors, np.asarray(sigma_m, dtype=float), estimator
        self.index = np.asarray(index, dtype=int)
        self.needs_values = estimator is not None

    def weights(self, state, values) -> np.ndarray:
        if self.estimator is None:
            return np.ones(len(self.rows))
        if values is None:
            return np.full(len(self.rows), np.nan)
        r = np.array([float(f.unwhitenedError(values)[0]) for f in self.factors]) / self.sigma_m
        return np.array([float(self.estimator.weight(x)) for x in r])

    @classmethod
    def of_records(cls, records: list, source: str = "records") -> list:
        """Groups of legacy :class:`FactorRecord` lists (one group per record: each has its own kind/estimator)."""
        return [cls(source, r.kind, [r.row], [r.factor], [r.sigma], r.estimator, [r.index]) for r in records]


class LinearRowDiagnostics:
    """Rows in the epoch's stacked linear (Gaussian) factor: weight 1.

    ``table_rows=False``: ``rows`` only count rows that are not table rows
    (odometry, a height constraint); no per-row weight is stored for them.
    """

    needs_values = False

    def __init__(self, source: str, kind: str, rows, index: int, table_rows: bool = True):
        self.source, self.kind, self.table_rows = source, kind, table_rows
        self.rows = np.asarray(rows, dtype=int)
        self.index = np.full(len(self.rows), int(index))

    def weights(self, state, values) -> np.ndarray:
        return np.ones(len(self.rows))


_NO_ROWS = np.zeros(0, dtype=int)


class ExcludedRows:
    """Rows a source left out of the epoch, ``counts``: cause -> rows; counted per source, never weighed.

    Reported through ``ctx.report`` like the used rows (``kind`` 'excluded').
    """

    kind = "excluded"
    needs_values = False
    table_rows = False
    rows = index = _NO_ROWS

    def __init__(self, source: str, counts: dict):
        self.source, self.counts = source, counts

    def weights(self, state, values) -> np.ndarray:
        return np.zeros(0)


def report_excluded(ctx, source: str, causes: dict) -> None:
    """Report ``cause -> count`` of rows ``source`` left out (zero counts are dropped)."""
    counts = {c: int(n) for c, n in causes.items() if n}
    if counts:
        ctx.report(ExcludedRows(source, counts))


class RobustRows:
    """Linear rows turned into robust native factors (:func:`rows_factor`).

    Counted per scalar row, as the Gaussian rows are; the rows of one factor
    share its weight, the model's weight of its whitened residual norm.
    """

    needs_values = True
    table_rows = False

    def __init__(self, source: str, kind: str, factors, sigmas, model, index, dims=None):
        self.source, self.kind, self.factors, self.model = source, kind, factors, model
        self.sigmas = np.asarray(sigmas, dtype=float)
        self.dims = np.ones(len(factors), dtype=int) if dims is None else np.asarray(dims, dtype=int)
        self.rows = np.arange(int(self.dims.sum()))
        self.index = np.repeat(np.asarray(index, dtype=int), self.dims)

    def weights(self, state, values) -> np.ndarray:
        if values is None:
            return np.full(len(self.rows), np.nan)
        from fgnlos.error_models import model_weight

        x = np.array([np.linalg.norm(f.unwhitenedError(values)) for f in self.factors]) / self.sigmas
        return np.repeat(model_weight(self.model, x), self.dims)


def _block_value(values, key: int, dim: int):
    """A state of the position/velocity/clock graphs as an array: Point3/vector (dim 3), clock double, drift 1-vector."""
    if dim == 3:
        return values.atPoint3(key)
    import gtsam

    if chr(gtsam.Symbol(key).chr()) == "d":  # the drift: a 1-vector (fgnlos.graph.sources.drift_key)
        return values.atVector(key)
    return np.array([values.atDouble(key)])


def native_residual(factor, dims):
    """``residual(values, jac)`` of a 1-D native factor with a Gaussian noise model: its whitened error and Jacobian blocks.

    ``dims``: the tangent dimension of each of its keys, in order (3 for a
    Point3, 1 for a clock), to split GTSAM's linearisation into blocks.
    """
    cuts = np.cumsum(dims)[:-1]

    def residual(values, jac: bool):
        if not jac:
            return np.asarray(factor.whitenedError(values), dtype=float), None
        Ab = factor.linearize(values).augmentedJacobian()  # whitened [A | b], b = -error
        return -Ab[:, -1], np.split(Ab[:, :-1], cuts, axis=1)

    return residual


def rows_residual(rows: LinearRows):
    """``residual(values, jac)`` of linear rows ``sum A_i x_i = rhs``: ``(sum A_i x_i - rhs) / sigma`` and ``A_i / sigma``."""
    keys = [int(k) for k, _ in rows.blocks]
    mats = [np.asarray(A, dtype=float) / float(rows.sigma) for _, A in rows.blocks]
    rhs = np.asarray(rows.rhs, dtype=float) / float(rows.sigma)

    def residual(values, jac: bool):
        e = -rhs
        for key, A in zip(keys, mats):
            e = e + A @ np.asarray(_block_value(values, key, A.shape[1]), dtype=float).reshape(-1)
        return e, (mats if jac else None)

    return residual


def mixture_factor(keys, residual, m: int, model):
    """Native ``CustomFactor`` of a max-mixture (libRSF's MaxMixture) over ``m`` whitened residual rows.

    ``residual(values, jac) -> (x (m,), [J_i (m, d_i)] or None)`` gives the
    rows' whitened residuals and their Jacobians (:func:`native_residual`,
    :func:`rows_residual`). At every evaluation each row takes the component
    ``k`` of largest likelihood at ``x`` (means and sigmas in units of the
    row's sigma; re-chosen at each relinearisation) and its error is
    ``[(x - mu_k) / s_k, sqrt(-2 ln(gamma_k / gamma_max))]`` with
    ``gamma = w / s`` (the second row, constant per component, keeps the cost
    the negative log-likelihood across a switch of components). GTSAM has no
    native max-mixture; the Python callback costs 0.1-0.5 ms per factor
    (docs/facts.md), so only a config that asks for a mixture pays it.
    """
    import gtsam

    w, mu_all, s_all = (np.asarray(v, dtype=float) for v in (model.weights, model.means_m, model.sigmas_m))
    gamma = w / s_all
    norm_all = np.sqrt(np.maximum(-2.0 * np.log(gamma / gamma.max()), 0.0))

    def error(this, values, H):
        x, J = residual(values, H is not None)
        k = model.select(x)
        s = s_all[k]
        if H is not None:
            for i, Ji in enumerate(J):
                H[i] = np.vstack([Ji / s[:, None], np.zeros_like(Ji)])
        return np.concatenate([(x - mu_all[k]) / s, norm_all[k]])

    return gtsam.CustomFactor(gtsam.noiseModel.Unit.Create(2 * int(m)), gtsam.KeyVector([int(k) for k in keys]), error)


class MixtureRows:
    """Rows of max-mixture factors: weight ``1/s_k^2`` of the component each row takes at the final estimate."""

    needs_values = True

    def __init__(self, source: str, kind: str, rows, residuals, model, index, dims=None, table_rows: bool = True):
        self.source, self.kind, self.table_rows = source, kind, table_rows
        self.residuals, self.model = residuals, model
        self.rows = np.asarray(rows, dtype=int)
        self.dims = np.ones(len(residuals), dtype=int) if dims is None else np.asarray(dims, dtype=int)
        self.index = np.repeat(np.asarray(index, dtype=int), self.dims)

    def weights(self, state, values) -> np.ndarray:
        if values is None:
            return np.full(len(self.rows), np.nan)
        x = np.concatenate([res(values, False)[0] for res in self.residuals])
        return self.model.weight(x, 1.0)


def rows_factor(rows: LinearRows, model):
    """One native robust factor of linear rows ``sum_i A_i x_i = rhs`` under an m-estimator-type model.

    A linear Gaussian factor cannot carry an m-estimator, so the rows become a
    GTSAM ``CustomFactor`` (error ``sum A_i x_i - rhs``, Jacobians ``A_i``)
    with the model's robust noise over ``Isotropic(m, sigma)``: the kernel
    acts on the norm of the whitened rows. Used only when a config gives a
    robust model to a linear-row kind (motion, odometry, height, a user's
    source); the Python callback costs 0.1-0.5 ms per factor (docs/facts.md).
    """
    import gtsam

    from fgnlos.error_models import as_m_estimator_model

    keys = [int(k) for k, _ in rows.blocks]
    mats = [np.asarray(A, dtype=float) for _, A in rows.blocks]
    rhs = np.asarray(rows.rhs, dtype=float)
    m = len(rhs)
    em = as_m_estimator_model(model)
    noise = gtsam.noiseModel.Robust.Create(em.m_estimator(), gtsam.noiseModel.Isotropic.Sigma(m, float(rows.sigma)))

    def error(this, values, H):
        e = -rhs.copy()
        for key, A in zip(keys, mats):
            e = e + A @ np.asarray(_block_value(values, key, A.shape[1]), dtype=float).reshape(-1)
        if H is not None:
            for i, A in enumerate(mats):
                H[i] = A
        return e

    return gtsam.CustomFactor(noise, gtsam.KeyVector(keys), error)


def linear_factor(items, lin, x0: dict, eliminate=()):
    """One native factor for all linear rows of an epoch (see :class:`LinearRows`).

    Each item is whitened by hand (A/sigma, b/sigma, unit noise) rather than
    given a Diagonal noise model: Diagonal.Sigmas turns sigmas below about
    1e-8 into hard constraints, and a clock sigma of 1 m is 3.3e-9 s (as a
    constraint the clock chain was solved 0.1-1 m wrong). The items are
    combined into a single JacobianFactor (GTSAM combines a
    GaussianFactorGraph natively) wrapped in a LinearContainerFactor, which
    keeps ``A (x - x0) - b`` with ``b = rhs - sum A_i x0_i``: exact for these
    vector-space states at any linearisation point ``x0``. One factor per
    epoch instead of one per model/Doppler row is what halves iSAM2's update
    (benchmarks/bench_graph.py). ``lin`` is a gtsam.Values holding the keys,
    ``x0`` their values there as arrays.

    ``eliminate``: auxiliary keys that appear in these rows only (e.g. the
    TDCP clock changes, :mod:`fgnlos.factors.tdcp`); GTSAM eliminates them
    from the epoch's rows (exact marginalisation of a linear system), so
    they never become smoother states, and the remaining factor may then
    touch more than the three keys a wrapper-built JacobianFactor can. Their
    ``x0`` must be given (any value: they are not in ``lin``). With them,
    all rows go through ONE ``gtsam.EliminateQR`` (15 us): the result is
    triangular, at most (columns + 1) rows (18 instead of about 40 for a
    TDCP epoch), with the same least-squares error, its constant included
    (tests/graph/test_performance_paths.py). Without ``eliminate`` the rows
    are stacked as they are.
    """
    import gtsam

    gfg = gtsam.GaussianFactorGraph()
    for it in items:
        w = 1.0 / float(it.sigma)
        b = it.rhs
        args = []
        for key, A in it.blocks:
            x = x0[key]
            b = b - (A @ x if A.shape[1] > 1 else A[:, 0] * x)
            args += (key, A * w if w != 1.0 else A)  # TDCP rows come whitened already (sigma 1)
        gfg.add(gtsam.JacobianFactor(*args, b * w if w != 1.0 else b, _unit(len(b))))
    if not eliminate:
        return gtsam.LinearContainerFactor(gtsam.JacobianFactor(gfg) if gfg.size() > 1 else gfg.at(0), lin)
    order = gtsam.Ordering()
    for key in eliminate:
        order.push_back(key)
    # One dense Householder QR of all the epoch's rows (GTSAM's EliminateQR; QR, not Cholesky: the
    # clock columns are c = 3e8 times the position columns): the ``eliminate`` columns first, whose
    # conditional is dropped (exact marginalisation), and the rest triangularised, so the factor has
    # at most (columns + 1) rows instead of one per row -- the same least-squares system, including
    # its constant ||residual||^2 (the last row of R of [A | b]).
    return gtsam.LinearContainerFactor(gtsam.EliminateQR(gfg, order)[1], lin)


_UNIT: dict = {}


def _unit(m: int):
    """Cached unit noise model of dimension m (creating one per item cost 1-2 us each)."""
    import gtsam

    u = _UNIT.get(m)
    if u is None:
        u = _UNIT[m] = gtsam.noiseModel.Unit.Create(m)
    return u


ONE = np.ones((1, 1))
I3 = np.eye(3)
Z1 = np.zeros(1)
Z3 = np.zeros(3)


def add_rows(ctx, source: str, kind: str, items: list, model, table_rows: bool = False) -> None:
    """Put linear rows of ``source`` into the epoch under ``model`` and report them.

    Gaussian (None): into the epoch's linear factor, weight 1. An
    m-estimator-type model: one robust native factor per item
    (:func:`rows_factor`). A max-mixture: one :func:`mixture_factor` per item.
    """
    if not items:
        return
    from fgnlos.error_models import MaxMixture, is_gaussian

    n = sum(len(r.rhs) for r in items)
    if is_gaussian(model):
        ctx.linear.extend(items)
        ctx.report(LinearRowDiagnostics(source, kind, np.arange(n), ctx.graph.size(), table_rows))
        return
    i0 = ctx.graph.size()
    if isinstance(model, MaxMixture):
        residuals = []
        for rows in items:
            res = rows_residual(rows)
            residuals.append(res)
            ctx.graph.add(mixture_factor([k for k, _ in rows.blocks], res, len(rows.rhs), model))
        ctx.report(MixtureRows(source, kind, np.arange(n), residuals, model, np.arange(i0, i0 + len(items)),
                               [len(r.rhs) for r in items], table_rows))
        return
    factors = []
    for rows in items:
        f = rows_factor(rows, model)
        factors.append(f)
        ctx.graph.add(f)
    ctx.report(RobustRows(source, kind, factors, [r.sigma for r in items], model, np.arange(i0, i0 + len(factors)),
                          [len(r.rhs) for r in items]))
