"""A LiDAR frame missing for several epochs: those epochs are solved without NLOS checks and flagged."""

import numpy as np

from fgnlos.config import load_config
from fgnlos.lidar.workers import nearest_frames
from fgnlos.pipeline import run_config
from fgnlos.run import NO_FRAME_STATUS


def test_nearest_frames_and_age():
    k, ok = nearest_frames([0.0, 1.0, 2.0, 5.0], [0.05, 0.6, 3.0, 4.95], 0.15)
    assert list(k) == [0, 1, 2, 3] and list(ok) == [True, False, False, True]


def test_missing_frames_are_flagged_not_silent(monkeypatch):
    import fgnlos.sim.drive as drive

    real = drive.simulate_drive

    def with_gap(params):
        sim = real(params)
        t = sim.lidar_times_s
        t0 = sim.epoch_time_s[5]
        t1 = sim.epoch_time_s[9]
        sim.lidar_times_s = t[(t < t0 - 0.5) | (t > t1 + 0.5)]  # scans of epochs 5..9 lost
        return sim

    monkeypatch.setattr(drive, "simulate_drive", with_gap)
    # frame-only perception: with the facade map (lidar.map_s) a lost frame is bridged by remembered walls
    cfg = load_config("configs/sim_canyon1.yaml", ["sim.duration_s=20", "methods=wls,wls_nc", "output.figures=false",
                                                   "lidar.map_s=0", "lidar.prior=wls"])
    res = run_config(cfg, None, progress=False)
    wls, nc = res.solutions
    gap = np.arange(5, 10)
    assert np.all(nc.solved[gap]) and np.all(nc.n_nlos[gap] == 0)
    assert all(nc.status[k] == NO_FRAME_STATUS for k in gap)
    others = np.setdiff1d(np.arange(len(nc.status)), gap)
    assert not any(nc.status[k] == NO_FRAME_STATUS for k in others)
    assert nc.n_nlos[others].sum() > 0  # detection works where frames exist
    assert all(s != NO_FRAME_STATUS for s in wls.status)  # plain WLS does not depend on LiDAR
