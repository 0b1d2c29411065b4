"""`fgnlos sweep`: band-limited correction, detection-accuracy bookkeeping, determinism, bad inputs."""

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.errors import ConfigError
from fgnlos.nlos import apply_nlos
from fgnlos.drives.sim import _weighted, keep_correction_in_band
from fgnlos.sim import simulate_drive
from fgnlos.sim.drive import measured_heading
from fgnlos.sweep import CONFIG_DIR, QUICK, SweepJob, run_job, run_sweep
from fgnlos.sim.sweep_tables import detection_rows, error_summary, recall_per_epoch


@pytest.fixture(scope="module")
def corrected():
    """A short canyon1 drive, its weighted table and the paper's correction from the city's true facades."""
    cfg = load_config(CONFIG_DIR / "sim_canyon1.yaml", ["sim.duration_s=10", "sim.seed=3", "sim.stops=0"])
    sim = simulate_drive(cfg["sim"])
    table = _weighted(sim.ranges, cfg)
    facades = [sim.truth_facades(k) for k in range(sim.n_epochs)]
    return table, apply_nlos(table, facades, "paper")


def test_band_limited_correction_changes_only_rows_in_the_band(corrected):
    base, a = corrected
    lo, hi = np.deg2rad(20.0), np.deg2rad(36.0)
    t = keep_correction_in_band(a, base, lo, hi)
    band = (base.elev_rad >= lo) & (base.elev_rad < hi)
    # the case must exercise both sides: corrections inside and outside the band
    assert (a.corrected & band).sum() >= 3 and (a.corrected & ~band).sum() >= 3
    out = ~band
    for f in ("pseudorange_m", "sigma_m", "usable"):
        assert np.array_equal(getattr(t, f)[out], getattr(base, f)[out]), f
        assert np.array_equal(getattr(t, f)[band], getattr(a.table, f)[band]), f
    assert np.all(t.nlos.delay_m[out] == 0) and not t.nlos.flag[out].any()
    # in the band the corrected pseudorange is the measured one minus the (positive) delay
    c = a.corrected & band
    assert np.all(t.nlos.delay_m[c] > 0)
    np.testing.assert_allclose(base.pseudorange_m[c] - t.pseudorange_m[c], t.nlos.delay_m[c], atol=1e-9)
    # the input objects are untouched
    assert np.any(a.table.pseudorange_m[a.corrected & out] != base.pseudorange_m[a.corrected & out])


def test_recall_per_epoch_and_pooled_rates_by_hand():
    ep = np.array([0, 0, 0, 1, 1, 2, 2])
    lab = np.array([1, 1, 0, 1, 0, 0, 0], bool)
    det = np.array([1, 0, 1, 1, 0, 0, 1], bool)
    np.testing.assert_allclose(recall_per_epoch(det, lab, ep, 4), [0.5, 1.0])  # epochs 2, 3: no label

    class R:  # the fields detection_rows reads
        levels = (0.0, 4.0)
        detected = [lab.copy(), det]
        truth_nlos = lab
        epoch_idx = ep
        n_epochs = 4

    rows = detection_rows([R()])
    assert rows[0]["recall_pct"] == 100.0 and rows[0]["precision_pct"] == 100.0
    assert rows[1]["recall_pct"] == pytest.approx(200 / 3) and rows[1]["precision_pct"] == pytest.approx(50.0)
    assert rows[1]["ps_truth_mean_pct"] == pytest.approx(75.0) and rows[1]["ps_truth_std_pct"] == pytest.approx(25.0)
    assert rows[1]["agree_nonoise_pct"] == pytest.approx(100 * 4 / 7)


def test_error_summary_percentages():
    s = error_summary(np.array([10.0, 20.0, 35.0, 50.0, np.nan]))
    assert s["mean_m"] == pytest.approx(28.75) and s["availability"] == pytest.approx(0.8)
    assert (s["pct_lt15"], s["pct_lt30"], s["pct_gt40"]) == (25.0, 50.0, 25.0)


def test_noise_levels_share_one_draw():
    """Level sigma = sigma x the seed's fixed unit draw: levels differ only in size (common random numbers)."""
    h = np.linspace(0, 6, 50)
    d2, d8 = measured_heading(h, 2.0, 5) - h, measured_heading(h, 8.0, 5) - h
    d2, d8 = np.angle(np.exp(1j * d2)), np.angle(np.exp(1j * d8))
    np.testing.assert_allclose(d8, 4.0 * d2, atol=1e-12)
    assert np.array_equal(measured_heading(h, 0.0, 5), np.mod(h, 2 * np.pi))
    sim = simulate_drive({"sim": {"preset": "canyon1", "seed": 2, "duration_s": 3}})
    h0, h3, h6 = (sim.city.height_list(d, 2)[3] for d in (0.0, 3.0, 6.0))
    ok = (h3 > 1.0) & (h6 > 1.0)  # heights are clipped at 1 m
    np.testing.assert_allclose((h6 - h0)[ok], 2.0 * (h3 - h0)[ok], atol=1e-9)


