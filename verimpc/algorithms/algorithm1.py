"""Algorithm 1 of the paper: safe exploration until the goal is reachable.

Reading of the paper adopted here (and where the authors' code differs):

* line 4-7: the goal MPC (24, obj = goal) is solved first; when its plan is
  *certified* (:func:`verimpc.mpc.verify_plan`) it is executed move by move (one
  observation per move is still collected, as in the authors' code) and the run stops
  at the first control instant at which the true state is in the goal.  If the
  certified plan ends without reaching the goal (the GP bounds were wrong), the loop
  continues — the paper's ``break`` would leave the system there.
* line 8-12: otherwise the explore MPC (obj = safe, terminal set X_safe as in the
  paper; the authors' code also accepted X_goal) is solved; a certified plan replaces
  the stored one, else the stored plan is shifted and ``pi_safe`` appended.
* line 13: a stored move is applied as a zero-order hold; a ``pi_safe`` slot applies
  the feedback ``u(t) = pi_safe(x(t))`` continuously (the paper; the authors held
  ``pi_safe(x_k)`` constant).
* a plan is accepted only when its independent re-check passes, whatever Ipopt's
  status (the authors accepted iteration-limit exits unverified).
* the MPC's box is ``x_k ± box_radius`` around the measured state (the authors'
  ±0.1 in v and psi for the boat).

Structure: :class:`Algorithm1Controller` holds the NLPs (built once per problem family)
and the state of a run; ``start(problem)`` begins a run, ``make_step(x)`` decides one
control period from the measured state (lines 4-13: ``_try_goal``, ``_try_explore``,
``_fallback``) and returns a :class:`StepRecord` whose ``control`` the plant receives,
and ``observe(x_next)`` adds the observation (line 14).  :func:`run_algorithm1` is the
validation plus the loop of :func:`verimpc.algorithms.loop.run_closed_loop`, shared with
the strategies of Algorithms 2-3.
"""

from __future__ import annotations

import functools
import logging
import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any, ParamSpec, TypeVar

import numpy as np

from .._threads import single_threaded_blas
from ..boxes import Box
from ..gp import sound_bounds as gp_sound_bounds
from ..mpc import (
    AuthorsExplorationCost,
    CertificateStatus,
    ExplorationCost,
    GoalDistanceCost,
    GPSurrogate,
    MeanDisturbance,
    MPCOptions,
    MPCResult,
    PlanCertificate,
    ReachMPC,
    verify_plan,
)
from ..mpc.costs import MPCCost
from ..mpc.providers import ExplicitProvider, ImplicitProvider
from ..mpc.reach_mpc import step_budget_seconds, step_iteration_budget
from ..mpc.solvers import IterationClock
from ..problem import SafeExplorationProblem, certificate_beta
from ..reach import Tube
from ..results import ResultStatus
from .invariance import forever_fallback
from .loop import run_closed_loop
from .safety import safety_tail, verify_safety_controller

__all__ = [
    "run_algorithm1",
    "Algorithm1Result",
    "Algorithm1Status",
    "StepRecord",
    "Algorithm1Controller",
    "build_mpcs",
    "build_nominal_mpc",
    "seeded_goal_solve",
    "SolveHook",
    "GOAL_TERMINAL_PENALTY",
    "GOAL_STAGNATION",
]

log = logging.getLogger("verimpc.algorithms")

_P = ParamSpec("_P")
_R = TypeVar("_R")

#: ``solve(kind, mpc, box0, step) -> MPCResult``; ``kind`` is "goal" or "explore".
SolveHook = Callable[[str, ReachMPC, Box, int], MPCResult]


@dataclass(kw_only=True)
class StepRecord:
    """What Algorithm 1 did at control step ``k``.

    Attributes
    ----------
    k : int
    time : float
        ``k * h``.
    state : ndarray (n,)
        True state at the start of the step.
    box : Box
        The MPC's initial box.
    mode : {"goal", "explore", "fallback"}
    plan : list
        The stored plan ``Pi_k`` (D slots): an input (m,) or ``None`` for ``pi_safe``.
    plan_tube : Tube or None
        The certified tube of the plan's computed part (for a fallback step the tube of
        the plan it was shifted from, see ``plan_origin``/``plan_offset``).
    plan_origin : int
        Step at which the certified part was computed (-1: the initial all-``pi_safe``
        plan).
    plan_offset : int
        Moves of that tube already executed before this step (``k - plan_origin``).
    plan_kind : str
        ``"goal"``, ``"explore"`` or ``"initial"``: what the certified part targets.
    applied : ndarray (m,) or None
        The held input, or None when ``pi_safe`` feedback was applied.
    goal_status, explore_status : str
        The solvers' own return statuses (:attr:`MPCResult.solver_status`; "" when not
        solved).
    goal_certificate, explore_certificate : PlanCertificate or None
    goal_time, explore_time, verify_time : float
        Wall times (s): the goal and explore attempts, and all certificates of the step (the
        default goal attempt certifies its candidate plans to choose one, so ``goal_time``
        includes those).
    reasons : list of str
        Why a candidate plan was rejected.
    tail_tube : Tube or None
        The certified closed-loop ``pi_safe`` tube that continues the plan's certified
        part (see ``tail_steps`` of :func:`run_algorithm1`).
    control : ndarray (m,) or callable
        What the plant receives: the held input, or ``pi_safe`` itself (feedback).
    step_time : float
        Wall time of :meth:`Algorithm1Controller.make_step` (solves, certificates and
        bookkeeping).
    beta : float
        The confidence multiplier the step's certificates used (``problem.beta``, or
        ``sqrt(beta_t)`` of eq. (17) under ``problem.beta_rule``).
    """

    k: int
    time: float
    state: np.ndarray
    box: Box
    mode: str
    plan: list
    plan_tube: Tube | None
    plan_origin: int
    plan_offset: int
    plan_kind: str
    applied: np.ndarray | None
    goal_status: str = ""
    explore_status: str = ""
    goal_certificate: PlanCertificate | None = None
    explore_certificate: PlanCertificate | None = None
    goal_time: float = 0.0
    explore_time: float = 0.0
    verify_time: float = 0.0
    reasons: list = field(default_factory=list)
    tail_tube: Tube | None = None
    control: Any = field(default=None, repr=False)
    step_time: float = 0.0
    beta: float = math.nan

    @property
    def solve_time(self) -> float:
        """Goal plus explore solve time of this step."""
        return self.goal_time + self.explore_time


