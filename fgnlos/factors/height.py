"""Height constraint: the antenna's ellipsoidal height is known (a car on a road of known height).

The worked example of docs/extending.md: a new factor kind is this one file.
It uses only the factor-source protocol (:mod:`fgnlos.factors.base`) and
reaches an estimator from the config (``graph.factors: [{kind: height,
height_m: ..., sigma_m: ...}]``, :mod:`fgnlos.factors.registry`) or through
``extra_sources`` (:func:`fgnlos.graph.run_graph_detailed`); no estimator
code knows it. Its error model is ``graph.error_models.height`` (Gaussian
by default).

Model, for the ECEF position state ``x`` of :mod:`fgnlos.graph`: the
geodetic height ``h(x) = height_m`` with sigma ``sigma_m``. Linearised at the
epoch's initial position ``x0`` (the prediction or the fix), ``h(x) ~ h(x0) +
u(x0) . (x - x0)`` with ``u`` the local up unit vector (the gradient of the
geodetic height), so the row ``u . x = u . x0 + height_m - h(x0)`` is linear
and goes into the epoch's one stacked linear factor (native GTSAM, no
Python ``CustomFactor``). The neglected curvature term is ``d^2 / (2 R)``
for a linearisation point ``d`` off horizontally: 7 mm for ``d`` = 300 m.
"""

from __future__ import annotations

import numpy as np

from fgnlos.gnss.geometry import ecef_to_geodetic_rad

from .base import LinearRowDiagnostics, LinearRows


class HeightSource:
    """One height row per epoch on the position state ``ctx.keys.x`` (ECEF Point3).

    height_m : antenna ellipsoidal height [m] (ground height + antenna height above it)
    sigma_m : how well it is known [m] (road grade, antenna mounting, geoid model)
    """

    name = "height"

    def __init__(self, height_m: float, sigma_m: float = 0.3):
        if not (np.isfinite(height_m) and sigma_m > 0):
            raise ValueError(f"height source: height_m must be finite and sigma_m positive, got {height_m!r}, {sigma_m!r}")
        self.height_m, self.sigma_m = float(height_m), float(sigma_m)
        self.n_rows = 0

    def add(self, ctx) -> None:
        x0 = np.asarray(ctx.lin_pos_ecef_m, dtype=float)
        if not np.all(np.isfinite(x0)) or not np.any(x0):
            return  # no linearisation point (a snapshot from the Earth's centre)
        lat, lon, h = ecef_to_geodetic_rad(x0)
        up = np.array([np.cos(lat) * np.cos(lon), np.cos(lat) * np.sin(lon), np.sin(lat)], dtype=float)
        ctx.linear.append(LinearRows([(ctx.keys.x, up[None, :])], np.array([up @ x0 + self.height_m - float(h)]), self.sigma_m))
        ctx.report(LinearRowDiagnostics(self.name, "height", np.zeros(1, dtype=int), ctx.graph.size(), table_rows=False))
        self.n_rows += 1
