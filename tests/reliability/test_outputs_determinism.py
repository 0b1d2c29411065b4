"""Atomic outputs, Ctrl-C, and byte-identical results of repeated runs."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

import fgnlos.evaluation.outputs as outputs
from fgnlos.cli import main
from fgnlos.config import load_config
from fgnlos.pipeline import RunResult, write_outputs
from tests.conftest import require_shared
from tests.gnss.synth import make_table

ROOT = Path(__file__).resolve().parents[2]


def _result():
    from fgnlos.gnss.wls import solve_wls

    table, _ = make_table(4)
    sol = solve_wls(table)
    metrics = {"dataset": "t", "epochs_truth": 0, "methods": {"wls": {"epochs_solved": 4, "wall_s": 0.0}}}
    return RunResult("t", [sol], {}, metrics, table, None)


def test_exception_mid_write_leaves_no_file_and_no_temp(tmp_path, monkeypatch):
    target = tmp_path / "metrics.json"
    real_fdopen = os.fdopen

    class Half:
        def __init__(self, fh):
            self.fh = fh

        def __enter__(self):
            return self

        def __exit__(self, *a):
            self.fh.close()

        def write(self, text):
            self.fh.write(text[: len(text) // 2])
            self.fh.flush()
            raise OSError(28, "No space left on device")

    monkeypatch.setattr(outputs.os, "fdopen", lambda fd, *a, **k: Half(real_fdopen(fd, *a, **k)))
    with pytest.raises(OSError):
        outputs.write_json(target, {"a": 1})
    assert not target.exists() and list(tmp_path.iterdir()) == []
    # an older complete file is left as it was, never half-overwritten
    monkeypatch.setattr(outputs.os, "fdopen", real_fdopen)
    outputs.write_json(target, {"old": True})
    monkeypatch.setattr(outputs.os, "fdopen", lambda fd, *a, **k: Half(real_fdopen(fd, *a, **k)))
    with pytest.raises(OSError):
        outputs.write_json(target, {"new": True})
    assert json.loads(target.read_text()) == {"old": True} and [p.name for p in tmp_path.iterdir()] == ["metrics.json"]


@pytest.mark.parametrize("exc", [RuntimeError("figure failed"), KeyboardInterrupt()])
def test_failure_before_metrics_leaves_no_metrics_json(tmp_path, monkeypatch, exc):
    import fgnlos.evaluation.figures as figures

    def boom(*a, **k):
        raise exc

    monkeypatch.setattr(figures, "plot_track", boom)
    cfg = load_config(None)
    with pytest.raises(type(exc)):
        write_outputs(tmp_path, cfg, _result())
    assert (tmp_path / "solution.csv").exists() and not (tmp_path / "metrics.json").exists()
    assert not [p for p in tmp_path.iterdir() if p.name.endswith(".tmp")]
    write_outputs(tmp_path, cfg, _result(), figures=False)
    assert json.loads((tmp_path / "metrics.json").read_text())["methods"]["wls"]["epochs_solved"] == 4


def test_ctrl_c_returns_130_and_says_what_was_written(tmp_path, monkeypatch, capsys):
    """Ctrl-C while the outputs are written: exit 130, one line naming the files already written."""
    import fgnlos.pipeline as pipeline

    def interrupted(cfg, out_dir, progress=True, written=None):
        # the run gets as far as solution.csv, then the user presses Ctrl-C
        written.append(Path(out_dir) / "solution.csv")
        raise KeyboardInterrupt

    monkeypatch.setattr(pipeline, "run_config", interrupted)
    cfg = tmp_path / "c.yaml"
    cfg.write_text("methods: [wls]\n")
    code = main(["run", str(cfg), "-q", "--out", str(tmp_path / "o")])
    err = capsys.readouterr().err
    assert code == 130 and err.count("\n") == 1 and "interrupted" in err
    assert "holds solution.csv" in err and "metrics.json was not written" in err
    assert "Traceback" not in err and not (tmp_path / "o" / "metrics.json").exists()


# Timings: the only fields allowed to differ between runs. The simulated drive's
# metrics.json carries two besides the conventions' wall_s (sim.perception_s,
# sim.simulate_s); see the report: they should share one name so they can be masked.
TIMING_KEYS = {"wall_s", "perception_s", "simulate_s", "preprocess_s"}


def _mask_wall(obj):
    """metrics.json with every timing removed."""
    if isinstance(obj, dict):
        return {k: _mask_wall(v) for k, v in obj.items() if k not in TIMING_KEYS}
    if isinstance(obj, list):
        return [_mask_wall(v) for v in obj]
    return obj


def _two_runs(tmp_path, config, sets):
    outs = []
    for k in range(2):
        out = tmp_path / f"run{k}"
        assert main(["run", str(config), "-q", "--out", str(out), "--set", "output.figures=false", *sum((["--set", s] for s in sets), [])]) == 0
        outs.append(out)
    a, b = ((o / "solution.csv").read_bytes() for o in outs)
    assert a == b and len(a) > 1000
    ma, mb = (json.loads((o / "metrics.json").read_text()) for o in outs)
    assert _mask_wall(ma) == _mask_wall(mb)
    # and the masked text is byte-identical too (key order, number formatting)
    assert json.dumps(_mask_wall(ma)) == json.dumps(_mask_wall(mb))
    return ma


def test_real_drive_is_deterministic(tmp_path, capsys):
    require_shared("urbannav-hk-tst-20190428", "COM3_190428_124409.obs")
    m = _two_runs(tmp_path, ROOT / "configs" / "urbannav_tst_20190428.yaml", [])
    assert m["methods"]["wls"]["epochs_solved"] == 485


def test_simulated_drive_is_deterministic(tmp_path, capsys):
    m = _two_runs(tmp_path, ROOT / "configs" / "sim_canyon1.yaml", ["sim.duration_s=30"])
    assert m["epochs_truth"] == 30 and "nlos" in m
