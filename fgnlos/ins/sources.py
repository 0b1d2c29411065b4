"""Factor sources of the GNSS/INS smoother (the extension point, see docs/extending.md).

Same protocol as :mod:`fgnlos.graph.sources`: a source has a ``name`` and
an ``add(ctx)`` method; per epoch the estimator builds an
:class:`InsContext` (this epoch's and the previous epoch's keys, the
predicted states, the table rows, the IMU samples since the previous
epoch) and calls ``extra_sources`` first, then the built-in sources
(:func:`builtin_sources`). A source appends factors to ``ctx.graph``
(initial values of new states of its own to ``ctx.values``, smoother
stamps to ``ctx.stamps``), marks table rows it consumed in ``ctx.claimed``
and counts pseudorange-type measurements in ``ctx.n_used``; linear models
go into ``ctx.linear`` (one native factor per epoch, as in fgnlos.graph).

States per epoch (GTSAM types): ``X(k)`` Pose3 ``nav_T_imu`` (nav = local
ENU frame at ``ctx.ecef_T_nav``), ``V(k)`` velocity of the IMU in nav
[m/s], ``B(k)`` imuBias.ConstantBias (accel, gyro), one clock [s] per
constellation and one clock drift [s/s] (1-vector, see
fgnlos.graph.sources.drift_key).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.types import RangeTable
from fgnlos.graph.robust import m_estimator, noise
from fgnlos.graph.sources import FactorRecord, LinearRows, clock_key, doppler_rows, drift_key

from .imu import ImuData
from .params import InsParams

C = SPEED_OF_LIGHT_MPS


@dataclass
class InsKeys:
    k: int
    x: int  # Pose3 nav_T_imu
    v: int  # velocity (nav)
    b: int  # imuBias.ConstantBias
    d: int  # clock drift (1-vector) [s/s]
    clocks: dict  # system -> key of the clock [s]
    isb: dict = field(default_factory=dict)  # system (all but the first) -> inter-system bias [s] (1-vector)


def ins_keys(k: int, systems, isb: bool = True) -> InsKeys:
    """Keys of epoch k; ``isb``: one inter-system-bias state per system after the first (sorted)."""
    systems = sorted(systems)
    return InsKeys(k, gtsam.symbol("x", k), gtsam.symbol("v", k), gtsam.symbol("b", k), drift_key(k),
                   {s: clock_key(s, k) for s in systems},
                   {s: gtsam.symbol(s.lower(), k) for s in systems[1:]} if isb else {})


@dataclass
class NavGuess:
    """Predicted (or estimated) states of one epoch."""

    pose: object  # gtsam.Pose3 nav_T_imu
    vel: np.ndarray  # (3,) nav [m/s]
    bias: object  # gtsam.imuBias.ConstantBias
    clocks: dict  # system -> [s]
    drift: float  # [s/s]
    isb: dict = field(default_factory=dict)  # system -> clock minus the first system's clock [s]


@dataclass
class InsContext:
    """Everything a source needs to add one epoch's factors (see module doc)."""

    table: RangeTable
    params: InsParams
    k: int
    t_s: float  # seconds since the first epoch of the table
    dt_s: float | None  # since the previous epoch of the chain; None at a chain start
    rows: np.ndarray  # valid pseudorange rows of this epoch
    pr_m: np.ndarray  # (n,) pseudorange to use (NLOS delay already subtracted)
    doppler_ok: np.ndarray  # (n,) bool
    keys: InsKeys
    prev: InsKeys | None
    guess: NavGuess  # initial values of this epoch (prediction or chain start)
    prev_guess: NavGuess | None  # current estimate of the previous epoch
    ecef_T_nav: object  # gtsam.Pose3
    imu: ImuData
    t_gps_s: float
    t_prev_gps_s: float | None
    preintegration: object  # gtsam.PreintegrationCombinedParams
    claimed: np.ndarray
    pim: object = None  # gtsam.PreintegratedCombinedMeasurements over [t_prev, t] (the estimator's, reused)
    graph: object = field(default_factory=lambda: gtsam.NonlinearFactorGraph())
    values: object = field(default_factory=lambda: gtsam.Values())
    stamps: dict = field(default_factory=dict)
    records: list = field(default_factory=list)
    n_used: int = 0
    standstill: bool = False  # set by StandstillSource
    linear: list = field(default_factory=list)
    x0: dict = field(default_factory=dict)  # key -> array: linearisation point of ctx.linear

    @property
    def start(self) -> bool:
        return self.prev is None

    @property
    def R_ecef_nav(self) -> np.ndarray:
        return self.ecef_T_nav.rotation().matrix()

    def antenna_ecef(self, pose=None) -> np.ndarray:
        """Antenna position [m, ECEF] of ``pose`` (default: this epoch's guess)."""
        pose = self.guess.pose if pose is None else pose
        return np.asarray(self.ecef_T_nav.transformFrom(pose.transformFrom(self.params.lever_arm_m)))


