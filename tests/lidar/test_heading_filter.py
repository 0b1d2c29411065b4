"""LiDAR-aided heading (fgnlos.lidar.heading_filter): the facade rotation and the smoother."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fgnlos.lidar.heading_filter import apply_heading_filter, rotate_facades, smooth_heading
from fgnlos.lidar.perception import PerceptionParams, detect_facades
from fgnlos.lidar.transform import SensorPose
from fgnlos.lidar.types import Facades


def _pose(heading_deg: float) -> SensorPose:
    T = np.eye(4)
    T[:3, 3] = [0.8, -0.3, 1.9]  # LiDAR ahead of, right of and above the body point
    c, s = np.cos(np.radians(4.0)), np.sin(np.radians(4.0))
    T[:2, :2] = [[c, -s], [s, c]]  # mounted 4 deg off the body x axis
    return SensorPose(np.radians(heading_deg), pitch_rad=np.radians(1.5), roll_rad=np.radians(-0.7), body_T_lidar=T,
                      body_p_antenna_m=np.array([-0.5, 0.4, 2.1]))


@pytest.mark.parametrize("d_deg", [2.5, -7.0])
def test_rotated_facades_equal_detection_with_the_other_heading(canyon, d_deg):
    """Turning the facades detected at heading h by d is detecting them at h + d (no height list:
    every corner, normal, distance and alpha from the scan alone), with a lever arm, an extrinsic
    and pitch/roll, so a turn about the sensor instead of the antenna would not match."""
    p = PerceptionParams()
    a, _, _ = detect_facades(canyon, p, pose=_pose(33.0))
    b, _, _ = detect_facades(canyon, p, pose=_pose(33.0 + d_deg))
    assert a.n >= 2
    r = rotate_facades(a, np.radians(d_deg))
    for name in ("e_enu_m", "f_enu_m", "normal_enu", "bottom_z_m", "normal_distance_m", "alpha_m", "end_sigma_m",
                 "top_sigma_m"):
        np.testing.assert_allclose(getattr(r, name), getattr(b, name), atol=1e-9, err_msg=name)
    # and the corners really moved (by up to r * d: metres at 20-30 m)
    assert np.max(np.linalg.norm(r.e_enu_m - a.e_enu_m, axis=1)) > 0.5


# --------------------------------------------------------------------------- smoother on simulated frames

WALLS = [  # world ENU top edges (x0, y0, x1, y1) of a street going east, turning north at x=200
    *[(x, 9.0, x + 25.0, 9.0) for x in range(-40, 190, 28)],
    *[(x, -9.0, x + 22.0, -9.0) for x in range(-30, 190, 25)],
    *[(191.0, y, 191.0, y + 25.0) for y in range(-60, -10, 27)],  # cross street seen at the corner
    *[(209.0, y, 209.0, y + 24.0) for y in range(10, 900, 27)],
    *[(191.0, y, 191.0, y + 26.0) for y in range(12, 900, 29)],
]


def _trajectory(n: int):
    """1 Hz positions and true headings [rad, cw from north]: east at 8 m/s, a 90 deg left turn, north."""
    pos, hd = [], []
    x, y, h = 0.0, 0.0, np.pi / 2
    for k in range(n):
        pos.append((x, y))
        hd.append(h)
        if x < 200.0:
            x += 8.0
        elif h > 1e-9:
            h = max(h - np.radians(18.0), 0.0)  # turning left over 5 s
            x, y = x + 4.0 * np.sin(h), y + 4.0 * np.cos(h)
        else:
            y += 8.0
    return np.array(pos), np.array(hd)


def _frames(pos, true_h, ins_h, rng, wall_noise_deg=0.05, max_range_m=60.0, p_miss=0.3):
    """Per epoch: the walls within range (each missed with p_miss) as a scan detected with the INS heading
    would place them: body = R(true)^T (world - antenna), ENU = R(ins) body, plus a small angle error."""
    frames = []
    for k in range(len(pos)):
        rows = []
        for x0, y0, x1, y1 in WALLS:
            a, b = np.array([x0, y0]) - pos[k], np.array([x1, y1]) - pos[k]
            if min(np.linalg.norm(a), np.linalg.norm(b)) > max_range_m or rng.random() < p_miss:
                continue
            turn = (true_h[k] - ins_h[k]) + np.radians(wall_noise_deg) * rng.standard_normal()  # ENU yaw error
            c, s = np.cos(turn), np.sin(turn)
            R = np.array([[c, -s], [s, c]])
            a, b = R @ a, R @ b
            u = (b - a) / np.linalg.norm(b - a)
            nrm = np.array([-u[1], u[0]])
            if nrm @ a > 0:
                nrm = -nrm  # toward the antenna
            rows.append((a, b, nrm))
        if not rows:
            frames.append(None)
            continue
        e = np.array([np.r_[r[0], 20.0] for r in rows])
        f = np.array([np.r_[r[1], 20.0] for r in rows])
        nr = np.array([np.r_[r[2], 0.0] for r in rows])
        d = np.abs((e[:, :2] * nr[:, :2]).sum(1))
        frames.append(Facades(e, f, np.full(len(rows), -2.0), nr, d, np.linalg.norm(e, axis=1), np.zeros(len(rows), bool)))
    return frames


def _wrap(a):
    return np.mod(np.asarray(a) + np.pi, 2 * np.pi) - np.pi


def test_smoother_removes_white_yaw_noise_on_simulated_frames():
    """2 deg white INS yaw noise over 100 epochs with a 90 deg turn, a cross street and walls that
    come and go. The scans tie all epochs together, so what is left is one common offset, the mean
    of the INS errors (the walls cannot tell a constant yaw error from a turned world; its std is
    sigma / sqrt(100), 0.2 deg), and around it only the walls' 0.05 deg angle noise. The INS noise is
    estimated from the links (not given)."""
    rng = np.random.default_rng(5)
    pos, true_h = _trajectory(100)
    ins_h = np.mod(true_h + np.radians(2.0) * rng.standard_normal(len(true_h)), 2 * np.pi)
    frames = _frames(pos, true_h, ins_h, rng)
    res = smooth_heading(ins_h, frames)
    assert res.applied
    e_ins = np.degrees(_wrap(ins_h - true_h))
    e_f = np.degrees(_wrap(res.heading_rad - true_h))
    rms_ins = float(np.sqrt(np.mean(e_ins**2)))
    # measured (seed 5): the error's spread about its mean 0.019 deg against the INS's rms 1.83 deg (a factor ~100)
    assert np.std(e_f) < 0.03 * rms_ins, (rms_ins, np.std(e_f))
    # the offset is the INS errors' mean (the least squares keeps the mean heading)
    assert abs(np.mean(e_f) - np.mean(e_ins)) < 0.01
    assert np.sqrt(np.mean(e_f**2)) < 3.0 / np.sqrt(len(e_f)) * rms_ins
    assert abs(res.ins_sigma_deg - 2.0) < 0.5, res.ins_sigma_deg
    # the frames turned to the smoothed heading: every wall of the drive runs east or north, so each
    # normal's angle is back to a multiple of 90 deg, within the common offset and 5 sigma of the walls' noise
    out, _ = apply_heading_filter(ins_h, frames)

    def worst_deg(frs):
        ang = np.degrees(np.concatenate([np.arctan2(f.normal_enu[:, 1], f.normal_enu[:, 0]) for f in frs if f is not None]))
        return float(np.max(np.abs(np.mod(ang + 45.0, 90.0) - 45.0)))

    assert worst_deg(frames) > 3.0
    assert worst_deg(out) < abs(np.mean(e_ins)) + 0.25, worst_deg(out)


def test_exact_ins_passes_through_unchanged():
    """No yaw noise: the links' residuals say the INS is exact, and the heading and frames are returned as given."""
    rng = np.random.default_rng(6)
    pos, true_h = _trajectory(100)
    frames = _frames(pos, true_h, true_h, rng)
    out, res = apply_heading_filter(true_h, frames)
    assert not res.applied and res.ins_sigma_deg < 0.1
    np.testing.assert_array_equal(res.heading_rad, true_h)
    assert all(a is b for a, b in zip(out, frames))


