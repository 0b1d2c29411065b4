"""The fixed-lag window boundary has a time tolerance: 1e-7 s of jitter in epoch times does not change the window."""

import dataclasses

import numpy as np
import pytest

import fgnlos.graph.estimators as estimators
import fgnlos.graph.smoother as smoother
from fgnlos.graph import run_graph
from fgnlos.sim.synthetic_ranges import simulate_ranges


@pytest.fixture(scope="module")
def tables():
    # seconds of week (not 1.24e9 s, whose float spacing 2.4e-7 s would swallow the jitter)
    d = simulate_ranges(n_epochs=60, seed=3, t0_s=345600.0)
    t = d.table
    jitter = np.random.default_rng(0).choice([-1e-7, 1e-7], t.n_epochs)
    return t, dataclasses.replace(t, epoch_time_s=t.epoch_time_s + jitter)


@pytest.mark.parametrize("method", ["fgo_window", "fgo_window_huber"])
def test_jittered_epoch_times_give_the_exact_times_positions(tables, method):
    exact, jittered = tables
    d = np.nanmax(np.abs(run_graph(exact, method).pos_ecef_m - run_graph(jittered, method).pos_ecef_m))
    # what is left is the motion model's own dt change: up to 2e-7 s at 10 m/s, 2e-6 m (measured 9.5e-7 / 8.6e-7 m)
    assert d < 2e-6


def test_without_the_tolerance_the_window_changes_by_one_epoch(tables, monkeypatch):
    """The same comparison with no slack: epochs exactly one lag (10 s) older leave one update early or late."""
    monkeypatch.setattr(smoother, "LAG_TOLERANCE_S", 0.0)
    monkeypatch.setattr(estimators, "LAG_TOLERANCE_S", 0.0)
    exact, jittered = tables
    d = np.nanmax(np.abs(run_graph(exact, "fgo_window").pos_ecef_m - run_graph(jittered, "fgo_window").pos_ecef_m))
    assert d > 0.01  # measured 0.039 m
