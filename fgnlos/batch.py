"""``fgnlos batch``: many configs / drives / seeds into one comparison table.

Each job is ``(config, --set overrides)``; it runs :func:`fgnlos.pipeline.run_config`
without writing a run folder and returns its ``metrics.json`` dict. Jobs run
in local worker processes (``--workers N``, default 1 = in this process), or
on a Dask distributed cluster (``--dask ADDRESS`` or ``--dask local`` for a
``LocalCluster`` of ``--workers`` processes). The table is the same whatever
runs it: rows are sorted by job order then method, and every job is
deterministic (simulated drives are seeded).
"""

from __future__ import annotations

import csv
import io
import logging
from dataclasses import dataclass
from pathlib import Path

from fgnlos.errors import ConfigError, FgnlosError

log = logging.getLogger(__name__)

TABLE_COLUMNS = ["job", "config", "overrides", "dataset", "method", "epochs_truth", "epochs_solved", "availability",
                 "h_mean_m", "h_rmse_m", "h_p95_m", "d3_rmse_m", "up_mean_m"]


@dataclass(frozen=True)
class Job:
    config: str
    overrides: tuple[str, ...] = ()


def run_job(job: Job) -> dict:
    """Run one job in this process and return its metrics (no files written)."""
    from fgnlos.config import load_config
    from fgnlos.pipeline import run_config

    cfg = load_config(job.config, list(job.overrides))
    return run_config(cfg, None, progress=False).metrics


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
        from dask.distributed import Client, LocalCluster
    except ImportError:
        raise ConfigError("--dask", "needs the dask[distributed] package (pip install 'dask[distributed]')") from None
    if address == "local":
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
        return Client(cluster), cluster
    try:
        return Client(address, timeout="5s"), None
    except (OSError, TimeoutError) as err:
        raise ConfigError("--dask", f"no Dask scheduler answers at {address} ({type(err).__name__}); start one or use --dask local") from None


def run_jobs(jobs: list[Job], workers: int = 1, dask: str | None = None, progress: bool = True) -> list[dict]:
    """Metrics of every job, in job order."""
    from tqdm import tqdm

    if workers < 1:
        raise ConfigError("--workers", f"must be at least 1, got {workers}")
    bar = tqdm(total=len(jobs), desc="jobs", disable=not progress, delay=2.0)
    try:
        if dask:
            client, cluster = _dask_client(dask, workers)
            try:
                futures = client.map(run_job, jobs, pure=False)
                out = []
                for f in futures:
                    out.append(f.result())
                    bar.update()
                return out
            finally:
                client.close()
                if cluster is not None:
                    cluster.close()
        if workers == 1:
            out = []
            for j in jobs:
                out.append(run_job(j))
                bar.update()
            return out
        import multiprocessing as mp
        from concurrent.futures import ProcessPoolExecutor

        # spawn: GTSAM/Open3D state must not be forked mid-run
        with ProcessPoolExecutor(max_workers=workers, mp_context=mp.get_context("spawn")) as ex:
            out = []
            for m in ex.map(run_job, jobs):
                out.append(m)
                bar.update()
            return out
    finally:
        bar.close()


def comparison_rows(jobs: list[Job], metrics: list[dict]) -> list[dict]:
    """One row per (job, method), columns :data:`TABLE_COLUMNS`."""
    rows = []
    for i, (job, m) in enumerate(zip(jobs, metrics)):
        for name, v in m["methods"].items():
            row = {"job": i, "config": job.config, "overrides": " ".join(job.overrides), "dataset": m.get("dataset", ""),
                   "method": name, "epochs_truth": m.get("epochs_truth", 0)}
            row.update({k: v.get(k) for k in TABLE_COLUMNS[6:]})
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
    p.add_argument("--out", default="runs/batch", help="folder for batch.csv (default runs/batch)")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress bar")
    p.set_defaults(func=run)
    return p


def run(args) -> int:
    from fgnlos.evaluation.outputs import atomic_write_text

    jobs = expand_jobs(args.configs, args.set, args.seeds)
    log.info("%d jobs, %d workers%s", len(jobs), args.workers, f", dask {args.dask}" if args.dask else "")
    metrics = run_jobs(jobs, args.workers, args.dask, progress=not args.quiet)
    rows = comparison_rows(jobs, metrics)
    out = Path(args.out)
    atomic_write_text(out / "batch.csv", table_csv(rows))
    print(summary_text(rows))
    print(f"{len(jobs)} jobs; table in {out / 'batch.csv'}")
    return 0


__all__ = ["Job", "run_job", "expand_jobs", "run_jobs", "comparison_rows", "table_csv", "FgnlosError"]
