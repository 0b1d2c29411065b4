"""Shared machinery of the graph estimators: input checks, initial values,
clock-jump detection, building one epoch's factors, and the output arrays."""

from __future__ import annotations

from dataclasses import dataclass, field

import gtsam
import numpy as np

from fgnlos.errors import InputError
from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS
from fgnlos.gnss.geometry import geometric_range
from fgnlos.gnss.types import RangeTable, Solution

from .params import GraphParams
from fgnlos.factors.base import FactorRows, LinearRowDiagnostics, add_rows
from fgnlos.error_models import is_gaussian

from .sources import DopplerSource, EpochContext, EpochKeys, MotionSource, PseudorangeSource, clock_key, drift_key, linear_factor, pos_key, vel_key

C = SPEED_OF_LIGHT_MPS
# Final robust weight below which a row counts as rejected: it carries less than a tenth of the
# information its sigma states (effective sigma sigma/sqrt(w) more than 3.2 times the stated one).
# A 3-sigma outlier test would remove such rows: Cauchy (k 2.385) gives it beyond 7.2 sigma, Huber
# (k 1.345) beyond 13.5 sigma, Geman-McClure (k 2) beyond 2.6 sigma, Tukey 0 beyond 4.69 sigma.
# Rows with weight < 0.5 stay counted as down-weighted (Solution.n_downweighted).
REJECT_WEIGHT = 0.1
DOWN_WEIGHT = 0.5
# kinds whose sources apply their error model themselves (native robust factors, IRLS); so do sources with
# ``applies_error_model = True`` (odometry). The engine gives the others' linear rows their kind's model.
_OWN_MODELS = ("pseudorange", "nlos_mirrored", "doppler", "tdcp")
BRIDGED = "bridged: no usable satellites"  # status of an epoch solved by the motion model alone (position kept)


class EpochRows:
    """The valid row indices of each epoch, computed when asked (``rows[k]``).

    A list of one array per epoch cost about 230 bytes per epoch for the
    whole drive (1.7 MB for 2 hours); this keeps the epoch bounds only (and
    the row order when the table is not sorted by epoch), so the estimator's
    memory does not grow with the drive beyond its inputs and outputs.
    """

    def __init__(self, epoch_idx: np.ndarray, valid: np.ndarray, n_epochs: int):
        ep = np.asarray(epoch_idx)
        self._order = None if len(ep) < 2 or bool(np.all(ep[1:] >= ep[:-1])) else np.argsort(ep, kind="stable")
        self._bounds = np.searchsorted(ep if self._order is None else ep[self._order], np.arange(n_epochs + 1))
        self._valid = valid
        self._n = n_epochs
        self._last = (-1, None)  # an epoch's rows are asked for several times in a row

    def __len__(self) -> int:
        return self._n

    def __getitem__(self, k: int) -> np.ndarray:
        k = int(k)
        if self._last[0] == k:
            return self._last[1]
        if not 0 <= k < self._n:
            raise IndexError(k)
        a, b = self._bounds[k], self._bounds[k + 1]
        if self._order is None:
            r = a + np.flatnonzero(self._valid[a:b])  # sorted table: rows in table order
        else:
            r = self._order[a:b]
            r = r[self._valid[r]]
        self._last = (k, r)
        return r


@dataclass
class Prepared:
    """Validated, per-epoch view of a RangeTable (per-row masks, no per-epoch lists)."""

    table: RangeTable
    t_s: np.ndarray  # (E,) seconds since the first epoch
    pr_m: np.ndarray  # (n,) pseudorange as the estimator uses it (NLOS delay already subtracted)
    valid: np.ndarray  # (n,) bool usable pseudorange rows
    doppler_ok: np.ndarray  # (n,) bool
    rows: EpochRows  # rows[k]: valid row indices of epoch k
    init_pos: np.ndarray  # (E,3) initial fixes (init Solution, else table.ref_pos_ecef_m), NaN when none

    @property
    def system(self) -> np.ndarray:
        """(n,) '<U1' constellation letter of every row (made on request; per epoch use :meth:`system_of`)."""
        return self.table.sat.astype("<U1")

    def system_of(self, rows: np.ndarray) -> np.ndarray:
        return self.table.sat[rows].astype("<U1")

    def systems_at(self, k: int) -> list[str]:
        return sorted(set(self.system_of(self.rows[k]).tolist()))

    def enough(self, k: int) -> str:
        """'' when epoch k alone determines position and its clocks, else why not."""
        n = len(self.rows[k])
        need = 3 + len(self.systems_at(k))
        if n == 0:
            return "no usable satellites"
        return "" if n >= need else f"too few satellites: {n} usable for {need} states"


