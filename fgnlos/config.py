"""Run configuration: YAML files merged over defaults, ``--set`` overrides, strict keys.

A config is a nested dict. :data:`DEFAULTS` lists every key the pipeline
reads; a key that is not there is an error naming it (a typo must never be
silently ignored). The sections ``graph``, ``nlos``, ``lidar``, ``sim``,
``ins`` and ``map`` belong to their stages, which validate them against their
own parameter dataclasses (:func:`dataclass_from_dict`) when
:func:`fgnlos.run.validate_config` checks the job, before any work.

Values given with ``--set dotted.key=value`` are parsed as YAML scalars; a
list-valued key takes a comma-separated list (``--set data.nav=a.19n,b.19b``).
Strings may use ``${data_dir}`` for the shared data folder
(:func:`fgnlos.datasets.shared_data_dir`).
"""

from __future__ import annotations

import copy
import dataclasses
from pathlib import Path
from typing import Any

import yaml

from fgnlos.datasets import shared_data_dir
from fgnlos.errors import ConfigError

# libyaml's safe loader when PyYAML was built with it (same documents, same errors with marks; ~10x faster)
_YAML_LOADER = getattr(yaml, "CSafeLoader", yaml.SafeLoader)

DEFAULTS: dict[str, Any] = {
    "dataset": "",
    "kind": "rinex",  # rinex (also a recording's drive.yaml; 'recorded' is a synonym) | sim | smartloc
    "data": {
        "obs": None,
        "nav": [],
        "truth": None,
        "truth_format": "auto",
        "truth_tolerance_s": 0.1,
        "tow_start": None,
        "tow_end": None,
        "input": None,
        "odometry": None,  # CSV of forward speed and yaw rate (fgnlos.drives.odometry), a RINEX drive's odometry
    },
    "gnss": {
        "systems": ["G", "C"],
        "elev_mask_deg": 15.0,
        "cn0_mask_dbhz": 0.0,
        "iono": "klobuchar",
        "tropo": "saastamoinen",
        "weights": {"model": "eq12", "a": 30.0, "A": 32.0, "F": 10.0, "T": 45.0, "sigma_code_m": 0.3},
        "max_gdop": 30.0,
    },
    "methods": ["wls"],
    "graph": {},
    "nlos": {},
    "lidar": {},
    "sim": {},
    "ins": {},
    # building map (fgnlos.maps): files (KML, GeoJSON, CSV height list), the datum of their heights
    # ('msl' | 'ellipsoid') and the ground height in that datum; the NLOS knobs of
    # fgnlos.nlos.map_methods.MapNlosParams are validated there
    "map": {"buildings": [], "height_datum": "msl", "ground_height_m": None},
    "output": {"figures": True},
}

# sections whose inner keys are validated by their own stage
OPEN_SECTIONS = ("graph", "nlos", "lidar", "sim", "ins", "map")


def _merge(base: dict, over: dict, prefix: str, source: str) -> dict:
    out = copy.deepcopy(base)
    for k, v in (over or {}).items():
        key = f"{prefix}{k}"
        if k not in base:
            raise ConfigError(key, "no such config key", source)
        if isinstance(base[k], dict):
            if not isinstance(v, dict):
                raise ConfigError(key, f"expected a mapping, got {type(v).__name__}", source)
            if not prefix and k in OPEN_SECTIONS:
                out[k] = _merge_open(base[k], v)
            else:
                out[k] = _merge(base[k], v, f"{key}.", source)
        else:
            out[k] = _coerce(key, base[k], v, source)
    return out


def _merge_open(base: dict, over: dict) -> dict:
    out = copy.deepcopy(base)
    for k, v in over.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _merge_open(out[k], v)
        else:
            out[k] = copy.deepcopy(v)
    return out


# Keys whose default (None or a list) does not tell their type: what they must hold.
_NUMBER_KEYS = ("data.tow_start", "data.tow_end")
_PATH_KEYS = ("data.obs", "data.truth", "data.input", "data.odometry")
_STR_LIST_KEYS = ("data.nav", "gnss.systems", "methods")
_SYSTEM_LETTERS = ("G", "R", "E", "C", "J")
# Allowed closed ranges of numeric keys (a NaN or an infinite value is never allowed).
_RANGES = {
    "data.truth_tolerance_s": (0.0, 3600.0),
    "gnss.elev_mask_deg": (-90.0, 90.0),
    "gnss.cn0_mask_dbhz": (0.0, 100.0),
    "gnss.max_gdop": (0.0, float("inf")),
}


