"""The delay-shortfall mixture of corrected NLOS rows (``nlos.shortfall_*``, :mod:`fgnlos.nlos.shortfall`)."""

from __future__ import annotations

from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import pytest

from fgnlos.error_models import NlosShortfall
from fgnlos.errors import ConfigError
from fgnlos.nlos.params import NlosParams
from fgnlos.nlos.shortfall import residual_m, solve_with_shortfall

CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def test_the_shortfall_component_takes_residuals_near_its_mean():
    sf = NlosShortfall(0.3, 20.0, 6.0)
    # row sigma 3 m: the -ln-likelihoods cross between 6 m (own Gaussian) and 10 m (shortfall)
    got = sf.select(np.array([0.0, 6.0, 10.0, 20.0, 45.0, -20.0, np.nan]), 3.0)
    np.testing.assert_array_equal(got, [False, False, True, True, True, False, False])
    # the max-mixture's choice: the larger of the weighted densities (scipy's), per row sigma; the
    # shortfall component's spread adds to the row's own noise
    from scipy.stats import norm

    r = np.linspace(-30.0, 60.0, 181)
    for sigma in (1.0, 3.0, 12.0):
        want = (0.3 * norm.pdf(r, 20.0, np.hypot(sigma, 6.0)) > 0.7 * norm.pdf(r, 0.0, sigma)) & (r > 0)
        np.testing.assert_array_equal(sf.select(r, sigma), want)
    np.testing.assert_allclose(sf.short_sigma_m(np.array([3.0, 8.0])), [np.hypot(3, 6), 10.0])


def test_params_give_the_model_and_refuse_bad_values():
    p = NlosParams()
    assert p.shortfall == NlosShortfall(0.3, 20.0, 6.0)
    assert NlosParams(shortfall_weight=0.0).shortfall is None
    for key, bad in (("shortfall_weight", 1.0), ("shortfall_weight", -0.1), ("shortfall_weight", float("nan")),
                     ("shortfall_mean_m", 0.0), ("shortfall_mean_m", float("inf")), ("shortfall_sigma_m", -1.0)):
        with pytest.raises(ConfigError, match=f"nlos.{key}"):
            NlosParams(**{key: bad})
    with pytest.raises(ConfigError, match="nlos.shortfall_sigma_m"):
        NlosParams.from_dict({"shortfall_sigma_m": "wide"})


@dataclass
class _Table:
    """The fields the alternation reads, for a scene solved by hand."""

    pseudorange_m: np.ndarray
    sigma_m: np.ndarray
    usable: np.ndarray


def test_the_alternation_shifts_the_rows_whose_residual_is_a_shortfall(monkeypatch):
    # a 1-D "estimator": the weighted mean of the rows (the clock of a receiver that knows its position)
    class Sol:
        pass

    def solve(t):
        s = Sol()
        ok = t.usable
        w = 1.0 / t.sigma_m[ok] ** 2
        s.value = float(np.sum(w * t.pseudorange_m[ok]) / np.sum(w))
        return s

    import fgnlos.nlos.shortfall as mod

    # 6 right rows about 0 m and 2 rows 21 m short (all corrected), one unusable row at 21 m
    pr = np.array([0.5, -0.5, 0.2, -0.2, 0.4, -0.4, 21.0, 21.0, 21.0])
    t = _Table(pr, np.full(9, 2.0), np.array([True] * 8 + [False]))
    monkeypatch.setattr(mod, "residual_m", lambda table, sol: table.pseudorange_m - sol.value)
    assert solve(t).value == pytest.approx(42.0 / 8)
    sol, short = solve_with_shortfall(solve, t, np.ones(9, bool), NlosShortfall(0.3, 20.0, 6.0))
    np.testing.assert_array_equal(short, [False] * 6 + [True, True, False])
    # the short rows count as 21 - 20 = 1 m with sigma hypot(2, 6) m: the mean comes back to the right rows
    w = np.r_[np.full(6, 0.25), np.full(2, 1 / 40)]
    assert sol.value == pytest.approx(np.sum(w * np.r_[pr[:6], 1.0, 1.0]) / np.sum(w))
    assert abs(sol.value) < 0.1


