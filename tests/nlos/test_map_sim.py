"""Map-aided methods on a simulated canyon with a realistic noisy map (1-2 m offsets, N(0, 3 m) heights,
10% of buildings missing), against the simulator's truth.

Bounds ~10% beside the figures measured by
  PYTHONPATH=. .venv/bin/python -m fgnlos.map_study --seeds 1 --canyons canyon1
(noisy map: mean 2D wls 14.58 -> wls_ne 11.99 m (0.82x), fgo_window_huber 5.27 -> 4.06 m (0.77x);
labels precision 0.983, recall over rows with > 2 m extra path 0.782).
"""

from __future__ import annotations

import numpy as np

from fgnlos.map_study import run


def test_noisy_map_helps_on_simulated_canyon1():
    res = run(["canyon1"], [1], maps=("noisy",))[("canyon1", "noisy")]
    m = {n: float(np.mean(np.concatenate(v))) for n, v in res["err"].items()}
    assert m["wls_ne"] <= 0.9 * m["wls"]
    assert m["fgo_window_ne_huber"] <= 0.85 * m["fgo_window_huber"]
    assert res["tp"] / (res["tp"] + res["fp"]) >= 0.9
    assert res["tp2"] / res["n2"] >= 0.7
