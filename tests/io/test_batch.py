"""fgnlos batch: the same table with 1 worker, 2 workers and a Dask LocalCluster."""

from __future__ import annotations

import importlib

import pytest

from fgnlos.batch import comparison_rows, expand_jobs, run_jobs, table_csv
from fgnlos.errors import ConfigError

SETS = ["sim.duration_s=5", "methods=wls,wls_nc,fgo_window_huber", "lidar.source=truth"]


@pytest.mark.slow
def test_twenty_drives_same_table_everywhere():
    jobs = expand_jobs(["configs/sim_canyon1.yaml"], SETS, "1-20")
    assert len(jobs) == 20 and jobs[19].overrides[-1] == "sim.seed=20"
    one = table_csv(comparison_rows(jobs, run_jobs(jobs, workers=1, progress=False)))
    two = table_csv(comparison_rows(jobs, run_jobs(jobs, workers=2, progress=False)))
    assert one == two
    assert one.count("\n") == 1 + 20 * 3
    import csv
    import io

    rows = list(csv.DictReader(io.StringIO(one)))
    assert len({r["dataset"] for r in rows}) == 20  # 20 distinct seeded drives
    assert all(r["epochs_truth"] == "5" for r in rows)
    dsk = table_csv(comparison_rows(jobs, run_jobs(jobs, workers=2, dask="local", progress=False)))
    assert dsk == one


@pytest.mark.slow
def test_dask_address_that_does_not_answer_is_one_line(capsys, tmp_path):
    from fgnlos.cli import main

    rc = main(["batch", "configs/sim_canyon1.yaml", "--dask", "tcp://127.0.0.1:9", "-q", "--out", str(tmp_path / "unused")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and "no Dask scheduler answers at tcp://127.0.0.1:9" in err[0]


def test_bad_batch_arguments():
    with pytest.raises(ConfigError, match="--seeds"):
        expand_jobs(["configs/sim_canyon1.yaml"], [], "a-b")
    with pytest.raises(ConfigError, match="--workers"):
        run_jobs([], workers=0, progress=False)


# ---- failures, validation before the first job, resume, dying workers

TINY = ["sim.duration_s=4", "methods=wls", "lidar.source=truth"]


def _missing_obs_config(tmp_path):
    p = tmp_path / "missing_obs.yaml"
    p.write_text(f"kind: rinex\ndata:\n  obs: {tmp_path / 'nope.obs'}\n  nav: [{tmp_path / 'nope.19n'}]\nmethods: [wls]\n")
    return p


def test_every_config_validated_before_the_first_job(tmp_path, capsys, monkeypatch):
    import fgnlos.batch as batch
    from fgnlos.cli import main

    bad = tmp_path / "broken.yaml"
    bad.write_text("kind: sim\nmethods: [wls, fgo_window_nc_huber_tdcp]\n")
    monkeypatch.setattr(batch, "run_job", lambda *a, **k: pytest.fail("a job ran before every config was checked"))
    rc = main(["batch", "configs/sim_canyon1.yaml", str(bad), "-q", "--out", str(tmp_path / "b")])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 2 and len(err) == 1 and str(bad) in err[0] and "fgo_window_nc_huber_tdcp" in err[0]
    assert not (tmp_path / "b").exists()


def test_failed_job_gets_its_row_others_kept_and_resume_skips_complete(tmp_path, capsys, monkeypatch):
    import csv

    import fgnlos.batch as batch
    from fgnlos.cli import main

    sim = tmp_path / "tiny_sim.yaml"
    sim.write_text("kind: sim\nsim: {preset: canyon1, seed: 1, duration_s: 4}\nmethods: [wls]\n")
    cfgs = [str(sim), str(_missing_obs_config(tmp_path))]
    out = tmp_path / "b"
    args = ["batch", *cfgs, "-q", "--out", str(out)]
    rc = main(args)
    capsys.readouterr()
    assert rc == 1
    rows = list(csv.DictReader(open(out / "batch.csv")))
    assert [(r["job"], r["method"], r["status"]) for r in rows] == [("0", "wls", "ok"), ("1", "", "failed")]
    assert "nope.obs: does not exist (config key 'data.obs')" in rows[1]["error"]
    jobs = batch.expand_jobs(cfgs)
    assert (out / "jobs" / jobs[0].key / "metrics.json").exists() and not (out / "jobs" / jobs[1].key).exists()
    ran = []
    real = batch.run_job
    monkeypatch.setattr(batch, "run_job", lambda job, **kw: ran.append(job.config) or real(job, **kw))
    rc = main(args + ["--resume"])
    capsys.readouterr()
    assert rc == 1 and ran == [cfgs[1]]  # the complete job is not run again, the failed one is
    assert list(csv.DictReader(open(out / "batch.csv"))) == rows


def die_on_seed_2(job, out_dir=None, figures=False):
    """A job whose worker process dies mid-job (module level: the workers import it)."""
    import os

    from fgnlos.batch import run_job

    if "sim.seed=2" in job.overrides:
        os._exit(3)
    return run_job(job, out_dir=out_dir, figures=figures)


@pytest.mark.parametrize("dask", [None, "local"])
def test_a_worker_that_dies_fails_only_its_job(dask, tmp_path):
    if dask:
        importlib.import_module("dask.distributed")  # a pinned dev dependency: missing is a failure
    jobs = expand_jobs(["configs/sim_canyon1.yaml"], TINY, "1-3")
    res = run_jobs(jobs, workers=2, dask=dask, progress=False, out_dir=tmp_path, runner=die_on_seed_2)
    assert "error" not in res[0] and "error" not in res[2]
    assert "worker process running this job died" in res[1]["error"]
    rows = comparison_rows(jobs, res)
    assert [r["status"] for r in rows] == ["ok", "failed", "ok"]
    assert res[0]["dataset"] == "sim-canyon1-seed1" and res[2]["dataset"] == "sim-canyon1-seed3"