def prepare(table: RangeTable, params: GraphParams, init: Solution | None) -> Prepared:
    """Check the table and pick the usable rows of each epoch.

    A row is used when ``usable`` and its pseudorange, sigma and satellite
    position are finite (a NaN there is dropped, not propagated). Epoch times
    must be finite; the window and batch graphs need them strictly increasing
    (two epochs with the same time raise :class:`InputError`).
    """
    t = table
    n = len(t.epoch_idx)
    E = t.n_epochs
    for name in ("sat", "pseudorange_m", "sat_pos_ecef_m", "sigma_m", "usable"):
        v = getattr(t, name)
        if v is None or len(v) != n:
            raise InputError(None, f"RangeTable.{name} has {0 if v is None else len(v)} rows, epoch_idx has {n}")
    if n and (t.epoch_idx.min() < 0 or t.epoch_idx.max() >= E):
        raise InputError(None, f"RangeTable.epoch_idx outside 0..{E - 1}")
    times = np.asarray(t.epoch_time_s, dtype=float)
    if not np.all(np.isfinite(times)):
        k = int(np.nonzero(~np.isfinite(times))[0][0])
        raise InputError(None, f"epoch {k}: time is not finite")
    if params.mode != "snapshot" and E > 1:
        d = np.diff(times)
        if np.any(d <= 0):
            k = int(np.nonzero(d <= 0)[0][0])
            what = "the same time" if d[k] == 0 else "decreasing times"
            raise InputError(None, f"epochs {k} and {k + 1} have {what} ({times[k]:.3f} / {times[k + 1]:.3f} GPS s): the {params.mode} graph needs increasing epoch times")
    # RangeTable convention: an NLOS delay is already subtracted from pseudorange_m
    # (nlos.delay_m only records it), as in fgnlos.gnss.wls.solve_wls.
    pr = np.asarray(t.pseudorange_m, dtype=float)
    with np.errstate(invalid="ignore"):
        valid = (
            np.asarray(t.usable, dtype=bool)
            & np.isfinite(pr)
            & np.all(np.isfinite(t.sat_pos_ecef_m), axis=1)
            & np.isfinite(t.sigma_m)
            & (t.sigma_m > 0)
        )
        if t.doppler_hz is not None and t.wavelength_m is not None and t.sat_vel_ecef_mps is not None:
            dop = valid & np.isfinite(t.doppler_hz) & np.isfinite(t.wavelength_m) & (t.wavelength_m > 0) & np.all(np.isfinite(t.sat_vel_ecef_mps), axis=1)
        else:
            dop = np.zeros(n, dtype=bool)
    if not params.use_doppler or params.motion != "cv":
        dop[:] = False
    # the initial fixes: a view of the given ones when complete (E x 3 floats less), else a merged copy
    ref = t.ref_pos_ecef_m if t.ref_pos_ecef_m is not None and len(t.ref_pos_ecef_m) == E else None
    if init is not None:
        if len(init.epoch_time_s) != E or not np.allclose(init.epoch_time_s, times, atol=1e-3, equal_nan=True):
            raise InputError(None, f"init solution '{init.method}' has {len(init.epoch_time_s)} epochs not matching the table's {E}")
        ok = np.all(np.isfinite(init.pos_ecef_m), axis=1)
    if (init is not None and ok.all()) or (init is None and ref is not None):
        init_pos = np.asarray(init.pos_ecef_m if init is not None else ref, dtype=float).view()
        init_pos.flags.writeable = False  # the caller's array: read only
    else:
        init_pos = np.full((E, 3), np.nan)
        if ref is not None:
            init_pos[:] = ref
        if init is not None:
            init_pos[ok] = init.pos_ecef_m[ok]
    return Prepared(t, times - times[0] if E else times, pr, valid, dop, EpochRows(t.epoch_idx, valid, E), init_pos)


