"""Map-aided methods on simulated drives, against the simulator's truth, with exact and noisy maps.

The check of the map methods' design away from the real drive it was chosen
on: the simulated canyons' own city (its GeoJSON export) is the map, either
exact or made realistic -- each footprint moved 1-2 m in a random direction,
heights N(0, 3 m), 10% of the buildings missing (a realistic noisy map).

Run: PYTHONPATH=. .venv/bin/python -m fgnlos.map_study [--seeds 1,2,3,4,5] [--canyons canyon1,canyon2]
Prints per canyon and map the mean 2D error of wls / wls_ne and
fgo_window_huber / fgo_window_ne_huber (summed over the seeds' epochs),
and the window source's NLOS labels against the truth (precision, recall,
recall over rows whose true extra path exceeds 2 m).

With ``--lidar``: the LiDAR facade source alone (configs/sim_<canyon>.yaml)
against LiDAR + the realistic noisy map (configs/sim_<canyon>_map.yaml,
fgnlos.nlos.lidar_map), per seed and mean: NLOS precision, recall over rows
with > 2 m extra path, wls_nc_reflector / wls, fgo_window_ne_huber and
fgo_window_nc_reflector_huber / fgo_window_huber (mean 2D errors), and the
median error of the aligned position.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from fgnlos.maps.noise import noisy_geojson  # noqa: F401  (the study's noisy map; public here too)


def run(canyons, seeds, kernel: str = "huber", maps=("exact", "noisy")) -> dict:
    from fgnlos.config import load_config
    from fgnlos.evaluation.metrics import errors_against_truth
    from fgnlos.gnss.wls import WlsParams, solve_wls
    from fgnlos.graph import run_graph
    from fgnlos.graph.estimators import run_graph_detailed
    from fgnlos.graph.params import resolve_params
    from fgnlos.maps import load_building_map
    from fgnlos.drives.sim import _weighted
    from fgnlos.sim.drive import simulate_drive
    from fgnlos.sim.params import SimParams

    from fgnlos.nlos.map_methods import MapLabeler, MapNlosSource, map_params, solve_map_method

    out: dict = {}
    root = Path(__file__).resolve().parents[1] / "configs"
    with tempfile.TemporaryDirectory() as tmp:
        for canyon in canyons:
            base_cfg = load_config(root / f"sim_{canyon}.yaml")
            for seed in seeds:
                sp = SimParams.from_dict({**(base_cfg.get("sim") or {}), "seed": seed})
                sim = simulate_drive(sp)
                table = _weighted(sim.ranges, base_cfg)
                wls = solve_wls(table, WlsParams(max_gdop=float(base_cfg["gnss"]["max_gdop"])), method="wls", x0_ecef_m=sim.origin_ecef_m)
                exact = sim.city.write_geojson(Path(tmp) / f"{canyon}_{seed}.geojson")
                files = {"exact": exact}
                if "noisy" in maps:
                    files["noisy"] = noisy_geojson(exact, Path(tmp) / f"{canyon}_{seed}_noisy.geojson", seed)
                use = table.usable
                for mname in maps:
                    path = files[mname]
                    cfg = {**base_cfg, "map": {"buildings": [str(path)], "height_datum": "ellipsoid", "ground_height_m": sp.origin_height_m,
                                               "antenna_height_m": sp.antenna_height_m}}
                    bmap = load_building_map(path, "ellipsoid", sp.origin_height_m)
                    rec = out.setdefault((canyon, mname), {"err": {}, "tp": 0, "fp": 0, "fn": 0, "tp2": 0, "n2": 0})
                    plain_w = f"fgo_window_{kernel}"
                    sols = {"wls": wls, "wls_ne": solve_map_method(cfg, table, wls, "wls_ne", bmap),
                            plain_w: run_graph(table, plain_w, cfg.get("graph") or {}, init=wls)}
                    gp = resolve_params(plain_w, cfg.get("graph") or {})
                    src = MapNlosSource(MapLabeler(bmap, map_params(cfg, bmap)), gp, len(table.epoch_idx))
                    sols[f"fgo_window_ne_{kernel}"] = run_graph_detailed(table, plain_w, cfg.get("graph") or {}, init=wls, extra_sources=[src], per_row=False).solution
                    for name, sol in sols.items():
                        e = errors_against_truth(sol, sim.truth, 0.1).err_h_m
                        rec["err"].setdefault(name, []).append(e[np.isfinite(e)])
                    det, tru = src.nlos & use, table.truth.nlos & use
                    rec["tp"] += int(np.sum(det & tru)); rec["fp"] += int(np.sum(det & ~tru)); rec["fn"] += int(np.sum(~det & tru))
                    big = tru & (np.nan_to_num(table.truth.delay_m) > 2.0)
                    rec["tp2"] += int(np.sum(det & big)); rec["n2"] += int(np.sum(big))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--seeds", default="1,2,3,4,5")
    ap.add_argument("--canyons", default="canyon1,canyon2")
    ap.add_argument("--kernel", default="huber")
    ap.add_argument("--lidar", action="store_true", help="LiDAR-only vs LiDAR + noisy map (configs/sim_<canyon>[_map].yaml)")
    ap.add_argument("--set", action="append", default=[], help="config overrides of the --lidar runs (key=value)")
    ap.add_argument("--sources", default="lidar,lidar+map", help="facade sources of --lidar (lidar, lidar+map)")
    a = ap.parse_args()
    if a.lidar:
        print_lidar(run_lidar(a.canyons.split(","), [int(s) for s in a.seeds.split(",")], a.set, sources=a.sources.split(",")))
        return
    res = run(a.canyons.split(","), [int(s) for s in a.seeds.split(",")], a.kernel)
    k = a.kernel
    print(f"{'canyon':<9}{'map':<7}{'wls':>8}{'wls_ne':>8}{'ratio':>7}{'window':>9}{'win_ne':>8}{'ratio':>7}{'prec':>7}{'recall':>7}{'rec>2m':>7}")
    for (canyon, mname), r in res.items():
        m = {n: float(np.mean(np.concatenate(v))) for n, v in r["err"].items()}
        prec = r["tp"] / max(r["tp"] + r["fp"], 1)
        rec = r["tp"] / max(r["tp"] + r["fn"], 1)
        print(f"{canyon:<9}{mname:<7}{m['wls']:8.2f}{m['wls_ne']:8.2f}{m['wls_ne'] / m['wls']:7.2f}{m[f'fgo_window_{k}']:9.2f}"
              f"{m[f'fgo_window_ne_{k}']:8.2f}{m[f'fgo_window_ne_{k}'] / m[f'fgo_window_{k}']:7.2f}{prec:7.3f}{rec:7.3f}{r['tp2'] / max(r['n2'], 1):7.3f}")



LIDAR_METHODS = ("wls", "wls_nc_reflector", "fgo_window_huber", "fgo_window_ne_huber", "fgo_window_nc_reflector_huber")


def run_lidar(canyons, seeds, sets=(), progress: bool = False, sources=("lidar", "lidar+map")) -> dict:
    """LiDAR-only (configs/sim_<canyon>.yaml) against LiDAR + noisy map (configs/sim_<canyon>_map.yaml), per seed.

    Returns {(canyon, source): {seed: row}}, a row holding the NLOS labels' precision and
    recall over rows with > 2 m extra path (of ``wls_nc_reflector``, the same labels for
    every NLOS method), the mean 2D error of each of :data:`LIDAR_METHODS`, and the
    alignment statistics of the LiDAR+map source.
    """
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    root = Path(__file__).resolve().parents[1] / "configs"
    out: dict = {}
    for canyon in canyons:
        for source, name in (("lidar", f"sim_{canyon}.yaml"), ("lidar+map", f"sim_{canyon}_map.yaml")):
            if source not in sources:
                continue
            for seed in seeds:
                cfg = load_config(root / name, [f"sim.seed={seed}", f"methods=[{','.join(LIDAR_METHODS)}]", *sets])
                res = run_config(cfg, None, progress=progress)
                m = res.metrics
                nl = m["nlos"]["wls_nc_reflector"]
                row = {"precision": nl["precision"], "recall_over_2m": nl["recall_over_2m"], "tp": nl["tp"], "fp": nl["fp"],
                       "n_over_2m": nl["n_over_2m"], "facade_source": m.get("facade_source", {})}
                for meth in LIDAR_METHODS:
                    row[meth] = m["methods"][meth]["h_mean_m"]
                out.setdefault((canyon, source), {})[seed] = row
    return out


def print_lidar(res: dict) -> None:
    head = (f"{'canyon':<9}{'source':<11}{'seed':>5}{'prec':>7}{'rec>2m':>8}{'wls':>8}{'nc_refl':>8}{'ratio':>7}"
            f"{'window':>8}{'win_ne':>8}{'ratio':>7}{'win_ncr':>8}{'ratio':>7}{'align':>7}")
    print(head)
    for (canyon, source), rows in res.items():
        for seed, r in list(rows.items()) + [("mean", None)]:
            if r is None:  # mean over the seeds (precision and recall from the summed counts)
                rs = list(rows.values())
                tp, fp = sum(x["tp"] for x in rs), sum(x["fp"] for x in rs)
                n2 = sum(x["n_over_2m"] for x in rs)
                r = {"precision": tp / max(tp + fp, 1), "recall_over_2m": sum(x["recall_over_2m"] * x["n_over_2m"] for x in rs) / max(n2, 1),
                     **{k: float(np.mean([x[k] for x in rs])) for k in LIDAR_METHODS}, "facade_source": {}}
            al = (r["facade_source"].get("aligned_error_m") or {}).get("aligned_median_m")
            print(f"{canyon:<9}{source:<11}{seed!s:>5}{r['precision']:7.3f}{r['recall_over_2m']:8.3f}{r['wls']:8.2f}"
                  f"{r['wls_nc_reflector']:8.2f}{r['wls_nc_reflector'] / r['wls']:7.2f}{r['fgo_window_huber']:8.2f}"
                  f"{r['fgo_window_ne_huber']:8.2f}{r['fgo_window_ne_huber'] / r['fgo_window_huber']:7.2f}"
                  f"{r['fgo_window_nc_reflector_huber']:8.2f}{r['fgo_window_nc_reflector_huber'] / r['fgo_window_huber']:7.2f}"
                  f"{'' if al is None else f'{al:7.2f}'}")


if __name__ == "__main__":
    main()
