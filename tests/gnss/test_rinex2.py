"""RINEX 2.10/2.11 observation and navigation files: small files written here, and the
shared TST drive's GPS rows written as RINEX 2.11."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.constants import FREQ_G1_BASE_HZ, FREQ_G1_STEP_HZ, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.gpstime import calendar_to_gps_s, week_tow_to_gps_s
from fgnlos.gnss.measurements import MeasurementParams, build_range_table
from fgnlos.gnss.orbits import satellite_states
from fgnlos.gnss.rinex2 import v3_code
from fgnlos.gnss.rinex_nav import read_nav
from fgnlos.gnss.rinex_obs import read_obs
from tests.gnss.rinex2_writer import data_lines_v211, epoch_lines_v211, gps_nav_v211_from_v3, obs_header_v211, v3_epoch_calendar
import pyrtklib

from tests.gnss.test_orbits import _compare, _rtklib_states
from tests.gnss.test_rinex_nav import GLO_R05, GPS_G05, header


def _write(tmp_path, lines, name="t.19o"):
    p = tmp_path / name
    p.write_text("\n".join(lines) + "\n")
    return p


# ----------------------------------------------------------------- observation type table


def test_two_character_types_follow_rtklib_convcode():
    # RTKLIB 2.4.3 rinex.c convcode, RINEX 2.11 branch
    assert [v3_code(t, "G", 2.11) for t in ("C1", "P1", "L1", "D1", "S1", "P2", "L2", "C2", "C5")] == \
        ["C1C", "C1W", "L1C", "D1C", "S1C", "C2W", "L2W", "C2X", "C5X"]
    assert [v3_code(t, "R", 2.11) for t in ("C1", "P1", "L1", "P2", "L2", "C2")] == ["C1C", "C1P", "L1C", "C2P", "L2P", "C2C"]
    assert [v3_code(t, "E", 2.11) for t in ("C1", "L1", "C5", "C7", "C8", "P1")] == ["C1X", "L1X", "C5X", "C7X", "C8X", "   "]
    assert v3_code("C2", "G", 2.12) == "C2W" and v3_code("CA", "G", 2.12) == "C1C"


# ----------------------------------------------------------------- observation files


def _mixed_obs(tmp_path, *, types=("C1", "L1", "D1", "S1", "P1", "P2"), extra_header=(), time_system="GPS", file_sys="M"):
    """14 satellites (two epoch-line continuation lines), C1 blank for G07 (P1 used), events between epochs."""
    sats = [f"G{k:02d}" for k in range(1, 9)] + [f"R{k:02d}" for k in range(1, 6)] + [" 9"]
    lines = obs_header_v211(list(types), file_sys=file_sys, time_system=time_system, extra=list(extra_header))
    expect = {}
    for e, sec in enumerate((0.0, 1.0, 2.0)):
        if e == 1:  # an event record (flag 4) with two header lines, and a blank line: both skipped
            lines += epoch_lines_v211((2019, 4, 28, 12, 44, 0.5), [], flag=4)[:1]
            lines[-1] = lines[-1][:29] + "  2"
            lines += ["                                                            COMMENT".ljust(80)] * 2 + [""]
        if e == 2:  # cycle-slip records (flag 6) of one satellite: skipped
            lines += epoch_lines_v211((2019, 4, 28, 12, 44, 1.5), ["G01"], flag=6)
            lines += data_lines_v211([1.0] * len(types))
        lines += epoch_lines_v211((2019, 4, 28, 12, 44, sec), sats)
        for k, s in enumerate(sats):
            c1 = 2.0e7 + 1000.0 * k + e
            vals = {"C1": None if s == "G07" else c1, "L1": 1.1e8 + k, "D1": -400.0 + k, "S1": 40.0 + k,
                    "P1": c1 + 0.5, "P2": None}
            lines += data_lines_v211([vals[t] for t in types], [None, 1 if (s == "G02" and e == 2) else 0, None, None, None, None])
            expect[(e, "G09" if s == " 9" else s)] = (c1 + 0.5 if s == "G07" else c1, "C1W" if s == "G07" else "C1C")
    return _write(tmp_path, lines), expect


def test_mixed_v211_values_continuations_events_and_code_fallback(tmp_path):
    p, expect = _mixed_obs(tmp_path)
    o = read_obs(p)
    assert o.n_epochs == 3 and o.header["version"] == 2.11 and o.header["receiver"] == "UBLOX M8T 1.00"
    t0 = calendar_to_gps_s(2019, 4, 28, 12, 44, 0.0)
    np.testing.assert_array_equal(o.epoch_time_s - t0, [0.0, 1.0, 2.0])
    assert len(o.sat) == 3 * 14
    got = {(int(e), str(s)): (float(c), str(ct)) for e, s, c, ct in zip(o.epoch_idx, o.sat, o.code_m, o.code_type)}
    assert got == expect  # G07's blank C1 falls back to P1 (C1W) record by record; ' 9' is GPS
    r = (o.sat == "R05") & (o.epoch_idx == 0)
    assert o.phase_cyc[r][0] == 1.1e8 + 12 and o.doppler_hz[r][0] == -400.0 + 12 and o.cn0_dbhz[r][0] == 52.0
    assert o.lli[(o.sat == "G02") & (o.epoch_idx == 2)][0] == 1 and o.lli[(o.sat == "G02") & (o.epoch_idx == 1)][0] == 0
    assert set(read_obs(p, systems=("R",)).sat) == {f"R{k:02d}" for k in range(1, 6)}


def test_glonass_only_file_in_glonass_time(tmp_path):
    p, _ = _mixed_obs(tmp_path, time_system="GLO", file_sys="R")
    o = read_obs(p)
    # epochs written in UTC(SU) (as UTC): GPS time is 18 leap seconds later in 2019
    assert o.epoch_time_s[0] - calendar_to_gps_s(2019, 4, 28, 12, 44, 0.0) == 18.0
    assert o.header["time_system"] == "GLO"


def test_glonass_frequency_from_navigation_when_header_lacks_it(tmp_path):
    p, _ = _mixed_obs(tmp_path)
    o = read_obs(p)
    assert o.glo_freq_num == {}
    g = tmp_path / "t.19g"
    g.write_text("\n".join(_glonass_v2_file(freq=-4)) + "\n")
    nav = read_nav([g])
    table, _ = build_range_table(o, nav, MeasurementParams(systems=("R",)))
    r05 = table.sat == "R05"
    np.testing.assert_allclose(table.wavelength_m[r05], SPEED_OF_LIGHT_MPS / (FREQ_G1_BASE_HZ - 4 * FREQ_G1_STEP_HZ), rtol=1e-15)
    assert np.all(np.isnan(table.wavelength_m[table.sat == "R01"]))  # no record, no frequency


@pytest.mark.parametrize("mutate, line_of, needle", [
    (lambda ls: [x for x in ls if "TYPES OF OBSERV" not in x], "END OF HEADER", "no '# / TYPES OF OBSERV'"),
    (lambda ls: [x.replace("    P2", "    X9") if "TYPES OF OBSERV" in x else x for x in ls], "TYPES OF OBSERV", "unknown RINEX 2 observation type 'X9'"),
    (lambda ls: [x.replace("     6    C1", "     7    C1") if "TYPES OF OBSERV" in x else x for x in ls], "TYPES OF OBSERV", "declares 7 types but lists 6"),
])
def test_bad_v2_headers_one_line(tmp_path, mutate, line_of, needle):
    p, _ = _mixed_obs(tmp_path)
    lines = mutate(p.read_text().splitlines())
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError) as ei:
        read_obs(p)
    k = next(i for i, x in enumerate(lines) if line_of in x) + 1
    assert str(ei.value).startswith(f"{p}:{k}: ") and needle in str(ei.value) and "\n" not in str(ei.value)


def test_epoch_with_too_few_satellite_records(tmp_path):
    p, _ = _mixed_obs(tmp_path, types=("C1", "L1", "D1", "S1"))  # one data line per satellite
    lines = p.read_text().splitlines()
    first_epoch = next(i for i, x in enumerate(lines) if "END OF HEADER" in x) + 1
    del lines[first_epoch + 2 + 13]  # last satellite of the first epoch
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match="epoch declares 14 satellites but only 13 follow") as ei:
        read_obs(p)
    assert f"{p}:{first_epoch + 1}:" in str(ei.value)


# ----------------------------------------------------------------- navigation files


def _v2_record(prn: int, epoch, values) -> list[str]:
    """RINEX 2 record: I2,5I3,F5.1,3D19.12 then 3X,4D19.12 lines (tables A4, A11)."""
    y, mo, d, h, mi, s = epoch
    f = lambda v: f"{v:19.12E}".replace("E", "D")  # noqa: E731
    out = [f"{prn:2d} {y % 100:02d} {mo:2d} {d:2d} {h:2d} {mi:2d}{s:5.1f}" + "".join(f(v) for v in values[:3])]
    rest = values[3:]
    out += ["   " + "".join(f(v) for v in rest[k : k + 4]) for k in range(0, len(rest), 4)]
    return out


def _v3_values(record_text: str) -> list[float]:
    """The numbers of one RINEX 3 record of tests/gnss/test_rinex_nav.py (3 + 4 per line)."""
    lines = record_text.rstrip("\n").split("\n")
    vals = [lines[0][23 + 19 * k : 42 + 19 * k] for k in range(3)]
    for ln in lines[1:]:
        vals += [ln[4 + 19 * k : 23 + 19 * k] for k in range(4)]
    return [float(v.replace("D", "E")) if v.strip() else 0.0 for v in vals]


def _glonass_v2_file(freq=1) -> list[str]:
    vals = _v3_values(GLO_R05)
    vals[10] = float(freq)
    head = ["     2.11           G: GLONASS NAV DATA                     RINEX VERSION / TYPE",
            "                                                            END OF HEADER"]
    return head + _v2_record(5, (2019, 4, 28, 12, 15, 0.0), vals)


def _gps_v2_file() -> list[str]:
    head = ["     2.11           N: GPS NAV DATA                         RINEX VERSION / TYPE",
            "    0.1118D-07  0.7451D-08 -0.5961D-07 -0.5961D-07          ION ALPHA",
            "    0.9011D+05  0.3277D+05 -0.1966D+06 -0.1966D+06          ION BETA",
            "    18                                                      LEAP SECONDS",
            "                                                            END OF HEADER"]
    return head + _v2_record(5, (2019, 4, 28, 12, 0, 0.0), _v3_values(GPS_G05)[:30])


def test_v2_gps_and_glonass_nav_equal_the_v3_records_and_rtklib(tmp_path):
    n = _write(tmp_path, _gps_v2_file(), "t.19n")
    g = _write(tmp_path, _glonass_v2_file(), "t.19g")
    v3 = tmp_path / "v3.rnx"
    v3.write_text(header() + GPS_G05 + GLO_R05)
    nav2, nav3 = read_nav([n, g]), read_nav([v3])
    assert nav2.systems == ("G", "R")
    np.testing.assert_array_equal(nav2.iono_gps_alpha, [0.1118e-07, 0.7451e-08, -0.5961e-07, -0.5961e-07])
    np.testing.assert_array_equal(nav2.iono_gps_beta, [0.9011e05, 0.3277e05, -0.1966e06, -0.1966e06])
    assert nav2.glo_freq_num == {"R05": 1} and nav2.glo.toe_s[0] == nav3.glo.toe_s[0]
    sats = np.repeat(["G05", "R05"], 4)
    tows = np.tile([43300.0, 44118.0, 44500.5, 45000.0], 2)
    st2 = satellite_states(nav2, sats, week_tow_to_gps_s(2051, tows))
    st3 = satellite_states(nav3, sats, week_tow_to_gps_s(2051, tows))
    assert st2.valid.all()
    np.testing.assert_array_equal(st2.pos_ecef_m, st3.pos_ecef_m)
    np.testing.assert_array_equal(st2.clock_s, st3.clock_s)
    ok, ref = _rtklib_states(pyrtklib, [n, g], sats, 2051, tows)  # RTKLIB's own RINEX 2 reader
    _compare(st2, ok, ref)


def test_v2_nav_truncated_record_names_its_line(tmp_path):
    lines = _gps_v2_file()[:-2]
    p = _write(tmp_path, lines, "t.19n")
    with pytest.raises(InputError, match="truncated G record starting at line 6") as ei:
        read_nav([p])
    assert "\n" not in str(ei.value)


@pytest.mark.parametrize("sec", ["  nan", "  inf"])
def test_v2_nav_record_with_a_non_number_second_names_its_line(tmp_path, sec):
    # found by tests/reliability/test_corpus_rinex_v2_properties.py: float() reads 'nan' and 'inf'
    lines = _gps_v2_file()
    lines[5] = lines[5][:17] + sec + lines[5][22:]
    p = _write(tmp_path, lines, "t.19n")
    with pytest.raises(InputError, match="garbled RINEX 2 navigation record start") as ei:
        read_nav([p])
    assert ei.value.line == 6


# ----------------------------------------------------------------- the shared TST drive as RINEX 2.11


def write_tst_gps_as_v211(obs3_path, obs3, path):
    """The GPS rows of the RINEX 3 file as RINEX 2.11: C1 L1 D1 S1 P2 L2 (two data lines a satellite,
    P2/L2 blank), epoch calendars copied from the RINEX 3 epoch lines, an event record after epoch 10."""
    src = obs3_path.read_text().splitlines()
    types = ["C1", "L1", "D1", "S1", "P2", "L2"]
    out = obs_header_v211(types, first=v3_epoch_calendar(src[obs3.epoch_line[0] - 1]))
    g = obs3.system == "G"
    for e in range(obs3.n_epochs):
        rows = np.flatnonzero(g & (obs3.epoch_idx == e))
        if rows.size == 0:
            continue
        if e == 10:
            out += [" " * 28 + "4  1", "event inside the drive".ljust(60) + "COMMENT"]
        out += epoch_lines_v211(v3_epoch_calendar(src[obs3.epoch_line[e] - 1]), [str(s) for s in obs3.sat[rows]], int(obs3.epoch_flag[e]))
        for r in rows:
            out += data_lines_v211([obs3.code_m[r], obs3.phase_cyc[r], obs3.doppler_hz[r], obs3.cn0_dbhz[r], None, None],
                                   [None, obs3.lli[r], None, None, None, None])
    path.write_text("\n".join(out) + "\n")
    return path


def test_tst_gps_rows_as_rinex211_give_the_same_wls(tst_dir, tmp_path):
    obs3_path = tst_dir / "COM3_190428_124409.obs"
    obs3 = read_obs(obs3_path)
    nav3 = read_nav([tst_dir / "hksc1180.19n", tst_dir / "hksc1180.19b"])
    p2 = write_tst_gps_as_v211(obs3_path, obs3, tmp_path / "COM31180.19o")
    n2 = tmp_path / "hksc1180.v2.19n"
    n2.write_text("\n".join(gps_nav_v211_from_v3((tst_dir / "hksc1180.19n").read_text().splitlines())) + "\n")
    obs2, nav2 = read_obs(p2), read_nav([n2])
    g3 = obs3.take(obs3.system == "G")
    assert len(obs2.sat) == len(g3.sat) > 10000
    np.testing.assert_array_equal(obs2.sat, g3.sat)
    for name in ("code_m", "phase_cyc", "doppler_hz", "cn0_dbhz", "lli"):
        np.testing.assert_array_equal(getattr(obs2, name), getattr(g3, name), err_msg=name)
    np.testing.assert_array_equal(nav2.iono_gps_alpha, nav3.iono_gps_alpha)
    params = MeasurementParams(systems=("G",))
    _, w3 = build_range_table(obs3, nav3, params)
    _, w2 = build_range_table(obs2, nav2, params)
    s3, s2 = w3.solution, w2.solution
    np.testing.assert_array_equal(s2.epoch_time_s, s3.epoch_time_s[np.isin(s3.epoch_time_s, s2.epoch_time_s)])
    keep = np.isin(s3.epoch_time_s, s2.epoch_time_s)
    np.testing.assert_array_equal(s2.solved, s3.solved[keep])
    assert s2.solved.sum() > 1000
    d = np.linalg.norm(s2.pos_ecef_m[s2.solved] - s3.pos_ecef_m[keep][s3.solved[keep]], axis=1)
    assert d.max() < 1e-3, d.max()


# Four records of the IGS broadcast file brdc1580.16g (RINEX 2.01, CDDIS, 2016-06-06), the
# GLONASS navigation file shipped with the smartLoc Berlin drives.
BRDC1580_16G = """\
     2.01           GLONASS NAV DATA                        RINEX VERSION / TYPE
