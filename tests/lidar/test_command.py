"""``fgnlos lidar``: outputs and one-line errors."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fgnlos.errors import ConfigError, InputError
from fgnlos import lidar_command as command


def _run(argv):
    import argparse

    ap = argparse.ArgumentParser()
    command.add_parser(ap.add_subparsers(dest="cmd"))
    args = ap.parse_args(argv)
    return args.func(args)


def test_command_writes_surfaces_and_figures(tmp_path, canyon, capsys):
    f = tmp_path / "scan.npy"
    np.save(f, canyon)
    out = tmp_path / "out"
    assert _run(["lidar", str(f), "--yaw-deg", "0", "--out", str(out), "--set", "len_thres_m=7"]) == 0
    doc = json.loads((out / "surfaces.json").read_text())
    assert doc["params"]["len_thres_m"] == 7.0
    assert len(doc["surfaces"]) == 2
    east = max(doc["surfaces"], key=lambda s: s["normal_distance_m"])
    assert east["normal_distance_m"] == pytest.approx(10.0, abs=0.2)
    # E (x=+25, y=-10 in the sensor frame) seen from a north-heading vehicle.
    assert east["e_az_deg"] == pytest.approx(np.degrees(np.arctan2(10, 25)), abs=0.5)
    assert east["e_lidar_m"][0] == pytest.approx(25.0, abs=0.3)
    for k in ("length_m", "height_m", "alpha_m", "f_az_deg", "e_el_deg", "f_el_deg", "truncated"):
        assert k in east
    assert (out / "top_view.png").stat().st_size > 10_000 and (out / "skyplot.png").stat().st_size > 10_000
    printed = capsys.readouterr().out
    for stage in ("clean", "ground", "voxel", "cluster", "surfaces", "heights", "transform", "total"):
        assert stage in printed


def test_command_errors(tmp_path):
    with pytest.raises(InputError, match="no such file"):
        _run(["lidar", str(tmp_path / "none.pcd")])
    f = tmp_path / "scan.npy"
    np.save(f, np.zeros((10, 3)))
    with pytest.raises(ConfigError, match="lidar.no_such"):
        _run(["lidar", str(f), "--set", "no_such=1"])
    with pytest.raises(ConfigError, match="--receiver-llh"):
        _run(["lidar", str(f), "--heights", str(f)])
    with pytest.raises(ConfigError, match="--lever-arm"):
        _run(["lidar", str(f), "--lever-arm", "1,2", "--out", str(tmp_path / "o")])
    (tmp_path / "x.txt").write_text("hello")
    with pytest.raises(InputError, match="unknown frame type"):
        _run(["lidar", str(tmp_path / "x.txt")])
