"""Signal paths antenna <- satellite through the box city, one epoch at a time.

For every satellite above the receiver mask:

1. LOS when the straight ray is free (Open3D ``test_occlusions``).
2. Otherwise candidate non-LOS paths, all by exact geometry in float64 (the
   ray casts in float32 only answer "blocked?"):

   * single bounce, image method: mirror the antenna in each facade plane;
     the specular point is where the segment satellite -> image crosses the
     plane; valid when it lies inside the facade and both legs are free.
     Extra path = |s - r'| - |s - r|, which in the far field is
     2 d cos(el) cos(daz) (d: antenna-plane distance), the paper's
     eqs. 7-9 for daz = 0. Of several, the SHORTEST is the one received.
   * double bounce (s -> B -> A -> r) between building facades by mirroring
     twice; shortest kept.
   * knife-edge diffraction over a roof edge facing the antenna with the
     satellite behind it: the edge point of shortest path (Keller's cone),
     excess path Delta, Fresnel parameter nu = 2 sqrt(Delta / lambda) (the
     far-field form of h sqrt(2 / (lambda d1))), loss J(nu) from ITU-R
     P.526-15 eq. 31. Its delay is Delta (centimetres to decimetres).

   The receiver tracks the strongest of the candidates (LOS C/N0 minus the
   per-facade reflection loss(es) or J(nu)); weaker than the tracking
   threshold means the satellite is lost.

Not modelled (stated so that nobody reads them into results): diffraction at
vertical building corners, ground reflections, reflections off the roof
tops, paths with three or more bounces, grazing loss of LOS signals that
just clear an edge, and the mixing of LOS with a reflected copy (LOS
multipath is a statistical term in :mod:`fgnlos.sim.measurements`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .city import KIND_BUILDING, Faces

KIND_LOS, KIND_SINGLE, KIND_DOUBLE, KIND_DIFFRACTED, KIND_LOST = 0, 1, 2, 3, -1
PATH_KIND_NAMES = {0: "los", 1: "nlos_single", 2: "nlos_double", 3: "diffracted", -1: "lost"}
_EPS_OFF_M = 0.01  # ray origins/ends kept this far off the surfaces they touch (float32 scene)
_FAR_M = 1.0e5  # infinite legs are cast as 100 km segments


@dataclass
class EpochPaths:
    """The received path of each satellite of one epoch (arrays over satellites)."""

    kind: np.ndarray  # (m,) int8 KIND_*
    delay_m: np.ndarray  # (m,) extra path over the direct range [m] (0 for LOS, NaN when lost)
    loss_db: np.ndarray  # (m,) C/N0 loss relative to LOS [dB]
    reflector_id: np.ndarray  # (m,) face id of the bounce nearest the antenna / the diffracting edge, -1
    reflector2_id: np.ndarray  # (m,) second face of a double bounce, -1
    point_enu_m: np.ndarray  # (m,3) specular / diffraction point nearest the antenna (NaN for LOS)


def knife_edge_loss_db(nu):
    """ITU-R P.526 eq. 31 knife-edge loss J(nu) [dB] (0 for nu <= -0.78)."""
    nu = np.asarray(nu, float)
    x = nu - 0.1
    j = 6.9 + 20.0 * np.log10(np.sqrt(x * x + 1.0) + x)
    return np.where(nu > -0.78, j, 0.0)


def _rays(origins, ends):
    """Segment rays (origin, end - origin) as float32 for test_occlusions with tfar = 1."""
    return np.hstack([origins, ends - origins]).astype(np.float32)


def _occluded(scene, rays) -> np.ndarray:
    if len(rays) == 0:
        return np.zeros(0, bool)
    import open3d as o3d

    return scene.test_occlusions(o3d.core.Tensor(rays), tfar=1.0).numpy().astype(bool)


def _short(a, b):
    """End point of segment a->b pulled back by _EPS_OFF_M."""
    d = b - a
    L = np.linalg.norm(d, axis=-1, keepdims=True)
    return a + d * (1.0 - _EPS_OFF_M / np.maximum(L, 1e-9))


def _inside(faces: Faces, idx, p, tol=1e-6):
    """Point p (n,3) inside face idx (n,) (horizontal extent and height)."""
    p0 = faces.p0_m[idx]
    e = faces.p1_m[idx] - p0
    L = np.linalg.norm(e, axis=1)
    q = np.einsum("ij,ij->i", p[:, :2] - p0, e) / L
    return (q >= -tol) & (q <= L + tol) & (p[:, 2] >= faces.z0_m[idx] - tol) & (p[:, 2] <= faces.z1_m[idx] + tol)


def _plane_d(faces: Faces, idx, p):
    """Signed distance of points p (n,3) in front of face planes idx (n,)."""
    return _plane_d2(faces, idx, p[:, :2])


def _plane_d2(faces: Faces, idx, p2):
    p0, n = faces.p0_m[idx], faces.normal[idx]
    return (p2[:, 0] - p0[:, 0]) * n[:, 0] + (p2[:, 1] - p0[:, 1]) * n[:, 1]


def _n3(faces: Faces, idx):
    n = faces.normal[idx]
    return np.hstack([n, np.zeros((len(idx), 1))])


def single_bounce(faces: Faces, r, sat_enu, sats_idx, face_idx):
    """Image-method specular geometry for pairs (satellite row, face).

    Returns (valid geometry mask, path_m, specular point (n,3)). Occlusion is
    not tested here.
    """
    S = sat_enu[sats_idx]
    d = _plane_d(faces, face_idx, np.broadcast_to(r, S.shape))
    ds = _plane_d(faces, face_idx, S)
    n3 = _n3(faces, face_idx)
    r_img = r - 2.0 * d[:, None] * n3
    t = ds / (ds + d)
    P = S + t[:, None] * (r_img - S)
    ok = (d > 0.05) & (ds > 0.0) & _inside(faces, face_idx, P)
    return ok, np.linalg.norm(S - r_img, axis=1), P


def trace_epoch(scene, faces: Faces, r_enu, sat_enu, cn0_los_dbhz, loss_by_face_db, prop, wavelength_m) -> EpochPaths:
    """Received path of each satellite (rows of ``sat_enu``) at antenna ``r_enu`` (origin ENU)."""
    r = np.asarray(r_enu, float)
    m = len(sat_enu)
    rng_direct = np.linalg.norm(sat_enu - r, axis=1)
    u = (sat_enu - r) / rng_direct[:, None]
    los_rays = _rays(np.broadcast_to(r, (m, 3)), r + u * _FAR_M)
    blocked = _occluded(scene, los_rays)

    kind = np.full(m, KIND_LOS, np.int8)
    delay = np.zeros(m)
    loss = np.zeros(m)
    rid = np.full(m, -1, np.int64)
    rid2 = np.full(m, -1, np.int64)
    point = np.full((m, 3), np.nan)
    B = np.flatnonzero(blocked)
    if len(B) == 0:
        return EpochPaths(kind, delay, loss, rid, rid2, point)

    hd = _face_horizontal_distance(faces, r)
    front = _plane_d(faces, np.arange(faces.n), np.broadcast_to(r, (faces.n, 3))) > 0.05
    cand_rays = []
    blocks = []  # (tag, n_rays_per_candidate, payload)

    # ---- single bounce ----
    F1 = np.flatnonzero(front & (hd <= prop.max_reflector_m))
    si, fi = np.repeat(B, len(F1)), np.tile(F1, len(B))
    ok, path1, P1 = single_bounce(faces, r, sat_enu, si, fi)
    si, fi, path1, P1 = si[ok], fi[ok], path1[ok], P1[ok]
    n3 = _n3(faces, fi)
    cand_rays.append(_rays(np.broadcast_to(r, P1.shape), _short(r, P1)))
    up_leg = P1 + n3 * _EPS_OFF_M
    cand_rays.append(_rays(up_leg, up_leg + (sat_enu[si] - P1) / np.linalg.norm(sat_enu[si] - P1, axis=1)[:, None] * _FAR_M))
    blocks.append(("single", 2, (si, fi, path1, P1)))

    # ---- double bounce: s -> B -> A -> r ----
    if prop.double_bounce:
        # between building facades only (vehicle/furniture faces are small and multiply the pairs)
        near_b = (hd <= prop.max_double_m) & (faces.kind == KIND_BUILDING)
        FA = np.flatnonzero(front & near_b)
        FB = np.flatnonzero(near_b)
        # satellite-independent pair filter first: the antenna's image in A must lie in front of B,
        # and B must reach in front of A (one of its ends at positive distance)
        pa, pb = np.repeat(FA, len(FB)), np.tile(FB, len(FA))
        dA_p = _plane_d(faces, pa, np.broadcast_to(r, (len(pa), 3)))
        r1_p = r - 2.0 * dA_p[:, None] * _n3(faces, pa)
        d1B_p = _plane_d(faces, pb, r1_p)
        reach = np.maximum(_plane_d2(faces, pa, faces.p0_m[pb]), _plane_d2(faces, pa, faces.p1_m[pb]))
        okp = (pa != pb) & (faces.box_id[pa] != faces.box_id[pb]) & (d1B_p > 0.05) & (reach > 0.05)
        pa, pb, dA_p, r1_p, d1B_p = pa[okp], pb[okp], dA_p[okp], r1_p[okp], d1B_p[okp]
        npair = len(pa)
        s2 = np.repeat(B, npair)
        q = np.tile(np.arange(npair), len(B))
        a2, b2, dA, r1, d1B = pa[q], pb[q], dA_p[q], r1_p[q], d1B_p[q]
        S = sat_enu[s2]
        nA, nB = _n3(faces, a2), _n3(faces, b2)
        dsB = _plane_d(faces, b2, S)
        r2 = r1 - 2.0 * d1B[:, None] * nB
        with np.errstate(divide="ignore", invalid="ignore"):
            PB = S + (dsB / (dsB + d1B))[:, None] * (r2 - S)
            dPB = _plane_d(faces, a2, PB)
            PA = PB + (dPB / (dPB + dA))[:, None] * (r1 - PB)
        ok = (d1B > 0.05) & (dsB > 0.0) & (dPB > 0.05) & _inside(faces, b2, PB) & _inside(faces, a2, PA)
        s2, a2, b2, PA, PB, r2 = s2[ok], a2[ok], b2[ok], PA[ok], PB[ok], r2[ok]
        nA, nB = nA[ok], nB[ok]
        path2 = np.linalg.norm(sat_enu[s2] - r2, axis=1)
        cand_rays.append(_rays(np.broadcast_to(r, PA.shape), _short(r, PA)))
        oA = PA + nA * _EPS_OFF_M
        cand_rays.append(_rays(oA, _short(oA, PB)))
        oB = PB + nB * _EPS_OFF_M
        cand_rays.append(_rays(oB, oB + (sat_enu[s2] - PB) / np.linalg.norm(sat_enu[s2] - PB, axis=1)[:, None] * _FAR_M))
        blocks.append(("double", 3, (s2, a2, b2, path2, PA)))

    # ---- knife-edge diffraction over roof edges of building facades facing the antenna ----
    if prop.diffraction:
        FE = np.flatnonzero(front & (faces.kind == KIND_BUILDING) & (hd <= prop.max_reflector_m))
        s3, e3 = np.repeat(B, len(FE)), np.tile(FE, len(B))
        uu = u[s3]
        behind = np.einsum("ij,ij->i", uu[:, :2], faces.normal[e3]) < 0.0
        s3, e3, uu = s3[behind], e3[behind], uu[behind]
        A = np.hstack([faces.p0_m[e3], faces.z1_m[e3, None]])
        e = np.hstack([faces.p1_m[e3] - faces.p0_m[e3], np.zeros((len(e3), 1))])
        L = np.linalg.norm(e, axis=1)
        eh = e / L[:, None]
        w = A - r
        c = np.einsum("ij,ij->i", eh, uu)
        w_par = np.einsum("ij,ij->i", w, eh)
        w_perp = np.linalg.norm(w - w_par[:, None] * eh, axis=1)
        x = c * w_perp / np.sqrt(np.maximum(1.0 - c * c, 1e-12))
        tq = np.clip((x - w_par) / L, 0.0, 1.0)
        Q = A + tq[:, None] * e
        dq = Q - r
        dql = np.linalg.norm(dq, axis=1)
        excess = dql - np.einsum("ij,ij->i", dq, uu)  # far field: |s - Q| = |s - r| - (Q - r).u
        above = dq[:, 2] / np.hypot(dq[:, 0], dq[:, 1]) > uu[:, 2] / np.hypot(uu[:, 0], uu[:, 1])
        nu = 2.0 * np.sqrt(np.maximum(excess, 0.0) / wavelength_m)
        J = knife_edge_loss_db(nu)
        ok = above & (J < 40.0)
        s3, e3, Q, excess, J = s3[ok], e3[ok], Q[ok], excess[ok], J[ok]
        cand_rays.append(_rays(np.broadcast_to(r, Q.shape), _short(r, Q)))
        oQ = Q + np.array([0.0, 0.0, 0.02]) + _n3(faces, e3) * 0.0
        cand_rays.append(_rays(oQ, oQ + u[s3] * _FAR_M))
        blocks.append(("diff", 2, (s3, e3, excess, J, Q)))

    occl = _occluded(scene, np.vstack(cand_rays)) if cand_rays else np.zeros(0, bool)
    # unpack occlusion flags per block: the rays of a block are stacked leg after leg
    pos = 0
    best_cn0 = np.full(m, -np.inf)
    for tag, nleg, payload in blocks:
        ncand = len(payload[0])
        legs = occl[pos: pos + nleg * ncand].reshape(nleg, ncand)
        pos += nleg * ncand
        free = ~legs.any(axis=0)
        if tag == "single":
            si, fi, path1, P1 = (x[free] for x in payload)
            d1 = path1 - rng_direct[si]
            order = np.lexsort((d1, si))  # per satellite the shortest first
            si, fi, d1, P1 = si[order], fi[order], d1[order], P1[order]
            first = np.r_[True, si[1:] != si[:-1]] if len(si) else np.zeros(0, bool)
            for s, f, dd, p in zip(si[first], fi[first], d1[first], P1[first]):
                c = cn0_los_dbhz[s] - loss_by_face_db[faces.face_id[f]]
                if c > best_cn0[s]:
                    best_cn0[s] = c
                    kind[s], delay[s], loss[s] = KIND_SINGLE, dd, loss_by_face_db[faces.face_id[f]]
                    rid[s], rid2[s], point[s] = faces.face_id[f], -1, p
        elif tag == "double":
            s2, a2, b2, path2, PA = (x[free] for x in payload)
            d2 = path2 - rng_direct[s2]
            order = np.lexsort((d2, s2))
            s2, a2, b2, d2, PA = s2[order], a2[order], b2[order], d2[order], PA[order]
            first = np.r_[True, s2[1:] != s2[:-1]] if len(s2) else np.zeros(0, bool)
            for s, fa, fb, dd, p in zip(s2[first], a2[first], b2[first], d2[first], PA[first]):
                lo = loss_by_face_db[faces.face_id[fa]] + loss_by_face_db[faces.face_id[fb]]
                if cn0_los_dbhz[s] - lo > best_cn0[s]:
                    best_cn0[s] = cn0_los_dbhz[s] - lo
                    kind[s], delay[s], loss[s] = KIND_DOUBLE, dd, lo
                    rid[s], rid2[s], point[s] = faces.face_id[fa], faces.face_id[fb], p
        else:
            s3, e3, excess, J, Q = (x[free] for x in payload)
            order = np.lexsort((J, s3))
            s3, e3, excess, J, Q = s3[order], e3[order], excess[order], J[order], Q[order]
            first = np.r_[True, s3[1:] != s3[:-1]] if len(s3) else np.zeros(0, bool)
            for s, f, dd, jj, q in zip(s3[first], e3[first], excess[first], J[first], Q[first]):
                if cn0_los_dbhz[s] - jj > best_cn0[s]:
                    best_cn0[s] = cn0_los_dbhz[s] - jj
                    kind[s], delay[s], loss[s] = KIND_DIFFRACTED, dd, jj
                    rid[s], rid2[s], point[s] = faces.face_id[f], -1, q
    lost = blocked & ~np.isfinite(best_cn0)
    kind[lost] = KIND_LOST
    delay[lost] = np.nan
    loss[lost] = np.inf
    return EpochPaths(kind, delay, loss, rid, rid2, point)


def _face_horizontal_distance(faces: Faces, r):
    """Horizontal distance antenna -> nearest point of each face segment [m]."""
    p0, e = faces.p0_m, faces.p1_m - faces.p0_m
    L2 = np.einsum("ij,ij->i", e, e)
    t = np.clip(np.einsum("ij,ij->i", r[:2] - p0, e) / np.maximum(L2, 1e-12), 0.0, 1.0)
    return np.linalg.norm(p0 + t[:, None] * e - r[:2], axis=1)
