"""Rigorous smoothness constants of the SE-kernel posterior mean and variance.

These constants turn values of ``mu`` and ``sigma`` at finitely many points into
bounds valid at EVERY point (used by ``method="sound"``).  With
``k(a, b) = sf exp(-|(a - b)/l|^2 / 2)`` (``sf`` the signal variance), the posterior
mean ``mu = sum_j alpha_j k(., x_j)`` and ``r = |(a - b)/l|_2`` the lengthscale-scaled
distance:

* second derivatives of the mean (multilinear interpolation error, see
  :mod:`verimpc.gp.cells`)::

      |d^2 mu / dx_i^2| <= M_i := min(|mu|_H sqrt(3 sf), sf sum_j |alpha_j|) / l_i^2

  (reproducing property: ``|d_i^2 mu(x)| <= |mu|_H |d_i^2 k(., x)|_H`` and
  ``|d_i^2 k(., x)|_H^2 = 3 sf / l_i^4``; and ``|(u^2 - 1) exp(-u^2/2)| <= 1``);
* Lipschitz constant of the mean in the scaled metric ``r``::

      |mu(a) - mu(b)| <= Lip_mu r,   Lip_mu := min(|mu|_H sqrt(sf), e^{-1/2} sf sum|alpha|)

  (``|k_a - k_b|_H^2 = 2 sf (1 - exp(-r^2/2)) <= sf r^2``);
* sup norm of the mean: ``|mu| <= sup_mu := min(|mu|_H sqrt(sf), sf sum|alpha|)``;
* the posterior std is 1-Lipschitz in the posterior canonical metric, which is
  bounded by the prior one: ``|sigma(a) - sigma(b)| <= sqrt(2 sf (1 - e^{-r^2/2}))
  <= sqrt(sf) r``, and ``0 <= sigma <= sqrt(sf)``;
* second derivatives of the posterior variance ``v = sigma^2``::

      d_i^2 v(x) = 2 Var(d_i f(x) | data) + 2 Cov(d_i^2 f(x), f(x) | data)
      |d_i^2 v| <= Mvar_i := 2 sf (1 + sqrt 3) / l_i^2

  (conditioning never increases a variance; Cauchy-Schwarz with
  ``Var(d_i^2 f) <= 3 sf / l_i^4`` and ``sigma <= sqrt(sf)``).

All data-dependent constants are inflated by a relative ``1e-10`` and accompanied by
absolute round-off allowances (``eps_mu``, ``eps_var``, see :func:`variance_allowance`) so
that floating-point evaluation of ``mu`` and ``sigma`` does not break the guarantee in
practice.  The mathematics above is exact; the round-off allowances are engineering
estimates (the guarantee is "exact arithmetic + a generous round-off margin", not a
validated-numerics proof).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from .posterior import GaussianProcess

__all__ = [
    "SmoothnessConstants",
    "smoothness_constants",
    "variance_allowance",
    "data_constants",
    "MVAR_FACTOR",
    "REL_INFLATE",
]

#: ``Mvar_i = MVAR_FACTOR * sf / l_i^2``.
MVAR_FACTOR = 2.0 * (1.0 + math.sqrt(3.0))
#: Relative inflation of data-dependent constants (round-off in their computation).
REL_INFLATE = 1.0 + 1e-10
#: Minimal relative round-off allowance of a computed posterior variance (times ``sf``).
EPS_VAR_REL = 1e-12
#: Relative round-off allowance of a computed posterior mean (times ``1 + sf sum|alpha|``).
EPS_MU_REL = 1e-12


@dataclass(frozen=True)
class SmoothnessConstants:
    """Bounds for one GP (see the module docstring).

    Attributes
    ----------
    lengthscale : ndarray, shape (d,)
    signal_variance : float
    rkhs_norm : float
        ``|mu|_H``.
    abs_alpha_sum : float
        ``sum_j |alpha_j|``.
    M : ndarray, shape (d,)
        Bounds of ``|d^2 mu / dx_i^2|``.
    Mvar : ndarray, shape (d,)
        Bounds of ``|d^2 sigma^2 / dx_i^2|``.
    lip_mu : float
        Lipschitz constant of ``mu`` in the scaled 2-norm ``|(a - b)/l|_2``.
    lip_sigma : float
        ``sqrt(sf)``, the same for ``sigma``.
    sup_mu : float
        Bound of ``|mu|`` on all of ``R^d``.
    sup_sigma : float
        ``sqrt(sf)``.
    eps_mu, eps_var : float
        Absolute round-off allowances for computed means and variances.
    """

    lengthscale: np.ndarray
    signal_variance: float
    rkhs_norm: float
    abs_alpha_sum: float
    M: np.ndarray
    Mvar: np.ndarray
    lip_mu: float
    lip_sigma: float
    sup_mu: float
    sup_sigma: float
    eps_mu: float
    eps_var: float

    def global_bounds(self, beta_lo: Any, beta_hi: Any) -> tuple[Any, Any]:
        """The data-wide bounds ``-(sup_mu + eps_mu) - beta_lo sup_sigma <= mu - beta_lo sigma``
        and ``mu + beta_hi sigma <= sup_mu + eps_mu + beta_hi sup_sigma`` on all of ``R^d``,
        for multipliers ``beta_lo, beta_hi >= 0`` (floats or CasADi scalars)."""
        return (
            -self.sup_mu - self.eps_mu - beta_lo * self.sup_sigma,
            self.sup_mu + self.eps_mu + beta_hi * self.sup_sigma,
        )


def data_constants(rkhs_norm: float, abs_alpha_sum: float, sf: float, ls: np.ndarray) -> tuple:
    """``(M (d,), lip_mu, sup_mu, eps_mu)`` from the two data summaries (vectorised helper)."""
    base = min(rkhs_norm * math.sqrt(3.0 * sf), sf * abs_alpha_sum) * REL_INFLATE
    M = base / ls**2
    lip_mu = min(rkhs_norm * math.sqrt(sf), math.exp(-0.5) * sf * abs_alpha_sum) * REL_INFLATE
    sup_mu = min(rkhs_norm * math.sqrt(sf), sf * abs_alpha_sum) * REL_INFLATE
    eps_mu = EPS_MU_REL * (1.0 + sf * abs_alpha_sum)
    return M, lip_mu, sup_mu, eps_mu


def variance_allowance(gp: GaussianProcess) -> float:
    """Absolute round-off allowance for computed posterior variances of ``gp``.

    ``sf * max(1e-12, 64 eps sqrt(1 + t sf / (sigma^2 + jitter)))``: the last factor
    bounds the condition number of the Cholesky factor ``L`` (the CasADi expressions use
    ``L^{-1}`` explicitly).  A floating-point heuristic, not a proof."""
    sf = gp.signal_variance
    cond_l = math.sqrt(1.0 + gp.n_observations * sf / (gp.noise_variance + gp.jitter))
    return sf * max(EPS_VAR_REL, 64.0 * np.finfo(float).eps * cond_l)


def smoothness_constants(gp: GaussianProcess, *, d: int | None = None) -> SmoothnessConstants:
    """The constants of the module docstring for ``gp`` with ``d`` input dimensions.

    Parameters
    ----------
    gp : GaussianProcess
    d : int, optional
        Input dimension (needed before the GP has data when its lengthscale is scalar).

    Returns
    -------
    SmoothnessConstants
    """
    if not isinstance(gp, GaussianProcess):
        raise TypeError(f"gp must be a GaussianProcess, got {type(gp).__name__}")
    if d is None:
        d = gp.input_dim if gp.input_dim is not None else gp.lengthscale.size
    if isinstance(d, bool) or not isinstance(d, (int, np.integer)) or d < 1:
        raise ValueError(f"d must be a positive integer (input dimension), got {d!r}")
    ls = gp.lengthscales(int(d)).astype(float)
    sf = gp.signal_variance
    alpha = gp.alpha
    rk = gp.rkhs_norm
    sa = float(np.sum(np.abs(alpha)))
    M, lip_mu, sup_mu, eps_mu = data_constants(rk, sa, sf, ls)
    return SmoothnessConstants(
        lengthscale=ls,
        signal_variance=sf,
        rkhs_norm=rk,
        abs_alpha_sum=sa,
        M=M,
        Mvar=MVAR_FACTOR * sf / ls**2,
        lip_mu=lip_mu,
        lip_sigma=math.sqrt(sf),
        sup_mu=sup_mu,
        sup_sigma=math.sqrt(sf),
        eps_mu=eps_mu,
        eps_var=variance_allowance(gp),
    )
