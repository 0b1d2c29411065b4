"""Factor sources: what each measurement or model adds to one epoch's graph.

Adding a factor type is one class with an ``add(ctx)`` method (the
:class:`FactorSource` protocol). The engine builds, for every epoch, an
:class:`EpochContext` holding the epoch's state keys, the keys of the previous
epoch of the chain, the linearisation point and the table rows; it then calls
``extra_sources`` first and the built-in sources after. A source

* appends factors to ``ctx.graph`` (and, for new states of its own, initial
  values to ``ctx.values`` and smoother timestamps to ``ctx.stamps``),
* marks the table rows it consumed in ``ctx.claimed`` so the plain
  :class:`PseudorangeSource` skips them (e.g. an NLOS-corrected factor whose
  reflection delay depends on the receiver position replaces the plain one
  for the rows it handles), and counts them in ``ctx.n_used``,
* appends a :class:`FactorRecord` per measurement factor so the engine can
  report its robust weight at the final estimate (``n_downweighted``).

Everything here uses GTSAM's native factors: a Python ``CustomFactor`` costs
0.1-0.5 ms per factor per iteration (docs/facts.md), 100x a native one. The
linear between-epoch models (constant velocity, clock bias/drift) have no
native GTSAM factor over Point3/double keys, so they are native
``JacobianFactor``s wrapped in ``LinearContainerFactor`` (exact, since the
models are linear in the states).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import gtsam
import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.types import RangeTable

from .params import GraphParams
from .robust import m_estimator, noise


def pos_key(k: int) -> int:
    return gtsam.symbol("x", k)


def vel_key(k: int) -> int:
    return gtsam.symbol("v", k)


def drift_key(k: int) -> int:
    """Receiver clock drift [s/s], one per epoch (shared by the constellations)."""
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
class FactorRecord:
    """A measurement factor of one table row (for robust-weight diagnostics)."""

    row: int
    factor: object
    sigma: float
    estimator: object  # gtsam mEstimator or None (Gaussian)
    kind: str = "pseudorange"
    index: int = -1  # position of the factor in its epoch's graph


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
    prev_values: object = None  # gtsam.Values of the previous epoch's states (linearisation point)
    graph: object = field(default_factory=lambda: gtsam.NonlinearFactorGraph())
    values: object = field(default_factory=lambda: gtsam.Values())
    stamps: dict = field(default_factory=dict)  # key -> t_s for the fixed-lag smoother
    records: list = field(default_factory=list)
    n_used: int = 0  # pseudorange-type measurements added

    @property
    def start(self) -> bool:
        return self.prev is None


class FactorSource(Protocol):
    """Adds one kind of factors to an epoch; see the module docstring."""

    name: str

    def add(self, ctx: EpochContext) -> None: ...


def _linear(keys_blocks, sigma: float, lin, x0):
    """Native linear factor ``sum_i A_i x_i = 0`` with isotropic ``sigma``.

    ``lin`` is a gtsam.Values holding (at least) these keys, ``x0`` their
    values in it as arrays. LinearContainerFactor keeps the Jacobian
    ``A (x - x0) - b`` with ``b = -sum A_i x0_i``, which equals the linear
    model exactly for vector-space states. (Sharing one ``lin`` per epoch
    avoids building Values in Python: inserting a double into a Values
    costs 22 us through pybind11's overload list, a Point3 1 us.)
    """
    args = []
    b = 0.0
    for (key, A), x in zip(keys_blocks, x0):
        args += [key, A]
        b = b - A @ np.atleast_1d(x)
    # Isotropic, not Diagonal.Sigmas: the latter's "smart" mode turns sigmas
    # below about 1e-8 into a hard Constrained model, and a clock sigma of
    # 1 m is 3.3e-9 s. As a constraint the clock chain was solved 0.1-1 m
    # wrong (checked against a dense least-squares solve of the same graph).
    jf = gtsam.JacobianFactor(*args, np.atleast_1d(b), gtsam.noiseModel.Isotropic.Sigma(len(np.atleast_1d(b)), float(sigma)))
    return gtsam.LinearContainerFactor(jf, lin)


_I3 = np.eye(3)


class PseudorangeSource:
    """GTSAM ``PseudorangeFactor`` per unclaimed row (satellite clock 0: already applied).

    Noise sigma is the table's ``sigma_m`` (eq. 12 weights), optionally robust.
    """

    name = "pseudorange"

    def __init__(self, params: GraphParams):
        self.estimator = m_estimator(params.kernel, params.threshold(params.kernel))

    def add(self, ctx: EpochContext) -> None:
        t = ctx.table
        rows = ctx.rows[~ctx.claimed[ctx.rows]]
        sys = t.sat[rows].astype("<U1")
        xk = ctx.keys.x
        for r, s in zip(rows.tolist(), sys.tolist()):
            sigma = float(t.sigma_m[r])
            f = gtsam.PseudorangeFactor(xk, ctx.keys.clocks[s], float(ctx.pr_m[r]), t.sat_pos_ecef_m[r], 0.0, noise(sigma, self.estimator))
            ctx.records.append(FactorRecord(r, f, sigma, self.estimator, index=ctx.graph.size()))
            ctx.graph.add(f)
        ctx.claimed[rows] = True
        ctx.n_used += len(rows)


class DopplerSource:
    """GTSAM ``DopplerFactor(v_k, b_{k-1}, b_k)``: range rate from the RINEX D observation.

    GTSAM's model (checked numerically in tests/graph/test_factors.py):
    ``-lambda*D = u.(v_sat - v_rx) + Sagnac rate + c*(b_k - b_{k-1})/dt - c*drift_sat``
    with ``u`` the line of sight from the (fixed) linearisation position, so
    the clock drift enters through the two bias states; the RINEX sign
    convention (positive Doppler for an approaching satellite) fits as is.
    Skipped at a chain start and for a constellation whose clock jumped.
    """

    name = "doppler"

    def __init__(self, params: GraphParams):
        self.estimator = m_estimator(params.doppler_kernel, params.threshold(params.doppler_kernel))
        self.sigma = float(params.doppler_sigma_mps)

    def add(self, ctx: EpochContext) -> None:
        if ctx.prev is None or ctx.keys.v is None:
            return
        t = ctx.table
        rows = ctx.rows[ctx.doppler_ok[ctx.rows]]
        dt = float(ctx.dt_s)
        model = noise(self.sigma, self.estimator)
        for r, s in zip(rows.tolist(), t.sat[rows].astype("<U1").tolist()):
            if not ctx.linked.get(s, False):
                continue
            drift = float(t.sat_clock_drift_sps[r])
            f = gtsam.DopplerFactor(
                ctx.keys.v, ctx.prev.clocks[s], ctx.keys.clocks[s], float(t.doppler_hz[r]), float(t.wavelength_m[r]),
                t.sat_pos_ecef_m[r], t.sat_vel_ecef_mps[r], ctx.lin_pos_ecef_m, dt,
                drift if np.isfinite(drift) else 0.0, model,
            )
            ctx.records.append(FactorRecord(r, f, self.sigma, self.estimator, kind="doppler", index=ctx.graph.size()))
            ctx.graph.add(f)


class MotionSource:
    """Between-epoch models: motion (cv / rw), clock bias and drift; priors at a chain start.

    Process noise (stated in :class:`GraphParams`): constant velocity
    ``x_k - x_{k-1} - dt*v_k`` sigma ``a*dt^2/2 + floor*sqrt(dt)`` and
    ``v_k - v_{k-1}`` sigma ``a*dt``; random walk ``x_k - x_{k-1}`` sigma
    ``rw*dt``; clock ``b_k - b_{k-1} - dt*d_k`` sigma
    ``clock_sigma_m*sqrt(dt)/c``; drift ``d_k - d_{k-1}`` sigma
    ``drift_sigma_mps*sqrt(dt)/c``. Clock states are in seconds (GTSAM's
    pseudorange factors take seconds), hence the divisions by c.
    """

    name = "motion"

    def __init__(self, params: GraphParams):
        self.p = params

    def add(self, ctx: EpochContext) -> None:
        p, g, kk = self.p, ctx.graph, ctx.keys
        c = SPEED_OF_LIGHT_MPS
        if ctx.prev is None:
            if kk.v is not None:
                g.add(gtsam.PriorFactorPoint3(kk.v, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, p.vel_prior_sigma_mps)))
            g.add(gtsam.PriorFactorDouble(kk.d, 0.0, gtsam.noiseModel.Isotropic.Sigma(1, p.drift_prior_sigma_mps / c)))
            return
        dt = float(ctx.dt_s)
        pv = ctx.prev
        ps, cs = ctx.prev_state, ctx.init_state
        lin = gtsam.Values(ctx.values)
        lin.insert(ctx.prev_values)
        if kk.v is not None:
            s_pos = p.accel_sigma_mps2 * dt * dt / 2 + p.pos_sigma_floor_m * np.sqrt(dt)
            g.add(_linear([(pv.x, -_I3), (kk.x, _I3), (kk.v, -dt * _I3)], s_pos, lin, [ps.pos, cs.pos, cs.vel]))
            g.add(gtsam.BetweenFactorPoint3(pv.v, kk.v, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, p.accel_sigma_mps2 * dt)))
        else:
            g.add(gtsam.BetweenFactorPoint3(pv.x, kk.x, np.zeros(3), gtsam.noiseModel.Isotropic.Sigma(3, p.rw_sigma_mps * dt)))
        g.add(gtsam.BetweenFactorDouble(pv.d, kk.d, 0.0, gtsam.noiseModel.Isotropic.Sigma(1, p.drift_sigma_mps * np.sqrt(dt) / c)))
        s_clk = p.clock_sigma_m * np.sqrt(dt) / c
        one = np.ones((1, 1))
        for s, key in kk.clocks.items():
            if ctx.linked.get(s, False):
                g.add(_linear([(pv.clocks[s], -one), (key, one), (kk.d, -dt * one)], s_clk, lin, [ps.clocks[s], cs.clocks[s], cs.drift]))
