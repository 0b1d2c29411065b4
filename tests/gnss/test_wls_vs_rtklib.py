"""Per-epoch WLS fixes against RTKLIB's pntpos on the real drive, same weighting and mask.

With the 'rtklib' weight model (RTKLIB 2.4.3's variance: varerr + URA^2 + code
bias + iono + tropo terms) both solve the same weighted problem; what is left
are the iteration path and transmit-time details, at the centimetre level.
"""

import numpy as np
import pyrtklib  # noqa: F401  (dev dependency: a missing one fails here)

from fgnlos.gnss.measurements import MeasurementParams, build_range_table
from fgnlos.gnss.rinex_nav import read_nav
from fgnlos.gnss.rinex_obs import read_obs
from fgnlos.gnss.weights import WeightParams


def test_fix_matches_rtklib_pntpos(tst_dir):
    from fgnlos.evaluation.peers import rtklib_spp

    obs_p = tst_dir / "COM3_190428_124409.obs"
    nav_p = [tst_dir / "hksc1180.19n", tst_dir / "hksc1180.19b"]
    ref = rtklib_spp(obs_p, nav_p, elev_mask_deg=15.0)
    obs = read_obs(obs_p)
    _, res = build_range_table(obs, read_nav(nav_p), MeasurementParams(elev_mask_deg=15.0, weights=WeightParams(model="rtklib")))
    sol = res.solution
    k = np.searchsorted(ref.epoch_time_s, sol.epoch_time_s)
    assert np.max(np.abs(ref.epoch_time_s[k] - sol.epoch_time_s)) < 1e-6
    d = np.linalg.norm(sol.pos_ecef_m - ref.pos_ecef_m[k], axis=1)
    both = np.isfinite(d)
    # we solve wherever RTKLIB accepts its fix
    assert np.all(sol.solved[ref.valid[k]])
    assert both.sum() >= 1700
    accepted = ref.valid[k] & both  # RTKLIB's own chi-square/GDOP tests passed
    assert accepted.sum() > 600
    assert np.median(d[accepted]) < 0.01 and np.max(d[accepted]) < 0.06
    assert np.median(d[both]) < 0.04 and np.percentile(d[both], 95) < 0.25
