"""Error models: how a factor's whitened residual ``x = r / sigma`` is penalised.

One table (:data:`DEFAULT_THRESHOLDS`) and one class per model, each giving

* ``m_estimator()`` / ``noise(sigma)``: its GTSAM noise model
  (``gtsam.noiseModel.Robust.Create(mEstimator, Isotropic.Sigma(1, sigma))``,
  or the plain isotropic Gaussian), what a native GTSAM factor takes;
* ``weight(x)``: its IRLS weight ``w(x) = rho'(x) / x`` vectorised in numpy,
  the closed form of GTSAM 4.3's ``mEstimator::weight`` (tested equal to it),
  for estimators that reweight rows themselves (the TDCP slip tests, the
  reported robust weights) without one GTSAM call per row.

Thresholds are in sigmas of the whitened residual; the defaults are the
usual 95%-efficiency constants under Gaussian noise (Huber 1.345, Cauchy
2.3849, Tukey 4.6851; Geman-McClure 2 and DCS 1 as GTSAM's examples use).

Two mixture-type models complete the set, for factors whose measurement
may come from one of several distributions (a line-of-sight or an NLOS
pseudorange):

* :class:`MaxMixture` (Olson & Agarwal 2013, libRSF's ``MaxMixture``): of
  Gaussian components ``(w_i, mu_i, sigma_i)`` the one of largest likelihood
  at the residual is used; its error is ``[(r - mu_k)/sigma_k,
  sqrt(-2 ln(w_k/sigma_k / max_i(w_i/sigma_i)))]`` (the second row keeps the
  cost continuous in the switch between components). GTSAM has no native
  max-mixture noise model: :meth:`MaxMixture.noise` gives the chosen
  component's Gaussian for a residual (re-chosen at each relinearisation).
* :class:`Switchable` (Suenderhauf & Protzel 2012): the factor's residual
  times a switch ``s`` in [0, 1] with prior ``(1 - s) / xi``. Minimising
  ``s^2 x^2 + (1 - s)^2 / xi^2`` over ``s`` gives ``s* = phi/(phi + x^2)``
  with ``phi = 1/xi^2`` and the cost ``phi x^2 / (phi + x^2)``: Geman-McClure
  with ``c = 1/xi`` (the Black-Rangarajan duality). The switch is eliminated
  in closed form, so its GTSAM model is ``mEstimator.GemanMcClure(1/xi)`` and
  its weight ``s*^2``; ``switch(x)`` reports ``s*``.

No GTSAM import at module level: the config layer validates kernel names
with :data:`DEFAULT_THRESHOLDS` without loading GTSAM.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

# Kernel name -> default threshold [sigma]; 'none' is the Gaussian.
DEFAULT_THRESHOLDS: dict = {
    "none": None,
    "huber": 1.345,
    "cauchy": 2.3849,
    "gemanmcclure": 2.0,
    "dcs": 1.0,
    "tukey": 4.6851,
}
SWITCH_PRIOR_SIGMA = 1.0  # Suenderhauf & Protzel's switch prior sigma xi (Switchable default)


def _huber(k):
    return lambda x: np.minimum(1.0, k / np.maximum(np.abs(x), 1e-300))


def _cauchy(k):
    k2 = k * k
    return lambda x: k2 / (k2 + x * x)


def _gemanmcclure(k):
    k2 = k * k
    return lambda x: (k2 * k2) / (k2 + x * x) ** 2


def _dcs(k):  # GTSAM's DCS compares x^2 with c itself (not c^2)
    return lambda x: np.where(x * x > k, (2.0 * k / (k + x * x)) ** 2, 1.0)


def _tukey(k):
    k2 = k * k
    return lambda x: np.where(np.abs(x) <= k, (1.0 - x * x / k2) ** 2, 0.0)


_WEIGHTS = {"huber": _huber, "cauchy": _cauchy, "gemanmcclure": _gemanmcclure, "dcs": _dcs, "tukey": _tukey}
_GTSAM_NAMES = {"huber": "Huber", "cauchy": "Cauchy", "gemanmcclure": "GemanMcClure", "dcs": "DCS", "tukey": "Tukey"}


def _isotropic(sigma: float):
    import gtsam

    return gtsam.noiseModel.Isotropic.Sigma(1, float(sigma))


def noise(sigma: float, estimator=None):
    """1-D GTSAM noise model of standard deviation ``sigma`` [m]; robust when ``estimator`` (an m-estimator) is given.

    The m-estimator sees the whitened residual (residual / sigma), so its
    threshold is in sigmas. A plain function (no model object per call): the
    graph builds one per pseudorange row.
    """
    import gtsam

    base = gtsam.noiseModel.Isotropic.Sigma(1, float(sigma))
    return base if estimator is None else gtsam.noiseModel.Robust.Create(estimator, base)


@dataclass(frozen=True)
class ErrorModel:
    """Gaussian (``kernel='none'``) or one of GTSAM's m-estimators; threshold in sigmas."""

    kernel: str = "none"
    threshold: float | None = None  # None: the DEFAULT_THRESHOLDS entry

    def __post_init__(self):
        if self.kernel not in DEFAULT_THRESHOLDS:
            raise KeyError(self.kernel)
        if self.kernel != "none" and self.threshold is None:
            object.__setattr__(self, "threshold", DEFAULT_THRESHOLDS[self.kernel])

    @property
    def robust(self) -> bool:
        return self.kernel != "none"

    def m_estimator(self):
        """GTSAM ``noiseModel.mEstimator`` of this model; None for the Gaussian."""
        if not self.robust:
            return None
        import gtsam

        return getattr(gtsam.noiseModel.mEstimator, _GTSAM_NAMES[self.kernel]).Create(float(self.threshold))

    def noise(self, sigma: float, estimator=None):
        """1-D GTSAM noise model of standard deviation ``sigma`` [m], robust unless Gaussian.

        ``estimator``: a prebuilt :meth:`m_estimator` to share among factors.
        """
        return noise(sigma, estimator if estimator is not None else self.m_estimator())

    def weight_fn(self):
        """Vectorised ``w(x)`` (x whitened residual); None for the Gaussian (weight 1)."""
        return None if not self.robust else _WEIGHTS[self.kernel](float(self.threshold))

    def weight(self, x) -> np.ndarray:
        """IRLS weight at whitened residuals ``x`` (1 for the Gaussian)."""
        x = np.asarray(x, dtype=float)
        f = self.weight_fn()
        return np.ones_like(x) if f is None else f(x)


