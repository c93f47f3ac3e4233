"""The reachable-set MPC (24) and its Pessimistic/Optimistic form (27), built once.

:class:`ReachMPC` is the user-facing object: it validates the problem data into an
:class:`~verimpc.mpc.formulation.MPCSpec`, builds the NLP with the formulation chosen in
its :class:`~verimpc.mpc.options.MPCOptions` (multiple shooting by default,
:mod:`verimpc.mpc.formulation`; the earlier single shooting,
:mod:`verimpc.mpc.single_shooting`), and solves it from the current box.  The current
box, the provider's data and a fixed beta are NLP *parameters*: the NLP is built once and
re-solved every step.

Disturbance bounds come from a *provider* (:mod:`verimpc.mpc.providers`):

* *explicit* providers (a known constant box, the true field at the box centre, the
  tabulated :class:`verimpc.gp.ParametricBounds`) are evaluated inside every RK stage
  (eq. 11 as written);
* *implicit* providers (:class:`verimpc.mpc.GPSurrogate`, the default for the GP) make
  the disturbance box ``W[d]`` of every move a decision variable: the move's tube uses
  it as constant bounds (eq. 7) and it is tied to the GP bounds sampled on the hull of
  all boxes of that move (see ``MPCOptions.pinning``).

Box avoidance
-------------
"The box avoids the unsafe box U" is the disjunction ``max_k s_k >= 0`` over the
separating sides ``s_k`` (``U_lo - r_hi`` and ``r_lo - U_hi`` along every coordinate
that U restricts).  It is imposed on the *hull of every two consecutive integration
boxes* (so the tube cannot jump over an obstacle between two points), with the max
replaced by a log-sum-exp of temperature ``smoothing`` shifted by ``smoothing*log(K)``:
a smooth constraint that implies the exact disjunction (conservative by at most
``smoothing*log(K)``), lets the solver switch sides continuously, and needs no re-solves.
``smooth > 0`` builds the planning model with log-sum-exp minima/maxima (conservative,
smooth); an optional ``tail_system`` continues the tube under ``pi_safe``, and
``terminal_penalty`` makes the target constraint elastic.

Solving
-------
:meth:`ReachMPC.solve` is candidate generation (:meth:`ReachMPC.candidates`: the warm
start — by default the previous solution shifted by one move, primal and dual — then the
cold-start guesses), one attempt per candidate (:meth:`ReachMPC.attempt`) until one
converges with a feasible point, and result assembly (:class:`MPCResult`).  ``success``
means converged (:data:`CONVERGED_STATUSES`) with finite inputs and a feasible point.
A plan is *used* only after :func:`verimpc.mpc.verify_plan` certifies it (the closed
loops do that), so no solver status is ever trusted.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..boxes import Box
from ..reach import Tube
from ..results import ResultStatus
from ..system import MixedMonotoneSystem
from . import formulation as _formulation
from .authors import make_nlp_solver
from .formulation import MPCSpec, MultipleShootingNLP, NumericFunction
from .options import MPCOptions
from .single_shooting import SingleShootingNLP
from .solvers import CONVERGED_STATUSES, NLPSolver, SolverOutput

__all__ = [
    "ReachMPC",
    "MPCResult",
    "MPCStatus",
    "CONVERGED_STATUSES",
    "Candidate",
    "step_budget_seconds",
    "step_iteration_budget",
]

log = logging.getLogger("verimpc.mpc")

#: Largest constraint violation of a point that counts as feasible.
FEASIBILITY_TOL = 1e-6


class MPCStatus(ResultStatus):
    """Outcome of :meth:`ReachMPC.solve` (:attr:`MPCResult.status`); the solver's own
    string is :attr:`MPCResult.solver_status`."""

    #: the solver converged (:data:`CONVERGED_STATUSES`) to a feasible point
    CONVERGED = "converged"
    #: the solver stopped without converging (iteration limit, restoration failure, ...)
    NOT_CONVERGED = "not-converged"
    #: the solver reported convergence but the re-integrated point violates the constraints
    INFEASIBLE_POINT = "infeasible-point"
    #: the solver returned NaN or inf
    NON_FINITE = "non-finite"
    #: the solve's deadline passed before the solver converged (the best plan found by
    #: then is returned; :meth:`ReachMPC.solve`'s ``deadline``)
    DEADLINE = "deadline"
    #: the solver raised (an evaluation error inside its callbacks)
    SOLVER_ERROR = "solver-error"


_REMEDY = {
    MPCStatus.NOT_CONVERGED: "raise max_iter, give a warm start or more attempts",
    MPCStatus.INFEASIBLE_POINT: "the constraints may be infeasible from this box; loosen the target or the margin",
    MPCStatus.NON_FINITE: "check the disturbance provider and the input box for unbounded values",
    MPCStatus.SOLVER_ERROR: "see the log for the solver's exception",
    MPCStatus.DEADLINE: "allow more time per solve (the step budget) or warm start closer to a plan",
}


@dataclass(kw_only=True)
class MPCResult:
    """The outcome of one MPC solve.

    Attributes
    ----------
    success : bool
        The solver converged (``solver_status`` in :data:`CONVERGED_STATUSES`) to a
        feasible point with finite inputs.
    status : MPCStatus
        ``"converged"``, ``"not-converged"``, ``"infeasible-point"``, ``"non-finite"`` or
        ``"solver-error"``.
    solver_status : str
        The solver's own return status (Ipopt's ``"Solve_Succeeded"``, ...; ``"Exception"``
        when it raised).
    message : str
        The solver status, iterations and violation, and what to try on failure.
    inputs : ndarray, shape (D, m)
    tube : Tube or None
        The NLP's own tube at the returned inputs (not a certificate).
    cost : float
    wall_time : float
        Wall time of the solve (all attempts).
    iterations : int
    beta_lo, beta_hi : float
        The confidence multipliers used (decision variables in (27)).
    constraint_violation : float
        Largest violation of the NLP constraints at the returned inputs (tube
        re-integrated from them).
    attempts : int
        Number of starting points tried.
    objective : str
        The cost object's ``name``.
    aux : ndarray
        Auxiliary cost variables and terminal slacks.
    terminal_violation : float
        Total slack of an elastic target constraint (0 when the NLP's final box is in
        the target; always 0 without ``terminal_penalty``).
    timings : dict
        Solver statistics summed over the attempts (``t_wall_nlp_*`` function evaluation
        times, ``t_wall_callback_fun`` the iteration monitor, ``t_accept`` the part of it
        spent in in-solve ``accept`` questions, ``n_judged`` iterates the monitor judged,
        ``solver`` total time in the solver calls, ``t_accept_search`` the ``accept``
        questions between the attempts, ``setup`` the rest: starting points, judging the
        returned point, the tube).
    """

    success: bool
    status: MPCStatus
    message: str
    inputs: np.ndarray
    tube: Tube | None
    cost: float
    wall_time: float
    iterations: int
    solver_status: str = ""
    beta_lo: float = float("nan")
    beta_hi: float = float("nan")
    constraint_violation: float = float("inf")
    attempts: int = 0
    objective: str = ""
    aux: np.ndarray = field(default_factory=lambda: np.zeros(0))
    terminal_violation: float = 0.0
    timings: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.status = MPCStatus(self.status)

    @property
    def feasible(self) -> bool:
        """Finite inputs that satisfy the NLP's constraints (max violation <= 1e-6),
        whether or not the solver converged; still to be certified."""
        return bool(np.all(np.isfinite(self.inputs)) and self.constraint_violation <= FEASIBILITY_TOL)


@dataclass
class Candidate:
    """A starting point of one attempt: the decision vector and, for a warm start, the
    multipliers."""

    x0: np.ndarray
    label: str
    lam_x0: np.ndarray | None = None
    lam_g0: np.ndarray | None = None


@dataclass
class _Attempt:
    ok: bool
    viol: float
    status: str
    x: np.ndarray
    cost: float
    output: SolverOutput | None

    def key(self) -> tuple:
        return (self.ok, -self.viol)


class ReachMPC:
    """The MPC (24) — or (27) when ``beta`` is an interval — built once.

    Parameters
    ----------
    system : MixedMonotoneSystem
    disturbance : provider
        ``p``, ``n_params``, ``values()``, ``bounds(lower, upper, params, beta_lo, beta_hi)``
        (e.g. ``DisturbanceModel.parametric(...)`` or :class:`ConstantDisturbance`), or an
        implicit provider (:class:`GPSurrogate`).
    D : int
        Number of moves.
    h : float
        Control period.
    substeps : int
        Integration points per move.
    input_box : Box
        ``U`` (simple bounds on every move).
    target_set : Box or None
        ``X_obj``: the final box must lie inside (finite faces only), inset by
        ``options.terminal_margin``.
    unsafe_sets : sequence of Box
        Boxes every tube segment must avoid by ``options.avoid_margin``.
    cost : cost object
        See :mod:`verimpc.mpc.costs` (``build(ctx)``, ``initial_aux(inputs)``).
    beta : float or (beta_min, beta_max)
        A number: fixed confidence multiplier (a parameter of the NLP; override per
        solve).  A pair: ``beta_lo``, ``beta_hi`` are decision variables in
        ``[beta_min, beta_max]`` (eq. 27); ``beta_min == beta_max`` is Pessimism.
    min_probability : float, optional
        ``1 - eta_o``: adds ``coverage_probability(beta_lo, beta_hi) >= 1 - eta_o``.
    terminal : {"final", "any"}
        ``"final"``: the box at the last control instant is in the target (eq. 24/27).
        ``"any"``: some control-instant box is (the authors' relaxed ``hit_goal``
        after step 1 of the multirotor); encoded with a smooth conservative max.
    tail_system : MixedMonotoneSystem, optional
        A closed-loop system without input (``x' = f(x, pi_safe(x), w)``, see
        :func:`verimpc.algorithms.closed_loop_system`) that continues the tube for
        ``tail_moves`` control periods after the plan; the tail must avoid the unsafe
        sets too.
    tail_moves : int
        Length of that tail in control periods (0: none).
    initial_guesses : sequence of arrays (D, m), optional
        Cold-start guesses tried after the warm start fails (default: the centre of
        the input box).
    name : str
    options : MPCOptions or dict, optional
        How the NLP is formulated and solved (default ``MPCOptions()``).
    **option_overrides
        Fields of :class:`MPCOptions` set on top of ``options`` (e.g. ``smooth=0.01``,
        ``max_iter=150``, ``terminal_penalty=1e3``).
    """

    def __init__(
        self,
        system: MixedMonotoneSystem,
        disturbance: Any,
        *,
        D: int,
        h: float,
        substeps: int,
        input_box: Box,
        target_set: Box | None,
        unsafe_sets: Sequence[Box] = (),
        cost: Any,
        beta: float | tuple[float, float] = 3.0,
        min_probability: float | None = None,
        terminal: str = "final",
        tail_system: MixedMonotoneSystem | None = None,
        tail_moves: int = 0,
        initial_guesses: Sequence[Any] | None = None,
        name: str = "reach_mpc",
        options: MPCOptions | Mapping[str, Any] | None = None,
        **option_overrides: Any,
    ) -> None:
        start = time.perf_counter()
        self.options = MPCOptions.from_any(options, **option_overrides)
        self.spec = _spec(
            system, disturbance, D, h, substeps, input_box, target_set, unsafe_sets, cost, beta,
            min_probability, terminal, tail_system, tail_moves, name,
        )  # fmt: skip
        spec = self.spec
        if self.options.formulation == "multiple-shooting":
            self.formulation: Any = MultipleShootingNLP(spec, self.options)
        else:
            self.formulation = SingleShootingNLP(spec, self.options)
        form = self.formulation
        self.solver = make_nlp_solver(form.functions(), form.n_x, int(form.lbg.size), self.options, name)
        self._solvers: dict[str, NLPSolver] = {self.options.hessian: self.solver}
        self.constraint_labels = list(form.labels)
        self._guesses = [np.asarray(gu, dtype=float).reshape(spec.D, spec.system.m) for gu in (initial_guesses or [])]
        if not self._guesses:
            self._guesses = [np.tile(input_box.center, (spec.D, 1))]
        self._last: tuple[np.ndarray, np.ndarray | None, np.ndarray | None] | None = None
        self._cost_numeric: dict[int, NumericFunction] = {}  # the cost function's buffered calls
        self._limits: tuple[bytes, np.ndarray, np.ndarray] | None = None  # see _judge_limits
        #: default ``deadline`` of :meth:`solve` (a ``time.perf_counter()`` value or None); a
        #: closed loop with a step budget sets it for the solves of one control period
        self.deadline: float | None = None
        #: what :attr:`deadline` is read on: ``time.perf_counter`` (seconds), or a closed
        #: loop's :class:`~verimpc.mpc.solvers.IterationClock` (Ipopt iterations; its
        #: ``step_iterations``)
        self.clock: Callable[[], float] = time.perf_counter
        self.build_time = time.perf_counter() - start
        log.info(
            "%s: %s NLP with %d variables and %d constraints built in %.2f s",
            name,
            self.options.formulation,
            form.n_x,
            form.lbg.size,
            self.build_time,
        )

    # ------------------------------------------------------------------ problem data
    system = property(lambda self: self.spec.system)
    disturbance = property(lambda self: self.spec.disturbance)
    D = property(lambda self: self.spec.D)
    h = property(lambda self: self.spec.h)
    substeps = property(lambda self: self.spec.substeps)
    input_box = property(lambda self: self.spec.input_box)
    target_set = property(lambda self: self.spec.target_set)
    unsafe_sets = property(lambda self: list(self.spec.unsafe_sets))
    cost = property(lambda self: self.spec.cost)
    name = property(lambda self: self.spec.name)
    terminal = property(lambda self: self.spec.terminal)
    tail_moves = property(lambda self: self.spec.tail_moves)
    beta_fixed = property(lambda self: self.spec.beta_fixed)
    beta_range = property(lambda self: self.spec.beta_range)
    min_probability = property(lambda self: self.spec.min_probability)
    implicit = property(lambda self: self.spec.implicit)

    @property
    def n_variables(self) -> int:
        return int(self.formulation.n_x)

    @property
    def n_constraints(self) -> int:
        return int(self.formulation.lbg.size)

    def reset(self) -> None:
        """Forget the warm start."""
        self._last = None

    @property
    def has_warm_start(self) -> bool:
        """Whether a previous solution (or a solve cut by its deadline) is stored to start
        the next solve from (shifted by one move)."""
        return self._last is not None

    def shifted_inputs(self) -> np.ndarray | None:
        """The previous converged inputs shifted by one move (last move repeated)."""
        if self._last is None:
            return None
        u = self.formulation.split(self._last[0])[0]
        return np.vstack([u[1:], u[-1:]])

    def parameters(self, box0: Box, params: Any = None, beta: float | None = None) -> np.ndarray:
        """The NLP parameter vector for the initial box ``box0``."""
        spec = self.spec
        if not isinstance(box0, Box) or box0.n != spec.system.n:
            raise ValueError(f"box0 must be a Box of dimension {spec.system.n}")
        gp = np.asarray(spec.disturbance.values() if params is None else params, dtype=float).reshape(-1)
        if gp.size != spec.n_params:
            raise ValueError(f"params must have {spec.n_params} entries, got {gp.size}")
        parts = [box0.lower, box0.upper, gp]
        if spec.beta_fixed is not None:
            parts.append(np.array([spec.beta_fixed if beta is None else float(beta)]))
        return np.concatenate(parts)

    def _betas(self, beta: Any, b_range: tuple[float, float]) -> np.ndarray:
        if self.spec.beta_fixed is not None:
            return np.zeros(0)
        return np.clip(np.asarray(beta if beta is not None else (b_range[1],) * 2, dtype=float), *b_range)

    def tube(self, box0: Box, inputs: Any, params: Any = None, beta: Any = None) -> Tube:
        """The NLP's own tube (same RK4 and bounds; consistent per-move disturbance boxes)
        for given inputs and, for (27), ``beta = (beta_lo, beta_hi)``."""
        pvec = self.parameters(box0, params, None if self.spec.beta_fixed is None else beta)
        xs = self.formulation.initial_point(inputs, pvec, self._betas(beta, self.spec.beta_range))
        u = self.formulation.split(xs)[0]
        return self.formulation.tube(xs, pvec, u)

    # ------------------------------------------------------------------ solve
    def _bounds(
        self, beta_bounds: tuple[float, float] | None, min_probability: float | None
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, tuple[float, float]]:
        form = self.formulation
        lbx, ubx, lbg = form.lbx, form.ubx, form.lbg
        b_range = self.spec.beta_range
        if beta_bounds is not None:
            if self.spec.beta_fixed is not None:
                raise ValueError("beta_bounds needs an NLP built with beta = (beta_min, beta_max)")
            b_range = (float(beta_bounds[0]), float(beta_bounds[1]))
            if not 0 <= b_range[0] <= b_range[1]:
                raise ValueError(f"beta_bounds must satisfy 0 <= lo <= hi, got {beta_bounds!r}")
            lbx, ubx = lbx.copy(), ubx.copy()
            lbx[form.layout["beta"]] = b_range[0]
            ubx[form.layout["beta"]] = b_range[1]
        if min_probability is not None:
            if "chance" not in self.constraint_labels:
                raise ValueError("min_probability needs an NLP built with a min_probability")
            if not 0.0 <= min_probability < 1.0:
                raise ValueError(f"min_probability must lie in [0, 1), got {min_probability!r}")
            lbg = lbg.copy()
            lbg[self.constraint_labels.index("chance")] = float(min_probability)
        return lbx, ubx, lbg, b_range

    def candidates(
        self,
        pvec: np.ndarray,
        b_range: tuple[float, float],
        warm_start: Any = None,
        extra_guesses: Sequence[Any] = (),
        max_attempts: int | None = None,
        beta_start: Any = None,
    ) -> Iterator[Candidate]:
        """Starting points in the order tried, built lazily (only the ones used cost
        anything): the warm start (``warm_start`` inputs, or the previous solution shifted
        by one move with its multipliers), the cold-start guesses, then ``extra_guesses``
        (with ``beta_start`` as the guesses' ``(beta_lo, beta_hi)``, default ``beta_max``)."""
        form, opts = self.formulation, self.options
        betas = self._betas(beta_start, b_range)
        limit = None if max_attempts is None else max(1, int(max_attempts))
        count = 0

        def starts() -> Iterator[Candidate]:
            if warm_start is not None:
                yield Candidate(form.initial_point(np.asarray(warm_start, dtype=float), pvec, betas), "warm_start")
            elif self._last is not None and opts.warm_start != "none":
                xs, lam_x, lam_g = self._last
                x0, lx, lg = form.shift(xs, pvec, lam_x, lam_g)
                if form.n_beta:
                    x0[form.layout["beta"]] = np.clip(x0[form.layout["beta"]], *b_range)
                dual = opts.warm_start == "primal-dual"
                yield Candidate(x0, "shifted", lx if dual else None, lg if dual else None)
            for k, g in enumerate(self._guesses):
                yield Candidate(form.initial_point(g, pvec, betas), f"guess[{k}]")
            for k, g in enumerate(extra_guesses):
                yield Candidate(form.initial_point(np.asarray(g, dtype=float), pvec, betas), f"extra[{k}]")

        for cand in starts():
            if limit is not None and count >= limit:
                return
            count += 1
            yield cand

    def solver_for(self, hessian: str | None = None) -> NLPSolver:
        """The solver with Hessian ``hessian`` ("exact" or "limited-memory"; None: the
        options' own), built on first use from the same NLP functions."""
        key = self.options.hessian if hessian is None else hessian
        if key not in self._solvers:
            form = self.formulation
            opts = self.options.replace(hessian=key)
            label = f"{self.name}_{key.replace('-', '_')}"
            self._solvers[key] = make_nlp_solver(form.functions(), form.n_x, int(form.lbg.size), opts, label)
        return self._solvers[key]

    def attempt(
        self,
        cand: Candidate,
        pvec: np.ndarray,
        lbx,
        ubx,
        lbg,
        hessian: str | None = None,
        accept: Callable[..., bool] | None = None,
        accept_betas: bool = False,
        deadline: float | None = None,
    ) -> _Attempt:
        """One solver run from ``cand``; the point is judged with its tube re-integrated.
        ``accept(inputs)`` (``accept(inputs, (beta_lo, beta_hi))`` with ``accept_betas``) is
        also asked inside the run (``MPCOptions.accept_every``)."""
        form = self.formulation

        def check(x: np.ndarray) -> tuple[float, float, np.ndarray]:
            return self._judge(x, pvec, lbx, ubx, lbg)

        in_solve = None
        if accept is not None:
            slack_max = self.options.accept_slack
            ts = form.layout["tslack"] if form.n_tslack else None

            def in_solve(point: np.ndarray) -> bool:
                # an elastic target: only plans whose slacks are small are worth a question
                if ts is not None and float(np.sum(point[ts])) > slack_max:
                    return False
                return self._ask(accept, point, pvec, accept_betas)

        try:
            solver = self.solver_for(hessian)
            out = solver.solve(
                cand.x0,
                pvec,
                lbx,
                ubx,
                lbg,
                form.ubg,
                cand.lam_x0,
                cand.lam_g0,
                check,
                accept=in_solve,
                deadline=deadline,
                clock=self.clock,
            )
        except RuntimeError as exc:  # evaluation errors inside the solver's callbacks
            log.warning("%s: solver raised %s", self.name, exc)
            return _Attempt(False, float("inf"), "Exception", cand.x0, float("nan"), None)
        xs = out.x
        if not np.all(np.isfinite(xs)):
            return _Attempt(False, float("inf"), out.status, xs, float("nan"), out)
        viol, _f, point = self._judge(xs, pvec, lbx, ubx, lbg)
        cost = self._cost_of(point, pvec)
        ok = out.status in CONVERGED_STATUSES and viol <= FEASIBILITY_TOL
        return _Attempt(ok, viol, out.status, point, cost, out)

    def _cost_of(self, xs: np.ndarray, pvec: np.ndarray) -> float:
        """The cost object's value at a decision vector (``formulation.cost_fn``)."""
        return float(NumericFunction.cached(self._cost_numeric, self.formulation.cost_fn)(xs, pvec)[0][0, 0])

    def _judge_limits(self, lbg: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The constraint limits a plan is judged against with this solve's ``lbg``: the
        one-sided rows of the formulation (an equality-pinned W_d may be wider than the
        tightest box: conservative) on top of ``lbg`` and ``ubg``; the same for every
        iterate of a solve, so kept for the last ``lbg`` (compared by its bytes)."""
        form = self.formulation
        key = np.asarray(lbg, dtype=float).tobytes()
        hit = self._limits
        if hit is None or hit[0] != key or not _formulation.FAST_SETUP:
            lo = np.where(np.isneginf(getattr(form, "judge_lbg", lbg)), -np.inf, lbg)
            hi = np.where(np.isposinf(getattr(form, "judge_ubg", form.ubg)), np.inf, form.ubg)
            hit = self._limits = (key, lo, hi)
        return hit[1], hit[2]

    def _judge(self, xs: np.ndarray, pvec: np.ndarray, lbx, ubx, lbg) -> tuple[float, float, np.ndarray]:
        """``(violation, objective, point)`` of a solver point with its tube re-integrated
        from its inputs (:meth:`consistent`): what its plan is worth."""
        form = self.formulation
        if not np.all(np.isfinite(xs)):
            return float("inf"), float("inf"), xs
        point, f, gv = form.judged(xs, pvec)
        parts = [[0.0], lbx - point, point - ubx]
        if gv.size:
            lo, hi = self._judge_limits(lbg)
            parts += [lo - gv, gv - hi]
        viol = float(np.max(np.concatenate(parts)))
        if not np.isfinite(viol) or not np.isfinite(f):
            return float("inf"), float("inf"), point
        return viol, f, point

    def solve(
        self,
        box0: Box,
        params: Any = None,
        beta: float | None = None,
        warm_start: Any = None,
        max_attempts: int | None = None,
        extra_guesses: Sequence[Any] = (),
        beta_bounds: tuple[float, float] | None = None,
        min_probability: float | None = None,
        hessian: str | None = None,
        accept: Callable[..., bool] | None = None,
        beta_start: Any = None,
        accept_betas: bool = False,
        deadline: float | None = None,
    ) -> MPCResult:
        """Solve the MPC from the initial box ``box0``.

        Parameters
        ----------
        box0 : Box
            Current box ``[x[0], xh[0]]``.
        params : array_like, optional
            Provider parameters (default: ``disturbance.values()`` now).
        beta : float, optional
            Override of a fixed confidence multiplier.
        warm_start : array (D, m), optional
            Input guess tried first (default: the previous solution shifted).
        max_attempts : int, optional
            Cap on the number of starting points tried.
        extra_guesses : sequence of arrays (D, m)
            Further guesses tried last (e.g. random restarts).
        beta_bounds : (float, float), optional
            Override of ``[beta_min, beta_max]`` for this solve (eq. 27 with beta as
            decision variables; ``(b, b)`` gives Pessimism with the same NLP).
        min_probability : float, optional
            Override of ``1 - eta_o`` for this solve (needs an NLP built with a
            ``min_probability``).
        hessian : {"exact", "limited-memory"}, optional
            Override of ``options.hessian`` for this solve (a second solver on the same NLP
            functions, built on first use).
        accept : callable ``inputs (D, m) -> bool``, optional
            A test of an attempt's plan (e.g. "its certificate passes"): an attempt whose
            plan passes ends the search even when the solver did not converge, and is the
            one returned (``success`` still says whether the solver converged).  Without
            it, the search ends at the first converged, feasible attempt.  With Ipopt's
            monitor it is also asked during an attempt, every ``options.accept_every``
            iterations (solver status ``"Accepted_Plan"`` when a plan passed there).
        beta_start : (float, float), optional
            ``(beta_lo, beta_hi)`` of the starting points built from input guesses (clipped
            to the beta bounds; default ``beta_max``); eq. (27) only.
        accept_betas : bool
            Call ``accept(inputs, (beta_lo, beta_hi))`` with the plan's confidence
            multipliers too (the Monte Carlo certificate checks them, eq. 27).
        deadline : float, optional
            A ``time.perf_counter()`` value (default: the attribute :attr:`deadline`, None
            for none): Ipopt stops at its first iteration after it (the iteration monitor,
            which must be on) with the best plan of the attempt so far (solver status
            ``"Deadline_Reached"``, :attr:`MPCStatus.DEADLINE`), and no further start is
            tried after it; the first start is always tried, so a solve whose deadline has
            passed returns (about) its starting point, e.g. the shifted previous plan.  The
            real-time mode of the closed loops (``step_budget``); whatever is returned is
            still certified before it is applied.  It is read on :attr:`clock` (a
            closed loop's ``step_iterations`` counts Ipopt iterations instead of seconds).

        Returns
        -------
        MPCResult
        """
        start = time.perf_counter()
        deadline = self.deadline if deadline is None else float(deadline)
        if deadline is not None and not _timed(self.options):
            raise ValueError("deadline needs Ipopt with the iteration monitor (options solver='ipopt', monitor=True)")
        pvec = self.parameters(box0, params, beta)
        lbx, ubx, lbg, b_range = self._bounds(beta_bounds, min_probability)
        best: _Attempt | None = None
        attempts: list[_Attempt] = []
        asking = 0.0  # time in ``accept`` between the attempts (outside the solver)
        for cand in self.candidates(pvec, b_range, warm_start, extra_guesses, max_attempts, beta_start):
            if attempts and deadline is not None and self.clock() >= deadline:
                break  # out of time: no further start
            att = self.attempt(cand, pvec, lbx, ubx, lbg, hessian, accept, accept_betas, deadline)
            attempts.append(att)
            if best is None or att.key() > best.key():
                best = att
            if att.ok:
                break
            if accept is not None and att.output is not None and np.all(np.isfinite(att.x)):
                # (a plan accepted inside the solve has the same inputs and betas: not asked again)
                if att.status == "Accepted_Plan":
                    best = att
                    break
                t_ask = time.perf_counter()
                passed = self._ask(accept, att.x, pvec, accept_betas)
                asking += time.perf_counter() - t_ask
                if passed:
                    best = att
                    break
        assert best is not None  # candidates() yields at least one start
        return self._result(best, attempts, pvec, start, asking)

    def _ask(self, accept: Callable[..., bool], xs: np.ndarray, pvec: np.ndarray, with_betas: bool) -> bool:
        """``accept`` on the plan of a decision vector (with its betas: ``with_betas``)."""
        if not with_betas:
            return bool(accept(self._inputs(xs)))
        if self.spec.beta_fixed is None:
            b = self.formulation.split(xs)[2]
            betas = (float(b[0]), float(b[1]))
        else:
            betas = (float(pvec[-1]), float(pvec[-1]))
        return bool(accept(self._inputs(xs), betas))

    def _inputs(self, xs: np.ndarray) -> np.ndarray:
        """The plan ``(D, m)`` of a decision vector (clipped to the input box)."""
        u = self.formulation.split(xs)[0]
        return np.clip(u, self.spec.input_box.lower, self.spec.input_box.upper)

    def _result(
        self, best: _Attempt, attempts: list[_Attempt], pvec: np.ndarray, start: float, asking: float = 0.0
    ) -> MPCResult:
        form, spec = self.formulation, self.spec
        xs = best.x
        _u, _w, b, aux, ts = form.split(xs)
        inputs = self._inputs(xs)
        if spec.beta_fixed is None:
            b_lo, b_hi = float(b[0]), float(b[1])
        else:
            b_lo = b_hi = float(pvec[-1])
        finite = bool(np.all(np.isfinite(xs)))
        if best.output is not None and (best.ok or (best.status == "Deadline_Reached" and finite)):
            # the next warm start; a solve cut by its deadline is continued from where it
            # stopped (real-time iterations: the optimisation carries over the control periods)
            self._last = (xs.copy(), best.output.lam_x.copy(), best.output.lam_g.copy())
        tube = form.tube(xs, pvec, inputs) if finite else None
        iterations = sum(a.output.iterations for a in attempts if a.output is not None)
        timings: dict = {"solver": 0.0}
        for a in attempts:
            if a.output is None:
                continue
            timings["solver"] += a.output.solve_time
            for k, v in a.output.stats.items():
                if isinstance(v, float) and k.startswith(("t_wall_", "t_accept", "n_judged")):
                    timings[k] = timings.get(k, 0.0) + v
        elapsed = time.perf_counter() - start
        # the accept questions between the attempts; starting points, judging the returned
        # points, the tube: everything else outside the solver
        timings["t_accept_search"] = asking
        timings["setup"] = elapsed - timings["solver"] - asking
        if best.ok:
            status = MPCStatus.CONVERGED
        elif best.output is None:
            status = MPCStatus.SOLVER_ERROR
        elif not finite:
            status = MPCStatus.NON_FINITE
        elif best.status == "Deadline_Reached":
            status = MPCStatus.DEADLINE
        elif best.status in CONVERGED_STATUSES:
            status = MPCStatus.INFEASIBLE_POINT
        else:
            status = MPCStatus.NOT_CONVERGED
        message = f"{spec.name}: {best.status} after {iterations} iterations, max violation {best.viol:.3g}"
        if status in _REMEDY:
            message += f"; {_REMEDY[status]}"
        all_aux = np.concatenate([aux, ts])
        return MPCResult(
            success=bool(best.ok),
            status=status,
            solver_status=best.status,
            message=message,
            inputs=inputs,
            tube=tube,
            cost=best.cost,
            wall_time=elapsed,
            iterations=iterations,
            beta_lo=b_lo,
            beta_hi=b_hi,
            constraint_violation=best.viol,
            attempts=len(attempts),
            objective=spec.cost.name,
            aux=all_aux,
            terminal_violation=float(np.sum(ts)) if ts.size else 0.0,
            timings=timings,
        )


def _timed(options: MPCOptions) -> bool:
    """Whether solves with ``options`` can be given a deadline (Ipopt with the iteration
    monitor, which stops it)."""
    return options.solver == "ipopt" and options.monitor


def step_iteration_budget(step_iterations: Any, step_budget: Any, options: MPCOptions) -> int | None:
    """A closed loop's ``step_iterations`` validated: None, or a positive number of Ipopt
    iterations per control period for MPCs with ``options`` (which must allow deadlines),
    not together with a ``step_budget`` in seconds; ``ValueError`` otherwise."""
    if step_iterations is None:
        return None
    if isinstance(step_iterations, bool) or not isinstance(step_iterations, (int, np.integer)) or step_iterations < 1:
        raise ValueError(f"step_iterations must be a positive integer or None, got {step_iterations!r}")
    if step_budget is not None:
        raise ValueError("give step_budget (seconds) or step_iterations (iterations), not both")
    if not _timed(options):
        raise ValueError("step_iterations needs Ipopt with the iteration monitor (solver='ipopt', monitor=True)")
    return int(step_iterations)


def step_budget_seconds(step_budget: Any, options: MPCOptions) -> float | None:
    """A closed loop's ``step_budget`` validated: None, or a positive finite number of
    seconds for MPCs with ``options`` (which must allow deadlines); ``ValueError`` otherwise."""
    if step_budget is None:
        return None
    if not (isinstance(step_budget, (int, float)) and np.isfinite(step_budget) and step_budget > 0):
        raise ValueError(f"step_budget must be a positive number of seconds or None, got {step_budget!r}")
    if not _timed(options):
        raise ValueError("step_budget needs Ipopt with the iteration monitor (solver='ipopt', monitor=True)")
    return float(step_budget)


def _spec(
    system, disturbance, D, h, substeps, input_box, target_set, unsafe_sets, cost, beta, min_probability, terminal,
    tail_system, tail_moves, name,
) -> MPCSpec:  # fmt: skip
    """Validate the problem data of :class:`ReachMPC` (clear errors naming the argument)."""
    if not isinstance(system, MixedMonotoneSystem):
        raise TypeError("system must be a MixedMonotoneSystem")
    if not isinstance(D, (int, np.integer)) or isinstance(D, bool) or D < 1:
        raise ValueError(f"D must be a positive integer, got {D!r}")
    if not isinstance(substeps, (int, np.integer)) or isinstance(substeps, bool) or substeps < 1:
        raise ValueError(f"substeps must be a positive integer, got {substeps!r}")
    if not (np.isfinite(h) and h > 0):
        raise ValueError(f"h must be positive, got {h!r}")
    if not isinstance(input_box, Box) or input_box.n != system.m:
        raise ValueError(f"input_box must be a Box of dimension m = {system.m}")
    if target_set is not None and (not isinstance(target_set, Box) or target_set.n != system.n):
        raise ValueError(f"target_set must be None or a Box of dimension n = {system.n}")
    for j, box in enumerate(unsafe_sets):
        if not isinstance(box, Box) or box.n != system.n:
            raise ValueError(f"unsafe_sets[{j}] must be a Box of dimension n = {system.n}")
    if terminal not in ("final", "any"):
        raise ValueError(f"terminal must be 'final' or 'any', got {terminal!r}")
    if getattr(disturbance, "p", None) != system.p:
        raise ValueError(f"the disturbance provider must have p = {system.p} components")
    if not isinstance(tail_moves, (int, np.integer)) or tail_moves < 0:
        raise ValueError(f"tail_moves must be a non-negative integer, got {tail_moves!r}")
    if tail_moves and (
        not isinstance(tail_system, MixedMonotoneSystem)
        or tail_system.n != system.n
        or tail_system.m != 0
        or tail_system.p != system.p
    ):
        raise ValueError("tail_system must be a MixedMonotoneSystem with the same n, p and m = 0")
    if np.ndim(beta) == 0:
        beta_fixed: float | None = float(beta)
        beta_range = (float(beta), float(beta))
    else:
        lo, hi = (float(b) for b in beta)
        if not (0 <= lo <= hi):
            raise ValueError(f"beta range must satisfy 0 <= beta_min <= beta_max, got {beta!r}")
        beta_fixed, beta_range = None, (lo, hi)
    if min_probability is not None and not (0.0 <= min_probability < 1.0):
        raise ValueError(f"min_probability (1 - eta_o) must lie in [0, 1), got {min_probability!r}")
    return MPCSpec(
        system=system,
        disturbance=disturbance,
        D=int(D),
        h=float(h),
        substeps=int(substeps),
        input_box=input_box,
        target_set=target_set,
        unsafe_sets=tuple(unsafe_sets),
        cost=cost,
        beta_fixed=beta_fixed,
        beta_range=beta_range,
        min_probability=min_probability,
        terminal=terminal,
        tail_system=tail_system if tail_moves else None,
        tail_moves=int(tail_moves),
        name=str(name),
    )
