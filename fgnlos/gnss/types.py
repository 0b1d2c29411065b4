"""Typed containers passed between the stages of fgnlos.

Everything is a dataclass of numpy arrays, flat over a whole drive where that
keeps the hot loops vectorised: one row per (epoch, satellite) measurement,
``epoch_idx`` pointing into the per-epoch arrays. Units are in every name.

Time is GPS time as one float of seconds since the GPS epoch
(1980-01-06 00:00:00 GPST); see :mod:`fgnlos.gnss.gpstime`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np


def _take(obj, mask_or_idx):
    """Copy of a flat dataclass keeping the rows selected by a mask or index."""
    kwargs = {}
    n = len(obj.epoch_idx)
    for f in fields(obj):
        v = getattr(obj, f.name)
        if isinstance(v, np.ndarray) and v.ndim >= 1 and v.shape[0] == n and f.metadata.get("row", True):
            kwargs[f.name] = v[mask_or_idx]
        else:
            kwargs[f.name] = v
    return type(obj)(**kwargs)


def _per_epoch(default=None):
    """Field marker: an array indexed by epoch, not by measurement row."""
    return field(default=default, metadata={"row": False})


@dataclass
class ObsData:
    """Observations of one RINEX observation file, one row per (epoch, satellite).

    Per satellite system one signal is chosen for each observable (code,
    phase, Doppler, C/N0) from the header's obs types by a stated priority
    (:data:`fgnlos.gnss.rinex_obs.SIGNAL_PRIORITY`). Missing values are NaN.
    """

    path: str
    epoch_time_s: np.ndarray = _per_epoch()  # (n_epochs,) GPS seconds since GPS epoch
    epoch_flag: np.ndarray = _per_epoch()  # (n_epochs,) RINEX epoch flag (0 ok, 1 power failure ...)
    epoch_line: np.ndarray = _per_epoch()  # (n_epochs,) 1-based line of the epoch record
    epoch_idx: np.ndarray = None  # (n,) int
    sat: np.ndarray = None  # (n,) RINEX 3 id, '<U3', e.g. 'G02', 'C11'
    code_m: np.ndarray = None  # (n,) pseudorange [m]
    phase_cyc: np.ndarray = None  # (n,) carrier phase [cycles]
    doppler_hz: np.ndarray = None  # (n,) Doppler [Hz]
    cn0_dbhz: np.ndarray = None  # (n,) carrier-to-noise density [dB-Hz]
    lli: np.ndarray = None  # (n,) loss-of-lock indicator of the phase (0 when blank)
    code_type: np.ndarray = None  # (n,) RINEX obs code used for the pseudorange, e.g. 'C1C'
    glo_freq_num: dict = field(default_factory=dict)  # GLONASS slot -> frequency number (header)
    approx_pos_ecef_m: np.ndarray | None = None  # header APPROX POSITION XYZ
    warnings: list = field(default_factory=list)  # non-fatal problems, each one line naming file:line
    header: dict = field(default_factory=dict)  # version, file_system, time_system, receiver, interval_s, compression

    @property
    def n_epochs(self) -> int:
        return len(self.epoch_time_s)

    @property
    def system(self) -> np.ndarray:
        """(n,) system letter of each row."""
        return self.sat.astype("<U1")

    def take(self, mask_or_idx) -> "ObsData":
        return _take(self, mask_or_idx)


@dataclass
class SatStates:
    """Satellite states from broadcast ephemeris at the signal transmit time.

    Positions are in the ECEF frame *of the transmit time*: the Earth rotation
    during the signal flight (Sagnac) is NOT applied here, because GTSAM's
    pseudorange factors and :func:`fgnlos.gnss.geometry.geometric_range`
    apply it inside the range model.
    """

    pos_ecef_m: np.ndarray  # (n,3)
    vel_ecef_mps: np.ndarray  # (n,3)
    clock_s: np.ndarray  # (n,) satellite clock offset incl. relativistic term [s]
    clock_drift_sps: np.ndarray  # (n,) [s/s]
    group_delay_s: np.ndarray  # (n,) GPS TGD / BeiDou TGD1 (B1I) / Galileo BGD E1-E5a [s]
    valid: np.ndarray  # (n,) bool: an ephemeris was found, healthy and in its fit interval
    iode: np.ndarray  # (n,) ephemeris issue used (for diagnostics), -1 when invalid
    ura_m: np.ndarray | None = None  # (n,) broadcast user range accuracy [m] (RTKLIB's ephemeris variance), NaN unknown


@dataclass
class RangeTable:
    """Pseudoranges ready for an estimator, one row per (epoch, satellite).

    ``pseudorange_m`` is corrected for the satellite clock, group delay,
    ionosphere and troposphere, so what is left is (conventions.md)::

        pseudorange_m = |sat_pos - rx| + sagnac(sat_pos, rx) + c * dt_rx[system] + nlos + mp + noise

    which is exactly GTSAM 4.3's ``PseudorangeFactor`` model with a satellite
    clock of 0. An NLOS correction is applied by subtracting it from
    ``pseudorange_m`` and recording it in ``nlos_delay_m`` (estimators use
    ``pseudorange_m`` as it is; the raw value is ``pseudorange_m + nlos_delay_m``). Elevation/azimuth, the atmosphere terms and the weights were
    computed at ``ref_pos_ecef_m`` of the row's epoch (the WLS fix when it
    converged, else the best available prior).
    """

    epoch_time_s: np.ndarray = _per_epoch()  # (n_epochs,)
    ref_pos_ecef_m: np.ndarray = _per_epoch()  # (n_epochs,3) where elevation/corrections were evaluated
    epoch_idx: np.ndarray = None  # (n,)
    sat: np.ndarray = None  # (n,) '<U3'
    pseudorange_m: np.ndarray = None  # (n,) corrected [m]
    raw_code_m: np.ndarray = None  # (n,) as measured [m]
    sat_pos_ecef_m: np.ndarray = None  # (n,3) at transmit time, ECEF of transmit time
    sat_vel_ecef_mps: np.ndarray = None  # (n,3)
    sat_clock_s: np.ndarray = None  # (n,) applied [s]
    sat_clock_drift_sps: np.ndarray = None  # (n,)
    iono_m: np.ndarray = None  # (n,) applied ionospheric delay [m]
    tropo_m: np.ndarray = None  # (n,) applied tropospheric delay [m]
    elev_rad: np.ndarray = None  # (n,)
    azim_rad: np.ndarray = None  # (n,) clockwise from north, [0, 2pi)
    cn0_dbhz: np.ndarray = None  # (n,)
    doppler_hz: np.ndarray = None  # (n,)
    phase_cyc: np.ndarray = None  # (n,)
    lli: np.ndarray = None  # (n,)
    wavelength_m: np.ndarray = None  # (n,)
    sigma_m: np.ndarray = None  # (n,) pseudorange standard deviation from the weighting model [m]
    usable: np.ndarray = None  # (n,) bool: valid ephemeris, above the mask, finite
    nlos_delay_m: np.ndarray = None  # (n,) NLOS delay ALREADY SUBTRACTED from pseudorange_m (0 = none) [m]
    nlos_flag: np.ndarray = None  # (n,) bool, detected NLOS
    truth_nlos: np.ndarray | None = None  # (n,) bool truth label (simulated drives only)
    truth_delay_m: np.ndarray | None = None  # (n,) true extra path (simulated drives only)
    epoch_flag: np.ndarray | None = _per_epoch()  # (n_epochs,) RINEX epoch flag (1 = power failure before this epoch)

    @property
    def n_epochs(self) -> int:
        return len(self.epoch_time_s)

    @property
    def system(self) -> np.ndarray:
        return self.sat.astype("<U1")

    def take(self, mask_or_idx) -> "RangeTable":
        return _take(self, mask_or_idx)

    def epoch_rows(self) -> list[np.ndarray]:
        """Row indices of each epoch (list of length n_epochs)."""
        order = np.argsort(self.epoch_idx, kind="stable")
        bounds = np.searchsorted(self.epoch_idx[order], np.arange(self.n_epochs + 1))
        return [order[bounds[i] : bounds[i + 1]] for i in range(self.n_epochs)]


@dataclass
class Solution:
    """Per-epoch position estimates of one method.

    Unsolved epochs have NaN positions and a non-empty ``status``.
    """

    method: str
    epoch_time_s: np.ndarray  # (n_epochs,) GPS seconds
    pos_ecef_m: np.ndarray  # (n_epochs,3), NaN when unsolved
    clock_m: dict = field(default_factory=dict)  # system letter -> (n_epochs,) c*dt [m]
    n_used: np.ndarray | None = None  # (n_epochs,) measurements used
    n_nlos: np.ndarray | None = None  # (n_epochs,) detected NLOS
    n_corrected: np.ndarray | None = None  # (n_epochs,) NLOS corrected (not excluded)
    n_downweighted: np.ndarray | None = None  # (n_epochs,) robust weight < 0.5
    hdop: np.ndarray | None = None
    pdop: np.ndarray | None = None
    status: np.ndarray | None = None  # (n_epochs,) '' when solved, else a one-line reason
    wall_s: float = 0.0
    # (n_epochs,3,3) covariance of the position in ENU at the solution [m^2] (the estimator's
    # own: WLS normal matrix, GTSAM marginal); None when the estimator gives none, NaN where unsolved
    cov_enu_m2: np.ndarray | None = None

    def __post_init__(self):
        n = len(self.epoch_time_s)
        for name in ("n_used", "n_nlos", "n_corrected", "n_downweighted"):
            if getattr(self, name) is None:
                setattr(self, name, np.zeros(n, dtype=int))
        for name in ("hdop", "pdop"):
            if getattr(self, name) is None:
                setattr(self, name, np.full(n, np.nan))
        if self.status is None:
            self.status = np.array(["" if np.all(np.isfinite(p)) else "unsolved" for p in self.pos_ecef_m], dtype=object)

    @property
    def solved(self) -> np.ndarray:
        return np.all(np.isfinite(self.pos_ecef_m), axis=1)

    @property
    def sigma_enu_m(self) -> np.ndarray | None:
        """(n_epochs,3) 1-sigma standard deviations east, north, up [m] (None without a covariance)."""
        if self.cov_enu_m2 is None:
            return None
        d = np.diagonal(self.cov_enu_m2, axis1=1, axis2=2)
        with np.errstate(invalid="ignore"):
            return np.sqrt(np.where(d >= 0, d, np.nan))


@dataclass
class Truth:
    """Ground truth: geodetic positions (and heading when known) at GPS times."""

    time_s: np.ndarray  # (m,) GPS seconds
    lat_deg: np.ndarray
    lon_deg: np.ndarray
    height_m: np.ndarray  # ellipsoidal
    heading_rad: np.ndarray | None = None  # clockwise from north, NaN where unknown
    source: str = ""