CCRINEXG V1.4 UX    CDDIS               07-JUN-16 17:37     PGM / RUN BY / DATE
  2016     6     6    0.232830643654D-08                    CORR TO SYSTEM TIME
    17                                                      LEAP SECONDS
                                                            END OF HEADER
 1 16  6  6  0 15  0.0-0.142809003591D-03 0.000000000000D+00 0.300000000000D+02
   -0.655342626953D+04-0.518354415894D+00-0.931322574616D-09 0.000000000000D+00
    0.226091289062D+05 0.124916648865D+01-0.279396772385D-08 0.100000000000D+01
    0.985101660156D+04-0.321309471130D+01 0.000000000000D+00 0.000000000000D+00
 2 16  6  6  0 15  0.0 0.194282270968D-03 0.181898940355D-11 0.300000000000D+02
    0.569544824219D+04-0.138595867157D+01-0.931322574616D-09 0.000000000000D+00
    0.115003408203D+05 0.267567634582D+01-0.931322574616D-09-0.400000000000D+01
    0.220791704102D+05-0.104189395905D+01-0.279396772385D-08 0.000000000000D+00
 5 16  6  6  0 15  0.0-0.168634578586D-04-0.909494701773D-12 0.171000000000D+04
    0.598815380859D+04 0.570862770081D+00 0.186264514923D-08 0.000000000000D+00
   -0.224026816406D+05-0.134281444550D+01 0.279396772385D-08 0.100000000000D+01
   -0.106233188477D+05 0.315399265289D+01 0.000000000000D+00 0.000000000000D+00
 1 16  6  6  0 45  0.0-0.142809003591D-03 0.000000000000D+00 0.183000000000D+04
   -0.703917919922D+04-0.502405166626D-01-0.186264514923D-08 0.000000000000D+00
    0.242362656250D+05 0.529045104980D+00-0.279396772385D-08 0.100000000000D+01
    0.376163720703D+04-0.350899982452D+01 0.000000000000D+00 0.000000000000D+00
