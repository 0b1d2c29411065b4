"""Why NLOS detection / correction misses: numbers against simulation truth.

Truth kinds follow ``fgnlos.sim.drive.SimLabels``: 0 LOS, 1 single bounce,
2 double bounce, 3 diffracted. Diffracted signals carry centimetre-level
delays (knife-edge excess path), so missing them costs the position nothing
and "correcting" them with a reflection model costs metres: recall is
reported both over all non-LOS rows (the metric's definition) and over
reflected rows only (kinds 1-2), the label the correction is meant for.

Public API:
  label_stats(detected, kind, delay_m)             extra keys for metrics["nlos"]
  missed_causes(table, kind, flag, facades, ...)   missed NLOS by first fixing relaxation
  correction_errors(applied, kind, delay_true_m, ...) correction error by kind
  fix_error_budget(applied, kind, delay_true_m, solve) the fix with one error source replaced by the truth
Run ``python -m fgnlos.budget_study --help`` for the budget over simulated drives.
"""

from __future__ import annotations

from dataclasses import replace
from typing import Sequence

import numpy as np

from fgnlos.gnss.types import RangeTable
from fgnlos.lidar.types import Facades

from .correction import NlosApplied, flag_rows, los_cn0_rows
from .params import NlosParams

KIND_NAMES = {1: "single", 2: "double", 3: "diffracted"}
# relaxations applied cumulatively; a missed row's cause is the first that detects it
CAUSES = ("cn0_rule", "theta_margin", "chord_vs_exact", "not_perceived", "no_blocking_facade")


def _ratio(a: int, b: int):
    return round(a / b, 4) if b else None


def label_stats(detected, kind, delay_m=None) -> dict:
    """Recall over reflected-only rows, per path kind and (with the true extra
    path ``delay_m``) over rows delayed by more than 2 m; see
    ``fgnlos.evaluation.metrics.nlos_recall_groups``.

    detected : (n,) bool detection; kind : (n,) int truth kind (0 LOS); delay_m : (n,) [m] or None.
    """
    from fgnlos.evaluation.metrics import nlos_recall_groups

    return nlos_recall_groups(detected, kind, delay_m)


def _flags(table: RangeTable, rows_by_epoch, facades_per_epoch, params: NlosParams, mode: str) -> np.ndarray:
    return flag_rows(table, rows_by_epoch, facades_per_epoch, params, mode, los_cn0_rows(table, params, facades_per_epoch, mode))


def missed_causes(
    table: RangeTable,
    kind,
    flag,
    facades_per_epoch: Sequence[Facades | None],
    params: NlosParams | None = None,
    mode: str = "skyplot",
    truth_facades_per_epoch: Sequence[Facades | None] | None = None,
) -> dict:
    """Missed non-LOS rows (usable, truth kind != 0, not flagged) by kind and cause.

    Causes, tried cumulatively in this order (the first that detects the row):
    'cn0_rule' C/N0 rule off; 'theta_margin' also no edge margin (theta_thres = 0, no
    per-facade margins);
    'chord_vs_exact' also the exact 3D ray test instead of the skyplot chord
    (skipped when ``mode`` is already 'exact'); 'not_perceived' also the city's
    true facades (only with ``truth_facades_per_epoch``); else
    'no_blocking_facade' (nothing in the facade set blocks the ray: e.g. the
    blocker is beyond the facade range or not a facade top edge).
    Returns {kind name: {'n_missed', cause: count}} plus 'false_positive':
    LOS rows flagged.
    """
    p = params or NlosParams()
    k = np.asarray(kind)
    f = np.asarray(flag, bool)
    usable = table.usable.astype(bool)
    missed = usable & (k != 0) & ~f
    rows_by_epoch = [r[missed[r]] for r in table.epoch_rows()]
    # no edge margin at all: Table 1's theta and the per-facade uncertainty margins both off
    no_margin = replace(p, snr_threshold_dbhz=np.inf, theta_thres_deg=0.0, facade_margins=False)
    steps = [("cn0_rule", replace(p, snr_threshold_dbhz=np.inf), mode, facades_per_epoch),
             ("theta_margin", no_margin, mode, facades_per_epoch)]
    if mode != "exact":
        steps.append(("chord_vs_exact", no_margin, "exact", facades_per_epoch))
    if truth_facades_per_epoch is not None:
        steps.append(("not_perceived", no_margin, "exact", truth_facades_per_epoch))
    cause = np.full(len(k), "", dtype="<U24")
    left = missed.copy()
    for name, pp, md, facs in steps:
        rb = [r[left[r]] for r in rows_by_epoch]
        hit = _flags(table, rb, facs, pp, md) & left
        cause[hit] = name
        left &= ~hit
    cause[left] = "no_blocking_facade"
    out = {}
    for kk, name in KIND_NAMES.items():
        m = missed & (k == kk)
        out[name] = {"n_true": int(np.sum(usable & (k == kk))), "n_missed": int(m.sum())}
        out[name].update({c: int(np.sum(m & (cause == c))) for c in CAUSES})
    out["false_positive"] = int(np.sum(usable & (k == 0) & f))
    return out


