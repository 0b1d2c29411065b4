"""The height list's buildings as obstacles of the reflection legs (``NlosParams.list_column_radius_m``)."""

from dataclasses import replace
from pathlib import Path

import numpy as np
import pymap3d
import pytest
from nlos_scenes import deg, range_table, walls

from fgnlos.errors import ConfigError
from fgnlos.frames import az_el_to_enu
from fgnlos.lidar.heights import PointHeightList
from fgnlos.lidar.perception import list_columns
from fgnlos.nlos import NlosParams, apply_nlos, choose_reflector
from fgnlos.nlos.facade_map import FacadeMap, FacadeMapParams

EAST = ((12, -30), (12, 30), 40)  # d = 12, normal pointing west
U_SW = az_el_to_enu(deg(240), deg(40))  # reflects off the east wall at P = (12, -6.93, 11.6)


def _track_point(s_m, side_m=0.0, P=(12.0, -12.0 * np.tan(np.radians(30.0)))):
    """Horizontal point s_m along the reflected ray's track toward the satellite (azimuth 240 deg)
    from the specular point P (default: off the east wall), side_m to its right."""
    d = np.array([np.sin(np.radians(240.0)), np.cos(np.radians(240.0))])
    return np.asarray(P[:2], float) + s_m * d + side_m * np.array([d[1], -d[0]])


def _east_wall_with(*columns):
    fac = walls(EAST)
    fac.list_columns_enu_m = np.array([[*xy, top] for xy, top in columns], float).reshape(-1, 3)
    return fac


def test_the_ray_toward_the_satellite_must_clear_a_listed_roof():
    P = choose_reflector(U_SW[None], walls(EAST)).specular_enu_m[0]
    np.testing.assert_allclose(P, [12.0, -6.93, 11.6], atol=0.05)
    # 20 m along the track the ray has climbed to P_z + 20 tan(40 deg) = 28.4 m
    z_at_20 = P[2] + 20.0 * np.tan(np.radians(40.0))
    assert z_at_20 == pytest.approx(28.4, abs=0.1)
    valid = lambda *cols, r=10.0: bool(choose_reflector(U_SW[None], _east_wall_with(*cols), column_radius_m=r).valid[0])
    assert not valid((_track_point(20.0), 40.0))  # a 40 m roof on the track: blocked
    assert valid((_track_point(20.0), 25.0))  # a roof under the ray
    assert not valid((_track_point(20.0, 9.0), 40.0))  # 9 m off the track: within the 10 m column
    assert valid((_track_point(20.0, 11.0), 40.0))  # 11 m off: beside it
    assert valid((_track_point(20.0), 40.0), r=0.0)  # radius 0 turns the test off
    assert valid(((20.0, -6.9), 200.0))  # behind the wall: the reflecting building itself
    assert valid((_track_point(-20.0), 200.0))  # behind the point along the track (toward the antenna)


def test_a_blocked_reflection_falls_back_to_the_next_valid_wall():
    north = ((-50, 20), (50, 20), 60)  # reflects U_SW with a shorter path (15.32 m) than the east wall
    fac = walls(EAST, north)
    r = choose_reflector(U_SW[None], fac)
    assert r.reflector_idx[0] == 1
    P = r.specular_enu_m[0]  # (-34.6, 20, 33.6); its ray is at 50.4 m 20 m on, the east wall's 46.6 m off
    fac.list_columns_enu_m = np.array([[*_track_point(20.0, P=P), 80.0]])
    r = choose_reflector(U_SW[None], fac, column_radius_m=10.0)
    assert r.reflector_idx[0] == 0
    assert r.delay_m[0] == pytest.approx(2 * 12 * np.cos(deg(40)[0]) * np.cos(deg(30)[0]), abs=1e-9)


def test_apply_nlos_reads_the_radius_from_its_params():
    # one NLOS satellite behind a 20 m west wall (the direct ray meets it at 9.7 m), reflected by the
    # east wall (its ray clears the west wall at 32.9 m); a weak signal; a 60 m building listed 40 m
    # along that ray's track (where it is at 45.2 m)
    blocking = ((-10, -60), (-10, 60), 20)
    fac = walls(EAST, blocking)
    fac.list_columns_enu_m = np.array([[*_track_point(40.0), 60.0]])
    t = range_table([240.0], [40.0], [30.0], ["G01"], [0], 1)
    on = apply_nlos(t, [fac], "reflector", NlosParams(snr_threshold_dbhz=45.0))
    off = apply_nlos(t, [fac], "reflector", NlosParams(snr_threshold_dbhz=45.0, list_column_radius_m=0.0))
    assert off.table.nlos.flag[0] and on.table.nlos.flag[0]
    assert off.reflector_idx[0] == 0 and on.reflector_idx[0] == -1


