"""Odometry (``odom3``: forward speed and yaw rate) as between-epoch factors of the position states.

The graph states are ECEF position (and velocity) per epoch, no attitude, so
the libRSF factor (``OdometryFactor3D4DOF_ECEF``: position plus a yaw state,
a nonlinear Ceres residual) has no direct counterpart. Choice and why:

* **Chord rows on positions only.** The odometry is dead-reckoned into a
  track ``D(t)`` in a frame whose start yaw is 0 (exact constant-turn
  integration per sample interval, :class:`OdometryTrack`). Between epochs
  ``a = k-1`` and ``b = k`` it gives the chord ``D_b - D_a``: its length
  ``L_k`` (arc, lateral slip and the arc-vs-chord shortening included) and
  the change of chord direction between consecutive chords,
  ``dtheta_k = yaw(D_k - D_{k-1}) - yaw(D_{k-1} - D_{k-2})`` (ENU yaw,
  counter-clockwise). Two rows per epoch use them:

  - *speed row* (keys ``x_{k-1}, x_k``): ``u_k . E_h (x_k - x_{k-1}) = L_k``,
    ``u_k`` the unit chord direction in local ENU, ``E_h`` the east/north
    columns of ``ecef_R_enu``. The chord length is insensitive to a heading
    error to first order, so a heading reference a few degrees off moves
    the row by ``L (1 - cos d)`` (1.4 cm at 10 m and 3 deg).
  - *turn row* (keys ``x_{k-2}, x_{k-1}, x_k``):
    ``yaw(c_k) - yaw(c_{k-1}) = dtheta_k``, with ``c`` the ENU chords of
    the position states, linearised at the reference chords ``c0``:
    ``yaw(c) ~ yaw(c0) + g . (c - c0)``, ``g = perp(u)/L`` (``g . c0 = 0``).
    The yaw rate is relative information only; the absolute heading stays
    what the GNSS positions make it (the states carry no heading).
  - *vertical row* (keys ``x_{k-1}, x_k``): the up component of the chord
    equals the body ``v_z dt``, the zero-pitch assumption of libRSF's
    4-DOF model, with a road-grade allowance ``grade_sigma * L``.

  Versus ``p_k - p_{k-1} = R(heading_{k-1} + w dt/2) [s dt, 0, 0]`` with the
  heading taken from the velocity estimate: that makes the (noisy) GNSS
  heading a fixed parameter of a strong factor; a 5 deg error at 10 m is a
  0.9 m cross-track pull, and the yaw rate then barely enters. Velocity rows
  (``|v| = s``, direction change of ``v``) only reach the positions through
  the constant-velocity model's 1.6 m/step sigma (``accel_sigma 3 m/s^2``),
  which is too loose to carry the odometry's 5 cm/step. Chord rows also work
  with ``motion: rw`` (no velocity states).

* **Linearisation.** Rows are linear in the position states; the only
  linearisation is of ``yaw(c)`` and of the chord direction ``u``, done at a
  *reference heading*: the dead-reckoned track rotated onto the initial
  fixes (``init`` positions, e.g. WLS), a 2-D least-squares rotation
  (closed-form, Kabsch) over a sliding window of ``+-heading_window_s``
  (:func:`reference_yaw_offset`). The window absorbs a gyro bias; where the
  track moved less than ``min_spread_m`` in it the window is widened up to
  8 times, else the nearest fitted offset is used. Known weakness: NLOS
  biases of the fixes that persist over the window rotate the fit (on the
  simulated canyon drive the offsets spread over tens of degrees around the
  truth). Refitting the reference to the graph's own solution (two passes)
  is 0.5 m better in batch but would use future data in the window, so it is
  not done. The reference does not depend on the graph's state, so the same
  rows serve the window (built once when the epoch enters, never
  relinearised: GTSAM's ``LinearContainerFactor`` is fixed) and the batch
  (initial values from per-epoch fixes, far noisier than the reference
  fitted over many of them). Second-order error of the turn row:
  ``|c - c0|^2 / L^2`` rad, 2.5 mrad for a 0.5 m chord error at 10 m.
  The fit uses fixes up to ``heading_window_s`` ahead: keep it within the
  window's lag (default 10 s, the half-width default is 10 s too) so the
  smoother's outputs use no later data than they wait for anyway.

* **Standstill.** When the chord is shorter than ``min_move_m`` the heading
  is undefined: only a zero-motion row ``x_k - x_{k-1} = R_enu D`` (three
  rows, ``D`` the dead-reckoned displacement, about 0) is added, and no turn
  row that involves this chord.

* **Noise.** The ``odom3`` variances are per sample; integrated over an
  interval the sigmas add linearly (``sigma * dt``, noise taken as fully
  correlated inside the interval): independent samples at 50 Hz would
  otherwise claim a sqrt(50) smaller error over one second than a single
  1 Hz sample, which a speed scale error does not allow. The turn row adds
  the lateral-speed sigma over the chord length.

All factors are GTSAM-native: the speed/vertical/standstill rows go into the
engine's single linear factor of the epoch (``ctx.linear``), the 3-key turn
row is one extra ``LinearContainerFactor`` (no Python ``CustomFactor``).
Hand-written: the integration and the 2-D Kabsch fit (a few numpy lines,
vectorised with cumulative sums; no library does the planar case cheaper).
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from fgnlos.error_models import MaxMixture, is_gaussian
from fgnlos.errors import ConfigError
from fgnlos.frames import ecef_R_enu

from .base import (LinearRowDiagnostics, LinearRows, MixtureRows, RobustRows, add_rows, linear_factor, mixture_factor, report_excluded,
                   rows_factor, rows_residual)


@dataclass(frozen=True)
class OdometryParams:
    """Settings of the odometry rows (config keys ``graph.odometry_<name>``; SI units)."""

    min_move_m: float = 0.3  # chord shorter than this: standstill (zero-motion rows only)
    heading_window_s: float = 10.0  # half-width of the reference-heading fit [s]
    min_spread_m: float = 15.0  # RMS extent of the dead-reckoned track a fit window needs [m]
    max_gap_s: float = 3.0  # an interval with a longer gap between odom3 samples gets no rows [s]
    speed_sigma_floor_mps: float = 0.01  # added to the file's speed sigma [m/s]
    yaw_rate_sigma_floor_radps: float = 0.001  # added to the file's yaw-rate sigma [rad/s]
    grade_sigma: float = 0.05  # road grade allowance of the vertical row [m/m]; 0 = file's v_z sigma only
    vertical: bool = True  # add the vertical (zero-pitch) row
    turn: bool = True  # add the turn (yaw-rate) rows

    def __post_init__(self):
        for f in fields(self):
            v = getattr(self, f.name)
            if isinstance(f.default, bool):
                if not isinstance(v, bool):
                    raise ConfigError(f"graph.odometry_{f.name}", f"expected true/false, got {v!r}")
                continue
            try:
                fv = float(v)
            except (TypeError, ValueError):
                raise ConfigError(f"graph.odometry_{f.name}", f"expected a number, got {v!r}") from None
            if not (fv >= 0 and np.isfinite(fv)) or (fv == 0 and f.name in ("heading_window_s", "max_gap_s")):
                raise ConfigError(f"graph.odometry_{f.name}", f"must be {'positive' if f.name in ('heading_window_s', 'max_gap_s') else 'non-negative'}, got {v!r}")
            object.__setattr__(self, f.name, fv)



class OdometryTrack:
    """Dead-reckoned odometry: cumulative yaw, track and sigma integrals, evaluated at any time.

    Frame ``D``: start at the origin, start yaw 0 (body x along D's x axis),
    yaw counter-clockwise (body z up), horizontal; ``z`` integrates the body
    ``v_z`` (zero pitch). Per sample interval the motion is a constant turn
    at the mean speed and the trapezoid yaw increment ``dpsi``: displacement
    ``R(psi_mid) v_mean dt sinc(dpsi/2)`` (exact for constant speed and turn
    rate). Between samples the quantities are interpolated linearly.
    """

    def __init__(self, odo, p: OdometryParams):
        self.p = p
        t = np.asarray(odo.time_s, dtype=float)
        self.t = t
        self.n = len(t)
        if self.n < 2:
            return
        dt = np.diff(t)
        wz = odo.turn_rate_radps[:, 2]
        dpsi = 0.5 * (wz[1:] + wz[:-1]) * dt
        self.psi = np.r_[0.0, np.cumsum(dpsi)]
        v = 0.5 * (odo.vel_mps[1:] + odo.vel_mps[:-1])
        mid = self.psi[:-1] + 0.5 * dpsi
        shrink = np.sinc(dpsi / (2 * np.pi))  # np.sinc(x) = sin(pi x)/(pi x): sin(dpsi/2)/(dpsi/2)
        c, s = np.cos(mid), np.sin(mid)
        seg = np.stack([(c * v[:, 0] - s * v[:, 1]) * shrink * dt, (s * v[:, 0] + c * v[:, 1]) * shrink * dt, v[:, 2] * dt], axis=1)
        self.D = np.vstack([np.zeros(3), np.cumsum(seg, axis=0)])
        sv = np.sqrt(odo.vel_var_m2ps2) + p.speed_sigma_floor_mps
        sw = np.sqrt(odo.turn_rate_var_rad2ps2[:, 2]) + p.yaw_rate_sigma_floor_radps
        # cumulative sigma integrals (linear addition inside an interval, see the module doc)
        self.S_v = np.vstack([np.zeros(3), np.cumsum(0.5 * (sv[1:] + sv[:-1]) * dt[:, None], axis=0)])
        self.S_w = np.r_[0.0, np.cumsum(0.5 * (sw[1:] + sw[:-1]) * dt)]
        big = dt > p.max_gap_s
        self.gaps = (t[:-1][big], t[1:][big])  # (start, end) of the sample gaps longer than max_gap_s

    def covers(self, t_a: float, t_b: float) -> bool:
        """True when [t_a, t_b] lies inside the samples and overlaps no gap longer than ``max_gap_s``."""
        if self.n < 2 or t_a < self.t[0] - 1e-6 or t_b > self.t[-1] + 1e-6:
            return False
        g0, g1 = self.gaps
        return not np.any((g0 < t_b) & (g1 > t_a))

    def at(self, t_s):
        """(D (...,3) [m], psi [rad], S_v (...,3) [m], S_w [rad]) at times ``t_s`` (clipped to the samples)."""
        t_s = np.asarray(t_s, dtype=float)
        D = np.stack([np.interp(t_s, self.t, self.D[:, i]) for i in range(3)], axis=-1)
        S_v = np.stack([np.interp(t_s, self.t, self.S_v[:, i]) for i in range(3)], axis=-1)
        return D, np.interp(t_s, self.t, self.psi), S_v, np.interp(t_s, self.t, self.S_w)


def reference_yaw_offset(time_s, dr_xy_m, fix_en_m, half_window_s: float, min_spread_m: float) -> np.ndarray:
    """Per-epoch rotation [rad, ccw] taking the dead-reckoned track onto the fixes, NaN where none fits.

    For each epoch, the 2-D least-squares rotation (Kabsch, closed form:
    ``atan2(sum d x p, sum d . p)`` of the centred point sets) between the
    track points ``dr_xy_m`` and the fixes ``fix_en_m`` (local east/north)
    of the epochs within ``+-half_window_s``. Rows with a NaN fix are left
    out; a window whose track RMS extent is below ``min_spread_m`` gives NaN
    (the rotation is then undetermined) and is retried with the window
    widened 2, 4 and 8 times; still too small: filled from the nearest
    fitted epoch (unwrapped). All NaN when no window fits.
    """
    t = np.asarray(time_s, dtype=float)
    ok = np.all(np.isfinite(fix_en_m), axis=1) & np.all(np.isfinite(dr_xy_m), axis=1)
    d = np.where(ok[:, None], dr_xy_m, 0.0)
    p = np.where(ok[:, None], fix_en_m, 0.0)
    o = ok.astype(float)
    # cumulative sums of the terms of the centred cross-covariance
    terms = np.stack([o, d[:, 0], d[:, 1], p[:, 0], p[:, 1], d[:, 0] * p[:, 0] + d[:, 1] * p[:, 1],
                      d[:, 0] * p[:, 1] - d[:, 1] * p[:, 0], (d**2).sum(axis=1)], axis=1)
    C = np.vstack([np.zeros(terms.shape[1]), np.cumsum(terms, axis=0)])
    alpha = np.full(len(t), np.nan)
    good = np.zeros(len(t), dtype=bool)
    # widen the window (x2, x4, x8) where the track moved too little for a fit (stops, slow driving)
    for scale in (1.0, 2.0, 4.0, 8.0):
        h = half_window_s * scale
        lo = np.searchsorted(t, t - h, side="left")
        hi = np.searchsorted(t, t + h, side="right")
        n, de, dn, pe, pn, dot, cross, dd = (C[hi] - C[lo]).T
        with np.errstate(invalid="ignore", divide="ignore"):
            dot_c = dot - (de * pe + dn * pn) / n
            cross_c = cross - (de * pn - dn * pe) / n
            spread2 = (dd - (de**2 + dn**2) / n) / n
            a = np.arctan2(cross_c, dot_c)
        new = ~good & (n >= 3) & (spread2 >= min_spread_m**2)
        alpha[new] = a[new]
        good |= new
    out = np.full(len(t), np.nan)
    if not good.any():
        return out
    idx = np.flatnonzero(good)
    a = np.unwrap(alpha[idx])
    nearest = np.clip(np.searchsorted(idx, np.arange(len(t))), 0, len(idx) - 1)
    prev = np.clip(nearest - 1, 0, len(idx) - 1)
    take_prev = np.abs(idx[prev] - np.arange(len(t))) < np.abs(idx[nearest] - np.arange(len(t)))
    out[:] = a[np.where(take_prev, prev, nearest)]
    out[idx] = a
    return np.mod(out + np.pi, 2 * np.pi) - np.pi


@dataclass
class _Chord:
    """What the next epoch's turn row needs of the chord that ends at epoch ``k``."""

    k: int
    x_key: int
    x0: np.ndarray  # linearisation value of x_k used in the odometry factors
    start: tuple | None = None  # (key, x0) of the chord's first epoch; None: no moving chord ends at k
    g_ecef: np.ndarray | None = None  # (3,) d yaw(chord) / d x_k [rad/m]
    yaw_ref: float = np.nan  # reference ENU yaw of the chord [rad]
    yaw_dr: float = np.nan  # yaw of the dead-reckoned chord [rad]
    lat_sigma_rad: float = 0.0  # lateral-speed part of the turn-row sigma [rad]
    S_w_mid: float = np.nan  # cumulative yaw-rate sigma at the chord's middle time [rad]


class OdometrySource:
    """FactorSource of the odometry rows (see the module docstring).

    Parameters
    ----------
    odometry : the drive's ``odom3`` records (:func:`fgnlos.io.odometry.read_odometry`, an ``fgnlos.io.smartloc.Odometry``), same clock as ``epoch_time_s``.
    epoch_time_s : (E,) the RangeTable's epoch times [s].
    init_pos_ecef_m : (E,3) per-epoch fixes (e.g. WLS; NaN where none) for the reference heading.
    params : :class:`OdometryParams`.

    ``n_rows`` (E,3) counts per epoch the speed-or-standstill, turn and
    vertical rows added, for diagnostics and tests. One source serves one
    graph run (it keeps the previous epoch's chord between calls).
    """

    name = "odometry"
    applies_error_model = True  # its rows take ``error_model('odometry')`` here (the turn row is a factor of its own)

    def __init__(self, odometry, epoch_time_s, init_pos_ecef_m, params: OdometryParams | None = None):
        self.p = params or OdometryParams()
        self.track = OdometryTrack(odometry, self.p)
        t = np.asarray(epoch_time_s, dtype=float)
        self.epoch_time_s = t
        E = len(t)
        self.n_rows = np.zeros((E, 3), dtype=int)
        self.offset = np.full(E, np.nan)  # reference rotation dead-reckoned -> local ENU [rad, ccw]
        self._R = None  # (E,3,3) ecef_R_enu per epoch
        self._last: _Chord | None = None
        fix = np.asarray(init_pos_ecef_m, dtype=float)
        ok = np.all(np.isfinite(fix), axis=1)
        if self.track.n < 2 or not ok.any():
            return
        import pymap3d

        o = fix[np.flatnonzero(ok)[0]]
        lat, lon, _ = pymap3d.ecef2geodetic(fix[:, 0], fix[:, 1], fix[:, 2], deg=False)
        lat0, lon0, _ = pymap3d.ecef2geodetic(*o, deg=False)
        lat = np.where(ok, lat, lat0)
        lon = np.where(ok, lon, lon0)
        R0 = ecef_R_enu(float(lat0), float(lon0))
        en = np.full((E, 2), np.nan)
        en[ok] = ((fix[ok] - o) @ R0)[:, :2]
        D, _, Sv, _ = self.track.at(t)
        # consecutive-epoch values, vectorised (add() falls back to track.at for a skipped epoch)
        self._D_ep, self._Sv_ep = D, Sv
        self._Sw_mid = self.track.at(0.5 * (t[1:] + t[:-1]))[3] if E > 1 else np.zeros(0)
        self._covered = np.array([self.track.covers(a, b) for a, b in zip(t[:-1], t[1:])], dtype=bool)
        inside = (t >= self.track.t[0] - 1e-6) & (t <= self.track.t[-1] + 1e-6)
        dr = np.where(inside[:, None], D[:, :2], np.nan)
        self.offset = reference_yaw_offset(t, dr, en, self.p.heading_window_s, self.p.min_spread_m)
        # local ENU axes at every epoch's fix (ecef_R_enu's columns, vectorised)
        sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
        z = np.zeros(E)
        self._R = np.stack([np.stack([-so, -sl * co, cl * co], -1), np.stack([co, -sl * so, cl * so], -1),
                            np.stack([z, cl, sl], -1)], axis=1)

    def add(self, ctx) -> None:
        """The epoch's rows under the odometry's error model; reported (not table rows), with the rows left out by cause.

        Excluded (one per row not added): ``not_covered`` (the odometry does
        not span the epoch pair), ``no_heading`` (no reference heading in the
        drive), ``turn_outside_window`` (the turn row's first epoch leaves the
        window in this update).
        """
        items, excluded = [], {}
        model = ctx.params.error_model(self.name)
        self._add(ctx, items, excluded, model)
        add_rows(ctx, self.name, "odometry", items, model)
        report_excluded(ctx, self.name, excluded)

    def _add(self, ctx, items: list, excluded: dict, model) -> None:
        last, self._last = self._last, None
        if ctx.params.mode == "snapshot" or self._R is None:
            return
        k, kk = ctx.k, ctx.keys
        here = self._last = _Chord(k, kk.x, np.asarray(ctx.x0[kk.x], dtype=float))
        if ctx.prev is None:
            return
        j, p = ctx.prev.k, self.p
        ta, tb = self.epoch_time_s[j], self.epoch_time_s[k]
        if j == k - 1:
            if not self._covered[j]:
                excluded["not_covered"] = 1
                return
            D, Sv, S_w_mid = self._D_ep[j : k + 1], self._Sv_ep[j : k + 1], float(self._Sw_mid[j])
        else:
            if not self.track.covers(ta, tb):
                excluded["not_covered"] = 1
                return
            D, _, Sv, _ = self.track.at(np.array([ta, tb]))
            S_w_mid = float(self.track.at(0.5 * (ta + tb))[3])
        dD, sv = D[1] - D[0], Sv[1] - Sv[0]  # dead-reckoned chord [m]; integrated sigmas along, lateral, up [m]
        R = self._R[j]  # local ENU axes at the chord's start
        L = float(np.hypot(dD[0], dD[1]))
        xa, xb = ctx.prev.x, kk.x
        off = float(self.offset[k])
        if L < p.min_move_m:
            # standstill: heading undefined, zero-motion rows on all three axes
            if np.isfinite(off):
                c, s = np.cos(off), np.sin(off)
                d_enu, extra = np.array([c * dD[0] - s * dD[1], s * dD[0] + c * dD[1], dD[2]]), 0.0
            else:
                d_enu, extra = np.array([0.0, 0.0, dD[2]]), L
            sig = float(max(sv[0], sv[1], sv[2])) + extra + 1e-3
            items.append(LinearRows([(xa, -_I3), (xb, _I3)], R @ d_enu, sig))
            self.n_rows[k, 0] += 3
            return
        if not np.isfinite(off):
            excluded["no_heading"] = 1
            return  # no heading reference anywhere in the drive: no direction for the rows
        yaw_dr = float(np.arctan2(dD[1], dD[0]))
        yaw = yaw_dr + off
        u_en = np.array([np.cos(yaw), np.sin(yaw)])
        a = R[:, :2] @ u_en  # ECEF row of the along-chord component
        items.append(LinearRows([(xa, -a[None]), (xb, a[None])], np.array([L]), float(sv[0])))
        self.n_rows[k, 0] += 1
        if p.vertical:
            up = R[:, 2]
            sig_up = float(np.hypot(sv[2], p.grade_sigma * L)) + 1e-3
            items.append(LinearRows([(xa, -up[None]), (xb, up[None])], np.array([dD[2]]), sig_up))
            self.n_rows[k, 2] += 1
        x0a = np.asarray(ctx.x0.get(xa, last.x0 if last is not None else here.x0), dtype=float)
        g = R[:, :2] @ (np.array([-u_en[1], u_en[0]]) / L)  # d yaw(c) / d c in ECEF: perp(u)/L
        here.start, here.g_ecef, here.yaw_ref, here.yaw_dr = (xa, x0a), g, yaw, yaw_dr
        here.lat_sigma_rad, here.S_w_mid = float(sv[1]) / L, float(S_w_mid)
        if not p.turn or last is None or last.k != j or last.g_ecef is None:
            return
        key_c, x0_c = last.start
        if ctx.params.mode == "window":
            t_c = self.epoch_time_s[_key_index(key_c)] - self.epoch_time_s[0]
            if ctx.t_s - t_c > ctx.params.lag_s - 1e-6:
                excluded["turn_outside_window"] = 1
                return  # x_{k-2} leaves the smoother in this update
        # yaw(c_k) - yaw(c_{k-1}) = dtheta, linearised at the reference chords (g . c0 = 0)
        rhs = _wrap((yaw_dr - last.yaw_dr) - (yaw - last.yaw_ref))
        sig = float(np.sqrt((S_w_mid - last.S_w_mid) ** 2 + here.lat_sigma_rad**2 + last.lat_sigma_rad**2))
        import gtsam

        lin = gtsam.Values()
        lin.insertPoint3(key_c, x0_c)
        lin.insertPoint3(xa, x0a)
        lin.insertPoint3(xb, here.x0)
        row = LinearRows([(xb, g[None]), (xa, -(g + last.g_ecef)[None]), (key_c, last.g_ecef[None])], np.array([rhs]), sig)
        x0 = {key_c: x0_c, xa: x0a, xb: here.x0}
        i = ctx.graph.size()
        if is_gaussian(model):
            ctx.graph.add(linear_factor([row], lin, x0))
            ctx.report(LinearRowDiagnostics(self.name, "odometry", np.zeros(1, int), i, table_rows=False))
        elif isinstance(model, MaxMixture):
            res = rows_residual(row)
            ctx.graph.add(mixture_factor([xb, xa, key_c], res, 1, model))
            ctx.report(MixtureRows(self.name, "odometry", np.zeros(1, int), [res], model, [i], table_rows=False))
        else:
            f = rows_factor(row, model)
            ctx.graph.add(f)
            ctx.report(RobustRows(self.name, "odometry", [f], [sig], model, [i]))
        self.n_rows[k, 1] += 1


def _key_index(key: int) -> int:
    import gtsam

    return int(gtsam.Symbol(key).index())


def _wrap(a: float) -> float:
    return float(np.mod(a + np.pi, 2 * np.pi) - np.pi)


_I3 = np.eye(3)
