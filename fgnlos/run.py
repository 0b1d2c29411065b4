"""One loop: a drive x the configured methods -> solutions and metrics.

:func:`validate_config` checks a whole job from its config alone (method
names, the inputs each method needs against what the drive will provide,
every stage's section against the job kind) before anything is read,
simulated or written. :func:`solve_drive` then runs, on any
:class:`~fgnlos.drives.Drive`:

1. shared preprocessing, once: the facade provider (perception) when a
   method needs facades, and one :func:`fgnlos.nlos.apply_nlos` table per
   NLOS correction the methods name;
2. each method through :data:`ESTIMATORS` (the registry from
   :attr:`MethodSpec.estimator` to the estimator call) on the table of its
   correction.

``Solution.wall_s`` is the method's own work only; the shared preprocessing
is reported once in ``metrics.json`` ``"preprocess_s"`` (docs/conventions.md).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field

import numpy as np

from fgnlos.drives import Drive, available_inputs, facade_source_name
from fgnlos.errors import ConfigError, InputError
from fgnlos.evaluation.metrics import ErrorSeries, error_stats, errors_against_truth, nlos_detection_stats
from fgnlos.gnss.types import RangeTable, Solution, Truth
from fgnlos.methods import MethodSpec, check_methods, parse_methods

log = logging.getLogger(__name__)

NO_FRAME_STATUS = "degraded: no LiDAR frame within lidar.max_age_s, NLOS not checked"
NLOS_MODES = ("skyplot", "exact")


@dataclass
class RunResult:
    dataset: str
    solutions: list[Solution]
    errors: dict[str, ErrorSeries]
    metrics: dict
    table: RangeTable | None = None
    truth: Truth | None = None
    extras: dict = field(default_factory=dict)


@dataclass(frozen=True)
class Job:
    """A validated config: its methods and the inputs they need."""

    cfg: dict
    specs: tuple[MethodSpec, ...]
    needs: frozenset
    warnings: tuple[str, ...] = ()


# ---------------------------------------------------------------- validation

def _given(v) -> bool:
    return v not in (None, "", [], {})


def _section_warnings(cfg: dict, specs) -> list[str]:
    """A config section the job cannot use: an error when it contradicts the kind, else a one-line warning."""
    kind = cfg.get("kind", "rinex")
    d = cfg["data"]
    if kind == "sim":
        for key in ("obs", "nav", "truth", "input", "odometry"):
            if _given(d.get(key)):
                raise ConfigError(f"data.{key}", "a simulated drive (kind: sim) reads no data files; it is made from the sim: section")
    else:
        if _given(cfg.get("sim")):
            raise ConfigError("sim", f"is the simulator's section; this is a kind: {kind} job (kind: sim simulates a drive)")
        if kind == "smartloc":
            for key in ("obs", "nav", "odometry"):
                if _given(d.get(key)):
                    raise ConfigError(f"data.{key}", "a smartloc job reads data.input (the *_Input.txt file), not RINEX")
        elif _given(d.get("input")):
            raise ConfigError("data.input", f"is the smartLoc input of a kind: smartloc job; this is a kind: {kind} job")
    uses_nlos = any(s.nlos != "none" for s in specs)
    uses_ins = any(s.estimator == "ins" for s in specs)
    uses_graph = any(s.estimator != "wls" for s in specs)
    out = []
    unused = [("nlos", uses_nlos, "no method of this job handles NLOS (_ne, _nc, _nc_reflector)"),
              ("lidar", uses_nlos, "no method of this job uses facades (_ne, _nc, _nc_reflector)"),
              ("ins", uses_ins, "no method of this job is a GNSS/INS one (fgo_window_ins...)"),
              ("graph", uses_graph, "no method of this job is a graph (fgo_...)")]
    for name, used, why in unused:
        sec = cfg.get(name) or {}
        if (name == "lidar" and set(sec) <= {"source"}) or (name == "nlos" and set(sec) <= {"mode"}):
            continue  # the shipped configs state lidar.source and nlos.mode for readers; defaults otherwise
        if _given(sec) and not used:
            out.append(f"config section '{name}' is not used: {why}")
    if uses_graph and not any(s.estimator == "graph" for s in specs):
        # only INS methods: of the graph: section they read error_models (their own knobs are ins.*)
        for key in cfg.get("graph") or {}:
            if key != "error_models":
                out.append(f"config key 'graph.{key}' is not used: the GNSS/INS methods read ins.* and only graph.error_models")
    if _given(d.get("odometry")) and not (cfg.get("graph") or {}).get("odometry") is True:
        out.append("config key 'data.odometry' is not used: graph.odometry is not true")
    if _given((cfg.get("map") or {}).get("buildings")) and not uses_nlos:
        out.append("config key 'map.buildings' is not used: no method of this job uses facades (_ne, _nc, _nc_reflector)")
    return out


def validate_config(cfg: dict) -> Job:
    """Check a job before any work: ConfigError naming the method and missing key, or the bad key."""
    from fgnlos.drives import KINDS

    kind = cfg.get("kind", "rinex")
    if kind not in KINDS:
        raise ConfigError("kind", f"unknown job kind '{kind}' ({', '.join(KINDS)})")
    specs = parse_methods(cfg.get("methods"))
    warnings = _section_warnings(cfg, specs)
    from fgnlos.io.odometry import split_graph_config

    graph_cfg, odo_params = split_graph_config(cfg.get("graph"))
    available = available_inputs(cfg)
    check_methods(specs, available, kind, odo_params is not None and any(s.linked_epochs for s in specs))
    needs = {n for s in specs for n in s.needs}
    if odo_params is not None and any(s.linked_epochs for s in specs):
        needs.add("odometry")
    # every stage's section, checked by the stage's own parameters (no data read)
    from fgnlos.graph.params import resolve_params

    resolved = {}
    for s in specs:
        if s.estimator == "graph":
            resolved[s.name] = resolve_params(s.graph_method, graph_cfg)
        elif s.estimator == "ins":
            resolved[s.name] = _ins_params(s, cfg, graph_cfg, specs)
    warnings += _error_model_use(specs, resolved, graph_cfg)
    if "facades" in needs:
        nlos_settings(cfg, kind)
        if kind == "sim":
            from fgnlos.drives.sim import perception_settings

            perception_settings(cfg.get("lidar") or {})
        elif facade_source_name(cfg) == "lidar":
            from fgnlos.drives.rinex import recorded_lidar_settings

            recorded_lidar_settings(cfg)
        if facade_source_name(cfg) == "map":
            _check_map_specs(cfg, specs)
        elif facade_source_name(cfg) == "lidar+map":
            from fgnlos.nlos.lidar_map import check_lidar_map_config

            check_lidar_map_config(cfg)
    if kind == "sim":
        from fgnlos.sim.params import SimParams

        SimParams.from_dict(cfg.get("sim") or {})
    return Job(cfg, tuple(specs), frozenset(needs), tuple(warnings))


def _gnss_graph_kinds(specs, graph_cfg: dict | None) -> tuple:
    """The ``graph.error_models`` kinds an INS method leaves to the job's GNSS graphs (which check them), none without one."""
    if not any(s.estimator == "graph" for s in specs):
        return ()
    em = (graph_cfg or {}).get("error_models")
    return tuple(str(k) for k in em) if isinstance(em, dict) else ()