def _check_typed(key: str, value, source):
    """Type checks of the keys listed above; returns the value normalised."""
    if key in _NUMBER_KEYS:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(key, f"expected a number, got {value!r}", source)
        value = float(value)
    elif key in _PATH_KEYS and not isinstance(value, str):
        raise ConfigError(key, f"expected a file path, got {value!r}", source)
    elif key in _STR_LIST_KEYS:
        bad = [v for v in value if not isinstance(v, str) or not v.strip()]
        if bad:
            raise ConfigError(key, f"expected a list of names, got the item {bad[0]!r}", source)
        if key == "gnss.systems":
            unknown = [v for v in value if v not in _SYSTEM_LETTERS]
            if unknown:
                raise ConfigError(key, f"unknown system letter {unknown[0]!r} (known: {', '.join(_SYSTEM_LETTERS)})", source)
    if isinstance(value, float):
        lo, hi = _RANGES.get(key, (-float("inf"), float("inf")))
        if not (value == value and abs(value) != float("inf") and lo <= value <= hi):
            raise ConfigError(key, f"{value!r} is not a finite number in [{lo:g}, {hi:g}]", source)
    return value


def _coerce(key: str, default, value, source):
    if value is None:
        return None
    return _check_typed(key, _coerce_type(key, default, value, source), source)


def _coerce_type(key: str, default, value, source):
    if isinstance(default, bool):
        if isinstance(value, bool):
            return value
        raise ConfigError(key, f"expected true/false, got {value!r}", source)
    if isinstance(default, float) and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if isinstance(default, (int, float)) and not isinstance(value, (int, float)) or isinstance(value, bool) and isinstance(default, (int, float)):
        raise ConfigError(key, f"expected a number, got {value!r}", source)
    if isinstance(default, list):
        if isinstance(value, str):
            return [s.strip() for s in value.split(",") if s.strip()]
        if isinstance(value, dict):
            raise ConfigError(key, f"expected a list, got a mapping {value!r}", source)
        if not isinstance(value, list):
            return [value]
        return value
    if isinstance(default, str) and not isinstance(value, str):
        raise ConfigError(key, f"expected a string, got {value!r}", source)
    return value


def load_config(path: str | Path | None, overrides: list[str] | None = None) -> dict:
    """Defaults <- YAML file <- ``--set`` overrides; raises ConfigError/InputError."""
    from fgnlos.errors import InputError

    cfg = copy.deepcopy(DEFAULTS)
    source = None
    if path is not None:
        path = Path(path)
        source = str(path)
        if not path.exists():
            raise InputError(path, "config file does not exist")
        try:
            user = yaml.load(path.read_text(), Loader=_YAML_LOADER) or {}
        except yaml.YAMLError as err:
            mark = getattr(err, "problem_mark", None)
            raise InputError(path, f"invalid YAML ({getattr(err, 'problem', err)})", None if mark is None else mark.line + 1) from None
        if not isinstance(user, dict):
            raise InputError(path, "a config must be a YAML mapping")
        cfg = _merge(cfg, user, "", source)
    for item in overrides or []:
        if "=" not in item:
            raise ConfigError(item, "--set expects dotted.key=value")
        key, raw = item.split("=", 1)
        key = key.strip()
        try:
            value = yaml.load(raw, Loader=_YAML_LOADER) if raw.strip() else None
        except yaml.YAMLError:
            value = raw
        if isinstance(value, (dict,)):
            value = raw
        cfg = set_dotted(cfg, key, value)
    return expand(cfg)


def set_dotted(cfg: dict, key: str, value) -> dict:
    parts = key.split(".")
    node_default: Any = DEFAULTS
    node = cfg
    for i, p in enumerate(parts[:-1]):
        open_section = parts[0] in OPEN_SECTIONS
        if not isinstance(node, dict) or (p not in node and not open_section):
            raise ConfigError(key, "no such config key (--set)")
        node = node.setdefault(p, {})
        node_default = node_default.get(p, {}) if isinstance(node_default, dict) else {}
    last = parts[-1]
    if parts[0] in OPEN_SECTIONS and len(parts) > 1:
        node[last] = [s for s in value.split(",")] if isinstance(value, str) and "," in value else value
        return cfg
    if not isinstance(node, dict) or last not in node_default:
        raise ConfigError(key, "no such config key (--set)")
    node[last] = _coerce(key, node_default[last], value, "--set")
    return cfg


def expand(cfg):
    """Replace ``${data_dir}`` in every string."""
    if isinstance(cfg, dict):
        return {k: expand(v) for k, v in cfg.items()}
    if isinstance(cfg, list):
        return [expand(v) for v in cfg]
    if isinstance(cfg, str) and "${data_dir}" in cfg:
        return cfg.replace("${data_dir}", str(shared_data_dir()))
    return cfg


def dataclass_from_dict(cls, values: dict | None, prefix: str):
    """Build a dataclass from a config section, rejecting unknown keys by name."""
    values = values or {}
    names = {f.name: f for f in dataclasses.fields(cls)}
    kwargs = {}
    for k, v in values.items():
        if k not in names:
            raise ConfigError(f"{prefix}.{k}", f"no such config key (known: {', '.join(sorted(names))})")
        kwargs[k] = v
    try:
        return cls(**kwargs)
    except ConfigError:
        raise
    except (TypeError, ValueError) as err:
        raise ConfigError(prefix, str(err)) from None
