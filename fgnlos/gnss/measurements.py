"""From observations and broadcast ephemeris to an estimator-ready RangeTable.

The measurement model (conventions.md): the pseudorange reaching an
estimator is corrected for the satellite clock (incl. the relativistic term)
and group delay (GPS TGD, BeiDou TGD1 for B1I), the Klobuchar ionosphere
(scaled from L1 to the signal frequency) and the Saastamoinen troposphere;
the geometric range keeps the Sagnac term (see :mod:`fgnlos.gnss.geometry`).

The atmosphere, elevation mask and weights depend on the receiver position,
so they are re-evaluated at every Gauss-Newton iteration of the WLS (as
RTKLIB's ``estpos`` does) and frozen at the converged fix in the returned
table, which is therefore a fixed point: the frozen-table WLS
(:func:`fgnlos.gnss.wls.solve_wls`) and the snapshot graph reproduce it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from fgnlos.errors import ConfigError

from .constants import FREQ_B1I_HZ, FREQ_G1_BASE_HZ, FREQ_G1_STEP_HZ, FREQ_L1_HZ, SPEED_OF_LIGHT_MPS, SYSTEMS
from .corrections import KLOBUCHAR_DEFAULT_ALPHA, KLOBUCHAR_DEFAULT_BETA, iono_scale, klobuchar_l1_m, saastamoinen_m
from .geometry import ecef_to_geodetic_rad, elevation_azimuth
from .types import NlosDecisions, ObsData, RangeTable
from .weights import WeightParams, pseudorange_variance_m2
from .wls import WlsParams, WlsResult, _solution, gauss_newton_batch


@dataclass
class MeasurementParams:
    """Which measurements enter and how they are corrected and weighted."""

    systems: tuple[str, ...] = ("G", "C")
    elev_mask_deg: float = 15.0
    cn0_mask_dbhz: float = 0.0
    iono: str = "klobuchar"  # 'klobuchar' | 'none'
    tropo: str = "saastamoinen"  # 'saastamoinen' | 'none'
    weights: WeightParams = field(default_factory=WeightParams)

    def __post_init__(self):
        bad = [s for s in self.systems if s not in SYSTEMS]
        if bad:
            raise ConfigError("gnss.systems", f"unknown system letter(s) {bad}; use RINEX letters {', '.join(SYSTEMS)}")
        if not self.systems:
            raise ConfigError("gnss.systems", "no system selected")
        if self.iono not in ("klobuchar", "none"):
            raise ConfigError("gnss.iono", f"unknown ionosphere model '{self.iono}' (klobuchar, none)")
        if self.tropo not in ("saastamoinen", "none"):
            raise ConfigError("gnss.tropo", f"unknown troposphere model '{self.tropo}' (saastamoinen, none)")
        if not 0.0 <= self.elev_mask_deg < 90.0:
            raise ConfigError("gnss.elev_mask_deg", f"{self.elev_mask_deg} is not in [0, 90)")


def carrier_frequency_hz(sat: np.ndarray, glo_freq_num: dict | None = None) -> np.ndarray:
    """Carrier frequency of the primary signal of each row [Hz] (NaN when unknown)."""
    sysl = np.asarray(sat).astype("<U1")
    f = np.full(len(sysl), np.nan)
    f[np.isin(sysl, ["G", "E", "J"])] = FREQ_L1_HZ
    f[sysl == "C"] = FREQ_B1I_HZ
    if glo_freq_num:
        for k in np.nonzero(sysl == "R")[0]:
            num = glo_freq_num.get(str(sat[k]))
            if num is not None:
                f[k] = FREQ_G1_BASE_HZ + num * FREQ_G1_STEP_HZ
    return f


@dataclass
class _Rows:
    epoch_idx: np.ndarray
    sat: np.ndarray
    system: np.ndarray
    t_rx: np.ndarray
    code_m: np.ndarray
    pr_sat_corrected_m: np.ndarray
    states: object
    freq_hz: np.ndarray
    cn0_dbhz: np.ndarray


def _row_model(rows: _Rows, epoch_time_s, nav, params: MeasurementParams):
    """Closure: receiver positions per row -> corrected pr, variance, usable, and the parts."""
    alpha = getattr(nav, "iono_gps_alpha", None)
    beta = getattr(nav, "iono_gps_beta", None)
    if alpha is None or beta is None or not np.any(alpha):
        alpha, beta = KLOBUCHAR_DEFAULT_ALPHA, KLOBUCHAR_DEFAULT_BETA
    mask_rad = np.radians(params.elev_mask_deg)
    scale = iono_scale(rows.freq_hz)
    valid = rows.states.valid & np.isfinite(rows.pr_sat_corrected_m)
    cn0_ok = ~(rows.cn0_dbhz < params.cn0_mask_dbhz) if params.cn0_mask_dbhz > 0 else np.ones(len(valid), bool)

    def parts(pos_epochs, sel=None):
        """Every row's corrections at ``pos_epochs`` (E,3), or only those of the row indices ``sel``."""
        def at(a):
            return a if sel is None or a is None or np.ndim(a) == 0 else a[sel]

        init_ep = np.linalg.norm(pos_epochs, axis=1) > 1e6
        safe = np.where(init_ep[:, None], pos_epochs, [6378137.0, 0, 0])
        lat_e, lon_e, h_e = (np.atleast_1d(v) for v in ecef_to_geodetic_rad(safe))
        k = at(rows.epoch_idx)
        initialised, lat, lon, h = init_ep[k], lat_e[k], lon_e[k], h_e[k]
        el, az = elevation_azimuth(at(rows.states.pos_ecef_m), safe[k], lat, lon)
        iono = np.zeros(len(el))
        tropo = np.zeros(len(el))
        if params.iono == "klobuchar":
            iono = np.where(initialised, klobuchar_l1_m(at(rows.t_rx), lat, lon, el, az, alpha, beta) * at(scale), 0.0)
        if params.tropo == "saastamoinen":
            tropo = np.where(initialised, saastamoinen_m(lat, h, el), 0.0)
        # before the first fix the geometry is unknown: no mask, unit weights (RTKLIB does the same)
        el_w = np.where(initialised, el, np.pi / 2)
        ura = rows.states.ura_m
        var = pseudorange_variance_m2(params.weights, el_w, at(rows.cn0_dbhz), at(rows.system), iono, None if ura is None else at(ura))
        usable = at(valid) & at(cn0_ok) & (~initialised | (el >= mask_rad))
        pr = at(rows.pr_sat_corrected_m) - iono - tropo
        return pr, var, usable, el, az, iono, tropo

    def model(pos_epochs, sel=None):
        pr, var, usable, *_ = parts(pos_epochs, sel)
        return pr, var, usable

    return model, parts


