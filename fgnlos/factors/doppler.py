"""Doppler range-rate factors: GTSAM ``DopplerFactor``'s model, as native factors or stacked linear rows.

GTSAM's model (checked numerically in tests/graph/test_factors.py):
``-lambda*D = u.(v_sat - v_rx) + Sagnac rate + c*(b_k - b_{k-1})/dt - c*drift_sat``
with ``u`` the line of sight from the (fixed) linearisation position, so
the clock drift enters through the two bias states; the RINEX sign
convention (positive Doppler for an approaching satellite) fits as is.
No GTSAM import at module level.
"""

from __future__ import annotations

import numpy as np

from fgnlos.gnss.constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import geometric_range

from .base import FactorRows, LinearRowDiagnostics, LinearRows, MixtureRows, mixture_factor, native_residual, report_excluded
from fgnlos.error_models import MaxMixture, as_m_estimator_model, noise


def doppler_rows(sat_pos_ecef_m, sat_vel_ecef_mps, lin_pos_ecef_m, lambda_doppler_mps, sat_drift_sps, dt_s, los=None):
    """Linear Doppler model of GTSAM 4.3 ``DopplerFactor`` as rows ``A_v v + a (b_k - b_{k-1}) = rhs``.

    Hand-written (vectorised) because the wrapper has no way to get many
    factors' Jacobians in one call; tests/graph/test_factors.py checks it
    against ``DopplerFactor.linearize``. Model::

        u.(v_s - v) + w_e/c (vs_x r_y + s_x v_y - vs_y r_x - s_y v_x) + c (b_k - b_{k-1})/dt - c d_s = -lambda D

    with ``u`` the unit line of sight (Sagnac-rotated, as
    :func:`fgnlos.gnss.geometry.geometric_range`) from ``r`` =
    ``lin_pos_ecef_m`` (``los``: that unit vector when already computed). Returns ``A_v`` (m,3) [-], ``a`` (m,) = c/dt
    [m/s per s of clock], ``rhs`` (m,) [m/s].
    """
    s = np.asarray(sat_pos_ecef_m, dtype=float)
    vs = np.asarray(sat_vel_ecef_mps, dtype=float)
    r = np.asarray(lin_pos_ecef_m, dtype=float)
    u = los if los is not None else geometric_range(s, r)[1]  # r (3,) broadcasts inside
    k = OMEGA_EARTH_RADPS / SPEED_OF_LIGHT_MPS
    A_v = -u + k * np.stack([-s[:, 1], s[:, 0], np.zeros(len(s))], axis=1)
    const = np.einsum("ij,ij->i", u, vs) + k * (vs[:, 0] * r[1] - vs[:, 1] * r[0]) - SPEED_OF_LIGHT_MPS * np.asarray(sat_drift_sps, dtype=float)
    rhs = -np.asarray(lambda_doppler_mps, dtype=float) - const
    a = np.full(len(s), SPEED_OF_LIGHT_MPS / float(dt_s))
    return A_v, a, rhs


def _per_system(L, sys, v_key, prev_clocks, clocks, A_v, a_clk, rhs, sigma):
    """One LinearRows per constellation (a row touches v, b_{k-1}^s, b_k^s: three keys)."""
    for s in sorted(set(sys.tolist())):
        m = sys == s
        L.append(LinearRows([(v_key, A_v[m]), (prev_clocks[s], -a_clk[m][:, None]), (clocks[s], a_clk[m][:, None])], rhs[m], sigma))


