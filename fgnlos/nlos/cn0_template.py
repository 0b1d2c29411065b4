"""The receiver's line-of-sight C/N0 against elevation, measured on the drive itself.

Algorithm 3 (line 13) calls a satellite LOS whatever the geometry when its C/N0
is above SNR_threshold (Table 1: 45 dB-Hz). One number cannot mean "as strong as
a direct signal" at every elevation: a direct signal's C/N0 rises with elevation
(the antenna's gain pattern, the path through the atmosphere), and receivers
differ by several dB. The u-blox of the shared TST drive never reaches 45 dB-Hz
below 50 deg (LOS rows by the building model at the true position, 40-50 deg:
p10 / p50 / p90 26 / 36 / 43 dB-Hz; NLOS 16 / 26 / 33), so there the fixed rule
never speaks.

:func:`fit_los_cn0` measures the LOS level per elevation band (bands of equal row
count, each pooling several satellites) as the 90th percentile of the C/N0 of the
rows given to it: ``correction.los_cn0_rows`` gives it
the usable rows that no facade blocks by geometry alone, so the NLOS rows of the
perceived walls do not enter, and the upper quantile keeps the level on the LOS rows
although the NLOS rows of the walls perception misses are among them (``LOS_QUANTILE``).
``NlosParams.min_reflection_loss_db`` turns it into the rule: a row within that many dB
of the LOS level is too strong to be reflected (a reflection off concrete or glass
loses several dB; the simulator draws 8-18 dB per facade in canyon1, 5-15 dB in
canyon2); the measured trade is in ``NlosParams``. On the TST drive, the level from the
building model's LOS rows is 39 / 41 / 41 / 43 / 42 / 43 / 42 dB-Hz at 29 / 33 / 42 / 44 /
47 / 49 / 60 deg.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Elevation bands: the fitted rows sorted by elevation and cut into N_BANDS of equal count, each
# needing MIN_BAND_ROWS (fewer rows: fewer bands). Fixed 10 deg bands were unstable: a band whose
# rows cross the minimum appears or vanishes and moves the level of its elevations by several dB
# (simulated canyon2 seed 16: 28 clear rows in 20-30 deg with the INS yaw exact, 32 with 1 deg of
# yaw noise, the level at 24 deg 46.1 -> 41.0 dB-Hz, and 14 of 579 NLOS labels flipped, Table 7's
# P_s 97.6 %). Equal-count bands move with the rows, a few rows at a time.
N_BANDS = 8
MIN_BAND_ROWS = 30
# A wall the scan misses hides a satellite for many epochs, so a band's NLOS rows come by tracks:
# a band pools several satellites (60 s of canyon1 seed 1 with the noisy map: the 41 lowest clear
# rows, one band of rows alone, were two NLOS tracks, C04 and G13, and the band 9 dB under the LOS
# level).
MIN_BAND_SATS = 4
# The LOS level of a band: the 90th percentile of its geometrically clear rows. Those rows hold
# the NLOS rows of every wall the facades miss, each weaker than LOS by its reflection loss, and
# deep in a canyon they are most of a low band's clear rows: on the simulated tuning seeds 11-20
# (LiDAR only) the median of a band whose clear rows were 15-45 % LOS fell 8-19 dB under the
# simulator's LOS mean (canyon1 seeds 11, 12, 13, 17, 18; canyon2 18, 20), the 90th percentile of
# every band stayed within -1.6 / +2.8 dB of it. Those rows only ever pull a band down, so an
# upper quantile stays on the LOS rows while they are a tenth of the band or more.
LOS_QUANTILE = 90.0


@dataclass(frozen=True)
class LosCn0:
    """LOS C/N0 level [dB-Hz] at band-centre elevations [rad], interpolated between them."""

    elev_rad: np.ndarray  # (m,) band centres, increasing
    level_dbhz: np.ndarray  # (m,)

    def at(self, elev_rad) -> np.ndarray:
        """LOS level [dB-Hz] at ``elev_rad`` (held constant beyond the outer bands)."""
        return np.interp(np.asarray(elev_rad, float), self.elev_rad, self.level_dbhz)


def fit_los_cn0(elev_rad, cn0_dbhz, use=None, sat=None, quantile: float = LOS_QUANTILE) -> LosCn0 | None:
    """The drive's LOS C/N0 level (module doc) from its rows' elevation [rad] and C/N0 [dB-Hz].

    ``use``: (n,) bool rows to fit on (the LOS candidates); ``sat``: (n,) satellite ids, so that a band pools
    ``MIN_BAND_SATS`` satellites (None: rows alone); ``quantile`` [%] of each band (up to ``N_BANDS`` of equal row
    count). None when the rows with a finite C/N0 fill fewer than two bands (the drive carries too little to
    measure it).
    """
    el = np.asarray(elev_rad, float)
    c = np.asarray(cn0_dbhz, float)
    ok = np.isfinite(el) & np.isfinite(c) & (el >= 0)
    if use is not None:
        ok &= np.asarray(use, bool)
    rows = np.flatnonzero(ok)
    rows = rows[np.argsort(el[rows], kind="stable")]
    bands = _bands(rows, None if sat is None else np.asarray(sat)[rows])
    if len(bands) < 2:
        return None
    centres = np.array([np.median(el[b]) for b in bands])
    levels = np.array([np.percentile(c[b], quantile) for b in bands])
    # bands of one repeated elevation share a centre: one point each for the interpolation
    centres, inv = np.unique(centres, return_inverse=True)
    levels = np.bincount(inv, levels) / np.bincount(inv)
    return LosCn0(centres, levels)


def _bands(rows: np.ndarray, sats) -> list[np.ndarray]:
    """``rows`` (sorted by elevation) cut into consecutive bands of at least len/N_BANDS and MIN_BAND_ROWS rows
    and, given ``sats``, MIN_BAND_SATS distinct satellites; a short last band joins the one before."""
    size = max(MIN_BAND_ROWS, int(np.ceil(len(rows) / N_BANDS)))
    bands, start, seen = [], 0, set()
    for i in range(len(rows)):
        if sats is not None:
            seen.add(sats[i])
        if i + 1 - start >= size and (sats is None or len(seen) >= MIN_BAND_SATS):
            bands.append(rows[start: i + 1])
            start, seen = i + 1, set()
    if start < len(rows) and bands:
        bands[-1] = np.r_[bands[-1], rows[start:]]
    return bands
