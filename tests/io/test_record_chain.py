"""Round trip of the whole chain: the in-memory simulated run and the recording (folder, and bag -> bag2drive)
give the same per-epoch positions for wls, wls_nc_reflector, fgo_window_nc_reflector_huber, fgo_window_ins_huber.

The recorded side is built here from the readers alone (fgnlos.io.recording + the RINEX path), so the test
says whether the files carry everything the in-memory run uses.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config

ROOT = Path(__file__).resolve().parents[2]
METHODS = ["wls", "wls_nc_reflector", "fgo_window_nc_reflector_huber", "fgo_window_ins_huber"]
LEVER = [[1.0, 0.0, 0.0, 0.2], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.1], [0.0, 0.0, 0.0, 1.0]]
SETS = ["sim.duration_s=20", "methods=" + ",".join(METHODS), f"ins.imu_T_antenna={LEVER}"]


def recorded_chain(rcfg: dict, workers: int = 1) -> dict:
    """Solutions of METHODS from a recorded drive's files (the loop of the in-memory run, on providers)."""
    import pymap3d

    from fgnlos.config import dataclass_from_dict
    from fgnlos.graph import run_graph
    from fgnlos.gnss.wls import WlsParams, solve_wls
    from fgnlos.ins.estimator import run_ins
    from fgnlos.ins.params import ins_params
    from fgnlos.io.recording import facades_per_epoch, heading_source, open_frames, read_imu
    from fgnlos.lidar.heights import load_height_list
    from fgnlos.lidar.perception import PerceptionParams
    from fgnlos.nlos import NlosParams, apply_nlos
    from fgnlos.pipeline import load_rinex_drive

    obs, _nav, table, wls, _truth = load_rinex_drive(rcfg)
    li = rcfg["lidar"]
    fr = open_frames(li["frames"], li["body_T_lidar"], li.get("topic", "/velodyne_points"),
                     gnss_span_s=(table.epoch_time_s[0], table.epoch_time_s[-1]))
    heading = heading_source(li["heading"], rcfg["data"]["truth"], li.get("heading_file"))
    prior, last = np.empty((table.n_epochs, 3)), obs.approx_pos_ecef_m
    for k in range(table.n_epochs):  # Algorithm 2's prior: the previous fix
        last = wls.pos_ecef_m[k] if wls.solved[k] else last
        prior[k] = last
    fac = facades_per_epoch(fr, table.epoch_time_s, heading, prior,
                            dataclass_from_dict(PerceptionParams, li.get("params") or {}, "lidar.params"),
                            load_height_list(li["height_list"]), float(li.get("max_age_s", 0.15)), workers=workers)
    ncfg = dict(rcfg["nlos"])
    mode = ncfg.pop("mode", "skyplot")
    refl = apply_nlos(table, fac, "reflector", NlosParams.from_dict(ncfg, prefix="nlos"), mode=mode).table
    ins = dict(rcfg["ins"])
    imu = read_imu(ins.pop("imu"), ins.pop("imu_rate_hz"), ins.pop("body_T_imu"))
    origin = np.array(pymap3d.geodetic2ecef(*ins.pop("nav_origin_llh")))
    return {"wls": wls,
            "wls_nc_reflector": solve_wls(refl, WlsParams(max_gdop=float(rcfg["gnss"]["max_gdop"])), method="wls_nc_reflector"),
            "fgo_window_nc_reflector_huber": run_graph(refl, "fgo_window_huber", rcfg.get("graph") or {}, init=wls),
            "fgo_window_ins_huber": run_ins(table, "fgo_window_ins_huber", imu, ins_params("fgo_window_ins_huber", ins),
                                            init=wls, nav_origin_ecef_m=origin).solution}


def _assert_same(mem, rec, tol_m=0.01):
    worst = {}
    for s in mem.solutions:
        a, b = s.pos_ecef_m, rec[s.method].pos_ecef_m
        assert np.array_equal(np.isfinite(a[:, 0]), np.isfinite(b[:, 0])), s.method
        d = np.linalg.norm(a - b, axis=1)
        worst[s.method] = float(np.nanmax(d))
    assert max(worst.values()) < tol_m, worst
    return worst


@pytest.mark.parametrize("name", ["sim_canyon1", "sim_canyon2"])
def test_inmemory_and_recorded_folder_agree(name, tmp_path):
    from fgnlos.pipeline import run_config
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / f"{name}.yaml", SETS)
    rec = record_drive(cfg, tmp_path / "rec", progress=False)
    mem = run_config(cfg, None, progress=False)
    assert [s.method for s in mem.solutions] == METHODS
    assert sum(int(a.n_corrected.sum()) for a in mem.extras["applied"].values()) > 0  # NLOS corrections happen
    chain = recorded_chain(load_config(rec.config))
    worst = _assert_same(mem, chain)
    # `fgnlos run drive.yaml`: the one loop on the recorded drive's providers gives the readers' chain exactly
    run = run_config(load_config(rec.config, ["methods=" + ",".join(METHODS)]), None, progress=False)
    for s in run.solutions:
        np.testing.assert_allclose(s.pos_ecef_m, chain[s.method].pos_ecef_m, rtol=0, atol=1e-6, err_msg=s.method)
    # measured on 30 s (canyon1): wls 2.9 mm, wls_nc_reflector 3.4 mm, window 0.8 mm, ins 0.6 mm (1 mm code resolution)
    assert worst["wls"] > 0.0  # the comparison sees the rounding: it compares two different computations


def test_inmemory_and_recorded_bag_agree(tmp_path):
    """record --bag -> bag2drive -> the same positions (the user passes the sim job's settings with --set)."""
    from fgnlos.io.bag_drive import BagDriveParams, bag_to_drive
    from fgnlos.pipeline import run_config
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml", SETS)
    rec = record_drive(cfg, tmp_path / "rec", bag=True, progress=False)
    d = bag_to_drive(rec.bag, tmp_path / "drive", BagDriveParams(span="bag"))
    folder = load_config(rec.config)
    bcfg = load_config(d.config)
    for sec in ("gnss", "nlos", "graph"):
        bcfg[sec] = folder[sec]
    bcfg["ins"]["nav_origin_llh"] = folder["ins"]["nav_origin_llh"]
    assert bcfg["ins"]["imu_T_antenna"] == LEVER  # from extrinsic.yaml beside the bag
    # the frames bag2drive extracted, perceived in two worker processes
    _assert_same(run_config(cfg, None, progress=False), recorded_chain(bcfg, workers=2))
