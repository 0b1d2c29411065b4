"""``simulate_drive``: a simulated urban-canyon drive with known NLOS truth.

Nothing here looks at what an estimator will do: the city, the sky, the
propagation and the errors are generated from the seed and the parameters,
and the truth is kept beside the measurements.

Frames: the city and the track live in the flat ENU frame at the origin
(the intersection); ECEF positions are exact transforms of it.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import pymap3d

from fgnlos.frames import ecef_R_enu
from fgnlos.gnss.constants import FREQ_B1I_HZ, FREQ_L1_HZ, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import elevation_azimuth, enu_to_ecef, geometric_range
from fgnlos.gnss.types import RangeTable, RangeTruth, Truth
from fgnlos.lidar.types import Facades

from . import lidar as _lidar
from .city import KIND_BUILDING, City, build_city
from .constellation import BUILTIN_SATS, NavSource, builtin_satellite_states, transmit_states
from .measurements import (cn0_los_dbhz, code_sigma_m, gauss_markov, iono_obliquity, receiver_clock_m,
                           tropo_mapping)
from .params import SimParams
from .propagation import KIND_LOS, KIND_LOST, PATH_KIND_NAMES, _occluded, _rays, _short, trace_epoch
from .trajectory import Trajectory, make_trajectory


@dataclass
class SimLabels:
    """Truth of every RangeTable row (same row order)."""

    kind: np.ndarray  # (n,) int8: 0 LOS, 1 NLOS single bounce, 2 NLOS double bounce, 3 diffracted
    reflector_id: np.ndarray  # (n,) face id of the bounce nearest the antenna / diffracting roof edge, -1
    reflector2_id: np.ndarray  # (n,) second face of a double bounce, -1
    delay_m: np.ndarray  # (n,) true extra path length [m], 0 for LOS
    loss_db: np.ndarray  # (n,) C/N0 loss of the path relative to LOS [dB]
    point_enu_m: np.ndarray  # (n,3) specular / diffraction point nearest the antenna, origin ENU [m]
    multipath_m: np.ndarray  # (n,) LOS multipath error [m]
    noise_m: np.ndarray  # (n,) code noise [m]
    atmosphere_m: np.ndarray  # (n,) residual iono + tropo [m]

    KIND_NAMES = PATH_KIND_NAMES


@dataclass
class SimDrive:
    params: SimParams
    origin_ecef_m: np.ndarray  # (3,)
    truth: Truth  # epochs, geodetic, heading
    pos_ecef_m: np.ndarray  # (n_epochs,3) antenna truth
    pos_enu_m: np.ndarray  # (n_epochs,3) antenna truth in the origin ENU frame
    heading_rad: np.ndarray  # (n_epochs,) truth, clockwise from north
    heading_meas_rad: np.ndarray  # (n_epochs,) heading with sim.noise.yaw_deg white noise (the INS yaw)
    speed_mps: np.ndarray  # (n_epochs,)
    ranges: RangeTable
    labels: SimLabels
    clock_m: dict  # system -> (n_epochs,) true c*dt [m]
    clock_info: dict
    city: City
    trajectory: Trajectory
    height_list: tuple  # (building ids, lat_deg, lon_deg, height_m) with sim.noise.building_height_m noise
    lidar_times_s: np.ndarray
    body_T_lidar: np.ndarray  # 4x4, body = antenna at the origin, x forward, y left, z up
    wall_s: float = 0.0
    height_list_paths: dict = field(default_factory=dict)

    @property
    def epoch_time_s(self) -> np.ndarray:
        return self.ranges.epoch_time_s

    @property
    def n_epochs(self) -> int:
        return len(self.ranges.epoch_time_s)

    # ----- LiDAR ------------------------------------------------------------------
    def lidar_pose(self, t_s: float):
        enu, heading, _ = self.trajectory.at(t_s)
        return enu[0] + self.body_T_lidar[:3, 3], float(heading[0])

    def lidar_scan(self, i: int) -> np.ndarray:
        """Scan ``i`` of ``lidar_times_s``: (N,3) float32 points in the sensor frame (reproducible, any order)."""
        t = float(self.lidar_times_s[i])
        origin, heading = self.lidar_pose(t)
        return _lidar.scan(self.city.scene_at(t), origin, heading, self.params.lidar,
                           np.random.default_rng([self.params.seed, 100, i]))

    def lidar_scans(self):
        """Generator over all scans in ``lidar_times_s`` order."""
        dirs = _lidar.beam_directions(self.params.lidar.azimuth_step_deg)
        for i, t in enumerate(self.lidar_times_s):
            origin, heading = self.lidar_pose(float(t))
            yield _lidar.scan(self.city.scene_at(float(t)), origin, heading, self.params.lidar,
                              np.random.default_rng([self.params.seed, 100, i]), dirs)

    # ----- perception truth ---------------------------------------------------------
    def truth_facades(self, k: int, max_range_m: float = 100.0) -> Facades:
        """Building facades visible from the true antenna at epoch ``k`` (ENU at the antenna)."""
        return city_facades(self.city, self.pos_enu_m[k], float(self.epoch_time_s[k]), max_range_m)

    # ----- outputs --------------------------------------------------------------------
    def stats(self, mask_deg: float | None = None) -> dict:
        """Per-epoch counts of received / NLOS satellites above the mask and the share of path kinds."""
        mask = np.deg2rad(self.params.propagation.mask_deg if mask_deg is None else mask_deg)
        m = self.ranges.elev_rad >= mask
        ep = self.ranges.epoch_idx[m]
        n_rx = np.bincount(ep, minlength=self.n_epochs)
        n_nlos = np.bincount(ep, weights=self.labels.kind[m] != KIND_LOS, minlength=self.n_epochs).astype(int)
        kinds = {PATH_KIND_NAMES[k]: int(np.sum(self.labels.kind[m] == k)) for k in (0, 1, 2, 3)}

        def summ(x):
            return {"min": int(x.min()), "p50": float(np.median(x)), "mean": round(float(x.mean()), 2),
                    "max": int(x.max())}

        d = self.labels.delay_m[m & (self.labels.kind != KIND_LOS)]
        return {"epochs": self.n_epochs, "mask_deg": float(np.rad2deg(mask)), "received": summ(n_rx),
                "nlos": summ(n_nlos), "kinds": kinds,
                "nlos_delay_m": {"p50": float(np.median(d)) if len(d) else 0.0,
                                 "p95": float(np.percentile(d, 95)) if len(d) else 0.0}}

    def write(self, out_dir) -> dict:
        """Write parameters (seed included), the height list CSV and GeoJSON footprints; returns the paths."""
        import yaml

        out = Path(out_dir)
        out.mkdir(parents=True, exist_ok=True)
        p = {"params": out / "sim_params.yaml", "heights_csv": out / "building_heights.csv",
             "footprints_geojson": out / "building_footprints.geojson"}
        p["params"].write_text(yaml.safe_dump(self.params.to_dict(), sort_keys=False))
        sig, seed = self.params.noise.building_height_m, self.params.seed
        self.city.write_height_csv(p["heights_csv"], sig, seed)
        self.city.write_geojson(p["footprints_geojson"], sig, seed)
        self.height_list_paths = {k: str(v) for k, v in p.items()}
        return self.height_list_paths


def city_facades(city: City, antenna_enu_m, t_s: float, max_range_m: float = 100.0, scene=None) -> Facades:
    """City-truth building facades seen from ``antenna_enu_m`` (origin ENU) at time ``t_s``.

    A facade is kept when it faces the antenna, lies within ``max_range_m``
    horizontally and at least one of a 6 x 5 grid of points on it is in
    direct view. Coordinates are returned in the ENU frame *at the antenna*
    (exact transform through ECEF), heights are true (``truncated`` False).
    """
    from .propagation import _face_horizontal_distance, _plane_d

    r = np.asarray(antenna_enu_m, float)
    faces = city.faces_at(t_s)
    d = _plane_d(faces, np.arange(faces.n), np.broadcast_to(r, (faces.n, 3)))
    hd = _face_horizontal_distance(faces, r)
    cand = np.flatnonzero((faces.kind == KIND_BUILDING) & (d > 0.05) & (hd <= max_range_m))
    if len(cand) == 0:
        return Facades.empty()
    scene = scene or city.scene_at(t_s)
    fu, fz = np.meshgrid(np.linspace(0.05, 0.95, 6), np.linspace(0.02, 0.9, 5), indexing="ij")
    fu, fz = fu.ravel(), fz.ravel()
    p0, p1 = faces.p0_m[cand], faces.p1_m[cand]
    z0, z1 = faces.z0_m[cand], faces.z1_m[cand]
    zt = np.minimum(z1, z0 + 60.0)  # grid over the lower 60 m: enough to see a facade, keeps rays short
    pts = np.concatenate([
        (p0[:, None, :] + fu[None, :, None] * (p1 - p0)[:, None, :]),
        (z0[:, None] + fz[None, :] * (zt - z0)[:, None])[..., None]], axis=-1).reshape(-1, 3)
    n3 = np.hstack([faces.normal[cand], np.zeros((len(cand), 1))])
    pts = pts + np.repeat(n3, len(fu), axis=0) * 0.05
    vis = ~_occluded(scene, _rays(np.broadcast_to(r, pts.shape), _short(r, pts)))
    keep = vis.reshape(len(cand), len(fu)).any(axis=1)
    idx = cand[keep]
    if len(idx) == 0:
        return Facades.empty()
    # exact change of frame origin-ENU -> antenna-ENU through ECEF
    org = pymap3d.geodetic2ecef(city.origin_lat_deg, city.origin_lon_deg, city.origin_height_m)
    org = np.array(org)
    ant_ecef = enu_to_ecef(r, org)
    lat, lon, _ = pymap3d.ecef2geodetic(*ant_ecef, deg=False)
    R = ecef_R_enu(float(lat), float(lon)).T @ ecef_R_enu(np.deg2rad(city.origin_lat_deg),
                                                           np.deg2rad(city.origin_lon_deg))
    E = np.hstack([faces.p0_m[idx], faces.z1_m[idx, None]])
    F = np.hstack([faces.p1_m[idx], faces.z1_m[idx, None]])
    Eb = np.hstack([faces.p0_m[idx], faces.z0_m[idx, None]])
    Fb = np.hstack([faces.p1_m[idx], faces.z0_m[idx, None]])
    e_a, f_a, eb_a, fb_a = ((X - r) @ R.T for X in (E, F, Eb, Fb))
    n = (-np.hstack([faces.normal[idx], np.zeros((len(idx), 1))])) @ R.T  # toward the facade ...
    n[:, 2] = 0.0
    n = -n / np.linalg.norm(n, axis=1, keepdims=True)  # ... flipped: from the facade toward the antenna
    dist = -np.einsum("ij,ij->i", eb_a, n)
    centre = 0.25 * (e_a + f_a + eb_a + fb_a)
    return Facades(e_a, f_a, 0.5 * (eb_a[:, 2] + fb_a[:, 2]), n, dist, np.linalg.norm(centre, axis=1),
                   np.zeros(len(idx), bool), faces.face_id[idx])


def measured_heading(heading_rad: np.ndarray, yaw_sigma_deg: float, seed: int) -> np.ndarray:
    """INS heading [rad, clockwise from north] with white N(0, yaw_sigma^2) noise from the seed's own stream.

    One unit-normal draw per epoch scaled by the sigma, so drives that differ
    only in ``sim.noise.yaw_deg`` see the same noise shape (the yaw study
    compares like with like).
    """
    z = np.random.default_rng([seed, 8]).standard_normal(len(heading_rad))
    return np.mod(heading_rad + np.deg2rad(yaw_sigma_deg) * z, 2 * np.pi)


def _sat_source(params: SimParams, t0: float, t1: float):
    if params.nav:
        src = NavSource(params.nav, t0, t1)
        return src.sats, src.states
    return BUILTIN_SATS, builtin_satellite_states


def simulate_drive(params: SimParams | dict | None = None) -> SimDrive:
    """Simulate the drive described by ``params`` (SimParams or a config dict)."""
    wall0 = time.perf_counter()
    if not isinstance(params, SimParams):
        params = SimParams.from_dict(params)
    seed = params.seed
    org = np.array(pymap3d.geodetic2ecef(params.origin_lat_deg, params.origin_lon_deg, params.origin_height_m))

    # ---- trajectory and city ----
    h = np.deg2rad(params.city.street_heading_deg)
    u_a, u_c = np.array([np.sin(h), np.cos(h)]), np.array([-np.cos(h), np.sin(h)])
    traj, _stops = make_trajectory(params, u_a, u_c)
    path = traj.path
    far = path.radius_m + path.length_2_m + 80.0
    cross = (-150.0, far) if path.turn_sign > 0 else (-far, 150.0)
    city = build_city(params, (path.a_start - 80.0, 150.0), cross)

    n_ep = int(np.floor(params.duration_s * params.gnss_rate_hz + 1e-9))
    t_ep = params.start_gps_s + np.arange(n_ep) / params.gnss_rate_hz
    enu, heading, speed = traj.at(t_ep)
    rx = enu_to_ecef(enu, org)
    lat, lon, hgt = pymap3d.ecef2geodetic(rx[:, 0], rx[:, 1], rx[:, 2])
    R_org = ecef_R_enu(np.deg2rad(params.origin_lat_deg), np.deg2rad(params.origin_lon_deg))
    vel_enu = np.stack([np.sin(heading), np.cos(heading), np.zeros(n_ep)], -1) * speed[:, None]
    vel_ecef = vel_enu @ R_org.T

    # ---- satellites at transmit time, seen from the true antenna ----
    sats, state_fn = _sat_source(params, t_ep[0], t_ep[-1])
    ns = len(sats)
    S_sat = np.tile(sats, n_ep)
    S_ep = np.repeat(np.arange(n_ep), ns)
    st, _ = transmit_states(state_fn, S_sat, t_ep[S_ep], rx[S_ep])
    elev, azim = elevation_azimuth(st.pos_ecef_m, rx[S_ep])
    sat_enu = (st.pos_ecef_m - org) @ R_org

    rng_cn0 = np.random.default_rng([seed, 2])
    sat_offset = rng_cn0.normal(0.0, 1.0, ns)
    cn0_mean = cn0_los_dbhz(elev, sat_offset[np.tile(np.arange(ns), n_ep)])
    pr = params.propagation
    above = elev >= np.deg2rad(pr.receiver_mask_deg)

    # ---- propagation, epoch by epoch (the scene moves with the traffic) ----
    kind = np.full(n_ep * ns, KIND_LOST, np.int8)
    delay = np.full(n_ep * ns, np.nan)
    loss = np.full(n_ep * ns, np.inf)
    rid = np.full(n_ep * ns, -1, np.int64)
    rid2 = np.full(n_ep * ns, -1, np.int64)
    point = np.full((n_ep * ns, 3), np.nan)
    sys_letter = S_sat.astype("<U1")
    wl = np.where(sys_letter == "C", SPEED_OF_LIGHT_MPS / FREQ_B1I_HZ, SPEED_OF_LIGHT_MPS / FREQ_L1_HZ)
    for k in range(n_ep):
        rows = k * ns + np.flatnonzero(above[k * ns:(k + 1) * ns])
        if len(rows) == 0:
            continue
        scene = city.scene_at(float(t_ep[k]))
        faces = city.faces_at(float(t_ep[k]))
        ep = trace_epoch(scene, faces, enu[k], sat_enu[rows], cn0_mean[rows], city.reflection_loss_db, pr,
                         float(SPEED_OF_LIGHT_MPS / FREQ_L1_HZ))
        kind[rows], delay[rows], loss[rows] = ep.kind, ep.delay_m, ep.loss_db
        rid[rows], rid2[rows], point[rows] = ep.reflector_id, ep.reflector2_id, ep.point_enu_m

    # ---- errors ----
    cn0 = cn0_mean - np.where(np.isfinite(loss), loss, 0.0) + rng_cn0.normal(0.0, params.noise.cn0_dbhz, len(loss))
    tracked = (kind != KIND_LOST) & (cn0 >= pr.track_threshold_dbhz)
    nz = params.noise
    gm = gauss_markov(np.random.default_rng([seed, 3]), n_ep, ns, 1.0 / params.gnss_rate_hz, nz.multipath_tau_s)
    mp = gm.ravel() * nz.multipath_m * np.cos(elev) ** 2 * (kind == KIND_LOS)
    noise = np.random.default_rng([seed, 4]).standard_normal(len(cn0)) * code_sigma_m(cn0, nz.code_sigma_45_m)
    rng_atm = np.random.default_rng([seed, 6])
    iono_z = rng_atm.normal(0.0, nz.iono_zenith_m, ns)[np.tile(np.arange(ns), n_ep)]
    tropo_z = rng_atm.normal(0.0, nz.tropo_zenith_m)
    atm = iono_z * iono_obliquity(elev) + tropo_z * tropo_mapping(elev)
    t_rel = t_ep - t_ep[0]
    clock_m, clock_info = receiver_clock_m(np.random.default_rng([seed, 5]), t_rel, params.clock)
    clk = np.where(sys_letter == "C", clock_m["C"][S_ep], clock_m["G"][S_ep])
    rng_geo, los_unit = geometric_range(st.pos_ecef_m, rx[S_ep])
    pseudorange = rng_geo + clk + np.nan_to_num(delay) + mp + noise + atm
    clk_rate = np.gradient(clock_m["G"], t_rel) if n_ep > 1 else np.zeros(n_ep)
    range_rate = np.einsum("ij,ij->i", st.vel_ecef_mps - vel_ecef[S_ep], los_unit)
    doppler = -(range_rate + clk_rate[S_ep]) / wl + np.random.default_rng([seed, 9]).normal(0, nz.doppler_hz, len(wl))

    r = np.flatnonzero(tracked)  # rows are epoch-major, satellites sorted within each epoch
    n = len(r)
    # no phase, no corrections applied (the atmosphere is simulated as an error), weights left to the drive
    table = RangeTable.build(
        epoch_time_s=t_ep, epoch_idx=S_ep[r], sat=S_sat[r],
        pseudorange_m=pseudorange[r], raw_code_m=pseudorange[r].copy(), sat_pos_ecef_m=st.pos_ecef_m[r],
        sat_vel_ecef_mps=st.vel_ecef_mps[r], elev_rad=elev[r], azim_rad=azim[r], cn0_dbhz=cn0[r],
        doppler_hz=doppler[r], wavelength_m=wl[r],
        sigma_m=np.full(n, np.nan), usable=(elev[r] >= np.deg2rad(pr.mask_deg)) & np.isfinite(pseudorange[r]),
        truth=RangeTruth(nlos=kind[r] != KIND_LOS, delay_m=delay[r].copy()))
    labels = SimLabels(kind[r], rid[r], rid2[r], delay[r], loss[r], point[r], mp[r], noise[r], atm[r])

    truth = Truth(t_ep, np.asarray(lat), np.asarray(lon), np.asarray(hgt), heading,
                  source=f"sim:{params.preset}:seed={seed}")
    li = params.lidar
    lidar_t = t_ep.copy() if li.only_gnss_epochs else \
        params.start_gps_s + np.arange(int(np.floor(params.duration_s * li.rate_hz + 1e-9))) / li.rate_hz
    body_T_lidar = np.eye(4)
    body_T_lidar[2, 3] = li.height_above_antenna_m
    return SimDrive(params, org, truth, rx, enu, heading, measured_heading(heading, params.noise.yaw_deg, seed), speed, table,
                    labels, clock_m, clock_info, city, traj,
                    city.height_list(params.noise.building_height_m, seed), lidar_t, body_T_lidar,
                    wall_s=time.perf_counter() - wall0)
