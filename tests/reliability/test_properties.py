"""Property-based tests (hypothesis): reader round trips and random mutations
(-> FgnlosError or valid data, nothing else), and coordinate/skyplot round trips
including azimuth wrap-around, the poles and the date line."""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pymap3d
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from fgnlos.errors import FgnlosError
from fgnlos.frames import az_el_to_enu, enu_to_az_el, enu_yaw_to_heading, heading_to_enu_yaw
from fgnlos.gnss.geometry import ecef_to_enu, elevation_azimuth, enu_to_ecef
from fgnlos.gnss.rinex_nav import read_nav
from fgnlos.gnss.rinex_obs import read_obs
from fgnlos.lidar.pcd import read_pcd, write_pcd
from tests.conftest import require_shared

from .helpers import OBS_HEADER, check_cloud, check_nav, check_obs, obs_epoch

FAST = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
TMP = Path(tempfile.mkdtemp(prefix="fgnlos_prop_"))

VALID_OBS = (OBS_HEADER + obs_epoch(33.997) + obs_epoch(34.997, flag=1)
             + obs_epoch(35.997, sats=("G02", "G05", "G07", "C11", "C12")))


def mutate(data: bytes, draw_ops) -> bytes:
    b = bytearray(data)
    for kind, pos, payload in draw_ops:
        i = pos % (len(b) + 1)
        if kind == 0:
            b[i:i + 1] = payload
        elif kind == 1:
            del b[i:i + len(payload) * 7]
        elif kind == 2:
            b[i:i] = payload
        else:
            b = b[:i]
    return bytes(b)


OPS = st.lists(st.tuples(st.integers(0, 3), st.integers(0, 10**6),
                         st.sampled_from([b" ", b"0", b"9", b"-", b".", b"D", b"E+99", b"\n", b">", b"G", b"X", b"*",
                                          b"nan", b"1e999", b"\x00", b"\xff", b"999999999"])),
               min_size=1, max_size=6)


def accepts_or_one_line_error(reader, data: bytes, check, name):
    p = TMP / name
    p.write_bytes(data)
    try:
        res = reader(p)
    except FgnlosError as err:
        assert "\n" not in str(err) and str(p) in str(err)
        return None
    check(res)
    return res


# ------------------------------------------------------------------ RINEX observations

SATS = st.lists(st.sampled_from(["G02", "G05", "G07", "G13", "G30", "C01", "C11", "C14", "C30"]), min_size=1, max_size=9, unique=True)


@FAST
@given(st.lists(st.tuples(SATS, st.floats(1.9e7, 4.0e7), st.integers(0, 1)), min_size=1, max_size=6))
def test_obs_round_trip(epochs):
    text = OBS_HEADER + "".join(obs_epoch(30.997 + k, sats=tuple(s), flag=f, code0=c) for k, (s, c, f) in enumerate(epochs))
    o = accepts_or_one_line_error(read_obs, text.encode(), check_obs, "rt.obs")
    assert o is not None and o.n_epochs == len(epochs)
    assert list(o.epoch_flag) == [f for _, _, f in epochs]
    expect_sat = [s for ss, _, _ in epochs for s in ss]
    expect_code = [round(c + 1000.0 * k, 3) for ss, c, _ in epochs for k in range(len(ss))]
    assert list(o.sat) == expect_sat
    np.testing.assert_allclose(o.code_m, expect_code, atol=1e-3)


@FAST
@given(OPS)
def test_obs_mutations(ops):
    accepts_or_one_line_error(read_obs, mutate(VALID_OBS.encode(), ops), check_obs, "mut.obs")


@FAST
@given(OPS)
def test_nav_mutations(ops):
    src = require_shared("urbannav-hk-tst-20190428", "hksc1180.19b")
    data = src.read_bytes()[:6000]  # header + a few records
    accepts_or_one_line_error(read_nav, mutate(data, ops), check_nav, "mut.19b")


# ------------------------------------------------------------------ PCD

FINITE32 = st.floats(-1e4, 1e4, allow_nan=False, width=32)


@FAST
@given(st.lists(st.tuples(FINITE32, FINITE32, FINITE32, FINITE32), min_size=0, max_size=40),
       st.sampled_from(["ascii", "binary", "binary_compressed"]))
def test_pcd_round_trip(rows, kind):
    a = np.array(rows, dtype=np.float32).reshape(-1, 4)
    p = TMP / f"rt_{kind}.pcd"
    write_pcd(p, a[:, :3], intensity=a[:, 3], data=kind)
    pc = read_pcd(p)
    check_cloud(pc)
    # ascii is written with 7 significant digits; binary is exact
    tol = dict(rtol=1e-6, atol=1e-6) if kind == "ascii" else dict(rtol=0, atol=0)
    np.testing.assert_allclose(pc.xyz_m, a[:, :3].astype(float), **tol)
    np.testing.assert_allclose(pc.intensity, a[:, 3], **tol)


