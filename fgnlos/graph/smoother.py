"""The one fixed-lag smoother loop, parameterised by a state model.

The loop owns what every windowed estimator does: chains of epochs tied by
between-epoch factors, one smoother per chain, one ``update`` per epoch,
reporting each epoch with the estimate (and marginal covariance) it has
when it leaves the ``lag_s`` window, and losing only the un-reported epochs
of a chain when GTSAM fails. A *state model* says what the states are and
how an epoch's graph is built:

* :class:`fgnlos.graph.estimators.GnssStates`: ECEF position, velocity,
  clock bias per constellation and drift (``fgo_window*``);
* :class:`fgnlos.ins.estimator.InsStates`: Pose3/velocity/IMU bias and the
  clocks (``fgo_window_ins*``).

State model protocol (duck-typed):

* ``lag_s``, ``relin_iterations``: smoother settings;
* ``interrupt(k, chain) -> (end, reason)``: before epoch k; ``end`` closes
  the running chain (its epochs reported), ``reason`` (non-empty) fails
  epoch k and skips it;
* ``start(k) -> (ctx, reason)``: the first epoch of a chain (ctx None: fail
  k with ``reason``); ``step(k, chain) -> ctx``: a later epoch, from
  ``chain.last_ctx`` and ``chain.last_state``;
* ``new_smoother()``; ``estimate(chain, ctx)``: the newest epoch's state
  after the update (what the next prediction starts from);
* ``report(out, chain, ctx)``: store an epoch that leaves the window (or the
  chain ends) into the estimator's Output.

A ctx has ``k``, ``t_s`` (seconds since the first epoch), ``rows``,
``graph``, ``values`` and ``stamps``.
"""

from __future__ import annotations

from collections import deque

import numpy as np


def first_line(e: Exception) -> str:
    """First non-empty line of a GTSAM exception (its messages start with a newline), at most 80 characters."""
    lines = [ln.strip() for ln in str(e).splitlines() if ln.strip()]
    return (lines[0] if lines else type(e).__name__)[:80]


class Chain:
    """A run of epochs tied by between-factors in one smoother (ends at a gap, an outage or a failure)."""

    def __init__(self, smoother, k: int):
        self.smoother = smoother
        self.window: deque = deque()  # contexts still in the smoother, oldest first
        self.last_ctx = None
        self.last_state = None
        self.k_last = k  # last epoch put into the smoother
        self.k_last_meas = k  # last epoch with measurements
        self._values = None
        self.marginals = None  # set by the state model (its covariance source), reset per update

    def updated(self) -> None:
        self._values = None
        if self.marginals is not None and hasattr(self.marginals, "updated"):
            self.marginals.updated()

    def values(self):
        """``smoother.calculateEstimate()`` of the current update (computed once, on request)."""
        if self._values is None:
            self._values = self.smoother.calculateEstimate()
        return self._values


def fixed_lag(model, out, n_epochs: int, t_s: np.ndarray) -> None:
    """Run ``model`` over epochs 0..n_epochs-1 (times ``t_s`` [s]) into ``out`` (see the module docstring)."""
    chain: Chain | None = None

    def flush():
        while chain is not None and chain.window:
            model.report(out, chain, chain.window.popleft())

    for k in range(n_epochs):
        end, reason = model.interrupt(k, chain)
        if end:
            flush()
            chain = None
        if reason:
            out.fail(k, reason)
            continue
        if chain is None:
            ctx, reason = model.start(k)
            if ctx is None:
                out.fail(k, reason)
                continue
            chain = Chain(model.new_smoother(), k)
        else:
            ctx = model.step(k, chain)
        sm = chain.smoother
        try:
            sm.update(ctx.graph, ctx.values, ctx.stamps)
            for _ in range(model.relin_iterations):
                sm.update()
            chain.updated()
            state = model.estimate(chain, ctx)
        except RuntimeError as e:
            # The smoother is unusable: lose the un-reported epochs of this chain, restart.
            msg = f"graph solve failed: {first_line(e)}"
            for c in list(chain.window) + [ctx]:
                out.fail(c.k, msg)
            chain = None
            continue
        chain.window.append(ctx)
        chain.last_ctx, chain.last_state, chain.k_last = ctx, state, k
        if len(ctx.rows):
            chain.k_last_meas = k
        # Report the epochs the next update will marginalise, with the value
        # they have now (GTSAM drops keys with stamp < newest - lag).
        t_next = t_s[k + 1] if k + 1 < n_epochs else np.inf
        while chain.window and chain.window[0].t_s < t_next - model.lag_s:
            model.report(out, chain, chain.window.popleft())
    flush()
