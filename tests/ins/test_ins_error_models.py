"""The INS methods take ``graph.error_models`` (pseudorange, Doppler) as the GNSS graphs do; other kinds are refused by key.

Simulated 20 s canyon drive with exact pseudoranges (tests/ins/helpers.py) and
outliers injected into chosen rows: the counts of ``factor_rows`` must name
exactly those rows as rejected, and the error must drop against Gaussian rows.
"""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.errors import ConfigError
from fgnlos.ins import ins_params, run_ins
from fgnlos.run import validate_config

from .helpers import exact_drive, imu_T_antenna, sim_imu

WIDE = {"model": "maxmixture", "weights": [0.9, 0.1], "means": [0, 0], "sigmas": [1, 100]}
LEVER = "ins.imu_T_antenna=[[1,0,0,0.8],[0,1,0,-0.4],[0,0,1,1.2],[0,0,0,1]]"


@pytest.fixture(scope="module")
def drive():
    sim, table = exact_drive(20.0)
    imu, _ = sim_imu(sim, imu_T_antenna(), noise=None, flat_gravity=True)
    return sim, table, imu


def _run(sim, table, imu, method, error_models=None, **ins):
    p = ins_params(method, {"imu_T_antenna": imu_T_antenna().tolist(), **ins}, error_models=error_models)
    res = run_ins(table, method, imu, p, nav_origin_ecef_m=sim.origin_ecef_m)
    err = np.linalg.norm(res.solution.pos_ecef_m - sim.pos_ecef_m, axis=1)
    return res, float(np.sqrt(np.nanmean(err**2)))


@pytest.fixture(scope="module")
def pr_outliers(drive):
    sim, table, imu = drive
    t = table.take(np.arange(len(table.epoch_idx)))
    # rows no factor takes, counted as excluded: the 5 lowest masked, 3 others without a pseudorange
    low = np.argsort(t.elev_rad)[:5]
    t.usable = t.usable.copy()
    t.usable[low] = False
    rng = np.random.default_rng(3)
    nan = rng.choice(np.flatnonzero(t.usable), 3, replace=False)
    t.pseudorange_m = t.pseudorange_m.copy()
    t.pseudorange_m[nan] = np.nan
    # outliers after the first epoch: the INS is aligned on the chain start's GNSS fix, and from a fix tens
    # of metres off (a Gaussian fix with an 80 m row) no kernel recovers the heading
    bad = rng.choice(np.setdiff1d(np.flatnonzero(t.usable & (t.epoch_idx > 0)), nan), 12, replace=False)
    t.pseudorange_m[bad] += 80.0  # 80 sigma
    return sim, t, imu, len(bad)


def test_a_pseudorange_entry_is_the_lever_arm_pseudoranges_model(pr_outliers):
    sim, t, imu, n_bad = pr_outliers
    gauss, rms_gauss = _run(sim, t, imu, "fgo_window_ins", use_doppler=False)
    robust, rms_robust = _run(sim, t, imu, "fgo_window_ins", {"pseudorange": "cauchy"}, use_doppler=False)
    suffix, _ = _run(sim, t, imu, "fgo_window_ins_cauchy", use_doppler=False)
    # the entry is the model of the method without a kernel suffix: the same graph as the _cauchy name
    np.testing.assert_array_equal(robust.solution.pos_ecef_m, suffix.solution.pos_ecef_m)
    g, r = gauss.sources["pseudorange_arm"], robust.sources["pseudorange_arm"]
    assert g.used == r.used > 0 and g.rejected == 0
    # every table row counted once: the rows below the 15 deg mask are excluded as unusable
    assert g.used + g.n_excluded == len(t.epoch_idx) and g.excluded == {"unusable": 5, "not_finite": 3}
    assert gauss.solution.solved.all()
    assert r.rejected == n_bad  # exactly the injected rows carry less than a tenth of their information
    assert rms_robust <= 0.02 * rms_gauss  # measured 0.083 m against 18.3 m


def test_a_pseudorange_mixture_puts_the_outliers_in_its_wide_component(pr_outliers):
    sim, t, imu, n_bad = pr_outliers
    res, rms = _run(sim, t, imu, "fgo_window_ins", {"pseudorange": WIDE}, use_doppler=False)
    c = res.sources["pseudorange_arm"]
    assert c.rejected == c.downweighted == n_bad  # weight (1/100)^2 in the wide component, 1 in the narrow one
    assert rms <= 0.3  # measured 0.155 m (Gaussian rows: 18.3 m)


@pytest.fixture(scope="module")
def doppler_outliers(drive):
    sim, table, imu = drive
    t = table.take(np.arange(len(table.epoch_idx)))
    t.doppler_hz = sim.ranges.doppler_hz.copy()  # the simulator's Doppler (exact_drive drops it)
    ok = np.flatnonzero(t.usable & np.isfinite(t.doppler_hz) & (t.epoch_idx > 0))
    bad = np.random.default_rng(4).choice(ok, 10, replace=False)
    t.doppler_hz[bad] += 10.0 / t.wavelength_m[bad]  # 10 m/s range rate, 50 sigma
    return sim, t, imu, len(bad)


