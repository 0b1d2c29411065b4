"""Configurations of the graph estimators and the method-name grammar.

A method name selects a configuration; a dict (the YAML ``graph:`` section)
overrides its fields. No GTSAM import here, so the CLI/config layer can
validate names and keys without loading GTSAM.

Names follow the one grammar of :mod:`fgnlos.methods`:
``fgo_{snapshot|window|batch}[_nc|_nc_reflector|_ne][_tdcp][_<kernel>|_gnc]``;
``_tdcp`` (window and batch only) adds time-differenced carrier-phase factors
between consecutive epochs (:mod:`fgnlos.factors.tdcp`), e.g.
``fgo_window_tdcp_cauchy``, ``fgo_batch_tdcp``.

``<kernel>`` is one of :data:`KERNELS`; it applies to the pseudorange
factors (the Doppler factors keep ``doppler_kernel``, Gaussian by default)
and, unless ``tdcp_kernel`` says otherwise, to the TDCP rows.
``error_models`` (``graph.error_models.<kind>: {model: cauchy, k: 2.0}``)
gives any factor kind (:data:`FACTOR_KINDS` and the sources of
``graph.factors``) any model of :mod:`fgnlos.error_models`;
:meth:`GraphParams.error_model` says which model a kind gets.
``factors`` (``graph.factors: [{kind: height, height_m: ..}]``) switches on
factor sources by kind or ``module:Class`` (:mod:`fgnlos.factors.registry`).
The NLOS part only sets ``nlos_correction``, a record of what the name
promises: the graphs never correct a pseudorange themselves; the run loop
(:mod:`fgnlos.run`) gives them the corrected table and refuses the method
on a drive without a facade source.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

from fgnlos.errors import ConfigError
from fgnlos.error_models import DEFAULT_THRESHOLDS, ErrorModel, MaxMixture, ModelSpecError, Switchable, model_from_spec
from fgnlos.methods import KERNEL_NAMES, MODES
from fgnlos.methods import parse_method as _parse

# Robust kernels and their default thresholds, in units of the measurement
# sigma (whitened residual): the one table of fgnlos.error_models.
KERNELS = DEFAULT_THRESHOLDS
assert tuple(KERNELS)[1:] == KERNEL_NAMES  # the grammar and the thresholds name the same kernels


@dataclass(frozen=True)
class GraphParams:
    """All knobs of the graph estimators (SI units; thresholds in sigmas).

    The motion model is constant velocity (``motion='cv'``): per epoch step
    ``dt`` [s] the factors are ``x_k - x_{k-1} - dt*v_k = 0`` with sigma
    ``accel_sigma_mps2*dt^2/2 + pos_sigma_floor_m`` and
    ``v_k - v_{k-1} = 0`` with sigma ``accel_sigma_mps2*dt``; or a position
    random walk (``motion='rw'``) with sigma ``rw_sigma_mps*dt``.
    The clocks (seconds, as GTSAM's pseudorange factors take them) follow
    ``b_k - b_{k-1} - dt*d_k = 0`` with sigma ``clock_sigma_m/c`` and one
    drift state shared by all constellations (one oscillator),
    ``d_k - d_{k-1} = 0`` with sigma ``drift_sigma_mps*sqrt(dt)/c``.
    """

    mode: str = "snapshot"
    method: str = "fgo_snapshot"
    kernel: str = "none"  # pseudorange factors (set by the method name)
    doppler_kernel: str = "none"
    thresholds: dict = field(default_factory=dict)  # kernel -> threshold [sigma], overrides KERNELS
    gnc: bool = False  # batch only: GncLMOptimizer over the pseudorange factors
    gnc_loss: str = "gm"  # 'gm' (Geman-McClure) or 'tls'
    nlos_correction: bool = False  # the name has _nc/_ne: the caller passes a corrected table
    # window / batch
    lag_s: float = 10.0
    smoother: str = "incremental"  # 'incremental' (iSAM2) or 'batch' fixed-lag smoother
    relinearize_skip: int = 0  # iSAM2 relinearisation check every N updates; 0 = auto (10, or 1 for the redescending tukey/gemanmcclure/dcs)
    relin_iterations: int = 0  # extra smoother updates per epoch (measured: no gain on the simulated drive)
    max_gap_s: float | None = None  # time gap that restarts the chain; None = lag_s (window), 10 s (batch)
    max_bridge_s: float = 10.0  # longest span without measurements bridged by the motion model
    motion: str = "cv"  # 'cv' (constant velocity), 'rw' (position random walk)
    accel_sigma_mps2: float = 3.0
    pos_sigma_floor_m: float = 0.1
    rw_sigma_mps: float = 15.0
    vel_prior_sigma_mps: float = 30.0  # first epoch of a chain
    clock_sigma_m: float = 1.0  # clock bias process noise per step [m]
    drift_sigma_mps: float = 1.0  # clock drift random walk [m/s per sqrt(s)]
    drift_prior_sigma_mps: float = 3000.0  # first epoch of a chain [m/s]
    clock_jump_m: float = 1000.0  # clock prediction error taken as a receiver clock jump [m]
    use_doppler: bool = True
    doppler_sigma_mps: float = 0.5  # Doppler range-rate sigma [m/s]
    # carrier phase (the '_tdcp' methods; see fgnlos.gnss.cycle_slip and fgnlos.factors.tdcp)
    use_tdcp: bool = False
    tdcp_sigma_m: float = 0.03  # TDCP sigma at zenith [m], / sin(elev)
    tdcp_kernel: str = "auto"  # 'auto' = the method's kernel
    tdcp_max_dt_s: float = 1.5  # longest epoch pair [s]
    tdcp_doppler_tol_cyc: float = 2.0  # Doppler slip test tolerance [cycles]
    tdcp_reject_sigma: float = 4.0  # residual (w-)test threshold [sigma]
    tdcp_use_half_cycle: bool = True  # keep pairs with the half-cycle flag at both epochs
    tdcp_nlos: str = "exclude"  # rows flagged NLOS: 'exclude' | 'keep' | 'correct' (subtract the delay change)
    tdcp_slip_tests: bool = True  # Doppler and residual tests (False only to show what they prevent)
    tdcp_clock_tie: bool = True  # tie the TDCP clock change to the clock states
    tdcp_clock_tie_sigma_m: float = 0.01
    # snapshot (mirrors fgnlos.gnss.wls so that fgo_snapshot == wls)
    max_gdop: float = 30.0
    max_iterations: int = 50
    # error model per factor kind (``graph.error_models``; :func:`error_model` gives the defaults)
    error_models: dict = field(default_factory=dict)
    # factor sources switched on from the config (``graph.factors``), run before the built-in ones
    factors: tuple = ()

    def threshold(self, kernel: str) -> float | None:
        """Threshold [sigma] of ``kernel``: the config's, else the default."""
        return float(self.thresholds.get(kernel, KERNELS[kernel])) if kernel != "none" else None

    def error_model(self, kind: str):
        """Error model of the factors of ``kind`` (an :mod:`fgnlos.error_models` model; None: Gaussian rows).

        * ``pseudorange``: the method name's kernel (``_huber`` ...) with the
          configured threshold; ``graph.error_models.pseudorange`` gives the
          model of a method without a kernel suffix, and for a suffixed method
          only the parameters of that same model (the name is a promise; one
          ``graph:`` section serves several methods, as for ``kernel``).
          A ``_gnc`` method keeps Gaussian pseudoranges (GNC weighs them).
        * ``nlos_mirrored``: the pseudoranges' model unless configured.
        * ``doppler``: ``doppler_kernel`` unless configured; ``tdcp``: ``tdcp_kernel``
          (``auto`` = the pseudoranges' kernel) unless configured.
        * any other kind (``motion``, ``odometry``, ``height``, a user kind): the
          configured model, else None (Gaussian rows in the epoch's linear factor).
        """
        m = self.error_models.get(kind)
        if kind == "pseudorange":
            if self.kernel != "none":
                if isinstance(m, ErrorModel) and m.kernel == self.kernel:
                    return m
                return ErrorModel(self.kernel, self.threshold(self.kernel))
            return ErrorModel("none") if m is None or self.gnc else m
        if m is not None:
            return m
        if kind == "nlos_mirrored":
            return self.error_model("pseudorange")
        if kind == "doppler":
            return ErrorModel(self.doppler_kernel, self.threshold(self.doppler_kernel))
        if kind == "tdcp":
            k = self.kernel if self.tdcp_kernel == "auto" else self.tdcp_kernel
            return ErrorModel(k, self.threshold(k))
        return None

    @property
    def redescending(self) -> bool:
        """Some factor has a redescending model (weight -> 0: Tukey, Geman-McClure, DCS, switchable)."""
        names = ("tukey", "gemanmcclure", "dcs")
        return self.kernel in names or any(
            isinstance(m, Switchable) or (isinstance(m, ErrorModel) and m.kernel in names) for m in self.error_models.values())

    @property
    def gap_s(self) -> float:
        if self.max_gap_s is not None:
            return self.max_gap_s
        return self.lag_s if self.mode == "window" else 10.0


_CHOICES = {
    "mode": MODES,
    "kernel": tuple(KERNELS),
    "doppler_kernel": tuple(KERNELS),
    "gnc_loss": ("gm", "tls"),
    "smoother": ("incremental", "batch"),
    "motion": ("cv", "rw"),
    "tdcp_kernel": ("auto",) + tuple(KERNELS),
    "tdcp_nlos": ("exclude", "keep", "correct"),
}
# Factor kinds with a built-in source (names of their sources); ``graph.factors`` adds the names of its sources.
FACTOR_KINDS = ("pseudorange", "nlos_mirrored", "doppler", "tdcp", "motion", "odometry")
# Kinds whose rows an estimator reweights itself (IRLS in the cycle-slip tests): m-estimator models only.
_M_ESTIMATOR_ONLY = ("tdcp",)

_POSITIVE = {
    "lag_s", "accel_sigma_mps2", "pos_sigma_floor_m", "rw_sigma_mps", "vel_prior_sigma_mps",
    "clock_sigma_m", "drift_sigma_mps", "drift_prior_sigma_mps", "clock_jump_m",
    "doppler_sigma_mps", "max_gdop", "max_bridge_s",
    "tdcp_sigma_m", "tdcp_max_dt_s", "tdcp_doppler_tol_cyc", "tdcp_reject_sigma", "tdcp_clock_tie_sigma_m",
}


def parse_method(name: str) -> GraphParams:
    """Method name -> default :class:`GraphParams` of that configuration (grammar: :mod:`fgnlos.methods`).

    Raises :class:`ConfigError` (key ``methods``) for a name outside the
    grammar or one that is not a graph method (``wls*``, ``fgo_window_ins*``).
    """
    spec = _parse(name)
    if spec.estimator != "graph":
        raise ConfigError("methods", f"'{name}' is not a graph method (the graphs: fgo_snapshot, fgo_window..., fgo_batch...)")
    return GraphParams(mode=spec.mode, method=str(name), kernel=spec.kernel, gnc=spec.gnc, use_tdcp=spec.tdcp,
                       nlos_correction=spec.nlos != "none")


def params_from_dict(base: GraphParams, overrides: dict | None, prefix: str = "graph") -> GraphParams:
    """Apply a config dict (YAML ``graph:`` section) to ``base``.

    Unknown keys and bad values raise :class:`ConfigError` naming
    ``<prefix>.<key>``. The method name fixes ``mode``; a kernel named in the
    method name wins over the dict's ``kernel`` (one ``graph:`` section serves
    several methods). ``thresholds`` maps kernel names to thresholds [sigma].
    """
    if not overrides:
        return base
    if not isinstance(overrides, dict):
        raise ConfigError(prefix, f"expected a mapping, got {type(overrides).__name__}")
    known = {f.name: f for f in fields(GraphParams)}
    kw = {}
    if "factors" in overrides:
        from fgnlos.factors.registry import factor_specs

        specs = factor_specs(overrides["factors"], f"{prefix}.factors")
        for i, sp in enumerate(specs):
            if sp.name in FACTOR_KINDS:
                raise ConfigError(f"{prefix}.factors[{i}]", f"source name '{sp.name}' is a built-in factor kind ({', '.join(FACTOR_KINDS)}): name it otherwise")
        kw["factors"] = specs
    if "error_models" in overrides:
        kinds = FACTOR_KINDS + tuple(sp.name for sp in kw.get("factors", base.factors))
        kw["error_models"] = _error_models(overrides["error_models"], kinds, overrides, f"{prefix}.error_models")
    for key, value in overrides.items():
        full = f"{prefix}.{key}"
        if key in ("factors", "error_models"):
            continue
        if key not in known or key == "method":
            raise ConfigError(full, f"unknown key (known: {', '.join(sorted(k for k in known if k != 'method'))})")
        default = getattr(base, key)
        if key == "mode":
            if str(value) != base.mode:
                raise ConfigError(full, f"the method name '{base.method}' fixes mode '{base.mode}'")
            continue
        if key == "kernel" and base.kernel != "none":
            continue
        if key == "thresholds":
            if not isinstance(value, dict):
                raise ConfigError(full, "expected a mapping kernel -> threshold")
            clean = {}
            for kname, thr in value.items():
                if kname not in KERNELS or kname == "none":
                    raise ConfigError(f"{full}.{kname}", f"unknown kernel (kernels: {', '.join(k for k in KERNELS if k != 'none')})")
                try:
                    thr = float(thr)
                except (TypeError, ValueError):
                    raise ConfigError(f"{full}.{kname}", f"expected a number, got {thr!r}") from None
                if not thr > 0:
                    raise ConfigError(f"{full}.{kname}", f"must be positive, got {thr!r}")
                clean[kname] = thr
            kw[key] = {**base.thresholds, **clean}
            continue
        if key in _CHOICES:
            value = str(value).lower()
            if value not in _CHOICES[key]:
                raise ConfigError(full, f"'{value}' is not one of {', '.join(_CHOICES[key])}")
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(full, f"expected true/false, got {value!r}")
        elif isinstance(default, int) and not isinstance(default, bool):
            if isinstance(value, bool) or not isinstance(value, int) or value < 0:
                raise ConfigError(full, f"expected a non-negative integer, got {value!r}")
        elif key == "max_gap_s" or isinstance(default, float):
            if value is not None:
                try:
                    value = float(value)
                except (TypeError, ValueError):
                    raise ConfigError(full, f"expected a number, got {value!r}") from None
                if not value > 0:  # also rejects NaN
                    raise ConfigError(full, f"must be positive, got {value!r}")
            elif key in _POSITIVE:
                raise ConfigError(full, "must be a positive number")
        kw[key] = value
    return replace(base, **kw)


def _error_models(value, kinds: tuple, overrides: dict, prefix: str) -> dict:
    """``graph.error_models``: factor kind -> model (:func:`fgnlos.error_models.model_from_spec`), checked."""
    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(prefix, f"expected a mapping factor kind -> {{model: ..., <parameters>}}, got {value!r}")
    # the older per-kind keys say the same thing: one of the two, not both
    older = {"doppler": ("doppler_kernel", "none"), "tdcp": ("tdcp_kernel", "auto")}
    out = {}
    for kind, spec in value.items():
        key = f"{prefix}.{kind}"
        if kind not in kinds:
            raise ConfigError(key, f"unknown factor kind (kinds: {', '.join(kinds)}; graph.factors adds its sources' names)")
        if kind in older and overrides.get(older[kind][0], older[kind][1]) != older[kind][1]:
            raise ConfigError(key, f"graph.{older[kind][0]} also sets this model: give one of the two")
        try:
            model = model_from_spec(spec)
        except ModelSpecError as err:
            raise ConfigError(f"{key}.{err.key}" if err.key else key, str(err)) from None
        if kind in _M_ESTIMATOR_ONLY and isinstance(model, MaxMixture):
            raise ConfigError(f"{key}.model", f"the {kind} rows are reweighted by IRLS in the cycle-slip tests, which take an m-estimator or switchable model, not a max-mixture")
        out[str(kind)] = model
    if "pseudorange" in out and str(overrides.get("kernel", "none")).lower() != "none":
        raise ConfigError(f"{prefix}.pseudorange", "graph.kernel also sets this model: give one of the two")
    return out


def resolve_params(method: str, params: dict | GraphParams | None) -> GraphParams:
    """Method name plus optional overrides -> validated :class:`GraphParams`."""
    base = parse_method(method)
    if isinstance(params, GraphParams):
        return replace(params, mode=base.mode, method=base.method)
    p = params_from_dict(base, params)
    if p.gnc:
        _refuse_robust_under_gnc(p)
    return p


def _refuse_robust_under_gnc(p: GraphParams) -> None:
    """A ``_gnc`` method with an m-estimator model on a factor kind: refused naming the key.

    GTSAM's GncOptimizer replaces every factor's robust noise model by its
    Gaussian base when it is built, so such a model would be dropped without
    a word (the INS ``_gnc`` methods refuse the same, fgnlos.ins.params). A
    max-mixture keeps its own form (a CustomFactor with unit noise) and is
    taken.
    """
    from fgnlos.error_models import as_m_estimator_model

    kinds = dict.fromkeys([*p.error_models, "doppler", "tdcp"])
    for kind in kinds:
        if kind == "pseudorange":
            continue  # a _gnc method keeps Gaussian pseudoranges (GraphParams.error_model); GNC weighs them
        em = as_m_estimator_model(p.error_model(kind))
        if em is None or not em.robust:
            continue
        key = f"graph.error_models.{kind}" if kind in p.error_models else f"graph.{kind}_kernel"
        raise ConfigError(key, f"'{p.method}': GTSAM's GNC replaces every factor's robust model ({em.kernel}) by its Gaussian; "
                               f"use a Gaussian or max-mixture model here, or a method with a kernel suffix")
