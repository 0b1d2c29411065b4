"""Every module imports, and the packages of fgnlos form no import cycle (AST walk, package-level edges).

A node is a top-level package or module of fgnlos (``gnss``, ``nlos``,
``run``, ...). Imports at module level must form an acyclic graph; imports
inside functions (deferred so that e.g. GTSAM loads only when used) must
too, except for the few edges listed in LAZY_EXCEPTIONS, each with the file
that makes it and why it is tolerated until it moves.
"""

from __future__ import annotations

import ast
import importlib
from collections import defaultdict
from pathlib import Path

import pytest

PKG = Path(__file__).resolve().parents[1] / "fgnlos"

# (file relative to fgnlos/, target node): deferred imports allowed to close a cycle (none)
LAZY_EXCEPTIONS: dict = {}


def _modules():
    for f in sorted(PKG.rglob("*.py")):
        rel = f.relative_to(PKG.parent).with_suffix("")
        parts = list(rel.parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        yield f, ".".join(parts)


def _node(mod: str) -> str:
    parts = mod.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def _edges():
    """{(kind, src node, dst node): [file, ...]} with kind 'top' (module level) or 'lazy' (inside a def)."""
    out = defaultdict(list)
    for f, mod in _modules():
        pkg = mod if f.name == "__init__.py" else mod.rsplit(".", 1)[0]
        tree = ast.parse(f.read_text())
        top = {id(n) for n in tree.body} | {id(n) for s in tree.body if isinstance(s, (ast.If, ast.Try)) for n in ast.walk(s)}
        for n in ast.walk(tree):
            if isinstance(n, ast.Import):
                targets = [a.name for a in n.names]
            elif isinstance(n, ast.ImportFrom):
                if n.level:
                    base = pkg.split(".")[: len(pkg.split(".")) - (n.level - 1)]
                    targets = [".".join(base + ([n.module] if n.module else []))]
                else:
                    targets = [n.module or ""]
            else:
                continue
            for t in targets:
                if t.startswith("fgnlos.") and _node(t) != _node(mod):
                    out[("top" if id(n) in top else "lazy", _node(mod), _node(t))].append(str(f.relative_to(PKG)))
    return out


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a node path, or None (depth-first search)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(u):
        state[u] = 1
        stack.append(u)
        for v in sorted(graph.get(u, ())):
            if state.get(v) == 1:
                return stack[stack.index(v):] + [v]
            if v not in state:
                c = visit(v)
                if c:
                    return c
        state[u] = 2
        stack.pop()
        return None

    for u in sorted(graph):
        if u not in state:
            c = visit(u)
            if c:
                return c
    return None


def test_module_level_imports_form_no_cycle():
    g = defaultdict(set)
    for (kind, a, b) in _edges():
        if kind == "top":
            g[a].add(b)
    assert _cycle(g) is None, f"import cycle at module level: {' -> '.join(_cycle(g))}"


def test_deferred_imports_form_no_cycle_beyond_the_listed_ones():
    edges = _edges()
    g = defaultdict(set)
    used = set()
    for (kind, a, b), files in edges.items():
        tolerated = [f for f in files if (f, b) in LAZY_EXCEPTIONS]
        used.update((f, b) for f in tolerated)
        if kind == "top" or len(tolerated) < len(files):
            g[a].add(b)
    c = _cycle(g)
    assert c is None, f"import cycle between packages: {' -> '.join(c)} (files: " + "; ".join(
        f"{a}->{b}: {', '.join(sorted(set(edges.get(('top', a, b), []) + edges.get(('lazy', a, b), []))))}" for a, b in zip(c, c[1:])) + ")"
    assert used == set(LAZY_EXCEPTIONS), f"stale LAZY_EXCEPTIONS entries: {sorted(set(LAZY_EXCEPTIONS) - used)}"


def test_the_pipelines_are_imported_by_nothing_below_them():
    edges = _edges()
    above = {"pipeline", "run", "batch", "demo", "cli", "sweep", "map_study", "facade_map_study", "false_positive_study", "budget_study", "lidar_command"}
    bad = sorted((a, b, files[0]) for (kind, a, b), files in edges.items() if b in above and a not in above
                 and not all((f, b) in LAZY_EXCEPTIONS for f in files))
    assert not bad, f"a stage imports the orchestration layer: {bad}"
    # the grammar is the ground floor of the method layer: the config layer and every stage may use it
    assert {b for (_, a, b) in edges if a == "methods"} == {"errors"}


@pytest.mark.parametrize("mod", [m for _, m in _modules() if not m.endswith("__main__")])
def test_every_module_imports(mod):
    importlib.import_module(mod)


# The layers of the estimator core, bottom up (docs/extending.md, "The estimator core"):
# error models < factors < estimators (graph, ins) < pipelines.
GROUND = {"errors", "frames", "parsing", "units"}
FACTOR_LAYER = {"factors", "error_models"}
ESTIMATORS = {"graph", "ins"}
PIPELINES = {"pipeline", "run", "batch", "demo", "cli", "sweep", "map_study", "facade_map_study", "false_positive_study", "budget_study", "lidar_command"}
# measurement and model factors are built in fgnlos.factors only (not by an estimator loop)
FACTOR_CLASSES = ("PseudorangeFactor", "PseudorangeFactorArm", "DopplerFactor", "CombinedImuFactor", "ImuFactor",
                  "PriorFactorPose3", "PriorFactorVector", "PriorFactorConstantBias", "BetweenFactorPose3",
                  "BetweenFactorPoint3", "BetweenFactorDouble", "CustomFactor")


def _layer_violations(edges: dict, layer: set, allowed: set) -> list:
    """(src, dst, first file) of every import (module level or deferred) from ``layer`` to a node outside ``allowed``."""
    return sorted((a, b, files[0]) for (_, a, b), files in edges.items() if a in layer and b not in allowed)


def test_factors_and_error_models_import_nothing_above_them():
    edges = _edges()
    # error models: numpy only (and the project's errors)
    assert _layer_violations(edges, {"error_models"}, GROUND) == []
    # factors: the measurements (gnss), the error models, the ground floor; no estimator, NLOS stage or pipeline
    assert _layer_violations(edges, {"factors"}, GROUND | FACTOR_LAYER | {"gnss"}) == []


def test_estimators_build_on_the_factors_and_pipelines_on_the_estimators():
    edges = {(a, b) for (_, a, b) in _edges()}
    for est in ESTIMATORS:
        assert (est, "factors") in edges, f"{est} does not use fgnlos.factors"
        assert not {b for a, b in edges if a == est} & PIPELINES
    assert ("run", "graph") in edges and ("run", "ins") in edges
    assert not {b for a, b in edges if a in FACTOR_LAYER} & (ESTIMATORS | PIPELINES)


def test_no_estimator_module_builds_a_measurement_factor_itself():
    bad = []
    for pkg in ESTIMATORS:
        for f in sorted((PKG / pkg).rglob("*.py")):
            for n in ast.walk(ast.parse(f.read_text())):
                if isinstance(n, ast.Call) and isinstance(n.func, ast.Attribute) and n.func.attr in FACTOR_CLASSES:
                    bad.append(f"{f.relative_to(PKG)}:{n.lineno} {n.func.attr}")
    assert not bad, f"factors built outside fgnlos.factors: {bad}"
