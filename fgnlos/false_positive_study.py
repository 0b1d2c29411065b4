"""Why a LOS row was called NLOS: the blocking facade against the simulator's true facades.

For each false positive (truth LOS, flagged NLOS) the ray from the antenna
toward the satellite is followed to the plane of the facade that blocked it
(``NlosLabels.blocking_facade``). At that crossing point P the city's true
facades (``SimDrive.truth_facades``, the same antenna-local ENU frame) say
what was wrong:

* ``top``: a true wall stands at P (its plane within ``plane_tol_m``, P within
  its extent) but lower than P: our facade's top is too high there (a top
  completed from the height list: a neighbour's or a set-back tower's height);
* ``end``: a true wall in that plane ends within ``end_tol_m`` before P: our
  facade runs past the real end (an end margin, a joint or a map extent that
  bridged a gap);
* ``no_wall``: no true wall in that plane near P: the facade is misplaced (a
  dead-reckoned copy, a wrong plane);
* ``inside``: P lies on a true wall below its top, yet the truth row is LOS
  (the ray passes the wall's plane there only because our plane is off).

Each false positive is also counted by where its blocking facade's top came
from (``ORIGINS``): ``scan`` (the scanned top), ``list`` (raised by the height
list on the wall itself), ``podium`` (a podium given its far top by the facade
map, ``nlos.facade_map.podium_tops``), ``setback`` (the set-back edge carrying
the listed top).

Run ``python -m fgnlos.false_positive_study --canyons canyon1,canyon2 --seeds 11,12``
for the per-drive counts (the presets' LiDAR-only chain, ``wls_nc``'s detection).
"""

from __future__ import annotations

import argparse

import numpy as np

from fgnlos.frames import az_el_to_enu
from fgnlos.lidar.types import Facades

CAUSES = ("top", "end", "no_wall", "inside")
ORIGINS = ("scan", "list", "podium", "setback")


def top_origin(fac: Facades, j: int) -> str:
    """Where facade ``j``'s top came from (module doc, ``ORIGINS``)."""
    from fgnlos.nlos.facade_map import SETBACK_ID_OFFSET

    ids = np.asarray(fac.ids)
    if ids[j] >= SETBACK_ID_OFFSET:
        return "setback"
    if np.any(ids == SETBACK_ID_OFFSET + ids[j]):
        return "podium"
    if fac.list_depth_m is not None and np.isfinite(fac.list_depth_m[j]):
        return "list"
    return "scan"


def false_positive_cause(az_rad: float, el_rad: float, blocking: Facades, j: int, truth: Facades,
                         plane_tol_m: float = 1.0, end_tol_m: float = 5.0) -> tuple[str, float]:
    """(cause, excess_m) of one false positive blocked by facade ``j`` of ``blocking``.

    excess_m: for 'top', the height of the ray at the crossing above the true
    wall's top [m]; for 'end', the distance of the crossing beyond the true end
    [m]; NaN otherwise.
    """
    v = az_el_to_enu(np.atleast_1d(az_rad), np.atleast_1d(el_rad)).reshape(3)
    n = np.asarray(blocking.normal_enu[j, :2], float)  # toward the antenna
    toward = -(v[:2] @ n)
    if toward <= 1e-9:  # the ray runs away from the plane: it cannot cross it
        return "no_wall", float("nan")
    P = (float(blocking.normal_distance_m[j]) / toward) * v
    best_end = np.inf
    for q in range(truth.n):
        e, f = np.asarray(truth.e_enu_m[q, :2], float), np.asarray(truth.f_enu_m[q, :2], float)
        length = float(np.linalg.norm(f - e))
        if length < 1e-6 or abs((P[:2] - e) @ np.asarray(truth.normal_enu[q, :2], float)) > plane_tol_m:
            continue
        s = float((P[:2] - e) @ (f - e)) / length
        beyond = max(-s, s - length, 0.0)
        if beyond == 0.0:
            top = float(np.interp(s, [0.0, length], [truth.e_enu_m[q, 2], truth.f_enu_m[q, 2]]))
            return ("top", P[2] - top) if P[2] > top else ("inside", float("nan"))
        best_end = min(best_end, beyond)
    if best_end <= end_tol_m:
        return "end", float(best_end)
    return "no_wall", float("nan")


def drive_false_positives(canyon: str, seed: int, sets=()) -> dict:
    """Counts of false-positive causes of one simulated drive (preset ``sim_<canyon>.yaml``), LiDAR only."""
    from fgnlos.config import load_config
    from fgnlos.drives.sim import load_sim, perceive_drive
    from fgnlos.nlos.correction import apply_nlos
    from fgnlos.run import nlos_settings
    from fgnlos.sweep import CONFIG_DIR

    cfg = load_config(CONFIG_DIR / f"sim_{canyon}.yaml", [f"sim.seed={seed}", *sets])
    drive = load_sim(cfg, {"facades"}, progress=False)
    sim, table = drive.source, drive.table
    facades, _ = perceive_drive(sim, drive.wls, cfg, progress=False)
    params, mode, _ = nlos_settings(cfg, "sim")
    a = apply_nlos(table, facades, "paper", params, mode=mode)
    u = table.usable.astype(bool)
    truth_nlos = sim.labels.kind != 0
    flag = a.table.nlos.flag & u
    fp = np.flatnonzero(flag & ~truth_nlos)
    out = {c: 0 for c in CAUSES}
    origin = {c: 0 for c in ORIGINS}
    excess = {c: [] for c in CAUSES}
    for row in fp:
        k = int(table.epoch_idx[row])
        c, x = false_positive_cause(table.azim_rad[row], table.elev_rad[row], facades[k], int(a.blocking_facade[row]),
                                    sim.truth_facades(k))
        out[c] += 1
        origin[top_origin(facades[k], int(a.blocking_facade[row]))] += 1
        if np.isfinite(x):
            excess[c].append(x)
    tp = int(np.sum(flag & truth_nlos))
    return {"canyon": canyon, "seed": seed, "tp": tp, "fp": len(fp), "precision": tp / max(tp + len(fp), 1),
            "causes": out, "origins": origin, "median_excess_m": {c: float(np.median(v)) for c, v in excess.items() if v}}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--canyons", default="canyon1,canyon2")
    ap.add_argument("--seeds", default="11,12")
    ap.add_argument("--set", action="append", default=[], help="config override (key=value)")
    a = ap.parse_args(argv)
    print(f"{'canyon':<9}{'seed':>5}{'tp':>6}{'fp':>5}{'prec':>8}" + "".join(f"{c:>9}" for c in CAUSES)
          + " |" + "".join(f"{c:>8}" for c in ORIGINS) + "   median excess [m]")
    for canyon in a.canyons.split(","):
        for seed in (int(s) for s in a.seeds.split(",")):
            r = drive_false_positives(canyon, seed, a.set)
            ex = ", ".join(f"{c} {v:.1f}" for c, v in r["median_excess_m"].items())
            print(f"{canyon:<9}{seed:>5}{r['tp']:>6}{r['fp']:>5}{r['precision']:>8.4f}"
                  + "".join(f"{r['causes'][c]:>9}" for c in CAUSES) + " |"
                  + "".join(f"{r['origins'][c]:>8}" for c in ORIGINS) + f"   {ex}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
