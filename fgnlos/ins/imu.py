"""IMU data: container, noise model, input checks and readers (CSV, ROS bag).

An :class:`ImuData` holds body-frame samples of one IMU: specific force
``accel_mps2`` [m/s^2] and angular rate ``gyro_radps`` [rad/s], body frame x
forward, y left, z up (conventions.md). Sample ``i`` is the mean over
``[time_s[i], time_s[i+1])``, which is how GTSAM's
``integrateMeasurement(acc, omega, dt)`` integrates it.

No GTSAM import here: the readers and checks run without it.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from fgnlos.errors import InputError
from fgnlos.gnss.constants import OMEGA_EARTH_RADPS

# WGS-84 normal gravity (Somigliana, with the usual free-air height term).
_GE = 9.7803253359  # equatorial normal gravity [m/s^2]
_K = 0.00193185265241
_E2 = 6.69437999013e-3


@dataclass
class ImuData:
    """Body-frame IMU samples (see module docstring)."""

    time_s: np.ndarray  # (n,) GPS seconds, strictly increasing
    accel_mps2: np.ndarray  # (n,3) specific force [m/s^2]
    gyro_radps: np.ndarray  # (n,3) angular rate [rad/s]
    source: str = ""

    def __len__(self) -> int:
        return len(self.time_s)

    @property
    def rate_hz(self) -> float:
        """Median sample rate [Hz] (NaN with fewer than two samples)."""
        return float(1.0 / np.median(np.diff(self.time_s))) if len(self.time_s) > 1 else float("nan")

    def between(self, t0_s: float, t1_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(accel, gyro, dt) pieces covering exactly ``[t0_s, t1_s]`` (sample-and-hold).

        The first piece starts at ``t0_s`` with the sample in force there,
        the last one ends at ``t1_s``; an epoch between two samples splits
        that sample's interval. Vectorised (one searchsorted).
        """
        t = self.time_s
        i0 = max(int(np.searchsorted(t, t0_s, side="right")) - 1, 0)
        i1 = int(np.searchsorted(t, t1_s, side="left"))
        m = max(i1 - i0 - 1, 0)
        edges = np.empty(m + 2)
        edges[0], edges[1:-1], edges[-1] = t0_s, t[i0 + 1 : i1], t1_s
        dt = np.diff(edges)
        keep = dt > 0
        if keep.all():  # the usual case: slices, no gather
            return self.accel_mps2[i0 : i0 + m + 1], self.gyro_radps[i0 : i0 + m + 1], dt
        idx = np.arange(i0, i0 + m + 1)[keep]
        return self.accel_mps2[idx], self.gyro_radps[idx], dt[keep]


class ImuSpans:
    """An :class:`ImuData` read epoch by epoch by the estimator and its sources.

    Same ``time_s``/``accel_mps2``/``gyro_radps``/``source`` and
    :meth:`between` as the data; ``rate_hz`` (a median over the whole
    drive) is computed once, and the last span asked for is kept: the
    preintegration, the standstill test and the Doppler lever-arm term read
    the same span of an epoch.
    """

    def __init__(self, imu: ImuData):
        self.data = imu
        self.time_s, self.accel_mps2, self.gyro_radps, self.source = imu.time_s, imu.accel_mps2, imu.gyro_radps, imu.source
        self.rate_hz = imu.rate_hz
        self._last = (None, None)

    def __len__(self) -> int:
        return len(self.time_s)

    def between(self, t0_s: float, t1_s: float):
        key = (t0_s, t1_s)
        if self._last[0] != key:
            self._last = (key, self.data.between(t0_s, t1_s))
        return self._last[1]


@dataclass(frozen=True)
class ImuNoise:
    """Continuous-time noise model of a consumer MEMS IMU (SI units).

    Defaults: the values used with UrbanNav's Xsens MTi-10 in its LIO-SAM
    style parameter files (``imuAccNoise 3.99e-3``, ``imuGyrNoise 1.56e-3``,
    ``imuAccBiasN 6.44e-5``, ``imuGyrBiasN 3.56e-5``), and turn-on bias
    sigmas typical of a consumer unit (5 mg, 0.3 deg/s).
    """

    accel_noise_mps2_rthz: float = 3.9939570888238808e-03  # white noise density [m/s^2/sqrt(Hz)]
    gyro_noise_radps_rthz: float = 1.5636343949698187e-03  # [rad/s/sqrt(Hz)]
    accel_bias_rw_mps3_rthz: float = 6.4356659353532566e-05  # bias random walk [m/s^3/sqrt(Hz)]
    gyro_bias_rw_radps2_rthz: float = 3.5640318696367613e-05  # [rad/s^2/sqrt(Hz)]
    accel_bias_init_mps2: float = 0.05  # sigma of the initial (turn-on) bias [m/s^2]
    gyro_bias_init_radps: float = 0.005  # [rad/s]


