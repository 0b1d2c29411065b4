"""NLOS pseudorange factors toward the satellite mirrored in the reflector plane (position-dependent delay).

For a planar reflector the reflected path is as long as the straight path
from the satellite's mirror image to the receiver, so GTSAM's native
``PseudorangeFactor`` fed with the mirrored satellite is an NLOS factor whose
reflection delay follows the estimated receiver position (geometry and the
Earth-rotation adjustment: :mod:`fgnlos.nlos.graph_factor`, which builds the
inputs). No GTSAM import at module level.
"""

from __future__ import annotations

import numpy as np

from .base import FactorRows, MixtureRows
from .pseudorange import mixture_pseudorange_factors
from fgnlos.error_models import MaxMixture, as_m_estimator_model, noise


class MirroredNlosSource:
    """FactorSource for the rows of an ``NlosFactorRows`` (:mod:`fgnlos.nlos.graph_factor`).

    n_table_rows : number of rows of the table the graph runs on (the rows of
        ``factor_rows.rows`` index it).
    params : the graph's GraphParams: ``error_model('nlos_mirrored')`` (by
        default the plain pseudorange factors' model).
    The rows it handles are marked in ``ctx.claimed`` so the plain
    pseudorange source skips them; ``n_factors`` counts what was added.
    """

    name = "nlos_mirrored"

    def __init__(self, factor_rows, n_table_rows: int, params):
        r = np.asarray(factor_rows.rows, dtype=int)
        self.has = np.zeros(n_table_rows, bool)
        self.has[r] = True
        self.pr_m = np.full(n_table_rows, np.nan)
        self.pr_m[r] = factor_rows.pseudorange_m
        self.sat_m = np.full((n_table_rows, 3), np.nan)
        self.sat_m[r] = factor_rows.sat_pos_ecef_m
        self.sigma_m = np.full(n_table_rows, np.nan)
        self.sigma_m[r] = factor_rows.sigma_m
        model = params.error_model("nlos_mirrored")
        self.mixture = model if isinstance(model, MaxMixture) else None
        em = as_m_estimator_model(model)
        self.estimator = None if em is None else em.m_estimator()
        self.n_factors = 0

    def add(self, ctx) -> None:
        import gtsam

        rows = ctx.rows[self.has[ctx.rows] & ~ctx.claimed[ctx.rows]]
        if len(rows) == 0:
            return
        systems = ctx.table.sat[rows].astype("<U1")
        i0, factors = ctx.graph.size(), []
        pr, sigma = self.pr_m[rows], self.sigma_m[rows]
        index = np.arange(i0, i0 + len(rows))
        if self.mixture is not None:
            res = mixture_pseudorange_factors(ctx.graph, self.mixture, ctx.keys.x, [ctx.keys.clocks[s] for s in systems.tolist()],
                                              pr, self.sat_m[rows], sigma)
            ctx.report(MixtureRows(self.name, "nlos_mirrored", rows, res, self.mixture, index))
        else:
            for j, (r, s) in enumerate(zip(rows.tolist(), systems.tolist())):
                f = gtsam.PseudorangeFactor(ctx.keys.x, ctx.keys.clocks[s], float(pr[j]), self.sat_m[r], 0.0,
                                            noise(float(sigma[j]), self.estimator))
                factors.append(f)
                ctx.graph.add(f)
            ctx.report(FactorRows(self.name, "nlos_mirrored", rows, factors, sigma, self.estimator, index))
        ctx.claimed[rows] = True
        ctx.n_used += len(rows)
        self.n_factors += len(rows)