def test_course_over_ground_removes_the_common_offset():
    """The offset the scans leave (the mean INS error) is averaged down by a course over ground with
    0.3 deg white noise at 8 m/s on the straight stretches (in the turn it is not used: there a
    course 5 deg off the heading changes nothing)."""
    rng = np.random.default_rng(5)
    pos, true_h = _trajectory(100)
    ins_h = np.mod(true_h + np.radians(4.0) * rng.standard_normal(len(true_h)), 2 * np.pi)
    frames = _frames(pos, true_h, ins_h, rng)
    course = true_h + np.radians(0.3) * rng.standard_normal(len(true_h))
    turning = np.r_[False, np.abs(np.diff(true_h)) > 1e-9] | np.r_[np.abs(np.diff(true_h)) > 1e-9, False]
    course[turning] += np.radians(5.0)  # lever arm / slip in the turn: must be left out
    speed = np.full(len(true_h), 8.0)
    lone = smooth_heading(ins_h, frames)
    both = smooth_heading(ins_h, frames, None, course, speed)
    off_lone = abs(np.mean(np.degrees(_wrap(lone.heading_rad - true_h))))
    off_both = abs(np.mean(np.degrees(_wrap(both.heading_rad - true_h))))
    # measured (seed 5): 0.90 deg -> 0.03 deg (the course's 0.3 deg / sqrt(92 straight epochs))
    assert off_lone > 0.5
    assert off_both < 0.1, (off_lone, off_both)
    assert both.n_course >= 80 and abs(both.course_sigma_deg - 0.3) < 0.1
    assert np.std(np.degrees(_wrap(both.heading_rad - true_h))) < 0.1


