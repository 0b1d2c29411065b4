"""``fgnlos batch``: many configs / drives / seeds into one comparison table.

Each job is ``(config, --set overrides)``. Every job's config is loaded and
validated (:func:`fgnlos.run.validate_config`) before the first job starts,
so a typo in the tenth config stops the batch at once with one line. Jobs
then run in local worker processes (``--workers N``, default 1 = in this
process), or on a Dask distributed cluster (``--dask ADDRESS`` or
``--dask local`` for a ``LocalCluster`` of ``--workers`` processes). Each
job writes its run folder ``OUT/jobs/<config stem>-<hash of config and
overrides>/`` (figures only with ``--figures``; ``metrics.json`` last, so
its presence means the job completed) and ``OUT/batch.csv`` is rewritten
after each job. A job that fails at run time (an error, or a worker process
that dies) gets one row with ``status`` ``failed`` and the error; the other
jobs complete and are kept, and the exit status is 1. ``--resume`` skips the
jobs whose ``metrics.json`` exists. The table is the same whatever runs it:
rows are sorted by job order then method, and every job is deterministic
(simulated drives are seeded).
"""

from __future__ import annotations

import csv
import hashlib
import io
import json
import logging
from dataclasses import dataclass
from pathlib import Path

from fgnlos.errors import ConfigError, FgnlosError

log = logging.getLogger(__name__)

TABLE_COLUMNS = ["job", "config", "overrides", "dataset", "method", "epochs_truth", "epochs_solved", "availability",
                 "h_mean_m", "h_rmse_m", "h_p95_m", "d3_rmse_m", "up_mean_m", "status", "error"]
METRIC_COLUMNS = TABLE_COLUMNS[6:13]


@dataclass(frozen=True)
class Job:
    config: str
    overrides: tuple[str, ...] = ()

    @property
    def key(self) -> str:
        """The job's folder name: config stem plus a hash of the config path and overrides (stable across runs)."""
        h = hashlib.sha1(json.dumps([str(Path(self.config).resolve()), list(self.overrides)]).encode()).hexdigest()[:10]
        return f"{Path(self.config).stem}-{h}"


def job_config(job: Job) -> dict:
    from fgnlos.config import load_config

    return load_config(job.config, list(job.overrides))


def validate_jobs(jobs: list[Job]) -> list[str]:
    """Load and check every job's config before any job runs; the first bad one raises naming its file."""
    from fgnlos.run import validate_config

    warnings: list[str] = []
    for job in jobs:
        try:
            plan = validate_config(job_config(job))
        except ConfigError as err:
            raise ConfigError(err.key, err.message, err.source or job.config) from None
        warnings += [f"{job.config}: {w}" for w in plan.warnings if f"{job.config}: {w}" not in warnings]
    return warnings


def run_job(job: Job, out_dir: str | None = None, figures: bool = False) -> dict:
    """Run one job in this process -> its metrics, or ``{"error": one line}`` when it fails.

    With ``out_dir`` the job's run folder is ``out_dir/jobs/<job.key>``.
    """
    from fgnlos.pipeline import run_config

    try:
        cfg = job_config(job)
        cfg["output"]["figures"] = bool(figures and cfg["output"]["figures"])
        folder = None if out_dir is None else Path(out_dir) / "jobs" / job.key
        return run_config(cfg, folder, progress=False).metrics
    except FgnlosError as err:
        return {"error": str(err)}
    except Exception as err:  # a bug in one job must not lose the others: its row says what happened
        return {"error": f"{type(err).__name__}: {str(err).splitlines()[0] if str(err) else ''}"}


def expand_jobs(configs: list[str], overrides: list[str] | None = None, seeds: str | None = None) -> list[Job]:
    """Configs x seeds (``'1-20'`` or ``'1,5,9'`` -> ``sim.seed=...``), each with the common overrides."""
    base = tuple(overrides or ())
    if not configs:
        raise ConfigError("configs", "no config given")
    seed_list: list[int | None] = [None]
    if seeds:
        try:
            seed_list = []
            for part in seeds.split(","):
                a, _, b = part.partition("-")
                seed_list += list(range(int(a), int(b) + 1)) if b else [int(a)]
        except ValueError:
            raise ConfigError("--seeds", f"expected e.g. 1-20 or 1,2,5, got {seeds!r}") from None
    jobs = []
    for c in configs:
        if not Path(c).exists():
            from fgnlos.errors import InputError

            raise InputError(c, "config file does not exist")
        for s in seed_list:
            jobs.append(Job(str(c), base + (() if s is None else (f"sim.seed={s}",))))
    return jobs


