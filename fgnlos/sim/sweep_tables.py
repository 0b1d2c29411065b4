"""Aggregation of ``fgnlos sweep`` job results into the paper's table layouts (CSV rows + markdown).

Positioning statistics pool the solved epochs of all seeds (the paper's "All
Data" over one drive); horizontal error as in conventions.md. Detection
accuracy is the paper's P_s = N_detected / N_label (section 5.5 item 4),
i.e. the recall, per epoch with at least one labelled NLOS satellite; it is
given against two labels: the simulation's truth (path kind != LOS) and, as
the paper defines its ground truth, our own detection without added noise.
"""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np

# Paper Tables 2-5 (canyon1 / canyon2): WLS and WLS-NC means and stds [m]
PAPER_WLS = {"canyon1": (30.29, 19.86), "canyon2": (42.15, 21.29)}
PAPER_NC = {"canyon1": (22.86, 13.17), "canyon2": (26.70, 24.32)}
# Tables 4-5: per band (mean, std, %<15, %<30, %>40, improvement, NLOS PRNs as printed)
PAPER_BANDS = {
    "canyon1": {"band_20_36": (24.79, 17.18, 51.62, 84.66, 10.46, 5.5, "2,5,24"),
                "band_36_54": (28.64, 15.8, 17.01, 43.80, 25.70, 1.65, "29,88"),
                "band_54_72": (30.1, 16.24, 16.69, 40.43, 29.57, 0.19, "13")},
    "canyon2": {"band_20_36": (29.93, 24.62, 51.32, 79.64, 15.04, 12.22, "8,17,22,28"),
                "band_36_54": (41.95, 21.80, 7.96, 43.36, 28.32, 0.2, "88"),
                "band_54_72": (42.01, 21.81, 8.03, 39.29, 30.36, 0.14, "30,99")},
}
PAPER_T6 = {2.0: (99.07, 1.72), 4.0: (97.81, 2.74), 6.0: (96.69, 3.56), 8.0: (95.47, 4.46)}
PAPER_T7 = {1.0: (100.0, 26.70, 24.32), 2.0: (98.2, 29.56, 24.75), 4.0: (95.43, 30.41, 24.93),
            6.0: (93.01, 31.39, 25.51), 8.0: (92.0, 31.10, 27.39)}


def error_summary(err_h_m: np.ndarray) -> dict:
    """Mean/std [m] and the shares [%] below 15 m, below 30 m and above 40 m of the solved epochs."""
    e = err_h_m[np.isfinite(err_h_m)]
    n = len(err_h_m)
    if not len(e):
        return {"mean_m": np.nan, "std_m": np.nan, "pct_lt15": np.nan, "pct_lt30": np.nan, "pct_gt40": np.nan,
                "availability": 0.0}
    return {"mean_m": float(np.mean(e)), "std_m": float(np.std(e)), "pct_lt15": 100.0 * float(np.mean(e < 15.0)),
            "pct_lt30": 100.0 * float(np.mean(e < 30.0)), "pct_gt40": 100.0 * float(np.mean(e > 40.0)),
            "availability": float(len(e) / n) if n else 0.0}


def recall_per_epoch(detected: np.ndarray, label: np.ndarray, epoch_idx: np.ndarray, n_epochs: int) -> np.ndarray:
    """P_s = N_detected / N_label [0-1] of each epoch with N_label > 0 (detected counts true detections only)."""
    n_lab = np.bincount(epoch_idx[label], minlength=n_epochs)
    n_hit = np.bincount(epoch_idx[label & detected], minlength=n_epochs)
    has = n_lab > 0
    return n_hit[has] / n_lab[has]


