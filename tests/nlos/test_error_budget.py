"""The fix's error budget (fgnlos.nlos.diagnosis.fix_error_budget, fgnlos.budget_study).

Figures of the simulated drive below measured by
  PYTHONPATH=. .venv/bin/python -m fgnlos.budget_study --canyons canyon1 --seeds 1 --set sim.duration_s=30
(wls 15.00 m; wls_nc_reflector as run 7.13, exact corrections 4.05, everything exact 3.13 m; with
``--set nlos.shortfall_weight=0``, before the delay-shortfall mixture: 6.41, 3.62, 3.12 m -- this
30 s is one of the drives it makes worse).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from nlos_scenes import deg, range_table, walls

from fgnlos.nlos import NlosParams, apply_nlos
from fgnlos.nlos.diagnosis import BUDGET_TERMS, budget_delays, fix_error_budget

# street along north, west wall x = -10 (top 40 m), east wall x = +12 (top 15 m), as perception
# hands them (with their uncertainty, so a row no facade reflects gets the 'paper' fallback)
STREET = walls(((-10, -20), (-10, 100), 40), ((12, -30), (12, 30), 15))
STREET = replace(STREET, end_sigma_m=np.full((2, 2), 0.5), top_sigma_m=np.full(2, 0.5))
# LOS, LOS, reflected off the west wall, behind the west wall with no reflection path, LOS
AZ, EL, CN0 = [0, 180, 90, 270, 45], [60, 50, 30, 25, 60], [40, 40, 30, 30, 40]


def street_applied():
    t = range_table(AZ, EL, CN0, ["G01", "G02", "G03", "G04", "C01"], [0] * 5, 1)
    a = apply_nlos(t, [STREET], "reflector", NlosParams(), mode="exact")
    assert a.reflector_idx[2] >= 0 and a.fallback.tolist() == [False, False, False, True, False]
    return t, a


def test_each_term_replaces_one_source_by_the_truth():
    _, a = street_applied()
    d0 = a.table.nlos.delay_m.copy()
    # truth: row 1 an NLOS row we missed (8 m), row 2 single (1 m longer than corrected), row 3 a 30 m double bounce
    kind = np.array([0, 1, 1, 2, 0])
    true = np.array([0.0, 8.0, d0[2] + 1.0, 30.0, 0.0])
    d = budget_delays(a, kind, true)
    assert list(d) == list(BUDGET_TERMS)
    np.testing.assert_array_equal(d["as_run"], d0)
    np.testing.assert_array_equal(d["exact_single_reflector"], [0, 0, d0[2] + 1.0, d0[3], 0])
    np.testing.assert_array_equal(d["exact_fallback"], [0, 0, d0[2], 30.0, 0])
    np.testing.assert_array_equal(d["exact_double_bounce"], d0)  # no row corrected by the double bounce
    np.testing.assert_array_equal(d["exact_corrections"], [0, 0, d0[2] + 1.0, 30.0, 0])
    np.testing.assert_array_equal(d["missed_corrected"], [0, 8.0, d0[2], d0[3], 0])
    np.testing.assert_array_equal(d["exact_all"], true)
    with pytest.raises(ValueError, match="4 kinds"):
        budget_delays(a, kind[:4], true)


def test_the_solver_sees_the_raw_pseudoranges_less_each_terms_delays():
    t, a = street_applied()
    kind = np.array([0, 1, 1, 2, 0])
    true = np.array([0.0, 8.0, 7.0, 30.0, 0.0])
    seen = {}

    def solve(tt):
        seen[len(seen)] = tt
        return float(np.sum(t.pseudorange_m - tt.pseudorange_m))  # the delay subtracted, summed

    out = fix_error_budget(a, kind, true, solve)
    d = budget_delays(a, kind, true)
    for term in BUDGET_TERMS:
        assert out[term] == pytest.approx(d[term].sum(), abs=1e-6)
    # weights and usable rows are the applied ones: the terms differ only in the delays
    for tt in seen.values():
        np.testing.assert_array_equal(tt.sigma_m, a.table.sigma_m)
        np.testing.assert_array_equal(tt.usable, a.table.usable)
    assert out["as_run"] == pytest.approx(a.table.nlos.delay_m.sum())


def test_budget_of_a_simulated_drive():
    from fgnlos.budget_study import drive_budget
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    root = Path(__file__).resolve().parents[2] / "configs"
    sets = ["sim.seed=1", "sim.duration_s=30"]
    b = drive_budget(load_config(root / "sim_canyon1.yaml", sets))["wls"]
    # 'as_run' is wls_nc_reflector itself, as the pipeline runs it
    m = run_config(load_config(root / "sim_canyon1.yaml", [*sets, "methods=[wls,wls_nc_reflector]"]), None, progress=False).metrics
    assert b["as_run"] == pytest.approx(m["methods"]["wls_nc_reflector"]["h_mean_m"], abs=1e-3)
    assert b["baseline"] == pytest.approx(m["methods"]["wls"]["h_mean_m"], abs=1e-3)
    assert b["baseline"] == pytest.approx(15.00, abs=0.01)
    # measured 4.05 m: exact delays on the rows we correct remove 43 % of the corrected fix's error
    assert b["exact_corrections"] <= 4.45
    # measured 3.13 m: with detection and correction both exact, the fix is down to LOS noise and multipath
    assert b["exact_all"] <= 3.4
    assert b["exact_all"] < b["exact_corrections"] < b["as_run"]


def test_study_refuses_bad_arguments_in_one_line(capsys):
    from fgnlos.budget_study import main

    for argv, what in ((["--canyons", "canyon9"], "canyon9 not among canyon1, canyon2"),
                       (["--seeds", "1,x"], "comma-separated integers, got '1,x'"),
                       (["--seeds", "1", "--canyons", "canyon1", "--set", "nlos.bogus=1"], "'nlos.bogus': unknown key")):
        with pytest.raises(SystemExit) as ex:
            main(argv)
        assert ex.value.code == 2
        err = capsys.readouterr()
        assert what in err.err and err.out == ""
        assert "Traceback" not in err.err and what in err.err.strip().splitlines()[-1]  # the error is one line
