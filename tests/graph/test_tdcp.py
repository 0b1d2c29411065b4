"""TDCP factors and cycle-slip detection on simulated drives with exact carrier phase."""

from dataclasses import replace

import numpy as np
import pytest

from fgnlos.errors import ConfigError
from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.cycle_slip import CAUSES, SlipParams, detect_slips
from fgnlos.graph import parse_method, run_graph_detailed
from fgnlos.graph.params import params_from_dict
from fgnlos.sim.synthetic_ranges import simulate_ranges

TIGHT = {"tdcp_sigma_m": 0.003}  # the simulated phase noise: 2 mm per epoch, 2.8 mm per difference
_CACHE: dict = {}


def _drive(**kw):
    key = tuple(sorted(kw.items()))
    if key not in _CACHE:
        sim = simulate_ranges(n_epochs=120, seed=1, sigma0_m=3.0, phase_sigma_m=0.002, **kw)
        wls = run_graph_detailed(sim.table, "fgo_snapshot").solution
        _CACHE[key] = (sim, wls)
    return _CACHE[key]


def _shape_rms(sol, sim):
    """RMS of the 3D error after removing its mean: the trajectory's shape, not its absolute level."""
    e = sol.pos_ecef_m - sim.pos_ecef_m
    e = e - e.mean(axis=0)
    return float(np.sqrt(np.mean(np.sum(e**2, axis=1))))


def _cause(pairs, table, sat, k):
    row = np.nonzero((table.sat == sat) & (table.epoch_idx == k))[0][0]
    return CAUSES[pairs.cause[row]]


def test_tdcp_only_relative_motion_recovers_the_trajectory_to_cm():
    sim, wls = _drive()
    pairs = detect_slips(sim.table, ref_pos_ecef_m=wls.pos_ecef_m)
    assert pairs.valid.sum() == np.sum(pairs.prev_row >= 0)  # clean phase: every pair valid
    d = pairs.dpos_ecef_m[1:] - np.diff(sim.pos_ecef_m, axis=0)
    assert np.median(np.linalg.norm(d, axis=1)) < 0.01  # per pair, with pseudoranges 3 m / sin(el) and WLS errors of 5-20 m
    assert np.max(np.abs(np.cumsum(d, axis=0))) < 0.05  # 119 s integrated: the shape to cm


def test_batch_tdcp_shape_is_mm_where_code_alone_is_metres():
    sim, wls = _drive()
    code = run_graph_detailed(sim.table, "fgo_batch", init=wls).solution
    tdcp = run_graph_detailed(sim.table, "fgo_batch_tdcp", TIGHT, init=wls)
    assert tdcp.solution.solved.all()
    assert _shape_rms(code, sim) > 1.0
    assert _shape_rms(tdcp.solution, sim) < 0.02  # measured 5.8 mm
    assert tdcp.tdcp_rows.sum() == tdcp.tdcp.valid.sum()  # every valid pair went into the graph


def test_injected_cycle_slips_are_detected_and_missing_them_shows():
    sim, wls = _drive(slips=(("G03", 50, 1.0), ("C02", 70, 5.0)))
    t = sim.table
    pairs = detect_slips(t, ref_pos_ecef_m=wls.pos_ecef_m)
    assert _cause(pairs, t, "G03", 50) == "residual"  # one cycle (19 cm): inside the Doppler tolerance, caught by the w-test
    assert _cause(pairs, t, "C02", 70) == "doppler"  # five cycles
    assert _cause(pairs, t, "G03", 51) == "ok"  # only the pair spanning the slip is lost
    assert pairs.valid.sum() == np.sum(pairs.prev_row >= 0) - 2
    good = run_graph_detailed(t, "fgo_batch_tdcp", TIGHT, init=wls).solution
    blind = run_graph_detailed(t, "fgo_batch_tdcp", {**TIGHT, "tdcp_slip_tests": False}, init=wls).solution
    assert _shape_rms(good, sim) < 0.02
    assert _shape_rms(blind, sim) > 0.1  # measured 0.20 m


def test_receiver_clock_jump_of_millions_of_cycles_is_not_a_slip():
    # 1 ms on code and phase of every satellite: 1.57e6 L1 cycles
    sim, wls = _drive(clock_jump_epoch=60)
    t = sim.table
    pairs = detect_slips(t, ref_pos_ecef_m=wls.pos_ecef_m)
    at = t.epoch_idx == 60
    assert np.all(pairs.valid[at & (pairs.prev_row >= 0)])
    true_step_m = (sim.clock_s["G"][60] - sim.clock_s["G"][59]) * SPEED_OF_LIGHT_MPS  # 1 ms + 6 m of drift
    assert true_step_m > 2.99e5
    assert abs(pairs.dclock_m["G"][60] - true_step_m) < 0.05
    r = run_graph_detailed(t, "fgo_batch_tdcp", TIGHT, init=wls)
    assert _shape_rms(r.solution, sim) < 0.02