class Algorithm1Status(ResultStatus):
    """Outcome of :func:`run_algorithm1` (:attr:`Algorithm1Result.status`)."""

    #: the true state entered the goal set, with no unsafe sample
    REACHED_GOAL = "reached-goal"
    #: ``max_steps`` control steps without reaching the goal (raise ``max_steps``)
    MAX_STEPS = "max-steps"
    #: a fine trajectory sample entered an unsafe set (a soundness failure: report it)
    UNSAFE = "unsafe"


@dataclass(kw_only=True)
class Algorithm1Result:
    """A closed-loop run of Algorithm 1.

    Attributes
    ----------
    records : list of StepRecord
        One per control step.
    trajectory : ndarray (N, n)
        True states at fine resolution (model state order).
    trajectory_times : ndarray (N,)
    reached_goal : bool
    steps : int
        Number of control steps executed.
    violations : list of (time, state, unsafe index)
        Fine-trajectory samples inside an unsafe set (must be empty).
    success : bool
        Reached the goal with no unsafe sample.
    status : Algorithm1Status
    message : str
    wall_time : float
    observations : list of (X, y) per disturbance component, at the end
    fallback_forever : bool
        The run's fallback was covered by ``pi_safe``'s invariance certificate
        (:func:`verimpc.algorithms.forever_fallback`), not by finite tails.
    """

    records: list
    trajectory: np.ndarray
    trajectory_times: np.ndarray
    reached_goal: bool
    steps: int
    violations: list
    success: bool
    status: Algorithm1Status
    message: str
    wall_time: float
    problem: SafeExplorationProblem | None = None
    observations: list = field(default_factory=list)
    fallback_forever: bool = False

    @property
    def modes(self) -> list[str]:
        return [r.mode for r in self.records]

    @property
    def solve_times(self) -> np.ndarray:
        """Per-step goal + explore solve times (s)."""
        return np.array([r.solve_time for r in self.records])

    def summary(self) -> str:
        """One line: steps, modes used, reached goal, median/max solve time."""
        counts = {m: self.modes.count(m) for m in ("explore", "fallback", "goal")}
        st = self.solve_times
        med = float(np.median(st)) if st.size else float("nan")
        mx = float(np.max(st)) if st.size else float("nan")
        return (
            f"{self.problem.name if self.problem else 'run'}: {self.steps} steps "
            f"(explore {counts['explore']}, fallback {counts['fallback']}, goal {counts['goal']}), "
            f"reached goal: {self.reached_goal}, violations: {len(self.violations)}, "
            f"median/max solve time {med:.3f}/{mx:.3f} s"
        )


#: The goal MPC's target constraint is elastic (exact l1 penalty with this weight), so that
#: the solver does not stall on the (usually) infeasible goal problem before enough is known.
GOAL_TERMINAL_PENALTY = 1e3
#: What the goal MPC's monitor counts towards ``patience`` (``MPCOptions.stagnation``):
#: feasible iterates only, as the explore MPC and the nominal seed.  ``"iterations"`` (every
#: iteration since the best feasible plan) stops the elastic goal NLP sooner while it chatters
#: without a feasible plan (18 of 20 wind goal solves ran to the limit under "feasible"), but it
#: also stops solves that would still have reached a certified goal: with two surveyed columns
#: (``wind_multirotor_problem(extra_observations=[1, 2])``) the goal was certified at step 0
#: under "feasible" and only at step 4 under "iterations"; on the default wind problem (12
#: steps, load 5) "iterations" took 21.5 s with the goal plan at step 11, "feasible" 24.6 s with
#: it at step 10.  The option stays available (``goal_stagnation="iterations"``).
GOAL_STAGNATION = "feasible"
#: The GP surrogate of the planning NLPs: the authors' sampled bound (no between-sample
#: margin); plans are certified with the exact decomposition and sound GP bounds.
DEFAULT_SURROGATE = {"gap_margin": 0.0}


