"""The C/N0 rule against the drive's own LOS level (``fgnlos.nlos.cn0_template``, ``nlos.min_reflection_loss_db``)."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import ConfigError
from fgnlos.nlos import NlosParams, apply_nlos
from fgnlos.nlos.cn0_template import fit_los_cn0

from tests.nlos.nlos_scenes import range_table, walls

# one wall 10 m east of the antenna, 30 m up: it blocks every satellite in the east below 71.6 deg
EAST_WALL = walls(((10.0, -60.0), (10.0, 60.0), 30.0))


def _level(el_deg):
    return 30.0 + 0.2 * np.asarray(el_deg, float)  # the receiver's LOS C/N0 [dB-Hz]


def _drive(n_epochs=40, seed=0):
    """Per epoch: 8 clear satellites in the west (20-36 and 52-68 deg, none in the 40-50 deg band), and in
    the east behind the wall 10 reflected ones (41-49 deg) 10 dB under the LOS level and one LOS-strong
    (1 dB under) at 45 deg: the 40-50 deg band is 10 / 11 reflected."""
    rng = np.random.default_rng(seed)
    az, el, cn0, sats, ep = [], [], [], [], []
    e_w = np.r_[np.linspace(20.0, 36.0, 4), np.linspace(52.0, 68.0, 4)]
    e_e = np.r_[np.linspace(41.0, 49.0, 10), 45.0]
    for k in range(n_epochs):
        c_e = np.r_[_level(e_e[:10]) - 10.0, _level(45.0) - 1.0]
        az += [270.0] * 8 + [90.0] * 11
        el += list(e_w) + list(e_e)
        cn0 += list(_level(e_w) + rng.normal(0.0, 0.5, 8)) + list(c_e)
        sats += [f"G{i + 1:02d}" for i in range(19)]
        ep += [k] * 19
    return range_table(az, el, cn0, sats, ep, n_epochs), n_epochs


def test_fit_recovers_the_level_and_needs_two_bands():
    el = np.radians(np.repeat([25.0, 35.0, 45.0, 55.0], 60))  # 8 bands of 30 rows, two per elevation
    fit = fit_los_cn0(el, _level(np.degrees(el)))
    assert np.allclose(fit.at(np.radians([30.0, 45.0, 55.0])), _level([30.0, 45.0, 55.0]), atol=1e-9)
    assert fit.at(np.radians(80.0)) == pytest.approx(_level(55.0))  # held beyond the outer band
    assert fit_los_cn0(el[:59], _level(25.0) * np.ones(59)) is None  # rows for one band only
    assert fit_los_cn0(el, np.full(len(el), np.nan)) is None
    # continuous elevations with 1 dB of noise: 8 bands of equal count, each 1.28 sigma over the mean at
    # its centre, plus the slope over the band's upper rows (0.2 dB/deg)
    rng = np.random.default_rng(1)
    el_deg = rng.uniform(15.0, 85.0, 2000)
    fit = fit_los_cn0(np.radians(el_deg), _level(el_deg) + rng.normal(0.0, 1.0, 2000))
    assert len(fit.elev_rad) == 8
    gap = fit.at(np.radians([30.0, 50.0, 70.0])) - _level([30.0, 50.0, 70.0])
    assert np.all((gap > 0.8) & (gap < 2.5)), gap


def test_level_moves_little_when_a_few_rows_change():
    """A few rows more or less (a facade turned by a heading error) move the level by a fraction of a dB:
    fixed bands whose count crossed the minimum moved it by 5 dB (``cn0_template`` comment)."""
    rng = np.random.default_rng(2)
    el_deg = np.r_[rng.uniform(20.0, 30.0, 29), rng.uniform(40.0, 80.0, 700)]
    cn0 = _level(el_deg) + rng.normal(0.0, 1.0, len(el_deg)) - np.where(el_deg < 30.0, 6.0, 0.0)
    a = fit_los_cn0(np.radians(el_deg), cn0)
    more = np.r_[el_deg, 25.0, 26.0], np.r_[cn0, _level(25.0) - 6.0, _level(26.0) - 6.0]
    b = fit_los_cn0(np.radians(more[0]), more[1])
    probe = np.radians(np.arange(20.0, 81.0, 5.0))
    assert np.max(np.abs(a.at(probe) - b.at(probe))) < 0.5


def test_strong_rows_behind_a_wall_are_los_weak_ones_nlos():
    t, n_ep = _drive()
    fac = [EAST_WALL] * n_ep
    strong = np.flatnonzero((np.degrees(t.azim_rad) == 90.0) & (t.cn0_dbhz > _level(np.degrees(t.elev_rad)) - 2))
    weak = np.flatnonzero((np.degrees(t.azim_rad) == 90.0) & (t.cn0_dbhz < _level(np.degrees(t.elev_rad)) - 5))
    assert len(strong) == n_ep and len(weak) == 10 * n_ep
    paper = apply_nlos(t, fac, "none", NlosParams(min_reflection_loss_db=np.inf))  # Table 1's 45 dB-Hz alone
    assert paper.table.nlos.flag[strong].all() and paper.table.nlos.flag[weak].all()
    rel = apply_nlos(t, fac, "none")  # the default rule, 5 dB under the LOS level
    # the level is fitted on the clear rows only: fitted on all rows, the reflected ones (10 of 11 in the
    # 40-50 deg band) would set even its 90th percentile 10 dB down and call themselves strong
    assert not rel.table.nlos.flag[strong].any()
    assert rel.table.nlos.flag[weak].all()
    assert not rel.table.nlos.flag[np.degrees(t.azim_rad) == 270.0].any()


def test_a_precomputed_level_is_used_as_given():
    """``run`` fits the level once per drive and hands it to every correction's ``apply_nlos``: the
    level given must be the one used (None: no relative rule), and the fitted one must equal it."""
    from fgnlos.nlos.correction import los_cn0_rows

    t, n_ep = _drive()
    fac = [EAST_WALL] * n_ep
    strong = (np.degrees(t.azim_rad) == 90.0) & (t.cn0_dbhz > _level(np.degrees(t.elev_rad)) - 2)
    level = los_cn0_rows(t, NlosParams(), fac)
    given = apply_nlos(t, fac, "none", los_cn0_dbhz=level).table.nlos.flag
    assert np.array_equal(given, apply_nlos(t, fac, "none").table.nlos.flag)
    assert not given[strong].any()
    assert apply_nlos(t, fac, "none", los_cn0_dbhz=None).table.nlos.flag[strong].all()


def test_level_stays_on_the_los_rows_when_most_clear_rows_are_reflected():
    """Deep in a canyon most of a low band's geometrically clear rows are NLOS rows of walls the scan
    missed (on simulated tuning seeds a band's clear rows were down to 15 % LOS): 70 % of the band
    here, 12 dB under the LOS level. The 90th percentile stays on the LOS rows; a median would not."""
    rng = np.random.default_rng(3)
    el_deg = rng.uniform(30.0, 40.0, 1000)
    los = rng.random(1000) < 0.3
    cn0 = _level(el_deg) + rng.normal(0.0, 1.0, 1000) - np.where(los, 0.0, 12.0)
    el_deg = np.r_[el_deg, rng.uniform(60.0, 70.0, 100)]  # a second, clear band
    cn0 = np.r_[cn0, _level(el_deg[1000:]) + rng.normal(0.0, 1.0, 100)]
    fit = fit_los_cn0(np.radians(el_deg), cn0)
    gap_db = fit.at(np.radians(35.0)) - _level(35.0)
    assert 0.0 < gap_db < 2.0  # +1.28 sigma of the LOS rows


def test_a_band_pools_several_satellites():
    """NLOS rows come by tracks (a wall the scan misses hides a satellite for many epochs): here the 60
    lowest clear rows are two such tracks, 10 dB under the LOS level, below six LOS satellites. Bands of
    rows alone put a band on the two tracks alone; pooling four satellites keeps every band on LOS rows."""
    rng = np.random.default_rng(4)
    el_deg = np.r_[np.linspace(40.0, 41.0, 30), np.linspace(40.5, 41.5, 30)]
    sats = ["G01"] * 30 + ["G02"] * 30
    cn0 = list(_level(el_deg) - 10.0)
    for i, lo in enumerate(np.linspace(41.0, 70.0, 6)):
        e = np.linspace(lo, lo + 6.0, 60)
        el_deg, sats = np.r_[el_deg, e], sats + [f"G{i + 3:02d}"] * 60
        cn0 += list(_level(e) + rng.normal(0.0, 1.0, 60))
    el_rad, cn0 = np.radians(el_deg), np.asarray(cn0)
    rows_only = fit_los_cn0(el_rad, cn0)
    pooled = fit_los_cn0(el_rad, cn0, sat=np.asarray(sats))
    assert rows_only.at(np.radians(41.0)) < _level(41.0) - 5.0  # the band of the two tracks
    gap = pooled.at(np.radians([41.0, 50.0, 65.0])) - _level([41.0, 50.0, 65.0])
    assert np.all(np.abs(gap) < 2.5), gap


def test_bad_values_are_refused_naming_the_key():
    assert NlosParams.from_dict({"min_reflection_loss_db": "inf"}).min_reflection_loss_db == np.inf
    for bad in ("nan", "-1", "loud"):
        with pytest.raises(ConfigError, match="nlos.min_reflection_loss_db"):
            NlosParams.from_dict({"min_reflection_loss_db": bad})
