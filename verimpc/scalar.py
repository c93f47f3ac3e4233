"""The simplified scalar setting of Theorem 2 (Sec. 7.1, eqs. 28-31 and 37-39).

System (28): ``x[k+1] = x[k] + u[k] + g(x[k])``; goal interval ``X_G = [x_G_lo, x_G_hi]``;
reach ``X_G`` at ``k = 1`` or ``k = 2`` with minimal ``|u[0]| + |u[1]|`` (29).  ``g(x[0])``
is observed exactly before ``u[0]`` is chosen, ``g(x[1])`` exactly before ``u[1]`` is chosen;
a Gaussian process (fitted on observations that include ``x[0]``) gives ``mu`` and ``sigma``.

The proxy problem (31)
----------------------
Because ``g(x[0]) = g0`` is known, ``x[1] = x[1]^ = x0 + u[0] + g0`` is a point, and the
embedding step (30) from that point gives ``x[2] = x1 + u[1] + mu(x1) - beta_lo sigma(x1)``,
``x[2]^ = x1 + u[1] + mu(x1) + beta_hi sigma(x1)``.  Problem (31) asks for
``[x[1], x[1]^] ⊆ X_G`` *or* ``[x[2], x[2]^] ⊆ X_G`` with ``beta_lo, beta_hi in
[beta_min, beta_max]``: the Pessimist uses ``beta_min = beta_max`` (so
``beta_lo = beta_hi = beta_max``), the Optimist ``beta_min = 0``.

``mu(x1)`` and ``sigma(x1)`` depend on ``u[0]``, so (31) is not convex.  For a *fixed*
candidate ``x1`` it is a linear program in ``(u[1], beta_lo, beta_hi)`` (``u[0] = x1 - x0 -
g0`` is then fixed), and the one-step case ``x1 in X_G`` is a linear program in ``u[0]``.
:func:`plan` solves the family:

* all candidates of one pass are blocks of ONE block-separable cvxpy LP (minimising the
  sum of the block costs minimises every block; see :class:`_BlockLP`), built once per block
  count with cvxpy ``Parameter`` s (DPP, asserted with ``is_dpp()``) and re-solved with
  ``solver=cp.CLARABEL`` (settings :data:`CLARABEL_OPTIONS`) by changing parameter values
  only; the one-step case is one more block (``x1 := x0 + g0``, ``mu = sigma = 0``);
* goal and input constraints are elastic (slacks with weight 10 > 1, an exact penalty: a
  block that has a feasible point is solved exactly, a block whose slack stays positive is
  infeasible);
* the candidates ``x1`` form a branch-and-bound grid (31 cells in the first pass, then the
  15 most promising cells are trisected per pass) over the only interval that can hold the
  optimum, ``|x1 - (x0 + g0)| <= min(J_1, u_max)`` with ``J_1`` the one-step cost;
* :func:`plan_many` packs the blocks of up to ``batch`` instances into one LP.

Error bound (documented and reported per plan)
----------------------------------------------
With ``a = x0 + g0``, ``A = x_G_lo + beta_min sigma - mu`` and ``B = x_G_hi - beta_min sigma - mu``
the cost of (31) as a function of the candidate is

    ``J(x1) = |x1 - a| + max(0, A(x1) - x1, x1 - B(x1))``

(the optimal ``beta`` is ``beta_min``: it loosens both goal constraints), feasible where
``2 beta_min sigma(x1) <= |X_G|`` (and ``|u[1]| <= u_max``).  Every cell ``[c - r, c + r]``
gets a *certified* lower bound of ``J`` from

* the Lipschitz bound ``J(c) - (2 + L_mu + beta_min L_sigma) r``;
* the smooth pieces of ``J`` (``|x - a|`` is affine on a cell that does not contain ``a``;
  ``|x - a| -/+ x >= -/+ a`` otherwise), each bounded by a first-order Taylor model
  ``P(c) - |P'(c)| r - M r^2 / 2`` (or by a Lipschitz model where ``sigma`` may vanish);

with the data-independent SE-kernel constants of :class:`_GPBounds`:
``|sigma(x) - sigma(y)| <= sqrt(sf2) |x - y| / l``, ``|var''| <= 2 (1 + sqrt 3) sf2 / l^2``,
``|mu''| <= min(sqrt(3 sf2) ||mu||_H, sf2 sum|alpha|) / l^2`` and a local bound of ``|mu'|``.
A cell is pruned as infeasible only when a lower bound of ``sigma`` (or of ``|u[1]|``) over
the whole cell violates the constraint.  Cells are refined until ``gap_bound = best cost -
min cell lower bound <= tol`` (default ``1e-3``) or ``max_passes`` LP solves;
:attr:`ScalarPlan.gap_bound` bounds ``cost - optimum of (31)`` (exact arithmetic; the LP
itself is accurate to ~1e-10 with :data:`CLARABEL_OPTIONS`).  ``status == "optimal"`` iff
the gap closed (typically in 3 solves, at most ~7 on random instances).

Reported multipliers
--------------------
The optimal ``beta`` of (31) is not unique (any ``beta`` keeping the chosen inputs feasible
is optimal).  :class:`ScalarPlan` reports the *largest* ``beta_lo, beta_hi in [beta_min,
beta_max]`` under which the returned inputs still satisfy (31); for a one-step plan they are
``beta_max``.  The proof of Theorem 2 uses ``beta = 0`` for the Optimist; the inputs (and so
every cost) are the same.
"""

from __future__ import annotations

import logging
import math
import time
import warnings
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import lru_cache
from typing import Any, NamedTuple, cast

import cvxpy as cp
import numpy as np

from ._threads import limit_threads
from ._validation import finite_float
from .gp.posterior import GaussianProcess, se_kernel
from .gp.smoothness import smoothness_constants
from .results import ResultStatus

__all__ = [
    "STRATEGIES",
    "ScalarProblem",
    "ScalarPlan",
    "ScalarPlanStatus",
    "ScalarInstance",
    "GPPriorDraw",
    "beta_range",
    "plan",
    "plan_many",
    "realized_cost",
    "realized_u1",
    "random_problem",
]