@dataclass(frozen=True)
class Switchable:
    """Switchable constraint with switch prior sigma ``xi``, the switch eliminated in closed form (module docstring)."""

    xi: float = SWITCH_PRIOR_SIGMA

    @property
    def phi(self) -> float:
        return 1.0 / (self.xi * self.xi)

    def switch(self, x) -> np.ndarray:
        """Optimal switch ``s* = phi / (phi + x^2)`` in [0, 1] at whitened residuals ``x``."""
        x = np.asarray(x, dtype=float)
        return self.phi / (self.phi + x * x)

    def weight(self, x) -> np.ndarray:
        return self.switch(x) ** 2

    def cost(self, x) -> np.ndarray:
        """``min_s s^2 x^2 + (1-s)^2 phi`` (twice GTSAM's Geman-McClure loss with c = 1/xi)."""
        x = np.asarray(x, dtype=float)
        return self.phi * x * x / (self.phi + x * x)

    def as_error_model(self) -> ErrorModel:
        return ErrorModel("gemanmcclure", 1.0 / self.xi)

    def m_estimator(self):
        return self.as_error_model().m_estimator()

    def noise(self, sigma: float, estimator=None):
        return self.as_error_model().noise(sigma, estimator)


@dataclass(frozen=True)
class MaxMixture:
    """Max-mixture of 1-D Gaussians on the residual ``r`` [m]: ``weights``, ``means_m``, ``sigmas_m`` per component."""

    weights: tuple
    means_m: tuple
    sigmas_m: tuple

    def __post_init__(self):
        w, m, s = (np.asarray(v, dtype=float) for v in (self.weights, self.means_m, self.sigmas_m))
        if not (w.shape == m.shape == s.shape and w.ndim == 1 and len(w) >= 1):
            raise ValueError("MaxMixture: weights, means_m and sigmas_m need one entry per component")
        if np.any(w <= 0) or np.any(s <= 0):
            raise ValueError("MaxMixture: weights and sigmas must be positive")

    def _arrays(self):
        return (np.asarray(self.weights, float), np.asarray(self.means_m, float), np.asarray(self.sigmas_m, float))

    def neg_log_likelihood(self, r) -> np.ndarray:
        """(n, K) ``-ln(w_i N(r; mu_i, sigma_i^2))`` up to the common constant ``ln sqrt(2 pi)``."""
        w, m, s = self._arrays()
        r = np.asarray(r, dtype=float)[..., None]
        return 0.5 * ((r - m) / s) ** 2 - np.log(w / s)

    def select(self, r) -> np.ndarray:
        """Index of the component of largest likelihood at each residual ``r`` [m]."""
        return np.argmin(self.neg_log_likelihood(r), axis=-1)

    def error(self, r) -> np.ndarray:
        """(n, 2) error rows of the chosen component: whitened residual and the normalisation row."""
        w, m, s = self._arrays()
        r = np.asarray(r, dtype=float)
        k = self.select(r)
        gamma = w / s
        norm = np.sqrt(np.maximum(-2.0 * np.log(gamma[k] / gamma.max()), 0.0))
        return np.stack([(r - m[k]) / s[k], norm], axis=-1)

    def weight(self, r, sigma_ref_m: float | None = None) -> np.ndarray:
        """Weight ``(sigma_ref / sigma_k)^2`` of the chosen component against ``sigma_ref`` (default: the first component's)."""
        _, _, s = self._arrays()
        ref = s[0] if sigma_ref_m is None else float(sigma_ref_m)
        return (ref / s[self.select(r)]) ** 2

    def noise(self, r: float):
        """GTSAM Gaussian noise model of the component chosen at residual ``r`` [m], and its mean [m]."""
        _, m, s = self._arrays()
        k = int(self.select(np.array([float(r)]))[0])
        return _isotropic(s[k]), float(m[k])