def build_range_table(
    obs: ObsData,
    nav,
    params: MeasurementParams | None = None,
    wls_params: WlsParams | None = None,
    epoch_mask: np.ndarray | None = None,
) -> tuple[RangeTable, WlsResult]:
    """Correct every pseudorange, solve WLS per epoch, and freeze the corrections at the fix.

    Parameters
    ----------
    obs : observations (rows of the systems in ``params.systems`` are used)
    nav : navigation data from :func:`fgnlos.gnss.rinex_nav.read_nav`
    epoch_mask : optional (n_epochs,) bool, epochs to keep (e.g. a TOW window)

    Returns
    -------
    (table, wls) : the RangeTable (corrections, elevation and sigma evaluated
    at each epoch's WLS fix, or at the nearest earlier fix / the header's
    approximate position for unsolved epochs) and the WLS result on it.
    """
    from .orbits import satellite_states

    params = params or MeasurementParams()
    wls_params = wls_params or WlsParams()
    t0 = time.perf_counter()
    keep_ep = np.ones(obs.n_epochs, bool) if epoch_mask is None else np.asarray(epoch_mask, bool)
    ep_new = np.cumsum(keep_ep) - 1
    row_sel = np.isin(obs.system, list(params.systems)) & keep_ep[obs.epoch_idx]
    o = obs.take(row_sel)
    epoch_time = obs.epoch_time_s[keep_ep]
    n_epochs = len(epoch_time)
    epoch_idx = ep_new[o.epoch_idx]
    order = np.argsort(epoch_idx, kind="stable")
    o = o.take(order)
    epoch_idx = epoch_idx[order]
    t_rx = epoch_time[epoch_idx]

    # transmit time: t_tx = t_rx - P/c - dt_sat (two passes, as RTKLIB satposs)
    t_tx = t_rx - o.code_m / SPEED_OF_LIGHT_MPS
    st = satellite_states(nav, o.sat, t_tx)
    t_tx = t_tx - np.where(np.isfinite(st.clock_s), st.clock_s, 0.0)
    st = satellite_states(nav, o.sat, t_tx)
    pr_sat = o.code_m + SPEED_OF_LIGHT_MPS * (st.clock_s - st.group_delay_s)
    freq = carrier_frequency_hz(o.sat, getattr(nav, "glo_freq_num", None) or o.glo_freq_num)
    rows = _Rows(epoch_idx, o.sat, o.system, t_rx, o.code_m, pr_sat, st, freq, o.cn0_dbhz)
    model, parts = _row_model(rows, epoch_time, nav, params)

    x0 = obs.approx_pos_ecef_m if obs.approx_pos_ecef_m is not None and np.linalg.norm(obs.approx_pos_ecef_m) > 1e6 else np.zeros(3)
    pos, clocks, status, used, resid, iters, sys_list = gauss_newton_batch(
        epoch_idx, n_epochs, o.system, np.where(np.isfinite(st.pos_ecef_m), st.pos_ecef_m, 0.0), model,
        np.broadcast_to(x0, (n_epochs, 3)), wls_params, systems=tuple(s for s in params.systems),
    )
    ref = _reference_positions(pos, x0)
    pr, var, usable, el, az, iono, tropo = parts(ref)
    n = len(epoch_idx)
    table = RangeTable(
        epoch_time_s=epoch_time,
        ref_pos_ecef_m=ref,
        epoch_idx=epoch_idx,
        sat=o.sat,
        pseudorange_m=pr,
        raw_code_m=o.code_m,
        sat_pos_ecef_m=st.pos_ecef_m,
        sat_vel_ecef_mps=st.vel_ecef_mps,
        sat_clock_s=st.clock_s,
        sat_clock_drift_sps=st.clock_drift_sps,
        iono_m=iono,
        tropo_m=tropo,
        elev_rad=el,
        azim_rad=az,
        cn0_dbhz=o.cn0_dbhz,
        doppler_hz=o.doppler_hz,
        phase_cyc=o.phase_cyc,
        lli=o.lli,
        wavelength_m=SPEED_OF_LIGHT_MPS / freq,
        sigma_m=np.sqrt(var),
        usable=usable & np.isfinite(pr),
        nlos=NlosDecisions.none(n),
        epoch_flag=obs.epoch_flag[keep_ep].astype(np.int8),
    )
    unsolved = ~np.all(np.isfinite(pos), axis=1) & (status == "")
    status[unsolved] = "unsolved"
    sol = _solution("wls", epoch_time, table, pos, clocks, status, used, sys_list, wls_params, time.perf_counter() - t0)
    return table, WlsResult(solution=sol, residual_m=resid, used=used, iterations=iters)


def _reference_positions(pos: np.ndarray, fallback: np.ndarray) -> np.ndarray:
    """Each epoch's fix, else the previous fix, else the next, else ``fallback``."""
    ref = pos.copy()
    ok = np.all(np.isfinite(ref), axis=1)
    if not ok.any():
        ref[:] = fallback
        return ref
    idx = np.where(ok, np.arange(len(ref)), -1)
    prev = np.maximum.accumulate(idx)
    first = np.argmax(ok)
    prev[prev < 0] = first
    return ref[prev]
