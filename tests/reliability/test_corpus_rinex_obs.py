"""Malformed RINEX observation files, generated from valid text: each gives a
one-line InputError naming file and line, or a well-defined ObsData."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.gpstime import gps_s_to_week_tow
from fgnlos.gnss.rinex_obs import read_obs
from tests.conftest import require_shared

from .helpers import OBS_HEADER, check_obs, obs_epoch, outcome

VALID = OBS_HEADER + obs_epoch(33.997) + obs_epoch(34.997) + obs_epoch(35.997, sats=("G02", "G05", "G07", "C11"))


def write(tmp_path, text, name="t.obs"):
    p = tmp_path / name
    p.write_bytes(text.encode("latin-1") if isinstance(text, str) else text)
    return p


def test_truncated_at_every_line_and_mid_line(tmp_path):
    """Every prefix at a line end and in the middle of each line: 2 x 19 cases."""
    lines = VALID.splitlines(True)
    n_err = n_ok = 0
    for k in range(len(lines) + 1):
        for extra in ("", lines[k][: len(lines[k]) // 2] if k < len(lines) else ""):
            p = write(tmp_path, "".join(lines[:k]) + extra)
            res = outcome(read_obs, p)
            if isinstance(res, InputError):
                n_err += 1
                continue
            n_ok += 1
            check_obs(res)
            # only complete epochs are kept: never more epochs than complete records in the prefix
            complete = sum(1 for j, l in enumerate(lines[:k]) if l.startswith(">") and j + int(l[32:35]) < k)
            assert res.n_epochs <= complete + 1
    # header cuts are errors (no END OF HEADER); body cuts keep the complete epochs
    assert n_err >= 5 and n_ok >= 12


def test_real_file_truncated_at_every_line(tmp_path):
    src = require_shared("urbannav-hk-tst-20190428", "COM3_190428_124409.obs")
    lines = src.read_text().splitlines(True)
    end = next(i for i, l in enumerate(lines) if "END OF HEADER" in l) + 1
    epochs = [i for i in range(end, len(lines)) if lines[i].startswith(">")][:4]
    cut_lines = lines[: epochs[3]]
    counts = []
    for k in range(len(cut_lines) + 1):
        res = outcome(read_obs, write(tmp_path, "".join(cut_lines[:k])))
        if k < end:
            assert isinstance(res, InputError) and ("END OF HEADER" in str(res) or "RINEX" in str(res) or "empty" in str(res))
        else:
            check_obs(res)
            counts.append(res.n_epochs)
    assert counts[0] == 0 and counts[-1] == 3 and np.all(np.diff(counts) >= 0)


@pytest.mark.parametrize("first, needle", [
    ("     1.00           OBSERVATION DATA    M (MIXED)           RINEX VERSION / TYPE", "version 1.0 not supported"),
    ("     5.00           OBSERVATION DATA    M: Mixed            RINEX VERSION / TYPE", "version 5.0 not supported"),
    ("     x.yz           OBSERVATION DATA    M: Mixed            RINEX VERSION / TYPE", "unreadable RINEX version"),
    ("     3.03           N: GNSS NAV DATA    M: Mixed            RINEX VERSION / TYPE", "is not 'O'"),
    ("     3.03           OBSERVATION DATA    M: Mixed", "not a RINEX file"),
    ("", "not a RINEX file"),
])
def test_wrong_version_line(tmp_path, first, needle):
    p = write(tmp_path, first + "\n" + VALID.split("\n", 1)[1])
    with pytest.raises(InputError, match=needle) as ei:
        read_obs(p)
    assert f"{p}:1:" in str(ei.value)


@pytest.mark.parametrize("field, outcome_kind", [
    ("  2.16007122D+07", "error"),   # Fortran D exponent is not RINEX obs F14.3
    ("**************  ", "error"),   # Fortran overflow marker
    ("  21600712.0x2  ", "error"),
    ("                ", "dropped"),  # blank pseudorange: no row
    ("        1.0E+999", "dropped"),  # overflow to inf: not a pseudorange
    ("             nan", "dropped"),
    ("    -21600712.02", "dropped"),  # negative range
    ("     0.000      ", "dropped"),
])
def test_garbled_pseudorange(tmp_path, field, outcome_kind):
    lines = VALID.splitlines(True)
    k = next(i for i, l in enumerate(lines) if l.startswith("G05"))
    lines[k] = lines[k][:3] + field.strip().rjust(14) + lines[k][17:]
    p = write(tmp_path, "".join(lines))
    if outcome_kind == "error":
        with pytest.raises(InputError, match="garbled C1C value") as ei:
            read_obs(p)
        assert f"{p}:{k + 1}:" in str(ei.value)
    else:
        o = read_obs(p)
        check_obs(o)
        assert o.n_epochs == 3 and len(o.sat) == 9 and list(o.sat[:2]) == ["G02", "C11"]


def test_garbled_phase_and_blank_cn0(tmp_path):
    lines = VALID.splitlines(True)
    k = next(i for i, l in enumerate(lines) if l.startswith("C11"))
    lines[k] = lines[k][:51] + " " * 16 + "\n"  # C/N0 blank
    o = read_obs(write(tmp_path, "".join(lines)))
    assert np.isnan(o.cn0_dbhz[2]) and o.cn0_dbhz[0] == 40.0
    lines[k] = lines[k][:19] + "1.1D+08".rjust(14) + lines[k][33:]
    with pytest.raises(InputError, match="garbled L2I value"):
        read_obs(write(tmp_path, "".join(lines)))


def test_unknown_systems_and_codes(tmp_path):
    header = OBS_HEADER.replace(
        "                                                            END OF HEADER",
        "X    2 C1C S1C                                              SYS / # / OBS TYPES\n"
        "E    2 C7Q S7Q                                              SYS / # / OBS TYPES\n"
        "                                                            END OF HEADER")
    ep = obs_epoch(33.997, sats=("G02", "X01", "S20", "E07", "C11", "I05"))
    o = read_obs(write(tmp_path, header + ep))
    check_obs(o)
    assert list(o.sat) == ["G02", "C11"]  # X/S/I rows skipped; E has no supported code
    assert any("system E has no supported pseudorange type" in w for w in o.warnings)


def test_epochs_out_of_order_and_duplicated(tmp_path):
    text = OBS_HEADER + obs_epoch(35.997) + obs_epoch(33.997) + obs_epoch(34.997) + obs_epoch(34.997, code0=21600000.0)
    p = write(tmp_path, text)
    o = read_obs(p)
    check_obs(o)
    _, tow = gps_s_to_week_tow(o.epoch_time_s)
    np.testing.assert_allclose(tow, [45873.997, 45874.997, 45875.997], atol=1e-6)  # sorted, one per time
    assert list(o.epoch_line) == [10, 14, 6]
    # the duplicate keeps its first record (code0 21600712.022, not 21600000.0)
    assert o.code_m[o.epoch_idx == 1][0] == pytest.approx(21600712.022)
    assert np.all(o.epoch_idx == np.repeat([0, 1, 2], 3))
    joined = " ".join(o.warnings)
    assert f"{p}:10: 1 epoch record(s) go back in time" in joined and f"{p}:18: 1 repeated epoch" in joined


def test_power_failure_lli_and_event_flags(tmp_path):
    event = "> 2019 04 28 12 44 34.5000000  4  2\n  a comment                                                 COMMENT\n  another                                                   COMMENT\n"
    cycle_slip = "> 2019 04 28 12 44 35.0000000  6  1\nG02  21600712.022\n"
    text = OBS_HEADER + obs_epoch(33.997) + event + obs_epoch(34.997, flag=1) + cycle_slip + obs_epoch(35.997)
    o = read_obs(write(tmp_path, text))
    check_obs(o)
    assert list(o.epoch_flag) == [0, 1, 0] and o.n_epochs == 3
    assert np.all(o.lli == 3)
    bad = OBS_HEADER + obs_epoch(33.997, flag=7)
    with pytest.raises(InputError, match="unknown epoch flag 7"):
        read_obs(write(tmp_path, bad))


@pytest.mark.parametrize("mutate, needle", [
    (lambda ep: ep.replace("  0  3", "  0 -1"), "negative satellite count"),   # a reader that trusts the count loops forever
    (lambda ep: ep.replace("  0  3", "  0 -9"), "negative satellite count"),
    (lambda ep: ep.replace("  0  3", "  0  x"), "garbled epoch record"),
    (lambda ep: ep.replace("2019 04 28", "2019 13 28"), "epoch date out of range"),
    (lambda ep: ep.replace("12 44 ", "25 44 "), "epoch date out of range"),
    (lambda ep: ep.replace("  0  3", "  0  5"), "declares 5 satellites but only 3 follow"),
    (lambda ep: ep.replace("G05", "\n").replace("\n\n", "\n\n"), "blank line where satellite"),
    (lambda ep: ep.replace("G05", "G-5"), "garbled satellite id"),
    (lambda ep: ep.replace("G05", "Gxx"), "garbled satellite id"),
    (lambda ep: ep.replace(">", "#", 1), "expected an epoch record"),
])
def test_garbled_epoch_records(tmp_path, mutate, needle):
    text = OBS_HEADER + mutate(obs_epoch(33.997)) + obs_epoch(34.997)
    p = write(tmp_path, text)
    with pytest.raises(InputError, match=needle) as ei:
        read_obs(p)
    assert str(ei.value).startswith(f"{p}:")


def test_header_garbage(tmp_path):
    bad_count = OBS_HEADER.replace("G    4 C1C", "G   x4 C1C")
    with pytest.raises(InputError, match="garbled 'SYS / # / OBS TYPES' count"):
        read_obs(write(tmp_path, bad_count + obs_epoch(33.997)))
    cont = OBS_HEADER.replace("G    4 C1C L1C D1C S1C", "     4 C1C L1C D1C S1C")
    with pytest.raises(InputError, match="continuation"):
        read_obs(write(tmp_path, cont + obs_epoch(33.997)))
    glo = OBS_HEADER.replace("  END OF HEADER", "  END OF HEADER").replace(
        "                                                            END OF HEADER",
        "  1 R0x  1                                                  GLONASS SLOT / FRQ #\n                                                            END OF HEADER")
    with pytest.raises(InputError, match="GLONASS SLOT"):
        read_obs(write(tmp_path, glo + obs_epoch(33.997)))
    assert isinstance(outcome(read_obs, write(tmp_path, b"\x00\xff\xfe binary junk\n" * 5)), InputError)
    with pytest.raises(InputError, match="cannot read|does not exist|No such"):
        read_obs(tmp_path / "missing.obs")
