"""The graph estimators on the real UrbanNav TST 2019-04-28 drive (TOW 46701-47185).

Needs ../shared/data (the ``tst_dir`` fixture fails under CI=true, skips elsewhere).
About 4 s: reading the drive 2 s, snapshot 0.5 s, one robust window 1 s.
"""

import numpy as np

from fgnlos.evaluation.metrics import errors_against_truth
from fgnlos.graph import run_graph_detailed



def test_snapshot_reproduces_wls_on_every_epoch(drive):
    table, wls, _ = drive
    assert table.n_epochs == 485  # TOW 46701..47185, one epoch per second
    assert wls.solved.all()
    for init in (wls, None):  # from the WLS fixes (as the pipeline runs it) and from table.ref_pos_ecef_m
        r = run_graph_detailed(table, "fgo_snapshot", init=init)
        s = r.solution
        assert np.array_equal(s.solved, wls.solved)
        assert np.max(np.abs(s.pos_ecef_m - wls.pos_ecef_m)) < 1e-3  # 1 mm on EVERY epoch
        for sys in ("G", "C"):
            both = np.isfinite(wls.clock_m[sys])
            assert np.array_equal(np.isfinite(s.clock_m[sys]), both)
            assert np.max(np.abs(s.clock_m[sys][both] - wls.clock_m[sys][both])) < 1e-3
        assert np.array_equal(s.n_used, wls.n_used)
        assert np.all(s.status == "")


def test_robust_window_2d_rmse_within_10_percent_of_measured(drive):
    # Cauchy at its default 2.3849 sigma (eq. 12 sigmas), 10 s lag. Measured 2D RMSE
    # 7.80 m (WLS 24.07 m) and 2,148 pseudorange weights < 0.5, by
    #   fgnlos run configs/urbannav_tst_20190428.yaml --set methods=wls,fgo_window_cauchy
    # (2D RMSE column) and run_graph_detailed(...).row_weight here; bounds 10% above/around.
    table, wls, truth = drive
    r = run_graph_detailed(table, "fgo_window_cauchy", init=wls)
    s = r.solution
    assert s.solved.all()
    rms = lambda sol: float(np.sqrt(np.nanmean(errors_against_truth(sol, truth, 0.1).err_h_m ** 2)))
    assert abs(rms(wls) - 24.07) < 0.05
    assert rms(s) < 8.6
    # n_downweighted is the per-epoch count of pseudorange weights < 0.5 at the final estimate
    low = r.row_weight < 0.5
    assert 1930 <= low.sum() <= 2360
    assert np.array_equal(np.bincount(table.epoch_idx[low], minlength=table.n_epochs), s.n_downweighted)
