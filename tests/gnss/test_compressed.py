"""Compressed RINEX (gzip, .Z, bz2, zip, Hatanaka, Hatanaka+gzip) read transparently:
the shared TST drive gives the same observations and the same WLS from every form."""

from __future__ import annotations

import bz2
import gzip
import io
import zipfile

import hatanaka
import ncompress
import numpy as np
import pytest

from fgnlos.errors import InputError
from fgnlos.gnss.compressed import compression_layers
from fgnlos.gnss.measurements import MeasurementParams, build_range_table
from fgnlos.gnss.rinex_nav import read_nav
from fgnlos.gnss.rinex_obs import read_obs

_ROWS = ("epoch_idx", "sat", "code_m", "phase_cyc", "doppler_hz", "cn0_dbhz", "lli", "code_type")


def _zip(data: bytes) -> bytes:
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w", zipfile.ZIP_DEFLATED) as zf:
        zf.writestr("COM31180.19o", data)
    return buf.getvalue()


FORMS = {
    "obs.gz": gzip.compress,
    "obs.Z": ncompress.compress,
    "obs.bz2": bz2.compress,
    "obs.zip": _zip,
    "19d": hatanaka.rnx2crx,  # Compact RINEX, archive name .YYd
    "crx.gz": lambda b: hatanaka.compress(b, compression="gz"),  # .crx.gz as the IGS archives ship it
}


@pytest.fixture(scope="module")
def tst_plain(request):
    from tests.conftest import require_shared
    from fgnlos.datasets import TST_2019

    d = require_shared(TST_2019)
    obs_p = d / "COM3_190428_124409.obs"
    nav_p = [d / "hksc1180.19n", d / "hksc1180.19b"]
    obs, nav = read_obs(obs_p), read_nav(nav_p)
    _, wls = build_range_table(obs, nav, MeasurementParams())
    return obs_p, nav_p, obs, nav, wls


@pytest.mark.parametrize("suffix", list(FORMS))
def test_tst_drive_identical_from_every_compressed_form(tst_plain, tmp_path, suffix):
    obs_p, nav_p, obs, nav, wls = tst_plain
    p = tmp_path / f"COM31180.{suffix}"
    p.write_bytes(FORMS[suffix](obs_p.read_bytes()))
    o = read_obs(p)
    expected_layers = {"obs.gz": ["gzip"], "obs.Z": ["Z"], "obs.bz2": ["bz2"], "obs.zip": ["zip"], "19d": ["hatanaka"],
                       "crx.gz": ["gzip", "hatanaka"]}[suffix]
    assert o.header["compression"] == expected_layers
    for name in _ROWS:
        np.testing.assert_array_equal(getattr(o, name), getattr(obs, name), err_msg=name)
    np.testing.assert_array_equal(o.epoch_time_s, obs.epoch_time_s)
    _, w = build_range_table(o, nav, MeasurementParams())
    np.testing.assert_array_equal(w.solution.pos_ecef_m, wls.solution.pos_ecef_m)


def test_compressed_navigation_files(tst_plain, tmp_path):
    _, nav_p, _, nav, _ = tst_plain
    gz = tmp_path / "hksc1180.19n.gz"
    gz.write_bytes(gzip.compress(nav_p[0].read_bytes()))
    z = tmp_path / "hksc1180.19b.Z"
    z.write_bytes(ncompress.compress(nav_p[1].read_bytes()))
    n2 = read_nav([gz, z])
    for tab in ("gps", "bds"):
        a, b = getattr(n2, tab), getattr(nav, tab)
        np.testing.assert_array_equal(a.toe_s, b.toe_s)
        np.testing.assert_array_equal(a.sqrt_a, b.sqrt_a)
    np.testing.assert_array_equal(n2.iono_gps_alpha, nav.iono_gps_alpha)


def _small_obs() -> bytes:
    from tests.reliability.helpers import OBS_HEADER, obs_epoch

    return (OBS_HEADER + "".join(obs_epoch(13.997 + k) for k in range(40))).encode()


def test_detection_is_by_content_not_name(tmp_path):
    p = tmp_path / "plain_name.obs"  # gzip content under a plain name
    p.write_bytes(gzip.compress(_small_obs()))
    assert read_obs(p).n_epochs == 40
    assert compression_layers(_small_obs()) is None


@pytest.mark.parametrize("make, needle", [
    (lambda b: gzip.compress(b)[:-40], "truncated gzip stream"),
    (lambda b: bz2.compress(b)[:-30], "truncated bz2 stream"),
    (lambda b: ncompress.compress(b)[:-1] + b"\xff\xff\xff\xff", "corrupt Z stream"),
    (lambda b: (lambda c: c[:2000] + b"#" * 300 + c[2300:])(hatanaka.rnx2crx(b)), "corrupt Hatanaka (Compact RINEX) stream"),
    (lambda b: b"PK\x03\x04" + b"\x00" * 60, "corrupt zip stream"),
])
def test_corrupt_streams_are_one_line(tmp_path, make, needle):
    p = tmp_path / "bad.obs"
    p.write_bytes(make(_small_obs()))
    with pytest.raises(InputError) as ei:
        read_obs(p)
    msg = str(ei.value)
    assert msg.startswith(f"{p}: ") and needle in msg and "\n" not in msg, msg
    with pytest.raises(InputError, match=needle.split()[1] if needle.startswith("corrupt") else needle):
        read_nav([p])