def _ins_params(spec: MethodSpec, cfg: dict, graph_cfg: dict | None, specs=()):
    """The InsParams of an INS method: the ``ins:`` section and the ``graph.error_models`` entries of its factor kinds."""
    from fgnlos.ins.params import ins_params, ins_section

    return ins_params(spec.graph_method, ins_section(cfg)[0], error_models=(graph_cfg or {}).get("error_models"),
                      skip_kinds=_gnss_graph_kinds(specs, graph_cfg))


def _error_model_use(specs, resolved: dict, graph_cfg: dict | None) -> list[str]:
    """``graph.error_models`` against the methods that take it: warnings, or a ConfigError for an entry none takes.

    An INS method has no factors of a kind outside its own (pseudorange,
    Doppler): a warning names the entry and the method when a GNSS graph of
    the job takes it (refused by :func:`fgnlos.ins.params.ins_error_models`
    otherwise). A ``pseudorange`` entry that no method takes (every method
    has a kernel suffix of another model, or ``_gnc``) is refused.
    """
    em = (graph_cfg or {}).get("error_models")
    if not isinstance(em, dict) or not em:
        return []
    from fgnlos.ins.params import INS_FACTOR_KINDS

    out = []
    for s in specs:
        if s.estimator == "ins":
            for kind in em:
                if kind not in INS_FACTOR_KINDS:
                    out.append(f"config key 'graph.error_models.{kind}' is not used by '{s.name}': its factor kinds are {', '.join(INS_FACTOR_KINDS)}")
    if "pseudorange" in em:
        graphs = [(s.name, resolved[s.name]) for s in specs if s.name in resolved]
        if graphs and not any(p.error_model("pseudorange") is p.error_models.get("pseudorange") for _, p in graphs):
            names = ", ".join(n for n, _ in graphs)
            raise ConfigError("graph.error_models.pseudorange", f"no method of this job takes it ({names}: a kernel suffix keeps its own model, an entry of that model gives its parameters; _gnc keeps Gaussian pseudoranges)")
    return out


