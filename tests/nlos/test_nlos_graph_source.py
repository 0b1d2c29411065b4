"""MirroredNlosSource in the GTSAM graph: position-dependent vs frozen correction on a constructed canyon."""

import numpy as np
import pytest
from test_nlos_graph_factor import CLOCK_M, N_LOS, R_TRUE, SAT, measurements, planes_ecef


from fgnlos.gnss.geometry import enu_to_ecef
from fgnlos.gnss.types import RangeTable
from fgnlos.graph import run_graph_detailed
from fgnlos.graph.params import resolve_params
from fgnlos.nlos.graph_factor import mirror_satellites, nlos_factor_inputs
from fgnlos.nlos.graph_source import MirroredNlosSource


def table(pr, prior):
    n = len(pr)
    return RangeTable.build(
        epoch_time_s=np.array([1.2e9]), ref_pos_ecef_m=prior[None], epoch_idx=np.zeros(n, int),
        sat=np.array([f"G{i + 1:02d}" for i in range(n)]), pseudorange_m=pr.copy(), sat_pos_ecef_m=SAT.copy(),
        elev_rad=np.zeros(n), azim_rad=np.zeros(n), cn0_dbhz=np.full(n, 35.0), sigma_m=np.ones(n),
        usable=np.ones(n, bool))


def test_source_makes_graph_converge_where_frozen_is_off():
    # world-fixed planes (a map), the prior 20 m off: the frozen delay evaluated there is wrong
    pr = measurements()
    prior = enu_to_ecef([-6.0, 19.08, 0.0], R_TRUE)
    p0, nv = planes_ecef()
    nl = np.arange(N_LOS, len(pr))
    m_prior = mirror_satellites(SAT[nl], p0, nv, prior)
    t = table(pr, prior)
    t.pseudorange_m[nl] -= m_prior.delay_m  # frozen correction at the prior
    t.nlos.delay_m[nl] = m_prior.delay_m
    frozen = run_graph_detailed(t, "fgo_snapshot").solution
    assert np.linalg.norm(frozen.pos_ecef_m[0] - R_TRUE) > 10.0
    rows = nlos_factor_inputs(t.take(nl), p0, nv, prior)  # undoes the frozen delay itself
    rows.rows = nl
    src = MirroredNlosSource(rows, len(pr), resolve_params("fgo_snapshot", None))
    res = run_graph_detailed(t, "fgo_snapshot", extra_sources=[src])
    assert src.n_factors == len(nl)
    assert res.solution.n_used[0] == len(pr)  # the plain source skipped the claimed rows
    assert np.linalg.norm(res.solution.pos_ecef_m[0] - R_TRUE) < 1e-3
    assert res.solution.clock_m["G"][0] == pytest.approx(CLOCK_M, abs=1e-3)
    # a robust kernel keeps the factors (weights ~1 at the truth) and the same fix
    src_h = MirroredNlosSource(rows, len(pr), resolve_params("fgo_snapshot_huber", None))
    res_h = run_graph_detailed(t, "fgo_snapshot_huber", extra_sources=[src_h])
    assert np.linalg.norm(res_h.solution.pos_ecef_m[0] - R_TRUE) < 1e-3
