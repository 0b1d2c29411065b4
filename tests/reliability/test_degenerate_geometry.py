"""Degenerate geometry: WLS (and the sliding window) flag what they cannot
solve instead of returning a silently wrong position."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.evaluation.outputs import solution_csv_text
from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.wls import WlsParams, solve_wls
from fgnlos.sim.synthetic_ranges import simulate_ranges
from tests.gnss.synth import make_table


def _err(sol, truth):
    return np.linalg.norm(sol.pos_ecef_m - truth, axis=1)


def _status_column(sol):
    rows = solution_csv_text([sol], None).splitlines()
    assert rows[0].split(",")[-1] == "status"
    return [r.rsplit(",", 1)[1] for r in rows[1:]]


def test_fewer_satellites_than_states():
    # 2 GPS + 2 BeiDou = 4 rows for 3 + 2 clocks; 3 GPS only = 3 rows for 4 states
    for sats, msg in (([("G01", 10, 60), ("G02", 100, 40), ("C01", 200, 30), ("C02", 300, 50)], "4 usable for 5 states"),
                      ([("G01", 10, 60), ("G02", 100, 40), ("G03", 200, 30)], "3 usable for 4 states")):
        table, _ = make_table(3, sats=sats)
        sol = solve_wls(table)
        assert not sol.solved.any()
        assert all(s == f"too few satellites: {msg}" for s in sol.status)
        assert _status_column(sol) == [f"too few satellites: {msg}"] * 3
    # exactly enough: 4 GPS for 4 states solves to the millimetre
    table, truth = make_table(2, sats=[("G01", 10, 60), ("G02", 100, 40), ("G03", 200, 30), ("G04", 300, 70)], clock_m={"G": 1500.0})
    sol = solve_wls(table)
    assert sol.solved.all() and np.max(_err(sol, truth)) < 1e-3


def test_all_satellites_excluded_as_nlos():
    table, _ = make_table(3)
    table.usable[:] = False  # what NLOS exclusion does when every satellite is NLOS
    sol = solve_wls(table, method="wls_ne")
    assert not sol.solved.any() and set(sol.status) == {"too few satellites: 0 usable for 3 states"}


def test_one_azimuth_sector_is_flagged_by_gdop():
    """Six satellites within 20 deg of azimuth: the fix is unusable and must say so."""
    sats = [(f"G0{i + 1}", 30 + 4 * i, 20 + 12 * i) for i in range(6)]  # azimuth 30..50 deg, elevation 20..80 deg
    table, truth = make_table(3, sats=sats, clock_m={"G": 100.0}, noise_m=1.0, seed=3)
    sol = solve_wls(table, WlsParams(max_gdop=30.0))
    assert not sol.solved.any()
    gd = [float(s.split()[1]) for s in sol.status]
    assert all(s.startswith("GDOP ") and s.endswith("above limit 30") for s in sol.status) and min(gd) > 30
    # the DOP is still reported (hdop column), so users see how bad it was
    assert np.all(sol.hdop > 100)
    assert all(r.startswith("GDOP ") for r in _status_column(sol))
    # with the limit lifted the same epochs solve, with metre-level noise amplified tenfold or more
    loose = solve_wls(table, WlsParams(max_gdop=1e9))
    assert loose.solved.all() and np.max(_err(loose, truth)) > 50.0


def test_receiver_clock_jump_of_1ms():
    d = simulate_ranges(n_epochs=80, seed=1, clock_jump_epoch=40)
    sol = solve_wls(d.table)
    assert sol.solved.all() and set(sol.status) == {""}
    assert np.max(_err(sol, d.pos_ecef_m)) < 15.0 and np.mean(_err(sol, d.pos_ecef_m)) < 4.0
    jump = np.diff(sol.clock_m["G"])[39]
    assert jump == pytest.approx(SPEED_OF_LIGHT_MPS * 1e-3, abs=15.0)  # 299,792 m, seen whole


def test_ten_minute_gap():
    t = 1.24e9 + np.r_[0:60, 660:720].astype(float)
    d = simulate_ranges(times_s=t, seed=1)
    sol = solve_wls(d.table)
    assert sol.solved.all() and np.mean(_err(sol, d.pos_ecef_m)) < 4.0
    np.testing.assert_array_equal(sol.epoch_time_s, t)


@pytest.mark.parametrize("case", ["clock_jump", "gap"])
def test_fgo_window_survives_clock_jump_and_gap(case):
    from fgnlos.graph import run_graph

    if case == "clock_jump":
        d = simulate_ranges(n_epochs=80, seed=1, clock_jump_epoch=40)
    else:
        d = simulate_ranges(times_s=1.24e9 + np.r_[0:60, 660:720].astype(float), seed=1)
    wls = solve_wls(d.table)
    sol = run_graph(d.table, "fgo_window", {}, init=wls)
    e = _err(sol, d.pos_ecef_m)
    assert sol.solved.all()
    # the smoother is at least as good as WLS and never jumps by the clock step
    assert np.max(e) < 6.0 and np.mean(e) < 0.6 * np.mean(_err(wls, d.pos_ecef_m))


def test_fgo_window_too_few_satellites_is_flagged():
    """Epochs 10-14 keep 3 satellites (fewer than the 4 states), 15-19 none.

    WLS refuses all ten. The window smoother solves them from its motion
    model: with 3 rows it reports n_used 3 (status '' = solved from
    measurements); with no rows it says so in the status (BRIDGED). Either
    way the position stays metre-level through the outage."""
    from fgnlos.graph import run_graph
    from fgnlos.graph.engine import BRIDGED

    d = simulate_ranges(n_epochs=40, seed=2)
    t = d.table
    keep_rows = np.ones(len(t.epoch_idx), bool)
    for e in range(10, 20):
        rows = np.nonzero(t.epoch_idx == e)[0]
        keep_rows[rows[3:] if e < 15 else rows] = False
    table = t.take(keep_rows)
    wls = solve_wls(table)
    assert wls.solved[:10].all() and wls.solved[20:].all() and not wls.solved[10:20].any()
    assert list(wls.status[10:20]) == ["too few satellites: 3 usable for 4 states"] * 5 + ["too few satellites: 0 usable for 3 states"] * 5
    sol = run_graph(table, "fgo_window", {}, init=wls)
    assert sol.solved.all()
    np.testing.assert_array_equal(sol.n_used[10:15], 3)
    assert list(sol.status[10:15]) == [""] * 5
    np.testing.assert_array_equal(sol.n_used[15:20], 0)
    assert list(sol.status[15:20]) == [BRIDGED] * 5
    assert set(sol.status[:10]) == set(sol.status[20:]) == {""}
    assert _status_column(sol)[15:20] == [BRIDGED] * 5  # and solution.csv carries it
    # measured (seed 2): 3-satellite epochs <= 2.40 m, bridged epochs <= 0.97 m, epochs 0-9 <= 2.49 m;
    # bounds about 10% above
    e = _err(sol, d.pos_ecef_m)
    assert np.max(e[10:15]) < 2.7 and np.max(e[15:20]) < 1.1 and np.max(e[:10]) < 2.75
    # the snapshot graph has no motion model: it refuses the same ten epochs and says why
    snap = run_graph(table, "fgo_snapshot", {}, init=wls)
    np.testing.assert_array_equal(snap.solved, wls.solved)
    assert all(s.startswith("too few satellites: 3 usable") for s in snap.status[10:15])
    assert all(s != "" for s in snap.status[15:20])