def _check_map_specs(cfg: dict, specs) -> None:
    """A building map serves ``wls_ne`` and the ``fgo_window`` methods (its labels follow the
    window's linearisation point, :mod:`fgnlos.nlos.map_methods`); anything else is refused by name."""
    from fgnlos.nlos.map_methods import check_map_methods

    for s in specs:
        if s.nlos != "none" and s.estimator == "ins":
            raise ConfigError("methods", f"'{s.name}': map-aided NLOS is not built for the INS window; use fgo_window_ne_<kernel>")
    check_map_methods(cfg)


def nlos_settings(cfg: dict, kind: str | None = None):
    """(NlosParams, detection mode, position_dependent) of the ``nlos:`` section, checked."""
    from fgnlos.nlos import NlosParams

    ncfg = dict(cfg.get("nlos") or {})
    mode = ncfg.pop("mode", "skyplot")
    if mode not in NLOS_MODES:
        raise ConfigError("nlos.mode", f"must be one of {', '.join(NLOS_MODES)}, got {mode!r}")
    position_dependent = _as_bool(ncfg.pop("position_dependent", False), "nlos.position_dependent")
    params = NlosParams.from_dict(ncfg, prefix="nlos")
    kind = kind or cfg.get("kind", "rinex")
    world_fixed = (kind == "sim" and (cfg.get("lidar") or {}).get("source", "scan") == "truth") or facade_source_name(cfg) == "map"
    if position_dependent and not world_fixed:
        # LiDAR facades are measured relative to the antenna: anchoring them at an erroneous
        # prior and letting the delay follow the estimate feeds the prior's error back
        # (fgnlos.nlos.graph_factor docstring); only world-fixed planes make it consistent
        raise ConfigError("nlos.position_dependent", "needs world-anchored facades: set lidar.source: truth")
    return params, mode, position_dependent


def _as_bool(v, key: str) -> bool:
    if isinstance(v, bool):
        return v
    s = str(v).strip().lower()
    if s in ("true", "1", "yes", "on"):
        return True
    if s in ("false", "0", "no", "off"):
        return False
    raise ConfigError(key, f"must be true or false, got {v!r}")


# ---------------------------------------------------------------- the estimator registry

