"""Simulated RangeTables with known truth, for the estimator tests and benchmarks.

Not the city drive simulator (that is :mod:`fgnlos.sim.drive`: buildings,
NLOS propagation, LiDAR): just receiver motion in a local ENU frame (a straight line, then a turn), satellites on circular
orbits, and pseudoranges/Dopplers generated with exactly the range model of
GTSAM's factors (:func:`fgnlos.gnss.geometry.geometric_range`, Sagnac
included), so the estimators can be checked to millimetres and the effect
of injected multipath biases measured against truth.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.gnss.constants import FREQ_B1I_HZ, FREQ_L1_HZ, OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import elevation_azimuth, enu_to_ecef, geometric_range
from fgnlos.gnss.types import RangeTable, RangeTruth

ORIGIN_ECEF_M = np.array([-2418235.0, 5386096.0, 2405070.0])  # Hong Kong (TST), about 22.30 N 114.18 E
_ORBIT_RADIUS_M = {"G": 26_559_700.0, "C": 27_906_100.0, "E": 29_600_000.0}
_WAVELENGTH_M = {"G": SPEED_OF_LIGHT_MPS / FREQ_L1_HZ, "C": SPEED_OF_LIGHT_MPS / FREQ_B1I_HZ, "E": SPEED_OF_LIGHT_MPS / FREQ_L1_HZ}


@dataclass
class SimRanges:
    """A simulated table and its truth (per epoch of the table)."""

    table: RangeTable
    pos_ecef_m: np.ndarray  # (E,3) true antenna position
    vel_ecef_mps: np.ndarray  # (E,3)
    clock_s: dict  # system -> (E,) true receiver clock [s]
    drift_sps: np.ndarray  # (E,) true clock drift [s/s]
    bias_m: np.ndarray  # (n,) injected multipath/NLOS bias per row [m]


def trajectory_enu(times_s: np.ndarray, speed_mps: float = 10.0, turn_start_s: float = 60.0,
                   turn_rate_radps: float = np.pi / 40) -> tuple[np.ndarray, np.ndarray]:
    """Straight north, then a 90 deg right turn at ``turn_rate_radps``, then straight east.

    Returns ENU position [m] and velocity [m/s], integrated finely (0.01 s).
    """
    t = np.asarray(times_s, dtype=float) - float(times_s[0])
    fine = np.arange(0.0, t[-1] + 0.02, 0.01)
    heading = np.clip((fine - turn_start_s) * turn_rate_radps, 0.0, np.pi / 2)  # clockwise from north
    ve = speed_mps * np.sin(heading)
    vn = speed_mps * np.cos(heading)
    e = np.concatenate([[0.0], np.cumsum((ve[1:] + ve[:-1]) / 2 * 0.01)])
    n = np.concatenate([[0.0], np.cumsum((vn[1:] + vn[:-1]) / 2 * 0.01)])
    pos = np.stack([np.interp(t, fine, e), np.interp(t, fine, n), np.zeros_like(t)], axis=1)
    vel = np.stack([np.interp(t, fine, ve), np.interp(t, fine, vn), np.zeros_like(t)], axis=1)
    return pos, vel


def _orbits(rng, systems, n_sats, rx0):
    """Initial position and orbit plane of each satellite, chosen so it starts above 20 deg."""
    sats, sys_of, p0, e2, w = [], [], [], [], []
    for s, m in zip(systems, n_sats):
        radius = _ORBIT_RADIUS_M[s]
        for j in range(m):
            az = rng.uniform(0, 2 * np.pi)
            el = np.deg2rad(rng.uniform(25, 85))
            u_enu = np.array([np.cos(el) * np.sin(az), np.cos(el) * np.cos(az), np.sin(el)])
            u = enu_to_ecef(u_enu, rx0) - rx0
            # distance along u to the orbit sphere
            b = rx0 @ u
            d = -b + np.sqrt(b * b - (rx0 @ rx0 - radius**2))
            p = rx0 + d * u
            rand = rng.normal(size=3)
            perp = rand - (rand @ p) / (p @ p) * p
            sats.append(f"{s}{j + 1:02d}")
            sys_of.append(s)
            p0.append(p)
            e2.append(perp / np.linalg.norm(perp) * radius)
            w.append(np.sqrt(3.986004418e14 / radius**3))
    return sats, sys_of, np.array(p0), np.array(e2), np.array(w)


def simulate_ranges(
    n_epochs: int = 120,
    seed: int = 0,
    systems: tuple[str, ...] = ("G", "C"),
    n_sats: tuple[int, ...] = (8, 7),
    dt_s: float = 1.0,
    times_s: np.ndarray | None = None,
    t0_s: float = 1_240_000_000.0,
    speed_mps: float = 10.0,
    sigma0_m: float = 1.0,
    doppler_sigma_mps: float = 0.05,
    biases: list[tuple[str, int, int, float]] | None = None,
    clock_jump_epoch: int | None = None,
    elev_mask_rad: float = np.deg2rad(15.0),
    phase_sigma_m: float | None = None,
    slips: list[tuple[str, int, float]] | None = None,
) -> SimRanges:
    """Simulate the pseudoranges, Dopplers and (optionally) carrier phases of a drive.

    Parameters
    ----------
    biases : (sat, first_epoch, last_epoch, bias_m) multipath/NLOS biases
        added to that satellite's pseudorange over the inclusive epoch range.
    clock_jump_epoch : from this epoch on every receiver clock is 1 ms later
        (the u-blox whole-millisecond clock step).
    sigma_m is ``sigma0_m / sin(elev)``; the noise drawn has exactly that sigma.
    phase_sigma_m : when given, carrier phase [cycles] with the same range
        model, ``lambda*phi = rho + c*dt_rx + lambda*N + bias + noise`` (a random
        integer ambiguity N per satellite, white noise of this sigma [m]; the
        multipath/NLOS ``biases`` lengthen the carrier path too); else NaN.
    slips : (sat, epoch, cycles) cycle slips added to the phase from that epoch on
        (LLI not set: the receiver did not notice).
    """
    rng = np.random.default_rng(seed)
    times = np.asarray(times_s, dtype=float) if times_s is not None else t0_s + dt_s * np.arange(n_epochs)
    n_ep = len(times)
    rel = times - times[0]
    pos_enu, vel_enu = trajectory_enu(times, speed_mps=speed_mps)
    rx = enu_to_ecef(pos_enu, ORIGIN_ECEF_M)
    rx_vel = enu_to_ecef(vel_enu, ORIGIN_ECEF_M) - ORIGIN_ECEF_M
    sats, sys_of, p0, e2, w = _orbits(rng, systems, n_sats, ORIGIN_ECEF_M)
    n_sat = len(sats)
    # rows: every satellite at every epoch (masked by elevation below)
    ep = np.repeat(np.arange(n_ep), n_sat)
    js = np.tile(np.arange(n_sat), n_ep)
    ang = w[js] * rel[ep]
    e1 = p0[js]
    sat_pos = e1 * np.cos(ang)[:, None] + e2[js] * np.sin(ang)[:, None]
    sat_vel = (-e1 * np.sin(ang)[:, None] + e2[js] * np.cos(ang)[:, None]) * w[js][:, None]
    rx_rows = rx[ep]
    rng_m, los = geometric_range(sat_pos, rx_rows)
    el, az = elevation_azimuth(sat_pos, rx_rows)
    sys_arr = np.array(sys_of)[js]
    drift = 2.0e-8 + 1e-10 * np.sin(rel / 50.0)  # [s/s]
    clk_g = 1.0e-4 + np.concatenate([[0.0], np.cumsum((drift[1:] + drift[:-1]) / 2 * np.diff(rel))])
    if clock_jump_epoch is not None:
        clk_g = clk_g + np.where(np.arange(n_ep) >= clock_jump_epoch, 1e-3, 0.0)
    isb = {"G": 0.0, "C": 60e-9, "E": -25e-9}
    clock = {s: clk_g + isb[s] for s in systems}
    clk_rows = np.zeros(len(ep))
    for s in systems:
        m = sys_arr == s
        clk_rows[m] = clock[s][ep[m]]
    sigma = sigma0_m / np.sin(np.maximum(el, np.deg2rad(5.0)))
    bias = np.zeros(len(ep))
    sat_arr = np.array(sats)[js]
    for sat, a, b, val in biases or []:
        bias[(sat_arr == sat) & (ep >= a) & (ep <= b)] += val
    pr = rng_m + SPEED_OF_LIGHT_MPS * clk_rows + sigma * rng.standard_normal(len(ep)) + bias
    # Doppler with GTSAM DopplerFactor's model (checked numerically): range rate
    # u.(v_s - v_r) + Sagnac rate + c*drift = -lambda * D
    lam = np.array([_WAVELENGTH_M[s] for s in sys_arr])
    vr = rx_vel[ep]
    sag_rate = OMEGA_EARTH_RADPS * (
        sat_vel[:, 0] * rx_rows[:, 1] + sat_pos[:, 0] * vr[:, 1] - sat_vel[:, 1] * rx_rows[:, 0] - sat_pos[:, 1] * vr[:, 0]
    ) / SPEED_OF_LIGHT_MPS
    rr = np.einsum("ij,ij->i", los, sat_vel - vr) + sag_rate + SPEED_OF_LIGHT_MPS * drift[ep]
    doppler = -(rr + doppler_sigma_mps * rng.standard_normal(len(ep))) / lam
    phase = np.full(len(ep), np.nan)
    if phase_sigma_m is not None:
        amb = rng.integers(-10**7, 10**7, size=n_sat).astype(float)
        phase = (rng_m + SPEED_OF_LIGHT_MPS * clk_rows + bias + phase_sigma_m * rng.standard_normal(len(ep))) / lam + amb[js]
        for sat, a, cyc in slips or []:
            phase[(sat_arr == sat) & (ep >= a)] += cyc
    keep = el > elev_mask_rad
    n = int(keep.sum())
    # no satellite clock, ionosphere or troposphere in the model, so none is applied
    table = RangeTable.build(
        epoch_time_s=times.copy(),
        epoch_idx=ep[keep],
        sat=sat_arr[keep].astype("<U3"),
        pseudorange_m=pr[keep],
        raw_code_m=pr[keep].copy(),
        sat_pos_ecef_m=sat_pos[keep],
        sat_vel_ecef_mps=sat_vel[keep],
        elev_rad=el[keep],
        azim_rad=az[keep],
        cn0_dbhz=np.full(n, 42.0),
        doppler_hz=doppler[keep],
        phase_cyc=phase[keep],
        wavelength_m=lam[keep],
        sigma_m=sigma[keep],
        usable=np.ones(n, dtype=bool),
        truth=RangeTruth(nlos=bias[keep] > 0, delay_m=bias[keep]),
    )
    return SimRanges(table=table, pos_ecef_m=rx, vel_ecef_mps=rx_vel, clock_s=clock, drift_sps=drift, bias_m=bias[keep])