class PriorSource:
    """Priors at a chain start: pose (tilt/yaw/position), velocity, IMU bias, clocks, drift."""

    name = "prior"

    def add(self, ctx: InsContext) -> None:
        if not ctx.start:
            return
        p, k, g = ctx.params, ctx.keys, ctx.guess
        # Pose3 tangent order: rotation (roll, pitch, yaw about the body axes), then translation (body axes).
        sig = np.r_[p.init_tilt_sigma_rad, p.init_tilt_sigma_rad, p.init_yaw_sigma_rad, np.full(3, p.init_pos_sigma_m)]
        ctx.graph.add(gtsam.PriorFactorPose3(k.x, g.pose, gtsam.noiseModel.Diagonal.Sigmas(sig)))
        ctx.graph.add(gtsam.PriorFactorVector(k.v, g.vel, gtsam.noiseModel.Isotropic.Sigma(3, p.init_vel_sigma_mps)))
        bsig = np.r_[np.full(3, max(p.noise.accel_bias_init_mps2, 1e-6)), np.full(3, max(p.noise.gyro_bias_init_radps, 1e-7))]
        ctx.graph.add(gtsam.PriorFactorConstantBias(k.b, g.bias, gtsam.noiseModel.Diagonal.Sigmas(bsig)))
        for s, key in k.clocks.items():
            ctx.linear.append(LinearRows([(key, np.ones((1, 1)))], np.array([g.clocks[s]]), p.clock_prior_sigma_m / C))
        ctx.linear.append(LinearRows([(k.d, np.ones((1, 1)))], np.array([g.drift]), p.drift_prior_sigma_mps / C))


class ImuSource:
    """GTSAM ``CombinedImuFactor`` over the IMU samples between the previous epoch and this one.

    Preintegrated from the previous epoch's current bias estimate (GTSAM
    corrects for bias changes to first order). The combined factor also
    carries the bias random walk between ``B(k-1)`` and ``B(k)``.
    """

    name = "imu"

    def add(self, ctx: InsContext) -> None:
        if ctx.start:
            return
        pim = ctx.pim if ctx.pim is not None else preintegrate(ctx.imu, ctx.t_prev_gps_s, ctx.t_gps_s, ctx.preintegration, ctx.prev_guess.bias)
        ctx.graph.add(gtsam.CombinedImuFactor(ctx.prev.x, ctx.prev.v, ctx.keys.x, ctx.keys.v, ctx.prev.b, ctx.keys.b, pim))


def preintegrate(imu: ImuData, t0_s: float, t1_s: float, pparams, bias):
    """``PreintegratedCombinedMeasurements`` of ``imu`` over ``[t0_s, t1_s]`` from ``bias``."""
    pim = gtsam.PreintegratedCombinedMeasurements(pparams, bias)
    acc, gyr, dt = imu.between(t0_s, t1_s)
    for a, w, d in zip(acc, gyr, dt.tolist()):  # one native call per sample (no batch API in the wrapper)
        pim.integrateMeasurement(a, w, d)
    return pim