"""


def test_real_rinex_201_glonass_records_match_rtklib(tmp_path):
    p = tmp_path / "brdc1580.16g"
    p.write_text(BRDC1580_16G)
    nav = read_nav([p])
    assert nav.glo_freq_num == {"R01": 1, "R02": -4, "R05": 1} and nav.leap_seconds == 17
    # 2016-06-06 00:15 UTC = GPS week 1900, TOW 86400 + 900 + 17 (17 leap seconds in 2016)
    sats = np.repeat(["R01", "R02", "R05"], 4)
    tows = np.tile([86717.0, 87317.0, 88017.0, 89117.0], 3)
    st = satellite_states(nav, sats, week_tow_to_gps_s(1900, tows))
    assert st.valid.all()
    ok, ref = _rtklib_states(pyrtklib, [p], sats, 1900, tows)
    _compare(st, ok, ref)  # measured: 0.0 m positions, 0.0 s clocks, 3e-4 m/s velocities


# The first two epochs of the smartLoc drive Berlin_Potsdamer_Platz.obs (RINEX 2.11 GPS+GLONASS+SBAS,
# TU Chemnitz, CC BY-SA 4.0; as shipped in TUC-ProAut/GraphGNSSLib gnss_preprocessor/dataset/smartLoc).
SMARTLOC_211 = """\
     2.11           Observation data    M (MIXED)           RINEX VERSION / TYPE
