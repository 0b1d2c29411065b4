"""The one loop: wall_s is each method's own work, shared preprocessing is reported once; providers only when needed."""

import time

import numpy as np

from fgnlos.config import load_config
from fgnlos.pipeline import run_config

LEVER = "ins.imu_T_antenna=[[1,0,0,0.8],[0,1,0,-0.4],[0,0,1,1.2],[0,0,0,1]]"


SLOW_S = 1.5  # far above any method's own wall time on the 8 s drive (< 0.3 s measured), so a loaded machine does not fail it


def test_wall_s_excludes_shared_preprocessing(monkeypatch):
    import fgnlos.drives.sim as ds
    import fgnlos.sim.imu as simu

    real_perceive, real_imu = ds.perceive_drive, simu.simulate_imu

    def slow_perceive(*a, **k):
        time.sleep(SLOW_S)
        return real_perceive(*a, **k)

    calls = []

    def slow_imu(*a, **k):
        calls.append(1)
        time.sleep(SLOW_S)
        return real_imu(*a, **k)

    monkeypatch.setattr(ds, "perceive_drive", slow_perceive)
    monkeypatch.setattr(simu, "simulate_imu", slow_imu)
    cfg = load_config("configs/sim_canyon1.yaml", ["sim.duration_s=8", "lidar.source=truth", LEVER, "output.figures=false",
                                                    "methods=wls,wls_nc,fgo_window_nc_huber,fgo_window_ins_huber,fgo_window_ins_nc_huber"])
    m = run_config(cfg, None, progress=False).metrics
    pre = m["preprocess_s"]
    assert set(pre) == {"simulate_s", "perception_s", "apply_nlos_s", "imu_s"}
    assert pre["perception_s"] >= SLOW_S and pre["imu_s"] >= SLOW_S
    assert len(calls) == 1  # one IMU for both INS methods (same lever arm and noise)
    for name, v in m["methods"].items():
        assert v["wall_s"] < SLOW_S, (name, v["wall_s"])
    assert m["sim"]["perception_s"] == round(pre["perception_s"], 3)


def test_no_provider_work_for_plain_methods(monkeypatch):
    import fgnlos.drives.sim as ds

    monkeypatch.setattr(ds, "perceive_drive", lambda *a, **k: (_ for _ in ()).throw(AssertionError("perceived for plain methods")))
    cfg = load_config("configs/sim_canyon1.yaml", ["sim.duration_s=5", "methods=wls,fgo_window_huber", "output.figures=false"])
    res = run_config(cfg, None, progress=False)
    assert set(res.metrics["preprocess_s"]) == {"simulate_s"} and "nlos" not in res.metrics
    assert all(np.all(s.n_nlos == 0) for s in res.solutions)


def test_perception_in_worker_processes_gives_the_same_facades():
    from fgnlos.drives.sim import load_sim, perceive_drive

    cfg = load_config("configs/sim_canyon1.yaml", ["sim.duration_s=6", "methods=wls_nc"])
    drive = load_sim(cfg, set(), progress=False)
    one, _ = perceive_drive(drive.source, drive.wls, cfg, progress=False)
    two, _ = perceive_drive(drive.source, drive.wls, {**cfg, "lidar": {**cfg["lidar"], "workers": 2}}, progress=False)
    assert len(one) == len(two) == 6 and sum(len(f.alpha_m) for f in one) > 0
    for a, b in zip(one, two):
        np.testing.assert_array_equal(a.e_enu_m, b.e_enu_m)
        np.testing.assert_array_equal(a.alpha_m, b.alpha_m)


def test_ins_methods_report_their_factor_rows():
    # an INS method's metrics carry its sources' row counts, like a GNSS graph method's: the same
    # pseudorange rows of the same 8 s drive enter both (the INS one through its lever-arm source)
    cfg = load_config("configs/sim_canyon1.yaml", ["sim.duration_s=8", LEVER, "output.figures=false",
                                                    "methods=fgo_window_huber,fgo_window_ins_huber"])
    m = run_config(cfg, None, progress=False).metrics["methods"]
    gnss, ins = (m[k]["factor_rows"]["sources"] for k in ("fgo_window_huber", "fgo_window_ins_huber"))
    assert ins["pseudorange_arm"]["used"] == gnss["pseudorange"]["used"] > 0
    assert ins["doppler"]["used"] > 0
