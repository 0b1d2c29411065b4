"""Malformed PCD files (lying headers, empty and huge clouds) and YAML configs
with wrong types: one-line errors naming file/line/key, or well-defined data."""

from __future__ import annotations

import numpy as np
import pytest

from fgnlos.cli import main
from fgnlos.config import load_config
from fgnlos.errors import ConfigError, InputError
from fgnlos.lidar.pcd import read_pcd, write_pcd

from .helpers import check_cloud, outcome

PTS = np.array([[1.0, 2.0, 3.0], [-4.5, 0.25, 7.0], [10.0, -20.0, 0.5]])


def pcd(tmp_path, data="binary", edit=None, name="c.pcd", pts=PTS):
    p = tmp_path / name
    write_pcd(p, pts, intensity=np.arange(len(pts), dtype=float), data=data)
    if edit:
        raw = p.read_bytes()
        head, body = raw.split(b"DATA " + data.encode() + b"\n", 1)
        p.write_bytes(edit(head.decode(), body))
    return p


def rep(old, new):
    return lambda h, b: (h.replace(old, new) + "DATA binary\n").encode() + b


@pytest.mark.parametrize("data", ["ascii", "binary", "binary_compressed"])
def test_valid_round_trip_and_empty(tmp_path, data):
    pc = read_pcd(pcd(tmp_path, data))
    np.testing.assert_allclose(pc.xyz_m, PTS, rtol=1e-6)
    np.testing.assert_allclose(pc.intensity, [0, 1, 2])
    empty = read_pcd(pcd(tmp_path, data, pts=np.zeros((0, 3)), name="e.pcd"))
    check_cloud(empty)
    assert empty.n == 0 and empty.xyz_m.shape == (0, 3)


@pytest.mark.parametrize("edit, needle", [
    (rep("POINTS 3", "POINTS 4"), "WIDTH\\*HEIGHT = 3 but POINTS = 4"),
    (rep("WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3", "WIDTH 5\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 5"), "header says POINTS 5"),
    (rep("WIDTH 3\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 3",
         "WIDTH 1000000000000\nHEIGHT 1\nVIEWPOINT 0 0 0 1 0 0 0\nPOINTS 1000000000000"), "header says POINTS 1000000000000"),  # huge cloud
    (rep("POINTS 3", "POINTS -3"), "negative|WIDTH"),
    (rep("POINTS 3", "POINTS three"), "must be integers"),
    (rep("SIZE 4 4 4 4", "SIZE 4 4 4"), "SIZE has 3 entries for 4 FIELDS"),
    (rep("TYPE F F F F", "TYPE F F F Q"), "unknown type Q4"),
    (rep("SIZE 4 4 4 4", "SIZE 4 4 4 3"), "unknown type F3"),
    (rep("COUNT 1 1 1 1", "COUNT 1 1 1 x"), "COUNT x"),
    (rep("FIELDS x y z intensity", "FIELDS x y q intensity"), "no 'z' field"),
    (rep("FIELDS x y z intensity", "FIELDS x y x intensity"), "bad FIELDS"),
    (rep("VIEWPOINT 0 0 0 1 0 0 0", "VIEWPOINT 0 0 0 0 0 0 0"), "VIEWPOINT"),
    (rep("VIEWPOINT 0 0 0 1 0 0 0", "VIEWPOINT 0 0 0 1 nan 0 0"), "VIEWPOINT"),
    (rep("VERSION 0.7", "COLOR red"), "unknown PCD header key 'COLOR'"),
    (lambda h, b: (h + "DATA zip\n").encode() + b, "unknown DATA kind 'zip'"),
    (lambda h, b: h.encode(), "no DATA line"),
    (lambda h, b: b"", "no DATA line"),
    (lambda h, b: (h.replace("FIELDS x y z intensity\n", "") + "DATA binary\n").encode() + b, "lacks FIELDS"),
])
def test_lying_binary_headers(tmp_path, edit, needle):
    p = pcd(tmp_path, "binary", edit)
    with pytest.raises(InputError, match=needle) as ei:
        read_pcd(p)
    assert str(p) in str(ei.value) and "\n" not in str(ei.value)


