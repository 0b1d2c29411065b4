"""``fgnlos demo``: the built-in simulated canyon drives with every method."""

from __future__ import annotations

from pathlib import Path


def run_demo(out: Path, quick: bool = False) -> int:
    try:
        from fgnlos.sim.demo import run_demo as _run
    except ImportError:
        print("fgnlos demo: the simulated drive is not built yet (see the simulation issue); "
              "run a real drive with: fgnlos run configs/urbannav_tst_20190428.yaml")
        return 0
    return _run(Path(out), quick=quick)
