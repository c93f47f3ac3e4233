"""Sample grids over a box and the rigorous cell-wise bound of ``mu -/+ beta sigma``.

Given bounds of ``mu``, ``sigma`` and ``sigma^2`` at the nodes ``s_k`` of a uniform grid
with spacing ``delta`` (per dimension) over a box, :func:`cell_bounds` returns a lower
bound of ``mu(x) - beta_lo sigma(x)`` and an upper bound of ``mu(x) + beta_hi sigma(x)``
valid at EVERY ``x`` of the box (for ``beta >= 0``; a negative ``beta`` is replaced by 0,
which stays valid because ``mu + |beta| sigma >= mu``).

The mathematics (per grid cell, corners ``c``, multilinear interpolation ``I``):

* ``|f(x) - I[f](x)| <= sum_i M_i delta_i^2 / 8`` for ``|d_i^2 f| <= M_i`` (tensor-product
  argument: ``f - I f = sum_k I_1..I_{k-1}(f - I_k f)``, each ``I_j`` a convex combination,
  and the 1-D linear-interpolation error ``M delta^2 / 8``);
* ``f(x) - I[f](x) <= L E|x - C|_l <= L |delta / l|_2 / 2`` for an ``L``-Lipschitz ``f``
  (``C`` the corner drawn with the multilinear weights; Jensen);
* hence, with ``E_mu = sum M_i delta_i^2/8``, ``E_s = sqrt(sf) |delta/l|_2 / 2`` and
  ``m = sum Mvar_i delta_i^2 / 8``, on a cell (first-order branch ``A``, variance branch
  ``B``; the bound is the better of the two)::

      mu - b sigma >= max( min_c (mu_c - b sigma_c) - E_mu - b E_s ,
                           min_c mu_c - E_mu - b sqrt(max_c var_c + m) )
      mu + b sigma <= min( max_c (mu_c + b sigma_c) + E_mu + b E_s ,
                           max_c mu_c + E_mu + b sqrt(max_c var_c + m) )

  and the box bound is the min (max) over its cells.  The constants are those of
  :mod:`verimpc.gp.smoothness`.

``smooth=tau`` replaces every min/max by a log-sum-exp version that errs on the safe
side (``softmin <= min``, ``softmax >= max``; ``max(A, B)`` from below by
``tau log((e^{A/tau} + e^{B/tau}) / 2)``), so the bound stays guaranteed and is smooth
for Ipopt; it loosens the bound by at most ``tau log(number of terms)`` per reduction.
Everything is written once for numpy (1-D arrays) and CasADi (column vectors).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from functools import lru_cache
from typing import Any

import casadi as ca
import numpy as np

from ..backend import softmax
from .smoothness import SmoothnessConstants

__all__ = [
    "unit_grid",
    "grid_shape",
    "cell_bounds",
    "posterior_cell_bounds",
    "sample_bounds",
    "scaled_norm",
    "Ops",
    "NORM_EPS",
]

#: Smoothing of the Euclidean norm for d > 1: ``sqrt(sum v^2 + NORM_EPS^2) >= |v|_2``.
NORM_EPS = 1e-6


@lru_cache(maxsize=64)
def unit_grid(shape: tuple[int, ...]) -> np.ndarray:
    """Nodes of the uniform grid of ``[0, 1]^d`` with ``shape[i]`` nodes per axis.

    Returns
    -------
    ndarray, shape (d, prod(shape))
        C-order flattening (last axis fastest); endpoints included.
    """
    axes = [np.linspace(0.0, 1.0, int(n)) for n in shape]
    mesh = np.meshgrid(*axes, indexing="ij")
    out = np.stack([m.reshape(-1) for m in mesh], axis=0)
    out.setflags(write=False)
    return out


def grid_shape(n_points: Any, d: int, name: str = "n_points") -> tuple[int, ...]:
    """Validate ``n_points`` (int or length-``d`` sequence of ints >= 2)."""
    if isinstance(n_points, (int, np.integer)) and not isinstance(n_points, bool):
        vals = (int(n_points),) * d
    else:
        try:
            vals = tuple(int(v) for v in n_points)
        except TypeError as exc:
            raise TypeError(f"{name} must be an int or a sequence of {d} ints, got {n_points!r}") from exc
        if len(vals) != d:
            raise ValueError(f"{name} must have {d} entries, got {len(vals)}")
    if any(v < 2 for v in vals):
        raise ValueError(f"{name} must be >= 2 per dimension (endpoints included), got {n_points!r}")
    return vals


@lru_cache(maxsize=64)
def _pairs(shape: tuple[int, ...]) -> tuple[tuple[np.ndarray, np.ndarray], ...]:
    """Index pairs that reduce a C-order flattened grid axis by axis to its cells."""
    out = []
    cur = list(shape)
    for axis in range(len(shape)):
        if cur[axis] < 2:
            continue
        idx = np.arange(int(np.prod(cur))).reshape(cur)
        ia = np.take(idx, np.arange(cur[axis] - 1), axis=axis).reshape(-1)
        ib = np.take(idx, np.arange(1, cur[axis]), axis=axis).reshape(-1)
        out.append((ia, ib))
        cur[axis] -= 1
    return tuple(out)


class Ops:
    """Min/max reductions for one backend, exact or log-sum-exp smoothed (``tau``, by
    :func:`verimpc.backend.softmax`)."""

    fmin: Callable[..., Any]
    fmax: Callable[..., Any]
    exp: Callable[..., Any]
    log: Callable[..., Any]
    sqrt: Callable[..., Any]

    def __init__(self, symbolic: bool, tau: float | None = None) -> None:
        if tau is not None and not (isinstance(tau, (int, float)) and math.isfinite(tau) and tau > 0):
            raise ValueError(f"smooth must be None or a positive float, got {tau!r}")
        self.symbolic = symbolic
        self.tau = None if tau is None else float(tau)
        fns: tuple[Callable[..., Any], ...]
        if symbolic:
            fns = (ca.fmin, ca.fmax, ca.exp, ca.log, ca.sqrt)
        else:
            fns = (np.minimum, np.maximum, np.exp, np.log, np.sqrt)
        self.fmin, self.fmax, self.exp, self.log, self.sqrt = fns

    # -- indexing / whole-vector reductions
    def take(self, v: Any, idx: np.ndarray) -> Any:
        return v[idx.tolist()] if self.symbolic else v[idx]

    def vmax(self, v: Any) -> Any:
        return ca.mmax(v) if self.symbolic else np.max(v)

    def vsum(self, v: Any) -> Any:
        return ca.sum1(v) if self.symbolic else np.sum(v)

    # -- pairwise and total, conservative in the named direction
    def max2_up(self, a: Any, b: Any) -> Any:
        """``>= max(a, b)``."""
        if self.tau is None:
            return self.fmax(a, b)
        return softmax((a, b), self.tau)

    def min2_down(self, a: Any, b: Any) -> Any:
        """``<= min(a, b)``."""
        return -self.max2_up(-a, -b)

    def max2_down(self, a: Any, b: Any) -> Any:
        """``<= max(a, b)`` (exact max, or LSE - tau log 2)."""
        if self.tau is None:
            return self.fmax(a, b)
        return self.max2_up(a, b) - self.tau * math.log(2.0)

    def min2_up(self, a: Any, b: Any) -> Any:
        """``>= min(a, b)``."""
        return -self.max2_down(-a, -b)

    def max_up(self, v: Any) -> Any:
        """``>= max(v)`` over a vector."""
        if self.tau is None:
            return self.vmax(v)
        return softmax(v, self.tau)

    def min_down(self, v: Any) -> Any:
        """``<= min(v)`` over a vector."""
        return -self.max_up(-v)

    def cell_max_up(self, v: Any, shape: tuple[int, ...]) -> Any:
        """Per cell of the grid ``shape``: ``>= max`` over the cell's corners."""
        for ia, ib in _pairs(shape):
            v = self.max2_up(self.take(v, ia), self.take(v, ib))
        return v

    def cell_min_down(self, v: Any, shape: tuple[int, ...]) -> Any:
        """Per cell: ``<= min`` over the cell's corners."""
        return -self.cell_max_up(-v, shape)


