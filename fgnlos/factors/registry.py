"""Factor sources switched on from a config: ``graph.factors: [{kind: height, height_m: 7.8, sigma_m: 0.3}]``.

An item's ``kind`` is a built-in kind (:data:`BUILTIN`, resolved by name) or
the import path ``package.module:Class`` of a user's source; its other keys
are the keyword arguments of the class. A source class has a ``name`` (its
factor kind: the key of its error model, ``graph.error_models.<name>``, and
of its row counts) and ``add(ctx)`` (:mod:`fgnlos.factors.base`). One
instance is made per estimator run (a source may keep per-run state).

The built-in kinds are listed as import paths, not imported here: a new
factor file plus its line in :data:`BUILTIN` (or no line at all, with the
``module:Class`` form) is the whole change; no estimator code refers to it.
"""

from __future__ import annotations

import importlib
from dataclasses import dataclass

from fgnlos.errors import ConfigError

# kind -> "module:Class" of the built-in factor sources a config can switch on
BUILTIN = {"height": "fgnlos.factors.height:HeightSource"}


@dataclass(frozen=True)
class FactorSpec:
    """One validated ``graph.factors`` item."""

    kind: str  # as written in the config
    target: str  # "module:Class"
    params: tuple  # (keyword, value) pairs given to the class
    name: str  # the source's ``name`` (its factor kind)

    def make(self):
        """A new source instance (one per run)."""
        return load_class(self.target, "graph.factors")(**dict(self.params))


def load_class(target: str, key: str):
    """The class of ``module:Class``; ConfigError naming ``key`` when it cannot be imported or is no source."""
    mod_name, sep, cls_name = target.partition(":")
    if not sep or not mod_name or not cls_name:
        raise ConfigError(key, f"'{target}' is neither a built-in factor kind ({', '.join(BUILTIN)}) nor an import path 'module:Class'")
    try:
        mod = importlib.import_module(mod_name)
    except Exception as err:  # ImportError, or the user's module failing while it loads
        raise ConfigError(key, f"cannot import '{mod_name}' ({type(err).__name__}: {err})") from None
    cls = getattr(mod, cls_name, None)
    if cls is None:
        raise ConfigError(key, f"module '{mod_name}' has no '{cls_name}'")
    if not isinstance(getattr(cls, "name", None), str) or not callable(getattr(cls, "add", None)):
        raise ConfigError(key, f"'{target}' is not a factor source (it needs a 'name' string and an 'add(ctx)' method)")
    return cls


def factor_specs(items, prefix: str = "graph.factors") -> tuple:
    """Validate a ``graph.factors`` list: each item's class is imported and built once with its parameters.

    Unknown kinds, unimportable paths, bad parameters and two sources of the
    same name raise :class:`ConfigError` naming ``<prefix>[i]`` (one line).
    """
    if items is None:
        return ()
    if not isinstance(items, (list, tuple)):
        raise ConfigError(prefix, f"expected a list of factors ({{kind: ..., <parameters>}}), got {items!r}")
    out, names = [], {}
    for i, item in enumerate(items):
        key = f"{prefix}[{i}]"
        if isinstance(item, str):
            item = {"kind": item}
        if not isinstance(item, dict) or "kind" not in item:
            raise ConfigError(key, f"expected a mapping with 'kind' (built in: {', '.join(BUILTIN)}; or 'module:Class'), got {item!r}")
        kind = str(item["kind"])
        target = BUILTIN.get(kind, kind)
        if target == kind and ":" not in kind:
            raise ConfigError(f"{key}.kind", f"unknown factor kind '{kind}' (built in: {', '.join(BUILTIN)}; a user's source is 'module:Class')")
        cls = load_class(target, f"{key}.kind")
        params = tuple((str(k), v) for k, v in item.items() if k != "kind")
        try:
            cls(**dict(params))
        except (TypeError, ValueError) as err:
            raise ConfigError(key, f"{kind}: {err}") from None
        if cls.name in names:
            raise ConfigError(key, f"a second '{cls.name}' source (also {prefix}[{names[cls.name]}]): give each kind once")
        names[cls.name] = i
        out.append(FactorSpec(kind, target, params, cls.name))
    return tuple(out)
