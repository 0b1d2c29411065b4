"""Error models and row counts of the INS measurement factors (lever-arm pseudoranges, Doppler rows on the NavState states).

:class:`fgnlos.factors.pseudorange.ArmPseudorangeSource` takes an
m-estimator-type model (:func:`kernel_of`); the rest is here:

* :class:`MixtureArmPseudorangeSource`: a max-mixture on each lever-arm pseudorange;
* :class:`RobustInsDopplerSource`: the INS Doppler rows under any non-Gaussian
  model, one native factor per row (the Gaussian rows stay stacked);
* :class:`ExcludedPseudoranges`: the table rows no pseudorange factor takes,
  counted as ``pseudorange_arm``'s excluded rows.

:func:`fgnlos.ins.sources.builtin_sources` picks them from the method's
``error_model(kind)``. No GTSAM import at module level.
"""

from __future__ import annotations

import numpy as np

from fgnlos.error_models import ErrorModel, MaxMixture, as_m_estimator_model, model_weight, noise

from .base import MixtureRows, mixture_factor, native_residual, report_excluded
from .doppler import InsDopplerSource
from .pseudorange import ArmPseudorangeSource


class _Kernel:
    """``kernel`` / ``threshold()`` of an m-estimator-type model, what :class:`ArmPseudorangeSource` reads."""

    def __init__(self, model):
        em = as_m_estimator_model(model)
        self.kernel, self._k = em.kernel, em.threshold

    def threshold(self):
        return None if self.kernel == "none" else float(self._k)


def kernel_of(model) -> _Kernel:
    """The ``params`` :class:`ArmPseudorangeSource` takes for an m-estimator-type model (Gaussian, m-estimators, switchable)."""
    return _Kernel(model)


class MixtureArmPseudorangeSource(ArmPseudorangeSource):
    """Lever-arm pseudoranges under a max-mixture: each ``PseudorangeFactorArm`` (Gaussian) inside a
    :func:`fgnlos.factors.base.mixture_factor` on (pose, clock), its component re-chosen at each evaluation."""

    def __init__(self, model: MaxMixture, override=None):
        super().__init__(kernel_of(ErrorModel("none")), override)  # Gaussian factors, wrapped in add
        self.mixture = model

    def add(self, ctx) -> None:
        import gtsam

        graph = ctx.graph
        ctx.graph = gtsam.NonlinearFactorGraph()  # the Gaussian factors of the parent, wrapped below
        n_diag = len(ctx.diagnostics)
        try:
            super().add(ctx)
        finally:
            inner, ctx.graph = ctx.graph, graph
        plain = ctx.diagnostics.pop(n_diag)
        i0, residuals = graph.size(), []
        for i in range(inner.size()):
            f = inner.at(i)
            res = native_residual(f, (6, 1))  # Pose3 tangent, clock
            residuals.append(res)
            graph.add(mixture_factor(list(f.keys()), res, 1, self.mixture))
        ctx.report(MixtureRows(self.name, "pseudorange", plain.rows, residuals, self.mixture, np.arange(i0, i0 + len(residuals))))


class _DopplerRows:
    """Diagnostics of Doppler rows in factors of their own: each row's model weight at the estimate (table rows).

    A row reaches back to the previous epoch's clock, which the fixed-lag
    smoother has marginalised by the time this epoch is reported; its value
    is then the one that epoch was reported with (``known``, filled by
    :class:`_ClockTap`).
    """

    needs_values = True
    kind = "doppler"

    def __init__(self, source, rows, residuals, model, index, known: dict):
        self.source, self.rows, self.residuals, self.model = source, np.asarray(rows, int), residuals, model
        self.index = np.asarray(index, int)
        self.known = known

    def weights(self, state, values) -> np.ndarray:
        if values is None:
            return np.full(len(self.rows), np.nan)
        x = np.array([float(res(values, False, self.known)[0][0]) for res in self.residuals])
        return model_weight(self.model, x)


class _ClockTap:
    """Another source's diagnostics of an epoch, passed through, that keeps the epoch's reported clocks in ``known``."""

    def __init__(self, inner, clocks: dict, known: dict):
        self.inner, self.clocks, self.known = inner, clocks, known
        self.source, self.kind, self.rows, self.index = inner.source, inner.kind, inner.rows, inner.index
        self.needs_values = inner.needs_values
        self.table_rows = getattr(inner, "table_rows", True)

    def weights(self, state, values) -> np.ndarray:
        for s, key in self.clocks.items():
            if s in state.clocks:
                self.known[key] = float(state.clocks[s])
        while len(self.known) > 64:  # a later epoch reaches back one epoch only
            self.known.pop(next(iter(self.known)))
        return self.inner.weights(state, values)


