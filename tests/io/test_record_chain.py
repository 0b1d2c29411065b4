"""Round trip of the whole chain through the run loop: ``fgnlos run sim config`` (in memory) and
``fgnlos run DIR/drive.yaml`` (the recording: folder, and bag -> bag2drive) give the same per-epoch positions
for wls, wls_nc_reflector, fgo_window_nc_reflector_huber and fgo_window_ins_huber.

The only differences allowed are the file resolutions (RINEX code 1 mm, phase 0.001 cycle, Doppler 0.001 Hz);
the PCD frames are the simulator's float32 points, bit for bit.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config

ROOT = Path(__file__).resolve().parents[2]
METHODS = ["wls", "wls_nc_reflector", "fgo_window_nc_reflector_huber", "fgo_window_ins_huber"]
LEVER = [[1.0, 0.0, 0.0, 0.2], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 1.1], [0.0, 0.0, 0.0, 1.0]]
# frame-by-frame perception with heights at the WLS fix: the positions agree to the file resolutions (the
# facade map and the window prior dead-reckon with different odometers: test_recorded_facade_map_matches_inmemory)
SETS = ["sim.duration_s=20", "methods=" + ",".join(METHODS), f"ins.imu_T_antenna={LEVER}", "output.figures=false",
        "lidar.map_s=0", "lidar.prior=wls"]


def _run(cfg):
    from fgnlos.pipeline import run_config

    return {s.method: s for s in run_config(cfg, None, progress=False).solutions}


def _assert_same(mem: dict, rec: dict, tol_m: float = 0.01) -> dict:
    worst = {}
    for m in METHODS:
        a, b = mem[m].pos_ecef_m, rec[m].pos_ecef_m
        assert np.array_equal(np.isfinite(a[:, 0]), np.isfinite(b[:, 0])), m
        assert np.isfinite(a[:, 0]).sum() >= 15, m
        worst[m] = float(np.nanmax(np.linalg.norm(a - b, axis=1)))
    assert max(worst.values()) < tol_m, worst
    return worst


@pytest.mark.parametrize("name", ["sim_canyon1", "sim_canyon2"])
def test_inmemory_and_recorded_folder_agree(name, tmp_path):
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / f"{name}.yaml", SETS)
    rec = record_drive(cfg, tmp_path / "rec", progress=False)
    mem = _run(cfg)
    assert int(np.nansum(mem["wls_nc_reflector"].n_corrected)) > 0  # NLOS corrections happen on both sides
    worst = _assert_same(mem, _run(load_config(rec.config, ["methods=" + ",".join(METHODS)])))
    # measured on 30 s canyon1: wls 3.0 mm, wls_nc_reflector 3.7 mm, window 1.4 mm, ins 1.4 mm (1 mm code steps)
    assert worst["wls"] > 0.0  # two different computations: the code rounding shows


def test_inmemory_and_recorded_bag_agree_and_both_filter_the_heading(tmp_path, monkeypatch):
    """record --bag -> bag2drive -> run: the user passes the sim job's settings with --set. Both jobs run the
    default lidar.heading_filter (lidar+doppler) on a noisy INS yaw: the recording perceives its frames a second
    time, with the heading.csv yaw corrected by the smoother, which brings it near the truth."""
    import fgnlos.io.recording as recording
    from fgnlos.io.bag_drive import BagDriveParams, bag_to_drive
    from fgnlos.io.recording import HeadingTable
    from fgnlos.pipeline import run_config
    from fgnlos.sim.record import record_drive

    # a noisy INS yaw: the bag's INSPVAX carries the true heading, the INS heading travels in heading.csv beside it
    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml", SETS + ["sim.noise.yaw_deg=0.5"])
    assert "heading_filter" not in cfg["lidar"]
    rec = record_drive(cfg, tmp_path / "rec", bag=True, progress=False)
    d = bag_to_drive(rec.bag, tmp_path / "drive", BagDriveParams(span="bag"))
    folder = load_config(rec.config)
    bcfg = load_config(d.config, ["methods=" + ",".join(METHODS), "lidar.workers=2"])  # frames in two processes
    for sec in ("gnss", "nlos", "graph"):
        bcfg[sec] = folder[sec]
    bcfg["ins"]["nav_origin_llh"] = folder["ins"]["nav_origin_llh"]
    assert bcfg["ins"]["imu_T_antenna"] == LEVER  # from the extrinsic.yaml beside the bag
    assert bcfg["lidar"]["frames"].endswith("lidar/index.csv")  # the PCD folder bag2drive extracted
    assert bcfg["lidar"]["heading_file"] == str((tmp_path / "rec" / "heading.csv").resolve())
    assert bcfg["lidar"]["heading"] == "ins" and "heading_filter" not in bcfg["lidar"]
    mem = run_config(cfg, None, progress=False)
    passes = []  # per perception pass of the recording: (stamps of the epochs' frames, the heading there [rad])
    real = recording.facades_per_epoch

    def spy(frames, epoch_time_s, heading, prior_ecef_m, params=None, height_list=None, max_age_s=0.15, *a, **k):
        i, ok = frames.nearest(epoch_time_s, max_age_s)
        passes.append((frames.time_s[i[ok]], heading.at(frames.time_s[i[ok]])))
        return real(frames, epoch_time_s, heading, prior_ecef_m, params, height_list, max_age_s, *a, **k)

    monkeypatch.setattr(recording, "facades_per_epoch", spy)
    _assert_same({s.method: s for s in mem.solutions}, _run(bcfg))
    assert len(passes) == 2  # the first pass with heading.csv, the second with the smoothed heading
    (t0, h0), (t1, h1) = passes
    assert np.array_equal(t0, t1) and len(t0) >= 15
    sim = mem.extras["drive"].source
    truth = HeadingTable(sim.epoch_time_s, sim.heading_rad, "sim").at(t0)

    def rms_deg(h):
        return float(np.sqrt(np.mean(np.degrees(np.mod(h - truth + np.pi, 2 * np.pi) - np.pi) ** 2)))

    before, after = rms_deg(h0), rms_deg(h1)
    print(f"recorded heading error vs truth: {before:.3f} deg rms -> {after:.3f} deg rms")
    # measured (this test's print, canyon1 seed 1, 20 s): 0.501 deg -> 0.030 deg rms (with the correction's
    # sign flipped: 1.000 deg, and the comparison with the in-memory job fails by 10 m)
    assert before > 0.3  # the heading.csv noise, sim.noise.yaw_deg 0.5
    assert after < 0.5 * before, (before, after)


# ---------------------------------------------------------------------------- the facade map on a recording

MAP_METHODS = ["wls", "wls_nc_reflector"]


def _flags_by_row(res) -> dict:
    """(epoch time, satellite) -> detected NLOS of ``wls_nc_reflector`` over the usable rows."""
    t = res.extras["applied"]["reflector"].table
    rows = np.flatnonzero(res.extras["drive"].table.usable)
    return {(round(float(t.epoch_time_s[t.epoch_idx[r]]), 3), str(t.sat[r])): bool(t.nlos.flag[r]) for r in rows}


def _recall_over_2m(flags: dict, sim) -> float:
    r = sim.ranges
    big = {(round(float(r.epoch_time_s[e]), 3), str(s)) for e, s, k, d in
           zip(r.epoch_idx, r.sat, sim.labels.kind, sim.labels.delay_m) if k != 0 and d > 2.0}
    hit = [flags[key] for key in big if key in flags]
    return float(np.mean(hit))


def _mismatch(a: dict, b: dict) -> float:
    """Rows flagged by one run and not the other, over the rows flagged by either."""
    keys = set(a) & set(b)
    either = sum(a[k] or b[k] for k in keys)
    return sum(a[k] != b[k] for k in keys) / max(either, 1)


def test_recorded_facade_map_matches_inmemory(tmp_path, monkeypatch):
    """The preset's facade map (lidar.map_s: 20) and window height prior run on the recording with its own
    odometer (Doppler speed + heading.csv), and detect what the in-memory run detects with the simulator's
    odometer; a recording whose odometer speed is zeroed does not."""
    import dataclasses

    import fgnlos.drives.odometry as odometry
    from fgnlos.sim.record import record_drive

    cfg = load_config(ROOT / "configs" / "sim_canyon1.yaml",
                      ["sim.duration_s=60", "methods=" + ",".join(MAP_METHODS), "output.figures=false"])
    assert float(cfg["lidar"]["map_s"]) == 20 and cfg["lidar"]["prior"] == "window"
    rec = record_drive(cfg, tmp_path / "rec", progress=False)
    rcfg = load_config(rec.config, ["methods=" + ",".join(MAP_METHODS)])
    assert rcfg["lidar"]["map_s"] == 20 and rcfg["lidar"]["prior"] == "window"  # written again by record
    from fgnlos.pipeline import run_config

    mem = run_config(cfg, None, progress=False)
    sim = mem.extras["drive"].source
    f_mem = _flags_by_row(mem)
    f_rec = _flags_by_row(run_config(rcfg, None, progress=False))
    frame_cfg = load_config(rec.config, ["methods=" + ",".join(MAP_METHODS), "lidar.map_s=0", "lidar.prior=wls"])
    f_frame = _flags_by_row(run_config(frame_cfg, None, progress=False))
    real = odometry.recorded_odometer
    monkeypatch.setattr(odometry, "recorded_odometer",
                        lambda *a, **k: dataclasses.replace(real(*a, **k), speed_mps=np.zeros(sim.n_epochs)))
    f_still = _flags_by_row(run_config(rcfg, None, progress=False))
    r_mem, r_rec, r_frame, r_still = (_recall_over_2m(f, sim) for f in (f_mem, f_rec, f_frame, f_still))
    m_rec, m_frame, m_still = _mismatch(f_mem, f_rec), _mismatch(f_mem, f_frame), _mismatch(f_mem, f_still)
    print(f"recall_over_2m in-memory {r_mem:.4f} recorded {r_rec:.4f} frame-by-frame {r_frame:.4f} speed 0 {r_still:.4f}; "
          f"mismatch recorded {m_rec:.4f} frame-by-frame {m_frame:.4f} speed 0 {m_still:.4f}")
    # measured (this test's print, canyon1 seed 1, 60 s): recall 0.5726 in memory, 0.5685 recorded; mismatch 0.0056
    # recorded, 0.2924 frame by frame, 0.2897 with the speed zeroed
    assert abs(r_rec - r_mem) <= 0.01
    assert m_rec <= 0.01
    assert m_frame > 0.2 and m_still > 0.2  # the map changes the detections, and a still odometer breaks it
