"""Any factor kind takes any error model from ``graph.error_models``; bad ones are refused by key, defaults unchanged."""

import dataclasses

import numpy as np
import pytest

from fgnlos.error_models import ErrorModel, MaxMixture, Switchable
from fgnlos.errors import ConfigError
from fgnlos.factors.height import HeightSource
from fgnlos.factors.tdcp import slip_params
from fgnlos.frames import ecef_R_enu
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.graph import run_graph_detailed
from fgnlos.graph.params import resolve_params

from .test_rejected_rows import OUTLIER_M, outlier_rows

MIX = {"model": "maxmixture", "weights": [0.9, 0.1], "means": [0, 0], "sigmas": [1, 50]}


class GlitchyHeight(HeightSource):
    """A height constraint whose height is ``offset_m`` wrong at every ``every``-th epoch (k % every == 2): known outlier rows."""

    name = "glitchy_height"

    def __init__(self, height_m, sigma_m=0.3, every=5, offset_m=50.0):
        super().__init__(height_m, sigma_m)
        self.every, self.offset_m = int(every), float(offset_m)

    def add(self, ctx):
        h = self.height_m
        if ctx.k % self.every == 2:
            self.height_m = h + self.offset_m
        try:
            super().add(ctx)
        finally:
            self.height_m = h


GLITCHY = "tests.graph.test_error_model_config:GlitchyHeight"


@pytest.mark.parametrize("graph, key", [
    ({"error_models": {"pseudorang": "cauchy"}}, "graph.error_models.pseudorang"),
    ({"error_models": {"height": "cauchy"}}, "graph.error_models.height"),  # not switched on by graph.factors
    ({"error_models": {"doppler": {"model": "cauchyy"}}}, "graph.error_models.doppler.model"),
    ({"error_models": {"doppler": {"k": 2.0}}}, "graph.error_models.doppler.model"),
    ({"error_models": {"doppler": {"model": "cauchy", "k": -1}}}, "graph.error_models.doppler.k"),
    ({"error_models": {"doppler": {"model": "cauchy", "k": "big"}}}, "graph.error_models.doppler.k"),
    ({"error_models": {"motion": {"model": "huber", "xi": 1.0}}}, "graph.error_models.motion.xi"),
    ({"error_models": {"motion": {"model": "switchable", "xi": 0}}}, "graph.error_models.motion.xi"),
    ({"error_models": {"odometry": {"model": "maxmixture", "weights": [1, 1], "means": [0], "sigmas": [1, 2]}}},
     "graph.error_models.odometry.weights"),
    ({"error_models": {"odometry": {"model": "maxmixture", "weights": [1, 1], "means": [0, 0]}}}, "graph.error_models.odometry.sigmas"),
    ({"error_models": {"tdcp": MIX}}, "graph.error_models.tdcp.model"),
    ({"error_models": {"doppler": "cauchy"}, "doppler_kernel": "huber"}, "graph.error_models.doppler"),
    ({"error_models": {"pseudorange": "cauchy"}, "kernel": "huber"}, "graph.error_models.pseudorange"),
    ({"error_models": "cauchy"}, "graph.error_models"),
])
def test_bad_error_models_are_refused_in_one_line_naming_the_key(graph, key):
    with pytest.raises(ConfigError) as e:
        resolve_params("fgo_window", graph)
    assert e.value.key == key and "\n" not in str(e.value), str(e.value)


def test_a_source_switched_on_by_the_config_is_a_kind_with_a_model():
    p = resolve_params("fgo_window", {"factors": [{"kind": "height", "height_m": 10.0}], "error_models": {"height": {"model": "tukey", "k": 3}}})
    assert p.error_model("height") == ErrorModel("tukey", 3.0)
    p = resolve_params("fgo_window", {"factors": [{"kind": GLITCHY, "height_m": 10.0}], "error_models": {"glitchy_height": MIX}})
    assert isinstance(p.error_model("glitchy_height"), MaxMixture)


def test_defaults_are_the_method_names_and_the_older_keys():
    p = resolve_params("fgo_window_tdcp_cauchy", None)
    assert p.error_model("pseudorange") == p.error_model("nlos_mirrored") == p.error_model("tdcp") == ErrorModel("cauchy", 2.3849)
    assert p.error_model("doppler") == ErrorModel("none")
    assert p.error_model("motion") is None and p.error_model("odometry") is None  # Gaussian linear rows
    # the method's kernel is a promise: a config model of another kind does not replace it, the same model sets its k
    assert resolve_params("fgo_window_huber", {"error_models": {"pseudorange": "cauchy"}}).error_model("pseudorange") == ErrorModel("huber")
    assert resolve_params("fgo_window_cauchy", {"error_models": {"pseudorange": {"model": "cauchy", "k": 2}}}).error_model(
        "pseudorange") == ErrorModel("cauchy", 2.0)
    assert resolve_params("fgo_batch_gnc", {"error_models": {"pseudorange": "cauchy"}}).error_model("pseudorange") == ErrorModel("none")
    # a switchable constraint is Geman-McClure with c = 1/xi in the TDCP slip tests' IRLS
    sp = slip_params(resolve_params("fgo_window_tdcp", {"error_models": {"tdcp": {"model": "switchable", "xi": 0.5}}}))
    assert (sp.kernel, sp.kernel_threshold) == ("gemanmcclure", 2.0)
    assert resolve_params("fgo_window", {"error_models": {"motion": "switchable"}}).error_model("motion") == Switchable(1.0)


