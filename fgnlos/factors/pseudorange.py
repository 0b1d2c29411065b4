"""Pseudorange factors: GTSAM ``PseudorangeFactor`` (ECEF position + clock) and ``PseudorangeFactorArm`` (Pose3 + lever arm).

GTSAM's model (docs/facts.md): ``range(sat, x) + Sagnac + c*b - pr`` with the
receiver clock ``b`` in seconds and the satellite clock 0 (the table's
pseudoranges are satellite-clock corrected). Noise sigma is the table's
``sigma_m`` (eq. 12 weights) under the method's error model
(:mod:`fgnlos.error_models`). No GTSAM import at module level.
"""

from __future__ import annotations

import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import geometric_range

from fgnlos.error_models import MaxMixture, as_m_estimator_model, m_estimator, noise, weight_fn

from .base import ExcludedRows, MixtureRows, mixture_factor, native_residual

C = SPEED_OF_LIGHT_MPS
# why a table row is not a pseudorange factor (counted per epoch, reported as excluded rows)
EXCLUDED_CAUSES = ("nlos_excluded", "unusable", "not_finite")


def excluded_counts(table, valid: np.ndarray) -> np.ndarray:
    """(E, 3) rows per epoch left out, by :data:`EXCLUDED_CAUSES`.

    ``nlos_excluded``: unusable and flagged NLOS (an ``_ne`` method's exclusion);
    ``unusable``: the other unusable rows (elevation or C/N0 mask, no valid
    ephemeris); ``not_finite``: usable but a NaN pseudorange, satellite
    position or sigma (``valid``: the estimator's usable-and-finite rows).
    """
    E = table.n_epochs
    usable = np.asarray(table.usable, dtype=bool)
    flag = np.asarray(table.nlos.flag, dtype=bool)
    ep = table.epoch_idx
    masks = (~usable & flag, ~usable & ~flag, usable & ~valid)
    return np.stack([np.bincount(ep[m], minlength=E) for m in masks], axis=1) if len(ep) else np.zeros((E, 3), int)


def mixture_pseudorange_factors(graph, model: MaxMixture, xk, clock_keys, pr_m, sat_pos_ecef_m, sigma_m):
    """Max-mixture pseudorange factors (:func:`fgnlos.factors.base.mixture_factor` around GTSAM's ``PseudorangeFactor``).

    The mixture is on the whitened residual ``(range + c b - pr) / sigma``
    (means and sigmas in units of the row's sigma); its component is
    re-chosen whenever the factor is evaluated. Returns the rows' residual
    functions (for their weights at the final estimate).
    """
    import gtsam

    residuals = []
    for ck, p, sat, sg in zip(clock_keys, np.asarray(pr_m, float).tolist(), sat_pos_ecef_m, np.asarray(sigma_m, float).tolist()):
        inner = gtsam.PseudorangeFactor(xk, ck, p, sat, 0.0, noise(sg))
        res = native_residual(inner, (3, 1))
        residuals.append(res)
        graph.add(mixture_factor([xk, ck], res, 1, model))
    return residuals


class PlainPseudoranges:
    """Diagnostics of the rows :class:`PseudorangeSource` put into an epoch (robust weights in numpy).

    Each factor is ``PseudorangeFactor`` on (``x``, ``clock[system]``), so
    its residual at a state is ``range + Sagnac + c*b - pr``, computed with
    numpy from the state alone (no ``gtsam.Values`` needed).
    """

    kind = "pseudorange"
    needs_values = False

    def __init__(self, source, rows, system, index, sat_pos_ecef_m, pr_m, sigma_m, weight):
        self.source, self.rows, self.system, self.index = source, rows, system, index
        self.sat_pos_ecef_m, self.pr_m, self.sigma_m, self.weight = sat_pos_ecef_m, pr_m, sigma_m, weight

    def weights(self, state, values) -> np.ndarray:
        if self.weight is None:
            return np.ones(len(self.rows))
        if values is None:
            return np.full(len(self.rows), np.nan)
        rng, _ = geometric_range(self.sat_pos_ecef_m, np.asarray(state.pos, dtype=float))
        b = np.array([state.clocks[s] for s in self.system])
        return self.weight((rng + C * b - self.pr_m) / self.sigma_m)


