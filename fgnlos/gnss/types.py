"""Typed containers passed between the stages of fgnlos.

Everything is a dataclass of numpy arrays, flat over a whole drive where that
keeps the hot loops vectorised: one row per (epoch, satellite) measurement,
``epoch_idx`` pointing into the per-epoch arrays. Units are in every name.

Every array field of the row tables declares its axis (:func:`_row_field`,
:func:`_epoch_field`): ``take`` slices the per-row ones and keeps the
per-epoch ones whole, and construction checks every length against
``epoch_idx`` (rows) or ``epoch_time_s`` (epochs), so nothing is inferred
from array shapes.

Time is GPS time as one float of seconds since the GPS epoch
(1980-01-06 00:00:00 GPST); see :mod:`fgnlos.gnss.gpstime`.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, fields, is_dataclass

import numpy as np

from fgnlos.errors import InputError


def _row_field(*trailing: int, kinds: str = "", default=MISSING):
    """Field marker: an array of shape ``(n_rows, *trailing)``, one entry per measurement row.

    ``kinds``: the numpy dtype kinds allowed ('b' bool, 'iu' integers; any when empty).
    Also marks a row container (:class:`NlosDecisions`, :class:`RangeTruth`),
    whose own rows are then checked and sliced with the table's.
    """
    return field(default=default, metadata={"axis": "row", "shape": trailing, "kinds": kinds})


def _epoch_field(*trailing: int, kinds: str = "", default=MISSING):
    """Field marker: an array of shape ``(n_epochs, *trailing)``, one entry per epoch."""
    return field(default=default, metadata={"axis": "epoch", "shape": trailing, "kinds": kinds})


def _take(obj, mask_or_idx):
    """Copy of a row dataclass keeping the rows selected by a mask or index (per-epoch fields whole)."""
    kwargs = {}
    for f in fields(obj):
        v = getattr(obj, f.name)
        if f.metadata.get("axis") == "row" and v is not None:
            kwargs[f.name] = v.take(mask_or_idx) if is_dataclass(v) else v[mask_or_idx]
        else:
            kwargs[f.name] = v
    return type(obj)(**kwargs)


def _check_axes(obj, n_rows: int, rows_of: str, n_epochs: int | None = None) -> None:
    """Raise one line naming the first field whose length or trailing shape does not fit its axis.

    ``rows_of``/``epoch_time_s`` name the fields the row/epoch counts come from.
    """
    cls = type(obj).__name__
    for f in fields(obj):
        axis = f.metadata.get("axis")
        v = getattr(obj, f.name)
        if axis is None:
            continue
        if v is None:
            if f.default is MISSING:
                raise InputError(None, f"{cls}.{f.name} is None: a required field (an unmeasured observable is NaN, see RangeTable.build)")
            continue
        if is_dataclass(v):
            if v.n_rows != n_rows:
                raise InputError(None, f"{cls}.{f.name} has {v.n_rows} rows, {rows_of} has {n_rows}")
            continue
        shape = np.shape(v)
        want, unit, ref = (n_rows, "rows", rows_of) if axis == "row" else (n_epochs, "epochs", "epoch_time_s")
        if len(shape) == 0:
            raise InputError(None, f"{cls}.{f.name} is a scalar, expected one value per {unit[:-1]}")
        if shape[0] != want:
            raise InputError(None, f"{cls}.{f.name} has {shape[0]} {unit}, {ref} has {want}")
        trailing = tuple(f.metadata["shape"])
        if tuple(shape[1:]) != trailing:
            raise InputError(None, f"{cls}.{f.name} has shape {shape}, expected {(want, *trailing)}")
        kinds = f.metadata["kinds"]
        if kinds and np.asarray(v).dtype.kind not in kinds:
            want_kind = "bool" if kinds == "b" else "integer"
            raise InputError(None, f"{cls}.{f.name} has dtype {np.asarray(v).dtype}, expected {want_kind}")


def _n_rows(obj, first: str) -> int:
    v = getattr(obj, first)
    return 0 if v is None else len(v)  # a None is then reported by _check_axes


@dataclass
class ObsData:
    """Observations of one RINEX observation file, one row per (epoch, satellite).

    Per satellite system one signal is chosen for each observable (code,
    phase, Doppler, C/N0) from the header's obs types by a stated priority
    (:data:`fgnlos.gnss.rinex_obs.SIGNAL_PRIORITY`). Missing values are NaN.
    """

    path: str
    epoch_time_s: np.ndarray = _epoch_field(default=None)  # (n_epochs,) GPS seconds since GPS epoch
    epoch_flag: np.ndarray = _epoch_field(default=None)  # (n_epochs,) RINEX epoch flag (0 ok, 1 power failure ...)
    epoch_line: np.ndarray = _epoch_field(default=None)  # (n_epochs,) 1-based line of the epoch record
    epoch_idx: np.ndarray = _row_field(default=None)  # (n,) int
    sat: np.ndarray = _row_field(default=None)  # (n,) RINEX 3 id, '<U3', e.g. 'G02', 'C11'
    code_m: np.ndarray = _row_field(default=None)  # (n,) pseudorange [m]
    phase_cyc: np.ndarray = _row_field(default=None)  # (n,) carrier phase [cycles]
    doppler_hz: np.ndarray = _row_field(default=None)  # (n,) Doppler [Hz]
    cn0_dbhz: np.ndarray = _row_field(default=None)  # (n,) carrier-to-noise density [dB-Hz]
    lli: np.ndarray = _row_field(default=None)  # (n,) loss-of-lock indicator of the phase (0 when blank)
    code_type: np.ndarray = _row_field(default=None)  # (n,) RINEX obs code used for the pseudorange, e.g. 'C1C'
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


@dataclass(frozen=True, kw_only=True)
class NlosDecisions:
    """What the NLOS handling decided for each row of a :class:`RangeTable`.

    A value: to change decisions, make new ones (``dataclasses.replace``).
    ``delay_m`` is a record, not a pending correction: it has already been
    subtracted from the table's ``pseudorange_m``, so the pseudorange as it
    was before the correction is ``pseudorange_m + delay_m``.
    """

    flag: np.ndarray = _row_field(kinds="b")  # (n,) bool: detected NLOS (excluded, corrected or down-weighted)
    delay_m: np.ndarray = _row_field()  # (n,) NLOS delay ALREADY SUBTRACTED from pseudorange_m, 0 = none [m]

    def __post_init__(self):
        _check_axes(self, _n_rows(self, "flag"), "flag")

    @classmethod
    def none(cls, n_rows: int) -> "NlosDecisions":
        """No row detected, nothing subtracted."""
        return cls(flag=np.zeros(n_rows, bool), delay_m=np.zeros(n_rows))

    @property
    def n_rows(self) -> int:
        return len(self.flag)

    def take(self, mask_or_idx) -> "NlosDecisions":
        return _take(self, mask_or_idx)


@dataclass(frozen=True, kw_only=True)
class RangeTruth:
    """What a simulator knows about each row of a :class:`RangeTable` (absent on real drives)."""

    nlos: np.ndarray = _row_field(kinds="b")  # (n,) bool: the signal arrived by a reflected or diffracted path
    delay_m: np.ndarray = _row_field()  # (n,) true extra path over the direct range, 0 for LOS, NaN when lost [m]

    def __post_init__(self):
        _check_axes(self, _n_rows(self, "nlos"), "nlos")

    @property
    def n_rows(self) -> int:
        return len(self.nlos)

    def take(self, mask_or_idx) -> "RangeTruth":
        return _take(self, mask_or_idx)


@dataclass(kw_only=True)
class RangeTable:
    """Pseudoranges ready for an estimator, one row per (epoch, satellite).

    ``pseudorange_m`` is corrected for the satellite clock, group delay,
    ionosphere and troposphere, so what is left is (conventions.md)::

        pseudorange_m = |sat_pos - rx| + sagnac(sat_pos, rx) + c * dt_rx[system] + nlos + mp + noise

    which is exactly GTSAM 4.3's ``PseudorangeFactor`` model with a satellite
    clock of 0. An NLOS correction is applied by subtracting it from
    ``pseudorange_m`` and recording it in ``nlos.delay_m`` (estimators use
    ``pseudorange_m`` as it is; the value before the correction is
    ``pseudorange_m + nlos.delay_m``). Elevation/azimuth, the atmosphere
    terms and the weights were computed at ``ref_pos_ecef_m`` of the row's
    epoch (the WLS fix when it converged, else the best available prior).

    Every field is required and has the length of its axis (checked on
    construction, one line naming the field): per epoch ``epoch_time_s``,
    ``ref_pos_ecef_m``, ``epoch_flag``; everything else per row. An
    observable the receiver did not give is an explicit NaN array, a
    correction not applied an explicit zero: :meth:`build` fills them.
    ``nlos`` holds the NLOS decisions, ``truth`` the simulator's labels
    (None on real drives).
    """

    # per epoch
    epoch_time_s: np.ndarray = _epoch_field()  # (n_epochs,) GPS seconds since the GPS epoch
    ref_pos_ecef_m: np.ndarray = _epoch_field(3)  # (n_epochs,3) where elevation/corrections were evaluated, NaN unknown [m]
    epoch_flag: np.ndarray = _epoch_field(kinds="iu")  # (n_epochs,) int RINEX epoch flag (1 = power failure before this epoch), 0 ok
    # per row: the measurement and its satellite
    epoch_idx: np.ndarray = _row_field(kinds="iu")  # (n,) int index into the per-epoch arrays
    sat: np.ndarray = _row_field()  # (n,) '<U3' RINEX 3 id, e.g. 'G02'
    pseudorange_m: np.ndarray = _row_field()  # (n,) corrected (model above) [m]
    raw_code_m: np.ndarray = _row_field()  # (n,) as measured, NaN unknown [m]
    sat_pos_ecef_m: np.ndarray = _row_field(3)  # (n,3) at transmit time, ECEF of transmit time [m]
    sat_vel_ecef_mps: np.ndarray = _row_field(3)  # (n,3) NaN unknown [m/s]
    cn0_dbhz: np.ndarray = _row_field()  # (n,) carrier-to-noise density, NaN unknown [dB-Hz]
    doppler_hz: np.ndarray = _row_field()  # (n,) NaN unknown [Hz]
    phase_cyc: np.ndarray = _row_field()  # (n,) carrier phase, NaN unknown [cycles]
    lli: np.ndarray = _row_field(kinds="iu")  # (n,) int RINEX loss-of-lock indicator of the phase, 0 none
    wavelength_m: np.ndarray = _row_field()  # (n,) carrier wavelength, NaN unknown [m]
    # per row: corrections applied to pseudorange_m, and the geometry/weights at ref_pos_ecef_m
    sat_clock_s: np.ndarray = _row_field()  # (n,) satellite clock applied, 0 none [s]
    sat_clock_drift_sps: np.ndarray = _row_field()  # (n,) [s/s]
    iono_m: np.ndarray = _row_field()  # (n,) ionospheric delay applied, 0 none [m]
    tropo_m: np.ndarray = _row_field()  # (n,) tropospheric delay applied, 0 none [m]
    elev_rad: np.ndarray = _row_field()  # (n,) NaN unknown [rad]
    azim_rad: np.ndarray = _row_field()  # (n,) clockwise from north, [0, 2pi), NaN unknown [rad]
    sigma_m: np.ndarray = _row_field()  # (n,) pseudorange standard deviation from the weighting model [m]
    usable: np.ndarray = _row_field(kinds="b")  # (n,) bool: valid ephemeris, above the mask, finite
    # per row: decisions and truth
    nlos: NlosDecisions = _row_field()
    truth: RangeTruth | None = _row_field(default=None)  # simulated drives only

    def __post_init__(self):
        _check_axes(self, _n_rows(self, "epoch_idx"), "epoch_idx", _n_rows(self, "epoch_time_s"))

    @classmethod
    def build(cls, *, epoch_time_s, epoch_idx, sat, pseudorange_m, sat_pos_ecef_m, sigma_m, usable,
              ref_pos_ecef_m=None, epoch_flag=None, raw_code_m=None, sat_vel_ecef_mps=None, cn0_dbhz=None,
              doppler_hz=None, phase_cyc=None, lli=None, wavelength_m=None, sat_clock_s=None,
              sat_clock_drift_sps=None, iono_m=None, tropo_m=None, elev_rad=None, azim_rad=None,
              nlos: NlosDecisions | None = None, truth: RangeTruth | None = None) -> "RangeTable":
        """A table from the fields a source has; each one left out is filled explicitly.

        Not measured (NaN): ``raw_code_m``, ``sat_vel_ecef_mps``,
        ``cn0_dbhz``, ``doppler_hz``, ``phase_cyc``, ``wavelength_m``,
        ``elev_rad``, ``azim_rad``, ``ref_pos_ecef_m``. Not applied or not
        flagged (0): ``sat_clock_s``, ``sat_clock_drift_sps``, ``iono_m``,
        ``tropo_m``, ``lli``, ``epoch_flag``. No NLOS decision:
        :meth:`NlosDecisions.none`.
        """
        n, n_ep = len(epoch_idx), len(epoch_time_s)

        def nan(v, *trailing):
            return np.full((n, *trailing), np.nan) if v is None else v

        def zero(v, dtype=float, size=n):
            return np.zeros(size, dtype) if v is None else v

        return cls(
            epoch_time_s=epoch_time_s,
            ref_pos_ecef_m=np.full((n_ep, 3), np.nan) if ref_pos_ecef_m is None else ref_pos_ecef_m,
            epoch_flag=zero(epoch_flag, np.int8, n_ep),
            epoch_idx=epoch_idx, sat=sat, pseudorange_m=pseudorange_m, raw_code_m=nan(raw_code_m),
            sat_pos_ecef_m=sat_pos_ecef_m, sat_vel_ecef_mps=nan(sat_vel_ecef_mps, 3), cn0_dbhz=nan(cn0_dbhz),
            doppler_hz=nan(doppler_hz), phase_cyc=nan(phase_cyc), lli=zero(lli, int), wavelength_m=nan(wavelength_m),
            sat_clock_s=zero(sat_clock_s), sat_clock_drift_sps=zero(sat_clock_drift_sps), iono_m=zero(iono_m),
            tropo_m=zero(tropo_m), elev_rad=nan(elev_rad), azim_rad=nan(azim_rad), sigma_m=sigma_m, usable=usable,
            nlos=NlosDecisions.none(n) if nlos is None else nlos, truth=truth,
        )

    @property
    def n_epochs(self) -> int:
        return len(self.epoch_time_s)

    @property
    def n_rows(self) -> int:
        return len(self.epoch_idx)

    @property
    def system(self) -> np.ndarray:
        return self.sat.astype("<U1")

    def take(self, mask_or_idx) -> "RangeTable":
        """The rows selected by a boolean mask or an index array; the per-epoch arrays stay whole."""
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