class ClockSource:
    """Receiver clocks between epochs: the linear model of fgnlos.graph plus an inter-system bias tie.

    Per constellation ``b_k - b_{k-1} - dt d_k = 0`` (sigma ``clock_sigma_m``,
    one drift ``d`` shared by the constellations: one oscillator) and
    ``d_k - d_{k-1} = 0`` (``drift_sigma_mps sqrt(dt)``). The inter-system
    bias (BeiDou clock minus GPS clock) is a receiver hardware delay, constant
    over a drive: a state ``isb^s = b^s - b^r`` per epoch (r = the first
    system, sorted) with ``isb^s_k - isb^s_{k-1} = 0``, sigma
    ``isb_sigma_m`` (a state because a 4-key row does not fit GTSAM's
    wrapped JacobianFactor). Without this tie the two
    clocks random-walk independently and a GPS + a BeiDou satellite (the
    typical "2 satellites left" of an urban outage) carry no position
    information at all: each pseudorange is absorbed by its own clock.
    """

    name = "clock"

    def add(self, ctx: InsContext) -> None:
        p, one = ctx.params, np.ones((1, 1))
        keys, prev = ctx.keys, ctx.prev
        ref = sorted(keys.clocks)[0] if keys.clocks else None
        # definition b^s - b^r - isb^s = 0 (3 keys, as the wrapped JacobianFactor allows); 5 cm, not tighter:
        # a 1 mm row next to the 1 m clock rows made iSAM2's factorisation fail as indeterminate
        for s, key in keys.isb.items():
            ctx.linear.append(LinearRows([(keys.clocks[s], one), (keys.clocks[ref], -one), (key, -one)], np.zeros(1), 0.05 / C))
        if ctx.start:
            return
        dt = float(ctx.dt_s)
        for s, key in keys.clocks.items():
            ctx.linear.append(LinearRows([(key, one), (prev.clocks[s], -one), (keys.d, -dt * one)], np.zeros(1), p.clock_sigma_m / C))
        ctx.linear.append(LinearRows([(keys.d, one), (prev.d, -one)], np.zeros(1), p.drift_sigma_mps * np.sqrt(dt) / C))
        for s, key in keys.isb.items():
            ctx.linear.append(LinearRows([(key, one), (prev.isb[s], -one)], np.zeros(1), p.isb_sigma_m / C))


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

    def add(self, ctx: InsContext) -> None:
        p = ctx.params
        if ctx.start or not p.zupt:
            return
        if (max(np.linalg.norm(ctx.prev_guess.vel), np.linalg.norm(ctx.guess.vel)) > p.zupt_speed_mps
                or np.linalg.norm(ctx.guess.vel - ctx.prev_guess.vel) > p.zupt_dv_mps):
            return
        acc, gyr, _ = ctx.imu.between(ctx.t_prev_gps_s, ctx.t_gps_s)
        if len(acc) < 5:
            return
        rate = ctx.imu.rate_hz
        n = p.noise
        if (np.max(np.std(acc, axis=0)) > p.zupt_noise_factor * max(n.accel_noise_mps2_rthz, 1e-4) * np.sqrt(rate)
                or np.max(np.std(gyr, axis=0)) > p.zupt_noise_factor * max(n.gyro_noise_radps_rthz, 1e-5) * np.sqrt(rate)):
            return
        dt = float(ctx.dt_s)
        ctx.graph.add(gtsam.PriorFactorVector(ctx.keys.v, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, p.zupt_sigma_mps)))
        sig = np.r_[np.full(3, p.zaru_sigma_rad), np.full(3, p.zupt_sigma_mps * dt)]
        ctx.graph.add(gtsam.BetweenFactorPose3(ctx.prev.x, ctx.keys.x, gtsam.Pose3(), gtsam.noiseModel.Diagonal.Sigmas(sig)))
        ctx.standstill = True


