"""The NavState/bias state model of the GNSS/INS smoother: keys, per-epoch context, built-in factor sources.

The factors are in :mod:`fgnlos.factors` (IMU, clock, lever-arm
pseudorange, Doppler) and re-exported here. Same protocol as
:mod:`fgnlos.factors.base`: a source has a ``name`` and
an ``add(ctx)`` method; per epoch the estimator builds an
:class:`InsContext` (this epoch's and the previous epoch's keys, the
predicted states, the table rows, the IMU samples since the previous
epoch) and calls ``extra_sources`` first, then the built-in sources
(:func:`builtin_sources`). A source appends factors to ``ctx.graph``
(initial values of new states of its own to ``ctx.values``, smoother
stamps to ``ctx.stamps``), marks table rows it consumed in ``ctx.claimed``
and counts pseudorange-type measurements in ``ctx.n_used``; linear models
go into ``ctx.linear`` (one native factor per epoch, as in fgnlos.graph).

States per epoch (GTSAM types): ``X(k)`` Pose3 ``nav_T_imu`` (nav = local
ENU frame at ``ctx.ecef_T_nav``), ``V(k)`` velocity of the IMU in nav
[m/s], ``B(k)`` imuBias.ConstantBias (accel, gyro), one clock [s] per
constellation and one clock drift [s/s] (1-vector, see
fgnlos.graph.sources.drift_key).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from fgnlos.error_models import ErrorModel, MaxMixture, as_m_estimator_model, is_gaussian, model_weight, noise
from fgnlos.factors.base import MixtureRows, mixture_factor, native_residual, report_excluded
from fgnlos.factors.doppler import InsDopplerSource
from fgnlos.factors.imu import ImuSource, PriorSource, StandstillSource, preintegrate
from fgnlos.factors.motion import ClockSource
from fgnlos.factors.pseudorange import ArmPseudorangeSource
from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.types import RangeTable
from fgnlos.graph.sources import clock_key, drift_key

from .imu import ImuData
from .params import InsParams

C = SPEED_OF_LIGHT_MPS


@dataclass
class InsKeys:
    k: int
    x: int  # Pose3 nav_T_imu
    v: int  # velocity (nav)
    b: int  # imuBias.ConstantBias
    d: int  # clock drift (1-vector) [s/s]
    clocks: dict  # system -> key of the clock [s]
    isb: dict = field(default_factory=dict)  # system (all but the first) -> inter-system bias [s] (1-vector)


def ins_keys(k: int, systems, isb: bool = True) -> InsKeys:
    """Keys of epoch k; ``isb``: one inter-system-bias state per system after the first (sorted)."""
    systems = sorted(systems)
    return InsKeys(k, gtsam.symbol("x", k), gtsam.symbol("v", k), gtsam.symbol("b", k), drift_key(k),
                   {s: clock_key(s, k) for s in systems},
                   {s: gtsam.symbol(s.lower(), k) for s in systems[1:]} if isb else {})


@dataclass
class NavGuess:
    """Predicted (or estimated) states of one epoch."""

    pose: object  # gtsam.Pose3 nav_T_imu
    vel: np.ndarray  # (3,) nav [m/s]
    bias: object  # gtsam.imuBias.ConstantBias
    clocks: dict  # system -> [s]
    drift: float  # [s/s]
    isb: dict = field(default_factory=dict)  # system -> clock minus the first system's clock [s]


@dataclass
class InsContext:
    """Everything a source needs to add one epoch's factors (see module doc)."""

    table: RangeTable
    params: InsParams
    k: int
    t_s: float  # seconds since the first epoch of the table
    dt_s: float | None  # since the previous epoch of the chain; None at a chain start
    rows: np.ndarray  # valid pseudorange rows of this epoch
    pr_m: np.ndarray  # (n,) pseudorange to use (NLOS delay already subtracted)
    doppler_ok: np.ndarray  # (n,) bool
    keys: InsKeys
    prev: InsKeys | None
    guess: NavGuess  # initial values of this epoch (prediction or chain start)
    prev_guess: NavGuess | None  # current estimate of the previous epoch
    ecef_T_nav: object  # gtsam.Pose3
    imu: ImuData
    t_gps_s: float
    t_prev_gps_s: float | None
    preintegration: object  # gtsam.PreintegrationCombinedParams
    claimed: np.ndarray
    pim: object = None  # gtsam.PreintegratedCombinedMeasurements over [t_prev, t] (the estimator's, reused)
    R_ecef_nav: np.ndarray | None = None  # (3,3) rotation of ecef_T_nav (None: read from it)
    prev_init: NavGuess | None = None  # the previous epoch's initial values (what ``prev_values`` holds)
    prev_values: object = None  # gtsam.Values of the previous epoch's initial values (its ctx.values)
    graph: object = field(default_factory=lambda: gtsam.NonlinearFactorGraph())
    values: object = field(default_factory=lambda: gtsam.Values())
    stamps: dict = field(default_factory=dict)
    records: list = field(default_factory=list)
    n_used: int = 0
    standstill: bool = False  # set by StandstillSource
    linear: list = field(default_factory=list)
    x0: dict = field(default_factory=dict)  # key -> array: linearisation point of ctx.linear
    diagnostics: list = field(default_factory=list)  # RowDiagnostics of the sources (fgnlos.factors.base)
    pre_pass_index: list = field(default_factory=list)  # graph indices of priors whose values come from the GNSS pre-pass

    @property
    def start(self) -> bool:
        return self.prev is None

    def __post_init__(self):
        if self.R_ecef_nav is None:
            self.R_ecef_nav = self.ecef_T_nav.rotation().matrix()

    def report(self, diag) -> None:
        """A source's rows of this epoch (a :class:`fgnlos.factors.base.RowDiagnostics`)."""
        self.diagnostics.append(diag)

    def antenna_ecef(self, pose=None) -> np.ndarray:
        """Antenna position [m, ECEF] of ``pose`` (default: this epoch's guess)."""
        pose = self.guess.pose if pose is None else pose
        return np.asarray(self.ecef_T_nav.transformFrom(pose.transformFrom(self.params.lever_arm_m)))


