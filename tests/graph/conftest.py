"""Fixtures of the graph tests."""

from pathlib import Path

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
