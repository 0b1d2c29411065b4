"""The docs/extending.md example runs and its height constraint acts."""

import re
from pathlib import Path

import numpy as np

from fgnlos.ins import run_ins

from .helpers import exact_drive, imu_T_antenna, sim_imu


def test_docs_example_height_source():
    text = (Path(__file__).resolve().parents[2] / "docs" / "extending.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) < 40
    ns: dict = {}
    exec(code, ns)
    sim, table = exact_drive(20.0)
    imu, _ = sim_imu(sim, imu_T_antenna(), noise=None, flat_gravity=True)
    p = {"imu_T_antenna": imu_T_antenna(), "use_doppler": False}
    wrong_h = float(sim.pos_enu_m[0, 2]) + 5.0  # a height 5 m off pulls the estimate up
    r = run_ins(table, "fgo_window_ins", imu, p, nav_origin_ecef_m=sim.origin_ecef_m, extra_sources=[ns["HeightSource"](wrong_h, 0.05)])
    up_err = np.array([np.dot(r.solution.pos_ecef_m[k] - sim.pos_ecef_m[k], sim.pos_ecef_m[k] / np.linalg.norm(sim.pos_ecef_m[k])) for k in range(sim.n_epochs)])
    assert np.median(up_err) > 1.0
