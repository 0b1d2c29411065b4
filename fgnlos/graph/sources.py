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

from fgnlos.gnss.constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.types import RangeTable

from .params import GraphParams
from .robust import m_estimator, noise, weight_fn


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
    plain: "PlainPseudoranges | None" = None  # the PseudorangeSource's rows (their weights computed in numpy)
    linear_doppler: tuple | None = None  # (start in records, rows) of the Gaussian Doppler rows in ``linear`` (weight 1)

    @property
    def start(self) -> bool:
        return self.prev is None

    def los_at(self, rows: np.ndarray) -> np.ndarray | None:
        """Line of sight of ``rows`` (a subset of ``self.rows``) from the cached one, else None."""
        if self.los is None:
            return None
        return self.los[np.searchsorted(self.los_rows, rows)]


@dataclass
class PlainPseudoranges:
    """The rows :class:`PseudorangeSource` put into an epoch, for vectorised robust weights.

    Their FactorRecords are ``ctx.records[start:start + len(rows)]``, in
    ``rows`` order; each factor is GTSAM's ``PseudorangeFactor`` on
    (``keys.x``, ``keys.clocks[system]``) with satellite clock 0, so its
    residual at a state is ``range + Sagnac + c*b - pr`` (computed with
    numpy in :meth:`fgnlos.graph.engine.Output.record`).
    """

    rows: np.ndarray  # (m,) table rows
    system: list  # (m,) constellation letter of each row
    start: int  # index of the first of their records in ctx.records
    sigma_m: np.ndarray  # (m,)
    weight: object  # vectorised weight function of the whitened residual (robust.weight_fn), None for Gaussian


class FactorSource(Protocol):
    """Adds one kind of factors to an epoch; see the module docstring."""

    name: str

    def add(self, ctx: EpochContext) -> None: ...


@dataclass
class LinearRows:
    """Rows of a linear model ``sum_i A_i x_i = rhs`` with per-row sigma (not yet whitened).

    ``blocks``: (key, A_i) pairs, at most three (the largest JacobianFactor
    GTSAM's Python wrapper builds); A_i is (m, dim x_i).
    """

    blocks: list
    rhs: np.ndarray  # (m,)
    sigma: float  # same for every row


def linear_factor(items, lin, x0: dict, eliminate=()):
    """One native factor for all linear rows of an epoch (see :class:`LinearRows`).

    Each item is whitened by hand (A/sigma, b/sigma, unit noise) rather than
    given a Diagonal noise model: Diagonal.Sigmas turns sigmas below about
    1e-8 into hard constraints, and a clock sigma of 1 m is 3.3e-9 s (as a
    constraint the clock chain was solved 0.1-1 m wrong). The items are
    combined into a single JacobianFactor (GTSAM combines a
    GaussianFactorGraph natively) wrapped in a LinearContainerFactor, which
    keeps ``A (x - x0) - b`` with ``b = rhs - sum A_i x0_i``: exact for these
    vector-space states at any linearisation point ``x0``. One factor per
    epoch instead of one per model/Doppler row is what halves iSAM2's update
    (benchmarks/bench_graph.py). ``lin`` is a gtsam.Values holding the keys,
    ``x0`` their values there as arrays.

    ``eliminate``: auxiliary keys that appear in these rows only (e.g. the
    TDCP clock changes, :mod:`fgnlos.graph.tdcp`); GTSAM eliminates them
    from the epoch's rows (exact marginalisation of a linear system), so
    they never become smoother states, and the remaining factor may then
    touch more than the three keys a wrapper-built JacobianFactor can. Their
    ``x0`` must be given (any value: they are not in ``lin``). With them,
    all rows go through ONE ``gtsam.EliminateQR`` (15 us): the result is
    triangular, at most (columns + 1) rows (18 instead of about 40 for a
    TDCP epoch), with the same least-squares error, its constant included
    (tests/graph/test_performance_paths.py); the partial sequential
    elimination of the TDCP rows plus a combine it replaces cost 50-60 us
    an epoch. Without ``eliminate`` the rows are stacked as they are (the
    same numbers as before the QR path; it measured no faster for them).
    """
    gfg = gtsam.GaussianFactorGraph()
    for it in items:
        w = 1.0 / float(it.sigma)
        b = it.rhs
        args = []
        for key, A in it.blocks:
            x = x0[key]
            b = b - (A @ x if A.shape[1] > 1 else A[:, 0] * x)
            args += (key, A * w if w != 1.0 else A)  # TDCP rows come whitened already (sigma 1)
        gfg.add(gtsam.JacobianFactor(*args, b * w if w != 1.0 else b, _unit(len(b))))
    if not eliminate:
        return gtsam.LinearContainerFactor(gtsam.JacobianFactor(gfg) if gfg.size() > 1 else gfg.at(0), lin)
    order = gtsam.Ordering()
    for key in eliminate:
        order.push_back(key)
    # One dense Householder QR of all the epoch's rows (GTSAM's EliminateQR; QR, not Cholesky: the
    # clock columns are c = 3e8 times the position columns): the ``eliminate`` columns first, whose
    # conditional is dropped (exact marginalisation), and the rest triangularised, so the factor has
    # at most (columns + 1) rows instead of one per row -- the same least-squares system, including
    # its constant ||residual||^2 (the last row of R of [A | b]).
    return gtsam.LinearContainerFactor(gtsam.EliminateQR(gfg, order)[1], lin)


