"""Write the stored per-epoch positions that ``test_stored_outputs.py`` compares every method against.

The reference pins what the estimators compute, so a restructuring of the
estimator core (factors, loops, containers) can be shown to change no
position by more than 1e-6 m. Regenerate it only for a deliberate change of
a method's result, and say which methods moved and why in the commit.

Run: PYTHONPATH=. .venv/bin/python tests/reference/make_reference.py
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
ROOT = HERE.parents[1]
OUT = HERE / "positions.npz"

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
    np.savez_compressed(OUT, **arrays)
    print(f"wrote {OUT} ({OUT.stat().st_size} bytes)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
