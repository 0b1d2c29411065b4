"""The opt-in C/N0 rule against the drive's own LOS level (``fgnlos.nlos.cn0_template``)."""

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
    """Per epoch: 8 clear satellites in the west (25-65 deg), and in the east behind the wall 4
    reflected ones 10 dB under the LOS level and one LOS-strong (1 dB under) at 45 deg."""
    rng = np.random.default_rng(seed)
    az, el, cn0, sats, ep = [], [], [], [], []
    for k in range(n_epochs):
        e_w = np.linspace(25.0, 65.0, 8)
        e_e = np.array([44.0, 45.0, 46.0, 47.0, 45.0])
        c_e = np.r_[_level(e_e[:4]) - 10.0, _level(45.0) - 1.0]
        az += [270.0] * 8 + [90.0] * 5
        el += list(e_w) + list(e_e)
        cn0 += list(_level(e_w) + rng.normal(0.0, 0.5, 8)) + list(c_e)
        sats += [f"G{i + 1:02d}" for i in range(13)]
        ep += [k] * 13
    return range_table(az, el, cn0, sats, ep, n_epochs), n_epochs


def test_fit_recovers_the_level_and_needs_two_bands():
    el = np.radians(np.repeat([25.0, 35.0, 45.0, 55.0], 40))
    fit = fit_los_cn0(el, _level(np.degrees(el)))
    assert np.allclose(fit.at(np.radians([30.0, 45.0, 55.0])), _level([30.0, 45.0, 55.0]), atol=1e-9)
    assert fit.at(np.radians(80.0)) == pytest.approx(_level(55.0))  # held beyond the outer band
    assert fit_los_cn0(el[:40], _level(25.0) * np.ones(40)) is None  # one band only
    assert fit_los_cn0(el, np.full(len(el), np.nan)) is None


def test_strong_rows_behind_a_wall_are_los_weak_ones_nlos():
    t, n_ep = _drive()
    fac = [EAST_WALL] * n_ep
    strong = np.flatnonzero((np.degrees(t.azim_rad) == 90.0) & (t.cn0_dbhz > _level(np.degrees(t.elev_rad)) - 2))
    weak = np.flatnonzero((np.degrees(t.azim_rad) == 90.0) & (t.cn0_dbhz < _level(np.degrees(t.elev_rad)) - 5))
    assert len(strong) == n_ep and len(weak) == 4 * n_ep
    paper = apply_nlos(t, fac, "none")  # Table 1's 45 dB-Hz alone: all ten are below it
    assert paper.table.nlos.flag[strong].all() and paper.table.nlos.flag[weak].all()
    rel = apply_nlos(t, fac, "none", NlosParams(min_reflection_loss_db=3.0))
    # the level is fitted on the clear rows only: the reflected ones (4 of 5 in the 40-50 deg band's east)
    # would pull the band's median 10 dB down and the strong row would stay NLOS
    assert not rel.table.nlos.flag[strong].any()
    assert rel.table.nlos.flag[weak].all()
    assert not rel.table.nlos.flag[np.degrees(t.azim_rad) == 270.0].any()


def test_bad_values_are_refused_naming_the_key():
    assert NlosParams.from_dict({"min_reflection_loss_db": "inf"}).min_reflection_loss_db == np.inf
    for bad in ("nan", "-1", "loud"):
        with pytest.raises(ConfigError, match="nlos.min_reflection_loss_db"):
            NlosParams.from_dict({"min_reflection_loss_db": bad})
