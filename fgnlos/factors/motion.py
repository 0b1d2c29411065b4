"""Between-epoch motion and receiver-clock models (linear rows; the estimator stacks them into one native factor).

* :class:`MotionSource`: the position/velocity/clock states of
  :mod:`fgnlos.graph` (constant velocity or random walk, clock bias and
  drift, priors at a chain start).
* :class:`ClockSource`: the clocks of the NavState states of
  :mod:`fgnlos.ins` (one drift shared by the constellations, a constant
  inter-system bias).

All rows are linear in vector-space states, so they go into the epoch's
single linear factor (:func:`fgnlos.factors.base.linear_factor`): there is no
native GTSAM factor over Point3/double keys with these models.
"""

from __future__ import annotations

import numpy as np

from fgnlos.gnss.constants import SPEED_OF_LIGHT_MPS

from .base import I3, ONE, Z1, Z3, LinearRows

C = SPEED_OF_LIGHT_MPS


class MotionSource:
    """Between-epoch models: motion (cv / rw), clock bias and drift; priors at a chain start.

    Process noise (stated in :class:`fgnlos.graph.params.GraphParams`): constant velocity
    ``x_k - x_{k-1} - dt*v_k`` sigma ``a*dt^2/2 + floor*sqrt(dt)`` and
    ``v_k - v_{k-1}`` sigma ``a*dt``; random walk ``x_k - x_{k-1}`` sigma
    ``rw*dt``; clock ``b_k - b_{k-1} - dt*d_k`` sigma
    ``clock_sigma_m*sqrt(dt)/c``; drift ``d_k - d_{k-1}`` sigma
    ``drift_sigma_mps*sqrt(dt)/c``. Clock states are in seconds (GTSAM's
    pseudorange factors take seconds), hence the divisions by c.
    """

    name = "motion"

    def __init__(self, params):
        self.p = params

    def add(self, ctx) -> None:
        p, kk, L = self.p, ctx.keys, ctx.linear
        if ctx.prev is None:
            if kk.v is not None:
                L.append(LinearRows([(kk.v, I3)], np.zeros(3), p.vel_prior_sigma_mps))
            L.append(LinearRows([(kk.d, ONE)], np.zeros(1), p.drift_prior_sigma_mps / C))
            return
        dt = float(ctx.dt_s)
        pv = ctx.prev
        if kk.v is not None:
            s_pos = p.accel_sigma_mps2 * dt * dt / 2 + p.pos_sigma_floor_m * np.sqrt(dt)
            L.append(LinearRows([(pv.x, -I3), (kk.x, I3), (kk.v, -dt * I3)], Z3, s_pos))
            L.append(LinearRows([(pv.v, -I3), (kk.v, I3)], Z3, p.accel_sigma_mps2 * dt))
        else:
            L.append(LinearRows([(pv.x, -I3), (kk.x, I3)], Z3, p.rw_sigma_mps * dt))
        L.append(LinearRows([(pv.d, -ONE), (kk.d, ONE)], Z1, p.drift_sigma_mps * np.sqrt(dt) / C))
        s_clk = p.clock_sigma_m * np.sqrt(dt) / C
        for s, key in kk.clocks.items():
            if ctx.linked.get(s, False):
                L.append(LinearRows([(pv.clocks[s], -ONE), (key, ONE), (kk.d, -dt * ONE)], Z1, s_clk))


class ClockSource:
    """Receiver clocks between epochs of the INS states, plus an inter-system bias tie.

    Per constellation ``b_k - b_{k-1} - dt d_k = 0`` (sigma ``clock_sigma_m``,
    one drift ``d`` shared by the constellations: one oscillator) and
    ``d_k - d_{k-1} = 0`` (``drift_sigma_mps sqrt(dt)``). The inter-system
    bias (BeiDou clock minus GPS clock) is a receiver hardware delay, constant
    over a drive: a state ``isb^s = b^s - b^r`` per epoch (r = the first
    system, sorted) with ``isb^s_k - isb^s_{k-1} = 0``, sigma
    ``isb_sigma_m`` (a state because a 4-key row does not fit GTSAM's
    wrapped JacobianFactor). Without this tie the two
    clocks random-walk independently and a GPS + a BeiDou satellite (the
    typical "2 satellites left" of an urban outage) carry no position
    information at all: each pseudorange is absorbed by its own clock.
    """

    name = "clock"

    def add(self, ctx) -> None:
        p, one = ctx.params, ONE
        keys, prev = ctx.keys, ctx.prev
        ref = sorted(keys.clocks)[0] if keys.clocks else None
        # definition b^s - b^r - isb^s = 0 (3 keys, as the wrapped JacobianFactor allows); 5 cm, not tighter:
        # a 1 mm row next to the 1 m clock rows made iSAM2's factorisation fail as indeterminate
        for s, key in keys.isb.items():
            ctx.linear.append(LinearRows([(keys.clocks[s], one), (keys.clocks[ref], -one), (key, -one)], np.zeros(1), 0.05 / C))
        if ctx.start:
            return
        dt = float(ctx.dt_s)
        for s, key in keys.clocks.items():
            ctx.linear.append(LinearRows([(key, one), (prev.clocks[s], -one), (keys.d, -dt * one)], np.zeros(1), p.clock_sigma_m / C))
        ctx.linear.append(LinearRows([(keys.d, one), (prev.d, -one)], np.zeros(1), p.drift_sigma_mps * np.sqrt(dt) / C))
        for s, key in keys.isb.items():
            ctx.linear.append(LinearRows([(key, one), (prev.isb[s], -one)], np.zeros(1), p.isb_sigma_m / C))