def test_phase_only_clock_step_unties_the_clock_and_keeps_the_shape():
    sim, wls = _drive()
    t = sim.table.take(np.arange(len(sim.table.epoch_idx)))
    later = t.epoch_idx >= 60
    t.phase_cyc = t.phase_cyc + np.where(later, 1e-3 * SPEED_OF_LIGHT_MPS / t.wavelength_m, 0.0)
    pairs = detect_slips(t, ref_pos_ecef_m=wls.pos_ecef_m)
    assert np.all(pairs.valid[(t.epoch_idx == 60) & (pairs.prev_row >= 0)])
    assert not pairs.clock_consistent("G", 60, 1000.0) and pairs.clock_consistent("G", 61, 1000.0)
    r = run_graph_detailed(t, "fgo_batch_tdcp", TIGHT, init=wls)
    assert _shape_rms(r.solution, sim) < 0.02


def test_single_satellite_jump_of_millions_of_cycles_is_a_doppler_slip():
    sim, wls = _drive(slips=(("G05", 40, 3.0e6),))
    pairs = detect_slips(sim.table, ref_pos_ecef_m=wls.pos_ecef_m)
    assert _cause(pairs, sim.table, "G05", 40) == "doppler"
    assert _cause(pairs, sim.table, "G05", 41) == "ok"


def test_lli_on_every_epoch_gives_no_tdcp_and_the_plain_window_result():
    sim, wls = _drive()
    t = sim.table.take(np.arange(len(sim.table.epoch_idx)))
    t.lli = np.ones(len(t.epoch_idx), dtype=int)
    r = run_graph_detailed(t, "fgo_window_tdcp_cauchy", init=wls)
    plain = run_graph_detailed(t, "fgo_window_cauchy", init=wls)
    assert r.tdcp_rows.sum() == 0
    assert np.sum(r.tdcp.cause == CAUSES.index("lli")) == np.sum(r.tdcp.prev_row >= 0)
    assert np.max(np.abs(r.solution.pos_ecef_m - plain.solution.pos_ecef_m)) < 1e-6


def test_half_cycle_flag_kept_when_constant_dropped_when_it_changes():
    sim, wls = _drive()
    t = sim.table.take(np.arange(len(sim.table.epoch_idx)))
    g = t.sat == "G04"
    t.lli = np.where(g & (t.epoch_idx < 30), 2, 0)  # unresolved half cycle until epoch 30, then resolved (u-blox: 0.5 cycle shift)
    t.phase_cyc = t.phase_cyc + np.where(g & (t.epoch_idx < 30), 0.5, 0.0)
    pairs = detect_slips(t, ref_pos_ecef_m=wls.pos_ecef_m)
    assert _cause(pairs, t, "G04", 10) == "ok"  # flagged at both epochs: the constant half cycle cancels
    assert _cause(pairs, t, "G04", 30) == "half_cycle"
    strict = detect_slips(t, SlipParams(use_half_cycle=False), ref_pos_ecef_m=wls.pos_ecef_m)
    assert _cause(strict, t, "G04", 10) == "half_cycle"


def test_phase_without_code_gives_no_factor():
    sim, wls = _drive()
    t = sim.table.take(np.arange(len(sim.table.epoch_idx)))
    row = np.nonzero((t.sat == "C03") & (t.epoch_idx == 20))[0][0]
    t.raw_code_m[row] = np.nan
    t.pseudorange_m[row] = np.nan
    t.sat_pos_ecef_m[row] = np.nan  # the transmit time, hence the orbit, comes from the code
    pairs = detect_slips(t, ref_pos_ecef_m=wls.pos_ecef_m)
    assert _cause(pairs, t, "C03", 20) == "no_code"
    assert _cause(pairs, t, "C03", 21) == "no_code"  # the pair (20, 21) lacks the code at 20
    r = run_graph_detailed(t, "fgo_window_tdcp", init=wls)
    assert r.solution.solved.all()


def test_nlos_flagged_rows_are_excluded_by_default():
    sim, wls = _drive()
    t = sim.table.take(np.arange(len(sim.table.epoch_idx)))
    t.nlos = replace(t.nlos, flag=(t.sat == "G02") & (t.epoch_idx == 15))
    pairs = detect_slips(t, ref_pos_ecef_m=wls.pos_ecef_m)
    assert _cause(pairs, t, "G02", 15) == "nlos" and _cause(pairs, t, "G02", 16) == "nlos"
    assert _cause(detect_slips(t, SlipParams(nlos="keep"), wls.pos_ecef_m), t, "G02", 15) == "ok"


def test_method_names_and_keys():
    p = parse_method("fgo_window_tdcp_cauchy")
    assert p.use_tdcp and p.kernel == "cauchy" and p.mode == "window"
    assert parse_method("fgo_batch_tdcp").use_tdcp and not parse_method("fgo_batch").use_tdcp
    with pytest.raises(ConfigError, match="tdcp"):
        parse_method("fgo_snapshot_tdcp")
    with pytest.raises(ConfigError) as e:
        params_from_dict(p, {"tdcp_nlos": "maybe"})
    assert e.value.key == "graph.tdcp_nlos"
    with pytest.raises(ConfigError) as e:
        params_from_dict(p, {"tdcp_sigma_m": -1})
    assert e.value.key == "graph.tdcp_sigma_m"
