"""Cycle-slip detection and time-differenced carrier phase (TDCP) pairs.

For every row of a :class:`~fgnlos.gnss.types.RangeTable` (satellite ``s``
at epoch ``k``) this module decides whether the pair (k-1, k) of that
satellite gives a usable TDCP measurement, and says why not when it does not.
The TDCP of one satellite, corrected with the broadcast satellite clock and
the (tiny) change of the modelled atmosphere, is::

    y = lambda*(phi_k - phi_{k-1}) + c*(dts_k - dts_{k-1}) + (I_k - I_{k-1}) - (T_k - T_{k-1})
      = rho_k(x_k) - rho_{k-1}(x_{k-1}) + delta_s + noise                       (1)

with ``rho`` the geometric range of :func:`fgnlos.gnss.geometry.geometric_range`
(Sagnac included, as the pseudorange factors) and ``delta_s`` the change of
the receiver clock of constellation ``s`` over the pair [m]. The integer
ambiguity (and a constant unresolved half cycle) cancels in the difference;
a cycle slip does not. Phase advance: the ionosphere enters phase with the
opposite sign of code.

Tests, in this order (the first that fails is the row's ``cause``):

1. bookkeeping: a row of the same satellite at epoch k-1, at most
   ``max_dt_s`` earlier (``no_previous``); finite phase at both epochs
   (``no_phase``); finite code at both, since the satellite position comes
   from the code's transmit time (``no_code``: phase without code gives no
   factor); a valid ephemeris and above the mask at both (``unusable``);
2. RINEX 3 LLI bit 0 (loss of lock) at epoch k (``lli``);
3. half-cycle flag (LLI bit 1): a pair whose flag changes is excluded
   (``half_cycle``: u-blox shifts the phase by half a cycle when it resolves
   it); flagged at both epochs the unresolved half cycle is constant and
   cancels, so the pair is kept unless ``use_half_cycle`` is False;
4. NLOS (``nlos``, only with ``nlos='exclude'``): the table flags the row
   NLOS at either epoch;
5. Doppler (``doppler``): measured phase change against ``-(D_{k-1}+D_k)/2*dt``
   (RINEX sign: positive Doppler for an approaching satellite), after removing
   the per-constellation median, so that a receiver clock step common to all
   satellites (a jump of millions of cycles) is not a slip;
6. residual test (``residual``): single frequency, so no geometry-free
   combination; instead the per-pair least squares of (1) for the position
   change and one ``delta_s`` per constellation (linearised at
   ``ref_pos_ecef_m``) and Baarda's w-test, removing the worst row while a
   standardised residual exceeds ``reject_sigma``; a pair that cannot be
   made consistent is dropped whole, and one without redundancy (fewer rows
   than ``3 + n_systems + min_redundancy``) is not used (``no_redundancy``).

The survivors get robust weights (``kernel``) from the same least squares.

NLOS and phase: the NLOS corrections of the NLOS issue subtract the reflection
delay from the pseudorange. A reflected carrier is reflected too, but TDCP
sees only the *change* of that delay between epochs (for a fixed reflector,
cm to dm per second at urban speeds), not the delay itself. The phase is
therefore not corrected by default; ``nlos='exclude'`` drops TDCP of rows
flagged NLOS and ``nlos='correct'`` subtracts the change of the table's
``nlos.delay_m`` (only meaningful when the correction models the geometry).

Hand-written in numpy: no library offers single-receiver TDCP screening; the
per-pair systems are tiny (5-20 rows, 4-5 unknowns).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from fgnlos.errors import ConfigError
from fgnlos.error_models import DEFAULT_THRESHOLDS, error_model

from .constants import OMEGA_EARTH_RADPS, SPEED_OF_LIGHT_MPS
from .geometry import geometric_range
from .types import RangeTable

CAUSES = ("ok", "no_previous", "no_phase", "no_code", "unusable", "lli", "half_cycle", "nlos", "doppler", "residual", "no_redundancy")
_C = {name: i for i, name in enumerate(CAUSES)}
LLI_LOSS_OF_LOCK = 1  # RINEX 3 LLI bit 0
LLI_HALF_CYCLE = 2  # RINEX 3 LLI bit 1: half-cycle ambiguity unresolved


@dataclass(frozen=True)
class SlipParams:
    """Thresholds of the cycle-slip tests (SI; residual thresholds in sigmas)."""

    sigma_m: float = 0.03  # TDCP sigma at zenith [m] (both epochs' noise); sigma_m / sin(elev)
    min_elev_rad: float = np.deg2rad(10.0)  # floor of the elevation in the sigma
    max_dt_s: float = 1.5  # longest pair [s]
    doppler_tol_cyc: float = 2.0  # Doppler test tolerance [cycles], after median removal
    reject_sigma: float = 4.0  # w-test threshold [sigma]
    min_redundancy: int = 1  # rows beyond the unknowns needed to test a pair
    use_half_cycle: bool = True  # keep pairs flagged half-cycle at both epochs
    nlos: str = "exclude"  # 'exclude' | 'keep' | 'correct'
    kernel: str = "none"  # robust weights of the survivors: none, huber, cauchy, gemanmcclure, dcs, tukey
    kernel_threshold: float | None = None  # [sigma]; None = the kernel's default
    clock_jump_m: float = 1000.0  # phase vs code clock change disagreeing by more: clocks not tied
    doppler_test: bool = True
    residual_test: bool = True

    def __post_init__(self):
        if self.nlos not in ("exclude", "keep", "correct"):
            raise ConfigError("graph.tdcp_nlos", f"'{self.nlos}' is not one of exclude, keep, correct")
        if self.kernel not in DEFAULT_THRESHOLDS:
            raise ConfigError("graph.tdcp_kernel", f"unknown kernel '{self.kernel}'")


@dataclass
class TdcpPairs:
    """TDCP pairs of a table: row k pairs with ``prev_row[k]`` (same satellite, epoch k-1)."""

    prev_row: np.ndarray  # (n,) int, -1 when no previous row
    cause: np.ndarray  # (n,) int8 index into CAUSES; 0 = valid TDCP
    y_m: np.ndarray  # (n,) corrected TDCP of eq. (1) [m] (NaN when not computable)
    sigma_m: np.ndarray  # (n,) sigma including the robust weight, sigma/sqrt(w) [m]
    weight: np.ndarray  # (n,) robust weight of valid rows (1 Gaussian), NaN otherwise
    dpos_ecef_m: np.ndarray  # (E,3) TDCP-only position change of pair (k-1, k) [m], NaN when unsolved
    dclock_m: dict  # system -> (E,) TDCP clock change delta_s [m]
    code_dclock_m: dict  # system -> (E,) clock change from the pseudoranges (median) [m]
    epoch_time_s: np.ndarray = field(default=None)

    @property
    def valid(self) -> np.ndarray:
        return self.cause == 0

    def clock_consistent(self, system: str, k: int, tol_m: float) -> bool:
        """Phase and code clock changes of pair (k-1, k) agree within ``tol_m`` (no one-sided clock step)."""
        a, b = self.dclock_m.get(system), self.code_dclock_m.get(system)
        if a is None or b is None or not (np.isfinite(a[k]) and np.isfinite(b[k])):
            return False
        return abs(a[k] - b[k]) < tol_m

    def summary(self, table: RangeTable) -> dict:
        """Counts for reports: pairs/satellites with a valid TDCP and slips by cause."""
        E = table.n_epochs
        has_prev = self.prev_row >= 0
        ep_valid = np.zeros(E, bool)
        ep_valid[table.epoch_idx[self.valid]] = True
        ep_pair = np.zeros(E, bool)
        ep_pair[table.epoch_idx[has_prev]] = True
        both_phase = has_prev & (self.cause != _C["no_phase"]) & (self.cause != _C["no_previous"])
        counts = {name: int(np.sum(self.cause == i)) for i, name in enumerate(CAUSES)}
        return {
            "epoch_pairs": max(E - 1, 0),
            "epoch_pairs_with_tdcp": int(ep_valid.sum()),
            "fraction_epoch_pairs_with_tdcp": float(ep_valid.sum() / max(E - 1, 1)),
            "sat_pairs": int(has_prev.sum()),
            "sat_pairs_with_phase": int(both_phase.sum()),
            "sat_pairs_with_tdcp": int(self.valid.sum()),
            "fraction_sat_pairs_with_tdcp": float(self.valid.sum() / max(has_prev.sum(), 1)),
            "mean_tdcp_per_pair": float(self.valid.sum() / max(ep_valid.sum(), 1)),
            "causes": counts,
        }


def _prev_rows(table: RangeTable, max_dt_s: float) -> np.ndarray:
    """Row of the same satellite at epoch k-1 (within ``max_dt_s``), vectorised by sorting."""
    n = len(table.epoch_idx)
    prev = np.full(n, -1)
    if n == 0:
        return prev
    ep = np.asarray(table.epoch_idx)
    order = np.lexsort((ep, table.sat))
    s, e = table.sat[order], ep[order]
    t = np.asarray(table.epoch_time_s, float)
    ok = (s[1:] == s[:-1]) & (e[1:] == e[:-1] + 1)
    ok &= (t[e[1:]] - t[e[:-1]]) <= max_dt_s
    prev[order[1:][ok]] = order[:-1][ok]
    return prev


def range_jacobian(sat_pos_ecef_m: np.ndarray, los: np.ndarray) -> np.ndarray:
    """d rho / d x of the geometric range with Sagnac term [-], (m,3)."""
    k = OMEGA_EARTH_RADPS / SPEED_OF_LIGHT_MPS
    s = sat_pos_ecef_m
    return -los + k * np.stack([-s[:, 1], s[:, 0], np.zeros(len(s))], axis=1)


def group_median(keys: np.ndarray, values: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Median of ``values`` per distinct integer ``keys``, vectorised (one sort instead of a loop of np.median).

    Returns (inverse, medians): ``medians[inverse]`` is each element's group median.
    """
    order = np.lexsort((values, keys))
    ks = keys[order]
    start = np.flatnonzero(np.r_[True, ks[1:] != ks[:-1]])
    cnt = np.diff(np.r_[start, len(ks)])
    v = values[order]
    med = 0.5 * (v[start + (cnt - 1) // 2] + v[start + cnt // 2])
    inv = np.empty(len(keys), dtype=np.intp)
    inv[order] = np.repeat(np.arange(len(start)), cnt)
    return inv, med


def _solve_batch(A, y, sw):
    """Weighted LS of y = A sol for a stack of small systems (P, M, U), rows weighted ``sw`` = sqrt(w)/sigma.

    Rows with ``sw`` = 0 (padding, rejected rows) do not count; a constellation
    column without rows is all zero, and the pseudo-inverse of the block
    matrix then equals that of the reduced system, so each pair is solved
    exactly as on its own. Returns (sol (P,U), residual (P,M), Baarda
    w-test statistic (P,M), 0 on unused rows).
    """
    Aw = A * sw[..., None]
    bw = y * sw
    N_inv = np.linalg.pinv(np.einsum("pmi,pmj->pij", Aw, Aw))  # 4-6 unknowns: one inverse serves the solve and the hat matrix
    sol = np.einsum("pij,pj->pi", N_inv, np.einsum("pmi,pm->pi", Aw, bw))
    res = y - np.einsum("pmi,pi->pm", A, sol)
    # Baarda's w-test: residual over its own sigma sqrt(1 - h_ii)
    h = np.einsum("pmi,pij,pmj->pm", Aw, N_inv, Aw)
    wt = np.where(sw > 0, res * sw / np.sqrt(np.maximum(1.0 - h, 1e-12)), 0.0)
    return sol, res, wt


def _residual_tests(p: SlipParams, ep: np.ndarray, J: np.ndarray, sys_i: np.ndarray, n_sys: int, yl: np.ndarray, sg: np.ndarray, thr: float):
    """Residual test and robust weights of every epoch pair at once (step 6 of the module docstring).

    ``ep`` (N,) epoch of each candidate row, sorted; ``J`` (N,3) range
    Jacobian; ``sys_i`` (N,) constellation index; ``yl`` (N,) linearised
    TDCP; ``sg`` (N,) sigma. The pairs are padded into a (P, M, 3+S) stack
    and the w-test rejection (worst row first, while above
    ``reject_sigma``) runs in rounds over all pairs still rejecting.
    Returns (cause (N,) int8, weight (N,), sol (P, 3+S), present (P, S), pair
    epochs (P,)).
    """
    N = len(ep)
    pe, start, cnt = np.unique(ep, return_index=True, return_counts=True)
    P, M, U = len(pe), int(cnt.max()) if N else 0, 3 + n_sys
    pi = np.repeat(np.arange(P), cnt)
    mi = np.arange(N) - start[pi]
    A = np.zeros((P, M, U))
    A[pi, mi, :3] = J
    A[pi, mi, 3 + sys_i] = 1.0
    y = np.zeros((P, M))
    y[pi, mi] = yl
    sig = np.ones((P, M))
    sig[pi, mi] = sg
    S = np.full((P, M), -1)
    S[pi, mi] = sys_i
    onehot = S[..., None] == np.arange(n_sys)  # (P, M, S)
    keep = S >= 0
    cause = np.zeros((P, M), dtype=np.int8)

    def drop_lone(active):
        # a constellation with one satellite only feeds its own clock change: no information, not testable
        per = np.sum(onehot & keep[..., None], axis=1)  # (P, S)
        lone = keep & np.take_along_axis(per == 1, np.maximum(S, 0), axis=1) & active[:, None]
        cause[lone] = _C["no_redundancy"]
        keep[lone] = False

    sol = np.zeros((P, U))
    testing = np.ones(P, bool)
    accepted = np.zeros(P, bool)
    drop_lone(testing)
    while testing.any():
        a = np.nonzero(testing)[0]
        ka = keep[a]
        n_rows = ka.sum(axis=1)
        n_su = np.sum(np.any(onehot[a] & ka[..., None], axis=1), axis=1)
        need = 3 + n_su + p.min_redundancy
        short = n_rows < need
        cause[a[short]] = np.where(ka[short], _C["no_redundancy"], cause[a[short]])
        keep[a[short]] = False
        testing[a[short]] = False
        a, ka, n_rows, need = a[~short], ka[~short], n_rows[~short], need[~short]
        if len(a) == 0:
            break
        s_a, _, wt = _solve_batch(A[a], y[a], np.where(ka, 1.0 / sig[a], 0.0))
        sol[a] = s_a
        worst = np.argmax(np.abs(wt), axis=1)
        big = np.abs(wt[np.arange(len(a)), worst]) > p.reject_sigma if p.residual_test else np.zeros(len(a), bool)
        done = ~big
        accepted[a[done]] = True
        testing[a[done]] = False
        whole = big & (n_rows - 1 < need)  # inconsistent and no row to spare: drop the pair
        cause[a[whole]] = np.where(ka[whole], _C["residual"], cause[a[whole]])
        keep[a[whole]] = False
        testing[a[whole]] = False
        one = np.nonzero(big & ~whole)[0]
        cause[a[one], worst[one]] = _C["residual"]
        keep[a[one], worst[one]] = False
        # a constellation left with one row can no longer be checked
        act = np.zeros(P, bool)
        act[a[one]] = True
        drop_lone(act)
    w = np.where(keep, 1.0, 0.0)
    if p.kernel != "none" and accepted.any():
        todo = accepted.copy()
        for _ in range(10):  # IRLS with the kernel's weights
            a = np.nonzero(todo)[0]
            if len(a) == 0:
                break
            ka = keep[a]
            s_a, res, _ = _solve_batch(A[a], y[a], np.where(ka, np.sqrt(w[a]) / sig[a], 0.0))
            sol[a] = s_a
            w_new = np.where(ka, np.maximum(error_model(p.kernel, thr).weight(res / sig[a]), 1e-6), 0.0)
            conv = np.max(np.abs(w_new - w[a]), axis=1) < 1e-4
            w[a] = w_new
            todo[a[conv]] = False
    keep &= accepted[:, None]
    present = np.any(onehot & keep[..., None], axis=1)
    return cause[pi, mi], np.where(keep, w, np.nan)[pi, mi], np.where(accepted[:, None], sol, np.nan), present & accepted[:, None], pe


def detect_slips(table: RangeTable, params: SlipParams | None = None, ref_pos_ecef_m: np.ndarray | None = None) -> TdcpPairs:
    """Pair every row with its satellite's previous epoch and run the tests of the module docstring.

    ``ref_pos_ecef_m`` (E,3): where to linearise the residual test (default
    ``table.ref_pos_ecef_m``); a pair with a NaN there is not tested and not
    used (``no_redundancy``). Metres of error there change the test by mm.
    """
    p = params or SlipParams()
    t = table
    n, E = len(t.epoch_idx), t.n_epochs
    prev = _prev_rows(t, p.max_dt_s)
    cause = np.full(n, _C["no_previous"], dtype=np.int8)
    y = np.full(n, np.nan)
    sigma = np.full(n, np.nan)
    weight = np.full(n, np.nan)
    dpos = np.full((E, 3), np.nan)
    systems = sorted(set(t.system.tolist())) if n else []
    dclk = {s: np.full(E, np.nan) for s in systems}
    code_dclk = {s: np.full(E, np.nan) for s in systems}
    out = TdcpPairs(prev, cause, y, sigma, weight, dpos, dclk, code_dclk, np.asarray(t.epoch_time_s, float))
    if n == 0:
        return out
    k = np.nonzero(prev >= 0)[0]  # later rows of the pairs
    j = prev[k]
    c = np.zeros(len(k), dtype=np.int8)

    def mark(bad, name):
        c[(c == 0) & bad] = _C[name]

    phase = np.asarray(t.phase_cyc, float)
    code = np.asarray(t.raw_code_m, float)
    lli = np.asarray(t.lli, int)
    pos_ok = np.all(np.isfinite(t.sat_pos_ecef_m), axis=1) & np.isfinite(np.asarray(t.sat_clock_s, float))
    usable = np.asarray(t.usable, bool) & pos_ok & np.isfinite(t.wavelength_m)
    mark(~(np.isfinite(phase[k]) & np.isfinite(phase[j])), "no_phase")
    mark(~(np.isfinite(code[k]) & np.isfinite(code[j])), "no_code")
    mark(~(usable[k] & usable[j]), "unusable")
    mark((lli[k] & LLI_LOSS_OF_LOCK) > 0, "lli")
    hk, hj = (lli[k] & LLI_HALF_CYCLE) > 0, (lli[j] & LLI_HALF_CYCLE) > 0
    mark(hk != hj, "half_cycle")
    if not p.use_half_cycle:
        mark(hk & hj, "half_cycle")
    if p.nlos == "exclude":
        mark(t.nlos.flag[k] | t.nlos.flag[j], "nlos")
    lam = np.asarray(t.wavelength_m, float)[k]
    ek = t.epoch_idx[k]
    dt = np.asarray(t.epoch_time_s, float)[ek] - np.asarray(t.epoch_time_s, float)[t.epoch_idx[j]]
    with np.errstate(invalid="ignore"):
        dphi = phase[k] - phase[j]
        zero = lambda a: np.where(np.isfinite(a), a, 0.0)
        iono, tropo, sclk = zero(t.iono_m), zero(t.tropo_m), np.asarray(t.sat_clock_s, float)
        yy = lam * dphi + SPEED_OF_LIGHT_MPS * (sclk[k] - sclk[j]) + (iono[k] - iono[j]) - (tropo[k] - tropo[j])
        if p.nlos == "correct":
            yy = yy - (zero(t.nlos.delay_m)[k] - zero(t.nlos.delay_m)[j])
    sysk = t.system[k]
    # Doppler test, per epoch pair and constellation after removing the median (common clock steps)
    if p.doppler_test:
        dop = np.asarray(t.doppler_hz, float)
        have = (c == 0) & np.isfinite(dop[k]) & np.isfinite(dop[j])
        diff = dphi + 0.5 * (dop[k] + dop[j]) * dt
        idx = np.nonzero(have)[0]
        if len(idx):
            key = ek[idx].astype(np.int64) * 64 + np.searchsorted(systems, sysk[idx])
            inv, med = group_median(key, diff[idx])
            bad = np.zeros(len(k), bool)
            bad[idx] = np.abs(diff[idx] - med[inv]) > p.doppler_tol_cyc
            mark(bad, "doppler")
    # geometry at the reference positions (per-epoch WLS fixes)
    ref = ref_pos_ecef_m if ref_pos_ecef_m is not None else t.ref_pos_ecef_m
    ref = np.asarray(ref, float) if ref is not None else np.full((E, 3), np.nan)
    el = np.asarray(t.elev_rad, float)[k]
    sig = p.sigma_m / np.sin(np.clip(np.where(np.isfinite(el), el, np.pi / 2), p.min_elev_rad, np.pi / 2))
    y[k] = yy
    thr = p.kernel_threshold if p.kernel_threshold is not None else DEFAULT_THRESHOLDS[p.kernel]
    pr = np.asarray(t.pseudorange_m, float)
    # residual test (6), all epoch pairs at once; geometry at the reference positions
    cand = np.nonzero(c == 0)[0]
    cand = cand[np.argsort(ek[cand], kind="stable")]
    e_c = ek[cand]
    ref_ok = np.all(np.isfinite(ref), axis=1)
    ok = ref_ok[e_c] & ref_ok[e_c - 1]
    c[cand[~ok]] = _C["no_redundancy"]
    cand, e_c = cand[ok], e_c[ok]
    if len(cand):
        rk, rj = k[cand], j[cand]
        rng_k, los_k = geometric_range(t.sat_pos_ecef_m[rk], ref[e_c])
        rng_j, _ = geometric_range(t.sat_pos_ecef_m[rj], ref[e_c - 1])
        # linearised (1) with x_k = ref_k + dx_k, x_{k-1} = ref_{k-1}; J_k ~ J_{k-1} to 1e-4 in the unknown dx
        Jk = range_jacobian(t.sat_pos_ecef_m[rk], los_k)
        yl = y[rk] - (rng_k - rng_j)
        s_i = np.searchsorted(systems, sysk[cand])
        # clock change seen by the code (median per pair and constellation), for the clock tie
        gk = e_c.astype(np.int64) * 64 + s_i
        inv, med = group_median(gk, (pr[rk] - rng_k) - (pr[rj] - rng_j))
        first = np.unique(inv, return_index=True)[1]
        for si, sname in enumerate(systems):
            f = first[s_i[first] == si]
            code_dclk[sname][e_c[f]] = med[inv[f]]
        cc, ww, sol, present, pe = _residual_tests(p, e_c, Jk, s_i, len(systems), yl, sig[cand], thr)
        c[cand] = cc
        good = np.isfinite(ww)
        weight[rk[good]] = ww[good]
        sigma[rk[good]] = sig[cand][good] / np.sqrt(ww[good])
        acc = np.all(np.isfinite(sol), axis=1)
        dpos[pe[acc]] = ref[pe[acc]] - ref[pe[acc] - 1] + sol[acc, :3]
        for si, sname in enumerate(systems):
            m = present[:, si]
            dclk[sname][pe[m]] = sol[m, 3 + si]
    cause[k] = c
    # rows that are valid must have a sigma (defensive: a pair dropped above keeps its cause)
    bad = (cause == 0) & ~np.isfinite(sigma)
    cause[bad] = _C["no_redundancy"]
    return out
