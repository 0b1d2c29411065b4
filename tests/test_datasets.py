"""The shared real data is the version the tests' numbers were measured on."""

import hashlib
from pathlib import Path

import yaml

from .conftest import require_shared

MANIFEST = Path(__file__).resolve().parent.parent / "datasets" / "manifest.yaml"


def test_shared_data_matches_manifest():
    manifest = yaml.safe_load(MANIFEST.read_text())
    for folder, entry in manifest.items():
        base = require_shared(folder)
        for name, meta in entry["files"].items():
            p = base / name
            assert p.exists(), f"{p} missing"
            data = p.read_bytes()
            assert len(data) == meta["bytes"], f"{p}: {len(data)} bytes, manifest says {meta['bytes']}"
            assert hashlib.sha256(data).hexdigest() == meta["sha256"], f"{p}: contents differ from datasets/manifest.yaml"
