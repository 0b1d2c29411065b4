"""Configuration of the GNSS/INS smoother (the YAML ``ins:`` section) and its method names.

Names: ``fgo_window_ins[_nc|_nc_reflector|_ne][_<kernel>]`` and
``fgo_batch_ins[_nc|_nc_reflector|_ne][_<kernel>|_gnc]``, parsed by
:mod:`fgnlos.methods` (``<kernel>``: robust kernel of the pseudorange
factors; ``_gnc``: GTSAM's graduated non-convexity over them, batch only).
The NLOS part means "run on the corrected table"; the run loop
picks the table, the estimator only records the flag. The error models of
the lever-arm pseudoranges and the Doppler rows come from
``graph.error_models`` (:func:`ins_error_models`, the rules of the GNSS
graphs). No GTSAM import.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.graph.params import KERNELS

from .imu import ImuNoise

PREFIX = "fgo_window_ins"


@dataclass(frozen=True)
class InsParams:
    """All knobs of ``fgo_window_ins`` (SI units; robust thresholds in sigmas).

    ``imu_T_antenna`` (4x4, maps antenna-frame points into the IMU/body
    frame; its translation is the lever arm) has no default: a run without
    it is refused (:func:`ins_params`), because a silently zero lever arm
    biases the position by the lever's length.
    """

    method: str = PREFIX
    mode: str = "window"  # 'window': fixed-lag smoother; 'batch': one graph of the whole drive
    kernel: str = "none"
    nlos_correction: bool = False
    gnc: bool = False  # batch only: GncLMOptimizer over the pseudoranges and the pre-pass priors (estimator.InsStates.optimize)
    gnc_loss: str = "gm"  # 'gm' (Geman-McClure) or 'tls' (truncated least squares)
    thresholds: dict = field(default_factory=dict)  # kernel -> threshold [sigma]
    imu_T_antenna: np.ndarray | None = None  # (4,4)
    imu_rate_hz: float | None = None  # expected IMU rate; checked against the data when given
    noise: ImuNoise = field(default_factory=ImuNoise)
    lag_s: float = 10.0  # fixed-lag smoother window
    earth_rotation: bool = True  # compensate the ENU frame's rotation (GTSAM omegaCoriolis)
    gravity_mps2: float | None = None  # None: WGS-84 normal gravity at the nav origin
    integration_sigma: float = 1e-4  # GTSAM preintegration integration noise [m/s^2 sqrt(s)]
    init_pos_sigma_m: float = 3.0
    init_vel_sigma_mps: float = 0.5
    init_tilt_sigma_rad: float = 0.03  # roll/pitch prior about a level car
    init_yaw_sigma_rad: float = 0.1
    align_speed_mps: float = 2.0  # GNSS speed above which its velocity gives the heading
    clock_sigma_m: float = 1.0  # clock bias process noise per step [m]
    drift_sigma_mps: float = 1.0  # clock drift random walk [m/s per sqrt(s)]
    isb_sigma_m: float | None = 0.01  # None: independent clocks; inter-system bias change per step [m] (a constant hardware delay; see sources.ClockSource)
    zupt: bool = True  # zero-velocity/zero-rotation updates at detected standstills (sources.StandstillSource)
    zupt_speed_mps: float = 1.0  # INS speed below which a quiet IMU may be standing still
    zupt_dv_mps: float = 0.1  # ... and INS velocity change over the step below which it is
    zupt_noise_factor: float = 2.0  # quiet IMU: std of each axis below this times the white-noise sigma per sample
    zupt_sigma_mps: float = 0.01
    zaru_sigma_rad: float = 1.0e-4
    level: bool = True  # roll/pitch at a chain start from the accelerometers (estimator._level)
    level_window_s: float = 5.0  # IMU span used by the levelling
    level_sigma_rad: float = 0.01  # roll/pitch prior after levelling
    clock_prior_sigma_m: float = 1.0e6
    drift_prior_sigma_mps: float = 3000.0
    use_doppler: bool = True
    doppler_sigma_mps: float = 0.2  # u-blox M8 class Doppler (spec 0.05 m/s open sky); 0.5 let NLOS pseudoranges pull the velocity
    max_bridge_s: float = 60.0  # longest span without any pseudorange bridged by the IMU
    relinearize_skip: int = 1  # iSAM2 relinearisation check every N updates (attitude is nonlinear)
    relinearize_threshold: float = 0.01
    # error model per factor kind of INS_FACTOR_KINDS (``graph.error_models``, :func:`ins_error_models`); see error_model
    error_models: dict = field(default_factory=dict)

    def threshold(self) -> float | None:
        return None if self.kernel == "none" else float(self.thresholds.get(self.kernel, KERNELS[self.kernel]))

    def error_model(self, kind: str):
        """Error model of the INS factors of ``kind`` (``pseudorange``: the lever-arm pseudoranges; ``doppler``).

        The rules of :meth:`fgnlos.graph.params.GraphParams.error_model`: the
        method name's kernel for the pseudoranges (a configured entry of the
        same model gives its parameters; without a kernel suffix the entry is
        the model; ``_gnc`` keeps them Gaussian, GNC weighs them), Gaussian
        Doppler rows unless configured.
        """
        from fgnlos.graph.params import GraphParams

        return GraphParams(kernel=self.kernel, thresholds=self.thresholds, gnc=self.gnc,
                           error_models=self.error_models).error_model(kind)

    @property
    def lever_arm_m(self) -> np.ndarray:
        return np.asarray(self.imu_T_antenna, float)[:3, 3]


def parse_ins_method(name: str) -> InsParams:
    """``fgo_{window|batch}_ins[_nc|_nc_reflector|_ne][_<kernel>|_gnc]`` -> default :class:`InsParams` (grammar: :mod:`fgnlos.methods`)."""
    from fgnlos.methods import parse_method

    spec = parse_method(name)
    if spec.estimator != "ins":
        raise ConfigError("methods", f"'{name}' is not an INS method (expected fgo_{{window|batch}}_ins[_nc][_<kernel>])")
    return InsParams(method=str(name), mode=spec.mode, kernel=spec.kernel, nlos_correction=spec.nlos != "none", gnc=spec.gnc)


SIM_IMU_KEYS = {"rate_hz": 100.0, "seed_offset": 0, "perfect": False, "earth_rotation": True}
# keys of the ins: section that describe the drive's IMU, not the estimator
DRIVE_KEYS = ("imu", "sim_imu", "body_T_imu", "nav_origin_llh")


def ins_section(cfg: dict) -> tuple[dict, object, dict]:
    """Split ``cfg['ins']`` into (estimator keys, IMU source, simulated-IMU options).

    The IMU source is ``ins.imu``: ``sim`` (default; the simulator's IMU, with
    ``ins.sim_imu`` options ``rate_hz``, ``seed_offset``, ``perfect``,
    ``earth_rotation``) or a CSV path. ``body_T_imu`` and ``nav_origin_llh``
    (a recording's IMU mounting and navigation origin) are read by the drive.
    """
    sec = dict(cfg.get("ins") or {})
    src = sec.pop("imu", "sim")
    for k in DRIVE_KEYS[2:]:
        sec.pop(k, None)
    sim_imu = dict(SIM_IMU_KEYS)
    extra = sec.pop("sim_imu", None) or {}
    for k, v in extra.items():
        if k not in SIM_IMU_KEYS:
            raise ConfigError(f"ins.sim_imu.{k}", f"no such config key (known: {', '.join(SIM_IMU_KEYS)})")
        sim_imu[k] = v
    return sec, src, sim_imu


def _matrix4(value, key: str) -> np.ndarray:
    try:
        m = np.asarray(value, float)
    except (TypeError, ValueError):
        raise ConfigError(key, "expected a 4x4 matrix (list of 4 rows)") from None
    if m.shape == (16,):
        m = m.reshape(4, 4)
    if m.shape != (4, 4) or not np.all(np.isfinite(m)):
        raise ConfigError(key, f"expected a finite 4x4 matrix, got shape {m.shape}")
    if not np.allclose(m[3], [0, 0, 0, 1]) or not np.allclose(m[:3, :3] @ m[:3, :3].T, np.eye(3), atol=1e-6):
        raise ConfigError(key, "not a rigid transform (rotation not orthonormal or last row not 0 0 0 1)")
    return m


_FROM_NAME = ("method", "mode", "kernel", "nlos_correction", "gnc")  # set by the method name, not by config keys
GNC_LOSSES = ("gm", "tls")
# Factor kinds of the INS methods that take a ``graph.error_models`` entry: the lever-arm pseudoranges
# (source ``pseudorange_arm``) and the Doppler rows (source ``doppler``). The IMU, clock, prior and
# standstill factors are models of the car, the IMU and the receiver clock, not measurements.
INS_FACTOR_KINDS = ("pseudorange", "doppler")


def ins_error_models(method: str, value, use_doppler: bool = True, gnc: bool = False, skip=(),
                     prefix: str = "graph.error_models") -> dict:
    """The ``graph.error_models`` entries an INS method takes (kind -> model), checked.

    A kind outside :data:`INS_FACTOR_KINDS` is refused naming
    ``<prefix>.<kind>`` unless it is in ``skip`` (kinds another method of
    the job takes: the run loop warns that this method does not). Refused
    too: ``doppler`` when ``ins.use_doppler`` is false, and a non-Gaussian
    ``doppler`` on a ``_gnc`` method (GTSAM's GNC replaces every factor's
    robust model by its Gaussian base).
    """
    from fgnlos.error_models import ModelSpecError, is_gaussian, model_from_spec

    if value is None:
        return {}
    if not isinstance(value, dict):
        raise ConfigError(prefix, f"expected a mapping factor kind -> {{model: ..., <parameters>}}, got {value!r}")
    out = {}
    for kind, spec in value.items():
        key = f"{prefix}.{kind}"
        if kind not in INS_FACTOR_KINDS:
            if kind in skip:
                continue
            raise ConfigError(key, f"'{method}' has no {kind} factors (the INS factor kinds: {', '.join(INS_FACTOR_KINDS)})")
        try:
            model = model_from_spec(spec)
        except ModelSpecError as err:
            raise ConfigError(f"{key}.{err.key}" if err.key else key, str(err)) from None
        if kind == "doppler" and not use_doppler:
            raise ConfigError(key, f"ins.use_doppler is false: '{method}' has no Doppler factors")
        if kind == "doppler" and gnc and not is_gaussian(model):
            raise ConfigError(key, f"'{method}': GTSAM's GNC replaces every factor's robust model by its Gaussian; the Doppler rows stay Gaussian under _gnc")
        out[str(kind)] = model
    return out


def ins_params(method: str, section: dict | None = None, prefix: str = "ins", error_models=None, skip_kinds=()) -> InsParams:
    """Method name plus the ``ins:`` config section -> validated :class:`InsParams`.

    Unknown keys and bad values raise :class:`ConfigError` naming
    ``ins.<key>``; a missing ``imu_T_antenna`` raises one naming it.
    ``error_models``: the ``graph.error_models`` mapping (:func:`ins_error_models`;
    ``skip_kinds`` the kinds other methods of the job take).
    """
    from fgnlos.config import dataclass_from_dict

    p = parse_ins_method(method)
    section = section or {}
    if not isinstance(section, dict):
        raise ConfigError(prefix, f"expected a mapping, got {type(section).__name__}")
    known = {f.name: f for f in fields(InsParams)}
    kw = {}
    for key, value in section.items():
        full = f"{prefix}.{key}"
        if key == "error_models":
            raise ConfigError(full, "the error models of every graph, the INS ones included, are graph.error_models")
        if key not in known or key in _FROM_NAME:
            raise ConfigError(full, f"unknown key (known: {', '.join(sorted(k for k in known if k not in _FROM_NAME + ('error_models',)))})")
        default = getattr(p, key)
        if key == "imu_T_antenna":
            kw[key] = _matrix4(value, full)
        elif key == "noise":
            kw[key] = dataclass_from_dict(ImuNoise, value, full)
            for f in fields(ImuNoise):
                v = getattr(kw[key], f.name)
                if isinstance(v, bool) or not isinstance(v, (int, float)) or not v >= 0:
                    raise ConfigError(f"{full}.{f.name}", f"must be a non-negative number, got {v!r}")
        elif key == "thresholds":
            if not isinstance(value, dict) or any(k not in KERNELS or k == "none" for k in value):
                raise ConfigError(full, f"expected a mapping kernel -> threshold (kernels: {', '.join(k for k in KERNELS if k != 'none')})")
            kw[key] = {k: float(v) for k, v in value.items()}
        elif key == "gnc_loss":
            if value not in GNC_LOSSES:
                raise ConfigError(full, f"expected one of {', '.join(GNC_LOSSES)}, got {value!r}")
            kw[key] = value
        elif isinstance(default, bool):
            if not isinstance(value, bool):
                raise ConfigError(full, f"expected true/false, got {value!r}")
            kw[key] = value
        elif isinstance(default, int):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ConfigError(full, f"expected a positive integer, got {value!r}")
            kw[key] = value
        else:  # float or optional float
            if value is None and (default is None or key == "isb_sigma_m"):  # optional floats (None: off / automatic)
                kw[key] = None
                continue
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise ConfigError(full, f"expected a number, got {value!r}") from None
            if not v > 0:
                raise ConfigError(full, f"must be positive, got {value!r}")
            kw[key] = v
    p = replace(p, **kw)
    if error_models is not None:
        p = replace(p, error_models=ins_error_models(method, error_models, p.use_doppler, p.gnc, skip_kinds))
    if p.imu_T_antenna is None:
        raise ConfigError(f"{prefix}.imu_T_antenna", "missing extrinsic: the 4x4 antenna-to-IMU transform (lever arm) is required")
    return p
