"""Simulated urban-canyon drives with known NLOS truth.

Public entry: :func:`simulate_drive` (``SimParams`` -> ``SimDrive``). Heavy
imports (open3d) happen only when a scene is built.
:mod:`fgnlos.sim.synthetic_ranges` is the small one for estimator tests and
benchmarks: no buildings, just satellites on circular orbits, a receiver on a
road with a turn, and pseudoranges generated with exactly the estimators'
range model (:func:`~fgnlos.sim.synthetic_ranges.simulate_ranges`).
"""

from .drive import SimDrive, SimLabels, city_facades, simulate_drive
from .params import PRESETS, SimParams

__all__ = ["PRESETS", "SimDrive", "SimLabels", "SimParams", "city_facades", "simulate_drive"]
