"""Perception of many frames, in forked worker processes or in this one.

Frames are independent, so ``fn`` runs per job; with ``fork`` the workers
inherit what the caller put in its module-level state (frames, parameters,
height list), and only the small job tuples travel. Results come back in
job order.
"""

from __future__ import annotations


def map_frames(fn, jobs: list, workers: int = 1, progress: bool = False, desc: str = "perception") -> list:
    """``[fn(job) for job in jobs]``, in ``workers`` forked processes when more than one."""
    if int(workers) > 1 and len(jobs) > 1:
        import multiprocessing as mp

        with mp.get_context("fork").Pool(int(workers)) as pool:
            return pool.map(fn, jobs, chunksize=max(1, len(jobs) // (8 * int(workers))))
    from fgnlos.progress import progress_bar

    return [fn(j) for j in progress_bar(jobs, desc=desc, disable=not progress, leave=False)]