logger = logging.getLogger("verimpc.scalar")

#: Strategy names of Theorem 2.
STRATEGIES = ("Pessimism", "Optimism")


def _check_strategy(strategy: object) -> str:
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy must be one of {STRATEGIES} (the names of Algorithms 2 and 3), got {strategy!r}")
    return str(strategy)


#: Weight of the elastic goal/input slacks (any value > 1 is an exact penalty).
_PENALTY = 10.0
#: Default candidates per LP solve (odd: ``x0 + g0`` is a first-pass candidate).
_GRID = 31
#: Clarabel settings (tighter than the defaults: block costs are read individually, so the
#: absolute accuracy of each block matters; ~1e-10 in practice at ~no extra cost).
CLARABEL_OPTIONS = {"tol_gap_abs": 1e-10, "tol_gap_rel": 1e-10, "tol_feas": 1e-10, "tol_ktratio": 1e-8}


# ============================================================================ problem
@dataclass(frozen=True)
class ScalarProblem:
    """One instance of problem (29)/(31).

    Parameters
    ----------
    x0 : float
        Initial state ``x[0]``.
    goal : (float, float)
        The goal interval ``X_G = [x_G_lo, x_G_hi]`` (``lo <= hi``).
    gp : GaussianProcess
        Posterior of ``g`` (1-D inputs, fitted on at least one observation).
    beta_max : float
        ``beta_MAX >= 0`` (the Pessimist's multiplier; the Optimist's upper bound).
    g0 : float, optional
        The exactly observed ``g(x0)``; default: the GP mean at ``x0``.
    u_max : float, default inf
        Optional input bound ``|u[k]| <= u_max`` (keyword only; the paper has none).  With it
        an instance can be infeasible.
    """

    x0: float
    goal: tuple[float, float]
    gp: GaussianProcess
    beta_max: float
    g0: float | None = None
    u_max: float = math.inf

    def __post_init__(self) -> None:
        x0 = finite_float(self.x0, "x0")
        try:
            lo, hi = (float(v) for v in self.goal)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"goal must be a (lo, hi) pair of numbers, got {self.goal!r}") from exc
        if not (math.isfinite(lo) and math.isfinite(hi)):
            raise ValueError(f"goal must be finite, got {self.goal!r}")
        if lo > hi:
            raise ValueError(f"goal must be non-empty (lo <= hi), got {self.goal!r}")
        if not isinstance(self.gp, GaussianProcess):
            raise TypeError(f"gp must be a GaussianProcess, got {type(self.gp).__name__}")
        if self.gp.n_observations == 0:
            raise ValueError("gp must be fitted on at least one observation")
        if self.gp.input_dim != 1:
            raise ValueError(f"gp must have 1-D inputs, got input_dim = {self.gp.input_dim}")
        beta = finite_float(self.beta_max, "beta_max")
        if beta < 0:
            raise ValueError(f"beta_max must be >= 0, got {self.beta_max!r}")
        g0 = float(self.gp.predict([x0])[0][0]) if self.g0 is None else finite_float(self.g0, "g0")
        try:
            u_max = float(self.u_max)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"u_max must be a number (or inf), got {type(self.u_max).__name__}") from exc
        if math.isnan(u_max) or u_max < 0:
            raise ValueError(f"u_max must be >= 0 (or inf), got {self.u_max!r}")
        object.__setattr__(self, "x0", x0)
        object.__setattr__(self, "goal", (lo, hi))
        object.__setattr__(self, "beta_max", beta)
        object.__setattr__(self, "g0", g0)
        object.__setattr__(self, "u_max", u_max)

    @property
    def goal_lo(self) -> float:
        return self.goal[0]

    @property
    def goal_hi(self) -> float:
        return self.goal[1]

    @property
    def drift_point(self) -> float:
        """``x0 + g0``: the state ``x[1]`` reached with ``u[0] = 0``."""
        return self.x0 + cast(float, self.g0)  # a float after __post_init__

    def one_step_cost(self) -> float:
        """``min |u[0]|`` with ``x0 + u[0] + g0 in X_G`` (the one-step case), ignoring ``u_max``."""
        return float(_dist(self.drift_point, self.goal_lo, self.goal_hi))


def _dist(x: Any, lo: Any, hi: Any) -> Any:
    """Distance of ``x`` to ``[lo, hi]`` (numpy broadcasting)."""
    return np.maximum(0.0, np.maximum(np.subtract(lo, x), np.subtract(x, hi)))


def _proj0(lo: Any, hi: Any) -> Any:
    """The point of ``[lo, hi]`` closest to 0 (the minimal-magnitude input)."""
    return np.clip(0.0, lo, hi)


def beta_range(problem: ScalarProblem, strategy: str) -> tuple[float, float]:
    """``(beta_min, beta_max)`` of a strategy: ``(beta_max, beta_max)`` for the Pessimist,
    ``(0, beta_max)`` for the Optimist (Theorem 2)."""
    if not isinstance(problem, ScalarProblem):
        raise TypeError(f"problem must be a ScalarProblem, got {type(problem).__name__}")
    if _check_strategy(strategy) == "Pessimism":
        return problem.beta_max, problem.beta_max
    return 0.0, problem.beta_max


class ScalarPlanStatus(ResultStatus):
    """Outcome of :func:`plan` (:attr:`ScalarPlan.status`)."""

    #: certified optimality gap at most ``tol``
    OPTIMAL = "optimal"
    #: a feasible plan, but ``max_passes`` was reached first (``gap_bound`` says how far)
    SUBOPTIMAL = "suboptimal"
    #: no input pair reaches ``X_G`` (or none was found; the message says which)
    INFEASIBLE = "infeasible"
    #: the LP solver failed (its own status is in ``solver_status``)
    SOLVER_ERROR = "solver-error"