class _Kernel:
    """``kernel`` / ``threshold()`` of an m-estimator-type model, what :class:`ArmPseudorangeSource` reads."""

    def __init__(self, model):
        em = as_m_estimator_model(model)
        self.kernel, self._k = em.kernel, em.threshold

    def threshold(self):
        return None if self.kernel == "none" else float(self._k)


class MixtureArmPseudorangeSource(ArmPseudorangeSource):
    """Lever-arm pseudoranges under a max-mixture: each ``PseudorangeFactorArm`` (Gaussian) inside a
    :func:`fgnlos.factors.base.mixture_factor` on (pose, clock), its component re-chosen at each evaluation."""

    def __init__(self, model: MaxMixture, override=None):
        super().__init__(_Kernel(ErrorModel("none")), override)  # Gaussian factors, wrapped in add
        self.mixture = model

    def add(self, ctx) -> None:
        graph = ctx.graph
        ctx.graph = gtsam.NonlinearFactorGraph()  # the Gaussian factors of the parent, wrapped below
        n_diag = len(ctx.diagnostics)
        try:
            super().add(ctx)
        finally:
            inner, ctx.graph = ctx.graph, graph
        plain = ctx.diagnostics.pop(n_diag)
        i0, residuals = graph.size(), []
        for i in range(inner.size()):
            f = inner.at(i)
            res = native_residual(f, (6, 1))  # Pose3 tangent, clock
            residuals.append(res)
            graph.add(mixture_factor(list(f.keys()), res, 1, self.mixture))
        ctx.report(MixtureRows(self.name, "pseudorange", plain.rows, residuals, self.mixture, np.arange(i0, i0 + len(residuals))))


