"""A corpus of RINEX files of many vintages and quirks, written here from the format
specifications (RINEX 2.00-2.12, 3.00-3.05, 4.00 observations), run through
``fgnlos info --json``: every valid file is summarised with the right numbers, every
malformed one gives one line, and nothing crashes or hangs."""

from __future__ import annotations

import bz2
import gzip
import json
import signal

import hatanaka
import ncompress
import pytest

from fgnlos.cli import main
from fgnlos.gnss.gpstime import calendar_to_gps_s
from tests.gnss.rinex2_writer import data_lines_v211, epoch_lines_v211, obs_header_v211
from tests.gnss.test_rinex2 import _glonass_v2_file, _gps_v2_file
from tests.gnss.test_rinex4_nav import CNAV, HEAD4, ION
from tests.gnss.test_rinex_nav import BDS_C03, GAL_INAV, GLO_R05, GPS_G05, QZS_J01, SBAS_S27, header

T0 = calendar_to_gps_s(2019, 4, 28, 12, 44, 0.0)
KEYS = {"path", "kind", "version", "systems", "n_epochs", "n_satellites", "start_gps_s", "end_gps_s", "warnings"}


def _v2_obs(version="2.11", file_sys="M", sats=("G02", "G05", "R07"), types=("C1", "L1", "D1", "S1"), n=3, blank_between=False,
            time_system="GPS"):
    lines = obs_header_v211(list(types), file_sys=file_sys, time_system=time_system)
    lines[0] = f"{version:>9}" + lines[0][9:]
    for e in range(n):
        if blank_between and e:
            lines.append("")
        lines += epoch_lines_v211((2019, 4, 28, 12, 44, float(e)), list(sats))
        for k, s in enumerate(sats):
            vals = {"C1": 2.1e7 + 1e3 * k + e, "P1": 2.1e7 + 1e3 * k + e + 0.5, "L1": 1.1e8, "D1": -300.0, "S1": 42.0}
            lines += data_lines_v211([vals.get(t) for t in types])
    return "\n".join(lines) + "\n"


def _v3_obs(version="3.03", systems=("G", "C"), sats=("G02", "C11"), n=3, time_system="GPS", file_sys="M", blank_between=False,
            shifted_end=False, extra=""):
    codes = {"G": "C1C L1C D1C S1C", "C": "C2I L2I D2I S2I" if version != "3.01" else "C1I L1I D1I S1I",
             "R": "C1C L1C D1C S1C", "E": "C1X L1X D1X S1X", "J": "C1C L1C D1C S1C"}
    h = [f"{version:>9}           OBSERVATION DATA    {file_sys:<20}RINEX VERSION / TYPE"]
    h += [f"{s}    4 {codes[s]:<53}SYS / # / OBS TYPES" for s in systems]
    h += [f"  2019     4    28    12    44    0.0000000     {time_system:<3}         TIME OF FIRST OBS", *([extra] if extra else [])]
    h.append("END OF HEADER" if shifted_end else f"{'':60}END OF HEADER")
    body = []
    for e in range(n):
        if blank_between and e:
            body.append("")
        body.append(f"> 2019 04 28 12 44 {float(e):10.7f}  0{len(sats):3d}")
        body += [f"{s}{2.1e7 + 1e3 * k + e:14.3f}  {1.1e8:14.3f}  {-300.0:14.3f}  {42.0:14.3f}  " for k, s in enumerate(sats)]
    return "\n".join(h + body) + "\n"


