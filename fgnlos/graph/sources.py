"""The position/velocity/clock state model of the graph estimators: keys and the per-epoch context.

The factors themselves live in :mod:`fgnlos.factors` (one module per kind;
the protocol in :mod:`fgnlos.factors.base`). Per epoch the engine builds an
:class:`EpochContext` holding the epoch's state keys, the keys of the
previous epoch of the chain, the linearisation point and the table rows; it
then calls ``extra_sources`` first and the built-in sources after
(pseudoranges, motion and clock model, Doppler). The factor names are
re-exported here for code that imports them from this module.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from fgnlos.factors.base import FactorRecord, FactorSource, LinearRows, linear_factor
from fgnlos.factors.doppler import DopplerSource, doppler_rows
from fgnlos.factors.motion import MotionSource
from fgnlos.factors.pseudorange import PlainPseudoranges, PseudorangeSource
from fgnlos.gnss.types import RangeTable

from .params import GraphParams

__all__ = ["DopplerSource", "EpochContext", "EpochKeys", "FactorRecord", "FactorSource", "LinearRows", "MotionSource",
           "PlainPseudoranges", "PseudorangeSource", "clock_key", "doppler_rows", "drift_key", "linear_factor", "pos_key", "vel_key"]


def pos_key(k: int) -> int:
    return gtsam.symbol("x", k)


def vel_key(k: int) -> int:
    return gtsam.symbol("v", k)


def drift_key(k: int) -> int:
    """Receiver clock drift [s/s], one per epoch (shared by the constellations).

    Stored as a 1-vector, not a double: only linear factors touch it, and
    inserting a double into gtsam.Values costs 25-45 us through pybind11's
    overload list against 1.4 us for a vector.
    """
    return gtsam.symbol("d", k)


def clock_key(system: str, k: int) -> int:
    """Receiver clock bias [s] of one constellation ('G', 'C', ...) at epoch k."""
    return gtsam.symbol(system, k)


@dataclass
class EpochKeys:
    k: int
    x: int
    v: int | None  # None for the random-walk motion model
    d: int
    clocks: dict  # system -> key


@dataclass
class EpochContext:
    """Everything a source needs to add one epoch's factors (see module doc)."""

    table: RangeTable
    params: GraphParams
    k: int  # epoch index in the table
    t_s: float  # seconds since the first epoch of the table
    dt_s: float | None  # since the previous epoch of the chain; None at a chain start
    rows: np.ndarray  # valid pseudorange rows of this epoch (table row indices)
    pr_m: np.ndarray  # (n,) pseudorange to use (table pseudorange; NLOS delay already subtracted)
    doppler_ok: np.ndarray  # (n,) bool rows with a usable Doppler
    keys: EpochKeys
    prev: EpochKeys | None
    linked: dict  # system -> bool, clock tied to the previous epoch (False after a jump / new)
    lin_pos_ecef_m: np.ndarray  # (3,) initial value of the position (prediction or fix)
    claimed: np.ndarray  # (n,) bool, shared over sources
    init_state: object = None  # engine.State: initial values of this epoch's states
    prev_state: object = None  # engine.State: values of the previous epoch's states in prev_values
    prev_values: object = None  # gtsam.Values of the previous epoch's states (its initial values: linearisation point of the linear factors)
    graph: object = field(default_factory=lambda: gtsam.NonlinearFactorGraph())
    values: object = field(default_factory=lambda: gtsam.Values())
    stamps: dict = field(default_factory=dict)  # key -> t_s for the fixed-lag smoother
    records: list = field(default_factory=list)
    n_used: int = 0  # pseudorange-type measurements added
    linear: list = field(default_factory=list)  # LinearRows; the engine adds them as ONE factor after all sources
    los_rows: np.ndarray | None = None  # rows of ``los`` (this epoch's valid rows)
    los: np.ndarray | None = None  # (len(rows),3) unit line of sight at lin_pos_ecef_m (Sagnac-rotated satellite)
    rng: np.ndarray | None = None  # (len(rows),) geometric range (Sagnac included) at lin_pos_ecef_m [m]
    eliminate: list = field(default_factory=list)  # keys of ``linear`` eliminated before the smoother (see linear_factor)
    x0: dict = field(default_factory=dict)  # key -> array: values of this and the previous epoch's states in ``values``/``prev_values``
    diagnostics: list = field(default_factory=list)  # RowDiagnostics of the sources (fgnlos.factors.base)
    valid: np.ndarray | None = None  # (n,) bool usable-and-finite pseudorange rows of the table (the sources' exclusion counts)

    @property
    def start(self) -> bool:
        return self.prev is None

    def report(self, diag) -> None:
        """A source's rows of this epoch (a :class:`fgnlos.factors.base.RowDiagnostics`)."""
        self.diagnostics.append(diag)

    def los_at(self, rows: np.ndarray) -> np.ndarray | None:
        """Line of sight of ``rows`` (a subset of ``self.rows``) from the cached one, else None."""
        if self.los is None:
            return None
        return self.los[np.searchsorted(self.los_rows, rows)]




def _linear(keys_blocks, sigma: float, lin, x0):
    """Native linear factor ``sum_i A_i x_i = 0`` with isotropic ``sigma`` (one model)."""
    keys = [k for k, _ in keys_blocks]
    m = np.asarray(keys_blocks[0][1]).shape[0]
    blocks = [(k, np.asarray(A, dtype=float).reshape(m, -1)) for k, A in keys_blocks]
    return linear_factor([LinearRows(blocks, np.zeros(m), sigma)], lin, dict(zip(keys, x0)))