def _dask_client(address: str, workers: int):
    try:
        import dask
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--dask", "needs the dask[distributed] package (pip install 'dask[distributed]')") from None
    if address == "local":
        # a job whose worker dies is retried once on a fresh worker, then reported as failed
        with dask.config.set({"distributed.scheduler.allowed-failures": 1}):
            cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(address, timeout="5s"), None
    except (OSError, TimeoutError) as err:
        raise ConfigError("--dask", f"no Dask scheduler answers at {address} ({type(err).__name__}); start one or use --dask local") from None


def _died(err: BaseException) -> dict:
    return {"error": f"the worker process running this job died ({type(err).__name__}: {str(err).splitlines()[0] if str(err) else 'no message'})"}


def completed_metrics(out_dir, job: Job) -> dict | None:
    """The metrics of a job whose run folder is complete (``metrics.json`` is written last), else None."""
    p = Path(out_dir) / "jobs" / job.key / "metrics.json"
    if not p.exists():
        return None
    try:
        return json.loads(p.read_text())
    except (OSError, ValueError):
        return None


def run_jobs(jobs: list[Job], workers: int = 1, dask: str | None = None, progress: bool = True, out_dir=None,
             resume: bool = False, figures: bool = False, on_done=None, runner=None) -> list[dict]:
    """Metrics (or ``{"error": ...}``) of every job, in job order.

    ``on_done(results)`` is called after each job with the results so far
    (None where pending). ``resume`` takes the metrics of jobs already
    complete in ``out_dir``. ``runner`` replaces :func:`run_job` (tests).
    """
    from functools import partial

    from fgnlos.progress import progress_bar

    if workers < 1:
        raise ConfigError("--workers", f"must be at least 1, got {workers}")
    fn = partial(runner or run_job, out_dir=None if out_dir is None else str(out_dir), figures=figures)
    results: list[dict | None] = [None] * len(jobs)
    if resume and out_dir is not None:
        for i, j in enumerate(jobs):
            results[i] = completed_metrics(out_dir, j)
        log.info("resume: %d of %d jobs already complete", sum(r is not None for r in results), len(jobs))
    todo = [i for i, r in enumerate(results) if r is None]
    bar = progress_bar(total=len(todo), desc="jobs", disable=not progress, delay=2.0)

    def done(i, r):
        results[i] = r
        bar.update()
        if on_done is not None:
            on_done(results)

    try:
        if dask:
            from dask.distributed import as_completed

            client, cluster = _dask_client(dask, workers)
            try:
                futures = {client.submit(fn, jobs[i], pure=False): i for i in todo}
                for f in as_completed(futures):
                    try:
                        r = f.result()
                    except Exception as err:  # KilledWorker: the job's worker died (retried once)
                        r = _died(err)
                    done(futures[f], r)
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
        elif workers == 1:
            for i in todo:
                done(i, fn(jobs[i]))
        else:
            _run_pool(fn, jobs, todo, workers, done)
    finally:
        bar.close()
    return results


