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
explicit Euler predictor), e.g. for initial guesses.  :func:`trapezoidal_functions` gives
the two CasADi functions the multiple-shooting NLP uses with
``MPCOptions(integrator="trapezoidal")``: the residual as its gap-closing constraint
(exactly the rule, as ``nlmpc`` imposes it), and a step (Newton's method from the Euler
predictor, a fixed number of iterations) for its rollouts (starting points, the tube of
the returned plan).

The authors' solver
-------------------
``nlmpc`` solves with fmincon's SQP: a dense quasi-Newton (BFGS) Hessian, an active-set
QP per iteration, forward finite differences for every derivative (the authors supply no
Jacobians), at most 600 iterations, fmincon's SQP stopping tests (ConstraintTolerance,
OptimalityTolerance and StepTolerance 1e-6, which ``nlmpc`` leaves at fmincon's
defaults), and a cold start: the initial guess of every move is the last applied move
(``lastmv``; ``(u1, u2, beta_lo, beta_hi) = (0, 0, 3, 0)`` at the first step), with no
warm start from the previous solution.  Its decision vector holds the predicted states
(14 nodes of the 12-state embedding), the 7 blocked moves of the 4 MVs and a slack:
197 variables.

The stand-in is CasADi's ``sqpmethod`` (:data:`AUTHORS_SOLVER`): its damped BFGS update
of the full (dense) Hessian, a line search on an l1 merit function, dense active-set QPs
by DAQP, :func:`finite_difference_functions` for the first derivatives
(``MPCOptions(derivatives="finite-difference")``: forward differences with fmincon's step
``sqrt(eps) max(|x_j|, 1)``, evaluated for structurally orthogonal groups of columns,
which gives the same values as one column at a time), :data:`FMINCON_TOLERANCES` as its
stopping tests (``tol_pr``, ``tol_du``, ``min_step_size``), no smoothing of minima /
maxima, and the multiple-shooting decision vector, which also holds the boxes at the
nodes (191 variables with the authors' bounds and discretisation, 247 with ours, whose
implicit GP provider adds per-move disturbance boxes).

How close it is, and what was measured (seed 501, Pessimism, first solve):

* *QP solver.*  The BFGS Hessian is positive definite, so a feasible QP subproblem has a
  single solution and every exact QP solver returns the same step: on feasible QPs the
  SQP iterates with DAQP and with qpOASES agree to round-off.  DAQP was 5-16 times
  faster per QP (0.02-0.03 s against 0.18-0.29 s for qpOASES on the 247-variable QP,
  loaded machine); qrqp and proxqp were slower still, HiGHS stopped at the first QP.
  They differ on *infeasible* subproblems: the first QP of a cold start is infeasible
  (the linearised constraints are inconsistent at ``lastmv``) and each solver returns
  its own point there (so the DAQP and qpOASES runs part from the first iteration).
  fmincon relaxes them (its SQP minimises a merit function subject to constraints relaxed
  by penalised non-negative slacks); :class:`ElasticNLPSolver` (``MPCOptions(elastic=rho)``,
  part of :data:`AUTHORS_SOLVER`) poses that relaxed problem, with one slack per
  inequality row, so that every QP of the stand-in is feasible; a solve whose slacks stay
  positive is fmincon's exit flag -2.  (``sqpmethod``'s own ``elastic_mode`` did not
  engage with DAQP and made qpOASES' first QP take 6 s.)  On seed 504 the plain stand-in
  (:data:`AUTHORS_SOLVER_PLAIN`) diverges from ``lastmv`` (violation 8.7e6 after 6
  iterations), the elastic one stops after 91 iterations at a feasible point.
* *Gradient hand-off.*  ``sqpmethod`` copies the nonzeros of the gradient output of its
  ``jac_fg`` function into a dense vector; :func:`finite_difference_functions` hands it a
  dense column.  (Before 2026-12-25 it handed a sparse row, whose 7 nonzeros landed on the
  first 7 of 247 variables: every ``solver=authors`` solve then minimised a wrong linear
  model of the cost, which made its plans bang-bang; the campaigns made with it are
  superseded.)
* *Stopping tests.*  fmincon's StepTolerance is relative (``||dx|| < 1e-6 (1 + ||x||)``),
  ``min_step_size`` an absolute bound on ``||dx||_inf``, so the stand-in stops no earlier
  than fmincon would on that test; ``tol_du`` is absolute where fmincon scales its
  optimality measure.  With them the first solve stopped after 407 iterations
  (``"Search_Direction_Becomes_Too_Small"`` at a feasible point: exit flag 1, see
  :func:`exit_flag`) with the same plan as after 600.
