"""The LiDAR+map facade provider of a simulated drive: the drive-level glue of :mod:`fgnlos.nlos.lidar_map`.

It perceives the drive's scans (:mod:`fgnlos.lidar.workers`), keeps them in the
facade map, and hands them with the window priors and the odometer's dead
reckoning to :func:`fgnlos.nlos.lidar_map.combine`, which registers them to the
building map and completes them. It lives in ``drives`` because it reads the
simulated drive (scans, odometer, the city as a map); ``nlos`` stays below it.
"""

from __future__ import annotations

import time

import numpy as np

from fgnlos.lidar.types import Facades
from fgnlos.nlos.lidar_map import (LIDAR_MAP_STATUS, SIM_MAP, LidarMapResult, combine, lidar_map_params,
                                   map_height_list)


def sim_building_map(cfg: dict, sim):
    """The BuildingMap of a simulated drive's LiDAR+map source and the ground/antenna heights in its frame.

    ``map.buildings: sim``: the city's own GeoJSON export, exact or (``map.sim_noise:
    realistic``) with :func:`fgnlos.maps.noise.noisy_geojson` from the drive's seed;
    ellipsoidal heights over the simulated street level. Otherwise the named files.
    """
    import tempfile
    from pathlib import Path

    from fgnlos.maps import load_building_map
    from fgnlos.maps.noise import noisy_geojson

    m = cfg.get("map") or {}
    sp = sim.params
    files = m["buildings"] if isinstance(m["buildings"], list) else str(m["buildings"]).split(",")
    if [str(f).strip() for f in files] == [SIM_MAP]:
        with tempfile.TemporaryDirectory() as tmp:
            path = sim.city.write_geojson(Path(tmp) / "city.geojson")
            if m.get("sim_noise", "exact") == "realistic":
                path = noisy_geojson(path, Path(tmp) / "city_noisy.geojson", int(sp.seed))
            bmap = load_building_map(path, "ellipsoid", float(sp.origin_height_m))
            bmap.sources = [f"sim:{m.get('sim_noise', 'exact')}"]
        return bmap, float(sp.origin_height_m)
    from fgnlos.nlos.map_methods import facade_map

    bmap = facade_map(cfg)
    grounds = [b.ground_h_m for b in bmap.buildings if b.ground_h_m is not None]
    return bmap, float(np.median(grounds)) if grounds else float(sp.origin_height_m)


def sim_provider(sim, cfg: dict, drive):
    """``drive.facades`` of a simulated drive with ``lidar.source: scan`` and ``map.buildings`` (module doc).

    A map that does not reach the drive (no building within ``max_range_m`` of any
    fix): one warning, today's LiDAR-only facades, ``drive.facade_status`` set.
    """

    def provide(d, progress: bool = True):
        from fgnlos.gnss.geometry import ecef_to_geodetic_rad
        from fgnlos.lidar.workers import nearest_frames, perceive_frames
        from fgnlos.nlos.facade_map import map_facades

        from .sim import _height_priors, perceive_drive, perception_settings, sim_heading_rad

        bmap, ground_m = sim_building_map(cfg, sim)
        p = lidar_map_params(cfg, sim.params.antenna_height_m)
        fixes = d.wls.pos_ecef_m[np.all(np.isfinite(d.wls.pos_ecef_m), axis=1)]
        if not (len(fixes) and bmap.covers(fixes, p.max_range_m).any()):
            msg = (f"{', '.join(bmap.sources)}: the building map does not reach the drive (no building within "
                   f"{p.max_range_m:g} m of any fix); the NLOS methods use the LiDAR facades alone")
            print(f"warning: {msg}")
            d.warnings.append(msg)
            d.facade_source, d.facade_status = "sim", LIDAR_MAP_STATUS  # the LiDAR-only provider's name
            return perceive_drive(sim, d.wls, cfg, progress)[0]
        st = perception_settings(cfg.get("lidar") or {})
        heights = map_height_list(bmap)
        priors = _height_priors(sim, d.wls, cfg, st.prior, st.mparams)
        heading = sim_heading_rad(sim, d.wls, st.heading)
        k_scan, has_frame = nearest_frames(sim.lidar_times_s, sim.epoch_time_s, st.max_age_s)
        epochs = np.flatnonzero(has_frame)
        jobs = []
        for k in epochs:
            la, lo, hh = ecef_to_geodetic_rad(priors[k])
            jobs.append((int(k_scan[k]), float(heading[k]), (float(np.degrees(la)), float(np.degrees(lo)), float(hh))))
        # scanned heights here: the map's are looked up at the aligned position (extend_heights)
        res = perceive_frames(sim.lidar_scan, sim.body_T_lidar, jobs, st.params, None, st.workers, progress)
        frames: list = [None] * sim.n_epochs
        for k, fac in zip(epochs, res):
            frames[int(k)] = fac
        if st.map_s > 0:
            frames = [Facades.empty() if f is None else f for f in frames]
            frames = map_facades(frames, sim.epoch_time_s, sim.speed_mps, sim.heading_meas_rad, st.mparams, sim.params.seed)
        from fgnlos.nlos.facade_map import dead_reckon, noisy_odometer

        mp = st.mparams
        v = noisy_odometer(sim.speed_mps, sim.params.seed, mp.odo_scale_sigma, mp.odo_white_sigma_mps, mp.odo_seed)
        dr = dead_reckon(sim.epoch_time_s, v, sim.heading_meas_rad)
        t0 = time.process_time()
        r = combine(frames, priors, bmap, p, ground_m + p.antenna_height_m, dr, heights)
        combine_s = time.process_time() - t0
        d.facade_info = {"map": bmap.sources, "n_buildings": len(bmap.buildings), **r.summary(),
                         "combine_ms_per_epoch": round(1e3 * combine_s / max(len(epochs), 1), 3)}
        d.facade_info["aligned_error_m"] = _aligned_error(r, priors, sim, bmap)
        return r.facades

    return provide


def _aligned_error(r: LidarMapResult, priors_ecef_m, sim, bmap) -> dict:
    """Median horizontal error [m] of the prior and of the aligned position against the truth (evaluation only)."""
    ok = np.isfinite(r.aligned_ecef_m[:, 0])
    if not ok.any():
        return {}
    t = bmap.enu(sim.pos_ecef_m[ok])[:, :2]
    a = bmap.enu(r.aligned_ecef_m[ok])[:, :2]
    pr = bmap.enu(priors_ecef_m[ok])[:, :2]
    return {"prior_median_m": round(float(np.median(np.linalg.norm(pr - t, axis=1))), 3),
            "aligned_median_m": round(float(np.median(np.linalg.norm(a - t, axis=1))), 3)}
