"""Shared fixtures. Tests needing ../shared/data, or a package of an optional
extra, fail under CI=true when it is missing (never skip silently there) and
skip elsewhere with the reason (listed at the end of the run: addopts -rs).
Packages the project pins (dependencies and the dev extra) are imported plainly.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fgnlos.datasets import LIDAR_FRAMES, TST_2019, shared_data_dir


def _missing(msg: str):
    if os.environ.get("CI") == "true":
        pytest.fail(msg)
    pytest.skip(msg)


def require_shared(*parts: str) -> Path:
    p = shared_data_dir().joinpath(*parts)
    if not p.exists():
        _missing(f"shared data missing: {p} (set FGNLOS_DATA or place ../shared/data beside the checkout)")
    return p


def require_optional(module: str, install: str):
    """Import ``module`` of an optional extra (not in the dev extra); ``install`` says how to get it."""
    import importlib

    try:
        return importlib.import_module(module)
    except ImportError as err:
        _missing(f"optional package {module} does not import ({err}); install it with: {install}")


def pytest_collection_modifyitems(config, items):
    """Long end-to-end tests (marker ``slow``) first, so that the two xdist workers
    of `make test` end together instead of one waiting for a long test started last."""
    items.sort(key=lambda item: item.get_closest_marker("slow") is None)


@pytest.fixture
def tst_dir() -> Path:
    return require_shared(TST_2019)


@pytest.fixture
def lidar_dir() -> Path:
    return require_shared(LIDAR_FRAMES)


@pytest.fixture
def shared_data():
    return require_shared
