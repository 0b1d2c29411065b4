"""Every estimator path gives the per-epoch positions stored in ``positions.npz`` to 1e-6 m.

The stored positions were written by ``make_reference.py`` (its docstring
says when to regenerate). The real drive needs ../shared/data; the simulated
drive runs everywhere.
"""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import require_shared
from tests.reference import make_reference as ref

TOL_M = 1e-6


@pytest.mark.slow
@pytest.mark.parametrize("drive", list(ref.DRIVES))
def test_positions_match_the_stored_reference(drive):
    if drive.startswith("tst"):
        require_shared("urbannav-hk-tst-20190428")
    if drive == "tst_map":
        require_shared("urbannav-hk-tst-buildings")
    stored = np.load(ref.OUT)
    want = {k.split("/", 1)[1]: stored[k] for k in stored.files if k.startswith(drive + "/")}
    assert set(want) == set(ref.DRIVES[drive][1])
    got = ref.solve(drive)
    bad = []
    for method, pos in want.items():
        new = got[method]
        same_solved = np.array_equal(np.isfinite(pos[:, 0]), np.isfinite(new[:, 0]))
        diff = np.nanmax(np.abs(new - pos)) if same_solved else np.inf
        if not diff <= TOL_M:
            bad.append(f"{method}: max {diff:.3g} m" + ("" if same_solved else " (other epochs solved)"))
    assert not bad, f"{drive}: positions moved: " + "; ".join(bad)