@dataclass(frozen=True)
class NlosShortfall:
    """The residual of a corrected NLOS pseudorange: its own Gaussian, or a delay shortfall.

    A corrected row is ``pr - d_hat`` with ``d_hat`` [m] the delay the NLOS
    model predicts; its residual ``r = pr - d_hat - (range + c b)`` [m] is
    ``N(0, sigma_row^2)`` when the model found the real path, and
    ``N(mean_m, sigma_row^2 + sigma_m^2)`` with prior weight ``weight`` when it
    did not (the row's own noise plus the shortfall's spread, so a short row
    never weighs more than a right one): a
    predicted path that is not the real one is shorter than it (the signal
    took a longer way round: a reflector the scan never saw, a ray a hidden
    building blocks, a podium given its tower's height), so the error is
    one-sided. A two-component max-mixture (Olson & Agarwal 2013, as
    :class:`MaxMixture`) whose first component is each row's own sigma, so
    its components are in metres, not in units of the row's sigma; the
    estimators take it by alternation (:mod:`fgnlos.nlos.shortfall`).
    """

    weight: float
    mean_m: float
    sigma_m: float

    def __post_init__(self):
        if not (0.0 < self.weight < 1.0 and np.isfinite(self.mean_m) and self.mean_m > 0
                and np.isfinite(self.sigma_m) and self.sigma_m > 0):
            raise ValueError(f"NlosShortfall: needs 0 < weight < 1, mean_m > 0 and sigma_m > 0, got {self}")

    def short_sigma_m(self, sigma_row_m) -> np.ndarray:
        """Sigma of the shortfall component of rows of sigma ``sigma_row_m``: ``hypot(sigma_row, sigma_m)`` [m]."""
        return np.hypot(np.asarray(sigma_row_m, dtype=float), self.sigma_m)

    def select(self, r_m, sigma_row_m) -> np.ndarray:
        """(n,) bool: the shortfall component is the likelier at residuals ``r_m`` of rows of sigma ``sigma_row_m`` [m]."""
        r = np.asarray(r_m, dtype=float)
        s = np.asarray(sigma_row_m, dtype=float)
        sb = self.short_sigma_m(s)
        with np.errstate(invalid="ignore"):
            nll_row = 0.5 * (r / s) ** 2 - np.log((1.0 - self.weight) / s)
            nll_short = 0.5 * ((r - self.mean_m) / sb) ** 2 - np.log(self.weight / sb)
            # one-sided: the wider shortfall component must not take a large negative residual
            return np.isfinite(r) & (r > 0) & (nll_short < nll_row)


def error_model(kernel: str, threshold: float | None = None) -> ErrorModel:
    """The :class:`ErrorModel` of a kernel name (``none``, ``huber``, ``cauchy``, ``gemanmcclure``, ``dcs``, ``tukey``)."""
    return ErrorModel(kernel, threshold)


def weight_fn(kernel: str, threshold: float | None):
    """Vectorised weight ``w(x)`` of ``kernel`` at ``threshold`` [sigma]; None for 'none' (Gaussian)."""
    return error_model(kernel, threshold).weight_fn()


def m_estimator(kernel: str, threshold: float | None):
    """GTSAM m-estimator of ``kernel`` at ``threshold`` [sigma]; None for 'none'."""
    return error_model(kernel, threshold).m_estimator()


# ---------------------------------------------------------------- error models from a config

# Names a config gives (``graph.error_models.<kind>.model``); 'gaussian' is the plain isotropic model.
MODEL_NAMES = ("gaussian", "huber", "cauchy", "gemanmcclure", "dcs", "tukey", "switchable", "maxmixture")
# Parameters each model takes: ``k`` threshold [sigma]; ``xi`` switch prior sigma; the mixture's
# components (weights, and means/sigmas in units of the row's sigma, so one mixture serves rows of any sigma).
MODEL_PARAMS = {
    "gaussian": (),
    "huber": ("k",), "cauchy": ("k",), "gemanmcclure": ("k",), "dcs": ("k",), "tukey": ("k",),
    "switchable": ("xi",),
    "maxmixture": ("weights", "means", "sigmas"),
}