@dataclass
class State:
    """Estimate (or prediction) of one epoch's states; clocks in seconds."""

    pos: np.ndarray
    clocks: dict
    vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    drift: float = 0.0

    def predict(self, dt: float) -> "State":
        return State(self.pos + self.vel * dt, {s: b + self.drift * dt for s, b in self.clocks.items()}, self.vel.copy(), self.drift)


def median_clocks(prep: Prepared, k: int, pos: np.ndarray, geometry=None) -> dict:
    """Per-constellation clock [s] from the median residual at ``pos`` (robust to a few outliers).

    ``geometry``: (range, los) of the epoch's rows at ``pos`` when already computed.
    """
    rows = prep.rows[k]
    if len(rows) == 0:
        return {}
    rng, _ = geometry if geometry is not None else geometric_range(prep.table.sat_pos_ecef_m[rows], pos)
    res = prep.pr_m[rows] - rng
    sys = prep.system_of(rows)
    out = {}
    for s in sorted(set(sys.tolist())):
        r = np.sort(res[sys == s])  # np.median costs 25 us per call on these few values
        m = len(r) // 2
        out[s] = float(r[m] if len(r) % 2 else 0.5 * (r[m - 1] + r[m])) / C
    return out


class Builder:
    """Creates the keys, initial values and factors of one epoch of a chain."""

    def __init__(self, prep: Prepared, params: GraphParams, extra_sources=()):
        self.prep = prep
        self.p = params
        self.sources = list(extra_sources) + [PseudorangeSource(params)]
        if params.mode != "snapshot":
            self.sources.append(MotionSource(params))
            if params.use_doppler and params.motion == "cv":
                self.sources.append(DopplerSource(params))
        self.claimed = np.zeros(len(prep.pr_m), dtype=bool)
        # the configured models of the linear-row kinds (motion, odometry, height, user sources)
        self.row_models = [None if src.name in _OWN_MODELS or getattr(src, "applies_error_model", False)
                           or is_gaussian(params.error_model(src.name)) else params.error_model(src.name) for src in self.sources]

    def epoch(self, k: int, guess: State, prev: EpochKeys | None = None, dt: float | None = None, prev_state: State | None = None, prev_values=None):
        """Build epoch k. ``guess`` is the prediction (or the fix at a chain start).

        The constellations with a clock state are those measured at k plus
        those of the previous epoch (bridged by the clock model). A clock
        whose measured median residual disagrees with the prediction by more
        than ``clock_jump_m`` is a receiver clock jump: it is re-initialised
        from the residuals and not tied to the previous epoch.
        ``prev_state``/``prev_values``: the previous epoch's initial State and
        its ``ctx.values`` (linearisation point of the linear between-epoch
        factor, exact at any point). Returns (ctx, init State).
        """
        p, prep = self.p, self.prep
        rows_k = prep.rows[k]
        geom = geometric_range(prep.table.sat_pos_ecef_m[rows_k], np.asarray(guess.pos, dtype=float)) if len(rows_k) else None
        measured = median_clocks(prep, k, guess.pos, geom)
        systems = sorted(set(measured) | set(prev.clocks if prev is not None else ()))
        clocks, linked = {}, {}
        for s in systems:
            has_prev = prev is not None and s in prev.clocks
            pred = guess.clocks.get(s)
            if s in measured and (not has_prev or pred is None or abs(measured[s] - pred) * C > p.clock_jump_m):
                clocks[s] = measured[s]
                linked[s] = False
            else:
                clocks[s] = pred
                linked[s] = has_prev
        use_v = p.mode != "snapshot" and p.motion == "cv"
        keys = EpochKeys(k, pos_key(k), vel_key(k) if use_v else None, drift_key(k), {s: clock_key(s, k) for s in systems})
        ctx = EpochContext(
            table=prep.table, params=p, k=k, t_s=float(prep.t_s[k]), dt_s=dt, rows=prep.rows[k], pr_m=prep.pr_m,
            doppler_ok=prep.doppler_ok, keys=keys, prev=prev, linked=linked, lin_pos_ecef_m=np.asarray(guess.pos, dtype=float),
            claimed=self.claimed, prev_state=prev_state, prev_values=prev_values, valid=prep.valid,
        )
        if geom is not None:
            ctx.los_rows, ctx.rng, ctx.los = rows_k, geom[0], geom[1]  # rows_k is sorted (epoch_rows keeps table order)
        init = State(np.asarray(guess.pos, dtype=float), clocks, np.asarray(guess.vel, dtype=float), float(guess.drift))
        ctx.init_state = init
        v = ctx.values
        v.insertPoint3(keys.x, init.pos)
        x0 = ctx.x0
        x0[keys.x] = init.pos
        for s, key in keys.clocks.items():
            # the keyword picks the double overload by name: 8 us instead of 22 us of pybind11 trying
            # the 45 typed overloads before it (a clock must be a double: PseudorangeFactor's key)
            v.insert(key, c=float(clocks[s]))
            x0[key] = clocks[s]
        stamps = [keys.x] + list(keys.clocks.values())
        if p.mode != "snapshot":
            v.insert(keys.d, np.array([init.drift]))  # a 1-vector (see sources.drift_key)
            x0[keys.d] = init.drift
            stamps.append(keys.d)
            if keys.v is not None:
                v.insertPoint3(keys.v, init.vel)
                x0[keys.v] = init.vel
                stamps.append(keys.v)
        if prev is not None and prev_state is not None:
            x0[prev.x] = prev_state.pos
            x0[prev.d] = prev_state.drift
            if prev.v is not None:
                x0[prev.v] = prev_state.vel
            for s, key in prev.clocks.items():
                x0[key] = prev_state.clocks[s]
        ctx.stamps.update({key: ctx.t_s for key in stamps})
        for src, model in zip(self.sources, self.row_models):
            if model is None:
                src.add(ctx)
            else:
                _add_with_model(src, model, ctx)
        if ctx.linear:
            lin = gtsam.Values(ctx.values)
            if prev_values is not None:
                lin.insert(prev_values)
            ctx.graph.add(linear_factor(ctx.linear, lin, x0, ctx.eliminate))
        return ctx, init


