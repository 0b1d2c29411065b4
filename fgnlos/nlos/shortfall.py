"""The delay-shortfall mixture of corrected NLOS rows, taken by any estimator through alternation.

:class:`fgnlos.error_models.NlosShortfall` says that a corrected row's
residual is its own Gaussian or, when the predicted path is not the real
one, a shortfall of about ``mean_m``. An estimator takes that max-mixture by
hard-assignment alternation (the EM of a max-mixture, as libRSF's
``MaxMixture`` is solved by re-choosing components between solves):

1. solve with every row in its own Gaussian component;
2. give each corrected row the component of larger likelihood at its
   residual against that solution (:func:`residual_m`);
3. solve again with the shortfall rows as ``pr - mean_m`` of sigma
   ``hypot(sigma_row, sigma_m)`` (:meth:`NlosShortfall.short_sigma_m`),
   until no row changes component (at most :data:`SHORTFALL_ROUNDS` solves).

Starting from the all-Gaussian solution matters: at the uncorrected WLS fix
(15-20 m off in the canyons) the residuals do not tell the components apart,
and choosing there (as GTSAM's max-mixture factors would at the first
linearisation) made the snapshot graph worse than no mixture on canyon2 seed 1
(8.31 -> 10.69 m, 30 s) where the alternation made it better (8.31 -> 8.23 m).
The estimator is a plain function ``solve(table) -> Solution``, so the WLS,
the snapshot graph and the smoothers take the mixture alike, with their own
factors and kernels unchanged.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np

from fgnlos.gnss.geometry import geometric_range

# solves of the alternation at most (it settles in 2-4 on the simulated drives)
SHORTFALL_ROUNDS = 6


def residual_m(table, sol) -> np.ndarray:
    """(n,) ``pr - (range + c b)`` [m] of every row against a Solution (NaN where the epoch or its clock is unsolved).

    The range is :func:`fgnlos.gnss.geometry.geometric_range` (Sagnac inside),
    the model of the WLS and of GTSAM's ``PseudorangeFactor``.
    """
    ep = table.epoch_idx
    pos = sol.pos_ecef_m[ep]
    ok = np.all(np.isfinite(pos), axis=1)
    rng, _ = geometric_range(table.sat_pos_ecef_m, np.where(ok[:, None], pos, 0.0))
    clk = np.full(len(ep), np.nan)
    for s, c in sol.clock_m.items():
        m = table.system == s
        clk[m] = np.asarray(c, dtype=float)[ep[m]]
    return np.where(ok, table.pseudorange_m - rng - clk, np.nan)


def solve_with_shortfall(solve, table, rows, shortfall, max_rounds: int = SHORTFALL_ROUNDS):
    """``solve`` (``table -> Solution``) under the shortfall mixture of ``rows`` ((n,) bool) -> (Solution, (n,) bool shortfall rows).

    ``table`` has the rows' predicted delays subtracted (``NlosApplied.table``)
    and their sigmas; a shortfall row is solved as ``pseudorange - mean_m``
    with sigma ``hypot(sigma_row, sigma_m)``. The returned mask is the component of the
    returned solution.
    """
    rows = np.asarray(rows, dtype=bool) & np.asarray(table.usable, dtype=bool)
    chosen = np.zeros(len(rows), dtype=bool)
    sol = solve(table)
    for _ in range(max_rounds - 1):
        short = rows & shortfall.select(residual_m(table, sol), table.sigma_m)
        if np.array_equal(short, chosen):
            break
        chosen = short
        shifted = replace(table, pseudorange_m=np.where(short, table.pseudorange_m - shortfall.mean_m, table.pseudorange_m),
                          sigma_m=np.where(short, shortfall.short_sigma_m(table.sigma_m), table.sigma_m))
        sol = solve(shifted)
    return sol, chosen
