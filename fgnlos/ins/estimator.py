"""``fgo_window_ins``: tightly coupled GNSS/INS in an iSAM2 fixed-lag smoother; ``fgo_batch_ins``: the same graph solved whole.

Per GNSS epoch k the graph gains the states of :mod:`fgnlos.ins.sources`
and, between k-1 and k, one ``CombinedImuFactor`` (preintegrated IMU,
bias random walk), the clock model, lever-arm pseudoranges
(``PseudorangeFactorArm``, robust kernel of the method) and Doppler rows.
An epoch with no usable satellite is carried by the IMU alone (status
"bridged"), up to ``max_bridge_s``; each epoch reports the estimate it has
when it leaves the ``lag_s`` window (as ``fgo_window``). ``fgo_batch_ins``
puts the same epochs' factors into one graph of the whole drive
(:func:`fgnlos.graph.smoother.batch`), initial values from the GNSS
pre-pass where it has a fix, one LM, marginals of the whole graph.

Frames and models:

* nav frame: local ENU at ``nav_origin_ecef_m`` (default the first GNSS
  fix), shared by the IMU factors (gravity ``(0, 0, -g)``, WGS-84 normal
  gravity at the origin) and the pseudoranges (``ecef_T_nav``).
* Earth rotation: the ENU frame rotates with the Earth; GTSAM's
  ``omegaCoriolis`` compensates it (attitude term and the Coriolis
  acceleration ``2 w_ie x v``) when ``earth_rotation`` is true.
  Neglected: the tilt of gravity across the nav frame (d / 6371 km: 0.15 mm/s^2
  per 100 m from the origin) and the transport rate of a flat frame; both
  are below the accelerometer bias and are absorbed by it while GNSS is
  received. What switching the Earth rate off costs is measured in
  tests/ins/test_estimator.py and benchmarks/bench_ins.py.
* initial alignment: position and velocity from a GNSS-only ``fgo_window``
  pre-pass (run only as far as the epochs the alignment reads: a window
  run epoch by epoch, :class:`fgnlos.graph.estimators.WindowSteps`); heading from the GNSS velocity at the first epoch faster than
  ``align_speed_mps``, carried back to the chain start by the integrated
  gyro; roll/pitch from the accelerometers (:meth:`_Align.level`, with the
  pre-pass's Doppler velocities removing the car's own acceleration) with
  ``level_sigma_rad``, else zero (a level car) with ``init_tilt_sigma_rad``.
* standstills: ZUPT/ZARU factors (:class:`fgnlos.ins.sources.StandstillSource`).
* clocks: one drift, one clock per constellation tied by a constant
  inter-system bias (:class:`fgnlos.ins.sources.ClockSource`), so that the
  two satellites of an outage (often one GPS, one BeiDou) still constrain
  the position.
* noise: :class:`fgnlos.ins.imu.ImuNoise` is both what fgnlos.sim.imu
  simulates and what the preintegration assumes (continuous-time
  densities, GTSAM's convention).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace

import gtsam
import numpy as np

from fgnlos.errors import InputError
from fgnlos.frames import ecef_R_enu
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.gnss.types import RangeTable, Solution
from fgnlos.graph.engine import BRIDGED, FINAL_STATE, Output, State, median_clocks, prepare
from fgnlos.graph.params import GraphParams
from fgnlos.graph.smoother import LAG_TOLERANCE_S, Solved, batch, fixed_lag, gnc_optimize, window_marginal
from fgnlos.factors.base import linear_factor

from .imu import ImuData, ImuSpans, check_imu, normal_gravity_mps2
from .params import InsParams, ins_params
from .sources import InsContext, NavGuess, builtin_sources, ins_keys, preintegrate


@dataclass
class InsResult:
    """Solution (antenna positions) plus the INS states at the reported estimates."""

    solution: Solution
    imu_pos_enu_m: np.ndarray  # (E,3) IMU position in the nav frame
    vel_enu_mps: np.ndarray  # (E,3) IMU velocity in the nav frame
    yaw_enu_rad: np.ndarray  # (E,) counter-clockwise from east
    roll_rad: np.ndarray  # (E,) GTSAM Rot3 roll/pitch of nav_R_imu (Ypr convention)
    pitch_rad: np.ndarray  # (E,)
    accel_bias_mps2: np.ndarray  # (E,3)
    gyro_bias_radps: np.ndarray  # (E,3)
    nav_origin_ecef_m: np.ndarray
    params: InsParams
    sources: dict = field(default_factory=dict)  # factor source name -> SourceCounts over the run (fgnlos.graph.engine)


def combined_params(p: InsParams, origin_ecef_m: np.ndarray):
    """GTSAM preintegration parameters (continuous-time covariances, gravity, Earth rate) at the nav origin."""
    from fgnlos.ins.imu import earth_rate_enu

    lat, _, h = ecef_to_geodetic_rad(origin_ecef_m)
    g = p.gravity_mps2 or float(normal_gravity_mps2(lat, h))
    pp = gtsam.PreintegrationCombinedParams.MakeSharedU(g)
    n = p.noise
    pp.setAccelerometerCovariance(np.eye(3) * max(n.accel_noise_mps2_rthz, 1e-6) ** 2)
    pp.setGyroscopeCovariance(np.eye(3) * max(n.gyro_noise_radps_rthz, 1e-7) ** 2)
    pp.setBiasAccCovariance(np.eye(3) * max(n.accel_bias_rw_mps3_rthz, 1e-7) ** 2)
    pp.setBiasOmegaCovariance(np.eye(3) * max(n.gyro_bias_rw_radps2_rthz, 1e-8) ** 2)
    pp.setIntegrationCovariance(np.eye(3) * p.integration_sigma**2)
    if p.earth_rotation:
        pp.setOmegaCoriolis(earth_rate_enu(float(lat)))
    return pp


def _yaw_of(v_nav: np.ndarray) -> float:
    return float(np.arctan2(v_nav[1], v_nav[0]))


class _Align:
    """Initial states from the GNSS-only pre-pass (see module docstring), epoch by epoch.

    ``pre`` is a :class:`fgnlos.graph.estimators.WindowSteps`: the pre-pass
    runs only as far as the epochs asked for (a chain start, its first fast
    epoch, the levelling span), not over the whole drive.
    """

    def __init__(self, pre, R_ne: np.ndarray, origin: np.ndarray, times: np.ndarray, imu: ImuData, p: InsParams, doppler: np.ndarray):
        self.pre, self.R_ne, self.origin = pre, R_ne, origin
        self.t = times
        self.imu, self.p = imu, p
        self.doppler = doppler  # (E,) bool: the epoch has Doppler rows (velocity measured, not only differenced)

    def pos(self, k: int) -> np.ndarray:
        """Antenna position [m, nav] of the pre-pass at epoch k."""
        self.pre.need(k)
        return ((self.pre.pos[k : k + 1] - self.origin) @ self.R_ne)[0]

    def vel(self, k: int) -> np.ndarray:
        """Velocity [m/s, nav] of the pre-pass at epoch k."""
        self.pre.need(k)
        return (self.pre.vel[k : k + 1] @ self.R_ne)[0]

    def drift(self, k: int) -> float:
        self.pre.need(k)
        return float(self.pre.drift[k])

    def yaw_at(self, k: int) -> tuple[float, float]:
        """(yaw [rad, ENU], sigma) at epoch k: GNSS heading now or later, carried back by the gyro."""
        k1 = next((j for j in range(k, len(self.t)) if self._fast(j)), None)
        if k1 is None:
            return 0.0, np.pi  # no motion seen: heading unknown
        yaw1 = _yaw_of(self.vel(k1))
        if k1 == k:
            return yaw1, self.p.init_yaw_sigma_rad
        _, gyr, dt = self.imu.between(self.t[k], self.t[k1])
        return yaw1 - float(gyr[:, 2] @ dt), self.p.init_yaw_sigma_rad

    def _fast(self, j: int) -> bool:
        v = self.vel(j)
        speed = np.hypot(v[0], v[1])
        return bool(np.isfinite(speed) and speed >= self.p.align_speed_mps)

    def _good(self, j: int) -> bool:
        return bool(self.doppler[j] and np.all(np.isfinite(self.vel(j))))

    def level(self, k: int, yaw: float, pparams) -> tuple[float, float] | None:
        """(roll, pitch) [rad] at epoch k from the accelerometers over ``level_window_s``, None without data.

        Coarse alignment that works while the car moves: over [t_k, t_j] the
        preintegrated velocity change (bias zero, in the body frame at t_k,
        gyro-compensated by GTSAM) obeys ``R ΔV = v_j - v_k + (0, 0, g) T``
        with the GNSS velocities of the pre-pass, so a forward acceleration
        is not mistaken for pitch (naive levelling ``atan2(f_x, f_z)`` errs
        by a/g: 0.1 rad at 1 m/s^2). The yaw is fixed to ``yaw``; the
        turn-on accelerometer bias still errs by b/g (5 mrad at 0.05 m/s^2).
        """
        from scipy.spatial.transform import Rotation

        # start one epoch later: the chain-start velocity of the pre-pass is its least determined (1 m/s off at a
        # standing start); the tilt change over that second (gyro x/y) is neglected
        i = k + 1
        if i >= len(self.t) or not self._good(i):
            return None
        t0 = self.t[i]
        span = np.flatnonzero((self.t > t0) & (self.t <= t0 + self.p.level_window_s + 1e-6))
        ok = [int(j) for j in span if self._good(int(j))]
        if len(ok) == 0 or self.imu.time_s[-1] < self.t[ok[-1]]:
            return None
        j = ok[-1]
        pim = preintegrate(self.imu, float(t0), float(self.t[j]), pparams, gtsam.imuBias.ConstantBias())
        T = float(self.t[j] - t0)
        u = self.vel(j) - self.vel(i) - np.asarray(pparams.n_gravity).ravel() * T
        c, s = np.cos(yaw), np.sin(yaw)
        u_h = np.array([[c, s, 0.0], [-s, c, 0.0], [0.0, 0.0, 1.0]]) @ u  # heading frame (yaw removed)
        dv = np.asarray(pim.deltaVij(), float)
        # primary vector exactly aligned, the forward axis only fixes the free rotation about it (yaw ~ 0)
        rot, _ = Rotation.align_vectors([u_h, [1.0, 0.0, 0.0]], [dv, [1.0, 0.0, 0.0]], weights=[np.inf, 1.0])
        _, pitch, roll = rot.as_euler("ZYX")
        return float(roll), float(pitch)


def run_ins(table: RangeTable, method: str, imu: ImuData, params: dict | InsParams | None = None,
            init: Solution | None = None, extra_sources=(), nav_origin_ecef_m=None) -> InsResult:
    """Run ``fgo_{window|batch}_ins[_nc][_<kernel>]`` on ``table`` with ``imu`` (see module docstring).

    ``params``: the ``ins:`` config section (``imu_T_antenna`` required) or
    an :class:`InsParams` (with ``graph.error_models`` entries:
    ``ins_params(method, section, error_models=...)``). ``init``: per-epoch fixes for the GNSS pre-pass
    (e.g. ``wls``). ``extra_sources``: user factor sources
    (:mod:`fgnlos.ins.sources` protocol), run before the built-in ones.
    Returns an :class:`InsResult`; ``solution`` reports the antenna.
    Bad IMU data (order, gaps, rate) raises :class:`InputError`.
    """
    from fgnlos.graph.estimators import WindowSteps

    p = params if isinstance(params, InsParams) else ins_params(method, params)
    t_wall = time.perf_counter()
    check_imu(imu, p.imu_rate_hz)
    # the pre-pass takes the pseudorange and Doppler models this method resolves (graph.error_models)
    gp = GraphParams(mode="window", method="fgo_window", kernel=p.kernel, thresholds=p.thresholds, use_doppler=p.use_doppler,
                     error_models={kind: p.error_model(kind) for kind in p.error_models})
    prep = prepare(table, gp, init)
    E = table.n_epochs
    times = np.asarray(table.epoch_time_s, float)
    if E and (imu.time_s[0] > times[-1] or imu.time_s[-1] < times[0]):
        raise InputError(imu.source or None, f"IMU data ({imu.time_s[0]:.1f}-{imu.time_s[-1]:.1f} GPS s) does not overlap the GNSS epochs ({times[0]:.1f}-{times[-1]:.1f} GPS s)")
    # the GNSS-only pre-pass: states for the alignment only (no covariances), run as far as asked
    pre = WindowSteps(table, "fgo_window" + ("" if p.kernel == "none" else "_" + p.kernel), gp, init)
    out = Output(prep)
    res = dict(pos=np.full((E, 3), np.nan), vel=np.full((E, 3), np.nan), yaw=np.full(E, np.nan), roll=np.full(E, np.nan), pitch=np.full(E, np.nan), ba=np.full((E, 3), np.nan), bg=np.full((E, 3), np.nan))
    first = next((k for k in range(E) if pre.solved(k)), None)
    if first is None:
        for k in range(E):
            out.fail(k, pre.status(k) or "no GNSS fix to start the INS")
        return _result(out, res, p, t_wall, np.full(3, np.nan))
    origin = np.asarray(nav_origin_ecef_m if nav_origin_ecef_m is not None else pre.pos[first], float)
    lat, lon, _ = ecef_to_geodetic_rad(origin)
    R_ne = ecef_R_enu(float(lat), float(lon))
    ecef_T_nav = gtsam.Pose3(gtsam.Rot3(R_ne), origin)
    pparams = combined_params(p, origin)
    n_dop = np.bincount(table.epoch_idx[prep.doppler_ok], minlength=E) if E else np.zeros(0, int)
    align = _Align(pre, R_ne, origin, times, imu, p, n_dop >= 4)
    model = InsStates(prep, p, pre, align, imu, pparams, ecef_T_nav, R_ne, list(extra_sources) + builtin_sources(p), res)
    (batch if p.mode == "batch" else fixed_lag)(model, out, E, prep.t_s)
    return _result(out, res, p, t_wall, origin)


class InsStates:
    """State model of ``fgo_window_ins*`` / ``fgo_batch_ins*`` for :func:`fgnlos.graph.smoother.fixed_lag` / ``batch``.

    States per epoch: Pose3 ``nav_T_imu``, velocity, IMU bias, clocks, drift,
    inter-system biases (:mod:`fgnlos.ins.sources`). An epoch is reported
    at the antenna with the marginal covariance of the antenna position,
    ``J P J^T`` from the pose marginal ``P`` in the window
    (:func:`fgnlos.graph.smoother.window_marginal`; GTSAM's Pose3 tangent:
    rotation, then translation, both in the body frame), with
    ``J = R_en [-R_nb [l]x, R_nb]`` for the lever arm ``l``.
    """

    def __init__(self, prep, p: InsParams, pre, align, imu, pparams, ecef_T_nav, R_ne, sources, res):
        self.prep, self.p, self.pre, self.align, self.imu = prep, p, pre, align, ImuSpans(imu)
        self.pparams, self.ecef_T_nav, self.R_ne, self.sources, self.res = pparams, ecef_T_nav, R_ne, sources, res
        self.table = prep.table
        self.times = np.asarray(prep.table.epoch_time_s, float)
        self.systems = sorted(set(prep.system[prep.valid].tolist()))
        self.claimed = np.zeros(len(prep.pr_m), bool)
        self.lever = p.lever_arm_m
        self.lag_s, self.relin_iterations = p.lag_s, 0
        isam = gtsam.ISAM2Params()
        isam.setRelinearizeThreshold(p.relinearize_threshold)
        isam.relinearizeSkip = p.relinearize_skip
        isam.findUnusedFactorSlots = True
        self.isam = isam
        self.covered = (self.times >= imu.time_s[0]) & (self.times <= imu.time_s[-1] + 1.0 / max(imu.rate_hz, 1e-9))

    def interrupt(self, k, chain):
        if not self.covered[k]:
            return True, "no IMU data at this epoch"
        p = self.p
        if chain is not None and len(self.prep.rows[k]) == 0 and self.times[k] - self.times[chain.k_last_meas] > p.max_bridge_s:
            return True, f"no usable satellites for more than {p.max_bridge_s:g} s"
        return False, ""

    def new_smoother(self):
        return gtsam.IncrementalFixedLagSmoother(self.p.lag_s + LAG_TOLERANCE_S, self.isam)

    def _context(self, k, keys, guess, params, prev=None, prev_guess=None, dt=None, pim=None, pctx=None) -> InsContext:
        prep, times = self.prep, self.times
        return InsContext(
            table=self.table, params=params, k=k, t_s=float(prep.t_s[k]), dt_s=dt, rows=prep.rows[k], pr_m=prep.pr_m,
            doppler_ok=prep.doppler_ok, keys=keys, prev=prev, guess=guess, prev_guess=prev_guess, ecef_T_nav=self.ecef_T_nav,
            imu=self.imu, t_gps_s=float(times[k]), t_prev_gps_s=None if prev is None else float(times[prev.k]),
            preintegration=self.pparams, claimed=self.claimed, pim=pim, R_ecef_nav=self.R_ne,
            prev_init=None if pctx is None else pctx.guess, prev_values=None if pctx is None else pctx.values,
        )

    def start(self, k):
        p, align, systems = self.p, self.align, self.systems
        if not self.pre.solved(k) or len(self.prep.rows[k]) == 0:
            return None, self.pre.status(k) or "no GNSS fix to start the INS"
        keys = ins_keys(k, systems, p.isb_sigma_m is not None)
        lever = self.lever
        yaw, yaw_sigma = align.yaw_at(k)
        R = gtsam.Rot3.Yaw(yaw)
        pose = gtsam.Pose3(R, align.pos(k) - R.matrix() @ lever)
        clocks = median_clocks(self.prep, k, self.pre.pos[k])
        clocks = {s: clocks.get(s, 0.0) for s in systems}
        guess = NavGuess(pose, align.vel(k), gtsam.imuBias.ConstantBias(), clocks, float(np.nan_to_num(align.drift(k))),
                         {s: clocks[s] - clocks[systems[0]] for s in keys.isb})
        tilt_sigma = p.init_tilt_sigma_rad
        if p.level:
            rp = align.level(k, yaw, self.pparams)
            if rp is not None:
                R = gtsam.Rot3.Ypr(yaw, rp[1], rp[0])
                pose = gtsam.Pose3(R, align.pos(k) - R.matrix() @ lever)
                tilt_sigma = p.level_sigma_rad
        guess.pose = pose
        p0 = replace(p, init_yaw_sigma_rad=float(yaw_sigma), init_tilt_sigma_rad=float(tilt_sigma))
        return self._build(self._context(k, keys, guess, p0)), ""

    def step(self, k, chain):
        return self._next(k, chain.last_ctx, chain.last_state)

    def _next(self, k, pctx, pest, fix: bool = False):
        """Epoch k after ``pctx`` (state ``pest``): the IMU prediction from ``pest`` as its initial values.

        ``fix``: a whole-drive graph's initial values, where ``pest`` is the
        previous epoch's initial state: where the GNSS pre-pass solved epoch
        k, the antenna position, velocity, clocks and drift come from it
        (the predicted attitude kept), so that dead reckoning does not drift
        across the drive; elsewhere the prediction.
        """
        times = self.times
        keys = ins_keys(k, self.systems, self.p.isb_sigma_m is not None)
        dt = float(times[k] - times[pctx.k])
        pim = preintegrate(self.imu, float(times[pctx.k]), float(times[k]), self.pparams, pest.bias)  # once: prediction and factor
        nav = pim.predict(gtsam.NavState(pest.pose, pest.vel), pest.bias)
        guess = NavGuess(nav.pose(), np.asarray(nav.velocity()), pest.bias, {s: b + pest.drift * dt for s, b in pest.clocks.items()},
                         pest.drift, dict(pest.isb))
        if fix and self.pre.solved(k) and len(self.prep.rows[k]):
            a = self.align
            R = guess.pose.rotation()
            guess.pose = gtsam.Pose3(R, a.pos(k) - R.matrix() @ self.lever)
            vel, drift = a.vel(k), a.drift(k)
            if np.all(np.isfinite(vel)):
                guess.vel = vel
            if np.isfinite(drift):
                guess.drift = drift
            clocks = median_clocks(self.prep, k, self.pre.pos[k])
            guess.clocks = {s: clocks.get(s, b) for s, b in guess.clocks.items()}
        return self._build(self._context(k, keys, guess, self.p, pctx.keys, pest, dt, pim, pctx))

    def initial(self, ctx) -> NavGuess:
        """The initial state of ``ctx`` (a whole-drive graph predicts the next epoch from it)."""
        return ctx.guess

    def batch_step(self, k, chain):
        return self._next(k, chain.last_ctx, chain.last_state, fix=True)

    def optimize(self, graph, values, ctxs, offsets):
        """LM over the whole drive (robust kernels inside the factors), (values, None); with ``gnc`` GTSAM's GNC.

        GNC (:func:`fgnlos.graph.smoother.gnc_optimize`, started from the
        least-squares solution) reweights the lever-arm pseudoranges
        (Gaussian inside GNC: the method has no kernel) and the pose and
        velocity priors of each chain start, whose values come from the
        GNSS pre-pass (``ctx.pre_pass_index``) and so from the same
        possibly-NLOS pseudoranges. The IMU, bias, clock and standstill
        factors are known inliers: models of the car, the IMU and the
        receiver clock, not measurements that can be NLOS. Held as known
        inliers, the priors pinned a pre-pass heading that NLOS had turned,
        and GNC rejected the pseudoranges that disagreed with it (30 s
        exact drive with 15% NLOS-like rows: 33 m horizontal RMSE against
        0.49 m with them reweighted). Returns GNC's weight per factor.
        """
        from fgnlos.graph.estimators import lm_params

        if self.p.gnc:
            robust = [off + i for ctx, off in zip(ctxs, offsets) for i in ctx.pre_pass_index]
            return gnc_optimize(graph, values, ctxs, offsets, self.p.gnc_loss, lm_params(100), robust, from_least_squares=True)
        return gtsam.LevenbergMarquardtOptimizer(graph, values, lm_params(100)).optimize(), None

    def _build(self, ctx: InsContext) -> InsContext:
        """Initial values, the sources' factors and the epoch's one linear factor.

        The linear factor is exact at any linearisation point (vector-space
        states, :func:`fgnlos.factors.base.linear_factor`); the previous
        epoch's keys are linearised at that epoch's initial values, which are
        already a ``gtsam.Values`` (``ctx.prev_values``): one native copy in
        place of an insert per key (a double or a bias goes through pybind11's
        list of 45 overloads, 10-20 us each).
        """
        keys, guess = ctx.keys, ctx.guess
        v, x0 = ctx.values, ctx.x0
        vel = np.asarray(guess.vel, float)
        drift = np.array([guess.drift])
        # keyword inserts pick pybind11's overload by name (the typed ones are tried in order otherwise); a vector
        # is the second overload, found fastest positionally
        v.insert(keys.x, pose3=guess.pose)
        v.insert(keys.v, vel)
        v.insert(keys.b, constant_bias=guess.bias)
        v.insert(keys.d, drift)
        x0[keys.d] = guess.drift
        x0[keys.v] = vel
        for s, key in keys.clocks.items():
            c = float(guess.clocks[s])
            v.insert(key, c=c)
            x0[key] = c
        for s, key in keys.isb.items():
            b = np.array([guess.isb[s]])
            v.insert(key, b)
            x0[key] = b
        prev = ctx.prev
        if prev is not None:
            pg = ctx.prev_init
            x0[prev.d] = pg.drift
            x0[prev.v] = np.asarray(pg.vel, float)
            for s, key in prev.clocks.items():
                x0[key] = float(pg.clocks[s])
            for s, key in prev.isb.items():
                x0[key] = np.array([pg.isb[s]])
        t = ctx.t_s
        stamps = ctx.stamps
        for key in (keys.x, keys.v, keys.b, keys.d, *keys.clocks.values(), *keys.isb.values()):
            stamps[key] = t
        for src in self.sources:
            src.add(ctx)
        if ctx.linear:
            lin = gtsam.Values(v)
            if prev is not None:
                lin.insert(ctx.prev_values)
            ctx.graph.add(linear_factor(ctx.linear, lin, x0))
        return ctx

    def estimate(self, chain, ctx) -> NavGuess:
        """The epoch's states from the smoother, key by key (no Values of the whole window)."""
        sm, keys = chain.smoother, ctx.keys
        return NavGuess(sm.calculateEstimatePose3(keys.x), np.asarray(sm.calculateEstimateVector(keys.v)),
                        sm.calculateEstimateConstantBias(keys.b), {s: sm.calculateEstimateDouble(key) for s, key in keys.clocks.items()},
                        float(sm.calculateEstimateVector(keys.d)[0]),
                        {s: float(sm.calculateEstimateVector(key)[0]) for s, key in keys.isb.items()})

    def report(self, out: Output, chain, ctx) -> None:
        g = self.estimate(chain, ctx)
        rot = g.pose.rotation()
        R_nb = rot.matrix()
        ant = np.asarray(self.ecef_T_nav.transformFrom(g.pose.transformFrom(self.lever)))
        w = chain.factor_weights(ctx)  # GNC's weights of the epoch's factors (batch _gnc), else None
        values = chain.values() if w is None and any(d.needs_values for d in ctx.diagnostics) else FINAL_STATE
        out.record(ctx, State(ant, g.clocks, self.R_ne @ g.vel, g.drift), values, w)
        k, res = ctx.k, self.res
        res["pos"][k] = g.pose.translation()
        res["vel"][k] = g.vel
        res["yaw"][k], res["pitch"][k], res["roll"][k] = rot.ypr()
        res["ba"][k] = g.bias.accelerometer()
        res["bg"][k] = g.bias.gyroscope()
        cov = self.covariance(chain, ctx, R_nb)
        if cov is not None:
            out.covariance(k, cov)

    def covariance(self, chain, ctx, R_nb) -> np.ndarray:
        """(3,3) ECEF covariance [m^2] of the antenna of ``ctx``'s epoch now (NaN when GTSAM cannot give it)."""
        sm = chain.smoother
        try:
            P = np.asarray(sm.marginalCovariance(ctx.keys.x) if isinstance(sm, Solved) else window_marginal(sm, ctx.keys.x, 6), dtype=float)
        except RuntimeError:  # indeterminant or not positive definite
            return np.full((3, 3), np.nan)
        J = antenna_jacobian(self.R_ne, R_nb, self.lever)
        return J @ P @ J.T


def antenna_jacobian(R_ecef_nav: np.ndarray, R_nav_imu: np.ndarray, lever_m) -> np.ndarray:
    """(3,6) d antenna_ecef / d (Pose3 tangent [rotation, translation], body frame) of ``nav_T_imu``.

    Antenna ``t + R l``; a perturbation ``exp(w), v`` moves it by
    ``R (w x l) + R v = -R [l]x w + R v``, rotated to ECEF by ``R_ecef_nav``.
    """
    x, y, z = np.asarray(lever_m, dtype=float)
    skew = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    return R_ecef_nav @ np.hstack([-R_nav_imu @ skew, R_nav_imu])


def _result(out: Output, res: dict, p: InsParams, t_wall: float, origin) -> InsResult:
    sol = out.solution(p.method, time.perf_counter() - t_wall)
    return InsResult(sol, res["pos"], res["vel"], res["yaw"], res["roll"], res["pitch"], res["ba"], res["bg"], np.asarray(origin), p, out.sources)


__all__ = ["BRIDGED", "InsResult", "InsStates", "antenna_jacobian", "combined_params", "run_ins"]