class _DopplerRows:
    """Diagnostics of Doppler rows in factors of their own: each row's model weight at the estimate (table rows).

    A row reaches back to the previous epoch's clock, which the fixed-lag
    smoother has marginalised by the time this epoch is reported; its value
    is then the one that epoch was reported with (``known``, filled by
    :class:`_ClockTap`).
    """

    needs_values = True
    kind = "doppler"

    def __init__(self, source, rows, residuals, model, index, known: dict):
        self.source, self.rows, self.residuals, self.model = source, np.asarray(rows, int), residuals, model
        self.index = np.asarray(index, int)
        self.known = known

    def weights(self, state, values) -> np.ndarray:
        if values is None:
            return np.full(len(self.rows), np.nan)
        x = np.array([float(res(values, False, self.known)[0][0]) for res in self.residuals])
        return model_weight(self.model, x)


class _ClockTap:
    """Another source's diagnostics of an epoch, passed through, that keeps the epoch's reported clocks in ``known``."""

    def __init__(self, inner, clocks: dict, known: dict):
        self.inner, self.clocks, self.known = inner, clocks, known
        self.source, self.kind, self.rows, self.index = inner.source, inner.kind, inner.rows, inner.index
        self.needs_values = inner.needs_values
        self.table_rows = getattr(inner, "table_rows", True)

    def weights(self, state, values) -> np.ndarray:
        for s, key in self.clocks.items():
            if s in state.clocks:
                self.known[key] = float(state.clocks[s])
        while len(self.known) > 64:  # a later epoch reaches back one epoch only
            self.known.pop(next(iter(self.known)))
        return self.inner.weights(state, values)


def _row_residual(blocks, rhs: float, sigma: float):
    """``residual(values, jac, known=None)`` of one Doppler row ``A_v v + a_p b_{k-1} + a_k b_k = rhs``, whitened.

    ``v`` is a vector, the clocks doubles; ``known`` (key -> value) stands in for a clock no longer in ``values``.
    """
    keys = [int(k) for k, _ in blocks]
    mats = [np.asarray(A, float).reshape(1, -1) / sigma for _, A in blocks]
    a_p, a_k = float(mats[1][0, 0]), float(mats[2][0, 0])
    b = rhs / sigma

    def residual(values, jac: bool, known=None):
        bp = values.atDouble(keys[1]) if known is None or values.exists(keys[1]) else known.get(keys[1], np.nan)
        e = mats[0] @ np.asarray(values.atVector(keys[0]), float) + a_p * bp + a_k * values.atDouble(keys[2]) - b
        return e, (mats if jac else None)

    return keys, residual


class RobustInsDopplerSource(InsDopplerSource):
    """:class:`InsDopplerSource`'s rows under a non-Gaussian error model: one native ``CustomFactor`` per row.

    A robust model acts on each measurement, not on the stacked linear
    factor, so every row becomes a factor of its own on ``(V(k), b_{k-1},
    b_k)`` with the model's robust noise (m-estimators, switchable) or a
    :func:`fgnlos.factors.base.mixture_factor` (max-mixture). The rows are
    linear in the states, as the Gaussian ones; only a config that asks for
    a model pays the Python callback (0.1-0.5 ms per factor evaluation).
    """

    def __init__(self, model):
        super().__init__()
        self.model = model
        em = as_m_estimator_model(model)
        self.estimator = None if em is None else em.m_estimator()
        self.known: dict = {}  # clock key -> value its epoch was reported with (see _DopplerRows)

    def add(self, ctx) -> None:
        # the pseudorange rows of the epoch (reported before this source's) keep its clocks for the next epoch's rows
        for i, d in enumerate(ctx.diagnostics):
            if d.kind == "pseudorange" and len(d.rows):
                ctx.diagnostics[i] = _ClockTap(d, ctx.keys.clocks, self.known)
                break
        n_lin, n_diag = len(ctx.linear), len(ctx.diagnostics)
        super().add(ctx)
        items = ctx.linear[n_lin:]
        if not items:
            return
        del ctx.linear[n_lin:]
        rows = ctx.diagnostics.pop(n_diag).rows
        system = self._per_row(ctx.table)[3][rows]
        clock_system = {key: s for s, key in ctx.keys.clocks.items()}
        i0, residuals, out_rows = ctx.graph.size(), [], []
        for it in items:
            (v_key, A_v), (pk, a_p), (ck, a_k) = it.blocks
            for j, r in enumerate(rows[system == clock_system[ck]].tolist()):
                keys, res = _row_residual([(v_key, A_v[j]), (pk, a_p[j]), (ck, a_k[j])], float(it.rhs[j]), float(it.sigma))
                if isinstance(self.model, MaxMixture):
                    f = mixture_factor(keys, res, 1, self.model)
                else:
                    f = gtsam.CustomFactor(noise(1.0, self.estimator), gtsam.KeyVector(keys), _whitened_error(res))
                ctx.graph.add(f)
                residuals.append(res)
                out_rows.append(r)
        ctx.report(_DopplerRows(self.name, out_rows, residuals, self.model, np.arange(i0, i0 + len(residuals)), self.known))


