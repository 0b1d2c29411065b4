"""A factor kind switched on from the config (``graph.factors``): built in by name, a user's by ``module:Class``."""

from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.errors import ConfigError
from fgnlos.run import run_drive, validate_config
from fgnlos.sim.params import SimParams

ROOT = Path(__file__).resolve().parents[2]
METHOD = "fgo_window_huber"
SETS = ["sim.duration_s=60", "sim.seed=1", "output.figures=false", f"methods={METHOD}"]


def _config(extra=()):
    return load_config(str(ROOT / "configs/sim_canyon1.yaml"), SETS + list(extra))


def _height_m() -> float:
    # flat simulated ground at the origin's ellipsoidal height; the antenna 1.8 m above it
    return SimParams.from_dict(_config()["sim"]).origin_height_m + 1.8


def _up_rms(result) -> float:
    e = result.errors[METHOD].enu_m[:, 2]
    return float(np.sqrt(np.nanmean(e**2)))


def test_a_config_that_enables_the_height_factor_removes_the_up_error():
    plain, _ = run_drive(validate_config(_config()), progress=False)
    cfg = _config([f"graph.factors=[{{kind: height, height_m: {_height_m()!r}, sigma_m: 0.3}}]"])
    aided, _ = run_drive(validate_config(cfg), progress=False)
    # measured by these two runs (print _up_rms of both): up RMS 31.61 m without, 0.095 m with the height rows
    assert _up_rms(plain) > 28.5 and _up_rms(aided) < 0.105, (_up_rms(plain), _up_rms(aided))
    # the height source's rows are counted in metrics.json: one per solved epoch, none down-weighted
    rows = aided.metrics["methods"][METHOD]["factor_rows"]["sources"]
    assert rows["height"]["used"] == aided.metrics["methods"][METHOD]["epochs_solved"] == 60
    assert rows["height"]["downweighted"] == rows["height"]["rejected_weight"] == 0
    assert "height" not in plain.metrics["methods"][METHOD]["factor_rows"]["sources"]


def test_a_user_factor_file_is_enabled_by_its_import_path(tmp_path, monkeypatch):
    # a new file outside fgnlos, no estimator code touched: the config names it by module:Class
    (tmp_path / "my_factors.py").write_text(
        "from fgnlos.factors.base import LinearRowDiagnostics\n"
        "class Counter:\n"
        "    name = 'counter'\n"
        "    def __init__(self, per_epoch=1):\n"
        "        self.per_epoch = int(per_epoch)\n"
        "    def add(self, ctx):\n"
        "        ctx.report(LinearRowDiagnostics(self.name, 'counter', ctx.rows[:self.per_epoch], ctx.graph.size(), table_rows=False))\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    res, _ = run_drive(validate_config(_config(["graph.factors=[{kind: 'my_factors:Counter', per_epoch: 2}]"])), progress=False)
    assert res.metrics["methods"][METHOD]["factor_rows"]["sources"]["counter"]["used"] == 2 * 60


@pytest.mark.parametrize("factors, key, words", [
    ("[{kind: heigth, height_m: 7}]", "graph.factors[0].kind", "unknown factor kind 'heigth'"),
    ("[{kind: 'no_such_module_xyz:Height'}]", "graph.factors[0].kind", "cannot import 'no_such_module_xyz'"),
    ("[{kind: 'fgnlos.factors.height:NoSuch'}]", "graph.factors[0].kind", "has no 'NoSuch'"),
    ("[{kind: 'fgnlos.errors:ConfigError'}]", "graph.factors[0].kind", "is not a factor source"),
    ("[{kind: height, height_m: 7, sigma: 0.3}]", "graph.factors[0]", "unexpected keyword argument 'sigma'"),
    ("[{kind: height, height_m: 7, sigma_m: -1}]", "graph.factors[0]", "sigma_m positive"),
    ("[{kind: height}]", "graph.factors[0]", "height_m"),
    ("[{kind: height, height_m: 7}, {kind: height, height_m: 8}]", "graph.factors[1]", "a second 'height' source"),
    ("[{height_m: 7}]", "graph.factors[0]", "expected a mapping with 'kind'"),
])
def test_bad_factors_are_refused_in_one_line_before_any_work(factors, key, words):
    with pytest.raises(ConfigError) as e:
        validate_config(_config([f"graph.factors={factors}"]))
    msg = str(e.value)
    assert e.value.key == key and words in msg and "\n" not in msg, msg
