"""Random mutations of RINEX 2.01/2.11 observation and navigation files and of a RINEX 4
navigation file: every input gives valid data or one line naming the file (never a crash).
A longer run of the same mutations (26k inputs, 90 s) found no crash."""

from __future__ import annotations

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fgnlos.gnss.rinex_nav import read_nav
from fgnlos.gnss.rinex_obs import read_obs
from tests.gnss.test_rinex2 import BRDC1580_16G, SMARTLOC_211, _gps_v2_file
from tests.gnss.test_rinex4_nav import CNAV, HEAD4, ION
from tests.gnss.test_rinex_nav import GLO_R05, GPS_G05
from tests.reliability.helpers import check_nav, check_obs
from tests.reliability.test_properties import OPS, accepts_or_one_line_error, mutate

V2_OBS = SMARTLOC_211.encode()
V2_NAV = ("\n".join(_gps_v2_file()) + "\n").encode()
V2_GLO = BRDC1580_16G.encode()
V4_NAV = (HEAD4 + ION + CNAV + "> EPH G05 LNAV\n" + GPS_G05 + "> EPH R05 FDMA\n" + GLO_R05 + "    " + " 0.0E+00" * 4 + "\n").encode()


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(OPS)
def test_v2_observations(ops):
    accepts_or_one_line_error(read_obs, mutate(V2_OBS, ops), check_obs, "v2.obs")


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(OPS, st.sampled_from([V2_NAV, V2_GLO, V4_NAV]))
def test_v2_and_v4_navigation(ops, data):
    accepts_or_one_line_error(lambda p: read_nav([p]), mutate(data, ops), check_nav, "v2.nav")