def test_heading_filter_key_is_checked_on_simulated_and_recorded_drives():
    from fgnlos.drives.rinex import recorded_lidar_settings
    from fgnlos.drives.sim import perception_settings
    from fgnlos.errors import ConfigError

    assert perception_settings({}).heading_filter == "lidar+doppler"
    assert perception_settings({"heading_filter": False}).heading_filter == "off"  # YAML's bare `off`
    with pytest.raises(ConfigError, match="lidar.heading_filter"):
        perception_settings({"heading_filter": "kalman"})

    def recorded(**lidar):
        return recorded_lidar_settings({"lidar": {"height_list": "heights.csv", **lidar}, "data": {}})

    assert recorded().heading_filter == "lidar+doppler"  # the simulated drive's default
    assert recorded(heading_filter="rotate").heading_filter == "rotate"
    assert recorded(heading_filter=False).heading_filter == "off"
    with pytest.raises(ConfigError, match="lidar.heading_filter"):
        recorded(heading_filter="kalman")


def _drifting_ins(seed: int, start_deg: float, end_deg: float, white_deg: float):
    """(rng, positions, true heading, INS yaw, frames, course, speed) of the 100 s trajectory with an INS
    yaw error drifting linearly from start_deg to end_deg plus white_deg white noise, and a Doppler
    course with 0.3 deg white noise at 8 m/s."""
    rng = np.random.default_rng(seed)
    pos, true_h = _trajectory(100)
    slow = np.radians(start_deg + (end_deg - start_deg) * np.arange(len(true_h)) / len(true_h))
    ins_h = np.mod(true_h + slow + np.radians(white_deg) * rng.standard_normal(len(true_h)), 2 * np.pi)
    frames = _frames(pos, true_h, ins_h, rng)
    course = true_h + np.radians(0.3) * rng.standard_normal(len(true_h))
    return rng, pos, true_h, ins_h, frames, course, np.full(len(true_h), 8.0)


def test_course_over_ground_corrects_a_drifting_ins_yaw():
    """An IMU-like yaw error (an offset of 1 deg drifting to 4 deg over 100 s, 0.01 deg white) changes by
    hundredths of a degree between frames, so the links show no INS noise and the scans alone pass it
    through; the Doppler course (0.3 deg white on the straights) shows its level and the drift is
    removed. An exact INS with the same course stays untouched (HeadingFilterParams.drift_z)."""
    rng, pos, true_h, ins_h, frames, course, speed = _drifting_ins(7, 1.0, 4.0, 0.01)
    lone = smooth_heading(ins_h, frames)
    assert not lone.applied and lone.ins_sigma_deg < 0.1
    both = smooth_heading(ins_h, frames, None, course, speed)
    err = np.degrees(_wrap(both.heading_rad - true_h))
    # measured (seed 7): rms 2.63 deg before; after, mean +0.041 deg and std 0.017 deg (92 course terms)
    assert both.applied and both.n_course >= 80
    assert abs(np.mean(err)) < 0.1 and np.std(err) < 0.1, (np.mean(err), np.std(err))
    exact_frames = _frames(pos, true_h, true_h, rng)
    exact = smooth_heading(true_h, exact_frames, None, course, speed)
    assert not exact.applied
    np.testing.assert_array_equal(exact.heading_rad, true_h)


