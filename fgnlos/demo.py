"""``fgnlos demo``: both simulated canyons with every method, in the paper's table layout.

The two drives run in parallel worker processes (one per core) into
``OUT/canyon1/`` and ``OUT/canyon2/``, each with the standard outputs
(solution.csv, metrics.json, figures, the simulation parameters and seed).
"""

from __future__ import annotations

import sys
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"

# Paper Tables 2 and 3: horizontal mean error / std [m] and availability
PAPER = {
    "canyon1": {"wls": (30.29, 19.86, 1.0), "wls_ne": (35.25, 57.49, 0.925), "wls_nc": (22.86, 13.17, 1.0)},
    "canyon2": {"wls": (42.15, 21.29, 1.0), "wls_ne": (47.74, 29.34, 0.8869), "wls_nc": (26.70, 24.32, 1.0)},
}


def _run_one(name: str, out: str, quick: bool) -> dict:
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    overrides = ["sim.duration_s=90"] if quick else []
    cfg = load_config(CONFIG_DIR / f"sim_{name}.yaml", overrides)
    result = run_config(cfg, Path(out) / name, progress=False)
    return result.metrics


def paper_table(name: str, metrics: dict) -> str:
    """Paper-layout table (Tables 2/3) with the paper's values beside ours."""
    methods = list(metrics["methods"])
    lines = [f"== {name} ({metrics['dataset']}, {metrics['epochs_truth']} epochs) " + "=" * 20]
    head = f"{'method':<30}{'mean [m]':>10}{'std [m]':>10}{'RMSE':>9}{'avail':>8}   {'paper mean/std/avail':>22}"
    lines.append(head)
    for m in methods:
        v = metrics["methods"][m]
        p = PAPER.get(name, {}).get(m)
        ps = f"{p[0]:6.2f} / {p[1]:5.2f} / {p[2]:.1%}" if p else ""
        mean = "-" if v.get("h_mean_m") is None else f"{v['h_mean_m']:.2f}"
        std = "-" if v.get("h_std_m") is None else f"{v['h_std_m']:.2f}"
        rmse = "-" if v.get("h_rmse_m") is None else f"{v['h_rmse_m']:.2f}"
        lines.append(f"{m:<30}{mean:>10}{std:>10}{rmse:>9}{v['availability']:>8.1%}   {ps:>22}")
    st = metrics.get("sim", {}).get("stats", {})
    if st:
        r, n = st["received"], st["nlos"]
        lines.append(f"satellites per epoch {r['min']}-{r['max']} (mean {r['mean']}), NLOS {n['min']}-{n['max']} (mean {n['mean']}); "
                     f"paper: {'5-13, 2-6 NLOS' if name == 'canyon1' else '8-15, 3-7 NLOS'}")
    nl = metrics.get("nlos", {}).get("wls_nc")
    if nl:
        lines.append(f"NLOS detection: precision {nl['precision']:.3f}, recall {nl['recall']:.3f}, accuracy {nl['accuracy']:.3f}")
    return "\n".join(lines)


def run_demo(out: Path, quick: bool = False) -> int:
    out = Path(out)
    names = ["canyon1", "canyon2"]
    with ProcessPoolExecutor(max_workers=2) as ex:
        futures = {n: ex.submit(_run_one, n, str(out), quick) for n in names}
        results = {n: f.result() for n, f in futures.items()}
    for n in names:
        print(paper_table(n, results[n]))
        print()
    print(f"outputs in {out}/canyon1/ and {out}/canyon2/ (solution.csv, metrics.json, figures, sim_params.yaml)")
    return 0


if __name__ == "__main__":
    sys.exit(run_demo(Path(sys.argv[1] if len(sys.argv) > 1 else "runs/demo")))
