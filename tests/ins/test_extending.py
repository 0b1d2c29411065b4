"""The docs/extending.md example runs, its height constraint acts, and user sources reach the INS smoother."""

import re
from pathlib import Path

import gtsam
import numpy as np
import pytest

from fgnlos.graph import run_graph_detailed
from fgnlos.ins import run_ins

from .helpers import exact_drive, imu_T_antenna, sim_imu


def _up_errors(sol, sim):
    return np.array([np.dot(sol.pos_ecef_m[k] - sim.pos_ecef_m[k], sim.pos_ecef_m[k] / np.linalg.norm(sim.pos_ecef_m[k])) for k in range(sim.n_epochs)])


def test_docs_example_height_source():
    text = (Path(__file__).resolve().parents[2] / "docs" / "extending.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert len(code.strip().splitlines()) < 40
    ns: dict = {}
    exec(code.replace("from .base import", "from fgnlos.factors.base import"), ns)
    sim, table = exact_drive(20.0)
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad

    wrong_h = float(ecef_to_geodetic_rad(sim.pos_ecef_m[0])[2]) + 5.0  # a height 5 m off pulls the estimate up
    sol = run_graph_detailed(table, "fgo_window", extra_sources=[ns["HeightSource"](wrong_h, 0.05)]).solution
    assert np.median(_up_errors(sol, sim)) > 1.0


class _InsHeight:
    """Antenna height above the nav origin = height_m, as a Python CustomFactor on the Pose3 (docs/extending.md)."""

    name = "height"

    def __init__(self, height_m: float, sigma_m: float):
        self.height_m, self.model = height_m, gtsam.noiseModel.Isotropic.Sigma(1, sigma_m)

    def add(self, ctx) -> None:
        lever = ctx.params.lever_arm_m

        def error(factor, values, H):
            pose = values.atPose3(factor.keys()[0])
            Hp = np.zeros((3, 6), order="F")
            ant = pose.transformFrom(lever, Hp)
            if H is not None:
                H[0] = Hp[2:3, :]
            return np.array([ant[2] - self.height_m])

        ctx.graph.add(gtsam.CustomFactor(self.model, [ctx.keys.x], error))


@pytest.mark.parametrize("method", ["fgo_window_ins", "fgo_batch_ins"])
def test_a_user_source_reaches_the_ins_smoother(method):
    sim, table = exact_drive(20.0)
    imu, _ = sim_imu(sim, imu_T_antenna(), noise=None, flat_gravity=True)
    p = {"imu_T_antenna": imu_T_antenna(), "use_doppler": False}
    wrong_h = float(sim.pos_enu_m[0, 2]) + 5.0
    r = run_ins(table, method, imu, p, nav_origin_ecef_m=sim.origin_ecef_m, extra_sources=[_InsHeight(wrong_h, 0.05)])
    assert np.median(_up_errors(r.solution, sim)) > 1.0
