"""Round trip of the whole chain through the run loop: ``fgnlos run sim config`` (in memory) and
``fgnlos run DIR/drive.yaml`` (the recording: folder, and bag -> bag2drive) give the same per-epoch positions
for wls, wls_nc_reflector, fgo_window_nc_reflector_huber and fgo_window_ins_huber.

The only differences allowed are the file resolutions (RINEX code 1 mm, phase 0.001 cycle, Doppler 0.001 Hz);
the PCD frames are the simulator's float32 points, bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config

ROOT = Path(__file__).resolve().parents[2]
METHODS = ["wls", "wls_nc_reflector", "fgo_window_nc_reflector_huber", "fgo_window_ins_huber"]
LEVER = [[1.0, 0.0, 0.0, 0.2], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.1], [0.0, 0.0, 0.0, 1.0]]
# frame-by-frame perception with heights at the WLS fix: a recording carries no odometer for the
# facade map (lidar.map_s) or the window prior, which the simulated presets turn on
SETS = ["sim.duration_s=20", "methods=" + ",".join(METHODS), f"ins.imu_T_antenna={LEVER}", "output.figures=false",
        "lidar.map_s=0", "lidar.prior=wls"]


def _run(cfg):
    from fgnlos.pipeline import run_config

    return {s.method: s for s in run_config(cfg, None, progress=False).solutions}


def _assert_same(mem: dict, rec: dict, tol_m: float = 0.01) -> dict:
    worst = {}
    for m in METHODS:
        a, b = mem[m].pos_ecef_m, rec[m].pos_ecef_m
        assert np.array_equal(np.isfinite(a[:, 0]), np.isfinite(b[:, 0])), m
        assert np.isfinite(a[:, 0]).sum() >= 15, m
        worst[m] = float(np.nanmax(np.linalg.norm(a - b, axis=1)))
    assert max(worst.values()) < tol_m, worst
    return worst


@pytest.mark.parametrize("name", ["sim_canyon1", "sim_canyon2"])
def test_inmemory_and_recorded_folder_agree(name, tmp_path):
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / f"{name}.yaml", SETS)
    rec = record_drive(cfg, tmp_path / "rec", progress=False)
    mem = _run(cfg)
    assert int(np.nansum(mem["wls_nc_reflector"].n_corrected)) > 0  # NLOS corrections happen on both sides
    worst = _assert_same(mem, _run(load_config(rec.config, ["methods=" + ",".join(METHODS)])))
    # measured on 30 s canyon1: wls 3.0 mm, wls_nc_reflector 3.7 mm, window 1.4 mm, ins 1.4 mm (1 mm code steps)
    assert worst["wls"] > 0.0  # two different computations: the code rounding shows


def test_inmemory_and_recorded_bag_agree(tmp_path):
    """record --bag -> bag2drive -> run: the user passes the sim job's settings with --set."""
    from fgnlos.io.bag_drive import BagDriveParams, bag_to_drive
    from fgnlos.sim.record import record_drive

    # a noisy INS yaw: the bag's INSPVAX carries the true heading, the INS heading travels in heading.csv beside it
    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml", SETS + ["sim.noise.yaw_deg=0.5"])
    rec = record_drive(cfg, tmp_path / "rec", bag=True, progress=False)
    d = bag_to_drive(rec.bag, tmp_path / "drive", BagDriveParams(span="bag"))
    folder = load_config(rec.config)
    bcfg = load_config(d.config, ["methods=" + ",".join(METHODS), "lidar.workers=2"])  # frames in two processes
    for sec in ("gnss", "nlos", "graph"):
        bcfg[sec] = folder[sec]
    bcfg["ins"]["nav_origin_llh"] = folder["ins"]["nav_origin_llh"]
    assert bcfg["ins"]["imu_T_antenna"] == LEVER  # from the extrinsic.yaml beside the bag
    assert bcfg["lidar"]["frames"].endswith("lidar/index.csv")  # the PCD folder bag2drive extracted
    assert bcfg["lidar"]["heading_file"] == str((tmp_path / "rec" / "heading.csv").resolve())
    _assert_same(_run(cfg), _run(bcfg))
