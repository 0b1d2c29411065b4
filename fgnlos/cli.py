"""Command line: ``fgnlos run | demo | lidar | sweep | batch | bag2drive | record``.

Errors a user can cause print one line ``fgnlos: error: ...`` naming the
file/line/key and exit 2; they never show a traceback. Ctrl-C exits 130 and
says what was written (outputs are written atomically, metrics.json last).
"""

from __future__ import annotations

import argparse
import logging
import sys
from pathlib import Path

from fgnlos.errors import FgnlosError


def _cmd_run(args) -> int:
    from fgnlos.config import load_config
    from fgnlos.pipeline import format_table, run_config

    cfg = load_config(args.config, args.set)
    out = Path(args.out) if args.out else Path("runs") / (Path(args.config).stem)
    written: list = []
    try:
        result = run_config(cfg, out, progress=not args.quiet, written=written)
    except KeyboardInterrupt:
        names = ", ".join(p.name for p in written) or "no file"
        print(f"fgnlos: interrupted; {out}/ holds {names}; metrics.json was not written, so the run is incomplete",
              file=sys.stderr)
        return 130
    print(format_table(result.metrics))
    print(f"outputs in {out}/ (solution.csv, metrics.json, figures)")
    return 0


def _cmd_demo(args) -> int:
    from fgnlos.demo import run_demo

    return run_demo(Path(args.out), quick=args.quick)


# Subcommands living in their stage packages; imported only when used, so that
# `fgnlos run` does not pay for open3d or the simulator at start-up.
_STAGE_COMMANDS = {"lidar": "fgnlos.lidar.command", "sweep": "fgnlos.sweep", "batch": "fgnlos.batch",
                   "bag2drive": "fgnlos.io.bag_drive", "record": "fgnlos.sim.record"}


def build_parser(command: str | None = None) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="fgnlos", description="GNSS positioning in urban canyons with LiDAR-aided NLOS correction in a GTSAM factor graph.")
    p.add_argument("-v", "--verbose", action="count", default=0, help="more logging (-v info, -vv debug)")
    sub = p.add_subparsers(dest="command", required=True)

    r = sub.add_parser("run", help="run one configured job")
    r.add_argument("config", help="YAML config, e.g. configs/urbannav_tst_20190428.yaml")
    r.add_argument("--out", help="output folder (default runs/<config name>)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key (dotted), lists comma-separated")
    r.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    r.set_defaults(func=_cmd_run)

    d = sub.add_parser("demo", help="run the built-in simulated drives with every method")
    d.add_argument("--out", default="runs/demo", help="output folder (default runs/demo)")
    d.add_argument("--quick", action="store_true", help="shorter drives (for tests)")
    d.set_defaults(func=_cmd_demo)

    import importlib

    for name, module in _STAGE_COMMANDS.items():
        if command is not None and command != name:
            sub.add_parser(name, help=f"(see 'fgnlos {name} --help')", add_help=False)
            continue
        try:
            mod = importlib.import_module(module)
        except ImportError:
            continue
        sp = mod.add_parser(sub)
        if sp is not None and getattr(mod, "run", None) is not None and sp.get_default("func") is None:
            sp.set_defaults(func=mod.run)
    return p


def setup_logging(verbose: int) -> None:
    """Default quiet (warnings), ``-v`` INFO, ``-vv`` DEBUG of fgnlos' own loggers.

    The level is set on the ``fgnlos`` logger, not on the root, so that
    ``-vv`` does not turn on the DEBUG chatter of matplotlib and friends, and
    so that it also applies when a handler already exists (pytest, notebooks).
    """
    level = [logging.WARNING, logging.INFO, logging.DEBUG][min(int(verbose), 2)]
    logging.basicConfig(level=logging.WARNING, format="%(levelname)s %(name)s: %(message)s")
    logging.getLogger("fgnlos").setLevel(level)


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    command = next((a for a in argv if not a.startswith("-")), None)
    parser = build_parser(command if command in ("run", "demo", *_STAGE_COMMANDS) else None)
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    try:
        if getattr(args, "func", None) is None and hasattr(args, "run"):
            return int(args.run(args) or 0)
        return int(args.func(args) or 0)
    except FgnlosError as err:
        print(f"fgnlos: error: {err}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fgnlos: interrupted; files already written are complete (metrics.json is written last)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
