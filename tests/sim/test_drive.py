"""A short simulated drive end to end: contract of the RangeTable, truth labels, exports, seeds."""

import json

import numpy as np
import pytest

from fgnlos.frames import enu_yaw_to_heading
from fgnlos.gnss.geometry import geometric_range
from fgnlos.sim import simulate_drive
from fgnlos.sim.propagation import KIND_DOUBLE, KIND_LOS, KIND_SINGLE

CFG = {"sim": {"preset": "canyon1", "seed": 4, "duration_s": 40, "lidar": {"azimuth_step_deg": 1.0}}}


@pytest.fixture(scope="module")
def drive():
    return simulate_drive(CFG)


def test_pseudorange_model_and_labels(drive):
    t, lab = drive.ranges, drive.labels
    rng_m, _ = geometric_range(t.sat_pos_ecef_m, drive.pos_ecef_m[t.epoch_idx])
    clk = np.where(t.system == "C", drive.clock_m["C"][t.epoch_idx], drive.clock_m["G"][t.epoch_idx])
    resid = t.pseudorange_m - rng_m - clk - lab.delay_m - lab.multipath_m - lab.noise_m - lab.atmosphere_m
    assert np.abs(resid).max() < 1e-6
    assert np.array_equal(t.truth.nlos, lab.kind != KIND_LOS)
    assert np.array_equal(t.truth.delay_m, lab.delay_m)
    assert np.all(lab.delay_m[lab.kind != KIND_LOS] > 0) and np.all(lab.delay_m[lab.kind == KIND_LOS] == 0)
    assert np.all(np.isnan(t.ref_pos_ecef_m))
    assert np.all(t.elev_rad >= np.deg2rad(5.0) - 1e-9)
    assert np.array_equal(t.usable, t.elev_rad >= np.deg2rad(20.0))
    assert np.all(np.char.str_len(t.sat) == 3) and set(np.unique(t.system)) <= {"G", "C"}
    assert (lab.kind == KIND_SINGLE).sum() > 20 and (lab.kind == KIND_LOS).sum() > 20
    # NLOS C/N0 is lower by the path loss: the LOS/NLOS medians differ by more than 5 dB
    assert np.median(t.cn0_dbhz[lab.kind == KIND_LOS]) - np.median(t.cn0_dbhz[lab.kind != KIND_LOS]) > 5.0


def test_single_bounce_delay_is_the_papers_model_at_the_true_facade(drive):
    """delay = 2 d cos(el) cos(daz) with d and the facade normal from the city (far field, <1 cm)."""
    t, lab = drive.ranges, drive.labels
    faces = {}
    rows = np.flatnonzero(lab.kind == KIND_SINGLE)[:200]
    for i in rows:
        k = t.epoch_idx[i]
        if k not in faces:
            f = drive.city.faces_at(float(t.epoch_time_s[k]))
            faces[k] = {fid: j for j, fid in enumerate(f.face_id)}, f
        idx, f = faces[k]
        j = idx[lab.reflector_id[i]]
        r = drive.pos_enu_m[k]
        d = np.dot(r[:2] - f.p0_m[j], f.normal[j])
        az_n = np.arctan2(f.normal[j][0], f.normal[j][1])
        model = 2 * d * np.cos(t.elev_rad[i]) * np.cos(t.azim_rad[i] - az_n)
        assert lab.delay_m[i] == pytest.approx(model, abs=0.01)


def test_trajectory_heading_and_stops(drive):
    enu = drive.pos_enu_m
    step = np.diff(enu[:, :2], axis=0)
    moving = np.linalg.norm(step, axis=1) > 1.0
    track = enu_yaw_to_heading(np.arctan2(step[:, 1], step[:, 0]))
    mid = np.angle(np.exp(1j * drive.heading_rad[:-1]) + np.exp(1j * drive.heading_rad[1:]))
    err = np.angle(np.exp(1j * (track - mid)))
    assert np.abs(err[moving]).max() < np.deg2rad(2.0)
    assert np.allclose(drive.heading_rad[:5], np.deg2rad(10.0), atol=1e-9)  # canyon1 street heading
    assert np.all(np.abs(np.diff(drive.truth.height_m)) < 1e-3)


