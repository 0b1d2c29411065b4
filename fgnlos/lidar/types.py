"""Containers of the LiDAR perception stage, shared with NLOS reasoning and
the simulation (which produces the same container from its city truth)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Facades:
    """k building facades (vertical rectangles) in the local ENU frame at the antenna.

    Each facade spans horizontally from its bottom corners below ``e_enu_m`` to
    those below ``f_enu_m`` and vertically from ``bottom_z_m`` to the top edge
    E-F (the top edge of the building, TEB, eq. 3, after the height extension of
    Algorithm 2). Coordinates are metres relative to the antenna phase centre.
    """

    e_enu_m: np.ndarray  # (k,3) top corner E
    f_enu_m: np.ndarray  # (k,3) top corner F
    bottom_z_m: np.ndarray  # (k,) up coordinate of the facade's lower edge (street level)
    normal_enu: np.ndarray  # (k,3) unit horizontal normal, pointing from the facade toward the antenna
    normal_distance_m: np.ndarray  # (k,) perpendicular distance antenna -> facade plane
    alpha_m: np.ndarray  # (k,) eq. 2: distance antenna -> facade centre (the paper's alpha)
    truncated: np.ndarray  # (k,) bool: height not extended and the scan reached the top of the FOV
    ids: np.ndarray | None = None  # (k,) facade ids (city ids in simulation)
    # How well the facade is known (perception and the facade map fill these; None: unknown, and
    # Algorithm 3 uses its fixed theta_thres / S_threshold; see ``fgnlos.nlos.detection``):
    end_sigma_m: np.ndarray | None = None  # (k,2) std of E's and F's horizontal position along the wall [m]
    top_sigma_m: np.ndarray | None = None  # (k,) std of the top edge's height [m]
    # (k,) bool, None: all False. A temporary blocker: the face of a bus-sized object the scan
    # sees now (a parked or moving double-decker), not a building. It blocks in its own frame,
    # is never kept in the facade map and its top is the scanned one (no height-list extension).
    temporary: np.ndarray | None = None
    # Where the top came from (perception fills these; None: unknown). ``scanned_top_z_m`` (k,) the
    # up coordinate of the highest return on the facade (a lower bound of its top); ``list_depth_m``
    # (k,) how far behind the facade's plane the height-list building that gave its top stands
    # (its footprint centre) [m], NaN where the top is the scanned one.
    scanned_top_z_m: np.ndarray | None = None
    list_depth_m: np.ndarray | None = None
    # Frame-level, not per facade: the far tops this frame's scan saw (``lidar.perception.far_tops``),
    # (m,5) rows (east, north, up of the highest return in a ground cell, seen, free_m) in antenna
    # ENU; seen 1 where the beam above that return passed over the cell (the top is the return), 0
    # where the top beam itself made it (a lower bound); free_m the horizontal range from the antenna
    # to which that beam above travels within the sensor's range. The facade map keeps them.
    far_tops_enu_m: np.ndarray | None = None
    # Frame-level, not per facade: the height list's buildings around the antenna (perception fills
    # it from a ``PointHeightList``), (m,3) rows (east, north of the listed point, a footprint centre,
    # and up of its roof) in antenna ENU [m]. They stand where the scan sees no wall (a tower behind
    # the front row, a block across a junction); the reflector choice tests its legs against them
    # (``NlosParams.list_column_radius_m``).
    list_columns_enu_m: np.ndarray | None = None

    def __post_init__(self):
        if self.ids is None:
            self.ids = np.arange(len(self.bottom_z_m))
        if (self.end_sigma_m is None) != (self.top_sigma_m is None):
            raise ValueError("Facades: end_sigma_m and top_sigma_m are given together or not at all")

    @property
    def temporary_mask(self) -> np.ndarray:
        """(k,) bool: which facades are temporary blockers (``temporary``; all False when None)."""
        if self.temporary is None:
            return np.zeros(self.n, bool)
        return np.asarray(self.temporary, bool).reshape(self.n)

    @property
    def has_sigma(self) -> bool:
        return self.end_sigma_m is not None

    @property
    def n(self) -> int:
        return len(self.bottom_z_m)

    def top_edge_az_el(self):
        """Skyplot azimuth/elevation [rad] of E and F: (e_az, e_el, f_az, f_el)."""
        from fgnlos.frames import enu_to_az_el

        e_az, e_el = enu_to_az_el(self.e_enu_m)
        f_az, f_el = enu_to_az_el(self.f_enu_m)
        return e_az, e_el, f_az, f_el

    @staticmethod
    def empty() -> "Facades":
        z3 = np.zeros((0, 3))
        z = np.zeros(0)
        return Facades(z3, z3.copy(), z, z3.copy(), z.copy(), z.copy(), np.zeros(0, bool))
