"""The one method grammar (fgnlos.methods): every name -> one MethodSpec; the other parsers agree with it."""

import pytest

from fgnlos.errors import ConfigError
from fgnlos.methods import KERNEL_NAMES, MethodSpec, check_methods, parse_method, parse_methods


@pytest.mark.parametrize("name, fields", [
    ("wls", ("wls", "snapshot", "none", False, "none", False)),
    ("wls_ne", ("wls", "snapshot", "exclude", False, "none", False)),
    ("wls_nc", ("wls", "snapshot", "paper", False, "none", False)),
    ("wls_nc_reflector", ("wls", "snapshot", "reflector", False, "none", False)),
    ("fgo_snapshot", ("graph", "snapshot", "none", False, "none", False)),
    ("fgo_window_nc_reflector_huber", ("graph", "window", "reflector", False, "huber", False)),
    ("fgo_window_ins_nc_huber", ("ins", "window", "paper", False, "huber", False)),
    ("fgo_window_ins", ("ins", "window", "none", False, "none", False)),
    ("fgo_batch_ins_nc_huber", ("ins", "batch", "paper", False, "huber", False)),
    ("fgo_batch_ne_tdcp_gnc", ("graph", "batch", "exclude", True, "none", True)),
    ("fgo_batch_ins_nc_gnc", ("ins", "batch", "paper", False, "none", True)),
    ("fgo_window_tdcp_cauchy", ("graph", "window", "none", True, "cauchy", False)),
])
def test_names_parse_into_one_spec(name, fields):
    s = parse_method(name)
    assert isinstance(s, MethodSpec) and s.name == name
    assert (s.estimator, s.mode, s.nlos, s.tdcp, s.kernel, s.gnc) == fields


def test_estimator_name_drops_only_the_nlos_part():
    assert parse_method("fgo_window_nc_reflector_huber").graph_method == "fgo_window_huber"
    assert parse_method("fgo_batch_ne_tdcp_gnc").graph_method == "fgo_batch_tdcp_gnc"
    assert parse_method("fgo_window_ins_nc_cauchy").graph_method == "fgo_window_ins_cauchy"
    assert parse_method("fgo_batch_ins_ne_huber").graph_method == "fgo_batch_ins_huber"
    assert parse_method("wls_nc").graph_method == "wls"
    for k in KERNEL_NAMES:
        assert parse_method(f"fgo_window_nc_{k}").kernel == k


def test_needs():
    assert parse_method("wls").needs == ()
    assert parse_method("fgo_window_nc_huber").needs == ("facades",)
    assert parse_method("fgo_window_ins_ne_huber").needs == ("facades", "imu")


@pytest.mark.parametrize("name, says", [
    ("fgo_window_huber_nc", "out of order"),
    ("fgo_window_tdcp_ins", "out of order"),
    ("fgo_window_nc_nc", "out of order"),
    ("fgo_window_huber_cauchy", "out of order"),
    ("fgo_snapshot_ins", "links epochs by the IMU"),
    ("fgo_window_ins_gnc", "batch optimiser"),
    ("fgo_snapshot_tdcp", "link epochs"),
    ("fgo_window_gnc", "batch optimiser"),
    ("fgo_window_ins_tdcp", "no tdcp"),
    ("wls_huber", "only _ne, _nc or _nc_reflector"),
    ("fgo_window_reflector", "out of order"),
    ("fgo_window_bisquare", "unknown suffix 'bisquare'"),
    ("fgo_windows", "unknown method"),
])
def test_rejects_name_the_method_in_one_line(name, says):
    with pytest.raises(ConfigError) as e:
        parse_method(name)
    msg = str(e.value)
    assert e.value.key == "methods" and f"'{name}'" in msg and says in msg and "\n" not in msg


def test_list_checks():
    with pytest.raises(ConfigError, match="no method listed"):
        parse_methods([])
    with pytest.raises(ConfigError, match="'wls' is listed twice"):
        parse_methods(["wls", "fgo_window", "wls"])


def test_check_methods_names_method_and_key():
    specs = parse_methods(["wls", "fgo_window_ins_huber"])
    with pytest.raises(ConfigError, match="method 'fgo_window_ins_huber' needs ins.imu"):
        check_methods(specs, {"facades"}, "rinex")
    check_methods(specs, {"imu"}, "rinex")
    with pytest.raises(ConfigError) as e:
        check_methods(parse_methods(["fgo_window"]), set(), "rinex", odometry_on=True)
    assert e.value.key == "graph.odometry"


def test_other_parsers_are_users_of_the_grammar():
    from fgnlos.graph.params import parse_method as graph_parse
    from fgnlos.ins.params import parse_ins_method
    from fgnlos.nlos import correction_for_method

    p = graph_parse("fgo_batch_tdcp_gnc")
    assert (p.mode, p.use_tdcp, p.gnc, p.kernel) == ("batch", True, True, "none")
    assert parse_ins_method("fgo_window_ins_nc_tukey").kernel == "tukey"
    assert (parse_ins_method("fgo_batch_ins_huber").mode, parse_ins_method("fgo_window_ins").mode) == ("batch", "window")
    g = parse_ins_method("fgo_batch_ins_gnc")
    assert (g.mode, g.gnc, g.kernel, parse_ins_method("fgo_batch_ins_huber").gnc) == ("batch", True, "none", False)
    assert correction_for_method("fgo_window_ins_nc_reflector_huber") == "reflector"
    for bad in ("fgo_window_huber_tdcp", "fgo_window_ins_huber"):  # out of order; not a graph method
        with pytest.raises(ConfigError):
            graph_parse(bad)
    with pytest.raises(ConfigError):
        parse_ins_method("fgo_window_huber")