def test_same_seed_same_outputs_and_other_seed_differs(drive):
    again = simulate_drive(CFG)
    assert np.array_equal(again.ranges.pseudorange_m, drive.ranges.pseudorange_m)
    assert np.array_equal(again.ranges.sat, drive.ranges.sat)
    assert np.array_equal(again.labels.reflector_id, drive.labels.reflector_id)
    assert np.array_equal(again.lidar_scan(3), drive.lidar_scan(3))
    other = simulate_drive({"sim": dict(CFG["sim"], seed=5)})
    assert not np.array_equal(other.city.hi_m[:5], drive.city.hi_m[:5])


def test_lidar_frames_and_lever_arm(drive):
    scans = list(drive.lidar_scans())
    assert len(scans) == drive.n_epochs == 40
    assert all(s.dtype == np.float32 and s.shape[1] == 3 for s in scans)
    assert np.array_equal(scans[3], drive.lidar_scan(3))
    # ground is at street level: antenna 1.8 m + lever arm 0.3 m below the sensor
    z = scans[0][:, 2]
    assert np.median(z[z < -1.5]) == pytest.approx(-2.1, abs=0.01)
    assert drive.body_T_lidar[2, 3] == 0.3


def test_truth_facades(drive):
    fac = drive.truth_facades(0)
    assert fac.n >= 4
    # normal points from the facade toward the antenna and the plane is normal_distance away
    assert np.all(np.einsum("ij,ij->i", -fac.e_enu_m, fac.normal_enu) > 0)
    assert np.allclose(-np.einsum("ij,ij->i", fac.f_enu_m, fac.normal_enu), fac.normal_distance_m, atol=1e-3)
    # canyon walls (normal across the street) sit at 11 m -/+ the lane offset: left 9.125 m, right 12.875 m
    across = np.abs(fac.normal_enu[:, :2] @ drive.city.u_c) > 0.999
    c_lane = drive.trajectory.path.c_lane
    d = fac.normal_distance_m[across]
    assert d.min() == pytest.approx(11.0 - c_lane, abs=0.01)
    assert np.any(np.abs(d - (11.0 + c_lane)) < 0.01)
    # street-level facades start 1.8 m below the antenna, set-back towers on their podium (>= 10 m)
    assert np.all((np.abs(fac.bottom_z_m + 1.8) < 0.01) | (fac.bottom_z_m > 8.0))
    assert np.sum(np.abs(fac.bottom_z_m + 1.8) < 0.01) >= 4
    assert not fac.truncated.any()


def test_exports(drive, tmp_path):
    paths = drive.write(tmp_path)
    csv = (tmp_path / "building_heights.csv").read_text().splitlines()
    assert csv[0] == "lat,lon,height_m"
    rows = np.array([[float(x) for x in ln.split(",")] for ln in csv[1:]])
    assert len(rows) == len(drive.city.buildings)
    assert np.all((rows[:, 0] > 22.0) & (rows[:, 0] < 22.6) & (rows[:, 1] > 114.0) & (rows[:, 1] < 114.4))
    assert rows[:, 2].max() <= 120.0 + 1e-6
    gj = json.loads((tmp_path / "building_footprints.geojson").read_text())
    assert len(gj["features"]) == len(rows)
    assert all("height_m" in f["properties"] for f in gj["features"])
    assert "seed: 4" in (tmp_path / "sim_params.yaml").read_text()
    assert set(paths) == {"params", "heights_csv", "footprints_geojson"}


def test_height_noise_is_applied_only_to_exports():
    d = simulate_drive({"sim": {"duration_s": 3, "noise": {"building_height_m": 8.0}}})
    ids, _, _, h = d.height_list
    true_h = d.city.hi_m[ids, 2]  # roof height above the street
    diff = h - true_h
    assert 5.0 < diff.std() < 11.0 and abs(diff.mean()) < 3.0


def test_height_list_gives_roof_heights_above_the_street(drive):
    """A tower set back on a podium is listed with its roof height above the street (the
    height a facade's top edge has), not with its own storeys above the podium."""
    city = drive.city
    ids, _, _, h = city.height_list()
    on_podium = city.lo_m[ids, 2] > 1.0
    assert on_podium.any(), "the preset city has towers on podiums"
    np.testing.assert_allclose(h, city.hi_m[ids, 2])
    assert np.all(h[on_podium] > city.hi_m[ids, 2][on_podium] - city.lo_m[ids, 2][on_podium] + 1.0)
