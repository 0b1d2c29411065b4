"""Each factor source reports its own rows (RowDiagnostics); the output's per-source counts add up."""

import numpy as np

from fgnlos.graph import run_graph_detailed


def test_per_source_counts_match_the_per_row_outputs(drive):
    table, wls, _ = drive  # the real TST drive (tests/graph/conftest.py)
    res = run_graph_detailed(table, "fgo_window_tdcp_cauchy", None, init=wls)
    src = res.sources
    assert set(src) == {"pseudorange", "doppler", "tdcp"}
    # every used pseudorange row was reported once by the pseudorange source; its down-weighted rows are the solution's
    assert src["pseudorange"].used == np.count_nonzero(res.row_used) > 0
    assert src["pseudorange"].downweighted == res.solution.n_downweighted.sum() > 0  # NLOS rows under Cauchy
    d = src["doppler"]
    assert (d.used, d.downweighted, d.rejected) == (np.count_nonzero(np.isfinite(res.doppler_weight)), 0, 0)  # Gaussian: weight 1
    assert src["tdcp"].used == res.tdcp_rows.sum() > 0
    # the TDCP weights reported are the IRLS weights frozen into the rows
    assert src["tdcp"].downweighted <= np.count_nonzero(res.tdcp.weight[res.tdcp.valid] < 0.5)


def test_a_user_source_reports_through_the_same_interface(drive):
    from fgnlos.factors.base import LinearRowDiagnostics

    class Marker:
        """Reports the epoch's first two rows as its own (adds no factor)."""

        name = "marker"

        def add(self, ctx):
            ctx.report(LinearRowDiagnostics(self.name, "marker", ctx.rows[:2], ctx.graph.size()))

    table, wls, _ = drive
    res = run_graph_detailed(table, "fgo_window", None, init=wls, extra_sources=[Marker()])
    m = res.sources["marker"]
    assert (m.used, m.downweighted, m.rejected, m.excluded) == (2 * res.solution.solved.sum(), 0, 0, {})


def test_covariance_off_changes_no_position(drive):
    # the INS pre-pass runs its window without marginals: same states, no covariance
    table, wls, _ = drive
    on = run_graph_detailed(table, "fgo_window_cauchy", None, init=wls).solution
    off = run_graph_detailed(table, "fgo_window_cauchy", None, init=wls, covariance=False).solution
    np.testing.assert_array_equal(on.pos_ecef_m, off.pos_ecef_m)
    assert np.isfinite(on.cov_enu_m2[on.solved]).all() and np.isnan(off.cov_enu_m2).all()