def _mpc_options(options: MPCOptions | dict | None) -> MPCOptions:
    return MPCOptions.from_any(options)


def _goal_options(
    options: MPCOptions, goal_max_iter: int | None, penalty: float | None = None, stagnation: str | None = None
) -> MPCOptions:
    """The goal MPC: the explore MPC's options with an elastic target (weight ``penalty``,
    default :data:`GOAL_TERMINAL_PENALTY`), an optional iteration budget of its own and an
    optional stagnation rule (None: the options' own)."""
    penalty = GOAL_TERMINAL_PENALTY if penalty is None else float(penalty)
    out = options.replace(terminal_penalty=penalty, max_iter=int(goal_max_iter or options.max_iter))
    return out if stagnation is None else out.replace(stagnation=stagnation)


def _problem_arguments(problem: SafeExplorationProblem) -> dict:
    return dict(
        D=problem.D,
        h=problem.h,
        substeps=problem.substeps,
        input_box=problem.input_box,
        unsafe_sets=problem.unsafe_sets,
        beta=problem.beta,
        initial_guesses=problem.initial_guesses,
    )


def explore_cost(problem: SafeExplorationProblem) -> MPCCost:
    """The explore MPC's cost: ``problem.explore_cost`` is ``"paper"`` (eq. 49 with
    ``problem.exploration_terms``), ``"authors"`` (eq. 48) or a scenario's own
    :class:`~verimpc.mpc.MPCCost`."""
    if isinstance(problem.explore_cost, MPCCost):
        return problem.explore_cost
    if problem.explore_cost == "paper":
        if problem.exploration_terms is None:
            raise ValueError("explore_cost='paper' needs problem.exploration_terms")
        return ExplorationCost(problem.exploration_terms, problem.goal_center)
    return AuthorsExplorationCost(problem.goal_center)


def build_mpcs(
    problem: SafeExplorationProblem,
    provider: ExplicitProvider | ImplicitProvider,
    *,
    options: MPCOptions | dict | None = None,
    goal_max_iter: int | None = None,
    goal_penalty: float | None = None,
    goal_stagnation: str | None = GOAL_STAGNATION,
) -> tuple[ReachMPC, ReachMPC]:
    """The goal MPC (24, obj = goal, cost 48, elastic target) and the explore MPC (24,
    obj = safe, :func:`explore_cost`) of a problem, built once on a disturbance provider
    (``goal_stagnation``: the goal MPC's ``MPCOptions.stagnation``, None for the options'
    own; default :data:`GOAL_STAGNATION`)."""
    opts = _mpc_options(options)
    args = _problem_arguments(problem)
    goal = ReachMPC(
        problem.system,
        provider,
        target_set=problem.goal_set,
        cost=GoalDistanceCost(problem.goal_center),
        name="goal_mpc",
        options=_goal_options(opts, goal_max_iter, goal_penalty, goal_stagnation),
        **args,
    )
    explore = ReachMPC(
        problem.system,
        provider,
        target_set=problem.explore_target,
        cost=explore_cost(problem),
        name="explore_mpc",
        options=opts,
        **args,
    )
    return goal, explore