@dataclass(kw_only=True)
class ScalarPlan:
    """The solution of (31) for one strategy.

    Attributes
    ----------
    strategy : str
        ``"Pessimism"`` or ``"Optimism"``.
    success : bool
        A plan satisfying (31) was found (status optimal or suboptimal).
    status : ScalarPlanStatus
        ``"optimal"`` (gap closed), ``"suboptimal"`` (``max_passes`` reached; ``gap_bound`` says
        how far), ``"infeasible"`` or ``"solver-error"``.
    u0, u1 : float
        ``u^0[0]`` and the proposed ``u^0[1]`` (0 for a one-step plan); NaN if infeasible.
    beta_lo, beta_hi : float
        Largest multipliers in ``[beta_min, beta_max]`` under which the inputs satisfy (31).
    cost : float
        ``J^0 = |u0| + |u1|`` (inf if infeasible).
    reaches_at : int
        1 (``x[1] in X_G``) or 2; 0 if infeasible.
    x1 : float
        The (exactly predicted, eq. 38) state ``x[1]``.
    x2_lo, x2_hi : float
        The planned reachable interval at ``k = 2`` (NaN for a one-step plan).
    mu1, sigma1 : float
        ``mu(x1)`` and ``sigma(x1)`` of the GP.
    gap_bound : float
        Certified bound on ``cost - optimum of (31)`` (see the module docstring).
    n_solves, n_candidates : int
        LP solves and candidates ``x1`` evaluated.
    wall_time : float
        Wall time in seconds.
    message : str
    solver_status : str
        Clarabel's status of the failing LP (``"solver-error"`` only; else empty).
    """

    strategy: str
    status: ScalarPlanStatus
    success: bool = False
    u0: float = math.nan
    u1: float = math.nan
    beta_lo: float = math.nan
    beta_hi: float = math.nan
    cost: float = math.inf
    reaches_at: int = 0
    x1: float = math.nan
    x2_lo: float = math.nan
    x2_hi: float = math.nan
    mu1: float = math.nan
    sigma1: float = math.nan
    gap_bound: float = math.inf
    n_solves: int = 0
    n_candidates: int = 0
    wall_time: float = 0.0
    message: str = ""
    solver_status: str = ""

    def __post_init__(self) -> None:
        self.status = ScalarPlanStatus(self.status)
        self.success = self.status in (ScalarPlanStatus.OPTIMAL, ScalarPlanStatus.SUBOPTIMAL)

    @property
    def feasible(self) -> bool:
        """The same as :attr:`success` (the plan satisfies (31))."""
        return self.success


# ============================================================================ the LP family
class _BlockLP:
    """The block-separable LP of (31): ``n`` independent blocks, one per candidate ``x1``.

    Block ``i`` (parameters ``x1, mu = mu(x1), sigma = sigma(x1), x_G, beta_min, beta_max``)::

        minimise   |u1| + 10 (s_lo + s_hi [+ s_u])
        subject to x1 + u1 + mu - sigma beta_lo + s_lo >= x_G_lo       (x[2]  of (30) in X_G)
                   x1 + u1 + mu + sigma beta_hi - s_hi <= x_G_hi       (x[2]^ of (30) in X_G)
                   beta_min <= beta_lo, beta_hi <= beta_max,  [|u1| <= u_max + s_u],  s >= 0

    (``u[0] = x1 - x0 - g0`` is fixed by the candidate; its cost is added outside).  The
    one-step case ``x[1] in X_G`` is the same block with ``x1 := x0 + g0``, ``mu = sigma = 0``:
    then ``u1`` plays ``u[0]``.  Compiled once per block count (DPP) and re-solved by
    changing the parameter values."""

    def __init__(self, n: int, bounded: bool) -> None:
        self.n, self.bounded = n, bounded
        P = cp.Parameter
        self.params = {
            "x1": P(n, name="x1"),
            "mu": P(n, name="mu"),
            "sigma": P(n, nonneg=True, name="sigma"),
            "goal_lo": P(n, name="goal_lo"),
            "goal_hi": P(n, name="goal_hi"),
            "beta_min": P(n, nonneg=True, name="beta_min"),
            "beta_max": P(n, nonneg=True, name="beta_max"),
        }
        q = self.params
        self.u1 = cp.Variable(n, name="u1")
        bl = cp.Variable(n, name="beta_lo")
        bh = cp.Variable(n, name="beta_hi")
        self.s = cp.Variable((2, n), nonneg=True, name="goal_slack")
        centre = q["x1"] + self.u1 + q["mu"]
        cons = [
            bl >= q["beta_min"],
            bl <= q["beta_max"],
            bh >= q["beta_min"],
            bh <= q["beta_max"],
            centre - cp.multiply(q["sigma"], bl) + self.s[0] >= q["goal_lo"],
            centre + cp.multiply(q["sigma"], bh) - self.s[1] <= q["goal_hi"],
        ]
        slack = cp.sum(self.s)
        if bounded:
            q["u_max"] = P(n, nonneg=True, name="u_max")
            self.su = cp.Variable(n, nonneg=True, name="input_slack")
            cons.append(cp.abs(self.u1) <= q["u_max"] + self.su)
            slack = slack + cp.sum(self.su)
        self.problem = cp.Problem(cp.Minimize(cp.sum(cp.abs(self.u1)) + _PENALTY * slack), cons)
        if not self.problem.is_dpp():  # pragma: no cover - structural guarantee
            raise RuntimeError("the scalar planning LP must be DPP")
        self.n_solves = 0

    def solve(self, values: dict[str, np.ndarray]) -> bool:
        """Set the parameter values and re-solve; True on success."""
        for name, par in self.params.items():
            par.value = values[name]
        self.n_solves += 1
        try:
            with warnings.catch_warnings():
                # cvxpy warns on an inaccurate solution; its status is handled (and logged) here
                warnings.filterwarnings("ignore", message="Solution may be inaccurate", category=UserWarning)
                self.problem.solve(solver=cp.CLARABEL, verbose=False, **CLARABEL_OPTIONS)
        except cp.error.SolverError as exc:
            logger.warning("Clarabel failed on the scalar LP: %s", exc)
            return False
        if self.problem.status == cp.OPTIMAL_INACCURATE:
            logger.debug("Clarabel: the scalar LP's solution may be inaccurate (accepted as %s)", self.problem.status)
        return self.problem.status in (cp.OPTIMAL, cp.OPTIMAL_INACCURATE) and self.u1.value is not None

    def slack(self) -> np.ndarray:
        """Total constraint violation per block, shape (n,)."""
        out = np.asarray(self.s.value).sum(axis=0)
        return out + np.asarray(self.su.value) if self.bounded else out


