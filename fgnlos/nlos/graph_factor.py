"""Position-dependent NLOS pseudorange factor via the mirrored satellite.

For a planar reflector the reflected path satellite -> P -> receiver is as
long as the straight path from the satellite's mirror image s' in the facade
plane to the receiver, for every receiver position in front of the plane
(P is where the segment s' -> r crosses the plane). So GTSAM 4.3's native
``PseudorangeFactor`` fed with s' is an NLOS factor whose reflection delay is
recomputed from the current receiver position, at native speed (a Python
CustomFactor costs 0.1-0.5 ms per factor, facts.md).

Earth rotation: the physical reflected range is (transmit-time ECEF satellite
s, Earth-fixed plane and receiver r, Sagnac of each leg)

    rho = |s - P| + |P - r| + OMEGA/c [(s x P)_z + (P x r)_z] + c dt

while the factor computes |s' - r| + OMEGA/c (s' x r)_z + c dt. The
difference ``range_adjust_m`` = OMEGA/c [(s x P)_z + (P x r)_z - (s' x r)_z]
is NOT small -- s' lies across the plane, ~2e7 m from s, so it reaches tens
of metres (about 50 m for walls facing east or west in Hong Kong; 0 for a wall
facing north or south, whose mirror leaves (s x r)_z unchanged) -- but it is
nearly constant: its gradient is OMEGA/c |s' - s| ~ 1e-5 m per metre of
receiver motion, so evaluated once at a prior 20 m off it is wrong by
< 0.2 mm. It is subtracted from the measured pseudorange. (The extra
~100 ns of flight moves the satellite by < 1 mm; ignored.)

When is the position-dependent factor right? When the facade plane is fixed
in the world (a city model / map, simulated city truth, or facades held in a
map frame by LiDAR odometry). Facades measured by LiDAR relative to the
antenna and anchored at an erroneous prior fix move with that prior: there
the LiDAR's relative distance d is already correct and the frozen correction
(``NlosApplied.table``, delay subtracted) is the consistent one; anchoring
those planes at the prior and then letting the delay follow the estimate
would feed the prior's error back into the delay.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from fgnlos.gnss.constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import ecef_to_geodetic_rad, sagnac_m

from fgnlos.gnss.types import RangeTable

from .correction import NlosApplied


def _rows3(a, n=None):
    a = np.asarray(a, dtype=float)
    a = a.reshape(-1, 3) if a.ndim <= 2 else a
    if n is not None and len(a) == 1:
        a = np.broadcast_to(a, (n, 3))
    return a


def facade_planes_to_ecef(point_enu_m, normal_enu, anchor_ecef_m):
    """Planes (point, unit normal) from antenna-local ENU to ECEF.

    point_enu_m, normal_enu : (n,3); anchor_ecef_m : (n,3) or (3,) the ECEF
    position the ENU frame is attached to (the antenna position the facades
    were expressed at). Returns (point_ecef_m, normal_ecef), each (n,3).
    """
    p = _rows3(point_enu_m)
    nv = _rows3(normal_enu)
    a = _rows3(anchor_ecef_m, len(p))
    lat, lon, _ = ecef_to_geodetic_rad(a)
    sl, cl, so, co = np.sin(lat), np.cos(lat), np.sin(lon), np.cos(lon)
    # columns E, N, U of frames.ecef_R_enu, stacked per row
    e_hat = np.stack([-so, co, np.zeros_like(so)], -1)
    n_hat = np.stack([-sl * co, -sl * so, cl], -1)
    u_hat = np.stack([cl * co, cl * so, sl], -1)

    def rot(v):
        return v[:, :1] * e_hat + v[:, 1:2] * n_hat + v[:, 2:3] * u_hat

    return a + rot(p), rot(nv)


def _cross_z(a, b):
    return a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]


@dataclass
class MirroredSatellites:
    """Inputs of ordinary PseudorangeFactors for reflected (NLOS) rows.

    pos_ecef_m : (n,3) satellite mirrored in the reflector plane
    range_adjust_m : (n,) subtract from the (uncorrected) pseudorange before
        building the factor: Earth-rotation term of the bent path minus
        GTSAM's term for s' (tens of metres, but constant to < 0.2 mm over
        20 m of receiver motion)
    delay_m : (n,) exact extra path of the reflection at the given receiver
        position (finite satellite distance, Sagnac included) [m]
    specular_ecef_m : (n,3) reflection point at that receiver position
    """

    pos_ecef_m: np.ndarray
    range_adjust_m: np.ndarray
    delay_m: np.ndarray
    specular_ecef_m: np.ndarray


def mirror_satellites(sat_pos_ecef_m, plane_point_ecef_m, plane_normal_ecef, rx_pos_ecef_m) -> MirroredSatellites:
    """Mirror satellites in reflector planes and the fixed range adjustment.

    All (n,3) (rx may be (3,)); the normal need not be unit length. The
    receiver is assumed in front of the plane and the satellite behind its
    mirror (caller's choice of reflector, e.g. ``choose_reflector``).
    """
    s = _rows3(sat_pos_ecef_m)
    p0 = _rows3(plane_point_ecef_m, len(s))
    nv = _rows3(plane_normal_ecef, len(s))
    nv = nv / np.linalg.norm(nv, axis=1, keepdims=True)
    r = _rows3(rx_pos_ecef_m, len(s))
    s_m = s - 2.0 * np.sum((s - p0) * nv, 1)[:, None] * nv
    d = s_m - r
    tau = np.sum((p0 - r) * nv, 1) / np.sum(d * nv, 1)
    P = r + tau[:, None] * d
    k = OMEGA_EARTH_RADPS / SPEED_OF_LIGHT_MPS
    sag_path = k * (_cross_z(s, P) + _cross_z(P, r))
    adjust = sag_path - sagnac_m(s_m, r)
    delay = (np.linalg.norm(d, axis=1) + sag_path) - (np.linalg.norm(s - r, axis=1) + sagnac_m(s, r))
    return MirroredSatellites(s_m, adjust, delay, P)


@dataclass
class NlosFactorRows:
    """Everything a graph needs to add reflected rows as native PseudorangeFactors.

    rows : (m,) row indices into the table the rows came from
    pseudorange_m : (m,) uncorrected pseudorange minus range_adjust_m
    sat_pos_ecef_m : (m,3) mirrored satellite positions
    sigma_m : (m,) inflated noise (NlosApplied's sqrt(sigma^2 + (k delay)^2))
    delay_at_prior_m : (m,) exact delay at the prior (diagnostics)
    """

    rows: np.ndarray
    pseudorange_m: np.ndarray
    sat_pos_ecef_m: np.ndarray
    sigma_m: np.ndarray
    delay_at_prior_m: np.ndarray


def nlos_factor_inputs(rows: RangeTable, plane_point_ecef_m, plane_normal_ecef, rx_prior_ecef_m=None) -> NlosFactorRows:
    """Mirrored-satellite factor inputs for a RangeTable row subset with one reflector plane per row.

    rows : the NLOS rows (``table.take(idx)``); their uncorrected pseudorange
        is ``pseudorange_m + nlos.delay_m`` (a frozen correction is undone)
    plane_point_ecef_m, plane_normal_ecef : (m,3) reflector plane of each row
    rx_prior_ecef_m : (m,3) or (3,) where the Earth-rotation adjustment is
        evaluated; default each row's epoch ref_pos_ecef_m
    ``NlosFactorRows.rows`` is then simply 0..m-1.
    """
    m_rows = len(rows.epoch_idx)
    prior = rows.ref_pos_ecef_m[rows.epoch_idx] if rx_prior_ecef_m is None else rx_prior_ecef_m
    m = mirror_satellites(rows.sat_pos_ecef_m, plane_point_ecef_m, plane_normal_ecef, prior)
    pr = rows.pseudorange_m + rows.nlos.delay_m - m.range_adjust_m
    return NlosFactorRows(np.arange(m_rows), pr, m.pos_ecef_m, rows.sigma_m.astype(float).copy(), m.delay_m)


def nlos_factor_rows(applied: NlosApplied, anchor_ecef_m, rx_prior_ecef_m=None) -> NlosFactorRows:
    """Reflected rows of a ``wls_nc_reflector`` NlosApplied as mirrored-satellite factor inputs.

    anchor_ecef_m : (n_epochs,3) ECEF position each epoch's facades are
        attached to (see the module docstring for when this is meaningful)
    rx_prior_ecef_m : (n_epochs,3) where the Earth-rotation adjustment is
        evaluated; default the table's ref_pos_ecef_m
    """
    t = applied.table
    idx = np.flatnonzero(t.usable & (applied.reflector_idx >= 0))
    ep = t.epoch_idx[idx]
    anchor = np.asarray(anchor_ecef_m, dtype=float).reshape(-1, 3)[ep]
    prior = None if rx_prior_ecef_m is None else np.asarray(rx_prior_ecef_m, dtype=float).reshape(-1, 3)[ep]
    pt, nv = facade_planes_to_ecef(applied.reflector_point_enu_m[idx], applied.reflector_normal_enu[idx], anchor)
    out = nlos_factor_inputs(t.take(idx), pt, nv, prior)
    out.rows = idx
    return out


def pseudorange_factors(pos_key: int, clock_key: int, pseudorange_m, sat_pos_ecef_m, sigma_m):
    """Native GTSAM PseudorangeFactors (satellite clock 0: the table is clock-corrected)."""
    import gtsam  # lazy: 0.3 s import

    out = []
    for pr, s, sg in zip(np.asarray(pseudorange_m, float), _rows3(sat_pos_ecef_m), np.asarray(sigma_m, float)):
        noise = gtsam.noiseModel.Isotropic.Sigma(1, float(sg))
        out.append(gtsam.PseudorangeFactor(pos_key, clock_key, float(pr), np.asarray(s, float), 0.0, noise))
    return out