def test_height_study_labels_and_large_noise_lowers_detection():
    """Table 6 on a small drive: labels are the drive's truth on usable rows; accuracy falls with d."""
    job = SweepJob("table-6", "canyon1", 1, 30.0, (8.0, 40.0), QUICK["overrides"])
    r = run_job(job)
    cfg = load_config(CONFIG_DIR / "sim_canyon1.yaml", ["sim.seed=1", "sim.duration_s=30", *QUICK["overrides"]])
    sim = simulate_drive(cfg["sim"])
    t = _weighted(sim.ranges, cfg)
    assert np.array_equal(r.truth_nlos, sim.labels.kind[t.usable] != 0)
    assert np.array_equal(r.epoch_idx, t.epoch_idx[t.usable])
    rows = detection_rows([r])
    assert rows[0]["ps_nonoise_mean_pct"] == 100.0 and rows[0]["agree_nonoise_pct"] == 100.0
    assert rows[0]["n_detected"] > 50
    # weakly decreasing with d, and d = 40 m must lose some of the noise-free detections
    assert rows[2]["ps_nonoise_mean_pct"] <= rows[1]["ps_nonoise_mean_pct"] <= 100.0
    assert rows[2]["ps_nonoise_mean_pct"] < 100.0
    assert rows[2]["agree_nonoise_pct"] <= rows[1]["agree_nonoise_pct"] <= 100.0
    assert rows[2]["agree_nonoise_pct"] < 100.0


def test_same_seeds_same_tables_with_one_or_two_workers(tmp_path):
    run_sweep("tables-4-5", tmp_path / "w1", workers=1, quick=True, duration_s=5.0)
    run_sweep("tables-4-5", tmp_path / "w2", workers=2, quick=True, duration_s=5.0)
    for name in ("tables_4_5.csv", "tables_4_5.md"):
        a, b = [(tmp_path / w / name).read_text() for w in ("w1", "w2")]
        assert a == b
    txt = (tmp_path / "w1" / "tables_4_5.csv").read_text().splitlines()
    assert txt[0].startswith("table,preset,column,mean_m,std_m,pct_lt15") and len(txt) == 1 + 2 * 5


def test_bad_sweep_arguments_are_one_line_errors(capsys):
    from fgnlos.cli import main

    assert main(["sweep", "table-6", "--trials", "0", "--out", "/tmp/never"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "--trials" in err[0]
    assert main(["sweep", "table-7", "--workers", "0"]) == 2
    assert "--workers" in capsys.readouterr().err
    with pytest.raises(ConfigError, match="sim.city.bogus"):
        run_sweep("tables-4-5", "/tmp/never", quick=True, workers=1, overrides=("sim.city.bogus=1",))


def _facade_key(frames):
    return [None if f is None else (f.n, np.round(f.e_enu_m, 6).tolist(), np.round(f.f_enu_m, 6).tolist())
            for f in frames]


def test_sweep_level_zero_is_the_presets_perception():
    """The sweep perceives as ``fgnlos run`` does with the preset (facade map, smoothed-position heights):
    level 0 gives the run's facades, and a yaw level moves the map's pose too."""
    from fgnlos.drives.sim import load_sim, perceive_drive
    from fgnlos.sweep import perceive_levels

    cfg = load_config(CONFIG_DIR / "sim_canyon2.yaml", ["sim.seed=2", "sim.duration_s=14", *QUICK["overrides"]])
    assert cfg["lidar"]["map_s"] > 0 and cfg["lidar"]["prior"] == "window"  # the case the presets run
    drive = load_sim(cfg, set(), progress=False)
    sim = drive.source
    ref, _ = perceive_drive(sim, drive.wls, cfg, progress=False)
    hd = [sim.heading_meas_rad, measured_heading(sim.heading_rad, 6.0, 2)]
    lv = perceive_levels(sim, drive.wls, cfg, hd, [sim.height_list] * 2)
    assert _facade_key(lv[0]) == _facade_key(ref)
    # the map keeps facades of earlier frames: more facades than the frames alone at the end of the drive
    frame_only, _ = perceive_drive(sim, drive.wls, {**cfg, "lidar": {**cfg["lidar"], "map_s": 0}}, progress=False)
    assert sum(f.n for f in ref[-5:]) > sum(f.n for f in frame_only[-5:] if f is not None)
    assert _facade_key(lv[1]) != _facade_key(lv[0])
    with pytest.raises(ConfigError, match="lidar.source"):
        perceive_levels(sim, drive.wls, {**cfg, "lidar": {**cfg["lidar"], "source": "truth"}}, hd, [sim.height_list] * 2)
