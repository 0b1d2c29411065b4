"""Map-aided methods on the real TST drive with the shared building model.

Bounds sit ~10% above the figures measured by
  fgnlos run configs/urbannav_tst_20190428_map.yaml --out /tmp/map
(485/485 epochs each; 2D RMSE wls 24.07, wls_ne 12.67, fgo_window_cauchy 7.80,
fgo_window_ne_cauchy 6.81, fgo_window_tdcp_cauchy 6.65, fgo_window_ne_tdcp_cauchy 5.72;
on the 290 map-covered epochs fgo_window_ne_tdcp_cauchy 6.44 against 7.55 plain).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.datasets import TST_2019
from fgnlos.evaluation.metrics import error_stats, errors_against_truth
from fgnlos.nlos.map_methods import NO_MAP_STATUS, facade_map, map_subsets, solve_map_method
from fgnlos.pipeline import load_rinex_drive

from tests.conftest import require_shared

CONFIG = Path(__file__).resolve().parents[2] / "configs" / "urbannav_tst_20190428_map.yaml"


@pytest.fixture(scope="module")
def tst_map():
    require_shared(TST_2019)
    require_shared("urbannav-hk-tst-buildings", "demo_HK_TST_fix.kml")
    cfg = load_config(CONFIG)
    _, _, table, wls, truth = load_rinex_drive(cfg)
    cache: dict = {}
    return cfg, table, wls, truth, facade_map(cfg, cache), cache


def _rmse(sol, truth):
    return error_stats(errors_against_truth(sol, truth, 0.1), 485, 0.0)


def test_map_aided_window_and_wls_on_tst(tst_map):
    from fgnlos.graph import run_graph

    cfg, table, wls, truth, bmap, cache = tst_map
    assert len(bmap.buildings) == 39
    plain = run_graph(table, "fgo_window_tdcp_cauchy", cfg["graph"], init=wls)
    aided = solve_map_method(cfg, table, wls, "fgo_window_ne_tdcp_cauchy", bmap)
    wls_ne = solve_map_method(cfg, table, wls, "wls_ne", bmap)
    s_plain, s_aided, s_wls, s_wls_ne = (_rmse(s, truth) for s in (plain, aided, wls, wls_ne))
    assert s_aided["epochs_solved"] == s_plain["epochs_solved"] == s_wls_ne["epochs_solved"] == 485  # no epoch lost
    assert s_aided["h_rmse_m"] <= 6.3  # measured 5.72
    assert s_aided["h_rmse_m"] <= 0.9 * s_plain["h_rmse_m"]  # measured 0.86x
    assert s_wls_ne["h_rmse_m"] <= 13.9  # measured 12.67
    assert s_wls_ne["h_rmse_m"] <= s_wls["h_rmse_m"]
    assert 1700 <= int(aided.n_nlos.sum()) <= 2100  # rows the map called NLOS (measured 1886)
    errors = {s.method: errors_against_truth(s, truth, 0.1) for s in (plain, aided)}
    sub = map_subsets(cfg, table, truth, [plain, aided], errors, 485, cache)["map_covered"]
    assert sub["epochs"] == 290  # rays blocked at the truth on 290 of 485 epochs (geoid applied to the roofs)
    assert sub["methods"]["fgo_window_ne_tdcp_cauchy"]["h_rmse_m"] <= 0.9 * sub["methods"]["fgo_window_tdcp_cauchy"]["h_rmse_m"]


def test_map_that_does_not_reach_the_drive(tst_map, tmp_path, capsys):
    cfg, table, wls, truth, _, _ = tst_map
    # one block 3 km north of the loop
    lo, la = 114.178, 22.33
    ring = f"{lo},{la},40 {lo + 0.0003},{la},40 {lo + 0.0003},{la + 0.0003},40 {lo},{la},40"
    kml = tmp_path / "far.kml"
    kml.write_text(f'<kml xmlns="http://www.opengis.net/kml/2.2"><Document><Placemark><name>far</name><LineString>'
                   f"<extrude>1</extrude><altitudeMode>absolute</altitudeMode><coordinates>{ring}</coordinates></LineString></Placemark></Document></kml>")
    cfg2 = {**cfg, "map": {**cfg["map"], "buildings": [str(kml)]}}
    sol = solve_map_method(cfg2, table, wls, "wls_ne", facade_map(cfg2))
    out = capsys.readouterr().out
    assert "does not reach the drive" in out and out.count("\n") == 1
    assert np.allclose(sol.pos_ecef_m, wls.pos_ecef_m, equal_nan=True)
    assert all(s == NO_MAP_STATUS for s in sol.status[wls.solved])


def _model_labels(table, wls, truth, bmap):
    """(nlos, judged) (n,) bool: the building model's NLOS label of each usable row at the true position, and
    which rows it judged (those of epochs the truth covers)."""
    from fgnlos.evaluation.metrics import truth_ecef

    idx = errors_against_truth(wls, truth, 0.1).truth_idx
    t_ecef = truth_ecef(truth)
    nlos = np.zeros(len(table.sat), bool)
    judged = np.zeros(len(table.sat), bool)
    for k, rows in enumerate(table.epoch_rows()):
        rows = rows[table.usable[rows]]
        if len(rows) and idx[k] >= 0:
            nlos[rows] = bmap.blocked_rows(t_ecef[idx[k]], table.sat_pos_ecef_m[rows])
            judged[rows] = True
    return nlos, judged


def test_los_cn0_level_separates_the_building_models_labels_on_tst(tst_map):
    """The relative C/N0 rule (``nlos.min_reflection_loss_db``, default 5 dB) on real signals: LOS / NLOS
    by the building model at the true position. Measured: 5 dB under the LOS level (the LOS rows' 90th
    percentile) calls 0.383 of the LOS rows and 0.044 of the NLOS rows strong; Table 1's fixed 45 dB-Hz
    0.009 and 0.000."""
    from fgnlos.nlos import NlosParams
    from fgnlos.nlos.cn0_template import fit_los_cn0

    cfg, table, wls, truth, bmap, _ = tst_map
    nlos, judged = _model_labels(table, wls, truth, bmap)
    fit = fit_los_cn0(table.elev_rad, table.cn0_dbhz, judged & ~nlos, table.sat)
    strong = table.cn0_dbhz > fit.at(table.elev_rad) - NlosParams().min_reflection_loss_db
    assert np.mean(strong[judged & ~nlos]) >= 0.35  # measured 0.383
    assert np.mean(strong[judged & nlos]) <= 0.048  # measured 0.044
    assert np.mean(table.cn0_dbhz[judged & ~nlos] > 45.0) <= 0.02  # measured 0.009


def test_weak_rows_on_real_signals_leave_wls_no_worse(tst_map):
    """``nlos.weak_sigma_scale`` on the real u-blox: no LiDAR drive with GNSS is shared, so every usable row
    is taken as one Algorithm 3 calls LOS (no facades) and the LOS level is fitted on the building model's
    LOS rows at the true position. Measured: the rule down-weights 0.592 of the LOS rows and 0.952 of the
    NLOS rows (the receiver's LOS C/N0 spreads over 17 dB at 40-50 deg, the simulator's over a few), and
    WLS goes from 17.22 to 16.73 m mean 2D error (rms 24.07 -> 22.90 m)."""
    from dataclasses import replace

    from fgnlos.gnss.wls import solve_wls
    from fgnlos.nlos import NlosParams
    from fgnlos.nlos.cn0_template import fit_los_cn0
    from fgnlos.nlos.correction import weak_rows

    cfg, table, wls, truth, bmap, _ = tst_map
    nlos, judged = _model_labels(table, wls, truth, bmap)
    level = fit_los_cn0(table.elev_rad, table.cn0_dbhz, judged & ~nlos, table.sat).at(table.elev_rad)
    p = NlosParams()
    weak = weak_rows(table, np.zeros(len(table.sat), bool), level, p)
    assert 0.53 <= np.mean(weak[judged & ~nlos]) <= 0.65  # measured 0.592
    assert np.mean(weak[judged & nlos]) >= 0.9  # measured 0.952
    sigma = table.sigma_m.copy()
    sigma[weak] *= p.weak_sigma_scale
    before = errors_against_truth(wls, truth, 0.1).err_h_m
    after = errors_against_truth(solve_wls(replace(table, sigma_m=sigma)), truth, 0.1).err_h_m
    assert np.nanmean(before) == pytest.approx(17.22, abs=0.01)
    assert np.nanmean(after) <= 17.22  # measured 16.73 m: no worse
    assert np.sqrt(np.nanmean(after**2)) <= 23.5  # measured 22.90 m (24.07 before)