def correction_errors(applied: NlosApplied, kind, delay_true_m, reflector_id_true=None, facades_per_epoch=None) -> dict:
    """Applied delay minus true delay [m] on corrected rows, by truth kind (0 = LOS: false correction).

    With ``reflector_id_true`` and the facades (whose ``ids`` are city face
    ids, i.e. ``lidar.source: truth``), also the share of single-bounce rows
    whose chosen reflector is the true one.
    """
    k = np.asarray(kind)
    tru = np.asarray(delay_true_m, float)
    c = applied.corrected & applied.table.usable
    e = applied.table.nlos.delay_m - tru
    out = {}
    for kk, name in {0: "los", **KIND_NAMES}.items():
        m = c & (k == kk)
        if not m.any():
            out[name] = {"n": 0}
            continue
        out[name] = {"n": int(m.sum()), "mean_m": round(float(e[m].mean()), 2), "mae_m": round(float(np.abs(e[m]).mean()), 2),
                     "true_mean_m": round(float(tru[m].mean()), 2)}
    out["not_corrected_nlos"] = int(np.sum(applied.table.usable & ~c & (k != 0)))
    if applied.correction == "reflector":
        # which delay model corrected the reflected rows (kinds 1-2): the chosen single reflector,
        # the double bounce, or the 'paper' fallback of rows no facade reflects
        fb = np.zeros(len(k), bool) if applied.fallback is None else np.asarray(applied.fallback, bool)
        single = applied.reflector_idx >= 0
        groups = {"single_reflector": c & single, "double_bounce": c & ~single & ~fb, "fallback": c & fb}
        out["by_model"] = {}
        for name, m in groups.items():
            m = m & ((k == 1) | (k == 2))
            out["by_model"][name] = {"n": int(m.sum())} if not m.any() else {
                "n": int(m.sum()), "mean_m": round(float(e[m].mean()), 2), "mae_m": round(float(np.abs(e[m]).mean()), 2)}
    if reflector_id_true is not None and facades_per_epoch is not None and applied.correction == "reflector":
        t = applied.table
        m = c & (k == 1) & (applied.reflector_idx >= 0)
        rows = np.flatnonzero(m)
        chosen = np.array([facades_per_epoch[t.epoch_idx[r]].ids[applied.reflector_idx[r]] for r in rows], dtype=np.int64)
        ok = chosen == np.asarray(reflector_id_true)[rows]
        out["single_reflector_match"] = _ratio(int(ok.sum()), len(rows))
        if ok.any():
            out["single_mae_m_right_reflector"] = round(float(np.abs(e[rows[ok]]).mean()), 2)
        if (~ok).any():
            out["single_mae_m_wrong_reflector"] = round(float(np.abs(e[rows[~ok]]).mean()), 2)
    return out


# the fix's error budget (fix_error_budget): each term replaces one error source by the truth
BUDGET_TERMS = ("as_run", "exact_single_reflector", "exact_double_bounce", "exact_fallback", "exact_corrections",
                "missed_corrected", "exact_all")


def budget_delays(applied: NlosApplied, kind, delay_true_m) -> dict:
    """The delay [m] each :data:`BUDGET_TERMS` term subtracts from every row, (n,) each.

    'as_run' is the correction as applied. 'exact_<model>' gives the rows that model
    corrected (``NlosApplied.reflector_idx`` >= 0: the single reflector; ``fallback``:
    the 'paper' fallback; the other corrected rows: the double bounce) their true
    extra path (0 on a LOS row: a false positive's correction removed), the other
    rows keeping theirs; 'exact_corrections' does it for every corrected row.
    'missed_corrected' gives the usable NLOS rows left uncorrected (not detected,
    or flagged and left: down-weighted, implausible) their true extra path, the
    corrected rows keeping theirs. 'exact_all': every usable row its true extra
    path, as if detection and correction were both perfect.
    """
    k = np.asarray(kind)
    tru = np.nan_to_num(np.asarray(delay_true_m, float))
    t = applied.table
    if len(k) != len(t.epoch_idx) or len(tru) != len(k):
        raise ValueError(f"budget_delays: {len(k)} kinds / {len(tru)} delays for a table of {len(t.epoch_idx)} rows")
    usable = t.usable.astype(bool)
    d0 = np.asarray(t.nlos.delay_m, float)
    corr = applied.corrected & usable
    fb = corr & (np.zeros(len(k), bool) if applied.fallback is None else np.asarray(applied.fallback, bool))
    single = corr & (applied.reflector_idx >= 0)
    double = corr & ~single & ~fb
    return {
        "as_run": d0.copy(),
        "exact_single_reflector": np.where(single, tru, d0),
        "exact_double_bounce": np.where(double, tru, d0),
        "exact_fallback": np.where(fb, tru, d0),
        "exact_corrections": np.where(corr, tru, d0),
        "missed_corrected": np.where(usable & ~corr & (k != 0), tru, d0),
        "exact_all": np.where(usable, tru, 0.0),
    }


def fix_error_budget(applied: NlosApplied, kind, delay_true_m, solve) -> dict:
    """{term: solve(table)} over :data:`BUDGET_TERMS` (:func:`budget_delays`): what each error
    source of the NLOS chain costs the fix.

    ``solve`` maps a RangeTable to a figure of merit (e.g. the mean 2D error [m] of
    ``wls_nc_reflector`` against the truth); each term's table is the applied one
    with its pseudoranges corrected by that term's delays instead, its weights
    (``sigma_m``) and usable rows unchanged, so the terms differ only in the delays.
    """
    t = applied.table
    raw = t.pseudorange_m + np.asarray(t.nlos.delay_m, float)  # the pseudoranges before any correction
    out = {}
    for term, d in budget_delays(applied, kind, delay_true_m).items():
        out[term] = solve(replace(t, pseudorange_m=raw - d, nlos=replace(t.nlos, delay_m=d)))
    return out
