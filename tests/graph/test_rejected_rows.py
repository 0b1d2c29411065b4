"""Rows used, down-weighted, rejected and excluded, per factor source: counts that add up and find injected outliers."""

import dataclasses

import numpy as np

from fgnlos.graph import run_graph_detailed
from fgnlos.graph.engine import REJECT_WEIGHT

N_OUTLIERS = 20
OUTLIER_M = 80.0  # 40 sigma at the median sigma (2.0 m) of the simulated rows


def outlier_rows(t):
    """One row (the 4th) in every other epoch with 8 or more usable rows: each epoch keeps a redundant fix."""
    valid = t.usable & np.isfinite(t.pseudorange_m)
    counts = np.bincount(t.epoch_idx[valid], minlength=t.n_epochs)
    eps = np.flatnonzero(counts >= 8)[5::2][:N_OUTLIERS]
    assert len(eps) == N_OUTLIERS
    return np.array([np.flatnonzero(valid & (t.epoch_idx == k))[3] for k in eps])


def test_injected_outliers_are_exactly_the_rejected_rows(sim_clean):
    table, wls, _ = sim_clean
    base = run_graph_detailed(table, "fgo_window_cauchy", None, init=wls)
    # measured: without outliers no row falls below the reject weight (smallest weight 0.33)
    assert base.sources["pseudorange"].rejected == 0
    rows = outlier_rows(table)
    pr = table.pseudorange_m.copy()
    pr[rows] += OUTLIER_M
    res = run_graph_detailed(dataclasses.replace(table, pseudorange_m=pr), "fgo_window_cauchy", None, init=wls)
    c = res.sources["pseudorange"]
    assert c.rejected == N_OUTLIERS
    np.testing.assert_array_equal(np.flatnonzero(res.row_weight < REJECT_WEIGHT), np.sort(rows))
    # rejected rows are a subset of the down-weighted ones (the solution's n_downweighted)
    assert N_OUTLIERS <= c.downweighted == res.solution.n_downweighted.sum()
    assert c.used == np.count_nonzero(res.row_used)


def test_excluded_rows_are_counted_by_cause_and_every_row_is_accounted_for(sim_clean):
    table, wls, _ = sim_clean
    rng = np.random.default_rng(0)
    usable = table.usable.copy()
    flag = table.nlos.flag.copy()
    cand = np.flatnonzero(usable)
    pick = rng.choice(cand, 12, replace=False)
    usable[pick] = False  # 7 rows masked (elevation / C/N0 / ephemeris), 5 excluded as NLOS
    flag[pick[:5]] = True
    pr = table.pseudorange_m.copy()
    nan_rows = rng.choice(np.setdiff1d(cand, pick), 3, replace=False)
    pr[nan_rows] = np.nan
    t = dataclasses.replace(table, usable=usable, pseudorange_m=pr, nlos=dataclasses.replace(table.nlos, flag=flag))
    before = run_graph_detailed(table, "fgo_window_huber", None, init=wls).sources
    after = run_graph_detailed(t, "fgo_window_huber", None, init=wls).sources
    b, a = before["pseudorange"].excluded, after["pseudorange"].excluded
    assert a.get("nlos_excluded", 0) - b.get("nlos_excluded", 0) == 5
    assert a.get("unusable", 0) - b.get("unusable", 0) == 7
    assert a.get("not_finite", 0) - b.get("not_finite", 0) == 3
    # every table row of the drive is either a pseudorange factor or excluded with a cause (60 epochs, all built)
    p = after["pseudorange"]
    assert p.used + p.n_excluded == len(t.epoch_idx)
    # the Doppler source accounts for every pseudorange row it saw
    d = after["doppler"]
    assert d.used + d.n_excluded == p.used
    assert d.excluded.get("chain_start", 0) > 0


def test_tdcp_accounts_for_every_row_on_the_real_drive(drive):
    table, wls, _ = drive  # the real TST drive (tests/graph/conftest.py)
    res = run_graph_detailed(table, "fgo_window_tdcp_cauchy", None, init=wls, per_row=False)
    s = res.sources
    n = len(table.epoch_idx)
    assert s["pseudorange"].used + s["pseudorange"].n_excluded == n
    assert s["tdcp"].used + s["tdcp"].n_excluded == n
    # the slip tests' causes are the pairs' own (fgnlos.gnss.cycle_slip.CAUSES)
    from fgnlos.gnss.cycle_slip import CAUSES

    causes = np.bincount(res.tdcp.cause, minlength=len(CAUSES))
    for i, name in enumerate(CAUSES[1:], 1):
        assert s["tdcp"].excluded.get(name, 0) <= causes[i]
    # measured on this drive: 2937 TDCP rows used, 3501 without phase, 204 loss-of-lock
    assert s["tdcp"].used == 2937 and s["tdcp"].excluded["no_phase"] == 3501 and s["tdcp"].excluded["lli"] == 204
    # every epoch its own chain (max_gap_s below the 1 s epoch step): no TDCP or Doppler row has a previous epoch
    brk = run_graph_detailed(table, "fgo_window_tdcp_cauchy", {"max_gap_s": 0.5}, init=wls, per_row=False).sources
    assert brk["tdcp"].used == 0 and brk["tdcp"].excluded["chain_break"] == np.count_nonzero(res.tdcp.valid) == 2937
    assert brk["tdcp"].n_excluded == n
    assert brk["doppler"].used == 0 and brk["doppler"].excluded == {"chain_start": s["pseudorange"].used}
