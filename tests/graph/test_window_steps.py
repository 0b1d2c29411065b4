"""WindowSteps (the fixed-lag loop paused): the epochs asked for hold run_graph_detailed's numbers, and only they are run."""

import numpy as np
import pytest

from fgnlos.graph import run_graph_detailed
from fgnlos.graph.estimators import WindowSteps
from fgnlos.sim.synthetic_ranges import simulate_ranges


@pytest.fixture(scope="module")
def table():
    return simulate_ranges(n_epochs=60, seed=5).table


@pytest.mark.parametrize("method", ["fgo_window", "fgo_window_huber"])
def test_asked_epochs_are_final_and_equal_to_the_full_run(table, method):
    full = run_graph_detailed(table, method, covariance=False)
    w = WindowSteps(table, method)
    for j in (0, 3, 4, 20):
        w.need(j)
        np.testing.assert_array_equal(w.pos[j], full.solution.pos_ecef_m[j])
        np.testing.assert_array_equal(w.vel[j], full.vel_ecef_mps[j])
        assert w.drift[j] == full.drift_sps[j]
        assert w.solved(j) and w.status(j) == ""
    # epoch 20 leaves the 10 s window when epoch 31 arrives: nothing later was run
    assert w._k == 30 and np.isnan(w.pos[25:]).all()
    w.need(59)
    np.testing.assert_array_equal(w.pos, full.solution.pos_ecef_m)


def test_only_a_window_method():
    with pytest.raises(ValueError, match="fgo_batch"):
        WindowSteps(simulate_ranges(n_epochs=5, seed=1).table, "fgo_batch")
