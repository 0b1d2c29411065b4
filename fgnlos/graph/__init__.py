"""GTSAM factor-graph estimators.

Configurations, selected by method name (:func:`parse_method`):

* ``fgo_snapshot``: each epoch alone, Gaussian pseudorange factors; equals
  ``wls`` (:func:`fgnlos.gnss.wls.solve_wls`) to a millimetre.
* ``fgo_window[_<kernel>]``: fixed-lag smoother (iSAM2) over ``lag_s``
  seconds with constant-velocity, clock and Doppler between-epoch factors.
* ``fgo_batch[_<kernel>|_gnc]``: the whole drive in one graph (LM or GNC).
* ``_tdcp`` in a window or batch name (``fgo_window_tdcp_cauchy``,
  ``fgo_batch_tdcp``): time-differenced carrier-phase rows between consecutive
  epochs after cycle-slip screening (:mod:`fgnlos.factors.tdcp`,
  :mod:`fgnlos.gnss.cycle_slip`).

Entry point: :func:`run_graph`. A new factor type is a
:class:`~fgnlos.factors.base.FactorSource` (see that module's docstring)
named in the config's ``graph.factors`` (:mod:`fgnlos.factors.registry`) or
passed to :func:`run_graph_detailed` as ``extra_sources``.

GTSAM is imported only when an estimator runs: ``parse_method`` and the
params module load without it.
"""

from .params import KERNELS, GraphParams, parse_method

__all__ = ["KERNELS", "GraphParams", "parse_method", "run_graph", "run_graph_detailed"]


def run_graph(table, method, params=None, init=None):
    from .estimators import run_graph as _run

    return _run(table, method, params, init)


run_graph.__doc__ = "See :func:`fgnlos.graph.estimators.run_graph` (imports GTSAM lazily)."


def run_graph_detailed(table, method, params=None, init=None, extra_sources=(), per_row=True, covariance=True):
    from .estimators import run_graph_detailed as _run

    return _run(table, method, params, init, extra_sources, per_row, covariance)
