"""Parameters of a simulated drive (``sim.*`` config keys).

``SimParams.from_dict`` takes the nested config dict (either the whole config
with a ``sim`` key or the ``sim`` mapping itself), applies the chosen
preset's defaults and then the user's values, and validates every value:
a wrong one raises :class:`fgnlos.errors.ConfigError` naming the dotted key.
``to_dict()`` gives back the complete parameter set (seed included) so a run
can write it into its output folder and be repeated exactly.
"""

from __future__ import annotations

import copy
import numbers
from dataclasses import asdict, dataclass, field, fields

from fgnlos.errors import ConfigError

# Presets modelled on the paper's two Hong Kong canyons (section 5, Fig. 7). Sky, receiver
# and noise are shared; only the city differs. The paper gives no street widths or heights,
# so the city was tuned by the per-epoch counts alone (GPS+BeiDou, 20 deg mask, built-in sky,
# seeds 1-5 x 240 s), never by an estimator's error:
#   paper    canyon1 5-13 received (mean 10), 2-6 NLOS; canyon2 8-15 (mean 11), 3-7 NLOS, WLS 100 %.
#   presets  canyon1 mean ~10.2 received, NLOS ~4.7; canyon2 ~10.0, ~5.4, WLS ~98 % (`benchmarks/bench_sim.py`).
# canyon1: facades reflect less (8-18 dB loss, concrete rather than glass), so fewer NLOS
# signals survive tracking. canyon2: 18 m street, 50-180 m buildings, mostly podium + set-back
# towers (6-15 m), wider gaps: more sky above the podiums, as the paper's canyon2 counts need.
PRESETS: dict[str, dict] = {
    "canyon1": {
        "city": {"street_width_m": 22.0, "height_range_m": [30.0, 120.0], "sidewalk_m": 3.5,
                 "street_heading_deg": 10.0},
        "propagation": {"reflection_loss_range_db": [8.0, 18.0]},
    },
    "canyon2": {
        "city": {"street_width_m": 18.0, "height_range_m": [50.0, 180.0], "sidewalk_m": 2.5,
                 "street_heading_deg": 355.0, "block_length_range_m": [60.0, 110.0],
                 "podium_prob": 0.8, "setback_range_m": [6.0, 15.0], "gap_range_m": [2.0, 14.0]},
    },
}


@dataclass
class CityParams:
    street_width_m: float = 22.0  # facade to facade
    height_range_m: list = field(default_factory=lambda: [30.0, 120.0])  # uniform building heights
    facade_length_range_m: list = field(default_factory=lambda: [20.0, 60.0])  # along the street
    gap_range_m: list = field(default_factory=lambda: [0.0, 10.0])  # between neighbouring buildings
    depth_range_m: list = field(default_factory=lambda: [15.0, 35.0])  # building depth away from the street
    sidewalk_m: float = 3.5  # facade to kerb
    street_heading_deg: float = 25.0  # main street direction, clockwise from north
    turn: str = "left"  # turn at the intersection into the cross street: 'left' or 'right'
    n_parked: int = 12  # parked cars along the kerbs
    n_moving: int = 4  # moving cars on the main street (plus the moving bus)
    furniture_spacing_m: float = 25.0  # pillars / trees along each sidewalk
    block_length_range_m: list = field(default_factory=lambda: [80.0, 160.0])  # main street between side streets
    side_street_width_range_m: list = field(default_factory=lambda: [10.0, 18.0])
    podium_prob: float = 0.5  # share of buildings built as a podium at the street line + set-back tower
    podium_height_range_m: list = field(default_factory=lambda: [10.0, 25.0])
    setback_range_m: list = field(default_factory=lambda: [3.0, 10.0])  # tower set back from the podium facade