def scaled_norm(parts: Sequence[Any], ops: Ops) -> Any:
    """``|v|_2`` of non-negative entries ``parts`` (exact for d = 1, else smoothed from above)."""
    if len(parts) == 1:
        return parts[0]
    total = NORM_EPS**2
    for v in parts:
        total = total + v * v
    return ops.sqrt(total)


def cell_bounds(
    ops: Ops,
    shape: tuple[int, ...],
    mu_lo: Any,
    mu_hi: Any,
    sig_hi: Any,
    var_hi: Any,
    delta: Sequence[Any],
    M: Sequence[Any] | np.ndarray,
    Mvar: Sequence[float] | np.ndarray,
    lengthscale: Sequence[float] | np.ndarray,
    signal_variance: float,
    beta_lo: Any,
    beta_hi: Any,
) -> tuple[Any, Any]:
    """Guaranteed bounds of ``mu - beta_lo sigma`` / ``mu + beta_hi sigma`` over a gridded box.

    Parameters
    ----------
    ops : Ops
        Backend and smoothing.
    shape : tuple of int
        Grid nodes per dimension (C-order flattening of the node vectors).
    mu_lo, mu_hi : vector, shape (K,)
        Bounds of ``mu`` at the nodes (``mu_lo <= mu(s_k) <= mu_hi``).
    sig_hi, var_hi : vector, shape (K,)
        Upper bounds of ``sigma(s_k)`` and ``sigma(s_k)^2`` (``var_hi > 0``).
    delta : sequence of d scalars
        Node spacing per dimension (``>= 0``).
    M : sequence of d scalars
        Bounds of ``|d^2 mu / dx_i^2|`` (numbers or CasADi parameters).
    Mvar : sequence of d floats
        Bounds of ``|d^2 sigma^2 / dx_i^2|``.
    lengthscale : sequence of d floats
    signal_variance : float
    beta_lo, beta_hi : scalar
        Multipliers (negative values act as 0).

    Returns
    -------
    lower, upper : scalar (float or CasADi)
    """
    d = len(shape)
    b_lo = ops.fmax(beta_lo, 0.0)
    b_hi = ops.fmax(beta_hi, 0.0)
    e_mu = 0.0
    m_var = 0.0
    for i in range(d):
        e_mu = e_mu + M[i] * delta[i] * delta[i] / 8.0
        m_var = m_var + Mvar[i] * delta[i] * delta[i] / 8.0
    e_s = 0.5 * math.sqrt(signal_variance) * scaled_norm([delta[i] / lengthscale[i] for i in range(d)], ops)
    var_cell = ops.cell_max_up(var_hi, shape) + m_var
    sig_cell = ops.sqrt(var_cell)
    # lower bound of mu - b sigma
    a_lo = ops.cell_min_down(mu_lo - b_lo * sig_hi, shape) - e_mu - b_lo * e_s
    v_lo = ops.cell_min_down(mu_lo, shape) - e_mu - b_lo * sig_cell
    lower = ops.min_down(ops.max2_down(a_lo, v_lo))
    # upper bound of mu + b sigma
    a_hi = ops.cell_max_up(mu_hi + b_hi * sig_hi, shape) + e_mu + b_hi * e_s
    v_hi = ops.cell_max_up(mu_hi, shape) + e_mu + b_hi * sig_cell
    upper = ops.max_up(ops.min2_up(a_hi, v_hi))
    return lower, upper


