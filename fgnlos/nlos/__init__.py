"""NLOS detection and correction (Wen, Zhang & Hsu, NAVIGATION 2019, sec. 4).

Public API:
  NlosParams                   Table 1 thresholds + correction noise config
  detect_nlos(...)->NlosLabels Algorithm 3 ('skyplot' or 'exact' mode)
  paper_delay_m(alpha, el)     eq. 7-9: 2 alpha cos(el)
  choose_reflector(...)        image-method reflector -> Reflection
  apply_nlos(table, facades_per_epoch, correction) -> NlosApplied
  correction_for_method(name)  'wls_nc' -> 'paper' etc.
  nlos_sigma_m, epoch_available
  graph: fgnlos.nlos.graph_factor (mirror_satellites, nlos_factor_rows, ...),
         fgnlos.nlos.graph_source.MirroredNlosSource (FactorSource, imports GTSAM on use)
  cn0 level: fgnlos.nlos.cn0_template (fit_los_cn0: the drive's LOS C/N0 per elevation, the
         rule nlos.min_reflection_loss_db; correction.weak_rows: the rows called LOS that are as
         weak as a reflection, down-weighted by nlos.weak_sigma_scale)
  diagnosis: fgnlos.nlos.diagnosis (label_stats, missed_causes, correction_errors)
  figures: fgnlos.nlos.figures (matplotlib, imported on demand)
  facade map: fgnlos.nlos.facade_map (FacadeMap, dead_reckon, noisy_odometer, map_facades:
         facades of the last lidar.map_s seconds moved by dead reckoning);
         evaluation of the perception switches: python -m fgnlos.facade_map_study
"""

from .correction import (
    CORRECTIONS,
    NlosApplied,
    Reflection,
    apply_nlos,
    choose_reflector,
    correction_for_method,
    epoch_available,
    nlos_sigma_m,
    paper_delay_m,
)
from .detection import NlosLabels, detect_nlos, skyplot_xy_deg
from .params import NlosParams

__all__ = [
    "CORRECTIONS",
    "NlosApplied",
    "NlosLabels",
    "NlosParams",
    "Reflection",
    "apply_nlos",
    "choose_reflector",
    "correction_for_method",
    "detect_nlos",
    "epoch_available",
    "nlos_sigma_m",
    "paper_delay_m",
    "skyplot_xy_deg",
]
