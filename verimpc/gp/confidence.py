"""Confidence multipliers: eq. (17) and the chance-constraint map of eq. (27).

* :func:`beta_t` is the paper's ``beta_t`` of eq. (17) (adapted from [28, Thm. 2]); the
  confidence multiplier applied to the posterior std in eq. (12) is ``sqrt(beta_t)``.
* :func:`tau_t` is the number of grid points per dimension of the global
  discretisation ``D_t`` of Sec. 5.2 (its size is ``tau_t ** n``).
* :func:`coverage_probability` is the authors' encoding of the chance constraint
  ``P(gamma_lo <= g(x) <= gamma_hi) >= 1 - eta_o`` of (27):
  ``Phi(beta_hi) - Phi(-beta_lo)`` (``likely_to_happen`` in the MATLAB code).  This is
  the probability that ONE Gaussian variable ``N(mu, sigma^2)`` lies in
  ``[mu - beta_lo sigma, mu + beta_hi sigma]`` -- a per-point z-score.  It is **not** a
  joint guarantee over the ``p`` disturbance components, the points of a box, or the
  stages of a horizon (and it does not involve eq. (17)); see docs/reference/case_studies.md §2 and §6.3.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from scipy import integrate, special

from ..backend import backend_of, is_symbolic

__all__ = ["beta_t", "tau_t", "coverage_probability", "symmetric_beta", "se_kernel_constants", "Eq17Beta"]


def _check_common(t: Any, eta: Any, n: Any, p: Any, a: Any, b: Any, r: Any) -> tuple[float, ...]:
    try:
        t, eta, a, b, r = (float(v) for v in (t, eta, a, b, r))
    except (TypeError, ValueError) as exc:
        raise TypeError("t, eta, a, b, r must be real numbers") from exc
    if not all(math.isfinite(v) for v in (t, eta, a, b, r)):
        raise ValueError("t, eta, a, b and r must be finite")
    if not 0.0 < eta < 1.0:
        raise ValueError(f"eta must lie in the open interval (0, 1), got {eta!r}")
    if t < 1.0:
        raise ValueError(f"t must be >= 1 (the GP step / number of observations), got {t!r}")
    for name, v in (("a", a), ("b", b), ("r", r)):
        if v <= 0.0:
            raise ValueError(f"{name} must be positive, got {v!r}")
    for name, v in (("n", n), ("p", p)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise ValueError(f"{name} must be a positive integer, got {v!r}")
    log_term = math.log(2.0 * p * n * a / eta)
    if log_term <= 0.0:
        raise ValueError(f"log(2 p n a / eta) = {log_term:.3g} <= 0: eq. (17) needs 2 p n a / eta > 1 (increase a)")
    return t, eta, float(n), float(p), a, b, r, log_term


def tau_t(t: float, eta: float, n: int, p: int, a: float, b: float, r: float) -> float:
    """Size parameter of the discretisation ``D_t`` (Sec. 5.2).

    ``tau_t = n t^2 b r sqrt(log(2 n p a / eta))``; ``D_t`` is a uniform grid of the
    hypercube of edge ``r`` with ``tau_t`` points per dimension (``tau_t ** n`` points),
    so every point is within ``r / tau_t`` per coordinate of a grid point.  With the
    Lipschitz assumption (16) this makes the rounding error of eqs. (18)-(19) at most
    ``1 / t^2``, the margin of eqs. (20)-(21).

    Parameters
    ----------
    t : float >= 1
        GP step (number of observations).
    eta : float in (0, 1)
    n : int
        Dimension of the domain ``D`` (the paper's state dimension).
    p : int
        Number of disturbance components.
    a, b : float > 0
        Constants of the derivative tail assumption (16).
    r : float > 0
        Edge of the hypercube containing ``D``.

    Returns
    -------
    float
    """
    t, eta, n_, p_, a, b, r, log_term = _check_common(t, eta, n, p, a, b, r)
    return n_ * t * t * b * r * math.sqrt(log_term)


def beta_t(t: float, eta: float, n: int, p: int, a: float, b: float, r: float) -> float:
    """The paper's ``beta_t`` of eq. (17) (exactly as printed).

    ``beta_t = 2 log(p t^2 pi^2 / (3 eta)) + 2 n log(t^2 n b r sqrt(log(2 p n a / eta)))``.

    The confidence multiplier of eq. (12) is ``sqrt(beta_t)``; it makes the bounds of
    eqs. (20)-(21) hold for all boxes and all ``t >= 1`` with probability ``>= 1 - eta``
    (eq. 22) under assumption (16).

    Parameters
    ----------
    t, eta, n, p, a, b, r :
        As in :func:`tau_t`.

    Returns
    -------
    float
        ``beta_t`` (can be small or even negative for tiny ``t n b r``; the caller
        should then not take its square root -- a ``ValueError`` is not raised because
        eq. (17) is returned exactly).

    Raises
    ------
    ValueError
        ``eta`` outside (0, 1), ``t < 1``, non-positive ``a``, ``b``, ``r``, non-integer
        or non-positive ``n``/``p``, or ``2 p n a / eta <= 1`` (the inner log of (17)
        would not be positive).
    """
    t, eta, n_, p_, a, b, r, log_term = _check_common(t, eta, n, p, a, b, r)
    return _eq17(t, eta, n_, p_, b, r, log_term)


def _eq17(t: float, eta: float, n: float, p: float, b: float, r: float, log_term: float) -> float:
    """Eq. (17) with ``log_term = log(2 p n a / eta)``."""
    first = 2.0 * math.log(p * t * t * math.pi**2 / (3.0 * eta))
    second = 2.0 * n * math.log(t * t * n * b * r * math.sqrt(log_term))
    return first + second


def se_kernel_constants(lengthscale: float, signal_variance: float, r: float, d: int = 1) -> tuple[float, float]:
    """Constants of the derivative tail assumption (16) for a GP sample path with the
    squared-exponential kernel ``k(x, x') = sf^2 exp(-|x - x'|^2 / (2 l^2))`` on a cube of
    edge ``r`` in ``R^d`` (its input coordinates): ``(log a, b)`` (``a`` itself overflows a
    float; eq. (17) needs only ``log a``).

    Derivation.  ``X = d g / d x_i`` is a centred Gaussian process with variance
    ``s^2 = sf^2 / l^2`` (``-k''(0)``); its own derivatives have variance ``3 sf^2 / l^4``
    along ``x_i`` and ``sf^2 / l^4`` across.  A bound ``m >= E sup |X|`` over the cube:

    * ``d = 1``: ``|X(x)| <= |X(x0)| + int |X'|`` over the interval, so ``m = sqrt(2 / pi)
      (s + r sqrt(3) sf / l^2)``;
    * ``d > 1``: Dudley's entropy bound (constant 12) with the canonical metric
      ``<= s2 |x - y|``, ``s2 = sqrt(d + 2) sf / l^2`` (Cauchy-Schwarz along the segment), the
      cube covered by ``(1 + r sqrt(d) s2 / (2 eps))^d`` balls of radius ``eps`` and metric
      diameter ``<= 2 s``, and ``E sup |X| <= E |X(x0)| + 2 E sup X``: ``m = s sqrt(2 / pi) +
      24 int_0^{2 s} sqrt(d log(1 + r sqrt(d) s2 / (2 eps))) d eps``.

    The Borell-TIS inequality gives ``Pr(sup |X| > L) <= exp(-(L - m)^2 / (2 s^2))`` for
    ``L >= m``, and ``(L - m)^2 >= L^2 / 2 - m^2``, so ``Pr(sup |X| > L) <= a exp(-L^2 /
    b^2)`` for every ``L >= 0`` with ::

        log a = m^2 / (2 s^2),   b = 2 s

    (for ``L < m`` the right-hand side exceeds 1).  Derivatives along coordinates the
    component does not depend on vanish and satisfy (16) for any ``a, b > 0``.  The bound
    is for ``g`` drawn from the GP prior (the paper's Bayesian reading of (16)).

    Parameters
    ----------
    lengthscale, signal_variance : float > 0
        ``l`` and ``sf^2``.
    r : float > 0
        Edge of the cube containing the inputs.
    d : int
        Input dimension.

    Returns
    -------
    (float, float)
        ``(log a, b)``.
    """
    ell, sv, r = float(lengthscale), float(signal_variance), float(r)
    if not all(math.isfinite(v) and v > 0 for v in (ell, sv, r)):
        raise ValueError(
            f"lengthscale, signal_variance and r must be positive, got {lengthscale!r}, {signal_variance!r}, {r!r}"
        )
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1:
        raise ValueError(f"d must be a positive integer, got {d!r}")
    sf = math.sqrt(sv)
    s = sf / ell
    if d == 1:
        m = math.sqrt(2.0 / math.pi) * (s + r * math.sqrt(3.0) * sf / ell**2)
    else:
        c = r * math.sqrt(d) * math.sqrt(d + 2.0) * sf / ell**2 / 2.0

        def entropy(eps: float) -> float:
            return math.sqrt(d * math.log1p(c / eps))

        integral, err = integrate.quad(entropy, 0.0, 2.0 * s, limit=200)
        m = s * math.sqrt(2.0 / math.pi) + 24.0 * (integral + abs(err))
    return m * m / (2.0 * s * s), 2.0 * s


class Eq17Beta:
    """The confidence multiplier ``sqrt(beta_t)`` of eq. (17) for a problem, recomputed as
    observations arrive.

    Parameters
    ----------
    eta : float in (0, 1)
        The bounds hold for all ``t`` with probability ``>= 1 - eta`` (eq. 22).
    n, p : int
        State dimension and number of disturbance components.
    log_a, b : float
        Constants of (16) (:func:`se_kernel_constants`, the largest over the components;
        ``log a`` since ``a`` overflows).
    r : float > 0
        Edge of the cube containing the GP inputs.
    """

    def __init__(self, eta: float, n: int, p: int, log_a: float, b: float, r: float) -> None:
        _check_common(1.0, eta, n, p, 1.0, b, r)
        self.eta, self.n, self.p = float(eta), int(n), int(p)
        self.log_a, self.b, self.r = float(log_a), float(b), float(r)
        self._log_term = math.log(2.0 * self.p * self.n / self.eta) + self.log_a
        if not (math.isfinite(self._log_term) and self._log_term > 0):
            raise ValueError(f"log(2 p n a / eta) = {self._log_term:.3g} must be positive")

    @classmethod
    def for_se_kernels(cls, eta: float, n: int, hyperparameters: Any, dims: Any, r: float) -> Eq17Beta:
        """``log a, b`` from :func:`se_kernel_constants` of every component (the largest)."""
        consts = [se_kernel_constants(h[0], h[1], r, int(d)) for h, d in zip(hyperparameters, dims, strict=True)]
        return cls(eta, n, len(consts), max(c[0] for c in consts), max(c[1] for c in consts), r)

    def beta_t(self, t: float) -> float:
        """``beta_t`` of eq. (17) at GP step ``t`` (the number of observations, ``>= 1``)."""
        return _eq17(max(float(t), 1.0), self.eta, float(self.n), float(self.p), self.b, self.r, self._log_term)

    def sqrt_beta(self, t: float) -> float:
        """The multiplier of eq. (12), ``sqrt(beta_t)``."""
        return math.sqrt(max(self.beta_t(t), 0.0))

    def describe(self) -> dict:
        return {
            "rule": "eq17",
            "eta": self.eta,
            "n": self.n,
            "p": self.p,
            "log_a": self.log_a,
            "b": self.b,
            "r": self.r,
        }

    def __repr__(self) -> str:
        return f"Eq17Beta(eta={self.eta}, n={self.n}, p={self.p}, log_a={self.log_a:.4g}, b={self.b:.4g}, r={self.r:g})"


def _numeric(value: Any, name: str) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a number or a numeric array, got {type(value).__name__}") from exc


def coverage_probability(beta_lo: Any, beta_hi: Any) -> Any:
    """``Phi(beta_hi) - Phi(-beta_lo)``: the chance constraint of eq. (27) as coded.

    ``= (erf(beta_hi / sqrt 2) + erf(beta_lo / sqrt 2)) / 2``, the probability that a
    single Gaussian variable lies within ``[mu - beta_lo sigma, mu + beta_hi sigma]``.
    A per-point Gaussian z-score, **not** a joint guarantee (see the module docstring).

    Negative multipliers: the value is the exact probability of the interval
    ``[mu - beta_lo sigma, mu + beta_hi sigma]`` whenever it is not empty, so one
    negative multiplier (an interval that does not contain the mean) is allowed and
    gives ``Phi(beta_hi) - Phi(|beta_lo|)`` for ``beta_lo < 0``; an EMPTY interval
    (``beta_lo + beta_hi < 0``) has no meaning in (27) and raises ``ValueError`` for
    numeric input.  (The CasADi expression is the formula as is: the MPC keeps both
    multipliers in ``[beta_MIN, beta_MAX]`` with ``beta_MIN >= 0``.)

    Parameters
    ----------
    beta_lo, beta_hi : float, ndarray or CasADi expression
        Multipliers of the lower and upper bound (broadcast together).

    Returns
    -------
    float, ndarray or CasADi expression
        Same backend as the inputs; the CasADi version uses ``erf`` so derivatives are
        exact (``d/d beta = phi(beta)``).
    """
    if is_symbolic(beta_lo, beta_hi) or backend_of(beta_lo, beta_hi).name == "casadi":
        import casadi as ca

        return 0.5 * (ca.erf(beta_hi / math.sqrt(2.0)) + ca.erf(beta_lo / math.sqrt(2.0)))
    lo, hi = (_numeric(v, label) for v, label in ((beta_lo, "beta_lo"), (beta_hi, "beta_hi")))
    if np.isnan(lo).any() or np.isnan(hi).any():
        raise ValueError("beta_lo and beta_hi must not be NaN")
    if np.any(lo + hi < 0):
        raise ValueError(
            "beta_lo + beta_hi must be >= 0: the interval [mu - beta_lo sigma, mu + beta_hi sigma] is empty "
            f"otherwise (got beta_lo = {beta_lo!r}, beta_hi = {beta_hi!r})"
        )
    out = 0.5 * (special.erf(hi / math.sqrt(2.0)) + special.erf(lo / math.sqrt(2.0)))
    return float(out) if out.ndim == 0 else out


def symmetric_beta(prob: Any) -> Any:
    """Inverse of :func:`coverage_probability` for ``beta_lo = beta_hi = beta``.

    ``beta = sqrt(2) erfinv(prob)``, i.e. ``2 Phi(beta) - 1 = prob``
    (e.g. ``prob = 0.9973`` gives ``beta ~ 3``).

    Parameters
    ----------
    prob : float or ndarray in [0, 1)

    Returns
    -------
    float or ndarray
        ``beta >= 0``.
    """
    pr = _numeric(prob, "prob")
    if np.isnan(pr).any() or np.any(pr < 0.0) or np.any(pr >= 1.0):
        raise ValueError(f"prob must lie in [0, 1), got {prob!r}")
    out = math.sqrt(2.0) * special.erfinv(pr)
    return float(out) if out.ndim == 0 else out