smartLoc                                20180320 125714 UTC PGM / RUN BY / DATE
                                                            REC # / TYPE / VERS
        0.0000        0.0000        0.0000                  ANTENNA: DELTA H/E/N
     1     1                                                WAVELENGTH FACT L1/2
     4    C1    L1    S1    D1                              # / TYPES OF OBSERV
  2016     6     6    11    10   41.7000000     GPS         TIME OF FIRST OBS
                                                            END OF HEADER
 16  6  6 11 10 41.7000000  0 19G12R20R02G19G32R01R10R21R19G14R11G06
                                R09G24G17G02G25G29S20
  19834589.652 8 104231461.634 8        49.000 8       221.941 8
  19784632.158 6 105797330.978 6        40.000 6      2212.847 6
  22692892.068 4 121093619.764 4        28.000 4      1261.950 4
  22635887.812 7 118952410.665 7        43.000 7     -2784.130 7
  22234029.479 3 116840613.337 3        21.000 3       624.803 3
  22680883.199 6 121242340.240 6        38.000 6     -2367.627 6
  19093258.954 7 101777866.909 7        45.000 7       101.359 7
  22683692.244 6 121385062.028 6        37.000 6      4783.667 6
  20789511.963 8 111209916.631 8        50.000 8     -2227.765 8
  22649028.533 3 119021448.123 3        23.000 3      1602.471 3
  21029568.575 4 112375637.894 4        25.000 4      3391.158 4
  22844775.181 7 120050102.851 7        43.000 7      1125.537 7
  21642699.556 7 115408388.679 7        46.000 7     -2949.469 7
  21265194.742 8 111749318.204 8        50.000 8     -2225.085 8
  25078528.052 5 131788553.527 5        35.000 5     -3107.422 5
  23477401.607 6 123374560.068 6        38.000 6      2838.760 6
  21244172.565 4 111638879.776 4        29.000 4      2534.315 4
  23856408.051 7 125366274.393 7        46.000 7      4086.737 7
  39064556.539 6 205285625.594 6        41.000 6       297.699 6
 16  6  6 11 10 42.0000000  0 18G12R20R02G19G32R01R10R21R19G14G06R09
                                G24G17G02G25G29S20
  19834576.962 8 104231395.100 8        49.000 8       221.521 8
  19784507.900 7 105796666.174 7        45.000 7      2215.634 7
  22692827.515 5 121093275.462 5        32.000 5      1261.156 5
  22636048.982 7 118953245.723 7        46.000 7     -2783.094 7
  22234000.572 3 116840461.274 3        21.000 3       640.393 3
  22681022.805 5 121243086.301 5        30.000 5     -2364.489 5
  19093253.217 7 101777836.208 7        45.000 7       102.175 7
  22683425.513 6 121383628.237 6        38.000 6      4779.096 6
  20789637.041 8 111210584.678 8        48.000 8     -2227.045 8
  22648944.746 3 119021007.382 3        23.000 3      1602.471 3
  22844710.589 8 120049763.443 8        50.000 8      1126.057 8
  21642867.205 5 115409268.982 5        35.000 5     -2949.802 5
  21265322.059 6 111749985.651 6        41.000 6     -2221.428 6
  25078711.624 5 131789518.922 5        35.000 5     -3109.725 5
  23477239.699 6 123373726.840 6        36.000 6      2834.882 6
  21244025.102 3 111638104.929 3        21.000 3      2511.509 3
  23856174.755 7 125365048.486 7        46.000 7      4085.602 7
  39064539.712 6 205285536.588 6        40.000 6       297.143 6
"""


def test_real_smartloc_rinex_211_epochs(tmp_path):
    p = tmp_path / "Berlin_Potsdamer_Platz.obs"
    p.write_text(SMARTLOC_211)
    o = read_obs(p)
    t0 = calendar_to_gps_s(2016, 6, 6, 11, 10, 41.7)
    np.testing.assert_allclose(o.epoch_time_s - t0, [0.0, 0.3], atol=1e-6)  # float64 GPS seconds resolve 0.24 us
    e0 = o.epoch_idx == 0
    assert e0.sum() == 18 and "S20" not in set(o.sat)  # SBAS rows are not kept
    assert list(o.sat[e0][:3]) == ["G12", "R20", "R02"] and o.sat[e0][-1] == "G29"
    r20 = e0 & (o.sat == "R20")
    assert o.code_m[r20][0] == 19784632.158 and o.phase_cyc[r20][0] == 105797330.978
    assert o.cn0_dbhz[r20][0] == 40.0 and o.doppler_hz[r20][0] == 2212.847 and o.lli[r20][0] == 0
    assert set(o.code_type) == {"C1C"} and (o.epoch_idx == 1).sum() == 17