class DopplerSource:
    """Doppler rows on ``(v_k, b_{k-1}, b_k)`` of the ECEF position/velocity/clock states.

    Skipped at a chain start and for a constellation whose clock jumped.
    With the Gaussian Doppler error model (default) the model is linear in
    the states, so the rows are computed here with numpy, vectorised over
    the epoch, and go into the epoch's single linear factor (tested equal to
    ``DopplerFactor``'s linearisation): 15-20 native DopplerFactors per
    epoch cost more in iSAM2 than all pseudoranges. A robust Doppler model
    keeps one ``DopplerFactor`` per row (a robust model needs a nonlinear
    factor). A max-mixture model wraps one ``DopplerFactor`` per row in a
    :func:`fgnlos.factors.base.mixture_factor` (component re-chosen at each
    evaluation). ``params``:
    ``error_model('doppler')``, ``doppler_sigma_mps``.

    Excluded rows (of the epoch's valid pseudorange rows): ``no_doppler``
    (no finite Doppler, wavelength or satellite velocity), ``chain_start``
    (no previous epoch to difference the clock with), ``clock_jump`` (the
    constellation's clock is not tied to the previous epoch).
    """

    name = "doppler"

    def __init__(self, params):
        model = params.error_model("doppler")
        self.mixture = model if isinstance(model, MaxMixture) else None
        em = as_m_estimator_model(model)
        self.estimator = None if em is None else em.m_estimator()
        self.sigma = float(params.doppler_sigma_mps)
        self._model = noise(self.sigma, self.estimator) if self.estimator is not None else None

    def add(self, ctx) -> None:
        if ctx.keys.v is None:
            return
        t = ctx.table
        ok = ctx.doppler_ok[ctx.rows]
        rows = ctx.rows[ok]
        if ctx.prev is None:
            report_excluded(ctx, self.name, {"no_doppler": len(ok) - len(rows), "chain_start": len(rows)})
            return
        n_no = len(ok) - len(rows)
        if len(rows) == 0:
            report_excluded(ctx, self.name, {"no_doppler": n_no})
            return
        sys = t.sat[rows].astype("<U1")
        unlinked = [s for s in ctx.keys.clocks if not ctx.linked.get(s, False)]
        n_jump = 0
        if unlinked:
            keep = ~np.isin(sys, unlinked)
            n_jump = len(rows) - int(keep.sum())
            rows, sys = rows[keep], sys[keep]
        if n_no or n_jump:
            report_excluded(ctx, self.name, {"no_doppler": n_no, "clock_jump": n_jump})
        if len(rows) == 0:
            return
        dt = float(ctx.dt_s)
        drift = t.sat_clock_drift_sps[rows]
        drift = np.where(np.isfinite(drift), drift, 0.0)
        if self.mixture is not None:
            import gtsam

            i0, residuals, plain = ctx.graph.size(), [], noise(self.sigma)
            for r, s, dr in zip(rows.tolist(), sys.tolist(), drift.tolist()):
                keys = [ctx.keys.v, ctx.prev.clocks[s], ctx.keys.clocks[s]]
                inner = gtsam.DopplerFactor(*keys, float(t.doppler_hz[r]), float(t.wavelength_m[r]), t.sat_pos_ecef_m[r],
                                            t.sat_vel_ecef_mps[r], ctx.lin_pos_ecef_m, dt, dr, plain)
                res = native_residual(inner, (3, 1, 1))
                residuals.append(res)
                ctx.graph.add(mixture_factor(keys, res, 1, self.mixture))
            ctx.report(MixtureRows(self.name, "doppler", rows, residuals, self.mixture, np.arange(i0, i0 + len(rows))))
            return
        if self.estimator is not None:
            import gtsam

            i0, factors = ctx.graph.size(), []
            for r, s, dr in zip(rows.tolist(), sys.tolist(), drift.tolist()):
                f = gtsam.DopplerFactor(
                    ctx.keys.v, ctx.prev.clocks[s], ctx.keys.clocks[s], float(t.doppler_hz[r]), float(t.wavelength_m[r]),
                    t.sat_pos_ecef_m[r], t.sat_vel_ecef_mps[r], ctx.lin_pos_ecef_m, dt, dr, self._model,
                )
                factors.append(f)
                ctx.graph.add(f)
            ctx.report(FactorRows(self.name, "doppler", rows, factors, np.full(len(rows), self.sigma), self.estimator,
                                  np.arange(i0, i0 + len(rows))))
            return
        A_v, a_clk, rhs = doppler_rows(t.sat_pos_ecef_m[rows], t.sat_vel_ecef_mps[rows], ctx.lin_pos_ecef_m,
                                       t.doppler_hz[rows] * t.wavelength_m[rows], drift, dt, ctx.los_at(rows))
        _per_system(ctx.linear, sys, ctx.keys.v, ctx.prev.clocks, ctx.keys.clocks, A_v, a_clk, rhs, self.sigma)
        # the epoch's linear factor, appended after all sources, is the next factor of the graph
        ctx.report(LinearRowDiagnostics(self.name, "doppler", rows, ctx.graph.size()))


