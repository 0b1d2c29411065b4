"""``fgnlos sweep``: the paper's sensitivity studies on simulated drives (section 5.4-5.5).

Studies (each one CSV + one markdown table in ``--out``, the paper's values beside ours):

* ``tables-4-5``: correct only the NLOS satellites of one elevation band
  (20-36, 36-54, 54-72 deg; Tables 4-5) on canyon1 and canyon2.
* ``table-6``: building height list noise N(0, d^2), d = 2, 4, 6, 8 m
  (``sim.noise.building_height_m``; the paper's Table 6, whose header says
  "Yaw Bias" but whose text, section 5.5 item 4, is this study).
* ``table-7``: INS yaw noise N(0, delta^2), delta = 1, 2, 4, 6, 8 deg on canyon2
  (``sim.noise.yaw_deg``; Table 7).

One job = one (study, canyon, seed): the drive comes from the simulator
source (:func:`fgnlos.drives.sim.load_sim`) and is scanned once; every noise
level of the study is perceived from the same scans by the preset's own chain
(:func:`perceive_levels`: ``lidar.prior``, ``lidar.map_s``) and solved by the one loop
(:func:`fgnlos.run.solve_drive`, methods ``wls`` and ``wls_nc``); the noise of level sigma is sigma times
one fixed unit-normal draw of the seed, so levels differ only in the noise
size. Jobs run in worker processes (``--workers``) and are aggregated in job
order, so the tables depend on the seeds only, not on the worker count.

P_s (Tables 6-7) is the paper's P_s = N_detected / N_label of section 5.5
item 4, whose ground truth is "the LOS/NLOS classification based on [the]
original [inputs]": N_label counts the rows our own chain labels NLOS without
added noise, N_detected those of them it still labels NLOS at the noise level
(a row NLOS only under noise is not counted, so P_s <= 100 %, as every value
of the paper's is), per epoch with N_label > 0, then the mean and std over
epochs (the paper's Mean / Std). The noise is the paper's: Table 6 one
N(0, d^2) draw per building of the height list, fixed over the drive; Table 7
white N(0, delta^2) on the INS yaw of every epoch. Where the simulation differs
from the paper's setup: the paper's Table 6 ran 6 hours of GPS/BeiDou/GLONASS/
Galileo ephemeris, ours runs ``--trials`` drives of ``--duration-s`` each
(minutes in all) with the built-in GPS + BeiDou, so an epoch holds fewer
NLOS rows and a few satellite tracks that sit at a margin decide the mean:
each table is followed by P_s per trial (seed) and the standard error of their
mean (:func:`trial_ps`), the yardstick for "ours against the paper's".
Five trials leave a standard error of 0.7-2.7 % at Table 6's 2-8 m; the
comparison with the paper takes about 20 (``fgnlos sweep table-6 --trials 20
--seed 21``: P_s 99.32 / 98.89 / 98.32 / 97.14 %, standard errors 0.21-0.60,
against the paper's 99.07 / 97.81 / 96.69 / 95.47; ``table-7`` the same:
99.74 % at 1 deg, the paper's 100.0, and 99.72-99.73 % at 2-8 deg, the
paper's 98.2-92.0). Table 7's levels all sit alike because the heading filter
(``lidar.heading_filter``) replaces every noisy INS yaw with the one the scans
and the Doppler course give, a few hundredths of a degree off the truth, while
the noise-free level keeps the exact yaw: the rows that move are those within
that much of a margin. That offset is the drive's absolute heading information:
the Doppler course of its straight epochs (about 65 of 120 s, 0.2-0.28 deg
each; canyon2 seeds 12, 13, 15, 16, 18 at 1 deg: filtered heading off by -0.046 to +0.012 deg
on average), and it falls with the drive's length: seeds 21-30 give 99.66 +-
0.15 % at 1 deg with 120 s drives and 99.81 +- 0.05 % with 300 s ones
(``--duration-s 300``). The rows lost at 1 deg sit on a threshold: an edge end
moved 0.04 deg across its theta, or a C/N0 at the LOS level's margin that the
level moved by 0.1 dB (seeds 12-20).
"""

from __future__ import annotations

import argparse
import json
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from fgnlos.errors import ConfigError