class ModelSpecError(ValueError):
    """A bad error-model spec; ``key`` is the part of it at fault ('' for the spec itself, 'model', 'k', ...)."""

    def __init__(self, key: str, message: str):
        super().__init__(message)
        self.key = key


def _positive(key: str, v) -> float:
    if isinstance(v, bool):
        raise ModelSpecError(key, f"expected a positive number, got {v!r}")
    try:
        x = float(v)
    except (TypeError, ValueError):
        raise ModelSpecError(key, f"expected a positive number, got {v!r}") from None
    if not (x > 0 and x != float("inf")):
        raise ModelSpecError(key, f"expected a positive finite number, got {v!r}")
    return x


def model_from_spec(spec):
    """An error model from its config form: a name (``cauchy``) or a mapping (``{model: cauchy, k: 2.0}``).

    Returns :class:`ErrorModel` (Gaussian and the m-estimators), :class:`Switchable`
    or :class:`MaxMixture`; raises :class:`ModelSpecError` naming the bad part.
    """
    if isinstance(spec, str):
        spec = {"model": spec}
    if not isinstance(spec, dict):
        raise ModelSpecError("", f"expected a model name or a mapping with 'model', got {spec!r}")
    if "model" not in spec:
        raise ModelSpecError("model", f"missing (models: {', '.join(MODEL_NAMES)})")
    name = str(spec["model"]).lower()
    if name not in MODEL_NAMES:
        raise ModelSpecError("model", f"unknown error model '{spec['model']}' (models: {', '.join(MODEL_NAMES)})")
    allowed = MODEL_PARAMS[name]
    for key in spec:
        if key != "model" and key not in allowed:
            raise ModelSpecError(key, f"not a parameter of '{name}' (its parameters: {', '.join(allowed) or 'none'})")
    if name == "gaussian":
        return ErrorModel("none")
    if name == "switchable":
        return Switchable(_positive("xi", spec.get("xi", SWITCH_PRIOR_SIGMA)))
    if name == "maxmixture":
        missing = [k for k in allowed if k not in spec]
        if missing:
            raise ModelSpecError(missing[0], "missing (a max-mixture needs weights, means and sigmas, one entry per component)")
        arrays = {}
        for key in allowed:
            v = spec[key]
            if not isinstance(v, (list, tuple)) or not v:
                raise ModelSpecError(key, f"expected a list with one number per component, got {v!r}")
            try:
                arrays[key] = tuple(float(x) for x in v)
            except (TypeError, ValueError):
                raise ModelSpecError(key, f"expected numbers, got {v!r}") from None
        if not len(arrays["weights"]) == len(arrays["means"]) == len(arrays["sigmas"]):
            raise ModelSpecError("weights", "weights, means and sigmas need one entry per component")
        for key in ("weights", "sigmas"):
            if not all(x > 0 and x != float("inf") for x in arrays[key]):
                raise ModelSpecError(key, f"must all be positive, got {list(arrays[key])}")
        if not all(abs(x) != float("inf") and x == x for x in arrays["means"]):
            raise ModelSpecError("means", f"must all be finite, got {list(arrays['means'])}")
        return MaxMixture(arrays["weights"], arrays["means"], arrays["sigmas"])
    k = _positive("k", spec["k"]) if "k" in spec else None
    return ErrorModel(name, k)


def is_gaussian(model) -> bool:
    """True for None and the plain Gaussian (a factor that keeps its unweighted form)."""
    return model is None or (isinstance(model, ErrorModel) and not model.robust)


def as_m_estimator_model(model):
    """The :class:`ErrorModel` of an m-estimator-type model (Switchable as its Geman-McClure twin); None for a mixture."""
    if isinstance(model, Switchable):
        return model.as_error_model()
    if isinstance(model, ErrorModel):
        return model
    return None


def model_weight(model, x) -> np.ndarray:
    """Robust weight of whitened residuals ``x`` under any model (Gaussian 1; mixture ``1/s_k^2`` against a unit first component)."""
    x = np.asarray(x, dtype=float)
    if is_gaussian(model):
        return np.ones_like(x)
    if isinstance(model, MaxMixture):
        return model.weight(x, 1.0)
    return model.weight(x)


def describe(model) -> str:
    """One-line name of a model for logs and reports (``cauchy k=2.385``)."""
    if is_gaussian(model):
        return "gaussian"
    if isinstance(model, Switchable):
        return f"switchable xi={model.xi:g}"
    if isinstance(model, MaxMixture):
        return f"maxmixture weights={list(model.weights)} means={list(model.means_m)} sigmas={list(model.sigmas_m)}"
    return f"{model.kernel} k={model.threshold:g}"
