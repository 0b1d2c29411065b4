"""The NLOS chain's error budget on simulated drives: what each error source costs the fix.

For each drive (a preset, a seed, the config overrides: street width, ...), the
LiDAR chain of the preset labels and corrects the rows as ``wls_nc_reflector``
does; :func:`fgnlos.nlos.diagnosis.fix_error_budget` then solves the same
estimator again with one error source replaced by the simulator's truth at a
time: the corrections of each delay model (single reflector, double bounce, the
'paper' fallback), all corrections, the NLOS rows left uncorrected, and
everything (detection and correction perfect). Printed per drive and as the
ratio of the mean 2D errors summed over the drives to ``wls``'s, the way the
issue's targets read (``wls_nc_reflector`` / ``wls``); ``--window`` adds the
sliding-window smoother (``fgo_window_nc_reflector_huber`` / ``fgo_window_huber``).

Run: PYTHONPATH=. .venv/bin/python -m fgnlos.budget_study --canyons canyon2 --seeds 11,12,13
     [--set sim.city.street_width_m=16] [--window]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

ESTIMATORS = {"wls": ("wls", "wls_nc_reflector"), "window": ("fgo_window_huber", "fgo_window_nc_reflector_huber")}


def drive_budget(cfg: dict, estimators=("wls",)) -> dict:
    """{estimator: {'baseline': uncorrected method's mean 2D error [m], term: corrected method's}} of one drive."""
    from fgnlos.drives.sim import load_sim
    from fgnlos.evaluation.metrics import errors_against_truth
    from fgnlos.methods import parse_method
    from fgnlos.nlos.correction import apply_nlos
    from fgnlos.nlos.diagnosis import fix_error_budget
    from fgnlos.run import nlos_settings, solve_method

    params, mode, _ = nlos_settings(cfg, "sim")  # a bad nlos.* key fails before the drive is simulated
    drive = load_sim(cfg, {"facades"}, progress=False)
    facades = drive.facades(drive, False)
    applied = apply_nlos(drive.table, facades, "reflector", params, mode=mode)

    def mean_err(sol) -> float:
        return float(np.nanmean(errors_against_truth(sol, drive.truth).err_h_m))

    out = {}
    for est in estimators:
        base_name, corr_name = ESTIMATORS[est]
        base = parse_method(base_name)
        spec = parse_method(corr_name)
        row = {"baseline": mean_err(drive.wls if base_name == "wls" else solve_method(base, drive, drive.table, cfg))}
        row.update(fix_error_budget(applied, drive.nlos_truth.kind, drive.nlos_truth.delay_m,
                                    lambda t: mean_err(solve_method(spec, drive, t, cfg, applied))))
        out[est] = row
    return out


def run(canyons, seeds, sets=(), estimators=("wls",)) -> dict:
    """{(canyon, estimator): {seed: drive_budget row}}."""
    from fgnlos.config import load_config

    root = Path(__file__).resolve().parents[1] / "configs"
    out: dict = {}
    for canyon in canyons:
        for seed in seeds:
            cfg = load_config(root / f"sim_{canyon}.yaml", [f"sim.seed={seed}", *sets])
            for est, row in drive_budget(cfg, estimators).items():
                out.setdefault((canyon, est), {})[seed] = row
    return out


def print_budget(res: dict) -> None:
    from fgnlos.nlos.diagnosis import BUDGET_TERMS

    head = f"{'canyon':<9}{'estimator':<8}{'seed':>5}{'baseline':>10}" + "".join(f"{t[:14]:>16}" for t in BUDGET_TERMS)
    print("mean 2D error [m] of the corrected method, one error source replaced by the truth "
          "(last row per estimator: ratio of the seeds' summed errors to the baseline's)")
    print(head)
    for (canyon, est), rows in res.items():
        for seed, r in rows.items():
            print(f"{canyon:<9}{est:<8}{seed!s:>5}{r['baseline']:10.2f}" + "".join(f"{r[t]:16.2f}" for t in BUDGET_TERMS))
        base = sum(r["baseline"] for r in rows.values())
        print(f"{canyon:<9}{est:<8}{'ratio':>5}{1.0:10.3f}" + "".join(f"{sum(r[t] for r in rows.values()) / base:16.3f}"
                                                                     for t in BUDGET_TERMS))


def _seeds(text: str) -> list[int]:
    try:
        return [int(s) for s in text.split(",")]
    except ValueError:
        raise argparse.ArgumentTypeError(f"comma-separated integers, got {text!r}") from None


def _canyons(text: str) -> list[str]:
    from fgnlos.sim.params import PRESETS  # each has its configs/sim_<canyon>.yaml

    names = text.split(",")
    bad = [c for c in names if c not in PRESETS]
    if bad:
        raise argparse.ArgumentTypeError(f"{', '.join(bad)} not among {', '.join(PRESETS)}")
    return names


def main(argv=None) -> None:
    import sys

    from fgnlos.errors import FgnlosError

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=_seeds, default="11,12,13")
    ap.add_argument("--canyons", type=_canyons, default="canyon1,canyon2")
    ap.add_argument("--set", action="append", default=[], help="config override of every drive (key=value)")
    ap.add_argument("--window", action="store_true", help="also the sliding-window smoother")
    a = ap.parse_args(argv)
    est = ("wls", "window") if a.window else ("wls",)
    try:
        res = run(a.canyons, a.seeds, a.set, est)
    except FgnlosError as err:  # a bad --set key or value: one line naming it, nothing printed of the budget
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from None
    print_budget(res)


if __name__ == "__main__":
    main()