def normal_gravity_mps2(lat_rad, height_m):
    """WGS-84 normal gravity magnitude [m/s^2] (Somigliana + free-air term).

    Hand-written: pymap3d has no gravity model; these are the textbook
    constants (NIMA TR8350.2 eq. 4-1 and the second-order height term).
    """
    s2 = np.sin(np.asarray(lat_rad, float)) ** 2
    g0 = _GE * (1 + _K * s2) / np.sqrt(1 - _E2 * s2)
    h = np.asarray(height_m, float)
    return g0 * (1 - 2 / 6378137.0 * (1 + 1 / 298.257223563 + 0.00344978600308 - 2 / 298.257223563 * s2) * h + 3 * h * h / 6378137.0**2)


def check_imu(imu: ImuData, rate_hz: float | None = None, rate_tol: float = 0.05, max_gap_factor: float = 2.5,
              path=None) -> None:
    """Raise :class:`InputError` (one line) for data an INS cannot use.

    Checks: at least two samples, finite values, strictly increasing times
    (names the first sample out of order), no gap longer than
    ``max_gap_factor`` nominal sample intervals, and a median rate within
    ``rate_tol`` (relative) of the configured ``rate_hz``. ``path`` names
    the file in the message (line = sample index + 2 for a CSV with header).
    """
    where = path or imu.source or None
    t = np.asarray(imu.time_s, float)
    n = len(t)
    if n < 2:
        raise InputError(where, f"IMU has {n} samples, needs at least 2")
    if imu.accel_mps2.shape != (n, 3) or imu.gyro_radps.shape != (n, 3):
        raise InputError(where, f"IMU accel/gyro must be ({n},3), got {imu.accel_mps2.shape} / {imu.gyro_radps.shape}")
    bad = ~(np.isfinite(t) & np.all(np.isfinite(imu.accel_mps2), 1) & np.all(np.isfinite(imu.gyro_radps), 1))
    if bad.any():
        i = int(np.flatnonzero(bad)[0])
        raise InputError(where, f"IMU sample {i} has a non-finite value", _line(path, i))
    d = np.diff(t)
    if np.any(d <= 0):
        i = int(np.flatnonzero(d <= 0)[0])
        what = "repeats" if d[i] == 0 else "goes back"
        raise InputError(where, f"IMU time {what} at sample {i + 1} ({t[i]:.4f} -> {t[i + 1]:.4f} s): timestamps must increase",
                         _line(path, i + 1))
    nominal = 1.0 / rate_hz if rate_hz else float(np.median(d))
    if rate_hz:
        measured = 1.0 / float(np.median(d))
        if abs(measured - rate_hz) > rate_tol * rate_hz:
            raise InputError(where, f"IMU rate is {measured:.1f} Hz but the config says ins.imu_rate_hz = {rate_hz:g}")
    gaps = d > max_gap_factor * nominal
    if gaps.any():
        i = int(np.flatnonzero(gaps)[0])
        raise InputError(where, f"IMU gap of {d[i]:.3f} s after sample {i} (t = {t[i]:.3f} s; nominal {nominal:.4f} s)", _line(path, i))


def _line(path, i: int):
    return i + 2 if path is not None and str(path).endswith(".csv") else None


CSV_COLUMNS = ("time_s", "ax_mps2", "ay_mps2", "az_mps2", "wx_radps", "wy_radps", "wz_radps")


def read_imu_csv(path, rate_hz: float | None = None) -> ImuData:
    """Read an IMU CSV with header ``time_s,ax_mps2,ay_mps2,az_mps2,wx_radps,wy_radps,wz_radps``.

    ``time_s`` is GPS seconds (since the GPS epoch). Columns are found by
    name (order free, extra columns ignored). Malformed lines raise
    :class:`InputError` naming the line; the result is :func:`check_imu`-ed.
    """
    p = Path(path)
    if not p.exists():
        raise InputError(p, "IMU file not found")
    with open(p) as fh:
        header = fh.readline().strip().split(",")
        cols = [c.strip() for c in header]
        missing = [c for c in CSV_COLUMNS if c not in cols]
        if missing:
            raise InputError(p, f"IMU CSV header lacks column(s) {', '.join(missing)} (expected {','.join(CSV_COLUMNS)})", 1)
        idx = [cols.index(c) for c in CSV_COLUMNS]
        rows = []
        for ln, line in enumerate(fh, start=2):
            if not line.strip():
                continue
            f = line.split(",")
            try:
                rows.append([float(f[i]) for i in idx])
            except (ValueError, IndexError):
                raise InputError(p, f"malformed IMU line (need {len(cols)} numeric fields): {line.strip()[:60]!r}", ln) from None
    a = np.array(rows, float).reshape(-1, 7)
    imu = ImuData(a[:, 0], a[:, 1:4], a[:, 4:7], str(p))
    check_imu(imu, rate_hz, path=str(p))
    return imu


def write_imu_csv(path, imu: ImuData) -> None:
    """Write ``imu`` in the format :func:`read_imu_csv` reads (17 significant digits)."""
    a = np.column_stack([imu.time_s, imu.accel_mps2, imu.gyro_radps])
    np.savetxt(path, a, delimiter=",", header=",".join(CSV_COLUMNS), comments="", fmt="%.17g")


def earth_rate_enu(lat_rad: float) -> np.ndarray:
    """Earth rotation rate in a local ENU frame at latitude ``lat_rad`` [rad/s]."""
    return OMEGA_EARTH_RADPS * np.array([0.0, np.cos(lat_rad), np.sin(lat_rad)])

