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

from fgnlos.error_models import MaxMixture, is_gaussian
from fgnlos.factors.doppler import InsDopplerSource
from fgnlos.factors.imu import ImuSource, PriorSource, StandstillSource, preintegrate
from fgnlos.factors.ins_models import ExcludedPseudoranges, MixtureArmPseudorangeSource, RobustInsDopplerSource, kernel_of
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
        arm = ArmPseudorangeSource(kernel_of(pr), override)
    out = [PriorSource(), ImuSource(), ClockSource(), StandstillSource(), ExcludedPseudoranges(), arm]
    if params.use_doppler:
        dop = params.error_model("doppler") if params.error_models else None
        out.append(InsDopplerSource() if is_gaussian(dop) else RobustInsDopplerSource(dop))
    return out


__all__ = ["ArmPseudorangeSource", "ClockSource", "ExcludedPseudoranges", "ImuSource", "InsContext", "InsDopplerSource", "InsKeys", "MixtureArmPseudorangeSource",
           "NavGuess", "PriorSource", "RobustInsDopplerSource", "StandstillSource", "builtin_sources", "ins_keys", "preintegrate"]
