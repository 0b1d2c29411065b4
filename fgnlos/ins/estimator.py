"""``fgo_window_ins``: tightly coupled GNSS/INS in an iSAM2 fixed-lag smoother.

Per GNSS epoch k the graph gains the states of :mod:`fgnlos.ins.sources`
and, between k-1 and k, one ``CombinedImuFactor`` (preintegrated IMU,
bias random walk), the clock model, lever-arm pseudoranges
(``PseudorangeFactorArm``, robust kernel of the method) and Doppler rows.
An epoch with no usable satellite is carried by the IMU alone (status
"bridged"), up to ``max_bridge_s``; each epoch reports the estimate it has
when it leaves the ``lag_s`` window (as ``fgo_window``).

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
  pre-pass; heading from the GNSS velocity at the first epoch faster than
  ``align_speed_mps``, carried back to the chain start by the integrated
  gyro; roll/pitch zero (a level car) with ``init_tilt_sigma_rad``.
"""

from __future__ import annotations

import time
from collections import deque
from dataclasses import dataclass

import gtsam
import numpy as np

from fgnlos.errors import InputError
from fgnlos.frames import ecef_R_enu
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.gnss.types import RangeTable, Solution
from fgnlos.graph.engine import BRIDGED, Output, State, median_clocks, prepare
from fgnlos.graph.params import GraphParams
from fgnlos.graph.sources import linear_factor

from .imu import ImuData, check_imu, normal_gravity_mps2
from .params import InsParams, ins_params
from .sources import InsContext, NavGuess, builtin_sources, ins_keys, preintegrate


@dataclass
class InsResult:
    """Solution (antenna positions) plus the INS states at the reported estimates."""

    solution: Solution
    imu_pos_enu_m: np.ndarray  # (E,3) IMU position in the nav frame
    vel_enu_mps: np.ndarray  # (E,3) IMU velocity in the nav frame
    yaw_enu_rad: np.ndarray  # (E,) counter-clockwise from east
    accel_bias_mps2: np.ndarray  # (E,3)
    gyro_bias_radps: np.ndarray  # (E,3)
    nav_origin_ecef_m: np.ndarray
    params: InsParams


def combined_params(p: InsParams, origin_ecef_m: np.ndarray):
    """GTSAM preintegration parameters (continuous-time covariances, gravity, Earth rate) at the nav origin."""
    from fgnlos.sim.imu import earth_rate_enu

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
    """Initial states from the GNSS-only pre-pass (see module docstring)."""

    def __init__(self, pre, R_ne: np.ndarray, origin: np.ndarray, imu: ImuData, p: InsParams):
        self.pos = (pre.solution.pos_ecef_m - origin) @ R_ne  # antenna, nav frame
        self.vel = pre.vel_ecef_mps @ R_ne
        self.drift = pre.drift_sps
        self.t = pre.solution.epoch_time_s
        self.imu, self.p = imu, p
        speed = np.hypot(self.vel[:, 0], self.vel[:, 1])
        self.fast = np.flatnonzero(np.isfinite(speed) & (speed >= p.align_speed_mps))

    def yaw_at(self, k: int) -> tuple[float, float]:
        """(yaw [rad, ENU], sigma) at epoch k: GNSS heading now or later, carried back by the gyro."""
        later = self.fast[self.fast >= k]
        if len(later) == 0:
            return 0.0, np.pi  # no motion seen: heading unknown
        k1 = int(later[0])
        yaw1 = _yaw_of(self.vel[k1])
        if k1 == k:
            return yaw1, self.p.init_yaw_sigma_rad
        _, gyr, dt = self.imu.between(self.t[k], self.t[k1])
        return yaw1 - float(gyr[:, 2] @ dt), self.p.init_yaw_sigma_rad


