"""Every estimator path gives the per-epoch positions stored in ``positions_<kernel>.npz`` to 1e-6 m.

The stored positions were written by ``make_reference.py`` (its docstring
says when to regenerate), one file per OpenBLAS kernel family: the test
compares against the file of this process's kernel (:func:`make_reference.blas_kernel`)
to 1e-6 m. On a CPU whose kernel family has no file it compares against every
stored file to ``TOL_OTHER_KERNEL_M`` and says so: the robust iterations carry
the kernels' last-bit differences up to 1.8 mm (measured, make_reference doc),
so 1e-6 m would fail on arithmetic, not on code. The real drive needs
../shared/data; the simulated drive runs everywhere.
"""

from __future__ import annotations

import warnings

import numpy as np
import pytest

from tests.conftest import require_shared
from tests.reference import make_reference as ref

TOL_M = 1e-6
TOL_OTHER_KERNEL_M = 5e-3  # 2.8x the largest move measured between two kernel families (1.8 mm)


def _compare(want: dict, got: dict, tol_m: float) -> list[str]:
    bad = []
    for method, pos in want.items():
        new = got[method]
        same_solved = np.array_equal(np.isfinite(pos[:, 0]), np.isfinite(new[:, 0]))
        diff = np.nanmax(np.abs(new - pos)) if same_solved else np.inf
        if not diff <= tol_m:
            bad.append(f"{method}: max {diff:.3g} m" + ("" if same_solved else " (other epochs solved)"))
    return bad


def _stored(kernel: str, drive: str) -> dict:
    stored = np.load(ref.reference_path(kernel))
    return {k.split("/", 1)[1]: stored[k] for k in stored.files if k.startswith(drive + "/")}


@pytest.mark.slow
@pytest.mark.parametrize("drive", list(ref.DRIVES))
def test_positions_match_the_stored_reference(drive):
    if drive.startswith("tst"):
        require_shared("urbannav-hk-tst-20190428")
    if drive == "tst_map":
        require_shared("urbannav-hk-tst-buildings")
    kernels = ref.stored_kernels()
    assert kernels, "no stored reference (tests/reference/positions_<kernel>.npz)"
    kernel = ref.blas_kernel()
    got = ref.solve(drive)
    if kernel in kernels:
        want = _stored(kernel, drive)
        assert set(want) == set(ref.DRIVES[drive][1])
        bad = _compare(want, got, TOL_M)
        assert not bad, f"{drive} (OpenBLAS {kernel}): positions moved: " + "; ".join(bad)
        return
    warnings.warn(f"no stored reference for OpenBLAS kernel {kernel} (stored: {', '.join(kernels)}): "
                  f"compared to {TOL_OTHER_KERNEL_M} m")
    for k in kernels:
        want = _stored(k, drive)
        assert set(want) == set(ref.DRIVES[drive][1])
        bad = _compare(want, got, TOL_OTHER_KERNEL_M)
        assert not bad, f"{drive} (OpenBLAS {kernel} against the {k} reference): positions moved: " + "; ".join(bad)


def test_blas_kernel_is_named():
    # the reference file is chosen by this name: an unnamed kernel would always take the loose path
    kernel = ref.blas_kernel()
    assert kernel != "none" and all(c.isalnum() or c == "+" for c in kernel), kernel