@dataclass
class NoiseParams:
    yaw_deg: float = 0.0  # sigma of the white heading noise in SimDrive.heading_meas_rad
    building_height_m: float = 0.0  # sigma of the noise on the exported building height list
    cn0_dbhz: float = 1.0  # epoch-to-epoch C/N0 noise sigma
    code_sigma_45_m: float = 0.5  # LOS code noise sigma at 45 dB-Hz, scales as 10^((45-cn0)/20)
    multipath_m: float = 1.5  # LOS multipath amplitude at the horizon, scaled by cos^2(el)
    multipath_tau_s: float = 60.0  # Gauss-Markov correlation time of LOS multipath
    iono_zenith_m: float = 1.0  # sigma of the per-satellite residual zenith ionosphere after a model
    tropo_zenith_m: float = 0.05  # sigma of the residual zenith troposphere after a model
    doppler_hz: float = 0.1  # Doppler noise sigma


@dataclass
class ClockParams:
    bias_range_m: list = field(default_factory=lambda: [-1.0e5, 1.0e5])  # uniform initial c*dt (|dt| <= 0.33 ms)
    drift_range_mps: list = field(default_factory=lambda: [-30.0, 30.0])  # uniform c*d(dt)/dt (1e-7 s/s TCXO)
    random_walk_mps: float = 0.1  # sigma of the clock random walk per sqrt(s) [m/sqrt(s)]
    isb_range_m: list = field(default_factory=lambda: [-20.0, 20.0])  # BeiDou - GPS inter-system bias


@dataclass
class PropagationParams:
    receiver_mask_deg: float = 5.0  # receiver does not track below this elevation
    mask_deg: float = 20.0  # RangeTable.usable is elevation >= this (the paper's ele_thres)
    track_threshold_dbhz: float = 22.0  # signals weaker than this are lost
    reflection_loss_range_db: list = field(default_factory=lambda: [5.0, 15.0])  # per facade, uniform
    max_reflector_m: float = 250.0  # single-bounce facades considered within this horizontal range
    double_bounce: bool = True
    max_double_m: float = 80.0  # both facades of a double bounce within this range
    diffraction: bool = True  # knife-edge diffraction at roof edges (ITU-R P.526)


@dataclass
class LidarParams:
    rate_hz: float = 10.0
    only_gnss_epochs: bool = True  # frames only at GNSS epochs (the default the pipeline needs)
    azimuth_step_deg: float = 0.16  # HDL-32E at 10 Hz; coarser for speed
    max_range_m: float = 100.0
    min_range_m: float = 1.0
    range_sigma_m: float = 0.02
    height_above_antenna_m: float = 0.30  # lever arm: LiDAR origin this far straight above the antenna