def posterior_cell_bounds(
    ops: Ops,
    shape: tuple[int, ...],
    mean: Any,
    var: Any,
    delta: Sequence[Any],
    const: SmoothnessConstants,
    beta_lo: Any,
    beta_hi: Any,
) -> tuple[Any, Any]:
    """:func:`cell_bounds` from computed posterior node values ``mean``, ``var`` (K,): the
    node bounds are widened by the round-off allowances ``eps_mu``, ``eps_var`` and the
    curvature / Lipschitz constants are those of ``const`` (:mod:`verimpc.gp.smoothness`)."""
    var_hi = var + const.eps_var
    return cell_bounds(
        ops,
        shape,
        mean - const.eps_mu,
        mean + const.eps_mu,
        ops.sqrt(var_hi),
        var_hi,
        delta,
        const.M,
        const.Mvar,
        const.lengthscale,
        const.signal_variance,
        beta_lo,
        beta_hi,
    )


def sample_bounds(ops: Ops, mu: Any, sigma: Any, beta_lo: Any, beta_hi: Any) -> tuple[Any, Any]:
    """The authors' heuristic: ``min_k (mu_k - beta_lo sigma_k)``, ``max_k (mu_k + beta_hi sigma_k)``
    over the samples (NOT a guaranteed bound between samples)."""
    return ops.min_down(mu - beta_lo * sigma), ops.max_up(mu + beta_hi * sigma)
