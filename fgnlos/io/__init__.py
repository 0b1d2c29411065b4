"""Inputs and outputs for the tools users already have.

* :func:`write_exports`: TUM trajectories (evo), KML and GeoJSON tracks.
* :func:`write_report`: a self-contained ``report.html`` per run.
* :mod:`fgnlos.io.smartloc`: the libRSF/smartLoc text format
  (:func:`load_smartloc_drive` is the pipeline's ``kind: smartloc`` loader).
"""

from .exports import write_exports
from .report import write_report
from .smartloc import load_smartloc_drive, read_smartloc_input, read_smartloc_truth

__all__ = ["write_exports", "write_report", "load_smartloc_drive", "read_smartloc_input", "read_smartloc_truth"]
