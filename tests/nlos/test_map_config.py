"""The map: config section and method names: refused by name, before any work."""

from __future__ import annotations

import pytest

from fgnlos.config import load_config
from fgnlos.errors import ConfigError
from fgnlos.nlos.map_methods import check_map_methods, is_map_method, split_method


def test_split_and_recognise_map_methods():
    assert split_method("fgo_window_ne_tdcp_cauchy") == ("fgo_window_tdcp_cauchy", "ne")
    assert split_method("wls_ne") == ("wls", "ne")
    cfg = load_config(None, ["map.buildings=a.kml,b.geojson", "methods=wls,wls_ne,fgo_window_nc_cauchy"])
    assert cfg["map"]["buildings"] == ["a.kml", "b.geojson"]
    assert [is_map_method(cfg, m) for m in cfg["methods"]] == [False, True, True]
    assert not is_map_method(load_config(None, ["methods=wls_ne"]), "wls_ne")  # no map: the LiDAR path keeps the name


@pytest.mark.parametrize("sets,key", [
    (["map.radius=5"], "map.radius"),
    (["map.nlos_action=drop"], "map.nlos_action"),
    (["map.model=vote"], "map.model"),
    (["methods=fgo_batch_ne_cauchy"], "methods"),
    (["methods=wls_nc"], "methods"),
])
def test_bad_map_config_is_one_line_naming_the_key(sets, key):
    cfg = load_config(None, ["map.buildings=a.kml", "methods=wls_ne", *sets])
    with pytest.raises(ConfigError) as e:
        check_map_methods(cfg)
    assert f"'{key}" in str(e.value) and "\n" not in str(e.value)


def test_missing_map_file_refused_before_any_work(tmp_path):
    from fgnlos.errors import InputError

    cfg = load_config(None, [f"map.buildings={tmp_path / 'none.kml'}", "methods=wls,wls_ne"])
    with pytest.raises(InputError, match=r"none.kml: does not exist \(config key 'map.buildings'\)"):
        check_map_methods(cfg)
