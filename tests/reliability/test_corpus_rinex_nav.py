"""Malformed RINEX navigation files, generated from the shared real files:
one-line InputError naming file and line, or a well-defined NavData."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.orbits import satellite_states
from fgnlos.gnss.rinex_nav import read_nav
from tests.conftest import require_shared

from .helpers import check_nav, outcome


@pytest.fixture(scope="module")
def gps_lines():
    p = require_shared("urbannav-hk-tst-20190428", "hksc1180.19n")
    lines = p.read_text().splitlines(True)
    end = next(i for i, l in enumerate(lines) if "END OF HEADER" in l) + 1
    return lines[: end + 8 * 4], end  # header + 4 GPS records


@pytest.fixture(scope="module")
def bds_lines():
    p = require_shared("urbannav-hk-tst-20190428", "hksc1180.19b")
    lines = p.read_text().splitlines(True)
    end = next(i for i, l in enumerate(lines) if "END OF HEADER" in l) + 1
    return lines[: end + 8 * 3], end


def write(tmp_path, lines, name="t.19n"):
    p = tmp_path / name
    p.write_text("".join(lines) if isinstance(lines, list) else lines)
    return p


@pytest.mark.parametrize("which", ["gps", "bds"])
def test_truncated_at_every_line(tmp_path, which, gps_lines, bds_lines):
    lines, end = gps_lines if which == "gps" else bds_lines
    for k in range(len(lines) + 1):
        res = outcome(read_nav, write(tmp_path, lines[:k]))
        if k < end:
            assert isinstance(res, InputError), k
        elif (k - end) % 8 == 0:
            check_nav(res)
            tab = res.gps if which == "gps" else res.bds
            assert (0 if tab is None else len(tab)) == (k - end) // 8
        else:  # inside a record
            assert isinstance(res, InputError) and "truncated" in str(res), (k, res)
        # and cut in the middle of the line
        if k < len(lines) and k >= end:
            half = lines[k][: len(lines[k]) // 2]
            res = outcome(read_nav, write(tmp_path, lines[:k] + [half]))
            if not isinstance(res, InputError):
                check_nav(res)


@pytest.mark.parametrize("first, needle", [
    ("     1.00           N: GPS NAV DATA                         RINEX VERSION / TYPE", "version 1.00 not supported"),
    ("     5.00           N: GNSS NAV DATA    M: MIXED            RINEX VERSION / TYPE", "version 5.00 not supported"),
    ("     3.0x           N: GPS NAV DATA                         RINEX VERSION / TYPE", "garbled RINEX version"),
    ("     3.02           OBSERVATION DATA    M: Mixed            RINEX VERSION / TYPE", "an observation file"),
    ("     3.02           G: GLONASS NAV DATA                     RINEX VERSION / TYPE", "RINEX 2 GLONASS"),
    ("     2.11           O: OBSERVATION DATA                     RINEX VERSION / TYPE", "not a RINEX 2 navigation file"),
    ("garbage", "not a RINEX file"),
])
def test_wrong_version_line(tmp_path, gps_lines, first, needle):
    lines, _ = gps_lines
    p = write(tmp_path, [first + "\n"] + lines[1:])
    with pytest.raises(InputError, match=needle) as ei:
        read_nav(p)
    assert f"{p}:1:" in str(ei.value)


def _field(lines, end, rec, line, k):
    """(line index, slice) of number k (0-3) of line ``line`` (1-7) of record ``rec``."""
    i = end + 8 * rec + line
    return i, slice(4 + 19 * k, 23 + 19 * k)


@pytest.mark.parametrize("text, expect", [
    ("  5.153804897308d+03", 5153.804897308),   # lowercase Fortran exponent
    ("  5.153804897308E+03", 5153.804897308),   # E instead of D
    ("         5153.804897", 5153.804897),      # plain decimal
    ("                   ", 0.0),               # blank spare field reads as 0 (RINEX 3)
])
def test_number_spellings(tmp_path, gps_lines, text, expect):
    lines, end = list(gps_lines[0]), gps_lines[1]
    i, sl = _field(lines, end, 1, 2, 3)  # record 2 (G03), orbit line 2, sqrt(A)
    lines[i] = lines[i][: sl.start] + text[-19:].rjust(19) + lines[i][sl.stop:]
    nav = read_nav(write(tmp_path, lines))
    assert nav.gps.sqrt_a[1] == pytest.approx(expect, rel=1e-12)


@pytest.mark.parametrize("text, needle", [
    ("1.000000000000D+999", "out of range"),   # overflow -> inf
    ("                nan", "out of range"),
    ("               -inf", "out of range"),
    ("*******************", "garbled number"),  # Fortran overflow marker
    ("  5.15380489730XD+03", "garbled number"),
    ("  5.1538048973 D+03", "garbled number"),
    ("  1.0000000000D+300", "out of range"),     # finite but absurd (would overflow int64 as a week)
])
def test_garbled_numbers(tmp_path, gps_lines, text, needle):
    lines, end = list(gps_lines[0]), gps_lines[1]
    for rec, line, k in ((1, 2, 3), (2, 5, 2)):  # sqrt(A); and the week number (an int field)
        mod = list(lines)
        i, sl = _field(mod, end, rec, line, k)
        mod[i] = mod[i][: sl.start] + text[-19:].rjust(19) + mod[i][sl.stop:]
        p = write(tmp_path, mod)
        with pytest.raises(InputError, match=needle) as ei:
            read_nav(p)
        assert str(ei.value).startswith(f"{p}:{i + 1}:")


def test_unknown_system_and_skipped_sbas(tmp_path, gps_lines):
    lines, end = list(gps_lines[0]), gps_lines[1]
    sbas = ["S20 2019 04 28 00 00 00 0.000000000000D+00 0.000000000000D+00 0.000000000000D+00\n"] + \
           ["     0.000000000000D+00 0.000000000000D+00 0.000000000000D+00 0.000000000000D+00\n"] * 3
    nav = read_nav(write(tmp_path, lines + sbas))
    assert len(nav.gps) == 4 and nav.systems == ("G",)
    bad = lines[: end + 8] + ["X" + lines[end + 8][1:]] + lines[end + 9:]
    with pytest.raises(InputError, match="unknown satellite system 'X'") as ei:
        read_nav(write(tmp_path, bad))
    assert f":{end + 9}:" in str(ei.value)
    bad = lines[: end + 8] + ["g" + lines[end + 8][1:]] + lines[end + 9:]
    assert isinstance(outcome(read_nav, write(tmp_path, bad)), InputError)


def test_bad_health_record_is_not_used(tmp_path, gps_lines):
    """A record with a non-zero health word gives an invalid satellite state, never a position."""
    lines, end = list(gps_lines[0]), gps_lines[1]
    i, sl = _field(lines, end, 1, 6, 1)  # record 2 (G03): orbit line 6, field 2 = SV health
    nav_ok = read_nav(write(tmp_path, lines, "ok.19n"))
    lines[i] = lines[i][: sl.start] + " 6.300000000000D+01" + lines[i][sl.stop:]
    nav_bad = read_nav(write(tmp_path, lines, "bad.19n"))
    assert nav_bad.gps.health[1] == 63 and nav_ok.gps.health[1] == 0
    sats = nav_ok.gps.sat
    t = np.full(len(sats), float(nav_ok.gps.toe_s[1]) + 60.0)
    ok = satellite_states(nav_ok, sats, t)
    bad = satellite_states(nav_bad, sats, t)
    assert ok.valid[1] and not bad.valid[1]
    assert np.all(np.isnan(bad.pos_ecef_m[1])) or not bad.valid[1]
    # the other satellites are untouched to the bit
    others = np.arange(len(sats)) != 1
    np.testing.assert_array_equal(ok.valid[others], bad.valid[others])
    np.testing.assert_array_equal(ok.pos_ecef_m[others & ok.valid], bad.pos_ecef_m[others & ok.valid])


def test_duplicated_records_and_files(tmp_path, gps_lines):
    lines, end = list(gps_lines[0]), gps_lines[1]
    doubled = lines + lines[end:]
    nav = read_nav([write(tmp_path, doubled, "a.19n"), write(tmp_path, lines, "b.19n")])
    assert len(nav.gps) == 4


def test_empty_and_missing(tmp_path):
    assert "empty file" in str(outcome(read_nav, write(tmp_path, "")))
    with pytest.raises(InputError, match="not found"):
        read_nav(tmp_path / "nope.19n")
    with pytest.raises(InputError, match="no navigation file"):
        read_nav([])
