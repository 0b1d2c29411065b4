"""A short simulated drive with exact pseudoranges and its IMU (shared by the INS tests)."""

import numpy as np

LEVER = np.array([0.8, -0.4, 1.2])


def imu_T_antenna(lever=LEVER):
    T = np.eye(4)
    T[:3, 3] = lever
    return T


def exact_drive(duration_s=45.0, seed=1):
    from fgnlos.sim.drive import simulate_drive

    sim = simulate_drive({"preset": "canyon1", "seed": seed, "duration_s": duration_s})
    t = sim.ranges.take(np.arange(len(sim.ranges.epoch_idx)))
    lab = sim.labels
    # exact GNSS: remove every simulated error (NLOS delay, multipath, noise, atmosphere)
    t.pseudorange_m = t.pseudorange_m - np.nan_to_num(lab.delay_m) - lab.multipath_m - lab.noise_m - lab.atmosphere_m
    t.sigma_m = np.ones(len(t.epoch_idx))
    t.usable = t.elev_rad > np.deg2rad(15.0)
    t.doppler_hz = np.full(len(t.epoch_idx), np.nan)  # no Doppler
    return sim, t


def sim_imu(sim, T, noise=None, rate_hz=100.0, **kw):
    from fgnlos.sim.imu import simulate_imu

    sp = sim.params
    return simulate_imu(sim.trajectory, (sp.origin_lat_deg, sp.origin_lon_deg, sp.origin_height_m), T, rate_hz, noise=noise, **kw)
