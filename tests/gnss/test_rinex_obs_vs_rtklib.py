"""Cross-check of the RINEX observation reader against RTKLIB's readrnx (pyrtklib)."""

import numpy as np
import pyrtklib

from fgnlos.gnss.rinex_obs import read_obs

_GPS_EPOCH_UNIX_S = 315964800.0


def _sat_id(rk, sat_no):
    buf = rk.Arr1Dchar(8)
    rk.satno2id(sat_no, buf)
    return "".join(chr(buf[k]) if isinstance(buf[k], int) else buf[k] for k in range(8)).split("\x00")[0][:3]


def test_every_observation_equals_rtklib(tst_dir):
    rk = pyrtklib
    path = tst_dir / "COM3_190428_124409.obs"
    obs, nav, sta = rk.obs_t(), rk.nav_t(), rk.sta_t()
    rk.readrnx(str(path), 1, "", obs, nav, sta)
    ours = read_obs(path)
    assert obs.n == len(ours.sat) == 26146
    t = np.empty(obs.n)
    sat, P, L, D, S, lli = [], np.empty(obs.n), np.empty(obs.n), np.empty(obs.n), np.empty(obs.n), np.empty(obs.n, int)
    for i in range(obs.n):
        d = obs.data[i]
        t[i] = d.time.time + d.time.sec - _GPS_EPOCH_UNIX_S
        sat.append(_sat_id(rk, d.sat))
        P[i], L[i], D[i], S[i], lli[i] = d.P[0], d.L[0], d.D[0], d.SNR[0] * 1e-3, d.LLI[0]
    # RTKLIB keeps file order within an epoch, as we do
    ours_t = ours.epoch_time_s[ours.epoch_idx]
    np.testing.assert_allclose(ours_t, t, atol=1e-6)
    assert list(ours.sat) == sat
    np.testing.assert_array_equal(ours.code_m, P)
    np.testing.assert_allclose(np.nan_to_num(ours.phase_cyc), L, rtol=0, atol=1e-3)
    np.testing.assert_allclose(np.nan_to_num(ours.doppler_hz), D, rtol=0, atol=1e-3)  # RTKLIB stores float32
    np.testing.assert_allclose(ours.cn0_dbhz, S, atol=1e-9)
    # RTKLIB drops the LLI digit when the phase is blank; where phase exists they agree
    has_phase = np.isfinite(ours.phase_cyc)
    np.testing.assert_array_equal(ours.lli[has_phase], lli[has_phase])
    assert has_phase.sum() > 10000