def _run_pool(fn, jobs, todo, workers, done):
    """Local worker processes; a worker that dies breaks its pool, so the unfinished jobs are re-run one per pool."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor
    from concurrent.futures.process import BrokenProcessPool

    ctx = mp.get_context("spawn")  # spawn: GTSAM/Open3D state must not be forked mid-run
    broken = []
    with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as ex:
        futures = [(i, ex.submit(fn, jobs[i])) for i in todo]
        for i, f in futures:
            try:
                done(i, f.result())
            except BrokenProcessPool:
                broken.append(i)
    for i in broken:  # alone in its own pool, a job that kills its worker is identified
        with ProcessPoolExecutor(max_workers=1, mp_context=ctx) as ex:
            try:
                done(i, ex.submit(fn, jobs[i]).result())
            except BrokenProcessPool as err:
                done(i, _died(err))


def comparison_rows(jobs: list[Job], metrics: list[dict]) -> list[dict]:
    """One row per (job, method), columns :data:`TABLE_COLUMNS`; a failed job is one row with its error."""
    rows = []
    for i, (job, m) in enumerate(zip(jobs, metrics)):
        base = {"job": i, "config": job.config, "overrides": " ".join(job.overrides)}
        if m is None:
            continue
        if "error" in m:
            rows.append({**base, "dataset": "", "method": "", "status": "failed", "error": m["error"]})
            continue
        for name, v in m["methods"].items():
            row = {**base, "dataset": m.get("dataset", ""), "method": name, "epochs_truth": m.get("epochs_truth", 0)}
            row.update({k: v.get(k) for k in METRIC_COLUMNS})
            row.update(status="ok", error="")
            rows.append(row)
    return rows


def table_csv(rows: list[dict]) -> str:
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=TABLE_COLUMNS, lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    return buf.getvalue()


def summary_text(rows: list[dict]) -> str:
    """Mean over jobs of each method's horizontal RMSE / p95 and availability."""
    import numpy as np

    by: dict[str, list[dict]] = {}
    for r in rows:
        if r.get("status") == "failed":
            continue
        by.setdefault(r["method"], []).append(r)
    lines = [f"{'method':<28}{'jobs':>6}{'2D RMSE mean':>14}{'2D p95 mean':>13}{'avail mean':>12}"]
    for name, rs in by.items():
        def mean(k):
            v = [r[k] for r in rs if r.get(k) is not None]
            return float(np.mean(v)) if v else float("nan")

        lines.append(f"{name:<28}{len(rs):>6}{mean('h_rmse_m'):>14.2f}{mean('h_p95_m'):>13.2f}{mean('availability'):>12.1%}")
    return "\n".join(lines)


def add_parser(sub):
    p = sub.add_parser("batch", help="run many configs/drives/seeds into one comparison table")
    p.add_argument("configs", nargs="+", help="YAML configs")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override for every job")
    p.add_argument("--seeds", help="simulated drives: run each config for these sim.seed values (1-20 or 1,2,5)")
    p.add_argument("--workers", type=int, default=1, help="local worker processes (default 1)")
    p.add_argument("--dask", metavar="ADDRESS", help="run on a Dask scheduler (tcp://host:8786) or 'local' (LocalCluster of --workers)")
    p.add_argument("--out", default="runs/batch", help="folder for batch.csv and jobs/ (default runs/batch)")
    p.add_argument("--resume", action="store_true", help="skip the jobs whose run folder in OUT/jobs/ is complete")
    p.add_argument("--figures", action="store_true", help="write each job's figures (default: tables only)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from fgnlos.evaluation.outputs import atomic_write_text

    jobs = expand_jobs(args.configs, args.set, args.seeds)
    for w in validate_jobs(jobs):
        print(f"warning: {w}")
    out = Path(args.out)
    log.info("%d jobs, %d workers%s", len(jobs), args.workers, f", dask {args.dask}" if args.dask else "")

    def write_table(results):
        atomic_write_text(out / "batch.csv", table_csv(comparison_rows(jobs, results)))

    results = run_jobs(jobs, args.workers, args.dask, progress=not args.quiet, out_dir=out, resume=args.resume,
                       figures=args.figures, on_done=write_table)
    write_table(results)
    rows = comparison_rows(jobs, results)
    print(summary_text(rows))
    failed = [(i, r["error"]) for i, r in enumerate(results) if "error" in r]
    for i, e in failed:
        print(f"job {i} ({jobs[i].config} {' '.join(jobs[i].overrides)}) failed: {e}")
    print(f"{len(jobs) - len(failed)} of {len(jobs)} jobs complete; table in {out / 'batch.csv'}")
    return 1 if failed else 0


__all__ = ["Job", "run_job", "expand_jobs", "validate_jobs", "run_jobs", "comparison_rows", "table_csv", "FgnlosError"]
