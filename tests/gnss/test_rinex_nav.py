"""RINEX 3 navigation reader: real shared files, a synthetic mixed file, bad inputs."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.gpstime import week_tow_to_gps_s
from fgnlos.gnss.rinex_nav import read_nav

# ----------------------------------------------------------------- fixture builder
# Realistic broadcast values typed for the test (not copied from a file): a
# Galileo I/NAV and F/NAV pair, a GLONASS state vector on a 25,377 km orbit,
# QZSS IGSO records, a BeiDou GEO record and a GPS record, 2019-04-28 (GPS week 2051).


def _f(v) -> str:
    return " " * 19 if v is None else f"{v:19.12E}".replace("E", "D")


def record(sat: str, epoch: tuple, values: list) -> str:
    """One RINEX 3 nav record: epoch line with 3 values, then 4 values per line (None = blank)."""
    y, mo, d, h, mi, s = epoch
    lines = [f"{sat} {y:4d} {mo:02d} {d:02d} {h:02d} {mi:02d} {s:02d}" + "".join(_f(v) for v in values[:3])]
    rest = values[3:]
    for k in range(0, len(rest), 4):
        lines.append("    " + "".join(_f(v) for v in rest[k : k + 4]))
    return "\n".join(lines) + "\n"


def header(version="3.04", system="M: MIXED", extra="") -> str:
    first = f"{version:>9}{'':11}{'N: GNSS NAV DATA':<20}{system:<20}RINEX VERSION / TYPE\n"
    alpha = (1.1176e-08, 7.4506e-09, -5.9605e-08, -5.9605e-08)
    iono = ("GPSA " + "".join(f"{v:12.4E}".replace("E", "D") for v in alpha)).ljust(60) + "IONOSPHERIC CORR\n"
    leap = f"{18:6d}".ljust(60) + "LEAP SECONDS\n"
    return first + iono + leap + extra + " " * 60 + "END OF HEADER\n"


def kepler_values(af0, sqrt_a, ecc, i0, toe_sow, week, m0=1.2, omega0=-2.1, omega=-0.6, codes=0.0,
                  health=0.0, tgd1=-1.1e-9, tgd2=-1.3e-9, iode=95.0, ttr=None, last=None):
    """31 record values in RINEX order (RTKLIB decode_eph indices)."""
    return [af0, -7.5e-12, 0.0,
            iode, -30.0, 3.0e-9, m0,
            -1.4e-6, ecc, 8.0e-6, sqrt_a,
            toe_sow, 1.0e-8, omega0, -3.0e-8,
            i0, 180.0, omega, -5.5e-9,
            2.0e-10, codes, week, 0.0,
            3.12, health, tgd1, tgd2,
            toe_sow - 600.0 if ttr is None else ttr, last]


GAL_INAV = record("E11", (2019, 4, 28, 12, 0, 0), kepler_values(-5.123e-4, 5440.61, 3.5e-4, 0.97, 43200.0, 2051, codes=517.0))
GAL_FNAV = record("E11", (2019, 4, 28, 12, 0, 0), kepler_values(-5.120e-4, 5440.61, 3.5e-4, 0.97, 43200.0, 2051, codes=258.0))
GLO_R05 = record("R05", (2019, 4, 28, 12, 15, 0), [
    -1.2e-5, 9.1e-13, 44070.0,
    10000.0, 1.400061523, 0.0, 0.0,
    -20000.0, 1.585531631, 1.86e-9, 1.0,
    12000.0, 1.475834800, -2.79e-9, 0.0,
])
QZS_J01 = record("J01", (2019, 4, 28, 12, 0, 0), kepler_values(2.5e-7, 6493.3, 0.075, 0.72, 43200.0, 2051, omega=-1.57, health=0.0, last=0.0))
QZS_J02 = record("J02", (2019, 4, 28, 12, 0, 0), kepler_values(3.5e-7, 6493.4, 0.074, 0.71, 43200.0, 2051, m0=2.5, health=1.0, last=0.0))
QZS_J03 = record("J03", (2019, 4, 28, 12, 0, 0), kepler_values(4.5e-7, 6493.2, 0.076, 0.73, 43200.0, 2051, m0=-2.5, health=2.0, last=0.0))
# BeiDou GEO: epoch and toe in BDT (= GPST - 14 s), week in BDT weeks (2051 - 1356)
BDS_C03 = record("C03", (2019, 4, 28, 12, 0, 0), kepler_values(2.1e-4, 6493.40, 9.3e-4, 0.101, 43200.0, 695, omega=-1.67, tgd1=1.6e-9, tgd2=-8.2e-9, iode=1.0, last=0.0))
GPS_G05 = record("G05", (2019, 4, 28, 12, 0, 0), kepler_values(-1.5e-4, 5153.6, 0.0046, 0.95, 43200.0, 2051, tgd1=-1.1e-8, tgd2=60.0, iode=60.0, last=4.0))
SBAS_S27 = record("S27", (2019, 4, 28, 12, 0, 0), [0.0, 0.0, 43200.0] + [1.0] * 12)

MIXED = header() + GPS_G05 + GAL_INAV + GAL_FNAV + GLO_R05 + SBAS_S27 + QZS_J01 + QZS_J02 + QZS_J03 + BDS_C03


def write(tmp_path, text, name="mixed.rnx"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ----------------------------------------------------------------- real files


def test_real_files_counts_times_and_header(tst_dir):
    nav = read_nav([tst_dir / "hksc1180.19n", tst_dir / "hksc1180.19b"])
    assert nav.systems == ("G", "C")
    # RTKLIB readrnx reads 203 GPS and 356 BeiDou records; 2 BeiDou records are exact repeats
    assert len(nav.gps) == 203 and len(nav.bds) == 354
    np.testing.assert_allclose(nav.iono_gps_alpha, [9.3132e-09, 1.4901e-08, -5.9605e-08, -1.1921e-07])
    np.testing.assert_allclose(nav.iono_gps_beta, [8.8064e04, 4.9152e04, -1.3107e05, -3.2768e05])
    np.testing.assert_allclose(nav.iono_bds_alpha, [9.3132e-09, 8.9407e-08, -1.0133e-06, 2.0862e-06])
    np.testing.assert_allclose(nav.iono_bds_beta, [1.2493e05, -6.8813e05, 6.8813e06, -7.4056e06])
    assert nav.leap_seconds == 18 and nav.warnings == []
    g = nav.gps
    assert g.sat[0] == "G01" and g.iode[0] == 110 and g.iodc[0] == 110
    assert g.toe_s[0] == week_tow_to_gps_s(2050, 561600.0)  # toe of week 2050, epoch 2019-04-27 12:00
    assert g.sqrt_a[0] == 5.153657373428e03 and g.tgd1_s[0] == 5.587935447693e-09
    b = nav.bds
    # C01 epoch 2019-04-27 23:00:00 BDT = GPS week 2050 TOW 601214; toe 601200 BDT in BDT week 694
    assert b.sat[0] == "C01" and b.week[0] == 694 and b.toes_s[0] == 601200.0
    assert b.toc_s[0] == week_tow_to_gps_s(2050, 601214.0) == b.toe_s[0]
    assert b.ttr_s[0] == pytest.approx(week_tow_to_gps_s(2050, 601214.4))
    assert b.tgd1_s[0] == 1.420000028673e-08 and b.tgd2_s[0] == -1.039999997232e-08
    # the blank 19-character spare fields read as zero (georinex returns NaN here)
    assert b.codes[0] == 0 and b.iodc[0] == 0 and np.isfinite(b.sqrt_a).all()
    t0, t1 = nav.time_span_s
    assert t0 == week_tow_to_gps_s(2049, 435614.0)  # stale C18 record of 2019-04-19
    assert t1 == week_tow_to_gps_s(2051, 86400.0)


# ----------------------------------------------------------------- synthetic mixed file


def test_mixed_file_all_systems(tmp_path):
    nav = read_nav(write(tmp_path, MIXED))
    assert nav.systems == ("G", "R", "E", "C", "J")
    assert list(nav.gal.codes) == [517, 258]  # I/NAV and F/NAV kept, with their data-source bits
    assert nav.gal.tgd1_s[0] == -1.1e-9 and nav.gal.tgd2_s[0] == -1.3e-9 and nav.gal.iodc[0] == -1
    r = nav.glo
    assert r.sat[0] == "R05" and r.freq_num[0] == 1 and nav.glonass_frequency_number("R05") == 1
    assert nav.glo_freq_num == {"R05": 1}
    # 12:15:00 UTC + 18 s = GPS week 2051 TOW 44118
    assert r.toe_s[0] == week_tow_to_gps_s(2051, 44118.0)
    assert r.tof_s[0] == week_tow_to_gps_s(2051, 44088.0)
    np.testing.assert_allclose(r.pos_m[0], [10000e3, -20000e3, 12000e3])
    np.testing.assert_allclose(r.acc_mps2[0], [0.0, 1.86e-6, -2.79e-6])
    assert r.minus_taun_s[0] == -1.2e-5 and r.gamman[0] == 9.1e-13
    c = nav.bds
    assert c.toe_s[0] == week_tow_to_gps_s(2051, 43214.0) and c.toes_s[0] == 43200.0
    assert list(nav.qzs.health) == [0, 1, 2] and list(nav.qzs.fit_h) == [1.0, 1.0, 1.0]
    assert nav.gps.fit_h[0] == 4.0 and nav.gps.iodc[0] == 60
    with pytest.raises(KeyError):
        nav.glonass_frequency_number("R06")


def test_merge_and_duplicates(tmp_path):
    a = write(tmp_path, MIXED, "a.rnx")
    b = write(tmp_path, header(system="G: GPS") + GPS_G05, "b.rnx")
    nav = read_nav([a, b])
    assert len(nav.gps) == 1  # the identical G05 record of the second file is kept once
    assert nav.paths == [str(a), str(b)]


def test_bds_header_leap_seconds_are_bdt(tmp_path):
    text = header(system="C: BEIDOU").replace(f"{18:6d}", f"{4:6d}") + BDS_C03
    assert read_nav(write(tmp_path, text)).leap_seconds == 18


def test_rinex_305_glonass_extra_line(tmp_path):
    glo = GLO_R05 + "    " + "".join(_f(v) for v in (0.0, 0.0, 0.0, 0.0)) + "\n"
    nav = read_nav(write(tmp_path, header(version="3.05") + glo + GPS_G05))
    assert len(nav.glo) == 1 and len(nav.gps) == 1


# ----------------------------------------------------------------- bad inputs: one line naming file:line


def _err(tmp_path, text) -> InputError:
    p = write(tmp_path, text, "bad.rnx")
    with pytest.raises(InputError) as ei:
        read_nav(p)
    msg = str(ei.value)
    assert "\n" not in msg and msg.startswith(str(p))
    return ei.value


def test_truncated_record(tmp_path):
    text = header() + GPS_G05.split("\n", 5)[0] + "\n" + "\n".join(GPS_G05.split("\n")[1:5]) + "\n" + GAL_INAV
    e = _err(tmp_path, text)
    assert "truncated G record starting at line 5" in e.message and e.line == 10


def test_truncated_at_end_of_file(tmp_path):
    e = _err(tmp_path, header() + "\n".join(GPS_G05.split("\n")[:6]) + "\n")
    assert "truncated" in e.message and e.line == 10


def test_garbled_number(tmp_path):
    lines = MIXED.split("\n")
    lines[7] = lines[7][:23] + "   1.2x34567890D+03" + lines[7][42:]  # G05 broadcast orbit 3, 2nd value
    e = _err(tmp_path, "\n".join(lines))
    assert e.line == 8 and "garbled number '1.2x34567890D+03'" in e.message


def test_wrong_version_line(tmp_path):
    e = _err(tmp_path, MIXED.replace("     3.04", "     5.00", 1))
    assert e.line == 1 and "version 5.00 not supported" in e.message
    e = _err(tmp_path, MIXED.replace("     3.04", "     x.yz", 1))
    assert e.line == 1 and "garbled RINEX version" in e.message


def test_not_a_nav_file(tmp_path):
    obs = "     3.03           OBSERVATION DATA    M: Mixed            RINEX VERSION / TYPE\n"
    e = _err(tmp_path, obs + " " * 60 + "END OF HEADER\n")
    assert e.line == 1 and "observation file" in e.message
    e = _err(tmp_path, "hello world\n")
    assert e.line == 1 and "not a RINEX file" in e.message


def test_missing_end_of_header_and_file(tmp_path):
    e = _err(tmp_path, header().replace("END OF HEADER", "COMMENT      "))
    assert "END OF HEADER" in e.message
    with pytest.raises(InputError, match="navigation file not found"):
        read_nav(tmp_path / "nope.19n")


def test_unknown_system_and_bad_epoch(tmp_path):
    e = _err(tmp_path, header() + GPS_G05.replace("G05", "X05", 1))
    assert e.line == 5 and "unknown satellite system 'X'" in e.message
    e = _err(tmp_path, header() + GPS_G05.replace("2019 04 28", "2019 13 28", 1))
    assert e.line == 5 and "invalid epoch" in e.message
