"""``<method>.pos`` in RTKLIB's solution format, read back by RTKLIB's own ``readsol``."""

from __future__ import annotations

import numpy as np

from fgnlos.gnss.types import Solution
from fgnlos.io.exports import pos_text, write_exports
import pyrtklib
from tests.io.test_exports import _case

_GPS_EPOCH_UNIX_S = 315964800.0


def test_rtklib_reads_our_pos_files(tmp_path):
    rk = pyrtklib
    sol, truth, _ = _case()
    sol.n_used[:] = [7, 8, 0, 9, 11]
    other = Solution("fgo_window_cauchy", sol.epoch_time_s + 0.997, sol.pos_ecef_m + 1.0)
    written = write_exports(tmp_path, [sol, other], truth, "x")
    assert {p.name for p in written} >= {"wls.pos", "fgo_window_cauchy.pos"}
    for s in (sol, other):
        buf = rk.solbuf_t()
        assert rk.readsol([str(tmp_path / f"{s.method}.pos")], 1, buf) == 1
        ok = s.solved
        assert buf.n == ok.sum() == 4
        rr = np.array([[buf.data[k].rr[j] for j in range(3)] for k in range(buf.n)])
        t = np.array([buf.data[k].time.time + buf.data[k].time.sec - _GPS_EPOCH_UNIX_S for k in range(buf.n)])
        np.testing.assert_allclose(rr, s.pos_ecef_m[ok], atol=2e-3)  # 1e-9 deg and 0.1 mm heights
        np.testing.assert_allclose(t, s.epoch_time_s[ok], atol=1e-6)
        assert [buf.data[k].stat for k in range(buf.n)] == [5] * 4
        assert [buf.data[k].ns for k in range(buf.n)] == list(s.n_used[ok])


def test_pos_rounding_of_the_time_column():
    sol = Solution("wls", np.array([2051 * 604800.0 + 45873.9996]), np.array([[-2418235.0, 5386096.0, 2405070.0]]))
    line = pos_text(sol).splitlines()[-1]
    assert line.startswith("2019/04/28 12:44:34.000 ")  # 33.9996 rounds up into the next second