class ArmPseudorangeSource:
    """GTSAM 4.3 ``PseudorangeFactorArm`` per unclaimed row: antenna = ``ecef_T_nav * nav_T_imu * lever``.

    The factor's range model is :func:`fgnlos.gnss.geometry.geometric_range`
    (Sagnac inside), so the table's pseudoranges go in as they are; sigma
    is the table's ``sigma_m``, the kernel the method's. ``override``
    (optional, e.g. NLOS rows as mirrored satellites in their lever-arm
    form): an object with ``rows``, ``pseudorange_m``, ``sat_pos_ecef_m``,
    ``sigma_m`` replacing those rows' measurement.
    """

    name = "pseudorange_arm"

    def __init__(self, params: InsParams, override=None):
        self.estimator = m_estimator(params.kernel, params.threshold())
        self.override = None
        if override is not None:
            self.override = {int(r): (float(pr), np.asarray(sp, float), float(sg)) for r, pr, sp, sg in
                             zip(override.rows, override.pseudorange_m, override.sat_pos_ecef_m, override.sigma_m)}

    def add(self, ctx: InsContext) -> None:
        t = ctx.table
        rows = ctx.rows[~ctx.claimed[ctx.rows]]
        lever = ctx.params.lever_arm_m
        for r, s in zip(rows.tolist(), t.sat[rows].astype("<U1").tolist()):
            pr, sat, sigma = float(ctx.pr_m[r]), t.sat_pos_ecef_m[r], float(t.sigma_m[r])
            if self.override is not None and r in self.override:
                pr, sat, sigma = self.override[r]
            f = gtsam.PseudorangeFactorArm(ctx.keys.x, ctx.keys.clocks[s], pr, sat, lever, ctx.ecef_T_nav, 0.0, noise(sigma, self.estimator))
            ctx.records.append(FactorRecord(r, f, sigma, self.estimator, index=ctx.graph.size()))
            ctx.graph.add(f)
        ctx.claimed[rows] = True
        ctx.n_used += len(rows)


class InsDopplerSource:
    """Doppler rows on ``(V(k), b_{k-1}, b_k)``: fgnlos.graph's linear Doppler model at the antenna.

    The antenna velocity is ``R_en (v + R_nb (w x l))``; the lever-arm term
    uses the predicted attitude and the bias-corrected gyro sample at the
    epoch (held fixed, a 1-2 cm/s effect at car turn rates), so the rows stay
    linear in the states. Skipped at a chain start.
    """

    name = "doppler"

    def add(self, ctx: InsContext) -> None:
        if ctx.start or not ctx.params.use_doppler:
            return
        t = ctx.table
        rows = ctx.rows[ctx.doppler_ok[ctx.rows]]
        if len(rows) == 0:
            return
        R_en = ctx.R_ecef_nav
        R_nb = ctx.guess.pose.rotation().matrix()
        i = max(int(np.searchsorted(ctx.imu.time_s, ctx.t_gps_s, side="right")) - 1, 0)
        w = ctx.imu.gyro_radps[i] - np.asarray(ctx.guess.bias.gyroscope())
        v_arm = R_en @ (R_nb @ np.cross(w, ctx.params.lever_arm_m))
        drift = t.sat_clock_drift_sps[rows]
        drift = np.where(np.isfinite(drift), drift, 0.0)
        A_v, a_clk, rhs = doppler_rows(t.sat_pos_ecef_m[rows], t.sat_vel_ecef_mps[rows], ctx.antenna_ecef(),
                                       t.doppler_hz[rows] * t.wavelength_m[rows], drift, float(ctx.dt_s))
        rhs = rhs - A_v @ v_arm
        A_nav = A_v @ R_en
        sys = t.sat[rows].astype("<U1")
        for s in sorted(set(sys.tolist())):
            m = sys == s
            ctx.linear.append(LinearRows([(ctx.keys.v, A_nav[m]), (ctx.prev.clocks[s], -a_clk[m][:, None]), (ctx.keys.clocks[s], a_clk[m][:, None])],
                                         rhs[m], ctx.params.doppler_sigma_mps))


def builtin_sources(params: InsParams, override=None) -> list:
    """The sources every ``fgo_window_ins`` epoch runs after the user's."""
    out = [PriorSource(), ImuSource(), ClockSource(), StandstillSource(), ArmPseudorangeSource(params, override)]
    if params.use_doppler:
        out.append(InsDopplerSource())
    return out
