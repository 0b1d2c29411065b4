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
_STAGE_COMMANDS = {"lidar": "fgnlos.lidar_command", "sweep": "fgnlos.sweep", "batch": "fgnlos.batch",
                   "bag2drive": "fgnlos.io.bag_drive", "record": "fgnlos.sim.record", "info": "fgnlos.info"}

# import name -> PyPI distribution, where they differ
_PIP_NAMES = {"open3d": "open3d-cpu", "yaml": "pyyaml"}


class CommandUnavailable(FgnlosError):
    """A subcommand that cannot import a package it needs; the message names it and how to install it."""

    def __init__(self, command: str, err: ImportError):
        self.command = command
        self.package = _top_package(err)
        super().__init__(_unavailable_line(command, self.package, err))


def _top_package(err: ImportError) -> str | None:
    return (err.name or "").split(".")[0] or None


def _pinned_requirement(dist: str) -> str:
    """``dist==version`` as pinned in fgnlos' own metadata, else ``dist``."""
    import importlib.metadata
    import re

    try:
        reqs = importlib.metadata.requires("fgnlos") or []
    except importlib.metadata.PackageNotFoundError:  # a checkout on PYTHONPATH, not pip-installed
        reqs = []
    for r in reqs:
        spec = r.split(";")[0].strip()
        if re.split(r"[=<>!~\[ ]", spec, maxsplit=1)[0].lower() == dist.lower():
            return spec
    return dist


def _unavailable_line(command: str, package: str | None, err: ImportError) -> str:
    """One line: the package ``command`` could not import, and the install command that fixes it."""
    import re

    text = (str(err).splitlines() or [type(err).__name__])[0]
    where = f"'fgnlos {command}' needs"
    lib = re.search(r"\b(lib[\w.+-]*?\.so(?:\.\d+)*)", text)
    if lib is not None:
        # an installed package whose compiled part needs a system library (open3d: libusb-1.0.so.0);
        # Debian names the package after the soname: libusb-1.0.so.0 -> libusb-1.0-0
        soname = lib.group(1)
        stem, _, ver = soname.partition(".so")
        deb = stem.lower() + ("-" if stem[-1:].isdigit() else "") + ver.lstrip(".").split(".")[0]
        return (f"{where} {package or 'a package'}, which needs the system library {soname}: it is missing "
                f"(Debian/Ubuntu: apt-get install {deb})")
    req = _pinned_requirement(_PIP_NAMES.get(package, package))
    if isinstance(err, ModuleNotFoundError):
        return f"{where} the Python package {package}, which is not installed (pip install '{req}')"
    return f"{where} {package}, which does not import ({text}); reinstall it: pip install --force-reinstall '{req}'"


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
        except ImportError as err:
            if _top_package(err) in (None, "fgnlos"):
                raise  # a bug in fgnlos itself: keep the traceback
            raise CommandUnavailable(name, err) from None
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
    try:
        parser = build_parser(command if command in ("run", "demo", *_STAGE_COMMANDS) else None)
    except CommandUnavailable as err:
        print(f"fgnlos: error: {err}", file=sys.stderr)
        return 2
    args = parser.parse_args(argv)
    setup_logging(args.verbose)
    try:
        if getattr(args, "func", None) is None and hasattr(args, "run"):
            return int(args.run(args) or 0)
        return int(args.func(args) or 0)
    except FgnlosError as err:
        print(f"fgnlos: error: {err}", file=sys.stderr)
        return 2
    except ImportError as err:  # a package imported lazily by the command (open3d, rosbags, dask ...)
        if _top_package(err) in (None, "fgnlos"):
            raise
        print(f"fgnlos: error: {CommandUnavailable(args.command, err)}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("fgnlos: interrupted; files already written are complete (metrics.json is written last)", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
