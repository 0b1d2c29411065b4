"""The one fixed-lag loop (fgnlos.graph.smoother.fixed_lag) with a toy state model: a 1-D random walk.

States x_k (1-vector), measurements z_k with sigma r, x_k - x_{k-1} with sigma q:
with a lag shorter than one epoch every epoch is reported right after its own
update, so the reported values are the Kalman filter's; with a long lag each
chain is reported at its end, so they are the chain's least-squares solution.
"""

import gtsam
import numpy as np

from fgnlos.graph.smoother import LAG_TOLERANCE_S, fixed_lag

R_SIGMA, Q_SIGMA = 2.0, 0.5


class Ctx:
    def __init__(self, k, t_s):
        self.k, self.t_s, self.rows = k, t_s, np.array([k])
        self.key = gtsam.symbol("q", k)
        self.graph, self.values, self.stamps = gtsam.NonlinearFactorGraph(), gtsam.Values(), {self.key: t_s}


class RandomWalk:
    relin_iterations = 0

    def __init__(self, z, lag_s, fail=(), gaps=()):
        self.z, self.lag_s, self.fail, self.gaps = z, lag_s, set(fail), set(gaps)

    def interrupt(self, k, chain):
        if k in self.fail:
            return True, "no data"
        return (chain is not None and k in self.gaps), ""

    def _ctx(self, k, prev=None):
        c = Ctx(k, float(k))
        c.values.insert(c.key, vector=np.array([self.z[k]]))
        c.graph.add(gtsam.PriorFactorVector(c.key, np.array([self.z[k]]), gtsam.noiseModel.Isotropic.Sigma(1, R_SIGMA)))
        if prev is not None:
            c.graph.add(gtsam.BetweenFactorVector(prev.key, c.key, np.zeros(1), gtsam.noiseModel.Isotropic.Sigma(1, Q_SIGMA)))
        return c

    def start(self, k):
        return self._ctx(k), ""

    def step(self, k, chain):
        return self._ctx(k, chain.last_ctx)

    def new_smoother(self):
        return gtsam.IncrementalFixedLagSmoother(self.lag_s + LAG_TOLERANCE_S, gtsam.ISAM2Params())

    def estimate(self, chain, ctx):
        return float(chain.smoother.calculateEstimateVector(ctx.key)[0])

    def report(self, out, chain, ctx):
        out.reported.append((ctx.k, self.estimate(chain, ctx)))


class Out:
    def __init__(self):
        self.reported, self.failed = [], {}

    def fail(self, k, reason):
        self.failed[k] = reason


def _kalman(z):
    x, P, out = z[0], R_SIGMA**2, [z[0]]
    for zk in z[1:]:
        P = P + Q_SIGMA**2
        g = P / (P + R_SIGMA**2)
        x, P = x + g * (zk - x), (1 - g) * P
        out.append(x)
    return np.array(out)


def _least_squares(z):
    n = len(z)
    A = np.vstack([np.eye(n) / R_SIGMA, (np.eye(n, k=1) - np.eye(n))[:-1] / Q_SIGMA])
    b = np.r_[z / R_SIGMA, np.zeros(n - 1)]
    return np.linalg.lstsq(A, b, rcond=None)[0]


def test_short_lag_reports_the_filtered_estimates():
    z = np.random.default_rng(0).normal(0.0, R_SIGMA, 12).cumsum() * 0.2
    out = Out()
    fixed_lag(RandomWalk(z, lag_s=0.5), out, len(z), np.arange(len(z), dtype=float))
    k, x = map(np.array, zip(*out.reported))
    assert list(k) == list(range(len(z))) and not out.failed
    np.testing.assert_allclose(x, _kalman(z), atol=1e-9)


def test_chains_end_at_interrupts_and_are_reported_smoothed():
    z = np.random.default_rng(1).normal(0.0, R_SIGMA, 10)
    out = Out()
    fixed_lag(RandomWalk(z, lag_s=100.0, fail=[3], gaps=[6]), out, len(z), np.arange(len(z), dtype=float))
    assert out.failed == {3: "no data"}
    got = dict(out.reported)
    assert sorted(got) == [0, 1, 2, 4, 5, 6, 7, 8, 9]  # each epoch once
    for chain in ([0, 1, 2], [4, 5], [6, 7, 8, 9]):
        np.testing.assert_allclose([got[k] for k in chain], _least_squares(z[chain]), atol=1e-9)