def test_lying_ascii_and_compressed(tmp_path):
    asc = pcd(tmp_path, "ascii", lambda h, b: (h.replace("WIDTH 3", "WIDTH 2").replace("POINTS 3", "POINTS 2") + "DATA ascii\n").encode() + b)
    with pytest.raises(InputError, match="header says POINTS 2 of 4 values, the data holds 3 rows"):
        read_pcd(asc)
    asc = pcd(tmp_path, "ascii", lambda h, b: (h + "DATA ascii\n").encode() + b.replace(b"7 ", b"7x ", 1))
    assert isinstance(outcome(read_pcd, asc), InputError)
    asc = pcd(tmp_path, "ascii", lambda h, b: (h + "DATA ascii\n").encode() + b"1 2 3\n")
    assert "rows of 3 values" in str(outcome(read_pcd, asc))

    def huge(h, b):  # a compressed cloud claiming 10^9 points: rejected before any allocation
        import struct
        return (h.replace("WIDTH 3", "WIDTH 1000000000").replace("POINTS 3", "POINTS 1000000000") + "DATA binary_compressed\n").encode() + \
            struct.pack("<II", 10, 16_000_000_000 % 2**32) + b[8:18]

    with pytest.raises(InputError, match="binary_compressed sizes"):
        read_pcd(pcd(tmp_path, "binary_compressed", huge))

    def lie_usize(h, b):  # sizes consistent with POINTS but the LZF stream is too short
        import struct
        csize, usize = struct.unpack("<II", b[:8])
        return (h + "DATA binary_compressed\n").encode() + struct.pack("<II", csize - 5, usize) + b[8:-5]

    assert "corrupt LZF data" in str(outcome(read_pcd, pcd(tmp_path, "binary_compressed", lie_usize)))


# ---------------------------------------------------------------- YAML with wrong types

YAML_CASES = {
    "methods: 5\n": "'methods': expected a list of names, got the item 5",
    "methods: [wls, 7]\n": "'methods': expected a list of names, got the item 7",
    "data:\n  nav: 5\n": "'data.nav': expected a list of names",
    "data:\n  obs: 5\n": "'data.obs': expected a file path, got 5",
    "data:\n  obs: [a, b]\n": "'data.obs': expected a file path",
    "data:\n  tow_start: abc\n": "'data.tow_start': expected a number, got 'abc'",
    "data:\n  tow_end: true\n": "'data.tow_end': expected a number, got True",
    "data:\n  truth: 12\n": "'data.truth': expected a file path",
    "data:\n  truth_tolerance_s: -1\n": "'data.truth_tolerance_s': -1.0 is not a finite number",
    "data:\n  truth_tolerance_s: x\n": "'data.truth_tolerance_s': expected a number",
    "data:\n  obz: x.obs\n": "'data.obz': no such config key",
    "gnss:\n  systems: 5\n": "'gnss.systems': expected a list of names",
    "gnss:\n  systems: [G, X]\n": "'gnss.systems': unknown system letter 'X'",
    "gnss:\n  systems: {G: 1}\n": "'gnss.systems': expected a list, got a mapping",
    "gnss:\n  elev_mask_deg: high\n": "'gnss.elev_mask_deg': expected a number",
    "gnss:\n  elev_mask_deg: .nan\n": "'gnss.elev_mask_deg': nan is not a finite number",
    "gnss:\n  elev_mask_deg: 1e400\n": "'gnss.elev_mask_deg': expected a number",
    "gnss:\n  max_gdop: .inf\n": "'gnss.max_gdop': inf is not a finite number",
    "gnss:\n  tropo: 3\n": "'gnss.tropo': expected a string",
    "gnss:\n  weights: [1, 2]\n": "'gnss.weights': expected a mapping",
    "output:\n  figures: yes please\n": "'output.figures': expected true/false",
    "kind: 3\n": "'kind': expected a string",
    "dataset: [a]\n": "'dataset': expected a string",
    "graph: [1]\n": "'graph': expected a mapping",
}


@pytest.mark.parametrize("text", list(YAML_CASES))
def test_yaml_wrong_types(tmp_path, capsys, text):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    with pytest.raises(ConfigError) as ei:
        load_config(cfg)
    assert YAML_CASES[text] in str(ei.value) and str(cfg) in str(ei.value)
    out = tmp_path / "out"
    code = main(["run", str(cfg), "-q", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 2 and err.count("\n") == 1 and err.startswith("fgnlos: error: ") and "Traceback" not in err
    assert not out.exists()


@pytest.mark.parametrize("text, needle, line", [
    ("- a\n- b\n", "a config must be a YAML mapping", None),
    ("42\n", "a config must be a YAML mapping", None),
    ("gnss: [\n", "invalid YAML", 2),
    ("gnss:\n\tsystems: G\n", "invalid YAML", 2),
    ("!!python/object:os.system x\n", "invalid YAML", 1),
])
def test_yaml_not_a_mapping(tmp_path, text, needle, line):
    cfg = tmp_path / "c.yaml"
    cfg.write_text(text)
    with pytest.raises(InputError, match=needle) as ei:
        load_config(cfg)
    assert ei.value.line == line


@pytest.mark.parametrize("item, needle", [
    ("gnss.systems=G,Q", "unknown system letter 'Q'"),
    ("data.tow_start=soon", "expected a number"),
    ("gnss.elev_mask_deg=[1,2]", "expected a number"),
    ("nosuch.key=1", "no such config key"),
    ("novalue", "--set expects dotted.key=value"),
])
def test_set_overrides_wrong_types(item, needle):
    with pytest.raises(ConfigError, match=needle):
        load_config(None, [item])
