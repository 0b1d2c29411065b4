"""One drive model: a GNSS source plus optional providers (facades, IMU, odometry, truth).

A :class:`Drive` is what every estimator loop (:mod:`fgnlos.run`) works on,
whatever produced it:

=============  ============================================  ==========================================
source         GNSS rows                                     providers it can yield
=============  ============================================  ==========================================
``rinex``      RINEX obs + nav (:mod:`fgnlos.drives.rinex`)  LiDAR frames (``lidar.frames``), IMU
                                                             (``ins.imu``), building map
                                                             (``map.buildings``), odometry CSV
                                                             (``data.odometry``), truth
``recorded``   a ``drive.yaml`` recording: RINEX plus its    as ``rinex``, filled from the recording;
               files (:mod:`fgnlos.drives.rinex`)            dead-reckoning odometer (Doppler speed +
                                                             INS/IMU heading)
``smartloc``   libRSF/smartLoc text (:mod:`fgnlos.io`)       odometry (``odom3`` lines), truth
``sim``        the simulator (:mod:`fgnlos.drives.sim`)      facades (scans or the city), IMU,
                                                             odometer, truth, NLOS truth labels
=============  ============================================  ==========================================

:func:`available_inputs` answers from the config alone which inputs a drive
will have, so that :func:`fgnlos.methods.check_methods` refuses a method
before any file is read. Facade providers are looked up by name in
:data:`FACADE_SOURCES` (``lidar``, ``sim``, and the ``map`` slot that the
building-map stage fills with :func:`register_facade_source`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.gnss.types import RangeTable, Solution, Truth

from .odometry import heading_inputs

KINDS = ("rinex", "recorded", "smartloc", "sim")


@dataclass
class NlosTruth:
    """Per-row truth of a simulated drive: kind (0 LOS, 1 single, 2 double, 3 diffracted) and extra path [m]."""

    kind: np.ndarray
    delay_m: np.ndarray


@dataclass
class Drive:
    """A loaded drive: the weighted RangeTable, its WLS, and the providers of the aids it has.

    table : usable rows with eq. 12 (or configured) sigmas, no NLOS handling yet
    wls : the WLS of ``table`` (the graphs' initial values, and method ``wls``)
    x0_ecef_m : starting point of the WLS on the NLOS-handled tables (None: the table's reference)
    facades : callable ``(drive, progress) -> list[Facades | None]`` per epoch, or None
    facade_source : its name in :data:`FACADE_SOURCES` (the provider may fall back, e.g. 'lidar+map' -> 'lidar')
    facade_anchor_ecef_m : (E,3) antenna positions at which world-fixed facades were expressed
        (``nlos.position_dependent``); None when the facades are measured relative to the antenna
    imu : callable ``(ins_params) -> ImuData``, or None
    odometry : smartLoc odometry records (:class:`fgnlos.io.odometry.Odometry`), or None
    nav_origin_ecef_m : origin of the INS navigation frame (None: the first GNSS fix)
    preprocess_s : shared work before any method [s] (reading, orbits, simulation, WLS init ...)
    """

    name: str
    kind: str
    table: RangeTable
    wls: Solution
    truth: Truth | None = None
    truth_tolerance_s: float = 0.1
    x0_ecef_m: np.ndarray | None = None
    facades: Callable | None = None
    facade_source: str = ""
    facade_anchor_ecef_m: np.ndarray | None = None
    facade_status: str = ""  # set by the provider: every NLOS method's epochs say it in status (e.g. a map not used)
    facade_info: dict = field(default_factory=dict)  # the provider's own statistics (metrics.json "facade_source")
    imu: Callable | None = None
    odometry: object | None = None
    nav_origin_ecef_m: np.ndarray | None = None
    nlos_truth: NlosTruth | None = None
    preprocess_s: dict = field(default_factory=dict)
    warnings: list = field(default_factory=list)
    source: object | None = None  # the source's own object (SimDrive, ObsData ...) for its outputs
    metrics_hook: Callable | None = None  # (drive, applied) -> extra metrics.json entries
    outputs_hook: Callable | None = None  # (drive, out_dir, applied, facades) -> None

    @property
    def n_epochs(self) -> int:
        return self.table.n_epochs


# facade providers by name: (cfg) -> callable(drive, progress) -> list[Facades | None]
def _lidar_factory(cfg, drive):
    from .rinex import lidar_facades

    return lidar_facades(cfg, drive)


# The 'sim' and 'lidar+map' sources are set by the simulator source itself (fgnlos.drives.sim.load_sim;
# 'lidar+map': simulated scans completed and aligned with map.buildings, fgnlos.nlos.lidar_map). A
# building map alone (map.buildings) is no per-epoch provider: the loop's map methods query it at
# the estimator's own linearisation point (fgnlos.run, fgnlos.nlos.map_methods).
FACADE_SOURCES: dict[str, Callable | None] = {"lidar": _lidar_factory, "sim": None, "lidar+map": None}


def register_facade_source(name: str, factory: Callable) -> None:
    """Plug a facade provider in: ``factory(cfg, drive)`` -> ``provide(drive, progress)`` -> list[Facades | None]."""
    FACADE_SOURCES[name] = factory


def facade_factory(name: str) -> Callable:
    """The registered factory of facade source ``name``; ConfigError naming its key when none is installed."""
    factory = FACADE_SOURCES.get(name)
    if factory is None:
        raise ConfigError("lidar.frames", f"no '{name}' facade provider is installed in this build (fgnlos.drives.register_facade_source)")
    return factory


def _given(value) -> bool:
    return value not in (None, "", [], {})


def facade_source_name(cfg: dict) -> str | None:
    """Which facade source the config gives the NLOS methods, or None."""
    kind = cfg.get("kind", "rinex")
    if _given((cfg.get("map") or {}).get("buildings")):
        # simulated scans and a map: both (fgnlos.nlos.lidar_map); otherwise the map alone
        if kind == "sim" and (cfg.get("lidar") or {}).get("source", "scan") == "scan":
            return "lidar+map"
        return "map"
    if kind == "sim":
        return "sim"
    if kind in ("rinex", "recorded") and _given((cfg.get("lidar") or {}).get("frames")):
        return "lidar"
    return None


def available_inputs(cfg: dict) -> set[str]:
    """Inputs (keys of :data:`fgnlos.methods.INPUT_KEYS`) the configured drive provides, from the config alone."""
    kind = cfg.get("kind", "rinex")
    out = set()
    if facade_source_name(cfg) is not None:
        out.add("facades")
    ins_src = (cfg.get("ins") or {}).get("imu")
    if kind == "sim" or (kind in ("rinex", "recorded") and _given(ins_src) and ins_src != "sim"):
        out.add("imu")
    if kind == "smartloc" or (kind in ("rinex", "recorded") and _given((cfg.get("data") or {}).get("odometry"))):
        out.add("odometry")
    # dead reckoning of the facade map and the window prior: the simulator's odometer, or a recording's
    # Doppler speed with a heading (fgnlos.drives.odometry.recorded_odometer; Doppler is checked on reading)
    if kind == "sim" or (kind in ("rinex", "recorded") and heading_inputs(cfg) is not None):
        out.add("odometer")
    return out


def load_drive(cfg: dict, needs: set[str], progress: bool = True) -> Drive:
    """Read or simulate the configured drive; ``needs`` (inputs the methods use) says which providers to set up."""
    kind = cfg.get("kind", "rinex")
    if kind in ("rinex", "recorded"):
        from .rinex import load_rinex

        return load_rinex(cfg, needs)
    if kind == "sim":
        from .sim import load_sim

        return load_sim(cfg, needs, progress)
    if kind == "smartloc":
        from .smartloc import load_smartloc

        return load_smartloc(cfg, needs)
    raise ConfigError("kind", f"unknown job kind '{kind}' ({', '.join(KINDS)})")


__all__ = ["Drive", "NlosTruth", "KINDS", "FACADE_SOURCES", "register_facade_source", "available_inputs",
           "facade_source_name", "facade_factory", "load_drive"]
