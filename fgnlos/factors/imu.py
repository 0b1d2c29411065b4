"""IMU factors of the NavState/bias states: preintegrated ``CombinedImuFactor``, start priors, ZUPT/ZARU.

States per epoch (GTSAM types, :mod:`fgnlos.ins`): ``X(k)`` Pose3
``nav_T_imu`` (nav = local ENU frame), ``V(k)`` velocity of the IMU in nav
[m/s], ``B(k)`` imuBias.ConstantBias (accel, gyro). The IMU samples come
from an object with ``between(t0_s, t1_s) -> (acc, gyr, dt)`` and
``rate_hz`` (:class:`fgnlos.ins.imu.ImuData`). No GTSAM import at module level.
"""

from __future__ import annotations

from math import sqrt

import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS

from .base import ONE, LinearRows

C = SPEED_OF_LIGHT_MPS


def preintegrate(imu, t0_s: float, t1_s: float, pparams, bias):
    """``PreintegratedCombinedMeasurements`` of ``imu`` over ``[t0_s, t1_s]`` from ``bias``."""
    import gtsam

    pim = gtsam.PreintegratedCombinedMeasurements(pparams, bias)
    acc, gyr, dt = imu.between(t0_s, t1_s)
    integrate = pim.integrateMeasurement
    # one native call per sample (no batch API in the wrapper); numpy rows convert to Eigen faster than lists
    for a, w, d in zip(acc, gyr, dt.tolist()):
        integrate(a, w, d)
    return pim


class PriorSource:
    """Priors at a chain start: pose (tilt/yaw/position), velocity, IMU bias, clocks, drift."""

    name = "prior"

    def add(self, ctx) -> None:
        if not ctx.start:
            return
        import gtsam

        p, k, g = ctx.params, ctx.keys, ctx.guess
        # Pose3 tangent order: rotation (roll, pitch, yaw about the body axes), then translation (body axes).
        sig = np.r_[p.init_tilt_sigma_rad, p.init_tilt_sigma_rad, p.init_yaw_sigma_rad, np.full(3, p.init_pos_sigma_m)]
        i = ctx.graph.size()
        ctx.pre_pass_index += [i, i + 1]  # pose and velocity: from the GNSS pre-pass (GNC may reweight them)
        ctx.graph.add(gtsam.PriorFactorPose3(k.x, g.pose, gtsam.noiseModel.Diagonal.Sigmas(sig)))
        ctx.graph.add(gtsam.PriorFactorVector(k.v, g.vel, gtsam.noiseModel.Isotropic.Sigma(3, p.init_vel_sigma_mps)))
        bsig = np.r_[np.full(3, max(p.noise.accel_bias_init_mps2, 1e-6)), np.full(3, max(p.noise.gyro_bias_init_radps, 1e-7))]
        ctx.graph.add(gtsam.PriorFactorConstantBias(k.b, g.bias, gtsam.noiseModel.Diagonal.Sigmas(bsig)))
        for s, key in k.clocks.items():
            ctx.linear.append(LinearRows([(key, ONE)], np.array([g.clocks[s]]), p.clock_prior_sigma_m / C))
        ctx.linear.append(LinearRows([(k.d, ONE)], np.array([g.drift]), p.drift_prior_sigma_mps / C))


class ImuSource:
    """GTSAM ``CombinedImuFactor`` over the IMU samples between the previous epoch and this one.

    Preintegrated from the previous epoch's current bias estimate (GTSAM
    corrects for bias changes to first order). The combined factor also
    carries the bias random walk between ``B(k-1)`` and ``B(k)``.
    """

    name = "imu"

    def add(self, ctx) -> None:
        if ctx.start:
            return
        import gtsam

        pim = ctx.pim if ctx.pim is not None else preintegrate(ctx.imu, ctx.t_prev_gps_s, ctx.t_gps_s, ctx.preintegration, ctx.prev_guess.bias)
        ctx.graph.add(gtsam.CombinedImuFactor(ctx.prev.x, ctx.prev.v, ctx.keys.x, ctx.keys.v, ctx.prev.b, ctx.keys.b, pim))


class StandstillSource:
    """Zero-velocity and zero-rotation update (ZUPT/ZARU) while the car stands still.

    Detected per epoch from the IMU samples since the previous epoch: the
    standard deviation of every accelerometer and gyro axis below
    ``zupt_noise_factor`` times the white-noise sigma per sample of the
    noise model, the INS speed (estimate at k-1, prediction at k) below
    ``zupt_speed_mps`` and the INS velocity change over the step below
    ``zupt_dv_mps`` (a steady braking to a stop is as quiet as a stop). The
    speed gates are needed because an IMU on a perfectly smooth road (the
    simulation) is as quiet at constant speed as at rest; a real car's
    vibration makes the variance test alone decisive.
    Factors: ``V(k) = 0`` and ``X(k-1)^-1 X(k) = identity`` (the nav frame
    is Earth-fixed) with sigmas ``zupt_sigma_mps`` and ``zupt_sigma_mps * dt``
    / ``zaru_sigma_rad``. At rest this observes the gyro biases directly and
    the accelerometer bias + tilt combination that drives an INS's drift.
    """

    name = "standstill"

    def add(self, ctx) -> None:
        p = ctx.params
        if ctx.start or not p.zupt:
            return
        v0, v1 = np.asarray(ctx.prev_guess.vel, dtype=float), np.asarray(ctx.guess.vel, dtype=float)
        dv = v1 - v0
        # |v| as np.linalg.norm computes it (sqrt of the dot product), without its per-call overhead
        if max(sqrt(v0 @ v0), sqrt(v1 @ v1)) > p.zupt_speed_mps or sqrt(dv @ dv) > p.zupt_dv_mps:
            return
        acc, gyr, _ = ctx.imu.between(ctx.t_prev_gps_s, ctx.t_gps_s)
        if len(acc) < 5:
            return
        rate = ctx.imu.rate_hz
        n = p.noise
        if (np.max(np.std(acc, axis=0)) > p.zupt_noise_factor * max(n.accel_noise_mps2_rthz, 1e-4) * np.sqrt(rate)
                or np.max(np.std(gyr, axis=0)) > p.zupt_noise_factor * max(n.gyro_noise_radps_rthz, 1e-5) * np.sqrt(rate)):
            return
        import gtsam

        dt = float(ctx.dt_s)
        ctx.graph.add(gtsam.PriorFactorVector(ctx.keys.v, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, p.zupt_sigma_mps)))
        sig = np.r_[np.full(3, p.zaru_sigma_rad), np.full(3, p.zupt_sigma_mps * dt)]
        ctx.graph.add(gtsam.BetweenFactorPose3(ctx.prev.x, ctx.keys.x, gtsam.Pose3(), gtsam.noiseModel.Diagonal.Sigmas(sig)))
        ctx.standstill = True
