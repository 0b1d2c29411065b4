"""Graph FactorSource for position-dependent NLOS corrections (mirrored satellites).

``MirroredNlosSource`` replaces the plain (frozen-correction) pseudorange
factor of every reflected row by a native GTSAM ``PseudorangeFactor`` toward
the satellite mirrored in the reflector plane (see ``graph_factor``), so the
reflection delay follows the estimated receiver position. Only meaningful for
world-anchored planes (city model / map / ``lidar.source: truth``); see the
``graph_factor`` module docstring. GTSAM is imported only when a factor is
built.
"""

from __future__ import annotations

import numpy as np

from .graph_factor import NlosFactorRows


class MirroredNlosSource:
    """FactorSource (fgnlos.graph.sources protocol) for the rows of an ``NlosFactorRows``.

    n_table_rows : number of rows of the table the graph runs on (the rows of
        ``factor_rows.rows`` index it).
    params : the graph's GraphParams (its kernel/threshold make the factors
        robust like the plain pseudorange factors).
    The rows it handles are marked in ``ctx.claimed`` so ``PseudorangeSource``
    skips them; ``n_factors`` counts what was added.
    """

    name = "nlos_mirrored"

    def __init__(self, factor_rows: NlosFactorRows, n_table_rows: int, params):
        from fgnlos.graph.robust import m_estimator

        r = np.asarray(factor_rows.rows, dtype=int)
        self.has = np.zeros(n_table_rows, bool)
        self.has[r] = True
        self.pr_m = np.full(n_table_rows, np.nan)
        self.pr_m[r] = factor_rows.pseudorange_m
        self.sat_m = np.full((n_table_rows, 3), np.nan)
        self.sat_m[r] = factor_rows.sat_pos_ecef_m
        self.sigma_m = np.full(n_table_rows, np.nan)
        self.sigma_m[r] = factor_rows.sigma_m
        self.estimator = m_estimator(params.kernel, params.threshold(params.kernel))
        self.n_factors = 0

    def add(self, ctx) -> None:
        import gtsam

        from fgnlos.graph.robust import noise
        from fgnlos.graph.sources import FactorRecord

        rows = ctx.rows[self.has[ctx.rows] & ~ctx.claimed[ctx.rows]]
        if len(rows) == 0:
            return
        systems = ctx.table.sat[rows].astype("<U1")
        for r, s in zip(rows.tolist(), systems.tolist()):
            sigma = float(self.sigma_m[r])
            f = gtsam.PseudorangeFactor(ctx.keys.x, ctx.keys.clocks[s], float(self.pr_m[r]), self.sat_m[r], 0.0,
                                        noise(sigma, self.estimator))
            ctx.records.append(FactorRecord(r, f, sigma, self.estimator, kind="nlos_mirrored", index=ctx.graph.size()))
            ctx.graph.add(f)
        ctx.claimed[rows] = True
        ctx.n_used += len(rows)
        self.n_factors += len(rows)