@dataclass
class SimParams:
    preset: str = "canyon1"
    seed: int = 0
    duration_s: float = 240.0
    gnss_rate_hz: float = 1.0
    start_week: int = 2051  # GPS week / time of week of the first epoch (the UrbanNav TST drive)
    start_tow_s: float = 46701.0
    origin_lat_deg: float = 22.2988  # Tsim Sha Tsui, Hong Kong; the intersection of the drive
    origin_lon_deg: float = 114.1722
    origin_height_m: float = 5.0  # ellipsoidal height of street level
    antenna_height_m: float = 1.8  # antenna above street level
    cruise_speed_mps: float = 6.0
    stops: int = 2  # stops of 20 s (traffic light before the turn, one more on the main street)
    nav: list | None = None  # RINEX nav path(s); None -> built-in nominal constellation
    city: CityParams = field(default_factory=CityParams)
    noise: NoiseParams = field(default_factory=NoiseParams)
    clock: ClockParams = field(default_factory=ClockParams)
    propagation: PropagationParams = field(default_factory=PropagationParams)
    lidar: LidarParams = field(default_factory=LidarParams)

    @property
    def start_gps_s(self) -> float:
        return self.start_week * 604800.0 + self.start_tow_s

    @classmethod
    def from_dict(cls, d: dict | None = None, prefix: str = "sim") -> "SimParams":
        """Build from a nested dict; unknown keys and bad values raise ConfigError."""
        d = {} if d is None else d
        if not isinstance(d, dict):
            raise ConfigError(prefix, f"expected a mapping, got {type(d).__name__}")
        if prefix in d and isinstance(d[prefix], dict) and len(d) == 1:
            d = d[prefix]
        preset = d.get("preset", cls.preset)
        if preset not in PRESETS:
            raise ConfigError(f"{prefix}.preset", f"unknown preset {preset!r} (known: {', '.join(PRESETS)})")
        merged = copy.deepcopy(PRESETS[preset])
        _deep_update(merged, d)
        p = _build(cls, merged, prefix)
        p.validate(prefix)
        return p

    def to_dict(self) -> dict:
        """Every parameter, seed included: ``{'sim': {...}}`` (round-trips through from_dict)."""
        return {"sim": asdict(self)}

    def validate(self, prefix: str = "sim") -> None:
        k = prefix
        if isinstance(self.seed, bool) or not isinstance(self.seed, numbers.Integral):
            raise ConfigError(f"{k}.seed", f"must be an integer, got {self.seed!r}")
        if int(self.seed) < 0:
            raise ConfigError(f"{k}.seed", "must be >= 0")
        self.seed = int(self.seed)
        _pos(f"{k}.duration_s", self.duration_s, hi=7200.0)
        _pos(f"{k}.gnss_rate_hz", self.gnss_rate_hz, hi=20.0)
        _pos(f"{k}.cruise_speed_mps", self.cruise_speed_mps, hi=30.0)
        _pos(f"{k}.antenna_height_m", self.antenna_height_m, hi=10.0)
        if not isinstance(self.stops, numbers.Integral) or not 0 <= self.stops <= 10:
            raise ConfigError(f"{k}.stops", f"must be an integer 0..10, got {self.stops!r}")
        if not -70.0 <= float(self.origin_lat_deg) <= 70.0:
            raise ConfigError(f"{k}.origin_lat_deg", "must be within +-70 deg")
        c = self.city
        if not float(c.street_width_m) >= 2.0:
            raise ConfigError(f"{k}.city.street_width_m", f"must be >= 2 m, got {c.street_width_m}")
        if not 0.0 <= 2.0 * float(c.sidewalk_m) < float(c.street_width_m) - 2.5:
            raise ConfigError(f"{k}.city.sidewalk_m",
                              f"two sidewalks of {c.sidewalk_m} m leave no lane in a {c.street_width_m} m street")
        _range(f"{k}.city.height_range_m", c.height_range_m, lo=0.0, strict_lo=True)
        _range(f"{k}.city.facade_length_range_m", c.facade_length_range_m, lo=2.0)
        _range(f"{k}.city.gap_range_m", c.gap_range_m, lo=0.0)
        _range(f"{k}.city.depth_range_m", c.depth_range_m, lo=2.0)
        if c.turn not in ("left", "right"):
            raise ConfigError(f"{k}.city.turn", f"must be 'left' or 'right', got {c.turn!r}")
        for name in ("n_parked", "n_moving"):
            v = getattr(c, name)
            if not isinstance(v, numbers.Integral) or v < 0:
                raise ConfigError(f"{k}.city.{name}", f"must be a non-negative integer, got {v!r}")
        _pos(f"{k}.city.furniture_spacing_m", c.furniture_spacing_m)
        _range(f"{k}.city.block_length_range_m", c.block_length_range_m, lo=10.0)
        _range(f"{k}.city.side_street_width_range_m", c.side_street_width_range_m, lo=2.0)
        _range(f"{k}.city.podium_height_range_m", c.podium_height_range_m, lo=0.0, strict_lo=True)
        _range(f"{k}.city.setback_range_m", c.setback_range_m, lo=0.0)
        if not isinstance(c.podium_prob, numbers.Real) or not 0.0 <= c.podium_prob <= 1.0:
            raise ConfigError(f"{k}.city.podium_prob", f"must be in [0, 1], got {c.podium_prob!r}")
        n = self.noise
        for f in fields(n):
            v = getattr(n, f.name)
            if not isinstance(v, numbers.Real) or not v >= 0.0:
                raise ConfigError(f"{k}.noise.{f.name}", f"must be a number >= 0, got {v!r}")
        _pos(f"{k}.noise.multipath_tau_s", n.multipath_tau_s)
        _range(f"{k}.clock.bias_range_m", self.clock.bias_range_m, lo=-1e9)
        _range(f"{k}.clock.drift_range_mps", self.clock.drift_range_mps, lo=-1e6)
        _range(f"{k}.clock.isb_range_m", self.clock.isb_range_m, lo=-1e9)
        pr = self.propagation
        _range(f"{k}.propagation.reflection_loss_range_db", pr.reflection_loss_range_db, lo=0.0)
        if not 0.0 <= pr.receiver_mask_deg < 90.0:
            raise ConfigError(f"{k}.propagation.receiver_mask_deg", "must be in [0, 90)")
        if not 0.0 <= pr.mask_deg < 90.0:
            raise ConfigError(f"{k}.propagation.mask_deg", "must be in [0, 90)")
        li = self.lidar
        _pos(f"{k}.lidar.rate_hz", li.rate_hz, hi=100.0)
        if not 0.01 <= float(li.azimuth_step_deg) <= 10.0:
            raise ConfigError(f"{k}.lidar.azimuth_step_deg", "must be in [0.01, 10] deg")
        _pos(f"{k}.lidar.max_range_m", li.max_range_m)
        if self.nav is not None:
            if isinstance(self.nav, str):
                self.nav = [s for s in self.nav.split(",") if s]
            if not isinstance(self.nav, (list, tuple)) or not all(isinstance(s, str) for s in self.nav):
                raise ConfigError(f"{k}.nav", "must be a path or a list of paths")
            self.nav = list(self.nav) or None


