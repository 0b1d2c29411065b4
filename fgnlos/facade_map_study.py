"""Evaluate the perception-input switches (``lidar.prior``, ``lidar.map_s``) over simulated drives.

    python -m fgnlos.facade_map_study [--seeds 1-5] [--presets canyon1,canyon2] [--map-s 20] [--jobs 2]

Each drive runs ``run_sim_config`` once per variant (prior wls/window x map off/on);
the per-frame perception is computed once per (drive, prior) and reused for the map
variants (``fgnlos.drives.sim.FRAME_CACHE``), so the map's numbers differ from the
baseline's only by the map. Prints one row per drive and variant and the means over
drives; ``--out FILE`` writes them as JSON.
"""

from __future__ import annotations

import argparse
import json
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import numpy as np

METHODS = ("wls", "wls_nc", "wls_nc_reflector", "fgo_window_huber", "fgo_window_nc_huber",
           "fgo_window_nc_reflector_huber")
CONFIGS = Path(__file__).resolve().parents[2] / "configs"


def _drive(job) -> list[dict]:
    import fgnlos.drives.sim as ps
    from fgnlos.pipeline import run_config
    from fgnlos.config import load_config

    preset, seed, variants = job
    ps.FRAME_CACHE = {}
    rows = []
    for prior, map_s in variants:
        cfg = load_config(CONFIGS / f"sim_{preset}.yaml",
                          [f"sim.seed={seed}", f"lidar.prior={prior}", f"lidar.map_s={map_s}"])
        cfg["methods"] = list(METHODS)
        m = run_config(cfg, None, progress=False).metrics
        nl = m["nlos"]["wls_nc"]
        row = {"preset": preset, "seed": seed, "prior": prior, "map_s": map_s,
               "precision": nl["precision"], "recall": nl["recall"], "recall_reflected": nl["recall_reflected"],
               "perception_s": m["sim"]["perception_s"]}
        row.update({f"{k}_h_mean_m": m["methods"][k]["h_mean_m"] for k in METHODS})
        rows.append(row)
    return rows


def _seeds(text: str) -> list[int]:
    if "-" in text:
        a, b = text.split("-")
        return list(range(int(a), int(b) + 1))
    return [int(s) for s in text.split(",")]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(prog="python -m fgnlos.facade_map_study", description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1-5")
    ap.add_argument("--presets", default="canyon1,canyon2")
    ap.add_argument("--map-s", type=float, default=20.0)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--out", default=None)
    a = ap.parse_args(argv)
    variants = [("wls", 0.0), ("wls", a.map_s), ("window", 0.0), ("window", a.map_s)]
    jobs = [(p, s, variants) for p in a.presets.split(",") for s in _seeds(a.seeds)]
    with ProcessPoolExecutor(max_workers=a.jobs) as ex:
        rows = [r for rs in ex.map(_drive, jobs) for r in rs]
    cols = ["precision", "recall", "recall_reflected"] + [f"{k}_h_mean_m" for k in METHODS]
    short = ["prec", "rec", "rec_refl", "wls", "wls_nc", "wls_ncr", "fgo_hub", "fgo_nc", "fgo_ncr"]
    head = f"{'drive':<14}{'prior':<8}{'map_s':>6}" + "".join(f"{s:>9}" for s in short)
    print(head)
    for r in rows:
        print(f"{r['preset'] + '-' + str(r['seed']):<14}{r['prior']:<8}{r['map_s']:>6.0f}"
              + "".join(f"{r[c]:>9.3f}" if c in ("precision", "recall", "recall_reflected") else f"{r[c]:>9.2f}"
                        for c in cols))
    print("mean over drives")
    print(head)
    means = []
    for prior, map_s in variants:
        sel = [r for r in rows if r["prior"] == prior and r["map_s"] == map_s]
        mean = {c: float(np.mean([r[c] for r in sel])) for c in cols}
        means.append({"prior": prior, "map_s": map_s, "n_drives": len(sel), **mean})
        print(f"{'all':<14}{prior:<8}{map_s:>6.0f}"
              + "".join(f"{mean[c]:>9.3f}" if c in ("precision", "recall", "recall_reflected") else f"{mean[c]:>9.2f}"
                        for c in cols))
    if a.out:
        Path(a.out).write_text(json.dumps({"rows": rows, "means": means}, indent=1))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
