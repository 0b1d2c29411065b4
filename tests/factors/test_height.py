"""The height-constraint factor of docs/extending.md: one file (fgnlos/factors/height.py), no estimator code."""

import ast
from pathlib import Path

import numpy as np
import pytest

from fgnlos.config import load_config
from fgnlos.drives import load_drive
from fgnlos.factors.height import HeightSource
from fgnlos.frames import ecef_R_enu
from fgnlos.gnss.geometry import ecef_to_geodetic_rad
from fgnlos.graph import run_graph_detailed

ROOT = Path(__file__).resolve().parents[2]
PKG = ROOT / "fgnlos"


@pytest.fixture(scope="module")
def drive():
    cfg = load_config(str(ROOT / "configs/sim_canyon1.yaml"), ["sim.duration_s=60", "sim.seed=1", "output.figures=false"])
    return load_drive(cfg, set(), progress=False)


def _enu_errors(drive, sol):
    sim = drive.source
    lat, lon, _ = ecef_to_geodetic_rad(sim.origin_ecef_m)
    return (sol.pos_ecef_m - sim.pos_ecef_m) @ ecef_R_enu(float(lat), float(lon))


def test_a_known_ground_height_removes_the_up_error(drive):
    # simulated canyon drive on flat ground: ground at the origin's ellipsoidal height, antenna 1.8 m above it
    sim = drive.source
    assert np.ptp(sim.pos_enu_m[:, 2]) == 0.0
    height_m = sim.params.origin_height_m + 1.8
    plain = run_graph_detailed(drive.table, "fgo_window_huber", None, init=drive.wls).solution
    src = HeightSource(height_m, sigma_m=0.3)
    aided = run_graph_detailed(drive.table, "fgo_window_huber", None, init=drive.wls, extra_sources=[src]).solution
    up_plain = np.sqrt(np.nanmean(_enu_errors(drive, plain)[:, 2] ** 2))
    up_aided = np.sqrt(np.nanmean(_enu_errors(drive, aided)[:, 2] ** 2))
    # measured (this test's drive): up RMS 31.61 m without, 0.10 m with the 0.3 m height rows
    assert up_plain > 20.0 and up_aided < 0.3, (up_plain, up_aided)
    assert aided.solved.sum() == plain.solved.sum() == src.n_rows  # one row per epoch, nothing refused


def _imports(path: Path) -> set:
    out = set()
    for n in ast.walk(ast.parse(path.read_text())):
        if isinstance(n, ast.Import):
            out.update(a.name for a in n.names)
        elif isinstance(n, ast.ImportFrom):
            out.add(("." * n.level) + (n.module or ""))
    return out


def test_the_height_factor_touches_no_estimator_code():
    # it uses the factor protocol only ...
    assert _imports(PKG / "factors/height.py") <= {"__future__", "numpy", "fgnlos.gnss.geometry", ".base"}
    # ... and no module of fgnlos refers to it: the estimators take it through ``extra_sources`` as they are
    users = [str(f.relative_to(PKG)) for f in PKG.rglob("*.py") if f.name != "height.py"
             and any("factors.height" in m or m == ".height" for m in _imports(f))]
    assert users == []