_UNIT: dict = {}


def _unit(m: int):
    """Cached unit noise model of dimension m (creating one per item cost 1-2 us each)."""
    u = _UNIT.get(m)
    if u is None:
        u = _UNIT[m] = gtsam.noiseModel.Unit.Create(m)
    return u


def _linear(keys_blocks, sigma: float, lin, x0):
    """Native linear factor ``sum_i A_i x_i = 0`` with isotropic ``sigma`` (one model)."""
    keys = [k for k, _ in keys_blocks]
    m = np.asarray(keys_blocks[0][1]).shape[0]
    blocks = [(k, np.asarray(A, dtype=float).reshape(m, -1)) for k, A in keys_blocks]
    return linear_factor([LinearRows(blocks, np.zeros(m), sigma)], lin, dict(zip(keys, x0)))


_I3 = np.eye(3)


class PseudorangeSource:
    """GTSAM ``PseudorangeFactor`` per unclaimed row (satellite clock 0: already applied).

    Noise sigma is the table's ``sigma_m`` (eq. 12 weights), optionally robust.
    """

    name = "pseudorange"

    def __init__(self, params: GraphParams):
        self.estimator = m_estimator(params.kernel, params.threshold(params.kernel))
        self.weight = weight_fn(params.kernel, params.threshold(params.kernel))

    def add(self, ctx: EpochContext) -> None:
        t = ctx.table
        rows = ctx.rows[~ctx.claimed[ctx.rows]]
        sys = t.sat[rows].astype("<U1").tolist()
        xk, clocks, est = ctx.keys.x, ctx.keys.clocks, self.estimator
        sigma = t.sigma_m[rows]
        sat = t.sat_pos_ecef_m[rows]  # one gather, not a view per row
        graph, records = ctx.graph, ctx.records
        ctx.plain = PlainPseudoranges(rows, sys, len(records), sigma, self.weight)
        i = graph.size()
        for j, (r, s, sg, pr) in enumerate(zip(rows.tolist(), sys, sigma.tolist(), ctx.pr_m[rows].tolist())):
            f = gtsam.PseudorangeFactor(xk, clocks[s], pr, sat[j], 0.0, noise(sg, est))
            records.append(FactorRecord(r, f, sg, est, "pseudorange", i + j))
            graph.add(f)
        ctx.claimed[rows] = True
        ctx.n_used += len(rows)