def _whitened_error(residual):
    """CustomFactor error of an already whitened residual (unit sigma; the robust model acts on it)."""

    def error(this, values, H):
        e, J = residual(values, H is not None)
        if H is not None:
            for i, Ji in enumerate(J):
                H[i] = Ji
        return e

    return error


class ExcludedPseudoranges:
    """The epoch's table rows no pseudorange factor takes, reported as excluded rows of ``pseudorange_arm``.

    Causes as for the GNSS graphs' pseudorange source
    (:data:`fgnlos.factors.pseudorange.EXCLUDED_CAUSES`): ``nlos_excluded``
    (unusable and flagged NLOS), ``unusable`` (masks, ephemeris),
    ``not_finite`` (usable, but not among the estimator's valid rows), so
    that ``used + excluded`` is the table rows of the epochs built.
    """

    name = ArmPseudorangeSource.name

    def __init__(self):
        self._table = None  # (table, rows of each epoch)

    def add(self, ctx) -> None:
        t = ctx.table
        if self._table is None or self._table[0] is not t:
            self._table = (t, t.epoch_rows())
        rows = self._table[1][ctx.k]
        if len(rows) == len(ctx.rows):
            return
        usable = np.asarray(t.usable, bool)[rows]
        flag = np.asarray(t.nlos.flag, bool)[rows]
        valid = np.isin(rows, ctx.rows)
        report_excluded(ctx, self.name, {"nlos_excluded": np.count_nonzero(~usable & flag), "unusable": np.count_nonzero(~usable & ~flag),
                                         "not_finite": np.count_nonzero(usable & ~valid)})


def builtin_sources(params: InsParams, override=None) -> list:
    """The sources every ``fgo_window_ins`` epoch runs after the user's.

    The lever-arm pseudoranges and the Doppler rows take the error models of
    ``params.error_model`` (``graph.error_models``; the method's kernel and
    Gaussian Doppler rows by default).
    """
    pr = params if not params.error_models else params.error_model("pseudorange")
    if pr is params:
        arm = ArmPseudorangeSource(params, override)
    elif isinstance(pr, MaxMixture):
        arm = MixtureArmPseudorangeSource(pr, override)
    else:
        arm = ArmPseudorangeSource(_Kernel(pr), override)
    out = [PriorSource(), ImuSource(), ClockSource(), StandstillSource(), ExcludedPseudoranges(), arm]
    if params.use_doppler:
        dop = params.error_model("doppler") if params.error_models else None
        out.append(InsDopplerSource() if is_gaussian(dop) else RobustInsDopplerSource(dop))
    return out


__all__ = ["ArmPseudorangeSource", "ClockSource", "ExcludedPseudoranges", "ImuSource", "InsContext", "InsDopplerSource", "InsKeys", "MixtureArmPseudorangeSource",
           "NavGuess", "PriorSource", "RobustInsDopplerSource", "StandstillSource", "builtin_sources", "ins_keys", "preintegrate"]
