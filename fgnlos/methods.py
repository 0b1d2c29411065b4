"""The method grammar: one name -> one typed :class:`MethodSpec`, and what each method needs.

Grammar (docs/conventions.md)::

    wls | wls_ne | wls_nc | wls_nc_reflector
    fgo_{snapshot|window|batch}[_ins][_nc|_nc_reflector|_ne][_tdcp][_<kernel>|_gnc]

in this order, ``<kernel>`` one of :data:`KERNEL_NAMES`. Restrictions:
``_ins`` (tightly coupled GNSS/INS, :mod:`fgnlos.ins`) runs in the window
or the batch, not in a snapshot, and takes no ``_tdcp``; ``_tdcp`` links epochs, so
not in a snapshot; ``_gnc`` is an optimiser of the whole drive, so batch only
(``fgo_batch_gnc``, ``fgo_batch_ins_gnc``: GTSAM's GncLMOptimizer with the
pseudorange factors as its robust-capable ones; ``fgo_window_ins_gnc`` is
refused like ``fgo_window_gnc``).

The NLOS part names the correction the estimator's input table carries
(:data:`fgnlos.nlos.CORRECTIONS`): ``_ne`` exclusion, ``_nc`` the paper's
eq. 7-9, ``_nc_reflector`` the reflector-aware delay. The estimators never
correct anything themselves: the run loop (:mod:`fgnlos.run`) hands each
method the table of its correction, and a drive without a facade source is
refused by :func:`check_methods` before any work.

This module is the ground floor of the method layer: it imports only
:mod:`fgnlos.errors`, so that the config layer and every stage can parse
names without loading GTSAM, Open3D or the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

from fgnlos.errors import ConfigError

KERNEL_NAMES = ("huber", "cauchy", "gemanmcclure", "dcs", "tukey")
MODES = ("snapshot", "window", "batch")
# NLOS tokens -> correction (fgnlos.nlos.CORRECTIONS)
NLOS_TOKENS = {"ne": "exclude", "nc": "paper", "nc_reflector": "reflector"}
WLS_METHODS = ("wls", "wls_ne", "wls_nc", "wls_nc_reflector")
GRAMMAR = "wls[_ne|_nc|_nc_reflector] or fgo_{snapshot|window|batch}[_ins][_nc|_nc_reflector|_ne][_tdcp][_<kernel>|_gnc]"

# inputs a method can need -> the config keys that provide them (named in errors)
INPUT_KEYS = {
    "facades": "lidar.frames or map.buildings (a facade source)",
    "imu": "ins.imu (an IMU file)",
    "odometry": "odometry rows (data.odometry, or odom3 lines in a smartloc data.input)",
}


@dataclass(frozen=True)
class MethodSpec:
    """A parsed method name.

    estimator : 'wls' (:func:`fgnlos.gnss.wls.solve_wls`), 'graph'
        (:func:`fgnlos.graph.run_graph`) or 'ins' (:func:`fgnlos.ins.run_ins`)
    mode : 'snapshot' | 'window' | 'batch' ('snapshot' for wls)
    nlos : correction of the input table: 'none' | 'exclude' | 'paper' | 'reflector'
    tdcp : time-differenced carrier-phase factors
    kernel : robust kernel of the pseudorange factors ('none' = Gaussian)
    gnc : graduated non-convexity (batch)
    """

    name: str
    estimator: str
    mode: str
    nlos: str = "none"
    tdcp: bool = False
    kernel: str = "none"
    gnc: bool = False

    @property
    def needs(self) -> tuple[str, ...]:
        """Inputs beyond the GNSS rows (keys of :data:`INPUT_KEYS`) the name promises to use."""
        out = []
        if self.nlos != "none":
            out.append("facades")
        if self.estimator == "ins":
            out.append("imu")
        return tuple(out)

    @property
    def graph_method(self) -> str:
        """The estimator's own name: the method without its NLOS part (``fgo_window_nc_huber`` -> ``fgo_window_huber``)."""
        if self.estimator == "wls":
            return "wls"
        parts = ["fgo", self.mode] + (["ins"] if self.estimator == "ins" else []) + (["tdcp"] if self.tdcp else [])
        if self.gnc:
            parts.append("gnc")
        elif self.kernel != "none":
            parts.append(self.kernel)
        return "_".join(parts)

    @property
    def linked_epochs(self) -> bool:
        """Window or batch graph (between-epoch factors such as odometry apply)."""
        return self.estimator == "graph" and self.mode in ("window", "batch")