def _add_with_model(src, model, ctx) -> None:
    """Run ``src`` and give the linear rows it added the error model of its kind (:func:`fgnlos.factors.base.add_rows`).

    For sources that do not apply an error model themselves (motion, height,
    a user's source): their weight-1 report of those rows is replaced by the
    model's.
    """
    n_lin, n_diag = len(ctx.linear), len(ctx.diagnostics)
    src.add(ctx)
    new = ctx.linear[n_lin:]
    if not new:
        return
    del ctx.linear[n_lin:]
    ctx.diagnostics[n_diag:] = [g for g in ctx.diagnostics[n_diag:] if type(g) is not LinearRowDiagnostics]
    add_rows(ctx, src.name, src.name, new, model)


def read_state(values, keys: EpochKeys) -> State:
    """State of an epoch from a gtsam.Values."""
    pos = values.atPoint3(keys.x)
    clocks = {s: values.atDouble(key) for s, key in keys.clocks.items()}
    vel = values.atPoint3(keys.v) if keys.v is not None else np.zeros(3)
    drift = float(values.atVector(keys.d)[0]) if values.exists(keys.d) else 0.0
    return State(np.asarray(pos, dtype=float), clocks, np.asarray(vel, dtype=float), float(drift))


class _FinalState:
    """Type of :data:`FINAL_STATE`."""

    def __repr__(self) -> str:
        return "FINAL_STATE"


# ``values`` argument of Output.record: the state given is the final estimate, but there is no
# gtsam.Values of it (the window smoother reads its states key by key: 40 us per epoch less).
FINAL_STATE = _FinalState()