@lru_cache(maxsize=16)
def _block_lp(n: int, bounded: bool) -> _BlockLP:
    """The compiled LP with ``n`` blocks (built once per process and block count)."""
    logger.debug("building the scalar LP with %d blocks (bounded=%s)", n, bounded)
    return _BlockLP(n, bounded)


class _GPBounds:
    """Values, derivatives and curvature bounds of ``mu`` and ``sigma`` for one GP (1-D SE kernel).

    The data-independent and data-wide constants are those of
    :func:`verimpc.gp.smoothness_constants` (in the unscaled coordinate ``x``, i.e. divided
    by ``l`` per derivative):

    * ``|var''| <= 2 (1 + sqrt 3) sf2 / l^2`` (``Mvar``; ``var = sigma^2``);
    * ``|mu''| <= min(sqrt(3) sf ||mu||_H, sum |alpha_i| sf2) / l^2`` (``M``; RKHS norm
      ``||mu||_H^2 = alpha^T K alpha``);
    * ``|mu'| <= min(lip_mu / l, sum_i |alpha_i| sf2 / l max_cell rho(|x - x_i| / l))`` (the
      second, local, bound per cell);
    * ``|sigma(x) - sigma(y)| <= sf |x - y| / l``.
    """

    def __init__(self, gp: GaussianProcess) -> None:
        self.sf2 = gp.signal_variance
        self.sf = math.sqrt(self.sf2)
        self.ell = float(gp.lengthscale[0])
        self.X = gp.X[:, 0]
        self.alpha = gp.alpha
        self.Linv = gp.cholesky_inverse()
        const = smoothness_constants(gp, d=1)
        self.abs_alpha = np.abs(self.alpha)
        self.L_sigma = const.lip_sigma / self.ell
        self.L_mu_rkhs = const.lip_mu / self.ell
        self.M_mu = float(const.M[0])
        self.M_var = float(const.Mvar[0])

    def evaluate(self, c: np.ndarray) -> dict[str, np.ndarray]:
        """``mu, sigma`` (eqs. 13, 15), ``dmu = mu'``, ``var = sigma^2`` and ``dvar = var'`` at ``c`` (n,)."""
        diff = c[None, :] - self.X[:, None]  # (t, n)
        k = self.sf2 * np.exp(-0.5 * (diff / self.ell) ** 2)
        dk = -k * diff / self.ell**2
        v = self.Linv @ k
        dv = self.Linv @ dk
        var = np.clip(self.sf2 - np.sum(v * v, axis=0), 0.0, None)
        return {
            "mu": self.alpha @ k,
            "dmu": self.alpha @ dk,
            "sd": np.sqrt(var),
            "var": var,
            "dvar": -2.0 * np.sum(v * dv, axis=0),
        }

    def L_mu(self, c: np.ndarray, r: np.ndarray) -> np.ndarray:
        """Bound of ``|mu'|`` on the cells ``[c - r, c + r]``."""
        d = np.abs(c[:, None] - self.X[None, :]) / self.ell
        rr = r[:, None] / self.ell
        local = (self.abs_alpha[None, :] * _rho_max(np.maximum(d - rr, 0.0), d + rr)).sum(axis=1) * self.sf2 / self.ell
        return np.minimum(local, self.L_mu_rkhs)


