"""Simulated IMU physics, the CSV reader and the IMU input checks."""

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.ins import ImuData, ImuNoise, check_imu, read_imu_csv, write_imu_csv
from fgnlos.ins.imu import normal_gravity_mps2
from fgnlos.gnss.constants import OMEGA_EARTH_RADPS

from .helpers import imu_T_antenna, sim_imu


@pytest.fixture(scope="module")
def drive():
    from fgnlos.sim.drive import simulate_drive

    return simulate_drive({"preset": "canyon1", "seed": 1, "duration_s": 60.0})


def test_normal_gravity_values():
    assert normal_gravity_mps2(0.0, 0.0) == pytest.approx(9.7803253359, abs=1e-9)
    assert normal_gravity_mps2(np.pi / 2, 0.0) == pytest.approx(9.8321849378, abs=1e-6)
    # free-air gradient about -3.086e-6 s^-2
    assert normal_gravity_mps2(0.4, 1000.0) - normal_gravity_mps2(0.4, 0.0) == pytest.approx(-3.086e-3, abs=2e-5)


def test_perfect_imu_at_rest_and_yaw(drive):
    imu, truth = sim_imu(drive, imu_T_antenna(), noise=None)
    assert imu.rate_hz == pytest.approx(100.0, rel=1e-6)
    speed = np.linalg.norm(truth.vel_enu_mps, axis=1)
    rest = np.flatnonzero(speed < 1e-6)
    rest = rest[(rest > 10) & (rest < len(rest) + 10_000)]
    rest = rest[np.r_[False, np.diff(rest) == 1]]  # inside a stop, away from its edges
    assert len(rest) > 500  # the 20 s stop
    g = normal_gravity_mps2(np.deg2rad(drive.params.origin_lat_deg), drive.params.origin_height_m)
    # at rest: the accelerometer reads +g up (within the vertical deflection over the track), gyro the Earth rate
    assert np.median(imu.accel_mps2[rest, 2]) == pytest.approx(g, abs=2e-5)
    assert np.max(np.abs(imu.accel_mps2[rest, :2])) < 2e-3
    assert np.median(np.linalg.norm(imu.gyro_radps[rest], axis=1)) == pytest.approx(OMEGA_EARTH_RADPS, rel=1e-3)
    # integrated gyro z (minus the Earth rate's body z part) = the yaw change of the trajectory
    dyaw = np.sum(imu.gyro_radps[:, 2] - OMEGA_EARTH_RADPS * np.sin(np.deg2rad(drive.params.origin_lat_deg))) / imu.rate_hz
    assert dyaw == pytest.approx(truth.yaw_enu_rad[-1] - truth.yaw_enu_rad[0] + (truth.yaw_enu_rad[-1] - truth.yaw_enu_rad[-2]), abs=2e-3)


def test_noise_levels(drive):
    n = ImuNoise()
    clean, _ = sim_imu(drive, imu_T_antenna(), noise=None, rate_hz=200.0)
    noisy, tr = sim_imu(drive, imu_T_antenna(), noise=n, rate_hz=200.0, seed=3)
    d = noisy.accel_mps2 - clean.accel_mps2 - tr.accel_bias_mps2
    assert np.std(d) == pytest.approx(n.accel_noise_mps2_rthz * np.sqrt(200.0), rel=0.05)
    g = noisy.gyro_radps - clean.gyro_radps - tr.gyro_bias_radps
    assert np.std(g) == pytest.approx(n.gyro_noise_radps_rthz * np.sqrt(200.0), rel=0.05)
    assert np.any(np.abs(tr.accel_bias_mps2[0]) > 1e-3)  # an initial bias is drawn


def _imu(n=500, rate=100.0):
    t = 1e9 + np.arange(n) / rate
    return ImuData(t, np.tile([0, 0, 9.8], (n, 1)), np.zeros((n, 3)))


def test_csv_roundtrip(tmp_path):
    imu = _imu()
    imu.accel_mps2[7] = [0.123456789012345, -1.5, 9.7]
    p = tmp_path / "imu.csv"
    write_imu_csv(p, imu)
    back = read_imu_csv(p, rate_hz=100.0)
    assert np.array_equal(back.time_s, imu.time_s) and np.array_equal(back.accel_mps2, imu.accel_mps2)


@pytest.mark.parametrize("edit, msg, line", [
    (lambda a: a.__setitem__((11, 0), a[9, 0]), "IMU time goes back at sample 11", 13),
    (lambda a: a.__setitem__((11, 0), a[10, 0]), "IMU time repeats at sample 11", 13),
    (lambda a: a[:, 0].__iadd__(np.where(np.arange(len(a)) > 200, 0.05, 0.0)), "IMU gap of 0.060 s after sample 200", 202),
])
def test_csv_bad_times(tmp_path, edit, msg, line):
    imu = _imu()
    a = np.column_stack([imu.time_s, imu.accel_mps2, imu.gyro_radps])
    edit(a)
    p = tmp_path / "imu.csv"
    write_imu_csv(p, ImuData(a[:, 0], a[:, 1:4], a[:, 4:7]))
    with pytest.raises(InputError) as e:
        read_imu_csv(p)
    assert msg in str(e.value) and f"imu.csv:{line}:" in str(e.value)
    assert "\n" not in str(e.value)


def test_rate_mismatch_and_malformed(tmp_path):
    with pytest.raises(InputError, match=r"IMU rate is 100.0 Hz but the config says ins.imu_rate_hz = 200"):
        check_imu(_imu(), rate_hz=200.0)
    p = tmp_path / "bad.csv"
    p.write_text("time_s,ax_mps2,ay_mps2,az_mps2,wx_radps,wy_radps,wz_radps\n1,0,0,9.8,0,0,0\n1.01,0,x,9.8,0,0,0\n")
    with pytest.raises(InputError, match=r"bad.csv:3: malformed IMU line"):
        read_imu_csv(p)
    p.write_text("time_s,ax,ay\n1,2,3\n")
    with pytest.raises(InputError, match=r"bad.csv:1: IMU CSV header lacks column\(s\) ax_mps2"):
        read_imu_csv(p)


def test_imu_spans_give_each_span_of_the_data_and_reuse_only_the_same_one():
    from fgnlos.ins.imu import ImuSpans

    t = np.arange(0.0, 3.0, 0.01)
    rng = np.random.default_rng(0)
    data = ImuData(t, rng.normal(size=(len(t), 3)), rng.normal(size=(len(t), 3)))
    spans = ImuSpans(data)
    assert spans.rate_hz == pytest.approx(100.0) and len(spans) == len(t)
    for t0, t1 in [(0.005, 1.0), (1.0, 2.003), (1.0, 2.003), (0.5, 1.0)]:  # one repeated span, then a new one
        got, want = spans.between(t0, t1), data.between(t0, t1)
        for g, w in zip(got, want):
            np.testing.assert_array_equal(g, w)
    assert spans.between(1.0, 2.0) is spans.between(1.0, 2.0)  # the same span read twice is not cut again