def build_nominal_mpc(
    problem: SafeExplorationProblem,
    provider: ExplicitProvider | ImplicitProvider,
    *,
    options: MPCOptions | dict | None = None,
    max_iter: int | None = None,
    goal_penalty: float | None = None,
) -> ReachMPC | None:
    """The goal MPC's nominal companion (None for an explicit provider): the same problem
    for a point with the GP *mean* as disturbance, aiming at the goal box shrunk by a
    quarter of its finite widths (elastic), with half the integration points.  Its plan
    seeds the goal MPC (see :func:`seeded_goal_solve`): the tube NLP is strongly
    non-convex and local, and a certainty-equivalent path is a good start."""
    if not isinstance(provider, ImplicitProvider):
        return None
    opts = _goal_options(_mpc_options(options), max_iter, goal_penalty)
    g = problem.goal_set
    inset = np.where(np.isfinite(g.width), 0.25 * np.where(np.isfinite(g.width), g.width, 0.0), 0.0)
    shrunk = Box(
        np.where(np.isfinite(g.lower), g.lower + inset, g.lower),
        np.where(np.isfinite(g.upper), g.upper - inset, g.upper),
        allow_inf=True,
    )
    args = {**_problem_arguments(problem), "substeps": max(1, problem.substeps // 2)}
    return ReachMPC(
        problem.system,
        MeanDisturbance(provider),
        target_set=shrunk,
        cost=GoalDistanceCost(problem.goal_center),
        name="nominal_mpc",
        options=opts,
        **args,
    )


def seeded_goal_solve(
    goal_mpc: ReachMPC,
    box0: Box,
    nominal: ReachMPC | None = None,
    accept: Callable[[MPCResult], bool] | None = None,
    accept_plan: Callable[[np.ndarray], bool] | None = None,
) -> MPCResult:
    """The goal MPC started from the plan of its ``nominal`` companion (a point at the
    box centre, GP mean disturbance; :func:`build_nominal_mpc`), then from its own warm
    start if that fails.  Without a companion: the goal MPC's own solve.

    ``accept(result)`` (e.g. "its certificate passes") decides whether a solve succeeded
    and which of the two plans to return; without it, a converged solve whose final box
    is in the target succeeds and the plan with the smaller terminal violation is returned.
    ``accept_plan(inputs)`` (the same test on a plan) is passed to the goal solves
    (``ReachMPC.solve(accept=...)``: asked during the solves too, so a solve stops at its
    first accepted plan)."""
    if nominal is None or (goal_mpc.deadline is not None and goal_mpc.has_warm_start):
        # (real-time mode: a goal solve cut by its deadline is continued from where it
        # stopped, shifted by one move, instead of being re-seeded every control period)
        return goal_mpc.solve(box0, accept=accept_plan)
    c = box0.center
    seed = nominal.solve(Box(c, c), max_attempts=2)
    res = goal_mpc.solve(box0, warm_start=seed.inputs, max_attempts=1, accept=accept_plan)
    first_ok = accept(res) if accept is not None else (res.success and res.terminal_violation <= 1e-6)
    if first_ok or out_of_time(goal_mpc):
        res.wall_time += seed.wall_time
        return res
    other = goal_mpc.solve(box0, max_attempts=1, accept=accept_plan)
    if accept is not None:
        best = other if accept(other) else res
    else:
        best = other if other.terminal_violation < res.terminal_violation else res
    best.wall_time = res.wall_time + other.wall_time + seed.wall_time
    return best


def out_of_time(mpc: ReachMPC) -> bool:
    """Whether the solve deadline of ``mpc`` (:attr:`ReachMPC.deadline`, set by a step
    budget, read on :attr:`ReachMPC.clock`) has passed: no further solve is started then."""
    return mpc.deadline is not None and mpc.clock() >= mpc.deadline


def _default_solver(
    rng: np.random.Generator,
    nominal: ReachMPC | None = None,
    accept_goal: Callable[[Any, Box], bool] | None = None,
    accept_explore: Callable[[np.ndarray, Box], bool] | None = None,
) -> SolveHook:
    # accept_goal(result, box0) reads only ``result.inputs`` (an MPCResult, or a plan
    # wrapped in a namespace for the questions inside a goal solve)
    def solve(kind: str, mpc: ReachMPC, box0: Box, step: int) -> MPCResult:
        if kind == "goal":
            accept = None if accept_goal is None else (lambda res: accept_goal(res, box0))
            plan_ok = None
            if accept_goal is not None:

                def plan_ok(inputs: np.ndarray) -> bool:
                    return accept_goal(SimpleNamespace(inputs=inputs), box0)

            return seeded_goal_solve(mpc, box0, nominal, accept, plan_ok)
        # with ``accept_explore`` (the certificate), the first start whose plan is certified
        # ends the search, converged or not (the plan is certified again, from the memo)
        certified = None if accept_explore is None else (lambda inputs: accept_explore(inputs, box0))
        res = mpc.solve(box0, accept=certified)
        if not res.success and not out_of_time(mpc) and not (certified is not None and certified(res.inputs)):
            # one seeded random restart (gentle inputs around the box centre)
            c, half = mpc.input_box.center, 0.5 * mpc.input_box.width
            guess = c + 0.2 * half * rng.uniform(-1.0, 1.0, size=(mpc.D, mpc.system.m))
            other = mpc.solve(box0, warm_start=guess, max_attempts=1)
            other.wall_time += res.wall_time
            if other.success or other.constraint_violation < res.constraint_violation:
                return other
        return res

    return solve


@dataclass
class _RunState:
    """The part of Algorithm 1 that persists between steps of one run."""

    problem: SafeExplorationProblem
    model: Any
    sound_bounds: Any
    beta: float  # the certificates' multiplier (recomputed with the data under beta_rule)
    solve: SolveHook
    verify_refine: int
    verify_margin: float
    n_tail: int
    plan: list
    plan_tube: Tube | None = None
    plan_origin: int = -1
    plan_kind: str = "initial"
    plan_tail: Tube | None = None
    goal_queue: list = field(default_factory=list)
    k: int = 0
    last_certificate: tuple | None = None
    certificate_time: float = 0.0
    forever: bool = False  # pi_safe's invariance certificate covers every stored plan's end box
    step_budget: float | None = None  # solver time per control period (real-time mode)
    goal_share: float = 0.5
    # Ipopt iterations per control period (the deterministic real-time mode), on ``clock``
    step_iterations: int | None = None
    clock: IterationClock = field(default_factory=IterationClock)


class Algorithm1Controller:
    """Algorithm 1 as a controller: the NLPs of one problem family, built once and
    reusable across runs (problems that differ only in the true disturbance and the
    initial data, e.g. other rivers), and the state of the current run.

    ``start(problem)`` begins a run, ``make_step(x)`` decides one control period from the
    measured state (lines 4-13 of Algorithm 1) and ``observe(x_next)`` adds the new
    observation (line 14); :func:`run_algorithm1` is the loop around them
    (:func:`verimpc.algorithms.loop.run_closed_loop`).

    Parameters
    ----------
    problem : SafeExplorationProblem
    mpc_options : MPCOptions or dict, optional
        Options of the explore MPC (default ``MPCOptions()``); the goal MPC and its
        nominal seed add an elastic target (:data:`GOAL_TERMINAL_PENALTY`).
    surrogate_options : dict, optional
        Over :data:`DEFAULT_SURROGATE` and ``problem.surrogate_options``.
    goal_max_iter, nominal_max_iter : int, optional
        Iteration budgets of the goal MPC and of its nominal seed (default: the explore
        MPC's ``max_iter``).
    goal_penalty : float, optional
        Weight of the goal MPC's elastic target (default :data:`GOAL_TERMINAL_PENALTY`).
    goal_stagnation : {"iterations", "feasible"} or None
        The goal MPC's ``MPCOptions.stagnation`` (default :data:`GOAL_STAGNATION`; None:
        ``mpc_options``' own).

    Attributes
    ----------
    model : DisturbanceModel
    provider : GPSurrogate
    goal, explore : ReachMPC
    nominal : ReachMPC or None
        The goal MPC's certainty-equivalent seed (:func:`build_nominal_mpc`).
    options : MPCOptions
    """

    def __init__(
        self,
        problem: SafeExplorationProblem,
        *,
        mpc_options: MPCOptions | dict | None = None,
        surrogate_options: dict | None = None,
        goal_max_iter: int | None = None,
        nominal_max_iter: int | None = None,
        goal_penalty: float | None = None,
        goal_stagnation: str | None = GOAL_STAGNATION,
    ) -> None:
        start = time.perf_counter()
        self.options = _mpc_options(mpc_options)
        self.model = problem.disturbance_model()
        sur = {**DEFAULT_SURROGATE, **problem.surrogate_options, **(surrogate_options or {})}
        domain = problem.gp_domain
        if domain is None:
            raise ValueError("the problem has no gp_domain")
        self.provider = GPSurrogate(self.model, domain, **sur)
        self.goal, self.explore = build_mpcs(
            problem,
            self.provider,
            options=self.options,
            goal_max_iter=goal_max_iter,
            goal_penalty=goal_penalty,
            goal_stagnation=goal_stagnation,
        )
        self.nominal = build_nominal_mpc(
            problem, self.provider, options=self.options, max_iter=nominal_max_iter, goal_penalty=goal_penalty
        )
        self.build_time = time.perf_counter() - start
        self._run: _RunState | None = None

    def bind(self, model: Any) -> None:
        """Use ``model``'s data from now on and forget the warm starts."""
        self.provider.rebind(model)
        self.model = model
        for mpc in (self.goal, self.explore, self.nominal):
            if mpc is not None:
                mpc.reset()

    # ------------------------------------------------------------------ a run
    def start(
        self,
        problem: SafeExplorationProblem,
        *,
        seed: int = 0,
        solve: SolveHook | None = None,
        verify_refine: int = 4,
        verify_margin: float = 1e-3,
        tail_steps: int | None = None,
        step_budget: float | None = None,
        goal_share: float = 0.5,
        step_iterations: int | None = None,
    ) -> None:
        """Begin a run of ``problem`` (fresh GP data, the initial all-``pi_safe`` plan).

        Raises ``ValueError`` when that initial plan is not certified safe from the
        initial box (Lemma 1's base case).  See :func:`run_algorithm1` for the options."""
        budget = step_budget_seconds(step_budget, self.options)
        iterations = step_iteration_budget(step_iterations, step_budget, self.options)
        if not (isinstance(goal_share, (int, float)) and 0.0 < goal_share <= 1.0):
            raise ValueError(f"goal_share must lie in (0, 1], got {goal_share!r}")
        model = problem.disturbance_model()
        self.bind(model)
        # sound GP bounds on tables over the problem's domain (rebuilt when data change)
        beta = certificate_beta(problem, model)  # problem.beta, or sqrt(beta_t) of eq. (17)
        sound = gp_sound_bounds(model, domain=problem.gp_domain, beta=beta)
        rng = np.random.default_rng(seed)

        def goal_certified(res: Any, box0: Box) -> bool:
            inputs = np.asarray(res.inputs, dtype=float)
            if inputs.shape != (problem.D, problem.system.m) or not np.all(np.isfinite(inputs)):
                return False
            return self.certify(inputs, box0, problem.goal_set).success

        def explore_certified(inputs: np.ndarray, box0: Box) -> bool:
            inputs = np.asarray(inputs, dtype=float)
            target = problem.explore_target
            if target is None or inputs.shape != (problem.D, problem.system.m) or not np.all(np.isfinite(inputs)):
                return False
            return self.certify(inputs, box0, target).success

        run = _RunState(
            problem,
            model,
            sound,
            beta,
            solve or _default_solver(rng, self.nominal, goal_certified, explore_certified),
            int(verify_refine),
            float(verify_margin),
            1 if tail_steps is None else int(tail_steps),
            [None] * problem.D,
        )
        run.step_budget = budget
        run.goal_share = float(goal_share)
        run.step_iterations = iterations
        run.forever, why = forever_fallback(problem)
        log.info("%s: fallback %s (%s)", problem.name, "for ever" if run.forever else "on finite tails", why)
        if run.forever:  # the initial box lies in the certified region: pi_safe is safe for ever
            run.plan_tail = None
        else:
            init_tail = safety_tail(problem, problem.state_box(problem.x0), problem.D, sound, margin=run.verify_margin)
            if not init_tail.success:
                raise ValueError(
                    f"{problem.name}: the initial all-pi_safe plan is not certified safe from the initial box "
                    f"({init_tail.message}); Algorithm 1 cannot start safely"
                )
            run.plan_tail = init_tail.tube
        self._run = run
        # a throw-away certificate from the initial box builds the validated integrator of
        # the plan system (seconds of symbolic Taylor-model construction, cached per system)
        # before the first control period instead of inside it
        self.certify(np.tile(problem.input_box.center, (problem.D, 1)), problem.state_box(problem.x0), problem.goal_set)
        run.last_certificate, run.certificate_time = None, 0.0

    @property
    def fallback_forever(self) -> bool:
        """Whether the current run's fallback may run indefinitely (:func:`forever_fallback`)."""
        return self._state().forever

    def _state(self) -> _RunState:
        if self._run is None:
            raise RuntimeError("call start(problem) before make_step / observe")
        return self._run

    def certify(self, inputs: np.ndarray, box0: Box, target: Box) -> PlanCertificate:
        """:func:`verify_plan` with the run's sound bounds; an explore plan's ``pi_safe``
        tail is certified too (the fallback appends it, and ``X_safe`` need not be
        invariant under ``pi_safe``)."""
        run = self._state()
        problem = run.problem
        key = (np.asarray(inputs, dtype=float).tobytes(), box0.lower.tobytes(), box0.upper.tobytes(), id(target))
        if run.last_certificate is not None and run.last_certificate[0] == key:
            return run.last_certificate[1]  # the goal solve already certified this plan
        t0 = time.perf_counter()
        cert = verify_plan(
            problem.system,
            box0,
            inputs,
            h=problem.h,
            substeps=problem.substeps,
            w_bounds=run.sound_bounds,
            target_set=target,
            unsafe_sets=problem.unsafe_sets,
            input_box=problem.input_box,
            refine=run.verify_refine,
            margin=run.verify_margin,
        )
        if cert.success and cert.tube is not None and target is problem.explore_target and run.forever:
            # the final box lies in explore_target, inside the invariance certificate's region
            cert.details["invariance"] = "the pi_safe tail is certified safe forever (invariance certificate)"
        elif cert.success and cert.tube is not None and target is problem.explore_target and run.n_tail > 0:
            tail = safety_tail(problem, cert.tube.final_box, run.n_tail, run.sound_bounds, margin=run.verify_margin)
            cert.details["tail"] = tail
            if not tail.success:
                cert.success, cert.status = False, CertificateStatus.UNSAFE_TAIL
                cert.message = tail.message
        run.last_certificate = (key, cert)
        run.certificate_time += time.perf_counter() - t0
        return cert

    def _attempt(self, kind: str, mpc: ReachMPC, box0: Box, target: Box):
        """Solve (any failure is a status), then certify whatever came back."""
        run = self._state()
        problem = run.problem
        t0 = time.perf_counter()
        try:
            res = run.solve(kind, mpc, box0, run.k)
        except Exception as exc:  # a broken solver is a status, not a crash
            log.warning("step %d: %s MPC raised %r", run.k, kind, exc)
            res = None
            status = f"Exception: {exc}"
        solve_time = time.perf_counter() - t0
        if res is not None:
            status = res.solver_status
        t1 = time.perf_counter()
        inputs = None if res is None else np.asarray(res.inputs, dtype=float)
        if inputs is not None and inputs.shape == (problem.D, problem.system.m):
            cert = self.certify(inputs, box0, target)
        else:
            cert = PlanCertificate(
                success=False,
                status=CertificateStatus.INVALID_INPUTS,
                message=f"{kind} MPC returned no usable inputs ({status})",
            )
        return res, status, cert, solve_time, time.perf_counter() - t1

    def _try_goal(self, rec: StepRecord) -> bool:
        """Lines 4-7: a certified goal plan is executed move by move."""
        run = self._state()
        res, st, cert, t_solve, t_ver = self._attempt("goal", self.goal, rec.box, run.problem.goal_set)
        rec.goal_status, rec.goal_certificate, rec.goal_time = st, cert, t_solve
        if not cert.success:
            rec.reasons.append(f"goal: {st}; {cert.status}: {cert.message}")
            return False
        rec.mode = "goal"
        run.plan, run.plan_tube, run.plan_origin, run.plan_kind = list(res.inputs), cert.tube, run.k, "goal"
        run.plan_tail = None
        run.goal_queue = list(res.inputs[1:])
        return True

    def _try_explore(self, rec: StepRecord) -> bool:
        """Lines 8-10: a certified explore plan replaces the stored one."""
        run = self._state()
        target = run.problem.explore_target
        assert target is not None  # the safe set by default (validated by the problem)
        res, st, cert, t_solve, t_ver = self._attempt("explore", self.explore, rec.box, target)
        rec.explore_status, rec.explore_certificate, rec.explore_time = st, cert, t_solve
        if not cert.success:
            rec.reasons.append(f"explore: {st}; {cert.status}: {cert.message}")
            return False
        rec.mode = "explore"
        run.plan, run.plan_tube, run.plan_origin, run.plan_kind = list(res.inputs), cert.tube, run.k, "explore"
        run.plan_tail = cert.details["tail"].tube if "tail" in cert.details else None
        return True

    def _fallback(self, rec: StepRecord) -> None:
        """Lines 11-12: no new certified plan; the stored plan is shifted and ``pi_safe``
        appended.  (Rules about how long the fallback may run belong here.)"""
        run = self._state()
        rec.mode = "fallback"
        run.plan = run.plan[1:] + [None]

    def make_step(self, x: np.ndarray) -> StepRecord:
        """Decide the control period that starts at the true state ``x`` (lines 4-13)."""
        t0 = time.perf_counter()
        run = self._state()
        if run.problem.beta_rule is not None:  # sqrt(beta_t) of eq. (17) at the current data
            beta = certificate_beta(run.problem, run.model)
            if beta != run.beta:
                run.beta = beta
                run.sound_bounds = gp_sound_bounds(run.model, domain=run.problem.gp_domain, beta=beta)
        cert_before = run.certificate_time
        problem, D = run.problem, run.problem.D
        box0 = problem.state_box(x)
        rec = StepRecord(
            k=run.k, time=run.k * problem.h, state=np.array(x, dtype=float), box=box0, mode="fallback", plan=[],
            plan_tube=None, plan_origin=run.plan_origin, plan_offset=0, plan_kind=run.plan_kind, applied=None,
        )  # fmt: skip
        if run.goal_queue:  # executing a certified goal plan move by move
            rec.mode = "goal"
            run.plan = run.goal_queue + [None] * (D - len(run.goal_queue))
            run.goal_queue = run.goal_queue[1:]
        else:
            mpcs = [m for m in (self.goal, self.nominal, self.explore) if m is not None]
            budget, clock = run.step_budget, time.perf_counter
            if run.step_iterations is not None:  # (counted in Ipopt iterations: deterministic)
                budget, clock = float(run.step_iterations), run.clock
            if budget is not None:  # real-time mode: the solves of this period share the budget
                c0 = clock()
                for m in mpcs:
                    m.clock = clock
                self.goal.deadline = c0 + run.goal_share * budget
                if self.nominal is not None:
                    self.nominal.deadline = self.goal.deadline
                self.explore.deadline = c0 + budget
            try:
                if not self._try_goal(rec) and not self._try_explore(rec):
                    self._fallback(rec)
            finally:
                for m in mpcs:
                    m.deadline = None
                    m.clock = time.perf_counter
        rec.plan = list(run.plan)
        rec.tail_tube = run.plan_tail
        rec.plan_tube, rec.plan_origin, rec.plan_offset, rec.plan_kind = (
            run.plan_tube,
            run.plan_origin,
            run.k - run.plan_origin,
            run.plan_kind,
        )
        slot = run.plan[0]
        if slot is None:
            rec.control, rec.applied = problem.pi_safe, None
        else:
            rec.control = np.asarray(slot, dtype=float)
            rec.applied = rec.control.copy()
        rec.beta = run.beta
        rec.verify_time = run.certificate_time - cert_before
        rec.step_time = time.perf_counter() - t0
        return rec

    def observe(self, x_next: np.ndarray) -> None:
        """Line 14: observe the disturbance at the state reached."""
        run = self._state()
        run.model.observe(*run.problem.observe(x_next))
        run.k += 1


def _one_blas_thread(fn: Callable[_P, _R]) -> Callable[_P, _R]:
    """Run ``fn`` with native BLAS pools limited to one thread (the GP solves are tiny and a
    multi-threaded BLAS makes them many times slower)."""

    @functools.wraps(fn)
    def wrapper(*args: _P.args, **kwargs: _P.kwargs) -> _R:
        with single_threaded_blas():
            return fn(*args, **kwargs)

    return wrapper


@_one_blas_thread
def run_algorithm1(
    problem: SafeExplorationProblem,
    *,
    max_steps: int = 100,
    seed: int = 0,
    progress: bool = False,
    solve: SolveHook | None = None,
    controller: Algorithm1Controller | None = None,
    mpc_options: MPCOptions | dict | None = None,
    surrogate_options: dict | None = None,
    verify_refine: int = 4,
    verify_margin: float = 1e-3,
    samples_per_step: int = 41,
    tail_steps: int | None = None,
    assume_safe: bool = False,
    step_budget: float | None = None,
    goal_share: float = 0.5,
    step_iterations: int | None = None,
) -> Algorithm1Result:
    """Run Algorithm 1 on the true continuous-time system (native BLAS pools limited to one
    thread during the run).

    Parameters
    ----------
    problem : SafeExplorationProblem
    max_steps : int, default 100
        Control steps (the authors' 100 iterations).
    seed : int
        Seeds the random restart of the explore MPC (used only when a solve fails).
    progress : bool
        Show a tqdm progress bar.
    solve : callable, optional
        ``solve(kind, mpc, box0, step) -> MPCResult`` replaces the default solve (the
        nominal-seeded goal solve, the explore solve with one random restart), for
        fault injection and instrumentation.
    controller : Algorithm1Controller, optional
        Prebuilt NLPs of this problem family (built here otherwise; ``mpc_options`` and
        ``surrogate_options`` are then ignored).
    mpc_options : MPCOptions or dict, optional
        See :class:`Algorithm1Controller`.
    surrogate_options : dict, optional
        Keyword arguments of :class:`verimpc.mpc.GPSurrogate`, the NLP's GP model (over
        :data:`DEFAULT_SURROGATE`).
    verify_refine, verify_margin : int, float
        Certificate settings (:func:`verify_plan`).
    samples_per_step : int
        Fine trajectory samples per control period.
    tail_steps : int, optional
        Control periods of ``pi_safe`` after an explore plan that its certificate also
        covers (:func:`verimpc.algorithms.safety_tail`; default 1; 0 disables).
        Needed because the authors' safe sets are not invariant under their ``pi_safe``
        (Assumption 1 fails), so the fallback is only as safe as its certified horizon.
    assume_safe : bool
        Not needed when ``problem.safety_certificate`` lets the fallback run for ever
        (:func:`verimpc.algorithms.forever_fallback`: a holds-forever invariance
        certificate whose region contains the explore target and the initial box); then
        the explore plans' ``pi_safe`` tails need no finite certificate either.
        Otherwise: skip the Assumption-1 check (:func:`verify_safety_controller` from the whole safe
        set — or from each cell of ``problem.safety_partition`` — over ``D``
        periods, with the initial data), which otherwise
        makes the run refuse a problem whose ``pi_safe`` fails it.  The initial
        all-``pi_safe`` plan must be certified safe from the initial box in any case
        (Lemma 1's base case), else ``ValueError``.
    step_budget : float, optional
        Real-time mode: the wall time (s) the MPC solves of one control period may take.
        The goal solves (with their nominal seed) stop at ``goal_share`` of it, the
        explore solve at the whole budget (:attr:`verimpc.mpc.ReachMPC.deadline`: Ipopt
        stops at its first iteration past the deadline with its best plan so far, and no
        further start or restart is tried).  Whatever plan comes back is certified as
        always (:func:`verify_plan`, on top of the budget), and without a certified plan
        the step falls back on the stored one (lines 11-12), so safety does not depend on
        the budget; only how soon the goal is reached does.  None (default): no limit.
        Such a run depends on the machine's speed and load; ``step_iterations`` does not.
    goal_share : float
        The goal solves' share of ``step_budget`` or ``step_iterations`` (0 < share <= 1).
    step_iterations : int, optional
        Deterministic real-time mode: the budget of a control period in Ipopt iterations
        (monitor callbacks, the starting points included) instead of seconds, shared by
        the period's solves as ``step_budget`` is (the goal solves up to ``goal_share`` of
        it, on a :class:`~verimpc.mpc.solvers.IterationClock`).  The same seed gives the
        same run on any machine; a period's wall time is then about the budget times the
        cost of an iteration (2-4 ms on the case studies) plus its certificates.  Not
        together with ``step_budget``.

    Returns
    -------
    Algorithm1Result
    """
    start = time.perf_counter()
    if not isinstance(problem, SafeExplorationProblem):
        raise TypeError("problem must be a SafeExplorationProblem")
    if not isinstance(max_steps, (int, np.integer)) or isinstance(max_steps, bool) or max_steps < 1:
        raise ValueError(f"max_steps must be a positive integer, got {max_steps!r}")
    forever, _why = forever_fallback(problem)
    if not assume_safe and not forever:
        report = verify_safety_controller(problem, horizon=problem.D, partition=problem.safety_partition)
        if not report.success:
            raise ValueError(
                f"{problem.name}: the safety controller fails Assumption 1 ({report.message}); fix "
                "pi_safe or the safe set, or pass assume_safe=True to run anyway"
            )
    if controller is None:
        controller = Algorithm1Controller(problem, mpc_options=mpc_options, surrogate_options=surrogate_options)
    controller.start(
        problem,
        seed=seed,
        solve=solve,
        verify_refine=verify_refine,
        verify_margin=verify_margin,
        tail_steps=tail_steps,
        step_budget=step_budget,
        goal_share=goal_share,
        step_iterations=step_iterations,
    )
    trace = run_closed_loop(controller, problem, max_steps, samples_per_step=samples_per_step, progress=progress)
    k = trace.steps
    status = Algorithm1Status.MAX_STEPS
    message = f"goal not reached within {max_steps} steps; raise max_steps"
    if trace.reached:
        status, message = Algorithm1Status.REACHED_GOAL, f"true state in the goal set after {k} steps"
    elif trace.records and trace.records[-1].mode == "goal":
        log.info("step %d: certified goal plan ended outside the goal", k)
    if trace.violations:
        status = Algorithm1Status.UNSAFE
        message = (
            f"{len(trace.violations)} trajectory samples entered the unsafe set: a soundness failure "
            "(check the GP bounds' assumptions and pi_safe)"
        )
    model = controller.model
    model_obs = [(gp.X, gp.y) for gp in getattr(model, "gps", [])]
    return Algorithm1Result(
        records=trace.records,
        trajectory=trace.trajectory,
        trajectory_times=trace.trajectory_times,
        reached_goal=bool(trace.reached),
        steps=k,
        violations=trace.violations,
        success=bool(trace.reached and not trace.violations),
        status=status,
        message=message,
        wall_time=time.perf_counter() - start,
        problem=problem,
        observations=model_obs,
        fallback_forever=bool(forever),
    )