class DopplerSource:
    """Doppler range-rate rows on ``(v_k, b_{k-1}, b_k)``, GTSAM ``DopplerFactor``'s model.

    GTSAM's model (checked numerically in tests/graph/test_factors.py):
    ``-lambda*D = u.(v_sat - v_rx) + Sagnac rate + c*(b_k - b_{k-1})/dt - c*drift_sat``
    with ``u`` the line of sight from the (fixed) linearisation position, so
    the clock drift enters through the two bias states; the RINEX sign
    convention (positive Doppler for an approaching satellite) fits as is.
    Skipped at a chain start and for a constellation whose clock jumped.

    With the Gaussian Doppler kernel (default) the model is linear in the
    states, so the rows are computed here with numpy, vectorised over the
    epoch, and go into the epoch's single linear factor (tested equal to
    ``DopplerFactor``'s linearisation): 15-20 native DopplerFactors per
    epoch cost more in iSAM2 than all pseudoranges. A robust Doppler kernel
    keeps one ``DopplerFactor`` per row (a robust model needs a nonlinear
    factor).
    """

    name = "doppler"

    def __init__(self, params: GraphParams):
        self.estimator = m_estimator(params.doppler_kernel, params.threshold(params.doppler_kernel))
        self.sigma = float(params.doppler_sigma_mps)
        self._model = noise(self.sigma, self.estimator)

    def add(self, ctx: EpochContext) -> None:
        if ctx.prev is None or ctx.keys.v is None:
            return
        t = ctx.table
        rows = ctx.rows[ctx.doppler_ok[ctx.rows]]
        if len(rows) == 0:
            return
        sys = t.sat[rows].astype("<U1")
        unlinked = [s for s in ctx.keys.clocks if not ctx.linked.get(s, False)]
        if unlinked:
            keep = ~np.isin(sys, unlinked)
            rows, sys = rows[keep], sys[keep]
        if len(rows) == 0:
            return
        dt = float(ctx.dt_s)
        drift = t.sat_clock_drift_sps[rows]
        drift = np.where(np.isfinite(drift), drift, 0.0)
        if self.estimator is not None:
            for r, s, dr in zip(rows.tolist(), sys.tolist(), drift.tolist()):
                f = gtsam.DopplerFactor(
                    ctx.keys.v, ctx.prev.clocks[s], ctx.keys.clocks[s], float(t.doppler_hz[r]), float(t.wavelength_m[r]),
                    t.sat_pos_ecef_m[r], t.sat_vel_ecef_mps[r], ctx.lin_pos_ecef_m, dt, dr, self._model,
                )
                ctx.records.append(FactorRecord(r, f, self.sigma, self.estimator, kind="doppler", index=ctx.graph.size()))
                ctx.graph.add(f)
            return
        A_v, a_clk, rhs = doppler_rows(t.sat_pos_ecef_m[rows], t.sat_vel_ecef_mps[rows], ctx.lin_pos_ecef_m,
                                       t.doppler_hz[rows] * t.wavelength_m[rows], drift, dt, ctx.los_at(rows))
        for s in sorted(set(sys.tolist())):
            m = sys == s
            ctx.linear.append(LinearRows([(ctx.keys.v, A_v[m]), (ctx.prev.clocks[s], -a_clk[m][:, None]), (ctx.keys.clocks[s], a_clk[m][:, None])], rhs[m], self.sigma))
        idx = ctx.graph.size()  # the linear factor the engine appends after the sources
        ctx.linear_doppler = (len(ctx.records), rows)
        ctx.records.extend(FactorRecord(r, None, self.sigma, None, kind="doppler", index=idx) for r in rows.tolist())