def detection_rows(results) -> list[dict]:
    """Per noise level: P_s against truth and against the noise-free detection, recall, precision [%]."""
    levels = results[0].levels
    rows = []
    for i, lv in enumerate(levels):
        ps_t, ps_0, tp, lab, det, rec_trial, same, n_rows = [], [], 0, 0, 0, [], 0, 0
        for r in results:
            d = r.detected[i]
            same += int(np.sum(d == r.detected[0]))
            n_rows += len(d)
            ps_t.append(recall_per_epoch(d, r.truth_nlos, r.epoch_idx, r.n_epochs))
            ps_0.append(recall_per_epoch(d, r.detected[0], r.epoch_idx, r.n_epochs))
            tp += int(np.sum(d & r.truth_nlos))
            lab += int(np.sum(r.truth_nlos))
            det += int(np.sum(d))
            rec_trial.append(np.sum(d & r.truth_nlos) / max(np.sum(r.truth_nlos), 1))
        ps_t, ps_0 = np.concatenate(ps_t), np.concatenate(ps_0)
        rows.append({"level": lv, "epochs_with_nlos": len(ps_t),
                     "ps_truth_mean_pct": 100 * float(np.mean(ps_t)) if len(ps_t) else np.nan,
                     "ps_truth_std_pct": 100 * float(np.std(ps_t)) if len(ps_t) else np.nan,
                     "ps_nonoise_mean_pct": 100 * float(np.mean(ps_0)) if len(ps_0) else np.nan,
                     "ps_nonoise_std_pct": 100 * float(np.std(ps_0)) if len(ps_0) else np.nan,
                     "recall_pct": 100.0 * tp / max(lab, 1), "recall_trial_std_pct": 100 * float(np.std(rec_trial)),
                     "precision_pct": 100.0 * tp / max(det, 1),
                     "agree_nonoise_pct": 100.0 * same / max(n_rows, 1), "n_label": lab, "n_detected": det})
    return rows


def _f(x, nd=2) -> str:
    return "-" if x is None or (isinstance(x, float) and not np.isfinite(x)) else f"{x:.{nd}f}"


def tables_4_5(results) -> tuple[list[dict], str]:
    rows, md = [], []
    for preset, table_no in (("canyon1", 4), ("canyon2", 5)):
        rs = [r for r in results if r.job.preset == preset]
        if not rs:
            continue
        cols = ["wls", "wls_nc"] + list(PAPER_BANDS[preset])
        stats = {c: error_summary(np.concatenate([r.err_h_m[c] for r in rs])) for c in cols}
        wls_mean = stats["wls"]["mean_m"]
        for c in cols:
            s = stats[c]
            p = PAPER_BANDS[preset].get(c)
            pw = {"wls": PAPER_WLS, "wls_nc": PAPER_NC}.get(c, {}).get(preset)
            rows.append({"table": table_no, "preset": preset, "column": c, **s,
                         "improvement_m": wls_mean - s["mean_m"],
                         "corrected_rows": sum(r.band_rows.get(c, 0) for r in rs) if c.startswith("band") else "",
                         "satellites": " ".join(sorted(set(x for r in rs for x in r.band_sats.get(c, [])))),
                         "paper_mean_m": p[0] if p else (pw[0] if pw else ""),
                         "paper_std_m": p[1] if p else (pw[1] if pw else ""),
                         "paper_pct_lt15": p[2] if p else "", "paper_pct_lt30": p[3] if p else "",
                         "paper_pct_gt40": p[4] if p else "", "paper_improvement_m": p[5] if p else "",
                         "paper_prns": p[6] if p else ""})
        seeds = ", ".join(str(r.job.seed) for r in rs)
        md.append(f"### Table {table_no}: correct only one elevation band's NLOS, sim {preset} "
                  f"(seeds {seeds}, {sum(r.n_epochs for r in rs)} epochs) -- ours (paper)\n")
        head = ["", "WLS", "WLS-NC (all)"] + [f"{c.split('_')[1]}-{c.split('_')[2]} deg" for c in cols[2:]]
        md.append("| " + " | ".join(head) + " |")
        md.append("|" + "---|" * len(head))
        by = {r["column"]: r for r in rows if r["preset"] == preset}

        def cell(c, key, pkey, nd=2, pct=False):
            v = by[c][key]
            pv = by[c][pkey]
            unit = "%" if pct else ""
            return f"{_f(v, nd)}{unit}" + (f" ({pv}{unit})" if pv != "" else "")

        for label, key, pkey, pct in (("Mean error [m]", "mean_m", "paper_mean_m", False),
                                      ("Std [m]", "std_m", "paper_std_m", False),
                                      ("< 15 m", "pct_lt15", "paper_pct_lt15", True),
                                      ("< 30 m", "pct_lt30", "paper_pct_lt30", True),
                                      ("> 40 m", "pct_gt40", "paper_pct_gt40", True),
                                      ("Improvement over WLS [m]", "improvement_m", "paper_improvement_m", False)):
            md.append(f"| {label} | " + " | ".join(cell(c, key, pkey, pct=pct) for c in cols) + " |")
        md.append("| Availability | " + " | ".join(f"{100 * by[c]['availability']:.1f}%" for c in cols) + " |")
        md.append("| Corrected rows (satellites) | - | - | " + " | ".join(
            f"{by[c]['corrected_rows']} ({by[c]['satellites'] or '-'}; paper PRN {by[c]['paper_prns']})"
            for c in cols[2:]) + " |")
        md.append("")
    return rows, "\n".join(md) + "\n"