@pytest.mark.parametrize("method, model", [("fgo_window_ins", "cauchy"), ("fgo_window_ins", WIDE), ("fgo_batch_ins", "huber")])
def test_a_doppler_entry_rejects_the_doppler_outliers(doppler_outliers, method, model):
    sim, t, imu, n_bad = doppler_outliers
    gauss, rms_gauss = _run(sim, t, imu, method)
    robust, rms_robust = _run(sim, t, imu, method, {"doppler": model})
    g, r = gauss.sources["doppler"], robust.sources["doppler"]
    assert g.used == r.used > 0 and g.rejected == 0
    assert r.rejected == n_bad
    # every pseudorange row of the drive counted once: the chain start's rows have no previous clock to difference
    n_start = int(np.count_nonzero(t.usable & (t.epoch_idx == 0)))
    assert g.excluded == r.excluded == {"chain_start": n_start}
    assert g.used + g.n_excluded == gauss.sources["pseudorange_arm"].used
    # measured: window 0.016 m (cauchy), 0.017 m (mixture) against 4.84 m; batch (huber) 0.045 m against 5.02 m
    assert rms_robust <= 0.02 * rms_gauss


def test_graph_error_models_reach_an_ins_method_through_the_config():
    base = ["sim.duration_s=8", LEVER, "output.figures=false", "methods=fgo_window_ins,fgo_window_ins_cauchy"]
    from fgnlos.pipeline import run_config

    plain = {s.method: s for s in run_config(load_config("configs/sim_canyon1.yaml", base), None, progress=False).solutions}
    res = run_config(load_config("configs/sim_canyon1.yaml", base + ["graph.error_models.pseudorange=cauchy"]), None, progress=False)
    sol = {s.method: s for s in res.solutions}
    # fgo_window_ins now is the Cauchy graph; the _cauchy method is unchanged by an entry of its own model without k
    np.testing.assert_array_equal(sol["fgo_window_ins"].pos_ecef_m, sol["fgo_window_ins_cauchy"].pos_ecef_m)
    np.testing.assert_array_equal(sol["fgo_window_ins_cauchy"].pos_ecef_m, plain["fgo_window_ins_cauchy"].pos_ecef_m)
    assert not np.array_equal(plain["fgo_window_ins"].pos_ecef_m, sol["fgo_window_ins"].pos_ecef_m, equal_nan=True)
    rows = res.metrics["methods"]["fgo_window_ins"]["factor_rows"]["sources"]
    assert rows["pseudorange_arm"]["downweighted"] > 0  # Gaussian rows are never down-weighted


@pytest.mark.parametrize("sets, key", [
    (["methods=fgo_window_ins", "graph.error_models.tdcp=huber"], "graph.error_models.tdcp"),  # no TDCP in the INS methods
    (["methods=fgo_batch_ins", "graph.error_models.motion=cauchy"], "graph.error_models.motion"),  # the IMU factor, not a motion model
    (["methods=fgo_window_ins", "graph.error_models.doppler=cauchyy"], "graph.error_models.doppler.model"),
    (["methods=fgo_window_ins", "graph.error_models.doppler=huber", "ins.use_doppler=false"], "graph.error_models.doppler"),
    (["methods=fgo_batch_ins_gnc", "graph.error_models.doppler=cauchy"], "graph.error_models.doppler"),  # GNC drops robust models
    (["methods=fgo_batch_ins_gnc", "graph.error_models.pseudorange=cauchy"], "graph.error_models.pseudorange"),  # GNC weighs them
    (["methods=fgo_window_ins_huber", "graph.error_models.pseudorange=cauchy"], "graph.error_models.pseudorange"),  # the name's kernel
    (["methods=fgo_window_huber", "graph.error_models.pseudorange=cauchy"], "graph.error_models.pseudorange"),
    (["methods=fgo_window_ins", "ins.error_models.pseudorange=cauchy"], "ins.error_models"),
])
def test_an_entry_an_ins_method_cannot_take_is_refused_in_one_line(sets, key):
    with pytest.raises(ConfigError) as e:
        validate_config(load_config("configs/sim_canyon1.yaml", [LEVER, *sets]))
    assert f"'{key}'" in str(e.value) and "\n" not in str(e.value)


def test_an_entry_of_another_method_of_the_job_is_a_warning_for_the_ins_one():
    job = validate_config(load_config("configs/sim_canyon1.yaml", [
        LEVER, "methods=fgo_window_tdcp_huber,fgo_window_ins_huber,fgo_window", "graph.error_models.tdcp=switchable",
        "graph.error_models.pseudorange=cauchy"]))
    ins_only = validate_config(load_config("configs/sim_canyon1.yaml", [LEVER, "methods=fgo_window_ins", "graph.lag_s=5"]))
    assert [w for w in ins_only.warnings if "graph" in w] == [
        "config key 'graph.lag_s' is not used: the GNSS/INS methods read ins.* and only graph.error_models"]
    assert [w for w in job.warnings if "error_models" in w] == [
        "config key 'graph.error_models.tdcp' is not used by 'fgo_window_ins_huber': its factor kinds are pseudorange, doppler"]
    assert ins_params("fgo_window_ins_huber", {"imu_T_antenna": imu_T_antenna().tolist()},
                      error_models={"pseudorange": {"model": "huber", "k": 2.0}}).error_model("pseudorange").threshold == 2.0