@FAST
@given(OPS, st.sampled_from(["ascii", "binary", "binary_compressed"]))
def test_pcd_mutations(ops, kind):
    p = TMP / f"src_{kind}.pcd"
    write_pcd(p, np.arange(30, dtype=float).reshape(10, 3), intensity=np.arange(10.0), data=kind)
    accepts_or_one_line_error(read_pcd, mutate(p.read_bytes(), ops), check_cloud, f"mut_{kind}.pcd")


# ------------------------------------------------------------------ frames and skyplot

ANGLE = st.floats(-20.0, 20.0, allow_nan=False)


@FAST
@given(ANGLE)
def test_heading_yaw_round_trip(h):
    yaw = heading_to_enu_yaw(h)
    assert -np.pi <= yaw < np.pi
    back = enu_yaw_to_heading(yaw)
    assert 0.0 <= back < 2 * np.pi
    d = np.mod(back - h + np.pi, 2 * np.pi) - np.pi
    assert abs(d) < 1e-9
    # a heading is clockwise from north: the body x axis in ENU is (sin h, cos h)
    np.testing.assert_allclose([np.cos(yaw), np.sin(yaw)], [np.sin(h), np.cos(h)], atol=1e-9)


@FAST
@given(st.floats(-10.0, 10.0), st.floats(-np.pi / 2 + 1e-6, np.pi / 2 - 1e-6), st.floats(1e-3, 1e8))
def test_az_el_enu_round_trip_and_wrap(az, el, r):
    v = az_el_to_enu(az, el) * r
    az2, el2 = enu_to_az_el(v)
    assert 0.0 <= az2 < 2 * np.pi
    assert abs(el2 - el) < 1e-9
    if np.cos(el) > 1e-6:  # azimuth is undefined at the zenith
        assert abs(np.mod(az2 - az + np.pi, 2 * np.pi) - np.pi) < 1e-6


def test_azimuth_wrap_at_north():
    az, _ = enu_to_az_el(np.array([[-1e-12, 1.0, 0.0], [0.0, 1.0, 0.0], [1e-12, 1.0, 0.0], [-1.0, 0.0, 0.0]]))
    assert np.all((az >= 0) & (az < 2 * np.pi))
    np.testing.assert_allclose(az[1:3], [0.0, 1e-12], atol=1e-15)
    assert az[0] > 2 * np.pi - 1e-9 and az[3] == 1.5 * np.pi


LAT = st.one_of(st.sampled_from([90.0, -90.0, 89.9999, -89.9999, 0.0]), st.floats(-90.0, 90.0))
LON = st.one_of(st.sampled_from([180.0, -180.0, 179.9999, -179.9999, 0.0]), st.floats(-180.0, 180.0))


@FAST
@given(LAT, LON, st.floats(-500.0, 9000.0), st.lists(st.floats(-5e4, 5e4), min_size=3, max_size=3))
def test_enu_ecef_round_trip_poles_and_date_line(lat, lon, h, enu):
    origin = np.array(pymap3d.geodetic2ecef(lat, lon, h))
    enu = np.array(enu)
    p = enu_to_ecef(enu, origin)
    np.testing.assert_allclose(ecef_to_enu(p, origin), enu, atol=1e-6)
    # the rotation is orthonormal: distances are kept
    assert abs(np.linalg.norm(p - origin) - np.linalg.norm(enu)) < 1e-6
    # and agrees with pymap3d's own conversion (away from the exact pole, where longitude is arbitrary)
    if abs(lat) < 89.999:
        ref = pymap3d.ecef2enu(*p, lat, lon, h)
        np.testing.assert_allclose(ref, enu, atol=1e-5)


@FAST
@given(LAT, LON, st.floats(0.0, 2 * np.pi), st.floats(-np.pi / 2 + 1e-3, np.pi / 2 - 1e-3))
def test_skyplot_of_a_placed_satellite(lat, lon, az, el):
    rx = np.array(pymap3d.geodetic2ecef(lat, lon, 10.0))
    sat = enu_to_ecef(az_el_to_enu(az, el) * 2.0e7, rx)
    el2, az2 = elevation_azimuth(sat[None], rx[None])
    assert abs(float(el2[0]) - el) < 1e-7
    if abs(lat) < 89.999 and np.cos(el) > 1e-3:
        assert abs(np.mod(float(az2[0]) - az + np.pi, 2 * np.pi) - np.pi) < 1e-6
