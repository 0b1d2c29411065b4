"""RINEX 4 navigation: '> EPH' frames of the legacy messages decode as their RINEX 3 records,
Klobuchar '> ION' frames give the ionosphere, other frames are skipped."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.gpstime import week_tow_to_gps_s
from fgnlos.gnss.orbits import satellite_states
from fgnlos.gnss.rinex_nav import read_nav
from tests.gnss.test_rinex_nav import BDS_C03, GAL_INAV, GLO_R05, GPS_G05, header

GLO_LINE4 = "    " + " 0.000000000000E+00" * 4 + "\n"  # RINEX 3.05/4: status flags, delta tau, URAI, health
HEAD4 = ("     4.00           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE\n"
         "    18                                                      LEAP SECONDS\n"
         "                                                            END OF HEADER\n")
ION = ("> ION G05 LNAV\n"
       "    2019 04 28 11 30 00 1.024454832077E-08 2.235174179077E-08-5.960464477539E-08\n"
       "    -1.192092895508E-07 9.625600000000E+04 1.310720000000E+05-6.553600000000E+04\n"
       "    -5.242880000000E+05 1.000000000000E+00\n")
CNAV = ("> EPH G05 CNAV\n"
        "G05 2019 04 28 12 00 00 1.0E-04 0.0 0.0\n" + "     1.0E+00 1.0E+00 1.0E+00 1.0E+00\n" * 8)
STO = "> STO G05 LNAV\n    2019 04 28 12 00 00 GPUT        UTC(USNO)\n     3.0E+05 1.0E-09 0.0 0.0\n"


def test_v4_frames_equal_v3_records(tmp_path):
    v4 = tmp_path / "BRDC00WRD_R_20191180000_01D_MN.rnx"
    v4.write_text(HEAD4 + ION + CNAV + "> EPH G05 LNAV\n" + GPS_G05 + STO + "> EPH R05 FDMA\n" + GLO_R05 + GLO_LINE4
                  + "> EPH E11 INAV\n" + GAL_INAV + "> EPH C03 D2\n" + BDS_C03 + "> EOP G05 CNVX\n    2019 04 28 12 00 00 0.0 0.0 0.0\n")
    v3 = tmp_path / "v3.rnx"
    v3.write_text(header("3.05") + GPS_G05 + GLO_R05 + GLO_LINE4 + GAL_INAV + BDS_C03)
    n4, n3 = read_nav([v4]), read_nav([v3])
    assert n4.systems == ("G", "R", "E", "C") and len(n4.gps) == 1  # the CNAV frame is skipped
    np.testing.assert_allclose(n4.iono_gps_alpha, [1.024454832077e-08, 2.235174179077e-08, -5.960464477539e-08, -1.192092895508e-07])
    np.testing.assert_allclose(n4.iono_gps_beta, [9.6256e04, 1.31072e05, -6.5536e04, -5.24288e05])
    sats = np.repeat(["G05", "R05", "E11", "C03"], 3)
    t = week_tow_to_gps_s(2051, np.tile([43300.0, 44118.0, 45000.0], 4))
    a, b = satellite_states(n4, sats, t), satellite_states(n3, sats, t)
    assert a.valid.sum() >= 10
    np.testing.assert_array_equal(a.valid, b.valid)
    np.testing.assert_array_equal(a.pos_ecef_m[a.valid], b.pos_ecef_m[b.valid])
    np.testing.assert_array_equal(a.clock_s[a.valid], b.clock_s[b.valid])


def test_v4_truncated_ion_frame(tmp_path):
    p = tmp_path / "t.rnx"
    p.write_text(HEAD4 + "> EPH G05 LNAV\n" + GPS_G05 + ION.rsplit("\n", 2)[0] + "\n")
    with pytest.raises(InputError, match="truncated ION frame starting at line 13"):
        read_nav([p])
