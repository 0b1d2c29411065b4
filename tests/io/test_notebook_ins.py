"""The INS/extension notebook runs on its short simulated drive and its height factor acts."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from tests.io.test_notebooks import _execute

DOCS = Path(__file__).resolve().parents[2] / "docs" / "extending.md"


@pytest.mark.slow
def test_ins_extension_notebook():
    text = _execute("ins_extension_height_factor.ipynb")
    rows = {m.group(1).strip(): (float(m.group(2)), float(m.group(3))) for m in
            re.finditer(r"^(\S.*?)\s+(-?\d+\.\d+)\s+([+-]\d+\.\d+)\s+\d+\.\d+$", text, re.M)}
    base, good, wrong = rows["fgo_window_ins"], rows["fgo_window_ins + height"], rows["fgo_window_ins + height 5 m wrong"]
    assert abs(good[1]) < 0.5 < abs(base[1])  # the street height removes the vertical error
    assert 4.0 < wrong[1] < 6.0  # and a height 5 m off moves the estimate up by about 5 m


def test_notebook_source_is_the_documented_one():
    import json

    nb = json.loads((Path(__file__).resolve().parents[2] / "notebooks" / "ins_extension_height_factor.ipynb").read_text())
    doc = next(b for b in re.findall(r"```python\n(.*?)```", DOCS.read_text(), re.S) if "class InsHeightSource" in b)
    cls = doc[doc.index("class InsHeightSource"):].strip()
    assert any(cls in "".join(c["source"]) for c in nb["cells"] if c["cell_type"] == "code")
