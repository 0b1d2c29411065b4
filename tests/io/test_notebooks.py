"""The notebooks run (nbclient) on their small default inputs, so they cannot rot."""

from __future__ import annotations

from pathlib import Path

import nbclient
import nbformat
import pytest

from tests.conftest import require_shared

NB_DIR = Path(__file__).resolve().parents[2] / "notebooks"


def _execute(name: str):
    nb = nbformat.read(NB_DIR / name, as_version=4)
    nbclient.NotebookClient(nb, timeout=120, kernel_name="python3", resources={"metadata": {"path": str(NB_DIR)}}).execute()
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", []))


@pytest.mark.slow
def test_snapshot_vs_windowed_notebook():
    require_shared("urbannav-hk-tst-20190428")
    text = _execute("snapshot_vs_windowed_tst.ipynb")
    assert "max |wls - fgo_snapshot|" in text and "fgo_window_huber" in text


@pytest.mark.slow
def test_paper_simulated_canyons_notebook():
    text = _execute("paper_simulated_canyons.ipynb")
    assert "wls_nc" in text and "precision" in text
