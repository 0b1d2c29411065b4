"""smartLoc / libRSF text drives: corrected pseudoranges + satellite positions, odometry (``odom3``) and truth."""

from __future__ import annotations

import time
from pathlib import Path

from fgnlos.errors import ConfigError

from . import Drive


def load_smartloc(cfg: dict, needs: set[str]) -> Drive:
    from fgnlos.io.odometry import read_odometry, split_graph_config
    from fgnlos.io.smartloc import load_smartloc_drive

    t0 = time.perf_counter()
    table, wls, truth = load_smartloc_drive(cfg)
    drive = Drive(cfg["dataset"] or Path(cfg["data"]["input"]).name, "smartloc", table, wls, truth,
                  float(cfg["data"]["truth_tolerance_s"]))
    _, odo_params = split_graph_config(cfg.get("graph"))
    if odo_params is not None:
        odometry = read_odometry(cfg["data"]["input"])
        if odometry.n < 2:
            raise ConfigError("graph.odometry", f"is true but {cfg['data']['input']} has {odometry.n} odom3 lines (set graph.odometry=false)")
        drive.odometry = odometry
    drive.preprocess_s["read_and_wls_s"] = time.perf_counter() - t0
    return drive