@dataclass
class MethodInput:
    """What one method is given: the drive, the table of its correction (and its NlosApplied), the settings."""

    drive: Drive
    table: RangeTable
    applied: object | None
    cfg: dict
    graph_cfg: dict
    odo_params: object | None
    position_dependent: bool
    imu_cache: dict
    factor_rows: dict = field(default_factory=dict)  # method name -> {source: SourceCounts} of a graph method
    specs: tuple = ()  # the job's methods (an INS method leaves the error models of other kinds to its GNSS graphs)


def _solve_wls(spec: MethodSpec, m: MethodInput) -> Solution:
    if spec.nlos == "none":
        return m.drive.wls
    from fgnlos.gnss.wls import WlsParams, solve_wls

    wp = WlsParams(max_gdop=float(m.cfg["gnss"]["max_gdop"]))
    sol = _with_shortfall(m, lambda t: solve_wls(t, wp, method=spec.name, x0_ecef_m=m.drive.x0_ecef_m))
    if spec.nlos == "exclude":
        # exclusion: an epoch left with too few satellites is unavailable (paper Tables 2-3)
        sol.pos_ecef_m[~m.applied.available] = np.nan
    return sol


def _solve_graph(spec: MethodSpec, m: MethodInput) -> Solution:
    from fgnlos.graph import run_graph_detailed

    d = m.drive
    if spec.nlos == "reflector" and m.position_dependent:
        res = _graph_position_dependent(m.applied, spec.graph_method, m.graph_cfg, d)
        m.factor_rows[spec.name] = res.sources
        return res.solution
    last = {}

    def solve(table):
        if m.odo_params is not None and spec.linked_epochs and d.odometry is not None:
            from fgnlos.io.odometry import OdometrySource

            src = OdometrySource(d.odometry, table.epoch_time_s, d.wls.pos_ecef_m, m.odo_params)
            res = run_graph_detailed(table, spec.graph_method, m.graph_cfg, init=d.wls, extra_sources=[src], per_row=False)
            n = src.n_rows.sum(axis=0)
            log.info("method %s: odometry rows: %d speed/standstill, %d turn, %d vertical", spec.name, n[0], n[1], n[2])
        else:
            res = run_graph_detailed(table, spec.graph_method, m.graph_cfg, init=d.wls, per_row=False)
        last["res"] = res
        return res.solution

    sol = _with_shortfall(m, solve)
    m.factor_rows[spec.name] = last["res"].sources
    return sol


def _with_shortfall(m: MethodInput, solve) -> Solution:
    """``solve(table)`` on the method's table; under the delay-shortfall mixture of its corrected rows
    when its correction carries one (``nlos.shortfall_weight``, :mod:`fgnlos.nlos.shortfall`)."""
    a = m.applied
    if a is None or a.shortfall is None:
        return solve(m.table)
    from fgnlos.nlos.shortfall import solve_with_shortfall

    t0 = time.perf_counter()
    sol, _ = solve_with_shortfall(solve, m.table, a.shortfall_rows, a.shortfall)
    sol.wall_s = time.perf_counter() - t0  # every solve of the alternation
    return sol


def _graph_position_dependent(applied, method: str, graph_cfg: dict, drive: Drive) -> Solution:
    """Graph with the reflected rows as mirrored-satellite factors (delay follows the estimate).

    World-fixed facades (the city's planes of ``lidar.source: truth``, or a
    building map) are expressed at ``drive.facade_anchor_ecef_m``, which only
    puts the planes back into ECEF, not an input to the estimate. The
    Earth-rotation adjustment is evaluated at the WLS fix (constant to
    < 0.2 mm over 20 m, graph_factor docstring).
    """
    from fgnlos.graph import run_graph_detailed
    from fgnlos.graph.params import resolve_params
    from fgnlos.nlos.graph_factor import nlos_factor_rows
    from fgnlos.nlos.graph_source import MirroredNlosSource

    wls = drive.wls
    t = applied.table
    prior = np.where(np.isfinite(wls.pos_ecef_m).all(axis=1)[:, None], wls.pos_ecef_m, t.ref_pos_ecef_m)
    rows = nlos_factor_rows(applied, anchor_ecef_m=drive.facade_anchor_ecef_m, rx_prior_ecef_m=prior)
    src = MirroredNlosSource(rows, len(t.epoch_idx), resolve_params(method, graph_cfg))
    return run_graph_detailed(t, method, graph_cfg, init=wls, extra_sources=[src], per_row=False)