CONFIG_DIR = Path(__file__).resolve().parent.parent / "configs"
STUDIES = ("tables-4-5", "table-6", "table-7")
BANDS_DEG = ((20.0, 36.0), (36.0, 54.0), (54.0, 72.0))
HEIGHT_NOISE_M = (2.0, 4.0, 6.0, 8.0)
YAW_NOISE_DEG = (1.0, 2.0, 4.0, 6.0, 8.0)
# Default sizes: `fgnlos sweep all` in a few minutes on 2 cores (perception is ~0.1 s per epoch and level).
DEFAULTS = {"trials": 2, "duration_s": 120.0}
QUICK = {"trials": 1, "duration_s": 12.0, "overrides": ("sim.lidar.azimuth_step_deg=0.48", "sim.stops=0")}
TABLE6_PRESET = "canyon1"
TABLE7_PRESET = "canyon2"


@dataclass(frozen=True)
class SweepJob:
    """One simulated drive of one study; ``levels`` are the noise sigmas (m or deg) besides 0."""

    study: str  # 'tables-4-5' | 'table-6' | 'table-7'
    preset: str
    seed: int
    duration_s: float
    levels: tuple = ()
    overrides: tuple = ()  # extra `--set` style config overrides


@dataclass
class JobResult:
    """Per-epoch horizontal errors and per-row detections of one job.

    ``err_h_m`` maps a column name ('wls', 'wls_nc', 'band_20_36', 'wls_nc@2') to
    (n_epochs,) errors [m], NaN where unsolved. ``detected[i]`` is the NLOS flag
    of level i (level 0 = no added noise first) on the usable rows, whose
    labels are ``truth_nlos`` and epochs ``epoch_idx``; ``band_rows`` counts the
    corrected rows per band.
    """

    job: SweepJob
    n_epochs: int
    err_h_m: dict
    levels: tuple
    detected: list
    truth_nlos: np.ndarray
    epoch_idx: np.ndarray
    band_rows: dict = field(default_factory=dict)
    band_sats: dict = field(default_factory=dict)
    wall_s: float = 0.0


def _job_config(job: SweepJob) -> dict:
    from fgnlos.config import load_config

    over = [f"sim.seed={job.seed}", f"sim.duration_s={job.duration_s:g}", "methods=wls,wls_nc", *job.overrides]
    return load_config(CONFIG_DIR / f"sim_{job.preset}.yaml", over)


def run_job(job: SweepJob) -> JobResult:
    """Simulate, scan once, perceive every level, correct (paper eq. 7-9), solve WLS, evaluate."""
    from dataclasses import replace

    from fgnlos.drives.sim import keep_correction_in_band, load_sim
    from fgnlos.evaluation.metrics import errors_against_truth
    from fgnlos.methods import parse_method
    from fgnlos.run import solve_drive, solve_method, validate_config
    from fgnlos.sim.drive import measured_heading
    from fgnlos.sim.params import SimParams

    t0 = time.perf_counter()
    cfg = _job_config(job)
    plan = validate_config(cfg)
    sp = SimParams.from_dict(cfg.get("sim") or {})
    drive = load_sim(cfg, set(), progress=False)
    sim, table, wls = drive.source, drive.table, drive.wls
    levels = (0.0, *job.levels)
    if job.study == "table-7":
        headings = [measured_heading(sim.heading_rad, lv, sp.seed) for lv in levels]
        heights = [sim.city.height_list(0.0, sp.seed)] * len(levels)
    elif job.study == "table-6":
        headings = [measured_heading(sim.heading_rad, 0.0, sp.seed)] * len(levels)
        heights = [sim.city.height_list(lv, sp.seed) for lv in levels]
    elif job.study == "tables-4-5":
        headings, heights = [sim.heading_meas_rad], [sim.height_list]
    else:
        raise ConfigError("study", f"unknown study {job.study!r}")
    facade_sets = perceive_levels(sim, wls, cfg, headings, heights)

    def err(sol):
        return errors_against_truth(sol, sim.truth, 0.05).err_h_m

    errs = {"wls": err(wls)}
    rows = table.usable
    detected = []
    band_rows, band_sats = {}, {}
    nc = parse_method("wls_nc")
    for lv, fac in zip(levels, facade_sets):
        level_drive = replace(drive, facades=lambda d, progress=True, fac=fac: fac, facade_source="sim")
        sols, applied, _, _ = solve_drive(plan, level_drive, progress=False)
        a = applied["paper"]
        detected.append(a.table.nlos.flag[rows].copy())
        errs["wls_nc" if lv == 0.0 else f"wls_nc@{lv:g}"] = err(sols[1])
        if job.study == "tables-4-5":
            for lo, hi in BANDS_DEG:
                key = f"band_{lo:g}_{hi:g}"
                tb = keep_correction_in_band(a, table, np.deg2rad(lo), np.deg2rad(hi))
                errs[key] = err(solve_method(nc, level_drive, tb, cfg))
                in_band = a.corrected & (table.elev_rad >= np.deg2rad(lo)) & (table.elev_rad < np.deg2rad(hi))
                band_rows[key] = int(in_band.sum())
                band_sats[key] = sorted(set(table.sat[in_band].tolist()))
    return JobResult(job, sim.n_epochs, errs, levels, detected, sim.labels.kind[rows] != 0,
                     table.epoch_idx[rows], band_rows, band_sats, time.perf_counter() - t0)


