"""fgnlos batch: the same table with 1 worker, 2 workers and a Dask LocalCluster."""

from __future__ import annotations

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