* *Not reproduced.*  fmincon's merit function, second-order corrections and
  bound-respecting steps; ``nlmpc``'s initial guess of the states (the current state
  repeated; here the tube of the guessed inputs, which satisfies the dynamics).

:func:`quiet_stdout` keeps qpOASES' licence banner (printed per instance whatever its
``printLevel``) off standard output, for a caller who picks ``qpsol="qpoases"``.

The authors' acceptance rule
----------------------------
``nlmpcmove`` returns fmincon's exit flag; the script stores the plan whenever
``ExitFlag >= 0``, with ``UseSuboptimalSolution = true``: a converged plan (flags 1, 2)
*or* the last iterate of an iteration-limit exit (flag 0), whether or not that iterate
satisfies the constraints, and nothing re-checks it.  :func:`exit_flag` maps a
:class:`~verimpc.mpc.MPCResult`'s solver status to the sign of that flag.
"""

from __future__ import annotations

import contextlib
import ctypes
import io
import logging
import os
import sys
import tempfile
import threading
from collections.abc import Iterator
from typing import Any

import numpy as np

from ..backend import backend_of
from ..system import MixedMonotoneSystem, embedding_rhs
from ..wbounds import ConstantBounds, WBounds

__all__ = [
    "AUTHORS_SOLVER",
    "FMINCON_TOLERANCES",
    "quiet_stdout",
    "AUTHORS_LAST_MOVE",
    "finite_difference_functions",
    "trapezoidal_functions",
    "trapezoidal_gap",
    "trapezoidal_step",
    "authors_sample_points",
    "sampled_gamma",
    "sampled_gamma_bounds",
    "SampledGamma",
    "exit_flag",
    "ELASTIC_PENALTY",
    "ELASTIC_TOL",
    "NO_FEASIBLE_POINT",
    "ElasticNLPSolver",
    "elastic_functions",
    "make_nlp_solver",
    "AUTHORS_SOLVER_PLAIN",
    "ITERATION_LIMIT_STATUSES",
    "INFEASIBLE_STATUSES",
]

#: fmincon's stopping tests as ``sqpmethod`` options (fmincon's SQP defaults, which
#: ``nlmpc`` keeps: ConstraintTolerance, OptimalityTolerance and StepTolerance 1e-6; see the
#: module docstring for how they differ).
FMINCON_TOLERANCES: dict[str, float] = {"tol_pr": 1e-6, "tol_du": 1e-6, "min_step_size": 1e-6}
#: l1 penalty per unit of constraint violation of the elastic stand-in (:class:`ElasticNLPSolver`).
ELASTIC_PENALTY = 1e3
#: Largest elastic slack of a point that counts as feasible (fmincon's ConstraintTolerance).
ELASTIC_TOL = 1e-6
#: The solver status of an elastic solve that ended with a slack above :data:`ELASTIC_TOL`:
#: fmincon's exit flag -2, "no feasible point found" (:func:`exit_flag`).
NO_FEASIBLE_POINT = "No_Feasible_Point"
#: :class:`~verimpc.mpc.MPCOptions` fields of the first stand-in for fmincon's SQP (see the
#: module docstring): finite differences, BFGS, a dense active-set QP (DAQP), 600
#: iterations, fmincon's stopping tolerances, cold starts, exact (kinked) minima and
#: maxima, no stagnation monitor; an infeasible QP subproblem gets whatever DAQP returns
#: (campaign switch ``solver=authors-plain``).
AUTHORS_SOLVER_PLAIN: dict[str, Any] = {
    "solver": "sqp",
    "qpsol": "daqp",
    "hessian": "limited-memory",
    "derivatives": "finite-difference",
    "max_iter": 600,
    "warm_start": "none",
    "smooth": 0.0,
    "smoothing": 0.0,
    "monitor": False,
    "solver_options": dict(FMINCON_TOLERANCES),
}
#: :class:`~verimpc.mpc.MPCOptions` fields of the stand-in for fmincon's SQP
#: (``solver=authors``): :data:`AUTHORS_SOLVER_PLAIN` on the l1-elastic NLP of
#: :class:`ElasticNLPSolver` (every QP subproblem feasible, as fmincon relaxes
#: inconsistent linearisations; a solve whose slacks stay positive is exit flag -2).
AUTHORS_SOLVER: dict[str, Any] = {
    **AUTHORS_SOLVER_PLAIN,
    "solver_options": dict(FMINCON_TOLERANCES),
    "elastic": ELASTIC_PENALTY,
}
#: The authors' first ``lastmv``: ``(u1, u2, beta_lo, beta_hi) = (0, 0, 3, 0)``.
AUTHORS_LAST_MOVE = (0.0, 0.0, 3.0, 0.0)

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


log = logging.getLogger("verimpc.mpc")
_STDOUT_LOCK = threading.RLock()


def _flush_c_stdio() -> None:
    """``fflush(NULL)``: push the C library's buffered output to its file descriptors."""
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):  # pragma: no cover - no C library to flush
        pass


