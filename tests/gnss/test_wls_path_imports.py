"""The whole-file ``wls`` job imports nothing it does not use (GTSAM 0.3 s, Open3D 1.3 s,
matplotlib, scipy, the bag and compression libraries), and writes no figure."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
# tqdm (35 ms) only for a shown progress bar; xml.sax.saxutils would pull in urllib.request, http and email (50 ms)
UNUSED = ("gtsam", "open3d", "matplotlib", "scipy", "rosbags", "hatanaka", "ncompress", "shapely", "lzf", "tqdm", "xml")


def test_wls_run_imports_only_what_it_needs(tst_dir, tmp_path):
    code = (
        "import sys, json; from fgnlos.cli import main\n"
        f"rc = main(['run', {str(ROOT / 'configs' / 'urbannav_tst_20190428.yaml')!r}, '-q', '--out', {str(tmp_path / 'o')!r},"
        f" '--set', 'data.obs={tst_dir / 'COM3_190428_124409.obs'}', '--set', 'data.nav={tst_dir / 'hksc1180.19n'},{tst_dir / 'hksc1180.19b'}',"
        f" '--set', 'data.truth={tst_dir / 'groundTruth_TST.csv'}', '--set', 'output.figures=false', '--set', 'methods=wls'])\n"
        "print(json.dumps({'rc': rc, 'mods': sorted({m.split('.')[0] for m in sys.modules})}))\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=dict(os.environ, PYTHONPATH=str(ROOT)), check=True)
    res = json.loads(out.stdout.strip().splitlines()[-1])
    assert res["rc"] == 0
    assert [m for m in UNUSED if m in res["mods"]] == []
    assert not list((tmp_path / "o").glob("*.png"))
