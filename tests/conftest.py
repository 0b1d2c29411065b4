"""Shared fixtures. Tests needing ../shared/data fail under CI=true when it is
missing (never skip silently there) and skip elsewhere."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from fgnlos.datasets import LIDAR_FRAMES, TST_2019, shared_data_dir


def require_shared(*parts: str) -> Path:
    p = shared_data_dir().joinpath(*parts)
    if not p.exists():
        msg = f"shared data missing: {p} (set FGNLOS_DATA or place ../shared/data beside the checkout)"
        if os.environ.get("CI") == "true":
            pytest.fail(msg)
        pytest.skip(msg)
    return p


@pytest.fixture
def tst_dir() -> Path:
    return require_shared(TST_2019)


@pytest.fixture
def lidar_dir() -> Path:
    return require_shared(LIDAR_FRAMES)


@pytest.fixture
def shared_data():
    return require_shared