def _solve_ins(spec: MethodSpec, m: MethodInput) -> Solution:
    from fgnlos.ins.estimator import run_ins

    p = _ins_params(spec, m.cfg, m.graph_cfg, m.specs)
    imu = _imu_for(p, m)
    last = {}

    def solve(table):
        last["res"] = run_ins(table, spec.graph_method, imu, p, init=m.drive.wls, nav_origin_ecef_m=m.drive.nav_origin_ecef_m)
        return last["res"].solution

    sol = _with_shortfall(m, solve)
    m.factor_rows[spec.name] = last["res"].sources
    return sol


def _imu_for(p, m: MethodInput):
    """The drive's IMU for these INS parameters (placed by ``imu_T_antenna``), made once and timed as preprocessing."""
    key = (np.asarray(p.imu_T_antenna).tobytes(), p.imu_rate_hz, repr(p.noise))
    if key not in m.imu_cache:
        t0 = time.perf_counter()
        m.imu_cache[key] = m.drive.imu(p)
        m.imu_cache.setdefault("_s", 0.0)
        m.imu_cache["_s"] += time.perf_counter() - t0
    return m.imu_cache[key]


# estimator kind (MethodSpec.estimator) -> call(spec, MethodInput) -> Solution
ESTIMATORS = {"wls": _solve_wls, "graph": _solve_graph, "ins": _solve_ins}


def solve_method(spec: MethodSpec, drive: Drive, table: RangeTable, cfg: dict, applied=None) -> Solution:
    """One method on a given input ``table`` of ``drive`` through :data:`ESTIMATORS` (studies that edit the table)."""
    from fgnlos.io.odometry import split_graph_config

    graph_cfg, odo_params = split_graph_config(cfg.get("graph"))
    sol = ESTIMATORS[spec.estimator](spec, MethodInput(drive, table, applied, cfg, graph_cfg, odo_params, False, {}, specs=(spec,)))
    sol.method = spec.name
    return sol


# ---------------------------------------------------------------- the loop

