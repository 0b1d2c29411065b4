"""Covariance columns of solution.csv and the consistency metrics (h_in_95_ellipse, nees_mean)."""

import numpy as np

from fgnlos.evaluation.metrics import ErrorSeries, consistency_stats, horizontal_nees
from fgnlos.evaluation.outputs import solution_csv_text
from fgnlos.gnss.types import Solution


def _series(enu, cov):
    return ErrorSeries(np.arange(len(enu)), enu, np.hypot(enu[:, 0], enu[:, 1]), np.linalg.norm(enu, axis=1), cov)


def test_horizontal_nees_uses_the_full_en_covariance():
    rng = np.random.default_rng(0)
    enu = rng.normal(size=(50, 3)) * 3
    L = rng.normal(size=(50, 3, 3))
    cov = L @ np.swapaxes(L, 1, 2) + 0.1 * np.eye(3)  # correlated E-N
    want = np.einsum("ki,kij,kj->k", enu[:, :2], np.linalg.inv(cov[:, :2, :2]), enu[:, :2])
    np.testing.assert_allclose(horizontal_nees(_series(enu, cov)), want, rtol=1e-10)
    # an error of 2 sigma east with sigma_e = 1, sigma_n = 10 uncorrelated: NEES 4, inside the ellipse (5.991);
    # 2.5 sigma: 6.25, outside; the up error does not count
    e = np.array([[2.0, 0.0, 100.0], [2.5, 0.0, 0.0], [np.nan, np.nan, np.nan]])
    c = np.repeat(np.diag([1.0, 100.0, 1.0])[None], 3, axis=0)
    s = _series(e, c)
    np.testing.assert_allclose(horizontal_nees(s)[:2], [4.0, 6.25])
    assert np.isnan(horizontal_nees(s)[2])
    assert consistency_stats(s) == {"h_in_95_ellipse": 0.5, "nees_mean": 5.125}
    assert consistency_stats(_series(e, None)) == {}


def test_solution_csv_has_sigma_columns_only_with_a_covariance():
    t = np.array([1.3e9, 1.3e9 + 1])
    pos = np.array([[-2418235.0, 5386096.0, 2405070.0], [np.nan] * 3])
    cov = np.full((2, 3, 3), np.nan)
    cov[0] = np.diag([4.0, 9.0, 16.0])
    a = Solution("wls", t, pos, cov_enu_m2=cov)
    b = Solution("other", t, pos)
    rows = [r.split(",") for r in solution_csv_text([a, b], None).splitlines()]
    h = rows[0]
    i = h.index("sigma_e_m")
    assert h[i : i + 3] == ["sigma_e_m", "sigma_n_m", "sigma_u_m"] and h[-1] == "status"
    assert rows[1][i : i + 3] == ["2.000", "3.000", "4.000"]
    assert rows[2][i : i + 3] == ["", "", ""]  # unsolved epoch
    assert rows[3][i : i + 3] == ["", "", ""]  # a method without a covariance
    assert "sigma_e_m" not in solution_csv_text([b], None).splitlines()[0]
