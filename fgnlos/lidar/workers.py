"""Perception of many frames, in forked worker processes or in this one.

Frames are independent, so Algorithms 1-2 run per frame. With ``fork`` the
workers inherit the frame source, parameters and height list from module
state set before the pool starts; only the small job tuples travel. Results
come back in job order.
"""

from __future__ import annotations

_STATE: dict = {}  # set before the fork, read-only in the workers


def _perceive_job(job):
    """(frame index, heading [rad], receiver (lat_deg, lon_deg, h_m)) -> Facades of that frame."""
    from fgnlos.lidar.perception import detect_facades
    from fgnlos.lidar.transform import SensorPose

    k_frame, heading_rad, llh = job
    pose = SensorPose(heading_rad=float(heading_rad), body_T_lidar=_STATE["body_T_lidar"])
    fac, _, _ = detect_facades(_STATE["points"](int(k_frame)), _STATE["params"], pose=pose,
                               height_list=_STATE["heights"], receiver_llh=llh)
    return fac


def perceive_frames(points, body_T_lidar, jobs: list, params, height_list, workers: int = 1, progress: bool = False) -> list:
    """Facades per job; ``points(k)`` -> (N,3) sensor-frame points [m] of frame ``k``.

    ``workers`` > 1 runs the jobs in that many forked processes.
    """
    _STATE.update(points=points, body_T_lidar=body_T_lidar, params=params, heights=height_list)
    try:
        if int(workers) > 1 and len(jobs) > 1:
            import multiprocessing as mp

            with mp.get_context("fork").Pool(int(workers)) as pool:
                return pool.map(_perceive_job, jobs, chunksize=max(1, len(jobs) // (8 * int(workers))))
        from fgnlos.progress import progress_bar

        return [_perceive_job(j) for j in progress_bar(jobs, desc="perception", disable=not progress, leave=False)]
    finally:
        _STATE.clear()


def nearest_frames(frame_times_s, epoch_times_s, max_age_s: float):
    """Index of the frame nearest each epoch and whether it is within ``max_age_s``."""
    import numpy as np

    ft = np.asarray(frame_times_s, dtype=float)
    et = np.asarray(epoch_times_s, dtype=float)
    if len(ft) == 0:
        return np.zeros(len(et), int), np.zeros(len(et), bool)
    k = np.clip(np.searchsorted(ft, et), 1, max(len(ft) - 1, 1)) if len(ft) > 1 else np.zeros(len(et), int)
    if len(ft) > 1:
        k = np.where(np.abs(ft[k - 1] - et) <= np.abs(ft[k] - et), k - 1, k)
    return k, np.abs(ft[k] - et) <= max_age_s