def _err(name: str, why: str) -> ConfigError:
    return ConfigError("methods", f"'{name}': {why} (grammar: {GRAMMAR})")


def parse_method(name) -> MethodSpec:
    """Method name -> :class:`MethodSpec`; anything outside the grammar is a ConfigError (key ``methods``)."""
    name = str(name).strip()
    if name in WLS_METHODS:
        nlos = "none" if name == "wls" else NLOS_TOKENS[name[4:]]
        return MethodSpec(name, "wls", "snapshot", nlos)
    parts = name.split("_")
    if len(parts) < 2 or parts[0] != "fgo" or parts[1] not in MODES:
        if parts[0] == "wls":
            raise _err(name, "a WLS method takes only _ne, _nc or _nc_reflector")
        raise _err(name, "unknown method")
    mode, toks = parts[1], parts[2:]
    kw: dict = {"estimator": "graph", "mode": mode}
    i = 0

    def take(tok: str) -> bool:
        nonlocal i
        if i < len(toks) and toks[i] == tok:
            i += 1
            return True
        return False

    if take("ins"):
        if mode == "snapshot":
            raise _err(name, "the GNSS/INS smoother (_ins) links epochs by the IMU: fgo_window_ins... or fgo_batch_ins...")
        kw["estimator"] = "ins"
    if take("nc"):
        kw["nlos"] = "reflector" if take("reflector") else "paper"
    elif take("ne"):
        kw["nlos"] = "exclude"
    if take("tdcp"):
        if mode == "snapshot":
            raise _err(name, "carrier-phase (tdcp) factors link epochs; use fgo_window_tdcp or fgo_batch_tdcp")
        if kw["estimator"] == "ins":
            raise _err(name, "the GNSS/INS smoother takes no tdcp factors")
        kw["tdcp"] = True
    if i < len(toks):
        tok = toks[i]
        if tok == "gnc":
            if mode != "batch":
                raise _err(name, "_gnc (graduated non-convexity) is a batch optimiser: fgo_batch..._gnc")
            kw["gnc"] = True
            i += 1
        elif tok in KERNEL_NAMES:
            kw["kernel"] = tok
            i += 1
    if i < len(toks):
        tok = toks[i]
        known = {"ins", "nc", "ne", "reflector", "tdcp", "gnc", *KERNEL_NAMES}
        if tok in known:
            raise _err(name, f"'{tok}' is repeated or out of order (order: _ins, _nc|_nc_reflector|_ne, _tdcp, kernel or _gnc)")
        raise _err(name, f"unknown suffix '{tok}' (kernels: {', '.join(KERNEL_NAMES)})")
    return MethodSpec(name, **kw)


def parse_methods(names) -> list[MethodSpec]:
    """Every listed name parsed; an empty list or a repeated name is a ConfigError."""
    names = list(names or [])
    if not names:
        raise ConfigError("methods", "no method listed")
    seen = set()
    for n in names:
        if n in seen:
            raise ConfigError("methods", f"'{n}' is listed twice")
        seen.add(n)
    return [parse_method(n) for n in names]


def check_methods(specs: list[MethodSpec], available: set[str], drive: str, odometry_on: bool = False) -> None:
    """Refuse a method whose input the drive lacks: ConfigError naming the method and the missing key.

    ``available`` holds the inputs (keys of :data:`INPUT_KEYS`) the drive
    provides; ``odometry_on`` is ``graph.odometry``, which adds odometry rows
    to every window and batch graph.
    """
    for s in specs:
        missing = [INPUT_KEYS[n] for n in s.needs if n not in available]
        if missing:
            raise ConfigError("methods", f"method '{s.name}' needs {' and '.join(missing)}; this {drive} drive has none")
    if odometry_on and "odometry" not in available:
        raise ConfigError("graph.odometry", f"is true but this {drive} drive has no {INPUT_KEYS['odometry']}")


__all__ = ["MethodSpec", "parse_method", "parse_methods", "check_methods", "KERNEL_NAMES", "MODES", "GRAMMAR"]
