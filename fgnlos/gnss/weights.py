"""Pseudorange error models: each returns a variance [m^2] per row.

``eq12``
    The paper's eq. 12 (Herrera et al. 2016), C/N0 and elevation::

        var = 1/sin^2(el) * 10^(-(S-T)/a) * ((A / 10^(-(F-T)/a) - 1) * (S-T)/(F-T) + 1)

    with Table 1's a = 30, A = 32, F = 10, T = SNR_threshold = 45 dB-Hz. At
    S = T the bracket is 1 (var = 1/sin^2 el); at S = F it is A. We read the
    result as a variance in m^2 (weight = 1/var, eq. 11), and clamp S at T
    (a signal stronger than the threshold is weighted by elevation alone, as
    in Herrera's model).
``elevation``
    Elevation-only: var = a^2 + b^2 / sin^2(el) (RTKLIB's code model without
    the atmosphere terms), a = b = ``sigma_code_m`` / sqrt(2) * sqrt(2).
``rtklib``
    RTKLIB 2.4.3 ``pntpos`` default variance (the version ``pyrtklib``
    wraps), to compare fixes with RTKLIB under the same weighting::

        efact^2 * 100^2 * (0.003^2 + 0.003^2 / sin el)      (varerr)
        + URA^2                                             (ephemeris, var_uraeph)
        + 0.3^2                                             (ERR_CBIAS)
        + (0.5 * iono)^2 + (0.3 / (sin el + 0.1))^2         (ERR_BRDCI, ERR_SAAS)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.errors import ConfigError

MODELS = ("eq12", "elevation", "rtklib")


@dataclass
class WeightParams:
    """Parameters of the weighting models (Table 1 defaults for eq. 12)."""

    model: str = "eq12"
    a: float = 30.0  # eq. 12 [dB]
    A: float = 32.0  # eq. 12 [-]
    F: float = 10.0  # eq. 12 [dB-Hz]
    T: float = 45.0  # eq. 12 = SNR_threshold [dB-Hz]
    sigma_code_m: float = 0.3  # 'elevation' and 'rtklib': zenith code sigma per term [m]

    def __post_init__(self):
        if self.model not in MODELS:
            raise ConfigError("gnss.weights.model", f"unknown weighting model '{self.model}' (choose from {', '.join(MODELS)})")


_EFACT = {"G": 1.0, "C": 1.0, "E": 1.0, "J": 1.0, "R": 1.5}


def _efact(system) -> np.ndarray:
    """RTKLIB's per-system error factor of each row (one dict look-up per distinct letter)."""
    letters, inverse = np.unique(np.asarray(system), return_inverse=True)
    return np.array([_EFACT.get(s, 1.0) for s in letters.tolist()], dtype=float)[inverse].reshape(np.shape(system))


def pseudorange_variance_m2(params: WeightParams, elev_rad, cn0_dbhz, system=None, iono_m=None, ura_m=None):
    """Variance [m^2] of each pseudorange row under ``params.model``.

    Rows with non-positive elevation get +inf (never used). A missing C/N0
    (NaN) under eq. 12 is treated as S = T (elevation only).
    """
    el = np.asarray(elev_rad, dtype=float)
    sin_el = np.sin(np.clip(el, 1e-3, np.pi / 2))
    if params.model == "eq12":
        s = np.asarray(cn0_dbhz, dtype=float)
        s = np.where(np.isfinite(s), np.minimum(s, params.T), params.T)
        p = params
        k = 10.0 ** (-(p.F - p.T) / p.a)
        var = (1.0 / sin_el**2) * (10.0 ** (-(s - p.T) / p.a) * ((p.A / k - 1.0) * (s - p.T) / (p.F - p.T) + 1.0))
    elif params.model == "elevation":
        var = params.sigma_code_m**2 * (1.0 + 1.0 / sin_el**2)
    else:  # rtklib
        efact = np.ones_like(el) if system is None else _efact(system)
        var = efact**2 * params.sigma_code_m**2 * (1.0 + 1.0 / sin_el)  # RTKLIB 2.4.3: b^2 / sin(el)
        if ura_m is not None:
            var = var + np.where(np.isfinite(ura_m), np.asarray(ura_m, dtype=float) ** 2, 0.0)
        var = var + 0.3**2  # ERR_CBIAS
        if iono_m is not None:
            var = var + (0.5 * np.asarray(iono_m, dtype=float)) ** 2  # ERR_BRDCI
        var = var + (0.3 / (np.sin(np.clip(el, 0, None)) + 0.1)) ** 2  # ERR_SAAS
    return np.where(el > 0, var, np.inf)