def perceive_levels(sim, wls, cfg: dict, headings_rad: list, height_lists: list) -> list[list]:
    """Facades per epoch for each (measured heading, height list) level, by the presets' own chain.

    The chain is :func:`fgnlos.drives.sim.perceive_drive`'s: heights looked up at
    ``lidar.prior`` ('wls' or the smoothed 'window' fix), Algorithms 1-2 on the
    scan nearest each epoch (none within ``lidar.max_age_s``: no frame), and with
    ``lidar.map_s`` > 0 the facade map posed by the odometer and the level's
    heading. A level's heading is the INS yaw everywhere the drive uses one
    (perception, the window prior's dead-reckoned step, the map's pose), and its
    height list is the one Algorithm 2 reads, so a level differs from level 0
    only in the noise the study adds. With ``lidar.heading_filter`` (default 'lidar+doppler',
    :data:`fgnlos.drives.sim.HEADING_FILTERS`) a level whose INS yaw the scans show
    noisy is perceived again with the heading smoothed from that yaw and the scans
    (:mod:`fgnlos.lidar.heading_filter`), which then stands for the INS yaw everywhere
    above. Each scan is generated once per pass.
    """
    import copy

    from fgnlos.drives.sim import _height_priors, perception_settings, sim_doppler_course, smoothed_heading, window_fix
    from fgnlos.lidar.heading_filter import turn_frames
    from fgnlos.lidar.workers import nearest_frames
    from fgnlos.gnss.geometry import ecef_to_geodetic_rad
    from fgnlos.lidar.heights import PointHeightList
    from fgnlos.lidar.perception import detect_facades
    from fgnlos.lidar.transform import SensorPose
    from fgnlos.lidar.types import Facades
    from fgnlos.nlos.facade_map import map_facades

    if len(headings_rad) != len(height_lists):
        raise ValueError("perceive_levels: one heading series per height list")
    st = perception_settings(cfg.get("lidar") or {})
    if st.source != "scan":
        raise ConfigError("lidar.source", f"the sweeps perturb perception, which needs 'scan', got {st.source!r}")
    if st.heading not in ("estimate", "ins"):
        raise ConfigError("lidar.heading", f"the sweeps perturb the INS yaw, which needs 'estimate' or 'ins', "
                                           f"got {st.heading!r}")
    views = []
    for h, hl in zip(headings_rad, height_lists):
        v = copy.copy(sim)  # the drive as its level sees it: same scans and truth, the level's yaw and heights
        v.heading_meas_rad, v.height_list = np.asarray(h, float), hl
        views.append(v)
    win = window_fix(sim, wls, cfg) if st.prior == "window" else None
    lists = [PointHeightList(np.asarray(la), np.asarray(lo), np.asarray(h)) for _, la, lo, h in height_lists]
    k_scan, has_frame = nearest_frames(sim.lidar_times_s, sim.epoch_time_s, st.max_age_s)

    def priors_of(headings: list) -> list:
        by_heading = {}
        for hd in headings:
            key = hd.tobytes() if st.prior == "window" else b""
            if key not in by_heading:
                by_heading[key] = _height_priors(sim, wls, cfg, st.prior, st.mparams, hd, win)
        return [by_heading[hd.tobytes() if st.prior == "window" else b""] for hd in headings]

    def detect(headings: list, which: list) -> list:
        """Frames of the levels ``which`` (others None) with their headings and dead-reckoned priors."""
        pri = priors_of([headings[i] for i in which])
        out = [[None] * sim.n_epochs if i in which else None for i in range(len(views))]
        for k in np.flatnonzero(has_frame):
            scan = sim.lidar_scan(int(k_scan[k]))
            for i, pr in zip(which, pri):
                la, lo, hh = ecef_to_geodetic_rad(pr[k])
                llh = (float(np.degrees(la)), float(np.degrees(lo)), float(hh))
                pose = SensorPose(heading_rad=float(headings[i][k]), body_T_lidar=sim.body_T_lidar)
                out[i][int(k)], _, _ = detect_facades(scan, st.params, pose=pose, height_list=lists[i], receiver_llh=llh)
        return out

    headings = [v.heading_meas_rad for v in views]
    out = detect(headings, list(range(len(views))))
    # lidar.heading_filter: a level whose smoother corrects its INS yaw is detected again with the
    # smoothed heading ('lidar') or has its frames turned to it ('rotate'); that heading poses its map
    redo = []
    memo: dict = {}

    def course():
        if "c" not in memo:
            memo["c"] = sim_doppler_course(sim, wls, cfg)
        return memo["c"]

    for i, frames in enumerate(out):
        res = smoothed_heading(frames, headings[i], st, None, course)
        if res is None or not res.applied:
            continue
        if st.heading_filter == "rotate":
            out[i] = turn_frames(frames, headings[i], res.heading_rad)
        else:
            redo.append(i)
        headings[i] = res.heading_rad
    if redo:
        for i, frames in enumerate(detect(headings, redo)):
            if frames is not None:
                out[i] = frames
    if st.map_s > 0:
        out = [map_facades([Facades.empty() if f is None else f for f in frames], sim.epoch_time_s, sim.speed_mps,
                           hd, st.mparams, sim.params.seed) for frames, hd in zip(out, headings)]
    return out