def doppler_rows(sat_pos_ecef_m, sat_vel_ecef_mps, lin_pos_ecef_m, lambda_doppler_mps, sat_drift_sps, dt_s, los=None):
    """Linear Doppler model of GTSAM 4.3 ``DopplerFactor`` as rows ``A_v v + a (b_k - b_{k-1}) = rhs``.

    Hand-written (vectorised) because the wrapper has no way to get many
    factors' Jacobians in one call; tests/graph/test_factors.py checks it
    against ``DopplerFactor.linearize``. Model::

        u.(v_s - v) + w_e/c (vs_x r_y + s_x v_y - vs_y r_x - s_y v_x) + c (b_k - b_{k-1})/dt - c d_s = -lambda D

    with ``u`` the unit line of sight (Sagnac-rotated, as
    :func:`fgnlos.gnss.geometry.geometric_range`) from ``r`` =
    ``lin_pos_ecef_m`` (``los``: that unit vector when already computed). Returns ``A_v`` (m,3) [-], ``a`` (m,) = c/dt
    [m/s per s of clock], ``rhs`` (m,) [m/s].
    """
    s = np.asarray(sat_pos_ecef_m, dtype=float)
    vs = np.asarray(sat_vel_ecef_mps, dtype=float)
    r = np.asarray(lin_pos_ecef_m, dtype=float)
    u = los if los is not None else geometric_range(s, np.broadcast_to(r, s.shape))[1]
    k = OMEGA_EARTH_RADPS / SPEED_OF_LIGHT_MPS
    A_v = -u + k * np.stack([-s[:, 1], s[:, 0], np.zeros(len(s))], axis=1)
    const = np.einsum("ij,ij->i", u, vs) + k * (vs[:, 0] * r[1] - vs[:, 1] * r[0]) - SPEED_OF_LIGHT_MPS * np.asarray(sat_drift_sps, dtype=float)
    rhs = -np.asarray(lambda_doppler_mps, dtype=float) - const
    a = np.full(len(s), SPEED_OF_LIGHT_MPS / float(dt_s))
    return A_v, a, rhs


class MotionSource:
    """Between-epoch models: motion (cv / rw), clock bias and drift; priors at a chain start.

    Process noise (stated in :class:`GraphParams`): constant velocity
    ``x_k - x_{k-1} - dt*v_k`` sigma ``a*dt^2/2 + floor*sqrt(dt)`` and
    ``v_k - v_{k-1}`` sigma ``a*dt``; random walk ``x_k - x_{k-1}`` sigma
    ``rw*dt``; clock ``b_k - b_{k-1} - dt*d_k`` sigma
    ``clock_sigma_m*sqrt(dt)/c``; drift ``d_k - d_{k-1}`` sigma
    ``drift_sigma_mps*sqrt(dt)/c``. Clock states are in seconds (GTSAM's
    pseudorange factors take seconds), hence the divisions by c. All of
    these are linear: they go into the epoch's single linear factor
    (:func:`linear_factor`).
    """

    name = "motion"

    def __init__(self, params: GraphParams):
        self.p = params

    def add(self, ctx: EpochContext) -> None:
        p, kk, L = self.p, ctx.keys, ctx.linear
        c = SPEED_OF_LIGHT_MPS
        if ctx.prev is None:
            if kk.v is not None:
                L.append(LinearRows([(kk.v, _I3)], np.zeros(3), p.vel_prior_sigma_mps))
            L.append(LinearRows([(kk.d, _ONE)], np.zeros(1), p.drift_prior_sigma_mps / c))
            return
        dt = float(ctx.dt_s)
        pv = ctx.prev
        if kk.v is not None:
            s_pos = p.accel_sigma_mps2 * dt * dt / 2 + p.pos_sigma_floor_m * np.sqrt(dt)
            L.append(LinearRows([(pv.x, -_I3), (kk.x, _I3), (kk.v, -dt * _I3)], _Z3, s_pos))
            L.append(LinearRows([(pv.v, -_I3), (kk.v, _I3)], _Z3, p.accel_sigma_mps2 * dt))
        else:
            L.append(LinearRows([(pv.x, -_I3), (kk.x, _I3)], _Z3, p.rw_sigma_mps * dt))
        L.append(LinearRows([(pv.d, -_ONE), (kk.d, _ONE)], _Z1, p.drift_sigma_mps * np.sqrt(dt) / c))
        s_clk = p.clock_sigma_m * np.sqrt(dt) / c
        for s, key in kk.clocks.items():
            if ctx.linked.get(s, False):
                L.append(LinearRows([(pv.clocks[s], -_ONE), (key, _ONE), (kk.d, -dt * _ONE)], _Z1, s_clk))


_ONE = np.ones((1, 1))
_Z1 = np.zeros(1)
_Z3 = np.zeros(3)