@contextlib.contextmanager
def quiet_stdout(label: str = "solver") -> Iterator[None]:
    """Keep C-level output off the process's standard output (file descriptor 1).

    qpOASES prints its licence banner whenever an instance is created, whatever its
    ``printLevel`` (through CasADi's output stream, which the Python module sends to
    ``sys.stdout``); the library must not print.  Inside the block ``sys.stdout`` is a
    string buffer and file descriptor 1 points to a temporary file (for C code that
    writes to the descriptor itself); on exit the C library's buffers are flushed, both
    are restored and whatever was written is logged at DEBUG level on the
    ``verimpc.mpc`` logger.  ``sys.stdout`` is flushed first, so nothing printed before
    the block is lost.  The descriptor is process-wide: the block holds a
    lock, so concurrent blocks in threads nest instead of clobbering each other (output
    of other threads written meanwhile is captured too).

    Parameters
    ----------
    label : str
        Names the source of the captured text in the log.
    """
    with _STDOUT_LOCK:
        try:
            sys.stdout.flush()
        except (AttributeError, ValueError):  # pragma: no cover - closed or missing stdout
            pass
        _flush_c_stdio()
        try:
            saved = os.dup(1)
        except OSError:  # pragma: no cover - no descriptor 1 to protect
            yield
            return
        python_sink = io.StringIO()
        with tempfile.TemporaryFile() as sink, contextlib.redirect_stdout(python_sink):
            os.dup2(sink.fileno(), 1)
            try:
                yield
            finally:
                _flush_c_stdio()
                os.dup2(saved, 1)
                os.close(saved)
                sink.seek(0)
                text = (python_sink.getvalue() + sink.read().decode(errors="replace")).strip()
                if text:
                    log.debug("%s wrote to stdout (suppressed): %s", label, text)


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
    iteration/time limit (the last iterate is returned), ``-2`` no feasible point (an
    elastic solve that ended with positive slacks, :data:`NO_FEASIBLE_POINT`), ``-1``
    any other failure.

    The authors' script uses a plan iff ``exit_flag(result) >= 0`` (it never re-checks
    the plan).  A result with non-finite inputs is ``-1``.

    Parameters
    ----------
    result : MPCResult
        Needs ``solver_status`` (the solver's own string; or ``status`` when that is the
        solver's string), ``inputs`` and ``feasible``.
    """
    inputs = np.asarray(getattr(result, "inputs", np.array([np.nan])), dtype=float)
    if inputs.size == 0 or not np.all(np.isfinite(inputs)):
        return -1
    # the solver's own return status (MPCResult.solver_status), else a plain status string
    status = str(getattr(result, "solver_status", "") or result.status)
    if status == NO_FEASIBLE_POINT:
        return -2
    if status in _CONVERGED:
        return 1
    if status in ITERATION_LIMIT_STATUSES:
        return 0
    if status in _TINY_STEP and bool(result.feasible):
        return 1
    return -1


# ---------------------------------------------------------------------------- the elastic SQP
def _nlp_function(nlp: Any) -> Any:
    """``(x, p) -> (f, g)`` as a CasADi Function (from a Function or an ``{"x", "p", "f",
    "g"}`` dict)."""
    import casadi as ca

    if isinstance(nlp, ca.Function):
        return nlp
    x = nlp["x"]
    p = nlp.get("p", ca.SX.sym("p", 0))
    return ca.Function("nlp", [x, p], [nlp["f"], nlp["g"]], ["x", "p"], ["f", "g"])


def elastic_functions(nlp: Any, jac_fg: Any, lower: Any, upper: Any, penalty: float) -> dict:
    """The l1-elastic reformulation of an NLP's inequality rows, as ``sqpmethod`` takes it.

    For ``min f(x)  s.t.  lbg <= g(x) <= ubg,  lbx <= x <= ubx`` the elastic NLP in
    ``(x, t)`` has one slack ``t_j >= 0`` per *inequality* row ``i_j`` (``lbg_i < ubg_i``)
    and keeps the equality rows (``lbg_i = ubg_i``) and the bounds on ``x``:

        min  f(x) + rho sum_j t_j   s.t.  lbg_i - t_j <= g_i(x) <= ubg_i + t_j,  t >= 0.

    ``t_j = max(lbg_i - g_i, g_i - ubg_i, 0)`` is feasible for any ``x``, so a QP
    subproblem of it is feasible whenever the linearised equality rows are (in the
    multiple-shooting NLP they are: each gap row and each pinned disturbance row has its
    own free variable, the next node's box or the pinned bound); for ``rho`` above the
    multipliers of the original problem its minimisers with ``t = 0`` are the
    original's (an exact penalty).

    Parameters
    ----------
    nlp : casadi.Function
        ``(x, p) -> (f, g)``.
    jac_fg : casadi.Function
        ``(x, p) -> (f, grad_f_x or jac_f_x, g, jac_g_x)`` of ``nlp`` (exact or by finite
        differences; the gradient a column or a row).
    lower, upper : array_like of bool, shape (n_g,)
        Rows with a finite lower / upper bound to relax (``lower[i] or upper[i]`` gets a
        slack; an equality row should have neither).
    penalty : float
        ``rho > 0``.

    Returns
    -------
    dict
        ``"nlp"``: ``(xt, p) -> (f + rho sum t, [g + L t; U g - t_U])`` (``L`` puts
        ``+t_j`` on rows with a lower bound and ``-t_j`` on rows with only an upper bound;
        the second block holds the two-sided rows' upper sides), ``"jac_fg"``: its first
        derivatives from ``jac_fg`` (the slack columns exact; the gradient a dense
        column), ``"hess_lag_full"``: None, and the index arrays ``"rows"`` (row of each
        slack), ``"two_sided"`` (rows of the second block, positions in ``rows``:
        ``"two_sided_slacks"``).
    """
    import casadi as ca

    lo = np.asarray(lower, dtype=bool).reshape(-1)
    hi = np.asarray(upper, dtype=bool).reshape(-1)
    if lo.shape != hi.shape:
        raise ValueError(f"lower and upper must have the same length, got {lo.size} and {hi.size}")
    if not penalty > 0:
        raise ValueError(f"penalty must be positive, got {penalty!r}")
    n_g = lo.size
    rows = np.flatnonzero(lo | hi)
    n_s = rows.size
    if n_s < 1:
        raise ValueError("an elastic NLP needs at least one inequality row")
    sign = np.where(lo[rows], 1.0, -1.0)  # +t relaxes a lower bound, -t an upper one
    both = np.flatnonzero(lo[rows] & hi[rows])  # slacks of two-sided rows
    P = ca.DM(ca.Sparsity.triplet(n_g, n_s, rows.tolist(), list(range(n_s))), sign.tolist())
    Q = ca.DM(ca.Sparsity.triplet(both.size, n_g, list(range(both.size)), rows[both].tolist()), 1.0)
    Q2 = ca.DM(ca.Sparsity.triplet(both.size, n_s, list(range(both.size)), both.tolist()), 1.0)
    x = ca.MX.sym("x", nlp.sparsity_in(0))
    p = ca.MX.sym("p", nlp.sparsity_in(1))
    t = ca.MX.sym("t", n_s)
    xt = ca.vertcat(x, t)
    rho = float(penalty)
    f, g = nlp(x, p)
    fe = f + rho * ca.sum1(t)
    ge = ca.vertcat(g + ca.mtimes(P, t), ca.mtimes(Q, g) - ca.mtimes(Q2, t))
    nlp_e = ca.Function("elastic_nlp", [xt, p], [fe, ge], ["x", "p"], ["f", "g"])
    f0, jf, g0, jg = jac_fg(x, p)
    # sqpmethod copies the nonzeros of jac_fg's outputs into its own patterns: a dense
    # gradient column and the NLP's Jacobian pattern (a sparse gradient row would put its
    # nonzeros on the first entries), so the gradient is densified and the Jacobian
    # projected onto the pattern sqpmethod derives.
    grad = ca.densify(jf.T if jf.size2() > 1 else jf)
    grad_e = ca.vertcat(grad, ca.MX(ca.DM.ones(n_s, 1) * rho))
    jg_e = ca.vertcat(ca.horzcat(jg, ca.MX(P)), ca.horzcat(ca.mtimes(ca.MX(Q), jg), ca.MX(-Q2)))
    jg_e = ca.project(jg_e, ca.jacobian_sparsity(ge, xt))
    ge0 = ca.vertcat(g0 + ca.mtimes(P, t), ca.mtimes(Q, g0) - ca.mtimes(Q2, t))
    jac_e = ca.Function(
        "nlp_jac_fg",
        [xt, p],
        [f0 + rho * ca.sum1(t), grad_e, ge0, jg_e],
        ["x", "p"],
        ["f", "grad_f_x", "g", "jac_g_x"],
    )
    return {
        "nlp": nlp_e,
        "jac_fg": jac_e,
        "hess_lag_full": None,
        "rows": rows,
        "two_sided": rows[both],
        "two_sided_slacks": both,
    }


class ElasticNLPSolver:
    """The stand-in for fmincon's SQP on infeasible subproblems: ``sqpmethod`` on the
    l1-elastic NLP of :func:`elastic_functions` (``MPCOptions(elastic=rho)``).

    fmincon's SQP, when the constraints are not satisfied, solves a relaxed problem
    whose constraints carry non-negative slacks penalised in the merit function
    ("Reformulated Feasibility Routines" of its documentation: ``c(x) <= t``, ``ceq(x) =
    r - s``, ``r, s, t >= 0``, penalty ``rho`` times their sum), so that its QP
    subproblems are feasible.  This class poses that relaxed problem to ``sqpmethod``
    for the whole solve, with a fixed ``rho`` (fmincon adapts it) and one slack per
    inequality row; equality rows stay hard (see :func:`elastic_functions`; the slacks of
    fmincon's equalities are not reproduced).  The rows' kinds come from the bounds of
    the first solve (a solver per pattern of bounds is built on first use).  The slacks
    start at the violation of ``x0``.  A solve that ends with a slack above
    :data:`ELASTIC_TOL` found no feasible point: its status is :data:`NO_FEASIBLE_POINT`
    (fmincon's exit flag -2), whatever ``sqpmethod`` reported.  The point itself is
    judged by the caller on the *original* constraints (:meth:`ReachMPC.attempt`), so the
    reformulation can never make an infeasible plan count as feasible.

    Parameters
    ----------
    functions : dict
        As :class:`verimpc.mpc.solvers.NLPSolver` takes them (``"nlp"`` and, for the
        block-assembled NLP, ``"jac_fg"``).
    n_x, n_g : int
    options : MPCOptions
        ``solver="sqp"``, ``elastic`` the penalty; ``derivatives="finite-difference"``
        differences the *original* NLP (:func:`finite_difference_functions`; the slack
        columns are exact).
    name : str
    """

    def __init__(self, functions: dict, n_x: int, n_g: int, options: Any, name: str) -> None:
        import casadi as ca

        if options.elastic is None:
            raise ValueError("ElasticNLPSolver needs options.elastic (the l1 penalty)")
        self.options, self.name = options, name
        self.n_x, self.n_g = int(n_x), int(n_g)
        self.penalty = float(options.elastic)
        self.monitor = None
        nlp = _nlp_function(functions["nlp"])
        self._nlp = nlp
        fd: dict = {}
        if options.derivatives == "finite-difference":
            fd = finite_difference_functions(nlp)
            jac_fg = fd["jac_fg"]
        elif "jac_fg" in functions:
            jac_fg = functions["jac_fg"]
        else:
            xs = ca.MX.sym("x", nlp.sparsity_in(0))
            ps = ca.MX.sym("p", nlp.sparsity_in(1))
            f, g = nlp(xs, ps)
            jac_fg = ca.Function(
                "nlp_jac_fg", [xs, ps], [f, ca.jacobian(f, xs).T, g, ca.jacobian(g, xs)], ["x", "p"],
                ["f", "grad_f_x", "g", "jac_g_x"],
            )  # fmt: skip
        self._jac_fg = jac_fg
        self.fd_callback = fd.get("fd_callback")  # alive while the solver is
        self._inner: dict[bytes, tuple[Any, dict]] = {}
        self.last_slacks = np.zeros(0)

    def _solver(self, lbg: np.ndarray, ubg: np.ndarray) -> tuple[Any, dict]:
        from .solvers import NLPSolver

        eq = lbg == ubg
        lo, hi = np.isfinite(lbg) & ~eq, np.isfinite(ubg) & ~eq
        key = np.concatenate([lo, hi]).tobytes()
        if key not in self._inner:
            funcs = elastic_functions(self._nlp, self._jac_fg, lo, hi, self.penalty)
            inner = self.options.replace(elastic=None, derivatives="exact")
            n_s, n_2 = funcs["rows"].size, funcs["two_sided"].size
            label = f"{self.name}_elastic{len(self._inner)}" if self._inner else self.name
            solver = NLPSolver(funcs, self.n_x + n_s, self.n_g + n_2, inner, label)
            self._inner[key] = (solver, funcs)
        return self._inner[key]

    def solve(
        self,
        x0: np.ndarray,
        p: np.ndarray,
        lbx: np.ndarray,
        ubx: np.ndarray,
        lbg: np.ndarray,
        ubg: np.ndarray,
        lam_x0: np.ndarray | None = None,
        lam_g0: np.ndarray | None = None,
        check: Any = None,
        accept: Any = None,
        deadline: float | None = None,
        clock: Any = None,
    ) -> Any:
        """One attempt from ``x0`` (see :meth:`NLPSolver.solve`; no multipliers, no monitor,
        so no ``deadline``: ``ValueError`` as for :class:`NLPSolver` without a monitor).

        Returns
        -------
        SolverOutput
            ``x`` of the original NLP; ``lam_g`` the original rows' multipliers (both
            sides of a two-sided row summed); ``stats["elastic_slack"]`` the largest final
            slack and ``stats["elastic_status"]`` sqpmethod's own status; status
            :data:`NO_FEASIBLE_POINT` when the slack exceeds :data:`ELASTIC_TOL`.
        """
        if deadline is not None:
            raise ValueError("a deadline needs the Ipopt iteration monitor (solver='ipopt', monitor=True)")
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        lbg = np.asarray(lbg, dtype=float).reshape(-1)
        ubg = np.asarray(ubg, dtype=float).reshape(-1)
        solver, funcs = self._solver(lbg, ubg)
        rows, two = funcs["rows"], funcs["two_sided"]
        _f0, g0 = self._nlp(x0, p)
        g0 = np.asarray(g0, dtype=float).reshape(-1)
        viol0 = np.maximum(np.maximum(lbg - g0, g0 - ubg), 0.0)[rows]
        t0 = np.where(np.isfinite(viol0), viol0, 0.0)
        ubg1 = ubg.copy()
        ubg1[two] = np.inf  # the upper sides of two-sided rows are the second block
        out = solver.solve(
            np.concatenate([x0, t0]),
            p,
            np.concatenate([np.asarray(lbx, dtype=float), np.zeros(rows.size)]),
            np.concatenate([np.asarray(ubx, dtype=float), np.full(rows.size, np.inf)]),
            np.concatenate([lbg, np.full(two.size, -np.inf)]),
            np.concatenate([ubg1, ubg[two]]),
        )
        t = out.x[self.n_x :]
        self.last_slacks = np.zeros(self.n_g)
        self.last_slacks[rows] = t
        slack = float(np.max(t)) if t.size and np.all(np.isfinite(t)) else float("inf")
        out.stats["elastic_slack"] = slack
        out.stats["elastic_status"] = out.status
        if not slack <= ELASTIC_TOL:
            out.status = NO_FEASIBLE_POINT
        lam_g = out.lam_g[: self.n_g].copy()
        lam_g[two] += out.lam_g[self.n_g :]
        out.x, out.lam_x, out.lam_g = out.x[: self.n_x], out.lam_x[: self.n_x], lam_g
        return out


def make_nlp_solver(functions: dict, n_x: int, n_g: int, options: Any, name: str) -> Any:
    """:class:`ElasticNLPSolver` when ``options.elastic`` is set, else
    :class:`verimpc.mpc.solvers.NLPSolver`."""
    from .solvers import NLPSolver

    if getattr(options, "elastic", None) is not None:
        return ElasticNLPSolver(functions, n_x, n_g, options, name)
    return NLPSolver(functions, n_x, n_g, options, name)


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
    from scipy.optimize import fsolve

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


def trapezoidal_functions(
    system: MixedMonotoneSystem,
    xx: Any,
    u: Any,
    wp: Any,
    dt: float,
    bounds: Any,
    name: str,
    newton_iterations: int = 4,
) -> tuple[Any, Any]:
    """The implicit trapezoidal rule as CasADi functions for the multiple-shooting NLP.

    Parameters
    ----------
    system : MixedMonotoneSystem
    xx : casadi.SX (2n, 1)
        Symbol of the box at node ``k`` (lower then upper corner).
    u : casadi.SX (m, 1)
        Symbol of the held input.
    wp : casadi.SX
        Symbol of the disturbance data ``bounds`` is written in.
    dt : float
    bounds : ConstantBounds or callable
        The disturbance bounds, evaluated at each node's box (an expression of ``wp``).
    name : str
    newton_iterations : int
        Newton iterations of the step function (from the explicit Euler predictor).

    Returns
    -------
    step : casadi.Function
        ``(xx, u, wp) -> xx_next`` (Newton's method on the residual).
    gap : casadi.Function
        ``(xx, u, wp, xx_next) -> residual`` (:func:`trapezoidal_gap`, stacked), zero
        exactly on the rule.
    """
    import casadi as ca

    n = system.n
    nxt = ca.SX.sym("next", 2 * n)
    g_lo, g_hi = trapezoidal_gap(system, xx[:n], xx[n:], nxt[:n], nxt[n:], u, dt, bounds)
    res = ca.vertcat(g_lo, g_hi)
    gap = ca.Function(f"{name}_trap_gap", [xx, u, wp, nxt], [res], ["xx", "u", "w", "next"], ["gap"], {"cse": True})
    newton = ca.Function(f"{name}_trap_newton", [nxt, xx, u, wp], [res, ca.jacobian(res, nxt)], {"cse": True})
    f_lo, f_hi = _node_rhs(system, xx[:n], xx[n:], u, bounds)
    z = ca.vertcat(xx[:n] + dt * f_lo, xx[n:] + dt * f_hi)
    for _ in range(int(newton_iterations)):
        r, J = newton(z, xx, u, wp)
        z = z - ca.solve(J, r)
    step = ca.Function(name, [xx, u, wp], [z], ["xx", "u", "w"], ["xx_next"], {"cse": True})
    return step, gap


class _FiniteDifferenceJacobian:
    """Forward differences of ``nlp: (x, p) -> (f, g)`` on the structural sparsity of its
    exact first derivatives (see :func:`finite_difference_functions`)."""

    def __init__(self, nlp: Any, jac_f_sp: Any, jac_g_sp: Any) -> None:
        import casadi as ca

        self.nlp = nlp
        self.n_x = int(nlp.size1_in(0))
        both = ca.vertcat(jac_f_sp, jac_g_sp) if jac_g_sp.size1() else jac_f_sp
        colors = both.uni_coloring()  # (n_x, n_colors): column j belongs to colour k
        rows, cols = (np.asarray(v, dtype=int) for v in colors.get_triplet())
        self.groups = [rows[cols == k] for k in range(colors.size2())]
        self.f_cols = np.asarray(jac_f_sp.get_triplet()[1], dtype=int)
        g_rows, g_cols = (np.asarray(v, dtype=int) for v in jac_g_sp.get_triplet())
        self.g_rows, self.g_cols = g_rows, g_cols
        self.jac_f_sp, self.jac_g_sp = jac_f_sp, jac_g_sp
        self.evaluations = 0

    def __call__(self, x: np.ndarray, p: np.ndarray) -> tuple[float, Any, np.ndarray, Any]:
        import casadi as ca

        x = np.asarray(x, dtype=float).reshape(-1)
        f0, g0 = (np.asarray(v, dtype=float).reshape(-1) for v in self.nlp(x, p))
        step = np.sqrt(np.finfo(float).eps) * np.maximum(np.abs(x), 1.0) * np.where(x < 0, -1.0, 1.0)
        d_f = np.zeros(self.n_x)
        d_g = np.zeros(self.g_rows.size)
        colour_of = np.empty(self.n_x, dtype=int)
        diffs_f, diffs_g = [], []
        for k, group in enumerate(self.groups):
            colour_of[group] = k
            xp = x.copy()
            xp[group] += step[group]
            f1, g1 = (np.asarray(v, dtype=float).reshape(-1) for v in self.nlp(xp, p))
            diffs_f.append(f1 - f0)
            diffs_g.append(g1 - g0)
        self.evaluations += len(self.groups) + 1
        if self.f_cols.size:
            d_f[self.f_cols] = [diffs_f[colour_of[j]][0] / step[j] for j in self.f_cols]
        if self.g_rows.size:
            dg = np.stack(diffs_g)  # (n_colors, n_g)
            d_g = dg[colour_of[self.g_cols], self.g_rows] / step[self.g_cols]
        jac_f = ca.DM(self.jac_f_sp, d_f[self.f_cols] if self.f_cols.size else 0.0)
        jac_g = ca.DM(self.jac_g_sp, d_g)
        return float(f0[0]), jac_f, g0, jac_g


def finite_difference_functions(nlp: Any) -> dict:
    """First derivatives of an NLP by forward differences, as ``nlpsol`` takes them.

    The step of variable ``j`` is fmincon's default ``sqrt(eps) max(|x_j|, 1)`` (with the
    sign of ``x_j``).  Columns are perturbed together in structurally orthogonal groups
    (a colouring of the exact Jacobian's sparsity), which gives the same differences as
    perturbing one column at a time, in fewer evaluations.

    Parameters
    ----------
    nlp : casadi.Function
        ``(x, p) -> (f, g)``.

    Returns
    -------
    dict
        ``"jac_fg"``: ``(x, p) -> (f, grad_f_x, g, jac_g_x)`` (``sqpmethod``; the gradient a
        dense column, as ``sqpmethod`` reads it);
        ``"grad_f"``: ``(x, p) -> (f, grad_f)`` and ``"jac_g"``: ``(x, p) -> (g, jac_g)``
        (Ipopt); ``"fd_callback"``: the Python callback behind them (keep a reference
        while the solver lives).
    """
    import casadi as ca

    x, p = ca.MX.sym("x", nlp.sparsity_in(0)), ca.MX.sym("p", nlp.sparsity_in(1))
    f, g = nlp(x, p)
    jac_f_sp = ca.jacobian_sparsity(f, x)
    jac_g_sp = ca.jacobian_sparsity(g, x)
    fd = _FiniteDifferenceJacobian(nlp, jac_f_sp, jac_g_sp)
    cb = _FDCallback(f"{nlp.name()}_fd", fd)
    outs = cb(x, p)
    # the gradient as a dense column: sqpmethod (and Ipopt) copy the nonzeros of this
    # output into a dense gradient, so a sparse row would put them on the first entries
    grad = ca.densify(outs[1].T)
    return {
        "jac_fg": ca.Function(
            "nlp_jac_fg", [x, p], [outs[0], grad, outs[2], outs[3]], ["x", "p"], ["f", "grad_f_x", "g", "jac_g_x"]
        ),
        "grad_f": ca.Function("nlp_grad_f", [x, p], [outs[0], grad], ["x", "p"], ["f", "grad_f_x"]),
        "jac_g": ca.Function("nlp_jac_g", [x, p], [outs[2], outs[3]], ["x", "p"], ["g", "jac_g_x"]),
        "fd_callback": cb,
        "fd": fd,
    }


def _fd_callback_class() -> type:
    import casadi as ca

    class FDCallback(ca.Callback):
        """``(x, p) -> (f, jac_f_x, g, jac_g_x)`` by :class:`_FiniteDifferenceJacobian`."""

        def __init__(self, name: str, fd: _FiniteDifferenceJacobian) -> None:
            ca.Callback.__init__(self)
            self.fd = fd
            self.construct(name, {})

        def get_n_in(self) -> int:
            return 2

        def get_n_out(self) -> int:
            return 4

        def get_sparsity_in(self, i: int) -> Any:
            return self.fd.nlp.sparsity_in(i)

        def get_sparsity_out(self, i: int) -> Any:
            return [
                ca.Sparsity.dense(1, 1),
                self.fd.jac_f_sp,
                ca.Sparsity.dense(self.fd.nlp.size1_out(1), 1),
                self.fd.jac_g_sp,
            ][i]

        def eval(self, arg: Any) -> list:
            f, jf, g, jg = self.fd(np.asarray(arg[0]).reshape(-1), np.asarray(arg[1]).reshape(-1))
            return [f, jf, g, jg]

    return FDCallback


def _FDCallback(name: str, fd: _FiniteDifferenceJacobian) -> Any:  # noqa: N802
    return _fd_callback_class()(name, fd)