def test_bad_radius_is_refused_naming_the_key():
    for bad in (-1.0, float("inf"), float("nan")):
        with pytest.raises(ConfigError, match="nlos.list_column_radius_m"):
            NlosParams(list_column_radius_m=bad)
    with pytest.raises(ConfigError, match="nlos.list_column_radius_m"):
        NlosParams.from_dict({"list_column_radius_m": "wide"})


def test_the_list_gives_its_buildings_in_the_antenna_frame():
    lat0, lon0 = 22.3, 114.17
    east = np.array([30.0, -50.0, 250.0, 400.0])
    north = np.array([10.0, 80.0, -20.0, 0.0])
    lat, lon, _ = pymap3d.enu2geodetic(east, north, 0.0, lat0, lon0, 0.0)
    hl = PointHeightList(lat, lon, [20.0, 55.0, 130.0, 90.0])
    cols = hl.columns_enu((lat0, lon0, 30.0), 300.0)
    assert len(cols) == 3  # the one 400 m away is beyond the range
    np.testing.assert_allclose(cols[:, :2], np.c_[east, north][:3], atol=1e-6)
    np.testing.assert_array_equal(cols[:, 2], [20.0, 55.0, 130.0])
    # perception stands them on the street its walls stand on (antenna 1.8 m up)
    fac = walls(EAST, ((-10, -60), (-10, 60), 80, -1.8), ((5, 50), (-5, 50), 30, -1.6))
    fac.bottom_z_m = np.array([-1.8, -1.8, -1.6])
    up = list_columns(hl, (lat0, lon0, 30.0), fac)
    np.testing.assert_allclose(up[:, 2], np.array([20.0, 55.0, 130.0]) - 1.8)


def test_the_facade_map_passes_the_frames_columns_on():
    def frame(*specs, cols):
        fac = walls(*specs)
        fac.end_sigma_m, fac.top_sigma_m = np.full((fac.n, 2), 0.5), np.full(fac.n, 1.0)
        fac.list_columns_enu_m = np.array(cols, float)
        return fac

    fm = FacadeMap(FacadeMapParams())
    fm.update(0.0, np.zeros(2), frame(EAST, cols=[[1.0, 2.0, 30.0]]))
    second = frame(((-10, -30), (-10, 30), 40), cols=[[5.0, 6.0, 70.0]])
    out = fm.update(1.0, np.array([0.0, 1.0]), second)
    assert out.n == 2  # this frame's wall and the remembered east wall: a new container
    np.testing.assert_array_equal(out.list_columns_enu_m, [[5.0, 6.0, 70.0]])


def test_on_a_simulated_drive_the_columns_move_only_rows_that_are_no_single_bounce():
    """canyon2 seed 1 (not a tuning seed), 30 s, LiDAR only: the rows whose reflector the
    listed buildings refuse are, by the simulator's truth, double bounces and diffracted rows,
    and their corrections come closer to the true delay."""
    from fgnlos.config import load_config
    from fgnlos.drives.sim import load_sim
    from fgnlos.run import nlos_settings

    cfg = load_config(Path(__file__).resolve().parents[2] / "configs" / "sim_canyon2.yaml",
                      ["sim.seed=1", "sim.duration_s=30"])
    drive = load_sim(cfg, {"facades"}, progress=False)
    fac = drive.facades(drive, False)
    assert all(f is None or f.n == 0 or f.list_columns_enu_m is not None for f in fac)
    p, mode, _ = nlos_settings(cfg, "sim")
    assert p.list_column_radius_m == 10.0
    off = apply_nlos(drive.table, fac, "reflector", replace(p, list_column_radius_m=0.0), mode=mode)
    on = apply_nlos(drive.table, fac, "reflector", p, mode=mode)
    true_delay = np.nan_to_num(drive.nlos_truth.delay_m)
    kind = drive.nlos_truth.kind
    moved = off.corrected & (off.reflector_idx >= 0) & (on.reflector_idx != off.reflector_idx)
    assert 15 <= moved.sum() <= 25  # measured 20 (of 52 single-reflector rows)
    assert np.sum(kind[moved] == 1) == 0  # measured 0 single bounces: 15 double, 5 diffracted
    err_off = np.abs(off.table.nlos.delay_m - true_delay)[moved].mean()
    err_on = np.abs(on.table.nlos.delay_m - true_delay)[moved].mean()
    assert err_off == pytest.approx(12.66, abs=0.01)
    assert err_on <= 0.77 * err_off  # measured 8.85 m: 0.70