def test_course_sets_the_level_of_a_noisy_drifting_ins_yaw():
    """An IMU yaw with both parts: 0.5 deg white noise (the links see it, the main rule applies) and a
    slow error of 2 deg drifting to 3 deg. The white prior alone holds on to the slow error's level
    against the course; the drift check frees that level, and the course sets it."""
    _, _, true_h, ins_h, frames, course, speed = _drifting_ins(8, 2.0, 3.0, 0.5)
    res = smooth_heading(ins_h, frames, None, course, speed)
    err = np.degrees(_wrap(res.heading_rad - true_h))
    # measured (seed 8): mean -0.013 deg, std 0.037 deg (without the drift check: mean +0.77 deg)
    assert res.applied and abs(np.mean(err)) < 0.1 and np.std(err) < 0.1, (np.mean(err), np.std(err))


def test_doppler_course_against_the_real_tst_drive(tst_dir):
    """The course terms on real multipath (UrbanNav TST, Hong Kong): the Doppler course at the previous
    WLS fixes against the ground truth's track course. Its noise is what the terms estimate for
    themselves, an exact heading is left alone (no false drift correction), and a 5 deg offset is found.

    Measured (this test's numbers): 103 course terms; (course - truth) robust std 6.26 deg against the
    terms' own median sigma 6.74 deg (the simulator's Doppler course: 0.25 deg); weighted mean
    +0.89 deg, standard error 0.64 deg, so z = 1.39 < drift_z 4."""
    from fgnlos.config import load_config
    from fgnlos.drives.odometry import doppler_course
    from fgnlos.drives.rinex import load_rinex_drive, previous_fixes
    from fgnlos.io.recording import heading_from_track
    from fgnlos.lidar.heading_filter import HeadingFilterParams, HeadingFilterResult, _course_terms, _drift_correction

    from tests.conftest import require_shared

    require_shared("urbannav-hk-tst-20190428")
    root = Path(__file__).resolve().parents[2]
    cfg = load_config(str(root / "configs" / "urbannav_tst_20190428.yaml"), ["methods=wls"])
    _, _, table, wls, truth = load_rinex_drive(cfg)
    course, speed = doppler_course(table, previous_fixes(wls, table))
    t = table.epoch_time_s
    track = heading_from_track(np.asarray(truth.time_s), np.asarray(truth.lat_deg), np.asarray(truth.lon_deg), "truth")
    inside = (t >= truth.time_s[0]) & (t <= truth.time_s[-1])
    h = np.full(len(t), np.nan)
    h[inside] = track.at(t[inside])
    p = HeadingFilterParams()
    ks, q, sig = _course_terms(course, speed, h, np.zeros(len(t)), p)
    rstd = np.degrees(1.4826 * np.median(np.abs(q - np.median(q))))
    assert 90 <= len(ks) <= 115, len(ks)
    assert 5.6 < rstd < 6.9 and 6.1 < np.degrees(np.median(sig)) < 7.4, (rstd, np.degrees(np.median(sig)))
    base = HeadingFilterResult(h.copy(), float("nan"), float("nan"), 0, False)
    assert _drift_correction(base, h, [], course, speed, p) is None
    off = np.mod(h + np.radians(5.0), 2 * np.pi)
    fixed = _drift_correction(base, off, [], course, speed, p)
    assert fixed is not None and fixed.applied
    err = np.degrees(_wrap(fixed.heading_rad - h))
    # measured: 5 deg -> +0.91 deg (the course's own mean offset +0.89 deg; no LiDAR links here)
    assert abs(np.nanmean(err)) < 1.0, np.nanmean(err)