class InsDopplerSource:
    """Doppler rows on ``(V(k), b_{k-1}, b_k)`` of the NavState states: the linear model above at the antenna.

    The antenna velocity is ``R_en (v + R_nb (w x l))``; the lever-arm term
    uses the predicted attitude and the bias-corrected gyro sample at the
    epoch (held fixed, a 1-2 cm/s effect at car turn rates), so the rows stay
    linear in the states. Skipped at a chain start. Excluded rows, as above: ``no_doppler``,
    ``chain_start``. Context: ``ctx.guess``
    (pose, bias), ``ctx.imu``, ``ctx.R_ecef_nav``, ``ctx.antenna_ecef()``.
    """

    name = "doppler"

    def __init__(self):
        self._table = None  # (table, lambda*D [m/s], satellite clock drift with NaN as 0 [s/s], constellation letters) per row

    def _per_row(self, t):
        if self._table is None or self._table[0] is not t:
            drift = t.sat_clock_drift_sps
            self._table = (t, t.doppler_hz * t.wavelength_m, np.where(np.isfinite(drift), drift, 0.0), t.sat.astype("<U1"))
        return self._table

    def add(self, ctx) -> None:
        if not ctx.params.use_doppler:
            return
        t = ctx.table
        ok = ctx.doppler_ok[ctx.rows]
        rows = ctx.rows[ok]
        n_no = len(ok) - len(rows)
        if ctx.start or len(rows) == 0:
            report_excluded(ctx, self.name, {"no_doppler": n_no, "chain_start": len(rows) if ctx.start else 0})
            return
        _, lam_dop, drift, system = self._per_row(t)
        R_en = ctx.R_ecef_nav
        R_nb = ctx.guess.pose.rotation().matrix()
        i = max(int(np.searchsorted(ctx.imu.time_s, ctx.t_gps_s, side="right")) - 1, 0)
        w = ctx.imu.gyro_radps[i] - np.asarray(ctx.guess.bias.gyroscope())
        lv = ctx.params.lever_arm_m
        w_x_l = np.array([w[1] * lv[2] - w[2] * lv[1], w[2] * lv[0] - w[0] * lv[2], w[0] * lv[1] - w[1] * lv[0]])  # w x l (np.cross costs 15 us)
        v_arm = R_en @ (R_nb @ w_x_l)
        A_v, a_clk, rhs = doppler_rows(t.sat_pos_ecef_m[rows], t.sat_vel_ecef_mps[rows], ctx.antenna_ecef(), lam_dop[rows], drift[rows], float(ctx.dt_s))
        rhs = rhs - A_v @ v_arm
        A_nav = A_v @ R_en
        _per_system(ctx.linear, system[rows], ctx.keys.v, ctx.prev.clocks, ctx.keys.clocks, A_nav, a_clk, rhs, ctx.params.doppler_sigma_mps)
        ctx.report(LinearRowDiagnostics(self.name, "doppler", rows, ctx.graph.size()))
        # after the rows' diagnostics: RobustInsDopplerSource takes those back as the one it finds first
        report_excluded(ctx, self.name, {"no_doppler": n_no})