def solve_drive(job: Job, drive: Drive, progress: bool = True, map_cache: dict | None = None,
                factor_rows: dict | None = None) -> tuple[list[Solution], dict, list | None, dict]:
    """Every method of ``job`` on ``drive`` -> (solutions, NlosApplied per correction, facades, preprocess_s).

    ``factor_rows`` (if given) receives, per graph method, its factor sources'
    row counts (:class:`fgnlos.graph.engine.SourceCounts` by source name).

    With a building map (``map.buildings``) the ``_ne``/``_nc`` methods take their NLOS
    decisions from it inside the estimator, at its own linearisation point
    (:func:`fgnlos.nlos.map_methods.solve_map_method`), not from frozen per-epoch facades;
    the map is read once (``preprocess_s.map_s``) into ``map_cache``.
    """
    from fgnlos.io.odometry import split_graph_config

    cfg = job.cfg
    graph_cfg, odo_params = split_graph_config(cfg.get("graph"))
    pre = dict(drive.preprocess_s)
    facades = None
    applied: dict = {}
    position_dependent = False
    bmap = None
    if facade_source_name(cfg) == "map" and any(s.nlos != "none" for s in job.specs):
        from fgnlos.nlos.map_methods import facade_map

        t0 = time.perf_counter()
        bmap = facade_map(cfg, {} if map_cache is None else map_cache)
        pre["map_s"] = time.perf_counter() - t0
    corrections = [s.nlos for s in job.specs if s.nlos != "none"] if bmap is None else []
    if corrections:
        nparams, mode, position_dependent = nlos_settings(cfg)
        t0 = time.perf_counter()
        facades = drive.facades(drive, progress)
        pre["perception_s"] = time.perf_counter() - t0
        log.info("facades (%s): %d epochs in %.2f s", drive.facade_source, len(facades), pre["perception_s"])
        from fgnlos.nlos import apply_nlos
        from fgnlos.nlos.correction import los_cn0_rows

        t0 = time.perf_counter()
        los_cn0 = los_cn0_rows(drive.table, nparams, facades, mode)  # one level for all the corrections
        for corr in dict.fromkeys(corrections):
            applied[corr] = apply_nlos(drive.table, facades, corr, nparams, mode=mode, los_cn0_dbhz=los_cn0)
        pre["apply_nlos_s"] = time.perf_counter() - t0
    imu_cache: dict = {}
    sols: list[Solution] = []
    bar = None
    from fgnlos.progress import on_terminal, progress_bar

    if progress and len(job.specs) >= 2 and on_terminal():  # tqdm (35 ms to import) only when a bar is shown
        bar = progress_bar(job.specs, desc="methods", leave=False, delay=2.0)
    for spec in job.specs if bar is None else bar:
        if bar is not None:
            bar.set_postfix_str(spec.name)
        a = applied.get(spec.nlos)
        m = MethodInput(drive, drive.table if a is None else a.table, a, cfg, graph_cfg, odo_params, position_dependent, imu_cache,
                        {} if factor_rows is None else factor_rows, job.specs)
        t0 = time.perf_counter()
        s0 = imu_cache.get("_s", 0.0)
        if bmap is not None and spec.nlos != "none":
            from fgnlos.nlos.map_methods import solve_map_method

            sol = solve_map_method(cfg, drive.table, drive.wls, spec.name, bmap, m.factor_rows)
            log.info("method %s: %d/%d epochs solved in %.3f s", spec.name, int(sol.solved.sum()), len(sol.solved), sol.wall_s)
            sols.append(sol)
            continue
        sol = ESTIMATORS[spec.estimator](spec, m)
        if sol is not drive.wls:
            # the method's own work: the IMU it was given is the drive's preprocessing
            sol.wall_s = time.perf_counter() - t0 - (imu_cache.get("_s", 0.0) - s0)
        sol.method = spec.name
        if a is not None:
            sol.n_nlos = a.n_nlos.astype(int)
            sol.n_corrected = a.n_corrected.astype(int)
            # nothing silently wrong: an epoch whose NLOS could not be checked says so
            missing = np.array([f is None for f in facades])
            if missing.any() or drive.facade_status:
                status = np.asarray(sol.status, dtype=object)
                for k in np.nonzero(missing & (status == ""))[0]:
                    status[k] = NO_FRAME_STATUS
                if drive.facade_status:  # the provider fell back (a map that does not reach the drive ...)
                    status[status == ""] = drive.facade_status
                sol.status = status
        log.info("method %s: %d/%d epochs solved in %.3f s", spec.name, int(sol.solved.sum()), len(sol.solved), sol.wall_s)
        sols.append(sol)
    if "_s" in imu_cache:
        pre["imu_s"] = imu_cache["_s"]
    return sols, applied, facades, pre


