"""fgo_batch_ins: the INS state model in the whole-drive graph (one LM over all epochs, the window's factors)."""

import numpy as np
import pytest

from fgnlos.ins import run_ins

from .helpers import exact_drive, imu_T_antenna, sim_imu


@pytest.fixture(scope="module")
def exact():
    sim, table = exact_drive(45.0)
    imu, _ = sim_imu(sim, imu_T_antenna(), noise=None, flat_gravity=True)
    p = {"imu_T_antenna": imu_T_antenna(), "use_doppler": False}
    runs = {m: run_ins(table, m, imu, p, nav_origin_ecef_m=sim.origin_ecef_m) for m in ("fgo_window_ins", "fgo_batch_ins")}
    return sim, runs


def test_batch_ins_on_exact_data_gives_truth_and_beats_the_window_at_the_start(exact):
    sim, runs = exact
    e = {m: np.linalg.norm(r.solution.pos_ecef_m - sim.pos_ecef_m, axis=1) for m, r in runs.items()}
    assert runs["fgo_batch_ins"].solution.solved.all()
    b, w = e["fgo_batch_ins"], e["fgo_window_ins"]
    # measured (this file): batch max first 10 s 0.131 m, later 0.0107 m, median 0.0096 m;
    # window 0.200 / 0.0248 / 0.0148 m. The start (heading not yet observed) is where the future helps most.
    assert np.max(b[:10]) < 0.145 and np.max(b[11:]) < 0.012 and np.median(b) < 0.0106
    assert np.max(b[:10]) < 0.8 * np.max(w[:10])


def test_batch_ins_sigmas_are_tighter_than_the_window_where_the_future_helps(exact):
    _, runs = exact
    sig = {m: np.sqrt(np.trace(r.solution.cov_enu_m2, axis1=1, axis2=2)) for m, r in runs.items()}
    b, w = sig["fgo_batch_ins"], sig["fgo_window_ins"]
    assert np.all(np.isfinite(b))
    q = b / w
    # An epoch more than the lag (10 s) before the end left the window before the window saw the future the
    # batch uses: its batch sigma is smaller (measured ratio 0.64-0.99, median of all epochs 0.855). The last
    # lag's epochs were reported at the drive's end with the same measurements: equal up to the linearisation
    # point (measured 1.01-1.019).
    assert np.all(q[:-11] < 1.0) and np.all(np.abs(q[-11:] - 1) < 0.03)
    assert np.median(q) == pytest.approx(0.855, abs=0.05)

def test_batch_ins_huber_is_at_least_as_accurate_as_the_window_on_sim_canyon1():
    """configs/sim_canyon1.yaml (240 s, NLOS, multipath, noisy MEMS IMU) with the reference lever arm."""
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config
    from tests.reference.make_reference import LEVER, ROOT

    methods = "fgo_window_ins_huber,fgo_batch_ins_huber"
    cfg = load_config(str(ROOT / "configs/sim_canyon1.yaml"),
                      ["sim.duration_s=240", "lidar.source=truth", "output.figures=false", LEVER, "methods=" + methods])
    m = run_config(cfg, None, progress=False).metrics["methods"]
    w, b = m["fgo_window_ins_huber"], m["fgo_batch_ins_huber"]
    assert b["epochs_solved"] == w["epochs_solved"] == 240
    # measured: horizontal RMSE batch 2.744 m, window 2.890 m; p95 4.37 / 5.34 m
    # (this test's run_config; the metrics.json of `fgnlos run configs/sim_canyon1.yaml --set <these>`)
    assert b["h_rmse_m"] <= w["h_rmse_m"]
    assert b["h_rmse_m"] < 3.0 and b["h_p95_m"] < 4.8
