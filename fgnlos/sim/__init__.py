"""Simulated urban-canyon drives with known NLOS truth.

Public entry: :func:`simulate_drive` (``SimParams`` -> ``SimDrive``). Heavy
imports (open3d) happen only when a scene is built.
"""

from .drive import SimDrive, SimLabels, city_facades, simulate_drive
from .params import PRESETS, SimParams

__all__ = ["PRESETS", "SimDrive", "SimLabels", "SimParams", "city_facades", "simulate_drive"]
