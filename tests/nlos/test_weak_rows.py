"""Rows Algorithm 3 calls LOS but as weak as a reflection (``NlosParams.weak_sigma_scale``,
``fgnlos.nlos.correction.weak_rows``): down-weighted on perceived facades, in the corrections only.

The simulated figures were measured by the last test's own code (canyon2, seed 1, 30 s, LiDAR only): 52 weak rows of 384 usable, none LOS in the simulator's truth (25 single bounces, 1 double,
26 diffracted; mean true extra path 39.3 m); wls 18.62 m, wls_nc_reflector 14.63 m with the scale at 1
(off) and 8.30 m at the default 3 (15.25 and 8.82 m before nlos.list_column_radius_m).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from nlos_scenes import range_table, walls

from fgnlos.errors import ConfigError
from fgnlos.nlos import NlosParams, apply_nlos

# street along north: west wall x = -10 (top 40 m), east wall x = +12 (top 15 m)
PLAIN = walls(((-10, -20), (-10, 100), 40), ((12, -30), (12, 30), 15))
# the same walls as perception hands them: with their uncertainty (Facades.has_sigma)
PERCEIVED = replace(PLAIN, end_sigma_m=np.full((2, 2), 0.5), top_sigma_m=np.full(2, 0.5))
# 0: strong, clear; 1: clear but 10 dB under the LOS level; 2: behind the east wall, weak (NLOS,
# reflected off the west wall); 3: clear, 4 dB under the level (within min_reflection_loss_db 5)
AZ, EL, CN0 = [0, 180, 90, 45], [60, 50, 30, 60], [44, 35, 30, 41]
LEVEL = np.full(4, 45.0)  # the drive's LOS C/N0 level at each row [dB-Hz], given as los_cn0_rows would


def _apply(facades, correction="reflector", **params):
    t = range_table(AZ, EL, CN0, ["G01", "G02", "G03", "C01"], [0] * 4, 1)
    return t, apply_nlos(t, [facades], correction, NlosParams(**params), mode="exact", los_cn0_dbhz=LEVEL)


def test_a_clear_row_as_weak_as_a_reflection_is_down_weighted_on_perceived_facades():
    t, a = _apply(PERCEIVED)
    assert a.table.nlos.flag.tolist() == [False, False, True, False]  # the labels are Algorithm 3's, unchanged
    assert a.weak.tolist() == [False, True, False, False]
    assert a.downweighted[1] and not a.corrected[1]
    np.testing.assert_allclose(a.table.sigma_m[[0, 1, 3]], [3.0, 9.0, 3.0])  # 3 x its eq. 12 sigma, the others untouched
    assert a.table.pseudorange_m[1] == t.pseudorange_m[1]  # no correction: nothing says what its delay is
    assert a.corrected[2]  # the flagged weak row is corrected, not down-weighted as weak
    _, a2 = _apply(PERCEIVED, weak_sigma_scale=2.0)
    assert a2.table.sigma_m[1] == pytest.approx(6.0)


def test_no_weak_rows_without_perception_a_level_or_a_correction():
    # a complete geometry (the city's true facades, a building map): a clear weak row is diffracted
    # or reflected far away, not off a wall the scan missed
    _, a = _apply(PLAIN)
    assert not a.weak.any() and a.table.sigma_m[1] == 3.0
    for correction in ("none", "exclude"):  # labels only / the paper's exclusion: rows as the paper has them
        _, a = _apply(PERCEIVED, correction)
        assert a.table.sigma_m[1] == 3.0 and not a.downweighted[1]
    _, a = _apply(PERCEIVED, weak_sigma_scale=1.0)  # off
    assert not a.weak.any() and a.table.sigma_m[1] == 3.0
    t = range_table(AZ, EL, CN0, ["G01", "G02", "G03", "C01"], [0] * 4, 1)
    a = apply_nlos(t, [PERCEIVED], "reflector", NlosParams(), mode="exact", los_cn0_dbhz=None)  # no level measured
    assert not a.weak.any() and a.table.sigma_m[1] == 3.0


def test_bad_scale_is_refused_naming_the_key():
    for bad in (0.5, float("inf"), "3"):
        with pytest.raises(ConfigError, match="nlos.weak_sigma_scale"):
            NlosParams(weak_sigma_scale=bad)
    with pytest.raises(ConfigError, match="nlos.weak_sigma_scale"):
        NlosParams.from_dict({"weak_sigma_scale": -1})


def test_weak_rows_of_a_simulated_drive_are_nlos_and_their_weight_pays():
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    sets = ["sim.seed=1", "sim.duration_s=30", "methods=[wls,wls_nc_reflector]"]
    cfg = Path(__file__).resolve().parents[2] / "configs" / "sim_canyon2.yaml"
    m = run_config(load_config(cfg, sets), None, progress=False).metrics
    weak = m["nlos"]["wls_nc_reflector"]["weak_rows"]
    assert 45 <= weak["n"] <= 60  # measured 52
    assert weak["los"] <= 0.05 * weak["n"]  # measured 0: a LOS row is rarely 5 dB under the level
    assert weak["n"] == weak["los"] + weak["nlos_single"] + weak["nlos_double"] + weak["diffracted"]
    assert m["methods"]["wls"]["h_mean_m"] == pytest.approx(18.62, abs=0.01)
    # measured 8.30 m; 14.63 m with nlos.weak_sigma_scale=1 (the labels are the same either way)
    assert m["methods"]["wls_nc_reflector"]["h_mean_m"] <= 9.1