class PseudorangeSource:
    """GTSAM ``PseudorangeFactor`` per unclaimed row on the epoch's ``x`` (ECEF Point3) and clock keys.

    ``params``: any object with ``kernel`` and ``threshold(kernel)`` (the
    graph's GraphParams): the error model of every factor.
    """

    name = "pseudorange"

    def __init__(self, params):
        model = params.error_model("pseudorange")
        self.mixture = model if isinstance(model, MaxMixture) else None
        em = as_m_estimator_model(model)
        self.estimator = None if em is None else em.m_estimator()
        self.weight = None if em is None else em.weight_fn()
        self._excluded = None  # (table, (E,3) counts of excluded rows)

    def _report_excluded(self, ctx) -> None:
        if ctx.valid is None:
            return
        if self._excluded is None or self._excluded[0] is not ctx.table:
            n = excluded_counts(ctx.table, ctx.valid)
            self._excluded = (ctx.table, n, n.any(axis=1).tolist())
        if self._excluded[2][ctx.k]:
            n = self._excluded[1][ctx.k].tolist()
            ctx.report(ExcludedRows(self.name, {c: v for c, v in zip(EXCLUDED_CAUSES, n) if v}))

    def add(self, ctx) -> None:
        import gtsam

        self._report_excluded(ctx)
        t = ctx.table
        rows = ctx.rows[~ctx.claimed[ctx.rows]]
        sys = t.sat[rows].astype("<U1").tolist()
        xk, clocks, est = ctx.keys.x, ctx.keys.clocks, self.estimator
        sigma = t.sigma_m[rows]
        sat = t.sat_pos_ecef_m[rows]  # one gather, not a view per row
        pr = ctx.pr_m[rows]
        graph = ctx.graph
        i = graph.size()
        if self.mixture is not None:
            res = mixture_pseudorange_factors(graph, self.mixture, xk, [clocks[s] for s in sys], pr, sat, sigma)
            ctx.report(MixtureRows(self.name, "pseudorange", rows, res, self.mixture, np.arange(i, i + len(rows))))
        else:
            for j, (s, sg, p) in enumerate(zip(sys, sigma.tolist(), pr.tolist())):
                graph.add(gtsam.PseudorangeFactor(xk, clocks[s], p, sat[j], 0.0, noise(sg, est)))
            ctx.report(PlainPseudoranges(self.name, rows, sys, np.arange(i, i + len(rows)), sat, pr, sigma, self.weight))
        ctx.claimed[rows] = True
        ctx.n_used += len(rows)


class ArmPseudorangeSource:
    """GTSAM 4.3 ``PseudorangeFactorArm`` per unclaimed row: antenna = ``ecef_T_nav * nav_T_imu * lever``.

    The factor's range model is :func:`fgnlos.gnss.geometry.geometric_range`
    (Sagnac inside), so the table's pseudoranges go in as they are; sigma
    is the table's ``sigma_m``, the error model the method's. ``override``
    (optional, e.g. NLOS rows as mirrored satellites in their lever-arm
    form): an object with ``rows``, ``pseudorange_m``, ``sat_pos_ecef_m``,
    ``sigma_m`` replacing those rows' measurement. Context: ``ctx.keys.x``
    a Pose3 ``nav_T_imu``, ``ctx.ecef_T_nav``, ``ctx.params.lever_arm_m``.
    Its rows are reported as :class:`PlainPseudoranges`: the state given to
    ``weights`` is the antenna's (ECEF position and clocks).
    """

    name = "pseudorange_arm"

    def __init__(self, params, override=None):
        self.estimator = m_estimator(params.kernel, params.threshold())
        self.weight = weight_fn(params.kernel, params.threshold())
        self.override = None
        if override is not None:
            self.override = {int(r): (float(pr), np.asarray(sp, float), float(sg)) for r, pr, sp, sg in
                             zip(override.rows, override.pseudorange_m, override.sat_pos_ecef_m, override.sigma_m)}

    def add(self, ctx) -> None:
        import gtsam

        t = ctx.table
        rows = ctx.rows[~ctx.claimed[ctx.rows]]
        lever = ctx.params.lever_arm_m
        i0 = ctx.graph.size()
        sys = t.sat[rows].astype("<U1").tolist()
        prs, sats, sigmas = ctx.pr_m[rows].copy(), t.sat_pos_ecef_m[rows].copy(), t.sigma_m[rows].astype(float)
        if self.override is not None:
            for j, r in enumerate(rows.tolist()):
                if r in self.override:
                    prs[j], sats[j], sigmas[j] = self.override[r]
        add, factor, x, clocks, T, est = ctx.graph.add, gtsam.PseudorangeFactorArm, ctx.keys.x, ctx.keys.clocks, ctx.ecef_T_nav, self.estimator
        for s, p, sat, sg in zip(sys, prs.tolist(), sats, sigmas.tolist()):
            add(factor(x, clocks[s], p, sat, lever, T, 0.0, noise(sg, est)))
        # the factor's residual is PseudorangeFactor's at the antenna: weights in numpy from the antenna state
        ctx.report(PlainPseudoranges(self.name, rows, sys, np.arange(i0, i0 + len(rows)), sats, prs, sigmas, self.weight))
        ctx.claimed[rows] = True
        ctx.n_used += len(rows)
