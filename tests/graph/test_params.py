"""Method-name grammar and config validation (no GTSAM needed)."""

import pytest

from fgnlos.errors import ConfigError
from fgnlos.graph.params import KERNELS, parse_method, resolve_params


def test_parse_method_names():
    p = parse_method("fgo_snapshot")
    assert (p.mode, p.kernel, p.nlos_correction) == ("snapshot", "none", False)
    p = parse_method("fgo_window_huber")
    assert (p.mode, p.kernel, p.threshold("huber")) == ("window", "huber", 1.345)
    p = parse_method("fgo_window_nc_cauchy")
    assert (p.mode, p.kernel, p.nlos_correction) == ("window", "cauchy", True)
    p = parse_method("fgo_batch_gnc")
    assert p.mode == "batch" and p.gnc and p.kernel == "none"
    for k in KERNELS:
        if k != "none":
            assert parse_method(f"fgo_window_{k}").kernel == k


@pytest.mark.parametrize("name", ["fgo_window_bisquare", "fgo_windows", "wls", "fgo_window_huber_cauchy", "fgo_snapshot_gnc",
                                  "fgo_window_none", "fgo_window_ins_huber", "fgo_window_huber_tdcp"])
def test_parse_method_rejects(name):
    with pytest.raises(ConfigError) as e:
        parse_method(name)
    assert "config key 'methods'" in str(e.value) and "\n" not in str(e.value)


def test_overrides_validate_keys_and_values():
    p = resolve_params("fgo_window_huber", {"lag_s": 5, "thresholds": {"huber": 2.0}, "kernel": "cauchy"})
    assert p.lag_s == 5.0 and p.threshold("huber") == 2.0 and p.kernel == "huber"  # the name's kernel wins
    assert resolve_params("fgo_window", {"kernel": "tukey"}).kernel == "tukey"
    with pytest.raises(ConfigError, match="graph.lag_seconds"):
        resolve_params("fgo_window", {"lag_seconds": 5})
    with pytest.raises(ConfigError, match="graph.kernel.*not one of"):
        resolve_params("fgo_window", {"kernel": "bisquare"})
    with pytest.raises(ConfigError, match="graph.doppler_kernel"):
        resolve_params("fgo_window", {"doppler_kernel": "l1"})
    with pytest.raises(ConfigError, match="graph.thresholds.welsch"):
        resolve_params("fgo_window", {"thresholds": {"welsch": 1.0}})
    with pytest.raises(ConfigError, match="graph.lag_s.*positive"):
        resolve_params("fgo_window", {"lag_s": -1})
    with pytest.raises(ConfigError, match="graph.mode"):
        resolve_params("fgo_window", {"mode": "batch"})