def _valid_corpus():
    """(file name, bytes, expected subset of the JSON summary)."""
    v211 = _v2_obs().encode()
    v303 = _v3_obs().encode()
    c = [
        ("v200.19o", _v2_obs("2.00", "G", ("G02", "G05", " 9"), ("C1", "P1", "L1", "L2", "P2", "D1")).encode(),
         dict(version=2.0, systems=["G"], n_epochs=3, n_satellites=3)),
        ("v210_blank_lines.19o", _v2_obs("2.10", blank_between=True, sats=("G02", "R07", "S20", "G05")).encode(),
         dict(version=2.1, systems=["G", "R"], n_epochs=3, n_satellites=3, start_gps_s=T0)),
        ("v211_continuations.19o", _v2_obs(sats=tuple(f"G{k:02d}" for k in range(1, 15)), types=("C1", "L1", "D1", "S1", "P1", "P2")).encode(),
         dict(version=2.11, n_epochs=3, n_satellites=14)),
        ("v211_glonass_time.19o", _v2_obs(file_sys="R", sats=("R01", "R07"), time_system="GLO").encode(),
         dict(systems=["R"], start_gps_s=T0 + 18.0)),
        ("v212.19o", _v2_obs("2.12", types=("C1", "L1", "S1")).encode(), dict(version=2.12, n_epochs=3)),
        ("v300.obs", _v3_obs("3.00", ("G",), ("G02", "G05")).encode(), dict(version=3.0, systems=["G"])),
        ("v301_bds_c1i.obs", _v3_obs("3.01").encode(), dict(version=3.01, systems=["G", "C"], n_satellites=2)),
        ("v302_glonass.obs", _v3_obs("3.02", ("R",), ("R05", "R07"), time_system="GLO", file_sys="R",
                                     extra=f"{'  2 R05  1 R07 -4':<60}GLONASS SLOT / FRQ #").encode(),
         dict(systems=["R"], start_gps_s=T0 + 18.0)),
        ("v303_blank_lines.obs", _v3_obs(blank_between=True).encode(), dict(n_epochs=3)),
        ("v303_shifted_end_label.obs", _v3_obs(shifted_end=True).encode(), dict(n_epochs=3)),
        ("v304_bdt.obs", _v3_obs("3.04", ("C",), ("C11", "C23"), time_system="BDT", file_sys="C").encode(),
         dict(systems=["C"], start_gps_s=T0 + 14.0)),
        ("v305_galileo.obs", _v3_obs("3.05", ("E",), ("E07", "E11"), time_system="GAL", file_sys="E").encode(),
         dict(version=3.05, systems=["E"], start_gps_s=T0)),
        ("v305_qzss.obs", _v3_obs("3.05", ("J", "G"), ("J01", "G02")).encode(), dict(systems=["G", "J"])),
        ("v400.obs", _v3_obs("4.00").encode(), dict(version=4.0)),
        ("v303_dos_eof.obs", _v3_obs().replace("\n", "\r\n").encode() + b"\x1a", dict(n_epochs=3)),
        ("v211_nul_padded.19o", _v2_obs().encode() + b"\x00" * 64, dict(n_epochs=3)),
        ("v303_odd_time_system.obs", _v3_obs(time_system="XYZ").encode(), dict(start_gps_s=T0)),
        ("v303.obs.gz", gzip.compress(v303), dict(version=3.03, compression=["gzip"])),
        ("v303.obs.Z", ncompress.compress(v303), dict(compression=["Z"])),
        ("v303.obs.bz2", bz2.compress(v303), dict(compression=["bz2"])),
        ("v303.crx", hatanaka.rnx2crx(v303), dict(compression=["hatanaka"], n_epochs=3)),
        ("v211.19d", hatanaka.rnx2crx(v211), dict(version=2.11, compression=["hatanaka"], n_epochs=3)),
        ("v211.19d.Z", ncompress.compress(hatanaka.rnx2crx(v211)), dict(compression=["Z", "hatanaka"])),
        # navigation
        ("brdc1180.19n", ("\n".join(_gps_v2_file()) + "\n").encode(), dict(kind="rinex_nav", version=2.11, systems=["G"], n_satellites=1)),
        ("brdc1180.19g", ("\n".join(_glonass_v2_file()) + "\n").encode(), dict(kind="rinex_nav", systems=["R"])),
        ("BRDC00WRD_R_20191180000_01D_MN.rnx", (header() + GPS_G05 + GLO_R05 + GAL_INAV + QZS_J01 + BDS_C03 + SBAS_S27).encode(),
         dict(kind="rinex_nav", version=3.04, systems=["G", "R", "E", "C", "J"], n_satellites=5)),
        ("qzss_only.rnx", (header(system="J: QZSS") + QZS_J01).encode(), dict(kind="rinex_nav", systems=["J"])),
        ("galileo_only.rnx.gz", gzip.compress((header(system="E: GALILEO") + GAL_INAV).encode()), dict(kind="rinex_nav", systems=["E"])),
        ("v400_mixed.rnx", (HEAD4 + ION + CNAV + "> EPH G05 LNAV\n" + GPS_G05 + "> EPH E11 INAV\n" + GAL_INAV).encode(),
         dict(kind="rinex_nav", version=4.0, systems=["G", "E"], n_satellites=2)),
        ("v305_glonass.rnx", (header("3.05") + GLO_R05.rstrip("\n") + "\n" + "    " + " 0.000000000000D+00" * 4 + "\n").encode(),
         dict(kind="rinex_nav", version=3.05, systems=["R"])),
    ]
    return c


