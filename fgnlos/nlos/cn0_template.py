"""The receiver's line-of-sight C/N0 against elevation, measured on the drive itself.

Algorithm 3 (line 13) calls a satellite LOS whatever the geometry when its C/N0
is above SNR_threshold (Table 1: 45 dB-Hz). One number cannot mean "as strong as
a direct signal" at every elevation: a direct signal's C/N0 rises with elevation
(the antenna's gain pattern, the path through the atmosphere), and receivers
differ by several dB. The u-blox of the shared TST drive never reaches 45 dB-Hz
below 50 deg (LOS rows by the building model at the true position, 40-50 deg:
p10 / p50 / p90 26 / 36 / 43 dB-Hz; NLOS 16 / 26 / 33), so there the fixed rule
never speaks.

:func:`fit_los_cn0` measures the LOS level per elevation band as the median C/N0
of the rows given to it: ``correction.los_cn0_rows`` gives it the usable rows that
no facade blocks by geometry alone, so the reflected rows (weaker by their
reflection loss) do not pull it down. ``NlosParams.min_reflection_loss_db`` turns
it into the rule: a row within that many dB of the LOS level is too strong to be
reflected (a reflection off concrete or glass loses a few dB at least; the
simulator draws 5-18 dB per facade). The rule is opt-in (off by default): the
measured trade is in ``NlosParams``. On the TST drive, the LOS level from the
building model's LOS rows is 30 / 34 / 36 / 38 / 36 dB-Hz at 29 / 33 / 45 / 51 /
64 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Elevation bands [deg] and the rows a band needs for its quantile: 10 deg bands hold
# ~150-300 rows of a 120 s drive with two constellations; a band with fewer is interpolated.
BAND_DEG = 10.0
MIN_BAND_ROWS = 30
# The LOS level of a band: the median of its geometrically clear rows, which a minority of
# rows blocked by walls the facades miss (weaker by their reflection loss) barely moves.
LOS_QUANTILE = 50.0


@dataclass(frozen=True)
class LosCn0:
    """LOS C/N0 level [dB-Hz] at band-centre elevations [rad], interpolated between them."""

    elev_rad: np.ndarray  # (m,) band centres, increasing
    level_dbhz: np.ndarray  # (m,)

    def at(self, elev_rad) -> np.ndarray:
        """LOS level [dB-Hz] at ``elev_rad`` (held constant beyond the outer bands)."""
        return np.interp(np.asarray(elev_rad, float), self.elev_rad, self.level_dbhz)


def fit_los_cn0(elev_rad, cn0_dbhz, use=None, quantile: float = LOS_QUANTILE) -> LosCn0 | None:
    """The drive's LOS C/N0 level (module doc) from its rows' elevation [rad] and C/N0 [dB-Hz].

    ``use``: (n,) bool rows to fit on (the LOS candidates); ``quantile`` [%] of each band. None when fewer than two bands have
    ``MIN_BAND_ROWS`` rows with a finite C/N0 (the drive carries too little to measure it).
    """
    el = np.degrees(np.asarray(elev_rad, float))
    c = np.asarray(cn0_dbhz, float)
    ok = np.isfinite(el) & np.isfinite(c) & (el >= 0)
    if use is not None:
        ok &= np.asarray(use, bool)
    centres, levels = [], []
    for lo in np.arange(0.0, 90.0, BAND_DEG):
        m = ok & (el >= lo) & (el < lo + BAND_DEG)
        if m.sum() >= MIN_BAND_ROWS:
            centres.append(np.radians(float(np.median(el[m]))))
            levels.append(float(np.percentile(c[m], quantile)))
    if len(centres) < 2:
        return None
    return LosCn0(np.asarray(centres), np.asarray(levels))