@pytest.fixture(scope="module")
def canyon2_30s():
    """canyon2 seed 1 (a check seed, not a tuning seed), 30 s, LiDAR only."""
    from fgnlos.config import load_config
    from fgnlos.drives.sim import load_sim
    from fgnlos.nlos.correction import apply_nlos
    from fgnlos.run import nlos_settings

    cfg = load_config(CONFIGS / "sim_canyon2.yaml", ["sim.seed=1", "sim.duration_s=30"])
    drive = load_sim(cfg, {"facades"}, progress=False)
    fac = drive.facades(drive, False)
    p, mode, _ = nlos_settings(cfg, "sim")
    return cfg, drive, fac, p, mode, apply_nlos(drive.table, fac, "reflector", p, mode=mode)


def test_only_the_reflector_correction_carries_the_mixture(canyon2_30s):
    from fgnlos.nlos.correction import apply_nlos

    cfg, drive, fac, p, mode, a = canyon2_30s
    assert a.shortfall == NlosShortfall(0.3, 20.0, 6.0)
    assert apply_nlos(drive.table, fac, "paper", p, mode=mode).shortfall is None  # eq. 7-9 stays the paper's
    assert apply_nlos(drive.table, fac, "reflector", replace(p, shortfall_weight=0.0), mode=mode).shortfall is None
    np.testing.assert_array_equal(a.shortfall_rows, a.corrected & a.table.usable)
    # exact geometry (facades without perception's sigmas: the city's, a building map's) keeps plain weights
    exact = [f if f is None else replace(f, end_sigma_m=None, top_sigma_m=None) for f in fac]
    b = apply_nlos(drive.table, exact, "reflector", p, mode=mode)
    assert b.corrected.sum() > 50 and b.shortfall is None and b.shortfall_rows is None


def test_on_a_simulated_drive_the_shortfall_rows_are_the_short_corrections(canyon2_30s):
    """The rows the WLS puts in the shortfall component are, by the simulator's truth, corrections
    about 20 m short of the true delay; the others are right to within a metre. Measured with
    this test's drive: 146 corrected rows, 59 short, true shortfall 21.13 m against 0.65 m."""
    from fgnlos.methods import parse_method
    from fgnlos.run import solve_method

    cfg, drive, fac, p, mode, a = canyon2_30s
    sol = solve_method(parse_method("wls_nc_reflector"), drive, a.table, cfg, a)
    t = a.table
    rows = a.shortfall_rows & np.isfinite(residual_m(t, sol))
    short = rows & a.shortfall.select(residual_m(t, sol), t.sigma_m)
    true_short = np.nan_to_num(drive.nlos_truth.delay_m) - t.nlos.delay_m
    assert rows.sum() == 146
    assert 53 <= short.sum() <= 65  # measured 59
    assert true_short[short].mean() >= 19.0  # measured 21.13 m
    assert abs(true_short[rows & ~short].mean()) <= 0.72  # measured 0.65 m
    # the pipeline's method is the mixture's fix, not the plain one (measured: 5.4 m apart in the median epoch)
    plain = solve_method(parse_method("wls_nc_reflector"), drive, a.table, cfg, replace(a, shortfall=None))
    moved = np.linalg.norm(sol.pos_ecef_m - plain.pos_ecef_m, axis=1)
    assert np.nanmedian(moved) >= 4.0
    # the snapshot graph takes the same alternation: the same fix as the WLS
    graph = solve_method(parse_method("fgo_snapshot_nc_reflector"), drive, a.table, cfg, a)
    both = np.isfinite(sol.pos_ecef_m).all(axis=1) & np.isfinite(graph.pos_ecef_m).all(axis=1)
    assert both.sum() >= 25
    np.testing.assert_allclose(graph.pos_ecef_m[both], sol.pos_ecef_m[both], atol=0.01)
