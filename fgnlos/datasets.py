"""Where the real data lives: ``../shared/data`` beside the checkout, or the
folder named by the environment variable ``FGNLOS_DATA``. Never committed."""

from __future__ import annotations

import os
from pathlib import Path

ENV_VAR = "FGNLOS_DATA"
TST_2019 = "urbannav-hk-tst-20190428"
LIDAR_FRAMES = "urbannav-hk-lidar-frames"


def shared_data_dir() -> Path:
    """Folder of the shared real data (may not exist)."""
    env = os.environ.get(ENV_VAR)
    if env:
        return Path(env)
    here = Path(__file__).resolve().parent.parent  # project root
    return (here / ".." / "shared" / "data").resolve()


def data_path(*parts: str) -> Path:
    return shared_data_dir().joinpath(*parts)