def _malformed_corpus():
    v2 = _v2_obs()
    no_types = "\n".join(ln for ln in v2.splitlines() if "TYPES OF OBSERV" not in ln) + "\n"
    unknown = v2.replace("    S1", "    X9", 1)
    v3 = _v3_obs()
    short = v3.replace("> 2019 04 28 12 44  1.0000000  0  2", "> 2019 04 28 12 44  1.0000000  0  3")
    crx = bytearray(hatanaka.rnx2crx(_v3_obs(n=40).encode()))
    crx[1500:1700] = b"#" * 200
    return [
        ("no_types.19o", no_types.encode(), "no '# / TYPES OF OBSERV'"),
        ("unknown_type.19o", unknown.encode(), "unknown RINEX 2 observation type 'X9'"),
        ("truncated.obs.gz", gzip.compress(v3.encode())[:-25], "truncated gzip stream"),
        ("corrupt.crx", bytes(crx), "corrupt Hatanaka"),
        ("short_epoch.obs", short.encode(), "epoch declares 3 satellites but only 2 follow"),
        ("garbled_epoch.obs", v3.replace("> 2019 04 28 12 44  2.0", "> 2019 0x 28 12 44  2.0").encode(), "garbled epoch record"),
        ("meteo.19m", b"     2.11           METEOROLOGICAL DATA                     RINEX VERSION / TYPE\n", "type 'M'"),
        ("truncated_nav.19n", ("\n".join(_gps_v2_file()[:-3]) + "\n").encode(), "truncated G record"),
        ("empty.obs", b"", "unknown file kind"),
        ("binary.obs", bytes(range(256)) * 4, "unknown file kind"),
        ("short_sat_list.19o", v2.replace("  3G02G05R07", "  5G02G05R07", 1).encode(), "epoch declares 5 satellites but its record lists 3"),
        ("v5.obs", v3.replace("     3.03", "     5.00", 1).encode(), "version 5.0 not supported"),
    ]


class _Timeout(Exception):
    pass


def test_info_over_the_corpus(tmp_path, capsys):
    valid, bad = _valid_corpus(), _malformed_corpus()
    paths = []
    for name, data, _ in valid + bad:
        p = tmp_path / name
        p.write_bytes(data)
        paths.append(str(p))

    def _alarm(*_):
        raise _Timeout

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(60)  # nothing may hang: the corpus takes well under a second
    try:
        rc = main(["info", "--json", *paths])
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
    out, err = capsys.readouterr()
    assert rc == 2
    objs = [json.loads(ln) for ln in out.splitlines()]
    by_name = {o["path"].rsplit("/", 1)[-1]: o for o in objs}
    assert sorted(by_name) == sorted(n for n, _, _ in valid)
    for name, _, expect in valid:
        o = by_name[name]
        assert KEYS <= set(o), name
        assert o["kind"] == expect.get("kind", "rinex_obs"), name
        for k, v in expect.items():
            assert o[k] == (pytest.approx(v, rel=0, abs=1e-6) if isinstance(v, float) else v), (name, k, o[k])
    errs = err.strip().splitlines()
    assert len(errs) == len(bad)
    for (name, _, needle), line in zip(bad, errs):
        assert line.startswith(f"fgnlos: error: {tmp_path / name}") and needle in line, (name, line)
    assert any("unknown time system 'XYZ'" in w for w in by_name["v303_odd_time_system.obs"]["warnings"])


def test_info_text_summary_and_single_bad_file(tmp_path, capsys):
    p = tmp_path / "v211.19o"
    p.write_text(_v2_obs(sats=("G02", "G05", "R07")))
    assert main(["info", str(p)]) == 0
    out = capsys.readouterr().out
    assert "RINEX 2.11 observations" in out and "epochs   3 from 2019-04-28 12:44:00.000 GPST" in out
    assert "satellites 3: G02 G05 R07" in out and "GLONASS  signals C1C L1C D1C S1C" in out
    assert main(["info", str(tmp_path / "missing.obs")]) == 2
    assert capsys.readouterr().err.strip() == f"fgnlos: error: {tmp_path / 'missing.obs'}: no such file"
