import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.gpstime import gps_s_to_week_tow
from fgnlos.gnss.rinex_obs import read_obs

HEADER = """\
     3.03           OBSERVATION DATA    M: Mixed            RINEX VERSION / TYPE
 -2419215.8865  5385498.5603  2405403.6314                  APPROX POSITION XYZ
G    4 C1C L1C D1C S1C                                      SYS / # / OBS TYPES
C    4 C1I L1I D1I S1I                                      SYS / # / OBS TYPES
E    2 C1X S1X                                              SYS / # / OBS TYPES
                                                            END OF HEADER
"""
EPOCH1 = """\
> 2019  4 28 12 44 33.9970000  0  3
G 2  21600712.022   113512506.8763        445.146          27.000
C11  22238239.302                3      -1212.376          20.000
E07  23000000.500          40.250
"""
EPOCH2 = """\
> 2019  4 28 12 44 34.9970000  1  2
G 2  21600627.834                3        445.563          26.000
G 6  20672641.982   108635499.0362       -811.194
"""


def write(tmp_path, text, name="t.obs"):
    p = tmp_path / name
    p.write_text(text)
    return p


def test_values_times_and_bds_c1i_spelling(tmp_path):
    o = read_obs(write(tmp_path, HEADER + EPOCH1 + EPOCH2))
    assert o.n_epochs == 2
    week, tow = gps_s_to_week_tow(o.epoch_time_s)
    assert np.all(week == 2051)
    np.testing.assert_allclose(tow, [45873.997, 45874.997], atol=1e-6)
    assert list(o.sat) == ["G02", "C11", "E07", "G02", "G06"]
    np.testing.assert_allclose(o.code_m, [21600712.022, 22238239.302, 23000000.5, 21600627.834, 20672641.982])
    assert o.code_type[1] == "C1I" and o.code_type[2] == "C1X"
    assert np.isnan(o.phase_cyc[1]) and o.phase_cyc[0] == pytest.approx(113512506.876)
    assert o.lli[0] == 3 and o.lli[1] == 3 and o.lli[4] == 2
    assert o.cn0_dbhz[2] == pytest.approx(40.25)
    assert np.isnan(o.cn0_dbhz[4])  # line shorter than the obs types: missing, not zero
    assert list(o.epoch_flag) == [0, 1]
    np.testing.assert_allclose(o.approx_pos_ecef_m, [-2419215.8865, 5385498.5603, 2405403.6314])


def test_system_filter_and_event_records_skipped(tmp_path):
    event = "> 2019  4 28 12 44 34.5000000  4  1\n                    COMMENT TEXT                            COMMENT\n"
    o = read_obs(write(tmp_path, HEADER + EPOCH1 + event + EPOCH2), systems=("G",))
    assert o.n_epochs == 2 and set(o.sat) == {"G02", "G06"}


def test_truncated_inside_epoch_keeps_complete_epochs(tmp_path):
    text = HEADER + EPOCH1 + EPOCH2.splitlines(True)[0] + EPOCH2.splitlines(True)[1]
    o = read_obs(write(tmp_path, text))
    assert o.n_epochs == 1
    assert o.warnings and "ends inside this epoch" in o.warnings[0] and ":11:" in o.warnings[0]


@pytest.mark.parametrize(
    "text, line, fragment",
    [
        (HEADER + "> 2019  4 28 1X 44 33.9970000  0  1\n", 7, "garbled epoch record"),
        (HEADER + EPOCH1.replace("21600712.022", "2160O712.022"), 8, "garbled C1C value"),
        (HEADER + "G 2  21600712.022\n", 7, "expected an epoch record"),
        (HEADER.replace("END OF HEADER", "END OF HEADXX"), 6, "truncated header"),
        (HEADER.replace("G    4 C1C L1C D1C S1C", "G    5 C1C L1C D1C S1C"), 3, "declares 5 types but lists 4"),
        ("     1.00           OBSERVATION DATA    G                   RINEX VERSION / TYPE\n", 1, "not supported"),
        ("     3.03           N: GNSS NAV DATA    M                   RINEX VERSION / TYPE\n", 1, "is not 'O'"),
        ("hello\n", 1, "not a RINEX file"),
    ],
)
def test_bad_input_names_file_and_line(tmp_path, text, line, fragment):
    p = write(tmp_path, text)
    with pytest.raises(InputError) as ei:
        read_obs(p)
    msg = str(ei.value)
    assert msg.startswith(f"{p}:{line}:"), msg
    assert fragment in msg and "\n" not in msg


def test_missing_file(tmp_path):
    with pytest.raises(InputError, match="cannot read"):
        read_obs(tmp_path / "none.obs")


def test_real_urbannav_file(tst_dir):
    o = read_obs(tst_dir / "COM3_190428_124409.obs")
    assert o.n_epochs == 1760
    assert set(np.unique(o.system)) == {"G", "C"}
    # first epoch, first and last rows as printed in the file
    assert o.sat[0] == "G02" and o.code_m[0] == pytest.approx(21600712.022)
    assert o.cn0_dbhz[0] == 27.0 and o.doppler_hz[0] == pytest.approx(445.146)
    assert len(o.sat) == 26146
    assert np.all(np.diff(o.epoch_time_s) > 0)
