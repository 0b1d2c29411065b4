"""A subcommand whose package does not import says which package and how to install it."""

from __future__ import annotations

import importlib

import pytest

from fgnlos import cli


def _fail_import_of(monkeypatch, module: str, err: ImportError):
    real = importlib.import_module

    def fake(name, *a, **k):
        if name == module:
            raise err
        return real(name, *a, **k)

    monkeypatch.setattr(importlib, "import_module", fake)


def _run(argv, capsys):
    rc = cli.main(argv)
    return rc, capsys.readouterr().err


def test_missing_system_library_names_package_library_and_apt_package(monkeypatch, capsys):
    # what open3d raises when Debian's libusb-1.0-0 is not installed
    err = ImportError("libusb-1.0.so.0: cannot open shared object file: No such file or directory", name="open3d.pybind")
    _fail_import_of(monkeypatch, cli._STAGE_COMMANDS["lidar"], err)
    rc, text = _run(["lidar", "frame.pcd"], capsys)
    assert rc == 2 and text.count("\n") == 1, text
    assert text.startswith("fgnlos: error: 'fgnlos lidar' needs open3d")
    assert "libusb-1.0.so.0" in text and "apt-get install libusb-1.0-0" in text
    assert "invalid choice" not in text and "Traceback" not in text


def test_missing_python_package_names_the_pinned_requirement(monkeypatch, capsys):
    _fail_import_of(monkeypatch, cli._STAGE_COMMANDS["bag2drive"], ModuleNotFoundError("No module named 'rosbags'", name="rosbags"))
    rc, text = _run(["bag2drive", "x.bag"], capsys)
    assert rc == 2 and text.count("\n") == 1, text
    assert "'fgnlos bag2drive' needs the Python package rosbags, which is not installed" in text
    assert "pip install 'rosbags" in text
    # the import name differs from the PyPI name: the hint installs the right distribution
    _fail_import_of(monkeypatch, cli._STAGE_COMMANDS["sweep"], ModuleNotFoundError("No module named 'open3d'", name="open3d"))
    rc, text = _run(["sweep", "configs/sim_canyon1.yaml"], capsys)
    assert rc == 2 and "pip install 'open3d-cpu" in text


def test_other_commands_still_work_when_one_does_not_import(monkeypatch, capsys):
    _fail_import_of(monkeypatch, cli._STAGE_COMMANDS["lidar"], ModuleNotFoundError("No module named 'open3d'", name="open3d"))
    with pytest.raises(SystemExit) as ex:
        cli.main(["demo", "--help"])
    assert ex.value.code == 0 and "--quick" in capsys.readouterr().out


def test_package_imported_while_the_command_runs(monkeypatch, capsys):
    from fgnlos import lidar_command as command

    def run(args):
        raise ModuleNotFoundError("No module named 'open3d'", name="open3d")

    monkeypatch.setattr(command, "run", run)
    parser_of = command.add_parser

    def add_parser(sub):  # the subcommand's own func is replaced by the failing run
        sp = parser_of(sub)
        sp.set_defaults(func=run)
        return sp

    monkeypatch.setattr(command, "add_parser", add_parser)
    rc, text = _run(["lidar", "frame.pcd"], capsys)
    assert rc == 2 and text.count("\n") == 1 and "'fgnlos lidar' needs the Python package open3d" in text


def test_an_import_error_inside_fgnlos_is_a_bug_and_keeps_its_traceback(monkeypatch):
    err = ImportError("cannot import name 'nothing' from 'fgnlos.lidar.perception'", name="fgnlos.lidar.perception")
    _fail_import_of(monkeypatch, cli._STAGE_COMMANDS["lidar"], err)
    with pytest.raises(ImportError, match="nothing"):
        cli.main(["lidar", "frame.pcd"])
