"""TDCP on the real UrbanNav TST 2019-04-28 drive (TOW 46701-47185), GPS+BeiDou.

Needs ../shared/data (``tst_dir`` fails under CI=true, skips elsewhere). About 3 s.
"""

import numpy as np

from fgnlos.evaluation.metrics import errors_against_truth
from fgnlos.gnss.cycle_slip import detect_slips
from fgnlos.graph import run_graph_detailed



def _rms_h(sol, truth):
    return float(np.sqrt(np.nanmean(errors_against_truth(sol, truth, 0.1).err_h_m ** 2)))


def test_slip_counts_and_tdcp_coverage(drive):
    table, wls, _ = drive
    s = detect_slips(table).summary(table)
    # measured: 2,937 valid satellite pairs of 7,452; 264 of 484 epoch pairs; phase missing on 3,501
    assert s["epoch_pairs"] == 484
    assert 250 <= s["epoch_pairs_with_tdcp"] <= 280
    assert 2800 <= s["sat_pairs_with_tdcp"] <= 3050
    c = s["causes"]
    assert c["lli"] > 150 and c["doppler"] > 20 and c["half_cycle"] > 30 and c["no_code"] == 0
    assert sum(c.values()) == len(table.epoch_idx)


def test_window_tdcp_cauchy_beats_the_best_window_and_the_10m_target(drive):
    table, wls, truth = drive
    r = run_graph_detailed(table, "fgo_window_tdcp_cauchy", init=wls)
    assert r.solution.solved.all()
    rms = _rms_h(r.solution, truth)
    # measured 6.65 m (fgo_window_cauchy 7.80 m, wls 24.07 m) by
    #   fgnlos run configs/urbannav_tst_20190428.yaml --set methods=wls,fgo_window_cauchy,fgo_window_tdcp_cauchy
    assert rms < 7.2
    assert r.tdcp_rows.sum() == r.tdcp.valid.sum()
