"""Fixtures of the graph tests."""

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.datasets import TST_2019
from fgnlos.pipeline import load_rinex_drive

from ..conftest import require_shared

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "urbannav_tst_20190428.yaml"


@pytest.fixture(scope="session")
def drive():
    """(table, wls, truth) of the real TST drive, read once per session.

    Goes through ``require_shared``, so it fails under CI=true and skips
    elsewhere when ../shared/data is missing.
    """
    require_shared(TST_2019)
    _, _, table, wls, truth = load_rinex_drive(load_config(CONFIG))
    return table, wls, truth


@pytest.fixture(scope="session")
def sim_clean():
    """(table, wls, drive) of the simulated canyon drive (60 s) with the true NLOS/multipath delays taken out: code noise only."""
    from fgnlos.drives import load_drive

    root = Path(__file__).resolve().parents[2]
    cfg = load_config(str(root / "configs/sim_canyon1.yaml"), ["sim.duration_s=60", "sim.seed=1", "output.figures=false"])
    d = load_drive(cfg, set(), progress=False)
    t = d.table
    pr = t.pseudorange_m - np.where(d.nlos_truth.kind != 0, np.nan_to_num(d.nlos_truth.delay_m), 0.0)
    return dataclasses.replace(t, pseudorange_m=pr), d.wls, d