def _deep_update(dst: dict, src: dict) -> None:
    for key, val in src.items():
        if isinstance(val, dict) and isinstance(dst.get(key), dict):
            _deep_update(dst[key], val)
        else:
            dst[key] = copy.deepcopy(val)


_NESTED = {"city": CityParams, "noise": NoiseParams, "clock": ClockParams,
           "propagation": PropagationParams, "lidar": LidarParams}


def _build(cls, d: dict, prefix: str):
    names = {f.name: f for f in fields(cls)}
    kwargs = {}
    for key, val in d.items():
        if key not in names:
            raise ConfigError(f"{prefix}.{key}", f"unknown key (known: {', '.join(names)})")
        sub = _NESTED.get(key) if cls is SimParams else None
        if sub is not None:
            if not isinstance(val, dict):
                raise ConfigError(f"{prefix}.{key}", "expected a mapping")
            kwargs[key] = _build(sub, val, f"{prefix}.{key}")
        else:
            default = names[key].default
            if cls is not SimParams and isinstance(val, (list, tuple)):
                # `--set sim.city.height_range_m=40,160` arrives as strings: numbers are meant
                val = [_number(x) for x in val]
            if isinstance(default, float) and isinstance(val, numbers.Real) and not isinstance(val, bool):
                val = float(val)
            elif isinstance(default, float) and not isinstance(val, numbers.Real):
                raise ConfigError(f"{prefix}.{key}", f"must be a number, got {val!r}")
            kwargs[key] = val
    return cls(**kwargs)


def _number(x):
    if isinstance(x, str):
        try:
            return float(x)
        except ValueError:
            return x  # left for the range check to name the key
    return x


def _pos(key, v, hi=None):
    if isinstance(v, bool) or not isinstance(v, numbers.Real) or not v > 0.0 or (hi is not None and v > hi):
        raise ConfigError(key, f"must be a number in (0, {hi if hi is not None else 'inf'}], got {v!r}")


def _range(key, v, lo, strict_lo=False):
    ok = isinstance(v, (list, tuple)) and len(v) == 2 and all(
        isinstance(x, numbers.Real) and not isinstance(x, bool) for x in v)
    if not ok:
        raise ConfigError(key, f"must be a [low, high] pair of numbers, got {v!r}")
    a, b = float(v[0]), float(v[1])
    if a < lo or (strict_lo and a <= lo):
        raise ConfigError(key, f"low end {a} must be {'>' if strict_lo else '>='} {lo}")
    if b < a:
        raise ConfigError(key, f"high end {b} is below the low end {a}")