def _rho_max(lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """max of ``s exp(-s^2/2)`` over ``s in [lo, hi]`` (``0 <= lo <= hi``); the max is at s = 1."""
    s = np.clip(1.0, lo, hi)
    return s * np.exp(-0.5 * s * s)


_FIELDS = ("mu", "dmu", "sd", "var", "dvar")


class _Search:
    """Branch-and-bound state of one instance: cells ``[c - r, c + r]`` with the LP cost at
    the centre and a certified lower bound of the cost of (31) over the cell."""

    def __init__(self, problem: ScalarProblem, strategy: str, grid: int, tol: float) -> None:
        self.problem = problem
        self.strategy = strategy
        self.grid = grid
        self.tol = tol
        self.beta_min, self.beta_max = beta_range(problem, strategy)
        self.gpb = _GPBounds(problem.gp)
        self.a = problem.drift_point
        self.J1 = problem.one_step_cost()
        self.one_step_ok = self.J1 <= problem.u_max
        self.radius = min(self.J1, problem.u_max)
        self.width = problem.goal_hi - problem.goal_lo
        self.cells = {name: np.empty(0) for name in ("c", "r", "J", "LB") + _FIELDS}
        self.done = False
        self.n_solves = 0
        self.n_candidates = 0
        self.t_start = time.perf_counter()
        self.best_two: tuple[float, float, float, float, float] | None = None  # (J, x1, u1, mu, sigma)
        self.one_step_u0 = math.nan
        self.one_step_feasible = False
        self.pending_one_step = self.one_step_ok
        if self.radius > 0.0:
            r0 = self.radius / grid
            self._set_pending(self.a - self.radius + r0 * (2 * np.arange(grid) + 1), np.full(grid, r0))
        else:  # u[0] = 0 is the only candidate
            self._set_pending(np.array([self.a]), np.zeros(1))

    def _set_pending(self, c: np.ndarray, r: np.ndarray) -> None:
        self.pending, self.pending_r = c, r
        self.pending_ev = self.gpb.evaluate(c)

    # -------------------------------------------------------------- LP blocks
    def n_blocks(self) -> int:
        """LP blocks needed by the next pass (the candidates, plus the one-step block once)."""
        return self.pending.size + (1 if self.pending_one_step else 0)

    def block_values(self) -> dict[str, np.ndarray]:
        """Parameter values of this instance's blocks (see :class:`_BlockLP`)."""
        p = self.problem
        m = self.n_blocks()
        x1, mu, sd = self.pending, self.pending_ev["mu"], self.pending_ev["sd"]
        if self.pending_one_step:  # x1 := x0 + g0, mu = sigma = 0: u1 plays u[0]
            x1, mu, sd = np.append(x1, self.a), np.append(mu, 0.0), np.append(sd, 0.0)
        vals = {
            "x1": x1,
            "mu": mu,
            "sigma": sd,
            "goal_lo": np.full(m, p.goal_lo),
            "goal_hi": np.full(m, p.goal_hi),
            "beta_min": np.full(m, self.beta_min),
            "beta_max": np.full(m, self.beta_max),
        }
        if math.isfinite(p.u_max):
            vals["u_max"] = np.full(m, p.u_max)
        return vals

    # -------------------------------------------------------------- bounds
    def _cell_bounds(self, c: np.ndarray, r: np.ndarray, J_lp: np.ndarray, ev: dict[str, np.ndarray]) -> np.ndarray:
        """Certified lower bounds of the cost of (31) on the cells ``[c - r, c + r]`` (inf: the
        cell has no feasible point); ``J_lp`` is the LP cost at the centres (inf if infeasible).

        With ``A = x_G_lo + beta_min sigma - mu``, ``B = x_G_hi - beta_min sigma - mu`` and
        ``a = x0 + g0`` the cost is ``J(x) = |x - a| + max(0, A(x) - x, x - B(x))`` (the optimal
        ``beta`` is ``beta_min``).  On a cell ``J`` is bounded below by each smooth piece
        (``|x - a|`` is affine on a cell that does not contain ``a``; ``|x - a| -/+ x >= -/+ a``
        otherwise) and each piece by its first-order Taylor model with the curvature bounds of
        :class:`_GPBounds` (``P(c) - |P'(c)| r - M r^2 / 2``), or, where ``sigma`` may vanish
        on the cell, by a Lipschitz model; plus the plain Lipschitz bound of ``J``."""
        p, g, beta = self.problem, self.gpb, self.beta_min
        mu, dmu, sd, var, dvar = (ev[k] for k in _FIELDS)
        with np.errstate(divide="ignore", invalid="ignore"):
            var_lo = var - np.abs(dvar) * r - 0.5 * g.M_var * r * r
            smooth = var_lo > 0.0
            s_lo_T = np.sqrt(np.where(smooth, var_lo, 1.0))
            dsd = np.where(smooth, dvar / (2.0 * np.maximum(sd, 1e-300)), 0.0)
            dsd_max = (np.abs(dvar) + g.M_var * r) / (2.0 * s_lo_T)
            M_sd = np.where(smooth, (g.M_var + 2.0 * dsd_max**2) / (2.0 * s_lo_T), np.inf)
        sd_lo = np.maximum(np.where(smooth, s_lo_T, 0.0), sd - g.L_sigma * r)
        M = g.M_mu + (beta * np.where(smooth, M_sd, 0.0) if beta > 0 else 0.0)
        L_mu = g.L_mu(c, r)
        A = p.goal_lo + beta * sd - mu
        nB = beta * sd + mu - p.goal_hi  # -B
        quad = 0.5 * M * r * r
        lip_var = np.minimum(np.abs(dmu) * r + 0.5 * g.M_mu * r * r, L_mu * r) + beta * g.L_sigma * r
        bdsd = beta * dsd

        def lower(val, slope_lin, sign_mu):
            """Lower bound on the cell of ``val + slope_lin (x - c) + sign_mu (mu(x) - mu(c)) +
            beta (sigma(x) - sigma(c))``: Taylor model where sigma is smooth, else Lipschitz."""
            slope = slope_lin + sign_mu * dmu + bdsd
            taylor = np.where(smooth, val - np.abs(slope) * r - quad, -np.inf)
            return np.maximum(taylor, val - np.abs(slope_lin) * r - lip_var)

        dist_a = np.abs(c - self.a)
        side = np.sign(c - self.a)
        inside = dist_a < r
        h = np.maximum(0.0, np.maximum(A - c, c + nB))
        J_ext = np.where(np.isfinite(J_lp), J_lp, dist_a + h)
        bounds = [
            np.zeros_like(c),
            dist_a - r,
            J_ext - (2.0 + L_mu + beta * g.L_sigma) * r,
            lower(A - self.a, 0.0, -1.0),  # J >= A(x) - a
            lower(self.a + nB, 0.0, 1.0),
        ]  # J >= a - B(x)
        # on a cell not containing a: J >= s (x - a) + A(x) - x and J >= s (x - a) + x - B(x)
        p2 = lower(dist_a + A - c, side - 1.0, -1.0)
        p3 = lower(dist_a + c + nB, side + 1.0, 1.0)
        bounds += [np.where(inside, -np.inf, p2), np.where(inside, -np.inf, p3)]
        LB = np.maximum.reduce(bounds)
        # cells without any feasible point (only decided when the centre is infeasible)
        h_lo = np.maximum(lower(A - c, -1.0, -1.0), lower(c + nB, 1.0, 1.0))
        dead = ~np.isfinite(J_lp) & ((2.0 * beta * sd_lo > self.width) | (h_lo > p.u_max))
        return np.where(dead, np.inf, LB)

    def ingest(self, u1: np.ndarray, slack: np.ndarray) -> None:
        """Read the LP solution of this instance's blocks (``u1``, ``slack``: shape (n_blocks,))."""
        p = self.problem
        n = self.pending.size
        self.n_solves += 1
        feas_tol = 1e-7 * (1.0 + abs(p.goal_lo) + abs(p.goal_hi) + abs(self.a))
        if self.pending_one_step:
            if slack[n] <= feas_tol:
                self.one_step_feasible = True
                self.one_step_u0 = float(u1[n])
            self.pending_one_step = False
        self.n_candidates += n
        c, r, ev = self.pending, self.pending_r, self.pending_ev
        u1 = np.asarray(u1[:n], dtype=float)
        feasible = slack[:n] <= feas_tol
        J = np.where(feasible, np.abs(c - self.a) + np.abs(u1), np.inf)
        LB = self._cell_bounds(c, r, J, ev)
        if np.any(feasible):
            i = int(np.argmin(J))
            if self.best_two is None or J[i] < self.best_two[0]:
                self.best_two = (float(J[i]), float(c[i]), float(u1[i]), float(ev["mu"][i]), float(ev["sd"][i]))
        new = {"c": c, "r": r, "J": J, "LB": LB, **{k: ev[k] for k in _FIELDS}}
        self.cells = {k: np.concatenate([self.cells[k], new[k]]) for k in self.cells}

    @property
    def upper(self) -> float:
        ub = self.J1 if (self.one_step_ok and self.one_step_feasible) else math.inf
        if self.best_two is not None:
            ub = min(ub, self.best_two[0])
        return ub

    def gap(self) -> float:
        """Certified ``best cost - lower bound of the optimum`` (0 when infeasibility is proven)."""
        ub = self.upper
        LB = self.cells["LB"]
        lb = float(np.min(LB)) if LB.size else -math.inf
        if not math.isfinite(ub):
            return math.inf if math.isfinite(lb) else 0.0
        return max(0.0, ub - min(lb, ub))

    def next_pass(self) -> bool:
        """Trisect the ``grid // 2`` live cells with the smallest lower bounds; False if none is live."""
        ub = self.upper
        thresh = ub - self.tol if math.isfinite(ub) else math.inf
        LB = self.cells["LB"]
        live = np.flatnonzero((LB < thresh) & np.isfinite(LB))
        if live.size == 0:
            return False
        pick = live[np.argsort(LB[live], kind="stable")[: self.grid // 2]]
        cl = self.cells
        c, r = cl["c"][pick], cl["r"][pick] / 3.0
        self._set_pending(np.concatenate([c - 2.0 * r, c + 2.0 * r]), np.concatenate([r, r]))
        # the middle third keeps its (already evaluated) centre
        cl["r"][pick] = r
        cl["LB"][pick] = self._cell_bounds(c, r, cl["J"][pick], {k: cl[k][pick] for k in _FIELDS})
        return True

    # -------------------------------------------------------------- result
    def result(self) -> ScalarPlan:
        p = self.problem
        gap = self.gap()
        common: dict[str, Any] = dict(
            n_solves=self.n_solves, n_candidates=self.n_candidates, wall_time=time.perf_counter() - self.t_start
        )
        one = self.J1 if (self.one_step_ok and self.one_step_feasible) else math.inf
        two = self.best_two[0] if self.best_two is not None else math.inf
        if not math.isfinite(min(one, two)):
            msg = (
                "no input pair reaches X_G"
                if gap == 0.0
                else "no feasible candidate found (infeasibility not certified)"
            )
            return ScalarPlan(
                strategy=self.strategy, status=ScalarPlanStatus.INFEASIBLE, gap_bound=gap, message=msg, **common
            )
        status = ScalarPlanStatus.OPTIMAL if gap <= self.tol else ScalarPlanStatus.SUBOPTIMAL
        msg = (
            "" if status == "optimal" else f"gap {gap:.3g} > tol after {self.n_solves} solves; raise max_passes or tol"
        )
        if self.best_two is None or one <= two:
            x1 = self.a + self.one_step_u0
            mu1, sd1 = (float(v[0]) for v in p.gp.predict([x1]))
            return ScalarPlan(
                strategy=self.strategy,
                status=status,
                u0=self.one_step_u0,
                u1=0.0,
                beta_lo=self.beta_max,
                beta_hi=self.beta_max,
                cost=abs(self.one_step_u0),
                reaches_at=1,
                x1=x1,
                mu1=mu1,
                sigma1=sd1,
                gap_bound=gap,
                message=msg,
                **common,
            )
        _J, x1, u1, mu1, sd1 = self.best_two
        centre = x1 + u1 + mu1
        if sd1 > 0:
            blo = min(self.beta_max, max(self.beta_min, (centre - p.goal_lo) / sd1))
            bhi = min(self.beta_max, max(self.beta_min, (p.goal_hi - centre) / sd1))
        else:
            blo = bhi = self.beta_max
        return ScalarPlan(
            strategy=self.strategy,
            status=status,
            u0=x1 - self.a,
            u1=u1,
            beta_lo=blo,
            beta_hi=bhi,
            cost=abs(x1 - self.a) + abs(u1),
            reaches_at=2,
            x1=x1,
            x2_lo=centre - blo * sd1,
            x2_hi=centre + bhi * sd1,
            mu1=mu1,
            sigma1=sd1,
            gap_bound=gap,
            message=msg,
            **common,
        )


class _SolverFailure(RuntimeError):
    pass


def _run_queue(
    problems: list[ScalarProblem], strategy: str, grid: int, tol: float, max_passes: int, slots: int, bounded: bool
) -> list[ScalarPlan]:
    """Branch and bound of many instances sharing one LP of ``slots * (grid + 1)`` blocks.

    Every pass packs the pending blocks of the running instances (first come, first served)
    and starts new instances while blocks are free; unused blocks get zero parameters (a
    feasible dummy block)."""
    pool = slots * (grid + 1)
    lp = _block_lp(pool, bounded)
    out: list[ScalarPlan | None] = [None] * len(problems)
    queue = iter(range(len(problems)))
    running: list[tuple[int, _Search]] = []
    exhausted = False
    while True:
        batch: list[tuple[int, _Search, int, int]] = []
        used = 0
        for i, s in running:
            m = s.n_blocks()
            if used + m <= pool:
                batch.append((i, s, used, m))
                used += m
        while not exhausted and used + grid + 1 <= pool:
            nxt = next(queue, None)
            if nxt is None:
                exhausted = True
                break
            s = _Search(problems[nxt], strategy, grid, tol)
            running.append((nxt, s))
            m = s.n_blocks()
            batch.append((nxt, s, used, m))
            used += m
        if not batch:
            break
        vals = {name: np.zeros(pool) for name in lp.params}
        for _i, s, off, m in batch:
            for name, arr in s.block_values().items():
                vals[name][off : off + m] = arr
        if not lp.solve(vals):
            raise _SolverFailure(str(lp.problem.status))
        u1, slack = np.asarray(lp.u1.value), lp.slack()
        finished = set()
        for i, s, off, m in batch:
            s.ingest(u1[off : off + m], slack[off : off + m])
            if s.gap() <= s.tol or s.n_solves >= max_passes or not s.next_pass():
                out[i] = s.result()
                finished.add(i)
        running = [(i, s) for i, s in running if i not in finished]
    return out  # type: ignore[return-value]


def plan_many(
    problems: Sequence[ScalarProblem],
    strategy: str,
    *,
    grid: int = _GRID,
    tol: float = 1e-3,
    max_passes: int = 12,
    batch: int = 16,
) -> list[ScalarPlan]:
    """Solve (31) for many instances; up to ``batch`` instances share each LP solve.

    Parameters
    ----------
    problems : sequence of ScalarProblem
    strategy : {"Pessimism", "Optimism"}
    grid : int, default 31
        Candidates ``x1`` per instance and LP solve (>= 3).
    tol : float, default 1e-3
        Target certified optimality gap (absolute, in cost units).
    max_passes : int, default 12
        Maximal LP solves (branch-and-bound passes) per instance.
    batch : int, default 16
        Instance slots of the LP (one compiled LP per slot count, re-solved with new
        parameter values; a slot is refilled as soon as its instance is finished).

    Returns
    -------
    list of ScalarPlan, one per problem (same order).
    """
    _check_strategy(strategy)
    if not isinstance(grid, (int, np.integer)) or grid < 3:
        raise ValueError(f"grid must be an integer >= 3, got {grid!r}")
    if not (isinstance(tol, (int, float)) and math.isfinite(tol) and tol > 0):
        raise ValueError(f"tol must be a positive finite number, got {tol!r}")
    if not isinstance(max_passes, (int, np.integer)) or max_passes < 1:
        raise ValueError(f"max_passes must be a positive integer, got {max_passes!r}")
    if not isinstance(batch, (int, np.integer)) or batch < 1:
        raise ValueError(f"batch must be a positive integer, got {batch!r}")
    try:
        problems = list(problems)
    except TypeError as exc:
        raise TypeError(f"problems must be a sequence of ScalarProblem, got {type(problems).__name__}") from exc
    for i, p in enumerate(problems):
        if not isinstance(p, ScalarProblem):
            raise TypeError(f"problems[{i}] must be a ScalarProblem, got {type(p).__name__}")
    out: list[ScalarPlan | None] = [None] * len(problems)
    with limit_threads(1, user_api="blas"):  # tiny GP solves (t x 31): one BLAS thread
        for bounded in (False, True):
            idx = [i for i, p in enumerate(problems) if math.isfinite(p.u_max) == bounded]
            if not idx:
                continue
            sub = [problems[i] for i in idx]
            slots = min(int(batch), len(sub))
            try:
                res = _run_queue(sub, strategy, int(grid), float(tol), int(max_passes), slots, bounded)
            except _SolverFailure as exc:
                if slots > 1:  # isolate the failing instance(s)
                    res = [plan_many([q], strategy, grid=grid, tol=tol, max_passes=max_passes, batch=1)[0] for q in sub]
                else:
                    res = [
                        ScalarPlan(
                            strategy=strategy,
                            status=ScalarPlanStatus.SOLVER_ERROR,
                            message=f"Clarabel returned {exc}; try a larger grid or report the instance",
                            solver_status=str(exc),
                        )
                    ]
            for i, pl in zip(idx, res, strict=True):
                out[i] = pl
    return out  # type: ignore[return-value]


def plan(
    problem: ScalarProblem, strategy: str, *, grid: int = _GRID, tol: float = 1e-3, max_passes: int = 12
) -> ScalarPlan:
    """Solve problem (31) for one strategy (see the module docstring).

    Parameters
    ----------
    problem : ScalarProblem
    strategy : {"Pessimism", "Optimism"}
        ``beta_lo = beta_hi = beta_max`` or ``beta_lo, beta_hi in [0, beta_max]``.
    grid, tol, max_passes : see :func:`plan_many`.

    Returns
    -------
    ScalarPlan
        Infeasible instances (possible only with ``u_max``) return ``status="infeasible"``.
    """
    if not isinstance(problem, ScalarProblem):
        raise TypeError(f"problem must be a ScalarProblem, got {type(problem).__name__}")
    return plan_many([problem], strategy, grid=grid, tol=tol, max_passes=max_passes, batch=1)[0]


# ============================================================================ closed loop
def realized_u1(problem: ScalarProblem, x1: float, g1: float) -> float:
    """The exact ``u^1[1]`` once ``g(x1) = g1`` is observed (eq. 37): 0 if ``x1 in X_G``,
    else the smallest ``|u|`` with ``x1 + u + g1 in X_G``."""
    x1, g1 = finite_float(x1, "x1"), finite_float(g1, "g1")
    lo, hi = problem.goal
    if lo <= x1 <= hi:
        return 0.0
    return float(_proj0(lo - x1 - g1, hi - x1 - g1))


def realized_cost(
    problem: ScalarProblem, strategy: str | ScalarPlan, g_true: Callable[[float], float], **plan_kwargs: Any
) -> float:
    """The cost actually incurred (protocol of the proof, eqs. 37-39).

    Apply ``u^0[0]`` (then ``x[1] = x0 + u0 + g0`` exactly, eq. 38); if ``x[1] in X_G`` stop;
    otherwise observe ``g(x[1]) = g_true(x[1])`` and choose ``u^1[1]`` exactly (eq. 37).
    Returns ``J = |u^0[0]| + |u^1[1]|`` (eq. 39), ``inf`` if the plan is infeasible or the
    exact ``u^1[1]`` violates ``u_max``.

    Parameters
    ----------
    problem : ScalarProblem
    strategy : str or ScalarPlan
        A strategy name (then :func:`plan` is called with ``plan_kwargs``) or a plan.
    g_true : callable float -> float
        The true disturbance ``g``.
    """
    pl = strategy if isinstance(strategy, ScalarPlan) else plan(problem, strategy, **plan_kwargs)
    if not pl.feasible:
        return math.inf
    x1 = problem.x0 + pl.u0 + cast(float, problem.g0)
    lo, hi = problem.goal
    tol = 1e-7 * (1.0 + abs(lo) + abs(hi))
    if lo - tol <= x1 <= hi + tol:
        return abs(pl.u0)
    g1 = float(np.asarray(g_true(x1), dtype=float).reshape(-1)[0])
    u1 = realized_u1(problem, x1, g1)
    if abs(u1) > problem.u_max:
        return math.inf
    return abs(pl.u0) + abs(u1)


# ============================================================================ random instances
class GPPriorDraw:
    """One sample path of a zero-mean GP prior with the SE kernel, drawn lazily and exactly.

    Every call conditions on all values drawn so far (noise-free, with a 1e-10 relative
    jitter), so the values at any finite set of points are jointly a draw of the prior;
    repeated points return the stored value.

    Parameters
    ----------
    lengthscale, signal_variance : float
        Kernel ``k(a, b) = signal_variance exp(-(a - b)^2 / (2 lengthscale^2))``.
    rng : numpy.random.Generator or int
    """

    def __init__(self, lengthscale: float, signal_variance: float, rng: Any) -> None:
        self.lengthscale = np.array([finite_float(lengthscale, "lengthscale")])
        self.signal_variance = finite_float(signal_variance, "signal_variance")
        if self.lengthscale[0] <= 0 or self.signal_variance <= 0:
            raise ValueError("lengthscale and signal_variance must be positive")
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self.X = np.empty(0)
        self.Y = np.empty(0)

    def _k(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return se_kernel(a[:, None], b[:, None], self.lengthscale, self.signal_variance)

    def __call__(self, x: Any) -> Any:
        xs = np.asarray(x, dtype=float)
        flat = xs.reshape(-1)
        out = np.empty(flat.size)
        new: list[float] = []
        for i, v in enumerate(flat):
            hit = np.flatnonzero(np.abs(self.X - v) <= 1e-12 * (1.0 + abs(v)))
            if hit.size:
                out[i] = self.Y[hit[0]]
            elif not any(abs(v - w) <= 1e-12 * (1.0 + abs(v)) for w in new):
                new.append(float(v))
        if new:
            Q = np.array(new)
            jit = 1e-10 * self.signal_variance
            Kqq = self._k(Q, Q)
            if self.X.size:
                Kxx = self._k(self.X, self.X) + jit * np.eye(self.X.size)
                Kxq = self._k(self.X, Q)
                L = np.linalg.cholesky(Kxx)
                A = np.linalg.solve(L, Kxq)
                mean = A.T @ np.linalg.solve(L, self.Y)
                cov = Kqq - A.T @ A
            else:
                mean, cov = np.zeros(Q.size), Kqq
            cov = 0.5 * (cov + cov.T) + jit * np.eye(Q.size)
            w, V = np.linalg.eigh(cov)
            vals = mean + V @ (np.sqrt(np.clip(w, 0.0, None)) * self.rng.standard_normal(Q.size))
            self.X = np.append(self.X, Q)
            self.Y = np.append(self.Y, vals)
        for i, v in enumerate(flat):
            hit = np.flatnonzero(np.abs(self.X - v) <= 1e-12 * (1.0 + abs(v)))
            out[i] = self.Y[hit[0]]
        return float(out[0]) if xs.ndim == 0 else out.reshape(xs.shape)


class ScalarInstance(NamedTuple):
    """A random instance: the problem and the true ``g`` it was drawn with."""

    problem: ScalarProblem
    g_true: GPPriorDraw


def random_problem(
    rng: Any,
    *,
    lengthscale: float = 1.0,
    signal_variance: float = 1.0,
    noise_variance: float = 1e-4,
    n_obs: int = 3,
    obs_range: tuple[float, float] = (-3.0, 3.0),
    x0: float = 0.0,
    goal_distance: tuple[float, float] = (1.0, 4.0),
    goal_width: tuple[float, float] = (0.5, 2.0),
    beta_max: float = 3.0,
    u_max: float = math.inf,
) -> ScalarInstance:
    """A random instance of Theorem 2: ``g`` drawn from the GP prior, observed exactly at
    ``x0`` and ``n_obs`` uniform points of ``obs_range``.

    The learner's GP has the prior's hyperparameters and ``noise_variance`` (the
    observations are exact, as in the authors' code).  The goal lies on a random side of
    ``x0`` at a distance ``U(goal_distance)`` with width ``U(goal_width)``.

    Returns
    -------
    ScalarInstance ``(problem, g_true)``; ``g_true`` can be queried anywhere.
    """
    gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
    if not isinstance(n_obs, (int, np.integer)) or n_obs < 0:
        raise ValueError(f"n_obs must be a non-negative integer, got {n_obs!r}")
    g = GPPriorDraw(lengthscale, signal_variance, gen)
    pts = np.concatenate([[float(x0)], gen.uniform(obs_range[0], obs_range[1], int(n_obs))])
    vals = g(pts)
    gp = GaussianProcess(lengthscale, signal_variance, noise_variance).fit(pts, vals)
    side = 1.0 if gen.random() < 0.5 else -1.0
    dist = gen.uniform(*goal_distance)
    width = gen.uniform(*goal_width)
    near = x0 + side * dist
    goal = (near, near + width) if side > 0 else (near - width, near)
    problem = ScalarProblem(x0, goal, gp, beta_max, g0=float(vals[0]), u_max=u_max)
    return ScalarInstance(problem, g)
