"""GPS, GLONASS, Galileo, QZSS and BeiDou together: each constellation gets its own
receiver clock in the WLS and in the graphs (5 clocks + 3 coordinates from 11 satellites)."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.gnss.wls import WlsParams, solve_wls
from fgnlos.graph import run_graph
from tests.gnss.synth import make_table

SATS = [("G01", 10, 60), ("G02", 100, 40), ("G03", 200, 25), ("R01", 300, 70), ("R02", 45, 30), ("R03", 150, 50),
        ("E01", 250, 35), ("E02", 330, 20), ("E03", 80, 65), ("J01", 120, 55), ("C01", 170, 45)]
CLOCK_M = {"G": 1500.0, "R": -800.0, "E": 300.0, "J": 1510.0, "C": 100.0}


@pytest.fixture(scope="module")
def drive():
    return make_table(n_epochs=20, sats=SATS, clock_m=CLOCK_M, noise_m=0.5, seed=3, speed_mps=5.0)


@pytest.mark.parametrize("method", ["wls", "fgo_snapshot", "fgo_window"])
def test_every_constellation_has_its_clock(drive, method):
    table, truth = drive
    sol = solve_wls(table, WlsParams()) if method == "wls" else run_graph(table, method)
    assert sol.solved.all()
    assert set(sol.clock_m) == set(CLOCK_M)
    for s, c in CLOCK_M.items():  # 0.5 m noise, 11 satellites: clocks within 0.5 m of truth (measured <= 0.26 m)
        assert abs(np.median(sol.clock_m[s]) - c) < 0.5, (method, s)
    # measured: wls 1.53 m, fgo_snapshot 1.58 m, fgo_window 0.80 m worst 3D error
    assert np.linalg.norm(sol.pos_ecef_m - truth, axis=1).max() < 1.8