@dataclass
class SourceCounts:
    """Rows of one factor source over a run (the epochs the estimator built).

    ``used``: rows it put into the graph; ``downweighted``/``rejected``: of
    those, rows whose robust weight at the final estimate is below
    :data:`DOWN_WEIGHT` (0.5) / :data:`REJECT_WEIGHT` (0.1); ``excluded``:
    cause -> rows it left out (not in the graph at all).
    """

    used: int = 0
    downweighted: int = 0
    rejected: int = 0
    excluded: dict = field(default_factory=dict)

    @property
    def n_excluded(self) -> int:
        return int(sum(self.excluded.values()))

    def as_dict(self) -> dict:
        """The ``metrics.json`` form (docs/conventions.md)."""
        return {"used": int(self.used), "downweighted": int(self.downweighted), "rejected_weight": int(self.rejected),
                "excluded": int(self.n_excluded), "excluded_by": {k: int(v) for k, v in sorted(self.excluded.items())}}


class Output:
    """Per-epoch and per-row results being filled in by an estimator.

    ``per_row=False`` (what :func:`run_graph` needs) keeps only what the
    Solution needs: no per-row robust weights (``row_weight`` /
    ``doppler_weight`` None, 16 bytes per table row) and no velocity/drift
    arrays (``vel``/``drift`` None); those are outputs of
    ``run_graph_detailed`` only. :meth:`solution` hands its arrays over to
    the Solution without copies (call it once, at the end).
    """

    def __init__(self, prep: Prepared, per_row: bool = True, covariance: bool = True):
        E, n = prep.table.n_epochs, len(prep.pr_m)
        self.prep = prep
        self.want_covariance = covariance  # False: the estimators skip the marginals (cov_ecef stays NaN)
        self.pos = np.full((E, 3), np.nan)
        self.vel = np.full((E, 3), np.nan) if per_row else None
        self.drift = np.full(E, np.nan) if per_row else None
        self.clocks: dict = {}
        self.status = np.array([""] * E, dtype=object)
        self.n_used = np.zeros(E, dtype=int)
        self.n_down = np.zeros(E, dtype=int)
        self.row_used = np.zeros(n, dtype=bool)
        self.cov_ecef = np.full((E, 3, 3), np.nan)  # marginal covariance of each epoch's position [m^2], ECEF
        self.row_weight = np.full(n, np.nan) if per_row else None
        self.doppler_weight = np.full(n, np.nan) if per_row else None
        self.sources: dict = {}  # source name -> SourceCounts over the run

    def covariance(self, k: int, cov) -> None:
        """Store the estimator's marginal covariance (3,3) [m^2, ECEF] of epoch k's position at its final estimate."""
        self.cov_ecef[k] = cov

    def record(self, ctx: EpochContext, state: State, values=None, weights=None) -> None:
        """Store epoch ``ctx.k`` at its final estimate; robust weights from the sources' diagnostics.

        Each group of rows a source reported (``ctx.diagnostics``, the
        :class:`fgnlos.factors.base.RowDiagnostics` interface; plus any
        legacy ``ctx.records``) gives its weights at ``state``/``values``.
        ``weights`` (index in the epoch's graph -> weight) overrides them
        (GNC). ``values`` may be :data:`FINAL_STATE` (``state`` is the final
        estimate, no gtsam.Values built) when no group ``needs_values``.
        """
        k = ctx.k
        self.pos[k] = state.pos
        if self.vel is not None:
            self.vel[k] = state.vel if ctx.keys.v is not None else np.nan
            self.drift[k] = state.drift
        for s, b in state.clocks.items():
            self.clocks.setdefault(s, np.full(len(self.pos), np.nan))[k] = b * C
        self.n_used[k] = ctx.n_used
        # Contract: '' = solved from measurements; a position kept from the
        # motion model alone is solved too, but says so.
        self.status[k] = "" if ctx.n_used else BRIDGED
        n_down = 0
        groups = ctx.diagnostics if not ctx.records else list(ctx.diagnostics) + FactorRows.of_records(ctx.records)
        for g in groups:
            kind = g.kind
            st = self.sources.get(g.source)
            if st is None:
                st = self.sources[g.source] = SourceCounts()
            if kind == "excluded":
                ex = st.excluded
                for cause, n in g.counts.items():
                    ex[cause] = ex.get(cause, 0) + n
                continue
            rows = g.rows
            if len(rows) == 0:
                continue
            w = np.asarray(weights, dtype=float)[g.index] if weights is not None else g.weights(state, values)
            down = int(np.count_nonzero(w < DOWN_WEIGHT))
            st.used += len(rows)
            st.downweighted += down
            st.rejected += int(np.count_nonzero(w < REJECT_WEIGHT))
            if kind == "doppler":
                if self.doppler_weight is not None:
                    self.doppler_weight[rows] = w
                continue
            if kind == "tdcp" or not getattr(g, "table_rows", True):  # counted per source, no pseudorange weight
                continue
            if kind == "pseudorange":
                self.row_used[rows] = True
            if self.row_weight is not None:
                self.row_weight[rows] = w
            n_down += down
        self.n_down[k] = n_down

    def _dops(self, pos: np.ndarray, chunk: int = 256):
        """HDOP/PDOP/GDOP per epoch of the used rows, ``chunk`` epochs at a time.

        :func:`fgnlos.gnss.wls.dops` builds (rows, 3+S, 3+S) arrays: over a
        2-hour drive at once that was a 20 MB transient, the largest
        allocation of the whole window run; in chunks it stays bounded.
        """
        from fgnlos.gnss.wls import dops

        t, rows = self.prep.table, self.prep.rows
        E = t.n_epochs
        out = tuple(np.full(E, np.nan) for _ in range(3))
        if len(t.epoch_idx) == 0:
            return out
        def chunk_rows(a, b):
            lo, hi = rows._bounds[a], rows._bounds[b]
            return np.arange(lo, hi) if rows._order is None else rows._order[lo:hi]

        starts = range(0, E, chunk)
        sys_list = sorted(set().union(*(np.unique(t.sat[chunk_rows(a, min(a + chunk, E))].astype("<U1")).tolist() for a in starts)))
        for a in starts:
            b = min(a + chunk, E)
            r = chunk_rows(a, b)
            if len(r) == 0:
                continue
            res = dops(t.epoch_idx[r] - a, b - a, self.prep.system_of(r), t.sat_pos_ecef_m[r], pos[a:b], self.row_used[r], sys_list)
            for o, v in zip(out, res):
                o[a:b] = v
        return out

    def fail(self, k: int, reason: str) -> None:
        self.pos[k] = np.nan
        self.cov_ecef[k] = np.nan
        self.status[k] = reason

    def solution(self, method: str, wall_s: float, max_gdop: float | None = None) -> Solution:
        prep = self.prep
        t = prep.table
        pos = self.pos  # handed over, not copied (the Output is finished)
        hdop, pdop, gdop = self._dops(pos)
        status = self.status
        if max_gdop is not None:
            bad = np.isfinite(gdop) & (gdop > max_gdop)
            for k in np.nonzero(bad)[0]:
                status[k] = f"GDOP {gdop[k]:.1f} above limit {max_gdop:g}"
            pos[bad] = np.nan
        solved = np.all(np.isfinite(pos), axis=1)
        for k in np.nonzero(~solved & (status == ""))[0]:
            status[k] = "unsolved"
        used = self.row_used
        E = t.n_epochs
        n_nlos = np.bincount(t.epoch_idx[used & t.nlos.flag], minlength=E)
        n_corr = np.bincount(t.epoch_idx[used & t.nlos.flag & (np.nan_to_num(t.nlos.delay_m) > 0)], minlength=E)
        clocks = self.clocks
        for v in clocks.values():
            v[~solved] = np.nan
        self.n_used[~solved] = 0
        self.n_down[~solved] = 0
        from fgnlos.gnss.wls import ecef_to_enu_cov

        return Solution(
            method=method, epoch_time_s=np.asarray(t.epoch_time_s, dtype=float), pos_ecef_m=pos, clock_m=clocks,
            n_used=self.n_used, n_nlos=n_nlos, n_corrected=n_corr,
            n_downweighted=self.n_down, hdop=hdop, pdop=pdop, status=status, wall_s=wall_s,
            cov_enu_m2=ecef_to_enu_cov(pos, self.cov_ecef),
        )
