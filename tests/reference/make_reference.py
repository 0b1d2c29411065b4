"""Write the stored per-epoch positions that ``test_stored_outputs.py`` compares every method against.

The reference pins what the estimators compute, so a restructuring of the
estimator core (factors, loops, containers) can be shown to change no
position by more than 1e-6 m. Regenerate it only for a deliberate change of
a method's result, and say which methods moved and why in the commit.

One file per OpenBLAS kernel family (``positions_<kernel>.npz``, :func:`blas_kernel`):
numpy's and scipy's OpenBLAS pick their kernels by CPU at load time, and the
robust and GNC iterations, which stop at a convergence threshold, carry the
last-bit differences of two kernel families into the positions: Haswell
(AVX2, chosen on AMD EPYC) against SkylakeX (AVX-512) moved fgo_snapshot_huber
by 1.8 mm on TST and 0.25 mm on sim_canyon1, fgo_window_tukey by 0.09 mm, the
GNC batches by 4-17 um (measured with OPENBLAS_CORETYPE on one AMD EPYC).
Regenerating writes the file of the machine's own kernel; write the others
with OPENBLAS_CORETYPE=SkylakeX (or Haswell) on a CPU that has the instructions.

Run: PYTHONPATH=. .venv/bin/python tests/reference/make_reference.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]


def blas_kernel() -> str:
    """The OpenBLAS kernel family of numpy and scipy in this process (e.g. 'Haswell', 'SkylakeX';
    two differing ones joined by '+')."""
    import numpy.linalg  # noqa: F401  (loads numpy's OpenBLAS)
    import scipy.linalg  # noqa: F401  (and scipy's)
    from threadpoolctl import threadpool_info

    arch = sorted({str(i.get("architecture")) for i in threadpool_info() if i.get("internal_api") == "openblas"})
    return "+".join(arch) or "none"


def reference_path(kernel: str) -> Path:
    """The stored positions computed with OpenBLAS kernel family ``kernel``."""
    return HERE / f"positions_{kernel}.npz"


def stored_kernels() -> list[str]:
    """Kernel families with a stored reference file."""
    return sorted(p.stem.split("_", 1)[1] for p in HERE.glob("positions_*.npz"))

# Every estimator path once: WLS, snapshot, window (each kernel family), batch (GNC), TDCP, map-aided
TST_METHODS = ["wls", "fgo_snapshot", "fgo_snapshot_huber", "fgo_window", "fgo_window_huber", "fgo_window_cauchy",
               "fgo_window_tukey", "fgo_batch", "fgo_batch_gnc", "fgo_window_tdcp_cauchy", "fgo_batch_tdcp_gnc"]
TST_MAP_METHODS = ["wls_ne", "fgo_window_ne_cauchy", "fgo_window_ne_tdcp_cauchy"]
# the simulated drive adds the NLOS (true facades, so perception work does not enter) and INS paths
SIM_METHODS = ["wls", "wls_ne", "wls_nc", "wls_nc_reflector", "fgo_snapshot_huber", "fgo_window_huber",
               "fgo_window_gemanmcclure", "fgo_window_dcs", "fgo_window_nc_huber", "fgo_window_nc_reflector_huber",
               "fgo_window_ne_huber", "fgo_batch_gnc", "fgo_batch_nc_gnc", "fgo_window_tdcp_huber",
               "fgo_window_ins", "fgo_window_ins_huber", "fgo_window_ins_nc_huber"]
SIM_SETS = ["sim.duration_s=60", "lidar.source=truth", "output.figures=false"]
LEVER = "ins.imu_T_antenna=[[1,0,0,0.8],[0,1,0,-0.4],[0,0,1,1.2],[0,0,0,1]]"

DRIVES = {
    "tst": ("configs/urbannav_tst_20190428.yaml", TST_METHODS, []),
    "tst_map": ("configs/urbannav_tst_20190428_map.yaml", TST_MAP_METHODS, []),
    "sim_canyon1": ("configs/sim_canyon1.yaml", SIM_METHODS, SIM_SETS + [LEVER]),
}


def solve(drive: str) -> dict[str, np.ndarray]:
    """{method: (n_epochs,3) ECEF positions [m], NaN where unsolved} of one reference drive."""
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    path, methods, sets = DRIVES[drive]
    cfg = load_config(str(ROOT / path), sets + ["methods=" + ",".join(methods), "output.figures=false"])
    res = run_config(cfg, None, progress=False)
    return {s.method: np.asarray(s.pos_ecef_m, float) for s in res.solutions}


def main() -> int:
    arrays = {}
    for drive in DRIVES:
        for method, pos in solve(drive).items():
            arrays[f"{drive}/{method}"] = pos
            print(f"{drive}/{method}: {np.isfinite(pos[:, 0]).sum()} epochs solved")
    out = reference_path(blas_kernel())
    np.savez_compressed(out, **arrays)
    print(f"wrote {out} ({out.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