def plan_jobs(study: str, trials: int, duration_s: float, seed0: int = 1, overrides: tuple = ()) -> list[SweepJob]:
    """The jobs of one study (or 'all'), heaviest first."""
    if study == "all":
        return [j for s in ("table-7", "table-6", "tables-4-5") for j in plan_jobs(s, trials, duration_s, seed0, overrides)]
    seeds = range(seed0, seed0 + trials)
    if study == "tables-4-5":
        return [SweepJob(study, p, s, duration_s, (), overrides) for p in ("canyon1", "canyon2") for s in seeds]
    if study == "table-6":
        return [SweepJob(study, TABLE6_PRESET, s, duration_s, HEIGHT_NOISE_M, overrides) for s in seeds]
    if study == "table-7":
        return [SweepJob(study, TABLE7_PRESET, s, duration_s, YAW_NOISE_DEG, overrides) for s in seeds]
    raise ConfigError("study", f"must be one of {', '.join(STUDIES)} or all, got {study!r}")


def trial_ps(results: list[JobResult]) -> list[dict]:
    """Per noise level: P_s against the noise-free detection (module doc) of each trial [%].

    One value per job (seed), the mean over its epochs with N_label > 0 (NaN when
    it has none), and over the trials their mean, sample std and standard error
    std / sqrt(n): the spread a table's pooled P_s carries from the few satellite
    tracks of a short drive.
    """
    from fgnlos.sim.sweep_tables import recall_per_epoch

    out = []
    for i, lv in enumerate(results[0].levels):
        per = []
        for r in results:
            ps = recall_per_epoch(r.detected[i], r.detected[0], r.epoch_idx, r.n_epochs)
            per.append(100.0 * float(np.mean(ps)) if len(ps) else float("nan"))
        v = np.asarray(per)[np.isfinite(per)]
        std = float(np.std(v, ddof=1)) if len(v) > 1 else float("nan")
        out.append({"level": float(lv), "seeds": [int(r.job.seed) for r in results], "ps_pct": per,
                    "mean_pct": float(np.mean(v)) if len(v) else float("nan"), "std_pct": std,
                    "se_pct": std / np.sqrt(len(v)) if len(v) > 1 else float("nan")})
    return out


def trial_ps_markdown(rows: list[dict], paper: dict) -> str:
    """The per-trial P_s of :func:`trial_ps` as a markdown table, with the paper's mean P_s beside."""
    f = lambda x: "-" if not np.isfinite(x) else f"{x:.2f}"  # noqa: E731
    seeds = ", ".join(str(s) for s in rows[0]["seeds"])
    md = [f"P_s vs own noise-free detection per trial (seeds {seeds}) [%]\n",
          "| level | per trial | mean of trials | std | standard error | paper |", "|---|---|---|---|---|---|"]
    for r in rows[1:]:
        p = paper.get(r["level"])
        md.append(f"| {r['level']:g} | {' '.join(f(x) for x in r['ps_pct'])} | {f(r['mean_pct'])} | {f(r['std_pct'])} "
                  f"| {f(r['se_pct'])} | {p[0] if p else '-'} |")
    return "\n".join(md) + "\n\n"


