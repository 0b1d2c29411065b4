"""How honest the estimators' covariances are on the real UrbanNav TST 2019-04-28 drive.

The eq. 12 sigmas describe noise and multipath, not NLOS delays of tens of
metres, so every estimator here is overconfident on this drive: its errors
lie inside its own 95% ellipse on 11-28% of the epochs, not 95%. These
tests pin the measured figures (within ~10%), so a change that makes the
covariances more or less honest shows. Needs ../shared/data (``drive``
fixture). About 4 s.
"""

import pytest

from fgnlos.evaluation.metrics import consistency_stats, errors_against_truth
from fgnlos.graph import run_graph

# Measured by
#   fgnlos run configs/urbannav_tst_20190428.yaml --set methods=wls,fgo_window_cauchy,fgo_window_tdcp_cauchy
# (metrics.json: h_in_95_ellipse, nees_mean per method)
MEASURED = {
    "wls": (0.1979, 114.31),
    "fgo_window_cauchy": (0.2845, 27.10),
    "fgo_window_tdcp_cauchy": (0.2000, 140.25),
}


@pytest.mark.parametrize("method", list(MEASURED))
def test_share_inside_the_95_ellipse_within_10_percent_of_measured(drive, method):
    table, wls, truth = drive
    sol = wls if method == "wls" else run_graph(table, method, {"lag_s": 10.0}, init=wls)
    st = consistency_stats(errors_against_truth(sol, truth, 0.1))
    share, nees = MEASURED[method]
    assert st["h_in_95_ellipse"] == pytest.approx(share, rel=0.10)
    assert st["nees_mean"] == pytest.approx(nees, rel=0.10)
    assert st["h_in_95_ellipse"] < 0.5  # overconfident, and the metric says so
