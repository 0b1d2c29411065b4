"""fgo_window_ins: exact data -> truth, the lever arm is used, outages are bridged, bad input is refused."""

import numpy as np
import pytest

from fgnlos.errors import ConfigError, InputError
from fgnlos.ins import ImuData, run_ins

from .helpers import LEVER, exact_drive, imu_T_antenna, sim_imu


@pytest.fixture(scope="module")
def exact():
    sim, table = exact_drive(45.0)
    imu, _ = sim_imu(sim, imu_T_antenna(), noise=None, flat_gravity=True)
    return sim, table, imu


def _imu_err(res, sim):
    from fgnlos.sim.imu import body_pose_at

    pb, _ = body_pose_at(sim.trajectory, sim.epoch_time_s, imu_T_antenna())
    return np.linalg.norm(res.imu_pos_enu_m - pb, axis=1)


def test_perfect_imu_exact_gnss_gives_truth(exact):
    sim, table, imu = exact
    r = run_ins(table, "fgo_window_ins", imu, {"imu_T_antenna": imu_T_antenna(), "use_doppler": False}, nav_origin_ecef_m=sim.origin_ecef_m)
    assert r.solution.solved.all()
    e = np.linalg.norm(r.solution.pos_ecef_m - sim.pos_ecef_m, axis=1)
    # start-up from rest: tilt/yaw unobservable until the car moves (first ~10 s: < 0.3 m)
    assert np.max(e[:10]) < 0.3 and np.max(e[11:]) < 0.03 and np.median(e) < 0.02
    assert np.median(_imu_err(r, sim)) < 0.05


def test_wrong_lever_arm_sign_is_worse(exact):
    sim, table, imu = exact
    wrong = imu_T_antenna(-LEVER)
    good = run_ins(table, "fgo_window_ins", imu, {"imu_T_antenna": imu_T_antenna(), "use_doppler": False}, nav_origin_ecef_m=sim.origin_ecef_m)
    bad = run_ins(table, "fgo_window_ins", imu, {"imu_T_antenna": wrong, "use_doppler": False}, nav_origin_ecef_m=sim.origin_ecef_m)
    # the IMU state is off by twice the lever arm (2 * 1.5 m) with the wrong sign
    assert np.median(_imu_err(bad, sim)) == pytest.approx(2 * np.linalg.norm(LEVER), abs=0.1)
    assert np.median(_imu_err(good, sim)) < 0.05


def test_outage_with_two_satellites_is_bridged():
    import sys
    from pathlib import Path

    sys.path.insert(0, str(Path(__file__).resolve().parents[2] / "benchmarks"))
    from bench_ins import FIRST_PASS, outage_table

    from fgnlos.ins import ImuNoise

    sim, table = exact_drive(60.0, seed=2)
    table.pseudorange_m = table.pseudorange_m + sim.labels.noise_m  # noisy (2 m, heavy-tailed) but unbiased GNSS
    table.doppler_hz = sim.ranges.doppler_hz.copy()  # the simulation's Doppler (0.1 Hz noise)
    t, out = outage_table(table, 20.0, 25.0, keep=2)  # a GPS and a BeiDou satellite left
    imu, _ = sim_imu(sim, imu_T_antenna(), noise=ImuNoise(), seed=2)
    r = run_ins(t, "fgo_window_ins", imu, {"imu_T_antenna": imu_T_antenna()}, nav_origin_ecef_m=sim.origin_ecef_m)
    assert r.solution.solved.all()  # no missing epochs
    e = np.linalg.norm(r.solution.pos_ecef_m - sim.pos_ecef_m, axis=1)
    # measured 3.78 m max (seeds 1-3: 4.71 / 3.78 / 1.47 m); the first pass's settings drift 10.67 m here
    assert np.max(e[out]) < 5.0
    assert np.max(e[~out][2:]) < 5.0  # code noise of the canyon (weak signals) with sigma_m = 1
    old = run_ins(t, "fgo_window_ins", imu, {"imu_T_antenna": imu_T_antenna(), **FIRST_PASS}, nav_origin_ecef_m=sim.origin_ecef_m)
    e_old = np.linalg.norm(old.solution.pos_ecef_m - sim.pos_ecef_m, axis=1)
    assert np.max(e_old[out]) > 2.0 * np.max(e[out])


def test_standstill_and_levelling():
    """At a stop the ZUPT pins the velocity; at a moving start the levelling finds roll/pitch (truth 0) to mrad."""
    sim, table = exact_drive(45.0)
    table.doppler_hz = sim.ranges.doppler_hz.copy()
    imu, tr = sim_imu(sim, imu_T_antenna(), noise=None, flat_gravity=True)
    r = run_ins(table, "fgo_window_ins", imu, {"imu_T_antenna": imu_T_antenna()}, nav_origin_ecef_m=sim.origin_ecef_m)
    _, _, speed = sim.trajectory.at(sim.epoch_time_s)
    stop = np.flatnonzero(speed < 1e-6)[2:-2]
    assert len(stop) > 10
    assert np.max(np.linalg.norm(r.vel_enu_mps[stop], axis=1)) < 0.02
    # the car accelerates at 1 m/s^2 from the first epoch: a naive atan2 levelling would be 0.1 rad off in pitch
    assert abs(r.roll_rad[0]) < 5e-3 and abs(r.pitch_rad[0]) < 5e-3


def test_bad_inputs(exact):
    sim, table, imu = exact
    with pytest.raises(ConfigError, match=r"config key 'ins.imu_T_antenna': missing extrinsic"):
        run_ins(table, "fgo_window_ins", imu, {})
    with pytest.raises(ConfigError, match=r"'ins.imu_T_antenna': not a rigid transform"):
        run_ins(table, "fgo_window_ins", imu, {"imu_T_antenna": np.ones((4, 4))})
    with pytest.raises(ConfigError, match=r"'ins.lag_sec': unknown key"):
        run_ins(table, "fgo_window_ins", imu, {"imu_T_antenna": np.eye(4), "lag_sec": 5})
    with pytest.raises(ConfigError, match=r"unknown suffix 'foo'"):
        run_ins(table, "fgo_window_ins_foo", imu, {"imu_T_antenna": np.eye(4)})
    with pytest.raises(ConfigError, match=r"'ins.gnc_loss': expected one of gm, tls, got 'l2'"):
        run_ins(table, "fgo_batch_ins_gnc", imu, {"imu_T_antenna": np.eye(4), "gnc_loss": "l2"})
    with pytest.raises(ConfigError, match=r"'ins.gnc': unknown key"):  # set by the method name only
        run_ins(table, "fgo_batch_ins", imu, {"imu_T_antenna": np.eye(4), "gnc": True})
    with pytest.raises(InputError, match=r"IMU rate is 100.0 Hz but the config says ins.imu_rate_hz = 200"):
        run_ins(table, "fgo_window_ins", imu, {"imu_T_antenna": np.eye(4), "imu_rate_hz": 200})
    t = imu.time_s.copy()
    t[50], t[51] = t[51], t[50]
    with pytest.raises(InputError, match=r"IMU time goes back at sample 51"):
        run_ins(table, "fgo_window_ins", ImuData(t, imu.accel_mps2, imu.gyro_radps), {"imu_T_antenna": np.eye(4)})
    late = ImuData(imu.time_s + 1e4, imu.accel_mps2, imu.gyro_radps)
    with pytest.raises(InputError, match=r"does not overlap the GNSS epochs"):
        run_ins(table, "fgo_window_ins", late, {"imu_T_antenna": np.eye(4)})