def _row_residual(blocks, rhs: float, sigma: float):
    """``residual(values, jac, known=None)`` of one Doppler row ``A_v v + a_p b_{k-1} + a_k b_k = rhs``, whitened.

    ``v`` is a vector, the clocks doubles; ``known`` (key -> value) stands in for a clock no longer in ``values``.
    """
    keys = [int(k) for k, _ in blocks]
    mats = [np.asarray(A, float).reshape(1, -1) / sigma for _, A in blocks]
    a_p, a_k = float(mats[1][0, 0]), float(mats[2][0, 0])
    b = rhs / sigma

    def residual(values, jac: bool, known=None):
        bp = values.atDouble(keys[1]) if known is None or values.exists(keys[1]) else known.get(keys[1], np.nan)
        e = mats[0] @ np.asarray(values.atVector(keys[0]), float) + a_p * bp + a_k * values.atDouble(keys[2]) - b
        return e, (mats if jac else None)

    return keys, residual


class RobustInsDopplerSource(InsDopplerSource):
    """:class:`InsDopplerSource`'s rows under a non-Gaussian error model: one native ``CustomFactor`` per row.

    A robust model acts on each measurement, not on the stacked linear
    factor, so every row becomes a factor of its own on ``(V(k), b_{k-1},
    b_k)`` with the model's robust noise (m-estimators, switchable) or a
    :func:`fgnlos.factors.base.mixture_factor` (max-mixture). The rows are
    linear in the states, as the Gaussian ones; only a config that asks for
    a model pays the Python callback (0.1-0.5 ms per factor evaluation).
    """

    def __init__(self, model):
        super().__init__()
        self.model = model
        em = as_m_estimator_model(model)
        self.estimator = None if em is None else em.m_estimator()
        self.known: dict = {}  # clock key -> value its epoch was reported with (see _DopplerRows)

    def add(self, ctx) -> None:
        # the pseudorange rows of the epoch (reported before this source's) keep its clocks for the next epoch's rows
        for i, d in enumerate(ctx.diagnostics):
            if d.kind == "pseudorange" and len(d.rows):
                ctx.diagnostics[i] = _ClockTap(d, ctx.keys.clocks, self.known)
                break
        n_lin, n_diag = len(ctx.linear), len(ctx.diagnostics)
        super().add(ctx)
        items = ctx.linear[n_lin:]
        if not items:
            return
        del ctx.linear[n_lin:]
        import gtsam

        rows = ctx.diagnostics.pop(n_diag).rows
        system = self._per_row(ctx.table)[3][rows]
        clock_system = {key: s for s, key in ctx.keys.clocks.items()}
        i0, residuals, out_rows = ctx.graph.size(), [], []
        for it in items:
            (v_key, A_v), (pk, a_p), (ck, a_k) = it.blocks
            for j, r in enumerate(rows[system == clock_system[ck]].tolist()):
                keys, res = _row_residual([(v_key, A_v[j]), (pk, a_p[j]), (ck, a_k[j])], float(it.rhs[j]), float(it.sigma))
                if isinstance(self.model, MaxMixture):
                    f = mixture_factor(keys, res, 1, self.model)
                else:
                    f = gtsam.CustomFactor(noise(1.0, self.estimator), gtsam.KeyVector(keys), _whitened_error(res))
                ctx.graph.add(f)
                residuals.append(res)
                out_rows.append(r)
        ctx.report(_DopplerRows(self.name, out_rows, residuals, self.model, np.arange(i0, i0 + len(residuals)), self.known))


def _whitened_error(residual):
    """CustomFactor error of an already whitened residual (unit sigma; the robust model acts on it)."""

    def error(this, values, H):
        e, J = residual(values, H is not None)
        if H is not None:
            for i, Ji in enumerate(J):
                H[i] = Ji
        return e

    return error


class ExcludedPseudoranges:
    """The epoch's table rows no pseudorange factor takes, reported as excluded rows of ``pseudorange_arm``.

    Causes as for the GNSS graphs' pseudorange source
    (:data:`fgnlos.factors.pseudorange.EXCLUDED_CAUSES`): ``nlos_excluded``
    (unusable and flagged NLOS), ``unusable`` (masks, ephemeris),
    ``not_finite`` (usable, but not among the estimator's valid rows), so
    that ``used + excluded`` is the table rows of the epochs built.
    """

    name = ArmPseudorangeSource.name

    def __init__(self):
        self._table = None  # (table, rows of each epoch)

    def add(self, ctx) -> None:
        t = ctx.table
        if self._table is None or self._table[0] is not t:
            self._table = (t, t.epoch_rows())
        rows = self._table[1][ctx.k]
        if len(rows) == len(ctx.rows):
            return
        usable = np.asarray(t.usable, bool)[rows]
        flag = np.asarray(t.nlos.flag, bool)[rows]
        valid = np.isin(rows, ctx.rows)
        report_excluded(ctx, self.name, {"nlos_excluded": np.count_nonzero(~usable & flag), "unusable": np.count_nonzero(~usable & ~flag),
                                         "not_finite": np.count_nonzero(usable & ~valid)})


__all__ = ["ExcludedPseudoranges", "MixtureArmPseudorangeSource", "RobustInsDopplerSource", "kernel_of"]