def evaluate(dataset: str, solutions: list[Solution], truth: Truth | None, tolerance_s: float, nlos_labels: dict | None = None) -> tuple[dict, dict]:
    errors: dict[str, ErrorSeries] = {}
    metrics: dict = {"dataset": dataset, "epochs_truth": 0, "methods": {}}
    if truth is not None and solutions:
        t = solutions[0].epoch_time_s
        from fgnlos.evaluation.truth import match_truth

        epochs_truth = int(np.sum(match_truth(t, truth, tolerance_s) >= 0))
        if epochs_truth == 0:
            raise InputError(truth.source, f"no truth record within {tolerance_s} s of any solved epoch (no time overlap)")
        metrics["epochs_truth"] = epochs_truth
        log.info("evaluation: %d solved epochs within %.3f s of a truth record", epochs_truth, tolerance_s)
        for sol in solutions:
            errors[sol.method] = errors_against_truth(sol, truth, tolerance_s)
            metrics["methods"][sol.method] = error_stats(errors[sol.method], epochs_truth, sol.wall_s)
    else:
        for sol in solutions:
            metrics["methods"][sol.method] = {"epochs_solved": int(sol.solved.sum()), "wall_s": round(sol.wall_s, 4)}
    if nlos_labels:
        metrics["nlos"] = {m: nlos_detection_stats(det, tru) for m, (det, tru) in nlos_labels.items()}
    return errors, metrics


def add_factor_rows(metrics: dict, factor_rows: dict) -> None:
    """Per graph method, its sources' row counts into ``metrics["methods"][name]["factor_rows"]`` (docs/conventions.md)."""
    if not factor_rows:
        return  # no graph method ran: a wls-only job does not import GTSAM
    from fgnlos.graph.engine import REJECT_WEIGHT

    for name, sources in factor_rows.items():
        entry = metrics["methods"].get(name)
        if entry is None or sources is None:
            continue
        entry["factor_rows"] = {"reject_weight": REJECT_WEIGHT, "sources": {src: c.as_dict() for src, c in sorted(sources.items())}}


def run_drive(job: Job, progress: bool = True) -> tuple[RunResult, Drive]:
    """Load the drive of a validated job, solve every method, evaluate."""
    from fgnlos.drives import load_drive

    cfg = job.cfg
    drive = load_drive(cfg, set(job.needs), progress)
    for w in drive.warnings:
        print(f"warning: {w}")
    map_cache: dict = {}
    factor_rows: dict = {}
    sols, applied, facades, pre = solve_drive(job, drive, progress, map_cache, factor_rows)
    nlos_labels = {}
    if drive.nlos_truth is not None:
        from fgnlos.drives.sim import correction_name

        rows = drive.table.usable
        truth_nlos = drive.nlos_truth.kind != 0
        for corr, a in applied.items():
            nlos_labels[correction_name(corr)] = (a.table.nlos.flag[rows], truth_nlos[rows])
    errors, metrics = evaluate(drive.name, sols, drive.truth, drive.truth_tolerance_s, nlos_labels)
    add_factor_rows(metrics, factor_rows)
    if drive.metrics_hook is not None:
        extra = drive.metrics_hook(drive, applied, cfg, pre)
        for name, more in extra.pop("nlos_extra", {}).items():
            metrics["nlos"][name].update(more)
        if any(s.nlos == "reflector" for s in job.specs) and nlos_settings(cfg)[2]:
            metrics["nlos_position_dependent"] = True
        metrics.update(extra)
    if "facade_map" in map_cache:
        from fgnlos.nlos.map_methods import map_subsets

        metrics["subsets"] = map_subsets(cfg, drive.table, drive.truth, sols, errors, metrics["epochs_truth"], map_cache)
    if facades is not None:  # which facade provider the NLOS methods ran on (it may have fallen back)
        metrics["facade_source"] = {"name": drive.facade_source, **drive.facade_info}
    metrics["preprocess_s"] = {k: round(v, 3) for k, v in pre.items()}
    result = RunResult(drive.name, sols, errors, metrics, drive.table, drive.truth,
                       extras={"drive": drive, "applied": applied, "facades": facades, **map_cache})
    return result, drive


__all__ = ["Job", "RunResult", "validate_config", "solve_drive", "run_drive", "evaluate", "solve_method", "ESTIMATORS", "NO_FRAME_STATUS"]