def run_ins(table: RangeTable, method: str, imu: ImuData, params: dict | InsParams | None = None,
            init: Solution | None = None, extra_sources=(), nav_origin_ecef_m=None) -> InsResult:
    """Run ``fgo_window_ins[_nc][_<kernel>]`` on ``table`` with ``imu`` (see module docstring).

    ``params``: the ``ins:`` config section (``imu_T_antenna`` required) or
    an :class:`InsParams`. ``init``: per-epoch fixes for the GNSS pre-pass
    (e.g. ``wls``). ``extra_sources``: user factor sources
    (:mod:`fgnlos.ins.sources` protocol), run before the built-in ones.
    Returns an :class:`InsResult`; ``solution`` reports the antenna.
    Bad IMU data (order, gaps, rate) raises :class:`InputError`.
    """
    from fgnlos.graph import run_graph_detailed

    p = params if isinstance(params, InsParams) else ins_params(method, params)
    t_wall = time.perf_counter()
    check_imu(imu, p.imu_rate_hz)
    gp = GraphParams(mode="window", method="fgo_window", kernel=p.kernel, thresholds=p.thresholds, use_doppler=p.use_doppler)
    prep = prepare(table, gp, init)
    E = table.n_epochs
    times = np.asarray(table.epoch_time_s, float)
    if E and (imu.time_s[0] > times[-1] or imu.time_s[-1] < times[0]):
        raise InputError(imu.source or None, f"IMU data ({imu.time_s[0]:.1f}-{imu.time_s[-1]:.1f} GPS s) does not overlap the GNSS epochs ({times[0]:.1f}-{times[-1]:.1f} GPS s)")
    pre = run_graph_detailed(table, "fgo_window" + ("" if p.kernel == "none" else "_" + p.kernel), gp, init)
    ok = pre.solution.solved
    out = Output(prep)
    res = dict(pos=np.full((E, 3), np.nan), vel=np.full((E, 3), np.nan), yaw=np.full(E, np.nan), ba=np.full((E, 3), np.nan), bg=np.full((E, 3), np.nan))
    if not ok.any():
        for k in range(E):
            out.fail(k, pre.solution.status[k] or "no GNSS fix to start the INS")
        return _result(out, res, p, t_wall, np.full(3, np.nan))
    origin = np.asarray(nav_origin_ecef_m if nav_origin_ecef_m is not None else pre.solution.pos_ecef_m[np.flatnonzero(ok)[0]], float)
    lat, lon, _ = ecef_to_geodetic_rad(origin)
    R_ne = ecef_R_enu(float(lat), float(lon))
    ecef_T_nav = gtsam.Pose3(gtsam.Rot3(R_ne), origin)
    pparams = combined_params(p, origin)
    align = _Align(pre, R_ne, origin, imu, p)
    systems = sorted(set(prep.system[prep.valid].tolist()))
    sources = list(extra_sources) + builtin_sources(p)
    claimed = np.zeros(len(prep.pr_m), bool)
    lever = p.lever_arm_m
    isam = gtsam.ISAM2Params()
    isam.setRelinearizeThreshold(p.relinearize_threshold)
    isam.relinearizeSkip = p.relinearize_skip
    isam.findUnusedFactorSlots = True

    def read(values, keys) -> NavGuess:
        return NavGuess(values.atPose3(keys.x), np.asarray(values.atVector(keys.v)), values.atConstantBias(keys.b),
                        {s: values.atDouble(key) for s, key in keys.clocks.items()}, float(values.atVector(keys.d)[0]))

    def record(ctx, values):
        g = read(values, ctx.keys)
        ant = np.asarray(ecef_T_nav.transformFrom(g.pose.transformFrom(lever)))
        out.record(ctx, State(ant, g.clocks, R_ne @ g.vel, g.drift), values)
        k = ctx.k
        res["pos"][k] = g.pose.translation()
        res["vel"][k] = g.vel
        res["yaw"][k] = g.pose.rotation().yaw()
        res["ba"][k] = g.bias.accelerometer()
        res["bg"][k] = g.bias.gyroscope()

    window: deque = deque()
    smoother = None
    last = None  # (ctx, NavGuess estimate)
    t_last_meas = -np.inf
    covered = (times >= imu.time_s[0]) & (times <= imu.time_s[-1] + 1.0 / max(imu.rate_hz, 1e-9))

    def flush(values=None):
        nonlocal last, window
        if window:
            values = values if values is not None else smoother.calculateEstimate()
            while window:
                record(window.popleft(), values)
        last = None

    for k in range(E):
        rows = prep.rows[k]
        if not covered[k]:
            flush()
            out.fail(k, "no IMU data at this epoch")
            continue
        if last is not None and len(rows) == 0 and times[k] - t_last_meas > p.max_bridge_s:
            flush()
            out.fail(k, f"no usable satellites for more than {p.max_bridge_s:g} s")
            continue
        keys = ins_keys(k, systems)
        if last is None:
            if not ok[k] or len(rows) == 0:
                out.fail(k, pre.solution.status[k] or "no GNSS fix to start the INS")
                continue
            yaw, yaw_sigma = align.yaw_at(k)
            R = gtsam.Rot3.Yaw(yaw)
            pose = gtsam.Pose3(R, align.pos[k] - R.matrix() @ lever)
            clocks = median_clocks(prep, k, pre.solution.pos_ecef_m[k])
            clocks = {s: clocks.get(s, 0.0) for s in systems}
            guess = NavGuess(pose, align.vel[k].copy(), gtsam.imuBias.ConstantBias(), clocks, float(np.nan_to_num(align.drift[k])))
            p0 = p if yaw_sigma == p.init_yaw_sigma_rad else _with_yaw_sigma(p, yaw_sigma)
            ctx = InsContext(table, p0, k, float(prep.t_s[k]), None, rows, prep.pr_m, prep.doppler_ok, keys, None, guess, None,
                             ecef_T_nav, imu, float(times[k]), None, pparams, claimed)
            smoother = gtsam.IncrementalFixedLagSmoother(p.lag_s, isam)
        else:
            pctx, pest = last
            dt = float(times[k] - times[pctx.k])
            pim = preintegrate(imu, float(times[pctx.k]), float(times[k]), pparams, pest.bias)
            nav = pim.predict(gtsam.NavState(pest.pose, pest.vel), pest.bias)
            guess = NavGuess(nav.pose(), np.asarray(nav.velocity()), pest.bias, {s: b + pest.drift * dt for s, b in pest.clocks.items()}, pest.drift)
            ctx = InsContext(table, p, k, float(prep.t_s[k]), dt, rows, prep.pr_m, prep.doppler_ok, keys, pctx.keys, guess, pest,
                             ecef_T_nav, imu, float(times[k]), float(times[pctx.k]), pparams, claimed)
        v = ctx.values
        v.insert(keys.x, guess.pose)
        v.insert(keys.v, np.asarray(guess.vel, float))
        v.insert(keys.b, guess.bias)
        v.insert(keys.d, np.array([guess.drift]))
        ctx.x0.update({keys.d: guess.drift, keys.v: np.asarray(guess.vel, float)})
        for s, key in keys.clocks.items():
            v.insert(key, float(guess.clocks[s]))
            ctx.x0[key] = guess.clocks[s]
        if ctx.prev is not None:
            ctx.x0.update({ctx.prev.d: ctx.prev_guess.drift, ctx.prev.v: ctx.prev_guess.vel})
            ctx.x0.update({ctx.prev.clocks[s]: ctx.prev_guess.clocks[s] for s in systems})
        ctx.stamps.update({key: ctx.t_s for key in [keys.x, keys.v, keys.b, keys.d, *keys.clocks.values()]})
        for src in sources:
            src.add(ctx)
        if ctx.linear:
            lin = gtsam.Values(v)
            if ctx.prev is not None:
                prev_vals = gtsam.Values()
                prev_vals.insert(ctx.prev.d, np.array([ctx.prev_guess.drift]))
                prev_vals.insert(ctx.prev.v, np.asarray(ctx.prev_guess.vel, float))
                for s in systems:
                    prev_vals.insert(ctx.prev.clocks[s], float(ctx.prev_guess.clocks[s]))
                lin.insert(prev_vals)
            ctx.graph.add(linear_factor(ctx.linear, lin, ctx.x0))
        try:
            smoother.update(ctx.graph, v, ctx.stamps)
            values = smoother.calculateEstimate()
        except RuntimeError as e:
            msg = f"graph solve failed: {str(e).strip().splitlines()[0][:80] if str(e).strip() else type(e).__name__}"
            for c in list(window) + [ctx]:
                out.fail(c.k, msg)
            window.clear()
            last = None
            continue
        window.append(ctx)
        last = (ctx, read(values, keys))
        if len(rows):
            t_last_meas = times[k]
        t_next = prep.t_s[k + 1] if k + 1 < E else np.inf
        while window and window[0].t_s < t_next - p.lag_s:
            record(window.popleft(), values)
    flush()
    return _result(out, res, p, t_wall, origin)


def _with_yaw_sigma(p: InsParams, sigma: float) -> InsParams:
    from dataclasses import replace

    return replace(p, init_yaw_sigma_rad=float(sigma))


def _result(out: Output, res: dict, p: InsParams, t_wall: float, origin) -> InsResult:
    sol = out.solution(p.method, time.perf_counter() - t_wall)
    return InsResult(sol, res["pos"], res["vel"], res["yaw"], res["ba"], res["bg"], np.asarray(origin), p)


__all__ = ["BRIDGED", "InsResult", "run_ins", "combined_params"]