def _pos(res):
    return res.solution.pos_ecef_m


def test_a_configured_model_is_the_model_the_factors_get(sim_clean, drive):
    table, wls, _ = sim_clean
    # fgo_window with a configured Cauchy k=2 is fgo_window_cauchy with threshold 2, factor for factor
    a = run_graph_detailed(table, "fgo_window", {"error_models": {"pseudorange": {"model": "cauchy", "k": 2.0}}}, init=wls, per_row=False)
    b = run_graph_detailed(table, "fgo_window_cauchy", {"thresholds": {"cauchy": 2.0}}, init=wls, per_row=False)
    c = run_graph_detailed(table, "fgo_window_cauchy", None, init=wls, per_row=False)
    np.testing.assert_array_equal(_pos(a), _pos(b))
    assert np.nanmax(np.abs(_pos(a) - _pos(c))) > 1e-3  # k matters
    # robust Doppler from error_models is doppler_kernel's, on the real drive (its Doppler factors reach back to k-1)
    t, w, _ = drive
    d1 = run_graph_detailed(t, "fgo_window_cauchy", {"error_models": {"doppler": "huber"}}, init=w, per_row=False)
    d2 = run_graph_detailed(t, "fgo_window_cauchy", {"doppler_kernel": "huber"}, init=w, per_row=False)
    d0 = run_graph_detailed(t, "fgo_window_cauchy", None, init=w, per_row=False)
    np.testing.assert_array_equal(_pos(d1), _pos(d2))
    assert np.nanmax(np.abs(_pos(d1) - _pos(d0))) > 1e-3
    assert d1.sources["doppler"].downweighted > 0 == d0.sources["doppler"].downweighted


def _up_rms(drive, sol):
    sim = drive.source
    lat, lon, _ = ecef_to_geodetic_rad(sim.origin_ecef_m)
    return float(np.sqrt(np.nanmean(((sol.pos_ecef_m - sim.pos_ecef_m) @ ecef_R_enu(float(lat), float(lon)))[:, 2] ** 2)))


def test_a_robust_model_on_a_linear_row_kind_rejects_its_outlier_rows(sim_clean):
    # a user's height source (module:Class from graph.factors) that is 50 m wrong at 12 of the 60 epochs
    table, wls, drive = sim_clean
    h = drive.source.params.origin_height_m + 1.8
    fac = {"factors": [{"kind": GLITCHY, "height_m": h, "sigma_m": 0.3}]}
    gauss = run_graph_detailed(table, "fgo_window_huber", fac, init=wls, per_row=False)
    robust = run_graph_detailed(table, "fgo_window_huber", {**fac, "error_models": {"glitchy_height": "cauchy"}}, init=wls, per_row=False)
    n_glitch = int(np.count_nonzero(np.arange(table.n_epochs) % 5 == 2))
    assert n_glitch == 12
    g, r = gauss.sources["glitchy_height"], robust.sources["glitchy_height"]
    assert g.used == r.used == table.n_epochs and g.rejected == 0
    assert r.rejected == r.downweighted == n_glitch  # exactly the wrong rows
    # measured (this drive, code noise only): up RMS 21.06 m with the Gaussian rows, 0.18 m under Cauchy
    assert _up_rms(drive, gauss.solution) > 19.0 and _up_rms(drive, robust.solution) < 0.2


@pytest.mark.parametrize("method", ["fgo_window", "fgo_batch"])
def test_a_max_mixture_puts_exactly_the_injected_outliers_into_its_wide_component(sim_clean, method):
    table, wls, _ = sim_clean
    rows = outlier_rows(table)
    pr = table.pseudorange_m.copy()
    pr[rows] += OUTLIER_M
    t = dataclasses.replace(table, pseudorange_m=pr)
    res = run_graph_detailed(t, method, {"error_models": {"pseudorange": MIX}}, init=wls)
    # the component is re-chosen at every relinearisation: weight 1/50^2 in the wide one, 1 in the narrow one
    np.testing.assert_array_equal(np.flatnonzero(res.row_weight < 0.1), np.sort(rows))
    assert np.all(np.isin(res.row_weight[np.isfinite(res.row_weight)], [1.0, 1.0 / 2500]))
    assert res.sources["pseudorange"].rejected == res.sources["pseudorange"].downweighted == len(rows)


@pytest.mark.parametrize("cfg, key", [({"doppler_kernel": "huber"}, "graph.doppler_kernel"),
                                      ({"error_models": {"doppler": "cauchy"}}, "graph.error_models.doppler"),
                                      ({"error_models": {"motion": "switchable"}}, "graph.error_models.motion")])
def test_gnc_refuses_a_robust_model_it_would_drop(cfg, key):
    # GTSAM's GncOptimizer swaps every robust noise model for its Gaussian base: such a model would be dropped silently
    with pytest.raises(ConfigError, match=key.replace(".", r"\.")):
        resolve_params("fgo_batch_gnc", cfg)
    resolve_params("fgo_batch_cauchy", cfg)  # an LM batch keeps it
    mix = {"model": "maxmixture", "weights": [0.9, 0.1], "means": [0.0, 0.0], "sigmas": [1.0, 10.0]}
    assert isinstance(resolve_params("fgo_batch_gnc", {"error_models": {"doppler": mix}}).error_model("doppler"), MaxMixture)