def table_6(results) -> tuple[list[dict], str]:
    rows = detection_rows(results)
    for r in rows:
        p = PAPER_T6.get(r["level"])
        r["paper_mean_pct"], r["paper_std_pct"] = (p if p else ("", ""))
    seeds = ", ".join(str(r.job.seed) for r in results)
    md = [f"### Table 6: building height list noise N(0, d^2), sim {results[0].job.preset} (seeds {seeds}, "
          f"{sum(r.n_epochs for r in results)} epochs) -- P_s = N_detected / N_label per epoch [%]\n",
          "| d [m] | P_s vs truth: mean / std | P_s vs own d=0 detection: mean / std | paper mean / std "
          "| recall (pooled, +- trial std) | precision | LOS/NLOS same as d=0 |",
          "|---|---|---|---|---|---|---|"]
    for r in rows:
        pp = f"{r['paper_mean_pct']} / {r['paper_std_pct']}" if r["paper_mean_pct"] != "" else "-"
        md.append(f"| {r['level']:g} | {_f(r['ps_truth_mean_pct'])} / {_f(r['ps_truth_std_pct'])} | "
                  f"{_f(r['ps_nonoise_mean_pct'])} / {_f(r['ps_nonoise_std_pct'])} | {pp} | "
                  f"{_f(r['recall_pct'])} +- {_f(r['recall_trial_std_pct'])} | {_f(r['precision_pct'])} | "
                  f"{_f(r['agree_nonoise_pct'])} |")
    return rows, "\n".join(md) + "\n\n"


def table_7(results) -> tuple[list[dict], str]:
    rows = detection_rows(results)
    wls = error_summary(np.concatenate([r.err_h_m["wls"] for r in results]))
    for r in rows:
        key = "wls_nc" if r["level"] == 0.0 else f"wls_nc@{r['level']:g}"
        s = error_summary(np.concatenate([x.err_h_m[key] for x in results]))
        r.update({"wls_nc_mean_m": s["mean_m"], "wls_nc_std_m": s["std_m"], "wls_mean_m": wls["mean_m"],
                  "wls_std_m": wls["std_m"]})
        p = PAPER_T7.get(r["level"])
        r["paper_accuracy_pct"], r["paper_mean_m"], r["paper_std_m"] = (p if p else ("", "", ""))
    seeds = ", ".join(str(r.job.seed) for r in results)
    md = [f"### Table 7: INS yaw noise N(0, delta^2), sim {results[0].job.preset} (seeds {seeds}, "
          f"{sum(r.n_epochs for r in results)} epochs; WLS {_f(wls['mean_m'])} / {_f(wls['std_m'])} m, "
          f"paper WLS {PAPER_WLS['canyon2'][0]} / {PAPER_WLS['canyon2'][1]} m) -- ours (paper)\n",
          "| delta [deg] | P_s vs own delta=0 detection [%] | P_s vs truth [%] | precision [%] "
          "| LOS/NLOS same as delta=0 [%] | WLS-NC mean [m] | WLS-NC std [m] |",
          "|---|---|---|---|---|---|---|"]
    for r in rows:
        pa = f" ({r['paper_accuracy_pct']})" if r["paper_accuracy_pct"] != "" else ""
        pm = f" ({r['paper_mean_m']})" if r["paper_mean_m"] != "" else ""
        ps = f" ({r['paper_std_m']})" if r["paper_std_m"] != "" else ""
        md.append(f"| {r['level']:g} | {_f(r['ps_nonoise_mean_pct'])}{pa} | {_f(r['ps_truth_mean_pct'])} | "
                  f"{_f(r['precision_pct'])} | {_f(r['agree_nonoise_pct'])} | {_f(r['wls_nc_mean_m'])}{pm} | {_f(r['wls_nc_std_m'])}{ps} |")
    return rows, "\n".join(md) + "\n\n"


STUDY_TABLES = {"tables-4-5": tables_4_5, "table-6": table_6, "table-7": table_7}


def write_csv(path: Path, rows: list[dict]) -> None:
    """CSV with a header; floats with 4 decimals (stable text for the determinism check)."""
    keys = list(rows[0]) if rows else []
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow({k: (f"{v:.4f}" if isinstance(v, float) else v) for k, v in r.items()})
