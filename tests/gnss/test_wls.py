import numpy as np
import gtsam

from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.wls import solve_wls

from .synth import make_table


def test_exact_ranges_give_exact_fix_and_clocks():
    table, truth = make_table(n_epochs=3)
    sol = solve_wls(table)
    np.testing.assert_allclose(sol.pos_ecef_m, truth, atol=1e-4)
    np.testing.assert_allclose(sol.clock_m["G"], 1500.0, atol=1e-4)
    np.testing.assert_allclose(sol.clock_m["C"], -800.0, atol=1e-4)
    assert np.all(sol.n_used == 8) and np.all(sol.status == "")
    assert np.all((sol.hdop > 0.5) & (sol.hdop < 3))


def test_cold_start_from_earth_centre_converges():
    table, truth = make_table(n_epochs=2)
    sol = solve_wls(table, x0_ecef_m=np.zeros(3))
    np.testing.assert_allclose(sol.pos_ecef_m, truth, atol=1e-4)


def test_minimum_satellite_rule_counts_clock_states():
    # 5 satellites over two systems: 3 + 2 clocks = 5 states -> solvable; 4 -> not
    sats5 = [("G01", 10, 60), ("G02", 100, 40), ("G03", 200, 25), ("C01", 150, 50), ("C02", 300, 35)]
    sol = solve_wls(make_table(1, sats=sats5)[0])
    assert sol.solved[0]
    sol = solve_wls(make_table(1, sats=sats5[:4])[0])
    assert not sol.solved[0] and "too few satellites: 4 usable for 5 states" in sol.status[0]
    # GPS only: 4 satellites are enough, the absent BeiDou clock is pinned, not counted
    sol = solve_wls(make_table(1, sats=sats5[:3] + [("G04", 300, 70)])[0])
    assert sol.solved[0]


def test_unusable_rows_are_ignored():
    table, truth = make_table(n_epochs=1)
    table.pseudorange_m[0] += 500.0
    table.usable[0] = False
    sol = solve_wls(table)
    np.testing.assert_allclose(sol.pos_ecef_m[0], truth[0], atol=1e-4)
    assert sol.n_used[0] == 7


def test_range_model_matches_gtsam_pseudorange_factor():
    """The Sagnac term is where GTSAM puts it: same residual to 1e-6 m."""
    rx = np.array([-2418000.0, 5385000.0, 2405000.0])
    sp = np.array([-12000000.0, 18000000.0, 15000000.0])
    r, _ = geometric_range(sp, rx)
    pr = r + 123.0
    f = gtsam.PseudorangeFactor(0, 1, pr, sp, 0.0, gtsam.noiseModel.Isotropic.Sigma(1, 1.0))
    v = gtsam.Values()
    v.insert(0, gtsam.Point3(*rx))
    v.insert(1, 123.0 / 299792458.0)
    assert abs(f.unwhitenedError(v)[0]) < 1e-6
    assert abs(r - np.linalg.norm(sp - rx)) > 1.0  # the Sagnac term is really there


def test_nan_satellite_position_marked_usable_is_dropped():
    table, truth = make_table(n_epochs=1)
    table.sat_pos_ecef_m[2] = np.nan
    sol = solve_wls(table)
    np.testing.assert_allclose(sol.pos_ecef_m[0], truth[0], atol=1e-4)
    assert sol.n_used[0] == 7
