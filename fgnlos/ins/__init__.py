"""Tightly coupled GNSS/INS for the windowed smoother.

* :mod:`fgnlos.ins.imu`: :class:`ImuData`, the MEMS noise model
  :class:`ImuNoise`, input checks, CSV and ROS-bag readers (no GTSAM).
* :mod:`fgnlos.ins.params`: the ``ins:`` config section, the method
  grammar ``fgo_{window|batch}_ins[_nc][_<kernel>]`` and the
  ``graph.error_models`` entries the INS factors take (no GTSAM).
* :mod:`fgnlos.ins.estimator`: :func:`run_ins`, the iSAM2 fixed-lag
  smoother with ``CombinedImuFactor`` and ``PseudorangeFactorArm``.
* :mod:`fgnlos.ins.sources`: the factor sources, i.e. the extension point
  (docs/extending.md).

GTSAM is imported only when :func:`run_ins` runs.
"""

from .imu import ImuData, ImuNoise, check_imu, read_imu_csv, write_imu_csv
from .params import InsParams, ins_params, parse_ins_method

__all__ = ["ImuData", "ImuNoise", "InsParams", "check_imu", "ins_params", "parse_ins_method", "read_imu_csv",
           "run_ins", "write_imu_csv"]


def run_ins(table, method, imu, params=None, init=None, extra_sources=(), nav_origin_ecef_m=None):
    """See :func:`fgnlos.ins.estimator.run_ins` (imports GTSAM lazily)."""
    from .estimator import run_ins as _run

    return _run(table, method, imu, params, init, extra_sources, nav_origin_ecef_m)
