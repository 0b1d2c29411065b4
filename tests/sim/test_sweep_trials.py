"""`fgnlos sweep`: P_s per trial and its standard error beside Tables 6-7."""

import json

import numpy as np
import pytest

import fgnlos.sweep as sw
from fgnlos.sweep import JobResult, SweepJob, run_sweep, trial_ps, trial_ps_markdown


def _result(seed: int, det0, det1, ep, n_epochs: int = 4) -> JobResult:
    det0, det1 = np.asarray(det0, bool), np.asarray(det1, bool)
    return JobResult(SweepJob("table-6", "canyon1", seed, 10.0, (2.0,)), n_epochs, {}, (0.0, 2.0), [det0, det1],
                     np.ones(len(det0), bool), np.asarray(ep))  # truth: every row (P_s must not use it)


def _two_trials():
    # trial 1: epochs 0 (2 noise-free NLOS rows, 1 kept) and 1 (1 row, kept): P_s = (0.5 + 1) / 2 = 75 %
    # (a row NLOS only under noise, the last one, is not counted); trial 2: every row kept: 100 %
    a = _result(1, [1, 1, 0, 1, 0], [1, 0, 0, 1, 1], [0, 0, 0, 1, 1])
    b = _result(2, [1, 0, 1], [1, 0, 1], [0, 1, 2])
    return [a, b]


def test_trial_ps_by_hand():
    rows = trial_ps(_two_trials())
    assert [r["level"] for r in rows] == [0.0, 2.0]
    assert rows[0]["ps_pct"] == [100.0, 100.0] and rows[0]["std_pct"] == 0.0
    assert rows[1]["seeds"] == [1, 2]
    np.testing.assert_allclose(rows[1]["ps_pct"], [75.0, 100.0])
    assert rows[1]["mean_pct"] == pytest.approx(87.5)
    assert rows[1]["std_pct"] == pytest.approx(np.std([75.0, 100.0], ddof=1))
    assert rows[1]["se_pct"] == pytest.approx(np.std([75.0, 100.0], ddof=1) / np.sqrt(2))
    md = trial_ps_markdown(rows, {2.0: (99.07, 1.72)})
    assert "| 2 | 75.00 100.00 | 87.50 | 17.68 | 12.50 | 99.07 |" in md


def test_trial_without_noise_free_nlos_is_left_out():
    none = _result(3, [0, 0], [1, 0], [0, 1])
    rows = trial_ps([*_two_trials(), none])
    assert np.isnan(rows[1]["ps_pct"][2])
    assert rows[1]["mean_pct"] == pytest.approx(87.5)  # the two trials that have labels


def test_sweep_writes_per_trial_ps(tmp_path, monkeypatch):
    monkeypatch.setattr(sw, "run_jobs", lambda jobs, workers=2: _two_trials())
    md = run_sweep("table-6", tmp_path, trials=2, workers=1)
    assert "P_s vs own noise-free detection per trial (seeds 1, 2)" in md["table-6"]
    assert "| 2 | 75.00 100.00 | 87.50 |" in (tmp_path / "table_6.md").read_text()
    info = json.loads((tmp_path / "sweep_run.json").read_text())
    assert info["ps_by_trial"]["table-6"][1]["ps_pct"] == [75.0, 100.0]
    assert info["ps_by_trial"]["table-6"][1]["se_pct"] == pytest.approx(12.5)
