"""Ingredients of the authors' MATLAB planner (the multirotor Monte Carlo of Sec. 8.2).

The published figures of Sec. 8.2 were produced by an ``nlmpc`` planner that differs from
verimpc's in several ways (the authors' MATLAB code, ``multirotor/``).  This module holds
the MPC-level pieces needed to re-create it one ingredient at a time; the campaign
switches that use them are :class:`verimpc.experiments.Variant`.

The authors' disturbance bound (their local ``disturbance_bounds_fitparam``)
--------------------------------------------------------------------------------
Given the interval ``[lo, hi] = [min(x_c, xh_c), max(x_c, xh_c)]`` of the one coordinate
``c`` a disturbance depends on (``z`` for both multirotor winds), the code evaluates the
GP posterior mean ``mu`` and standard deviation ``s`` at **13 points**: ``lo``, then
MATLAB's ``lo : (hi - lo)/10 : hi`` (11 evenly spaced points, endpoints included), then
``hi``; when the interval is degenerate (``hi == lo``, e.g. the zero-width initial box)
the colon with a zero step is empty and **2 identical points** remain.  The bound is

    w_lo = min_j (mu_j - beta_lo s_j),      w_hi = max_j (mu_j + beta_hi s_j),

with ``beta_lo``, ``beta_hi`` the planner's multipliers (3 for Pessimism; decision
variables for Optimism).  There is no global grid ``D_t``, no outward rounding, no
``1/t^2`` margin and no eq. (17): it is a plain min/max over samples of the *current*
box, evaluated wherever the planner's model evaluates the disturbance, and it is
**not a guaranteed bound** (an extremum between two samples is missed).

:func:`authors_sample_points` gives the 13 (or 2) points, :func:`sampled_gamma` the
numpy bound on the exact GP posterior, :func:`sampled_gamma_bounds` the
``(lower, upper) -> (w_lo, w_hi)`` callable for :func:`verimpc.reach.embedding_tube`
and :func:`verimpc.mpc.verify_plan`, and :class:`SampledGamma` the same bound as an
*explicit* disturbance provider of :class:`verimpc.mpc.ReachMPC` (evaluated at every
integration stage's box, with the posterior of a :class:`~verimpc.mpc.GPSurrogate`).
Since repeated points change neither a minimum nor a maximum, the provider uses the 11
distinct points; in the degenerate case they all coincide, which is the 2-point value.

The authors' discretisation
---------------------------
``nlmpc`` integrates the prediction model with the implicit trapezoidal rule at its sample
time ``Ts`` (0.1 s for the multirotor, 2 steps per 0.2 s control move):

    x_{k+1} = x_k + (Ts / 2) (e(x_k, u) + e(x_{k+1}, u)),

imposed as an equality constraint of the NLP (the states at the nodes are decision
variables).  :func:`trapezoidal_gap` is that constraint's residual for the embedding
system (7); the disturbance bound is evaluated at each node's own box.
:func:`trapezoidal_step` solves it for ``x_{k+1}`` in numpy (scipy's ``fsolve`` from the
explicit Euler predictor), e.g. for initial guesses.

The authors' acceptance rule
----------------------------
``nlmpcmove`` returns fmincon's exit flag; the script stores the plan whenever
``ExitFlag >= 0``, with ``UseSuboptimalSolution = true``: a converged plan (flags 1, 2)
*or* the last iterate of an iteration-limit exit (flag 0), whether or not that iterate
satisfies the constraints, and nothing re-checks it.  :func:`exit_flag` maps a
:class:`~verimpc.mpc.MPCResult`'s solver status to the sign of that flag.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..backend import backend_of
from ..system import MixedMonotoneSystem, embedding_rhs
from ..wbounds import ConstantBounds, WBounds

__all__ = [
    "trapezoidal_gap",
    "trapezoidal_step",
    "authors_sample_points",
    "sampled_gamma",
    "sampled_gamma_bounds",
    "SampledGamma",
    "exit_flag",
    "ITERATION_LIMIT_STATUSES",
    "INFEASIBLE_STATUSES",
]

#: Distinct sample points per interval of the authors' bound (13 with the duplicated ends).
DISTINCT_POINTS = 11

#: Solver statuses of an iteration- or time-limit exit (fmincon's exit flag 0): the last
#: iterate is returned and, with ``UseSuboptimalSolution``, used.
ITERATION_LIMIT_STATUSES = (
    "Maximum_Iterations_Exceeded",
    "Maximum_CpuTime_Exceeded",
    "Maximum_WallTime_Exceeded",
)
#: Statuses that report a converged point (fmincon's positive exit flags 1 and 2).
_CONVERGED = (
    "Solve_Succeeded",
    "Solved_To_Acceptable_Level",
    "Feasible_Stagnated",
    "Feasible_Point_Found",
)
#: Statuses of a point at which the solver stopped without convergence and without
#: reaching its limit; they count as converged (flag 2, "step smaller than the tolerance")
#: only when the point satisfies the constraints, else they are flag -2.
_TINY_STEP = ("Search_Direction_Becomes_Too_Small",)
#: Everything else is a negative flag (no feasible point, restoration failure, evaluation
#: errors, exceptions); listed for documentation.
INFEASIBLE_STATUSES = (
    "Infeasible_Problem_Detected",
    "Restoration_Failed",
    "Error_In_Step_Computation",
    "Invalid_Number_Detected",
    "Diverging_Iterates",
    "Exception",
)


def authors_sample_points(lo: float, hi: float) -> np.ndarray:
    """The authors' 13 sample points of the interval ``[min(lo, hi), max(lo, hi)]``.

    ``[lo, lo : (hi - lo)/10 : hi, hi]`` as MATLAB builds it: 13 points (the ends twice),
    or 2 identical points when ``lo == hi`` (a colon with a zero step is empty).

    Parameters
    ----------
    lo, hi : float
        Interval ends (ordered by min / max, as the authors' code does).

    Returns
    -------
    ndarray, shape (13,) or (2,)
    """
    a, b = float(lo), float(hi)
    if not (np.isfinite(a) and np.isfinite(b)):
        raise ValueError(f"interval ends must be finite, got {lo!r}, {hi!r}")
    a, b = min(a, b), max(a, b)
    if b == a:
        return np.array([a, b])
    step = (b - a) / 10.0
    return np.concatenate([[a], a + step * np.arange(DISTINCT_POINTS), [b]])


def _check_model(model: Any) -> None:
    for i, idx in enumerate(model.inputs):
        if len(idx) != 1:
            raise ValueError(
                f"the authors' sampled bound is implemented for 1-D GP inputs; component {i} has inputs {idx}"
            )


def sampled_gamma(model: Any, lower: Any, upper: Any, beta_lo: float = 3.0, beta_hi: float | None = None):
    """The authors' bound ``(w_lo, w_hi)`` over the state box ``[lower, upper]`` (numpy).

    Parameters
    ----------
    model : DisturbanceModel
        Exact GP posteriors (1-D inputs); read at call time.
    lower, upper : array_like, shape (n,)
        Box corners (each coordinate ordered by min / max).
    beta_lo, beta_hi : float
        Multipliers of the lower and the upper bound (``beta_hi`` defaults to ``beta_lo``).

    Returns
    -------
    w_lo, w_hi : ndarray, shape (p,)
    """
    _check_model(model)
    b_hi = beta_lo if beta_hi is None else beta_hi
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    w_lo, w_hi = np.empty(model.p), np.empty(model.p)
    for i, (gp, idx) in enumerate(zip(model.gps, model.inputs, strict=True)):
        c = idx[0]
        pts = authors_sample_points(lo[c], hi[c])
        mu, sd = gp.predict(pts[:, None])
        w_lo[i] = float(np.min(mu - float(beta_lo) * sd))
        w_hi[i] = float(np.max(mu + float(b_hi) * sd))
    return w_lo, w_hi


def sampled_gamma_bounds(model: Any, beta_lo: float = 3.0, beta_hi: float | None = None) -> WBounds:
    """``(lower, upper) -> (w_lo, w_hi)``: :func:`sampled_gamma` with fixed multipliers,
    for :func:`verimpc.reach.embedding_tube` / :func:`verimpc.mpc.verify_plan` (numpy).
    A plan that passes :func:`verify_plan` with these bounds is certified only with respect
    to the authors' (unsound) bound."""
    _check_model(model)
    b_lo, b_hi = float(beta_lo), float(beta_lo if beta_hi is None else beta_hi)

    def w_bounds(lower: Any, upper: Any) -> tuple[np.ndarray, np.ndarray]:
        return sampled_gamma(model, lower, upper, b_lo, b_hi)

    return w_bounds


class SampledGamma:
    """The authors' bound as an *explicit* provider of :class:`verimpc.mpc.ReachMPC`.

    ``bounds(lower, upper, params, beta_lo, beta_hi)`` is evaluated by the MPC at the box
    of every integration stage: the min / max of ``mu -/+ beta sigma`` at the 11 distinct
    authors' points of that box's GP-input interval, with ``mu``, ``sigma`` the smooth
    parameterised posterior of ``surrogate`` (:meth:`GPSurrogate.mean_std`, exact to its
    fit residual; no fit margins and no between-sample margin are added).  Inside
    :func:`verimpc.backend.smooth_minmax` the minima / maxima are log-sum-exp ones
    (conservative); without it they are exact (kinked), as in the authors' code.

    Parameters
    ----------
    surrogate : GPSurrogate
        Supplies ``p``, ``inputs``, ``n_params``, ``values()`` and ``mean_std``; 1-D GP
        inputs only.

    Notes
    -----
    Not a sound bound (see the module docstring).
    """

    def __init__(self, surrogate: Any) -> None:
        for name in ("p", "inputs", "n_params", "values", "mean_std"):
            if not hasattr(surrogate, name):
                raise TypeError(f"surrogate must provide {name!r} (a GPSurrogate), got {type(surrogate).__name__}")
        for i, idx in enumerate(surrogate.inputs):
            if len(idx) != 1:
                raise ValueError(f"SampledGamma needs 1-D GP inputs; component {i} has inputs {idx}")
        self.surrogate = surrogate
        self.p = int(surrogate.p)
        self.inputs = [tuple(idx) for idx in surrogate.inputs]
        self.n_params = int(surrogate.n_params)

    def values(self) -> np.ndarray:
        """The surrogate's current coefficients, shape (n_params,)."""
        return self.surrogate.values()

    def bounds(self, lower: Any, upper: Any, params: Any, beta_lo: Any = 3.0, beta_hi: Any = None) -> tuple[Any, Any]:
        """``(w_lo, w_hi)`` over the box ``[lower, upper]`` (numpy vectors or CasADi columns)."""
        if beta_hi is None:
            beta_hi = beta_lo
        B = backend_of(lower, upper, params, beta_lo, beta_hi)
        los, his = [], []
        for i, idx in enumerate(self.inputs):
            c = idx[0]
            a, b = lower[c], upper[c]
            lo, hi = B.minimum(a, b), B.maximum(a, b)
            step = (hi - lo) / 10.0
            w_lo = w_hi = None
            for k in range(DISTINCT_POINTS):
                mu, sd = self.surrogate.mean_std(i, lo + step * k, params)
                v_lo, v_hi = mu - beta_lo * sd, mu + beta_hi * sd
                w_lo = v_lo if w_lo is None else B.minimum(w_lo, v_lo)
                w_hi = v_hi if w_hi is None else B.maximum(w_hi, v_hi)
            los.append(w_lo)
            his.append(w_hi)
        if B.name == "casadi":
            return B.stack(los), B.stack(his)
        return np.array([float(np.asarray(v)) for v in los]), np.array([float(np.asarray(v)) for v in his])


def exit_flag(result: Any) -> int:
    """The sign of fmincon's exit flag for an MPC result: ``1`` converged, ``0``
    iteration/time limit (the last iterate is returned), ``-1`` no usable point.

    The authors' script uses a plan iff ``exit_flag(result) >= 0`` (it never re-checks
    the plan).  A result with non-finite inputs is ``-1``.

    Parameters
    ----------
    result : MPCResult
        Needs ``status``, ``inputs`` and ``feasible``.
    """
    inputs = np.asarray(getattr(result, "inputs", np.array([np.nan])), dtype=float)
    if inputs.size == 0 or not np.all(np.isfinite(inputs)):
        return -1
    status = str(result.status)
    if status in _CONVERGED:
        return 1
    if status in ITERATION_LIMIT_STATUSES:
        return 0
    if status in _TINY_STEP and bool(result.feasible):
        return 1
    return -1


def _node_rhs(system: MixedMonotoneSystem, lo: Any, hi: Any, u: Any, bounds: Any) -> tuple[Any, Any]:
    """The embedding system (7) at the box ``[lo, hi]`` with ``bounds`` evaluated there."""
    if isinstance(bounds, ConstantBounds):
        w_lo, w_hi = bounds.w_lo, bounds.w_hi
    else:
        B = backend_of(lo, hi, u)
        w_lo, w_hi = bounds(B.emin(lo, hi), B.emax(lo, hi))
    return embedding_rhs(system, lo, hi, u, w_lo, w_hi)


def trapezoidal_gap(
    system: MixedMonotoneSystem, lo: Any, hi: Any, lo_next: Any, hi_next: Any, u: Any, dt: float, bounds: Any
) -> tuple[Any, Any]:
    """Residual of one implicit trapezoidal step of the embedding system (7):
    ``x_k + dt/2 (e(x_k) + e(x_{k+1})) - x_{k+1}`` for both corners (zero on the step).

    Parameters
    ----------
    system : MixedMonotoneSystem
    lo, hi : vector (n,) or CasADi (n, 1)
        The box at node ``k``.
    lo_next, hi_next : vector (n,) or CasADi (n, 1)
        The box at node ``k + 1``.
    u : vector (m,)
        The held input.
    dt : float
        Step (the authors' ``Ts``).
    bounds : WBounds or ConstantBounds
        Disturbance bounds, evaluated at each node's box.

    Returns
    -------
    gap_lo, gap_hi : same type as ``lo``
    """
    f_lo, f_hi = _node_rhs(system, lo, hi, u, bounds)
    g_lo, g_hi = _node_rhs(system, lo_next, hi_next, u, bounds)
    return lo + 0.5 * dt * (f_lo + g_lo) - lo_next, hi + 0.5 * dt * (f_hi + g_hi) - hi_next


def trapezoidal_step(
    system: MixedMonotoneSystem, lo: Any, hi: Any, u: Any, dt: float, bounds: Any, *, xtol: float = 1e-12
) -> tuple[np.ndarray, np.ndarray]:
    """The box at node ``k + 1`` of the implicit trapezoidal rule (numpy; see
    :func:`trapezoidal_gap`), solved with :func:`scipy.optimize.fsolve` from the explicit
    Euler predictor.

    Returns
    -------
    lo_next, hi_next : ndarray (n,)

    Raises
    ------
    RuntimeError
        The nonlinear solve did not converge.
    """
    from scipy.optimize import fsolve  # noqa: PLC0415

    lo = np.asarray(lo, dtype=float).reshape(-1)
    hi = np.asarray(hi, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    n = lo.size
    f_lo, f_hi = (np.asarray(v, dtype=float).reshape(-1) for v in _node_rhs(system, lo, hi, u, bounds))
    guess = np.concatenate([lo + dt * f_lo, hi + dt * f_hi])

    def residual(z: np.ndarray) -> np.ndarray:
        g_lo, g_hi = trapezoidal_gap(system, lo, hi, z[:n], z[n:], u, dt, bounds)
        return np.concatenate([np.asarray(g_lo, dtype=float).reshape(-1), np.asarray(g_hi, dtype=float).reshape(-1)])

    sol, _info, ier, msg = fsolve(residual, guess, xtol=xtol, full_output=True)
    if ier != 1 or not np.all(np.isfinite(sol)) or np.max(np.abs(residual(sol))) > 1e-8 * (1 + np.max(np.abs(sol))):
        raise RuntimeError(f"trapezoidal step did not converge: {msg}")
    return sol[:n], sol[n:]
