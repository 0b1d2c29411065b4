"""Local facade map (fgnlos.nlos.facade_map) and its switches in perceive_drive."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.errors import ConfigError
from fgnlos.lidar.types import Facades
from fgnlos.nlos.facade_map import (
    MAP_ID_OFFSET,
    FacadeMap,
    FacadeMapParams,
    dead_reckon,
    noisy_odometer,
)


def wall(p0, p1, top_z, bottom_z=-1.8, antenna=(0.0, 0.0)):
    """One vertical facade p0 -> p1 (world xy) seen from ``antenna`` (world xy), antenna ENU."""
    a = np.asarray(antenna, float)
    e = np.r_[np.asarray(p0, float) - a, top_z]
    f = np.r_[np.asarray(p1, float) - a, top_z]
    d = (f - e)[:2] / np.linalg.norm((f - e)[:2])
    n = np.array([-d[1], d[0]])
    if n @ e[:2] > 0:
        n = -n  # toward the antenna
    centre = np.r_[0.5 * (e[:2] + f[:2]), 0.5 * (bottom_z + 4.0)]  # scanned box up to 4 m
    return Facades(e[None], f[None], np.array([bottom_z]), np.r_[n, 0.0][None], np.array([-(n @ e[:2])]),
                   np.array([np.linalg.norm(centre)]), np.zeros(1, bool))


def _concat_frames(*fs):
    from fgnlos.nlos.facade_map import _concat

    out = fs[0]
    for f in fs[1:]:
        out = _concat(out, f)
    return out


def test_dead_reckoned_facade_seen_10s_ago_is_in_place():
    # vehicle on a circular arc: 6 m/s, turning 3 deg/s clockwise (heading 0 -> 30 deg in 10 s)
    t = np.arange(11.0)
    v = np.full(11, 6.0)
    heading = np.radians(3.0 * t)
    r = 6.0 / np.radians(3.0)  # turn radius [m]
    # truth: centre of the turn at (r, 0) east; heading clockwise from north
    truth = np.c_[r - r * np.cos(heading), r * np.sin(heading)]
    pos = dead_reckon(t, v, heading)
    np.testing.assert_allclose(pos, truth, atol=0.05)  # chord direction = mean heading on an arc
    p0, p1 = np.array([30.0, 5.0]), np.array([30.0, 45.0])  # wall due east of the start, 40 m long
    m = FacadeMap(FacadeMapParams(horizon_s=20.0))
    first = m.update(0.0, pos[0], wall(p0, p1, 25.0, antenna=truth[0]))
    assert first.n == 1 and m.n == 1
    for k in range(1, 11):  # nothing seen since (occluded)
        out = m.update(float(t[k]), pos[k], Facades.empty())
    assert out.n == 1 and out.ids[0] == MAP_ID_OFFSET
    expect = wall(p0, p1, 25.0, antenna=truth[10])
    assert np.abs(out.e_enu_m - expect.e_enu_m).max() < 0.5
    assert np.abs(out.f_enu_m - expect.f_enu_m).max() < 0.5
    # derived quantities are recomputed at the current antenna, not copied from 10 s ago
    assert out.normal_distance_m[0] == pytest.approx(expect.normal_distance_m[0], abs=0.5)
    assert out.alpha_m[0] == pytest.approx(expect.alpha_m[0], abs=0.5)
    assert out.normal_distance_m[0] == pytest.approx(30.0 - truth[10, 0], abs=0.5)
    np.testing.assert_allclose(out.normal_enu, expect.normal_enu, atol=1e-9)


def test_facade_forgotten_after_horizon():
    m = FacadeMap(FacadeMapParams(horizon_s=5.0))
    m.update(0.0, [0.0, 0.0], wall([9, 5], [9, 35], 25.0))
    assert m.update(5.0, [0.0, 6.0], Facades.empty()).n == 1
    assert m.update(6.0, [0.0, 12.0], Facades.empty()).n == 0 and m.n == 0


def test_duplicates_merge_and_neighbours_stay_separate():
    m = FacadeMap(FacadeMapParams(horizon_s=20.0))
    m.update(0.0, [0.0, 0.0], wall([9.0, 5.0], [9.0, 25.0], 24.0))
    # the same plane 0.2 m off and 1 deg rotated, seen 6 m further north, reaching further
    ang = np.radians(1.0)
    q1 = np.array([9.2, 10.0])
    q2 = q1 + 25.0 * np.array([np.sin(ang), np.cos(ang)])
    out = m.update(1.0, [0.0, 6.0], wall(q1, q2, 26.0, antenna=[0.0, 6.0]))
    assert m.n == 1 and m.n_obs[0] == 2
    assert out.n == 1 and out.ids[0] == 0  # only the frame's own facade: the remembered one is the same
    # union of extents, mean of plane offset and tops
    assert m.e_xy[0, 1] == pytest.approx(5.0, abs=0.3)
    assert m.f_xy[0, 1] == pytest.approx(35.0, abs=0.3)
    assert np.abs(m.e_xy[0, 0] - 9.1) < 0.35 and np.abs(m.f_xy[0, 0] - 9.1 - 0.5 * 25 * np.sin(ang)) < 0.35
    assert m.e_z[0] == pytest.approx(25.0) and m.f_z[0] == pytest.approx(25.0)
    # a coplanar neighbouring building (touching, not overlapping) keeps its own facade and height
    nb = wall([9.0, 35.5], [9.0, 60.0], 40.0, antenna=[0.0, 6.0])
    out = m.update(2.0, [0.0, 6.0], nb)
    assert m.n == 2 and out.n == 2
    assert sorted(out.e_enu_m[:, 2]) == pytest.approx([25.0, 40.0])
    # a facade on the other side of the street facing the other way is not merged either
    m.update(3.0, [0.0, 6.0], wall([-9.0, 5.0], [-9.0, 25.0], 24.0, antenna=[0.0, 6.0]))
    assert m.n == 3


def test_frame_facades_come_first_and_unchanged():
    m = FacadeMap()
    m.update(0.0, [0.0, 0.0], wall([9, 5], [9, 25], 20.0))
    frame = _concat_frames(wall([-9, 30], [-9, 50], 30.0, antenna=[0, 6]), wall([-12, 60], [-12, 80], 30.0, antenna=[0, 6]))
    out = m.update(1.0, [0.0, 6.0], frame)
    assert out.n == 3
    np.testing.assert_array_equal(out.e_enu_m[:2], frame.e_enu_m)
    np.testing.assert_array_equal(out.alpha_m[:2], frame.alpha_m)
    assert out.e_enu_m[2, 1] == pytest.approx(5.0 - 6.0)


def test_noisy_odometer_scale_and_white_noise():
    v = np.full(20000, 10.0)
    a = noisy_odometer(v, seed=3)
    assert np.std(a) == pytest.approx(0.05, rel=0.05)
    assert 0 < abs(np.mean(a) / 10.0 - 1.0) < 0.04  # one constant scale error, N(0, 1%)
    np.testing.assert_array_equal(a, noisy_odometer(v, seed=3))
    assert not np.array_equal(a, noisy_odometer(v, seed=4))


@pytest.mark.parametrize("lidar, key", [
    ({"prior": "gnss"}, "lidar.prior"),
    ({"map_s": -1}, "lidar.map_s"),
    ({"map_s": "soon"}, "lidar.map_s"),
    ({"map_s": 10, "map": {"merge_dist": 1}}, "lidar.map.merge_dist"),
    ({"map_s": 10, "map": {"merge_angle_deg": -2}}, "lidar.map.merge_angle_deg"),
    ({"map_s": 10, "map": {"horizon_s": 3}}, "lidar.map.horizon_s"),
    ({"mapping": 1}, "lidar.mapping"),
])
def test_bad_switches_name_the_key(lidar, key):
    from fgnlos.drives.sim import perceive_drive

    with pytest.raises(ConfigError) as err:
        perceive_drive(None, None, {"lidar": lidar}, progress=False)
    assert err.value.key == key


def _frame_only_facades(sim, wls):
    """Algorithms 1-2 on each epoch's own scan, heights looked up at the epoch's WLS fix: no map."""
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.lidar.heights import PointHeightList
    from fgnlos.lidar.perception import PerceptionParams, detect_facades
    from fgnlos.lidar.transform import SensorPose

    _, lat, lon, h = sim.height_list
    heights = PointHeightList(np.asarray(lat), np.asarray(lon), np.asarray(h))
    np.testing.assert_array_equal(sim.lidar_times_s, sim.epoch_time_s)  # one scan per epoch, same time
    assert wls.solved.all()
    out = []
    for k in range(sim.n_epochs):
        la, lo, hh = ecef_to_geodetic_rad(wls.pos_ecef_m[k])
        pose = SensorPose(heading_rad=float(sim.heading_meas_rad[k]), body_T_lidar=sim.body_T_lidar)
        fac, _, _ = detect_facades(sim.lidar_scan(k), PerceptionParams(), pose=pose, height_list=heights,
                                   receiver_llh=(float(np.degrees(la)), float(np.degrees(lo)), float(hh)))
        out.append(fac)
    return out


def test_map_off_leaves_results_unchanged():
    """Map off: detection sees exactly each scan's own facades, and wls_nc is the
    paper's correction on those. Map on (lidar.map_s=10) adds remembered facades and changes
    wls_nc, so the comparison can tell the two apart."""
    from pathlib import Path

    from fgnlos.config import load_config
    from fgnlos.gnss.wls import WlsParams, solve_wls
    from fgnlos.nlos import NlosParams, apply_nlos
    from fgnlos.pipeline import run_config

    cfg_path = Path(__file__).resolve().parents[2] / "configs" / "sim_canyon1.yaml"
    runs = {}
    for name, extra in (("off", ["lidar.map_s=0", "lidar.prior=wls"]), ("on", ["lidar.map_s=10", "lidar.prior=wls"])):
        # 6 s: over the first 4 the parked bus (a temporary blocker of its frame) flags the same
        # satellite the remembered facades do, so the map changes no fix there
        cfg = load_config(cfg_path, ["sim.duration_s=6", *extra])
        cfg["methods"] = ["wls", "wls_nc"]
        runs[name] = run_config(cfg, None, progress=False)
    off, on = runs["off"], runs["on"]
    sim, wls = off.extras["drive"].source, off.solutions[0]
    ref = _frame_only_facades(sim, wls)
    for fo, fr in zip(off.extras["facades"], ref):
        assert fo.n == fr.n
        np.testing.assert_array_equal(fo.e_enu_m, fr.e_enu_m)
        np.testing.assert_array_equal(fo.f_enu_m, fr.f_enu_m)
        np.testing.assert_array_equal(fo.alpha_m, fr.alpha_m)
    corrected = apply_nlos(off.table, ref, "paper", NlosParams(), mode="skyplot").table
    nc = solve_wls(corrected, WlsParams(max_gdop=float(cfg["gnss"]["max_gdop"])), method="wls_nc",
                   x0_ecef_m=sim.origin_ecef_m)
    np.testing.assert_array_equal(off.solutions[1].pos_ecef_m, nc.pos_ecef_m)
    # map on: each epoch's own facades first, with their own plane distance and top (the map
    # only widens their extent, lidar.map.extend_seen), remembered ones after them
    n_on = np.array([f.n for f in on.extras["facades"]])
    n_ref = np.array([f.n for f in ref])
    assert np.all(n_on >= n_ref) and np.any(n_on > n_ref)
    for fm, fr in zip(on.extras["facades"], ref):
        np.testing.assert_array_equal(fm.alpha_m[: fr.n], fr.alpha_m)
        np.testing.assert_array_equal(fm.e_enu_m[: fr.n, 2], fr.e_enu_m[:, 2])
        own_len = np.linalg.norm(fr.f_enu_m[:, :2] - fr.e_enu_m[:, :2], axis=1)
        map_len = np.linalg.norm(fm.f_enu_m[: fr.n, :2] - fm.e_enu_m[: fr.n, :2], axis=1)
        assert np.all(map_len >= own_len - 1e-9)
    np.testing.assert_array_equal(on.solutions[0].pos_ecef_m, wls.pos_ecef_m)  # wls uses no facades
    assert not np.array_equal(on.solutions[1].pos_ecef_m, off.solutions[1].pos_ecef_m)