def _json_row(row: dict) -> dict:
    """A :func:`trial_ps` row for JSON: floats rounded to 4 decimals, NaN as null."""
    def num(x):
        return round(float(x), 4) if np.isfinite(x) else None

    return {k: ([num(x) for x in v] if k == "ps_pct" else num(v) if isinstance(v, float) else v) for k, v in row.items()}


def run_jobs(jobs: list[SweepJob], workers: int = 2) -> list[JobResult]:
    """Run jobs in ``workers`` processes (1: in this process); results in job order."""
    if workers <= 1 or len(jobs) <= 1:
        return [run_job(j) for j in jobs]
    with ProcessPoolExecutor(max_workers=min(workers, len(jobs))) as ex:
        return list(ex.map(run_job, jobs))


def run_sweep(study: str, out_dir, trials: int | None = None, workers: int = 2, quick: bool = False,
              duration_s: float | None = None, seed0: int = 1, overrides: tuple = ()) -> dict:
    """Run a study (or 'all'), write its CSV/markdown tables into ``out_dir``; returns {study: markdown}."""
    from fgnlos.sim import sweep_tables as st

    size = QUICK if quick else DEFAULTS
    trials = int(size["trials"] if trials is None else trials)
    if trials < 1:
        raise ConfigError("--trials", f"must be >= 1, got {trials}")
    if workers < 1:
        raise ConfigError("--workers", f"must be >= 1, got {workers}")
    duration_s = float(size["duration_s"] if duration_s is None else duration_s)
    overrides = tuple(size.get("overrides", ())) + tuple(overrides)
    jobs = plan_jobs(study, trials, duration_s, seed0, overrides)
    t0 = time.perf_counter()
    results = run_jobs(jobs, workers)
    wall = time.perf_counter() - t0
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    md, per_trial = {}, {}
    for s in STUDIES:
        rs = [r for r in results if r.job.study == s]
        if not rs:
            continue
        rows, text = st.STUDY_TABLES[s](rs)
        if s in ("table-6", "table-7"):
            per_trial[s] = trial_ps(rs)
            text += trial_ps_markdown(per_trial[s], st.PAPER_T6 if s == "table-6" else st.PAPER_T7)
        stem = s.replace("-", "_")
        st.write_csv(out / f"{stem}.csv", rows)
        (out / f"{stem}.md").write_text(text)
        md[s] = text
    info = {"study": study, "trials": trials, "duration_s": duration_s, "seeds": list(range(seed0, seed0 + trials)),
            "overrides": list(overrides), "workers": workers, "wall_s": round(wall, 2),
            "jobs": [{"study": r.job.study, "preset": r.job.preset, "seed": r.job.seed, "epochs": r.n_epochs,
                      "wall_s": round(r.wall_s, 2)} for r in results],
            "ps_by_trial": {k: [_json_row(r) for r in v] for k, v in per_trial.items()}}
    # wall times vary run to run: kept out of the tables so those are byte-identical for the same seeds
    (out / "sweep_run.json").write_text(json.dumps(info, indent=1) + "\n")
    return md


def add_parser(subparsers) -> argparse.ArgumentParser:
    p = subparsers.add_parser("sweep", help="the paper's sensitivity studies (Tables 4-7) on simulated drives")
    p.add_argument("study", choices=[*STUDIES, "all"], help="which table(s)")
    p.add_argument("--trials", type=int, default=None,
                   help=f"seeds per canyon (default {DEFAULTS['trials']}, --quick {QUICK['trials']})")
    p.add_argument("--workers", type=int, default=2, help="worker processes (default 2)")
    p.add_argument("--out", default="runs/sweep", help="output folder (default runs/sweep)")
    p.add_argument("--quick", action="store_true", help="tiny drives and a coarse LiDAR (seconds; for tests)")
    p.add_argument("--duration-s", type=float, default=None,
                   help=f"drive length [s] (default {DEFAULTS['duration_s']:g}, --quick {QUICK['duration_s']:g})")
    p.add_argument("--seed", type=int, default=1, help="first seed (trials use seed, seed+1, ...)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="config override for every drive, e.g. sim.nav=a.19n,b.19b")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    if args.seed < 0:
        raise ConfigError("--seed", f"must be >= 0, got {args.seed}")
    if args.duration_s is not None and not 2.0 <= args.duration_s <= 7200.0:
        raise ConfigError("--duration-s", f"must be in [2, 7200] s, got {args.duration_s:g}")
    md = run_sweep(args.study, args.out, args.trials, args.workers, args.quick, args.duration_s, args.seed,
                   tuple(args.set))
    for text in md.values():
        print(text)
    print(f"outputs in {args.out}/ (*.csv, *.md, sweep_run.json)")
    return 0
