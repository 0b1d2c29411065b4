"""Error model of simulated pseudoranges and C/N0 (everything but the geometry).

Stated models (parameters in :class:`fgnlos.sim.params.NoiseParams` / ``ClockParams``):

* LOS C/N0 = 35 + 15 sin(el) dB-Hz (35 at the horizon, 50 at zenith) plus a
  per-satellite offset N(0, 1 dB) fixed over the drive plus epoch noise;
  non-LOS signals lose the path's reflection / diffraction loss.
* Code noise sigma = code_sigma_45_m * 10^((45 - C/N0) / 20): the DLL jitter
  grows as 1/sqrt(C/N0) (RTKLIB-style SNR weighting uses the same shape).
* LOS multipath: a first-order Gauss-Markov process per satellite (time
  constant multipath_tau_s), amplitude multipath_m * cos^2(el): slowly
  varying and largest at low elevation.
* Residual atmosphere after the broadcast models: per satellite a constant
  zenith ionosphere residual N(0, iono_zenith_m^2) times the single-layer
  obliquity factor (350 km shell), plus one zenith troposphere residual
  N(0, tropo_zenith_m^2) per drive times 1.001 / sqrt(0.002001 + sin^2 el).
* Receiver clock: c*dt_G = bias + drift * t + random walk; BeiDou's clock is
  GPS's plus a constant inter-system bias.
"""

from __future__ import annotations

import numpy as np

R_EARTH_M = 6_371_000.0
IONO_SHELL_M = 350_000.0


def cn0_los_dbhz(elev_rad, sat_offset_db=0.0):
    """Mean C/N0 of a LOS signal [dB-Hz]."""
    return 35.0 + 15.0 * np.sin(np.maximum(elev_rad, 0.0)) + sat_offset_db


def code_sigma_m(cn0_dbhz, sigma_45_m: float):
    return sigma_45_m * 10.0 ** ((45.0 - np.asarray(cn0_dbhz, float)) / 20.0)


def iono_obliquity(elev_rad):
    x = R_EARTH_M * np.cos(elev_rad) / (R_EARTH_M + IONO_SHELL_M)
    return 1.0 / np.sqrt(1.0 - x * x)


def tropo_mapping(elev_rad):
    s = np.sin(elev_rad)
    return 1.001 / np.sqrt(0.002001 + s * s)


def gauss_markov(rng: np.random.Generator, n_steps: int, n_proc: int, dt_s: float, tau_s: float) -> np.ndarray:
    """(n_steps, n_proc) unit-variance first-order Gauss-Markov processes."""
    phi = np.exp(-dt_s / tau_s)
    w = rng.standard_normal((n_steps, n_proc))
    x = np.empty_like(w)
    x[0] = w[0]
    q = np.sqrt(1.0 - phi * phi)
    for k in range(1, n_steps):  # recursion over time only; vectorised over satellites
        x[k] = phi * x[k - 1] + q * w[k]
    return x


def receiver_clock_m(rng: np.random.Generator, t_rel_s: np.ndarray, clock_params) -> dict:
    """c*dt per system [m] at times ``t_rel_s`` after the start: {'G': ..., 'C': ...}."""
    bias = rng.uniform(*clock_params.bias_range_m)
    drift = rng.uniform(*clock_params.drift_range_mps)
    isb = rng.uniform(*clock_params.isb_range_m)
    dt = np.diff(t_rel_s, prepend=t_rel_s[:1])
    rw = np.cumsum(rng.standard_normal(len(t_rel_s)) * clock_params.random_walk_mps * np.sqrt(dt))
    g = bias + drift * t_rel_s + rw
    return {"G": g, "C": g + isb}, {"bias_m": bias, "drift_mps": drift, "isb_m": isb}
