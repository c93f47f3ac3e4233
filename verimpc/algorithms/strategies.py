"""Algorithms 2 (Pessimism) and 3 (Optimism) and the "Best" baseline, one closed-loop runner.

Every strategy solves the MPC (27) at each step from the measured state, applies the
first move of its stored plan to the true continuous-time system, pays the move's cost
(eq. 53), collects one observation per GP and stops when the true state (a point) is in
the goal box (checked once per control period, as the authors do) or after
``problem.max_steps`` steps.

* **Pessimism** (Algorithm 2): ``beta_lo = beta_hi = beta_MAX`` (3);
* **Optimism** (Algorithm 3): ``beta_lo, beta_hi in [0, beta_MAX]`` as decision
  variables with the chance constraint ``Phi(beta_hi) - Phi(-beta_lo) >= 1 - eta_o``
  (eq. 27 as the authors encode it: one pair per solve shared by both disturbances);
  ``Opt5 ... Opt01`` are ``1 - eta_o = 0.5 ... 0.01``;
* **Best**: certainty-equivalent receding-horizon MPC on the true wind (point tubes).

Pessimism and all Optimistic variants use the *same* NLP (the beta bounds and
``1 - eta_o`` change per solve).  Whatever the solver returns (converged or not), a plan
is accepted only when an independent re-check confirms it: its tube re-integrated with
sound GP bounds at the plan's own betas (:func:`verimpc.mpc.verify_plan`) meets the
target rule, and the betas satisfy their bounds and the chance constraint; otherwise the
stored plan is shifted; with no stored move left the run of *that* strategy ends as
infeasible (the authors' code stopped all strategies and wrote 0.00).  The NLP's own
constraints are stricter than the certificate (margins, smoothing), so a certified plan
may come from a solve that is not feasible for the NLP; the same certificate (with the
plan's betas) is therefore also asked inside the solves every ``MPCOptions.accept_every``
iterations when asked (``mpc_options={"accept_every": 20}``), and a solve then stops at
its first certified plan (the verdict on the plan asked last is remembered, so the final
acceptance does not certify it twice).  It is off by default here (``accept_every=0`` in
:attr:`CostAwareController.DEFAULT_MPC`: the first certified iterate is not the optimum of
(27), and over the full campaign it saved no time; the figures are at ``DEFAULT_MPC``).
Lazy judging of the iterates (``MPCOptions.judge_every``) is on (see
:mod:`verimpc.mpc.solvers`).  :class:`CostAwareController`'s
``bounds`` and ``acceptance`` options switch the GP bound and this acceptance rule to the
authors' (:mod:`verimpc.mpc.authors`).
"""

from __future__ import annotations

import logging
import time
from dataclasses import dataclass, field
from types import SimpleNamespace
from typing import Any

import numpy as np

from .._threads import single_threaded_blas
from ..boxes import Box
from ..gp import DisturbanceModel, TabulatedBounds, coverage_probability
from ..mpc import (
    AnchorFieldDisturbance,
    GPSurrogate,
    InputForceCost,
    MPCOptions,
    MPCResult,
    MPCStatus,
    ReachMPC,
    verify_plan,
)
from ..mpc.authors import AUTHORS_LAST_MOVE, SampledGamma, exit_flag, sampled_gamma_bounds
from ..mpc.reach_mpc import step_budget_seconds, step_iteration_budget
from ..mpc.solvers import IterationClock
from ..problem import CostAwareProblem
from ..results import ResultStatus
from ..wbounds import WBounds
from .loop import run_closed_loop

__all__ = [
    "Strategy",
    "STRATEGIES",
    "StrategyRun",
    "StrategyRunStatus",
    "StrategyStep",
    "CostAwareController",
    "run_strategy",
    "run_pessimistic",
    "run_optimistic",
    "run_true_model",
]

log = logging.getLogger("verimpc.algorithms")


@dataclass(frozen=True)
class Strategy:
    """A strategy of Sec. 8.2.

    Attributes
    ----------
    name : str
    kind : {"gp", "true"}
        Learned GP bounds (Algorithms 2, 3) or the true disturbance ("Best").
    beta_min, beta_max : float
        Bounds of the decision variables ``beta_lo``, ``beta_hi`` (equal: Pessimism).
    min_probability : float or None
        ``1 - eta_o`` of the chance constraint (None: no constraint).
    """

    name: str
    kind: str = "gp"
    beta_min: float = 3.0
    beta_max: float = 3.0
    min_probability: float | None = None

    def __post_init__(self) -> None:
        if self.kind not in ("gp", "true"):
            raise ValueError(f"kind must be 'gp' or 'true', got {self.kind!r}")
        if not 0 <= self.beta_min <= self.beta_max:
            raise ValueError(f"need 0 <= beta_min <= beta_max, got {self.beta_min}, {self.beta_max}")
        if self.min_probability is not None and not 0 <= self.min_probability < 1:
            raise ValueError(f"min_probability (1 - eta_o) must lie in [0, 1), got {self.min_probability!r}")


def _optimistic(name: str, prob: float) -> Strategy:
    return Strategy(name, "gp", 0.0, 3.0, prob)


#: The strategies of Table 1 plus "Best" (docs/reference/case_studies.md §2).
STRATEGIES: dict[str, Strategy] = {
    "Pessimism": Strategy("Pessimism", "gp", 3.0, 3.0, None),
    "Opt5": _optimistic("Opt5", 0.5),
    "Opt4": _optimistic("Opt4", 0.4),
    "Opt3": _optimistic("Opt3", 0.3),
    "Opt2": _optimistic("Opt2", 0.2),
    "Opt1": _optimistic("Opt1", 0.1),
    "Opt05": _optimistic("Opt05", 0.05),
    "Opt01": _optimistic("Opt01", 0.01),
    "Best": Strategy("Best", "true", 0.0, 0.0, None),
}


class StrategyRunStatus(ResultStatus):
    """Outcome of :func:`run_strategy` (:attr:`StrategyRun.status`)."""

    #: the true state entered the goal set
    REACHED_GOAL = "reached-goal"
    #: no acceptable plan and no stored move left
    INFEASIBLE = "infeasible"
    #: the step limit was reached first
    MAX_STEPS = "max-steps"


@dataclass(kw_only=True)
class StrategyRun:
    """One closed-loop run of one strategy.

    Attributes
    ----------
    strategy : str
    seed : int or None
    success : bool
        The goal was reached (the same as ``reached``).
    status : StrategyRunStatus
    message : str
    cost : float
        Incurred cost (sum of eq. 53 over the applied moves) until the goal (or the end).
    steps : int
    reached : bool
    solve_times : list of float
        Wall time of every MPC solve (s).
    statuses : list of MPCStatus
        Of every MPC solve.
    solver_statuses : list of str
        The solver's own status of every MPC solve.
    accepted : list of bool
        Whether the step's new plan was accepted (else the stored plan was used).
    betas : list of (float, float)
        The chosen ``(beta_lo, beta_hi)`` of every accepted plan.
    step_costs : list of float
    states : ndarray (steps + 1, n)
        True states at the control instants.
    trajectory, trajectory_times : ndarray
        Fine true trajectory.
    wall_time : float
    results : list of MPCResult
        Of every MPC solve (the campaign records their statuses, iterations and
        violations: :func:`verimpc.experiments.campaign.solve_record`).
    """

    strategy: str
    seed: int | None
    success: bool
    status: StrategyRunStatus
    message: str
    cost: float
    steps: int
    reached: bool
    solve_times: list
    statuses: list
    solver_statuses: list
    accepted: list
    betas: list
    step_costs: list
    states: np.ndarray
    trajectory: np.ndarray
    trajectory_times: np.ndarray
    wall_time: float
    plans: list = field(default_factory=list)
    results: list = field(default_factory=list)

    @property
    def failure(self) -> str | None:
        """``None`` on success, else the status value (the campaign files' ``failure``)."""
        return None if self.success else str(self.status)

    def to_record(self) -> dict:
        """A JSON-serialisable summary (one line of a campaign file)."""
        st = np.asarray(self.solve_times, dtype=float)
        return {
            "seed": self.seed,
            "strategy": self.strategy,
            "cost": float(self.cost),
            "steps": int(self.steps),
            "reached": bool(self.reached),
            "failure": self.failure,
            "solve_time_median": float(np.median(st)) if st.size else None,
            "solve_time_max": float(np.max(st)) if st.size else None,
            "solve_times": [round(float(t), 5) for t in st],
            "accepted": [bool(a) for a in self.accepted],
            "betas": [[round(float(a), 6), round(float(b), 6)] for a, b in self.betas],
            "step_costs": [round(float(c), 6) for c in self.step_costs],
            "states": np.round(np.asarray(self.states, dtype=float), 6).tolist(),
            "wall_time": float(self.wall_time),
        }


def _gp_domain(problem: Any) -> Box | tuple[Box, ...]:
    """The problem's GP domain (one Box per component after validation)."""
    domain = problem.gp_domain
    if domain is None:
        raise ValueError("the problem has no gp_domain")
    return domain if isinstance(domain, Box) else tuple(domain)


@dataclass(kw_only=True)
class StrategyStep:
    """What a strategy did at control step ``k``.

    Attributes
    ----------
    k : int
    rule : {"final", "any"}
        Target rule of the NLP solved.
    result : MPCResult
    accepted : bool
        Whether the new plan was accepted (certified), else the stored plan was used.
    control : ndarray (m,) or None
        The move applied (None: no stored move left, the run ends as infeasible).
    cost : float
        The move's cost (eq. 53).
    step_time : float
        Wall time of :meth:`CostAwareController.make_step` (solve, certificate, bookkeeping).
    """

    k: int
    rule: str
    result: MPCResult
    accepted: bool
    control: np.ndarray | None
    cost: float = 0.0
    step_time: float = 0.0


@dataclass
class _StrategyRunState:
    problem: CostAwareProblem
    strategy: Strategy
    model: Any
    verify: bool
    keep_plans: bool
    plan: list = field(default_factory=list)
    plan_from: tuple | None = None  # (kind, rule) of the MPC whose last solution is the stored plan
    plans: list = field(default_factory=list)
    k: int = 0
    # the authors' lastmv: the last applied move and the betas of the plan it came from
    last_move: np.ndarray | None = None
    last_betas: tuple = (AUTHORS_LAST_MOVE[2], AUTHORS_LAST_MOVE[3])
    plan_betas: tuple = (AUTHORS_LAST_MOVE[2], AUTHORS_LAST_MOVE[3])
    # the last certificate: (inputs, betas, box, rule) as bytes/values -> verdict (an
    # in-solve question and the final acceptance of the same plan certify it once)
    last_certificate: tuple | None = None
    step_budget: float | None = None  # solver time per control period (real-time mode)
    # Ipopt iterations per control period (the deterministic real-time mode), on ``clock``
    step_iterations: int | None = None
    clock: IterationClock = field(default_factory=IterationClock)


class CostAwareController:
    """The NLPs of the Monte Carlo strategies, built once and reused across runs.

    Two NLPs per kind: ``"final"`` (target = box at the end of the plan, eq. 27; used at
    the first step, or always when ``goal_relaxation == "paper"``) and ``"any"`` (the
    authors' ``hit_goal``: some control-instant box in the goal, from the second step).
    The ``"gp"`` NLPs carry ``beta_lo, beta_hi`` as decision variables and the chance
    constraint; Pessimism fixes the betas through their bounds.  The ``"true"`` NLPs use
    the true wind with its anchor weights as parameters (any seed of the same family).

    Parameters
    ----------
    problem : CostAwareProblem
        A template (any seed).
    mpc_options : MPCOptions or dict, optional
        :class:`~verimpc.mpc.MPCOptions` of the NLPs (a dict of fields is applied over
        :data:`DEFAULT_MPC`, itself over ``MPCOptions()``).
    surrogate_options : dict, optional
        :class:`GPSurrogate` options (over :data:`DEFAULT_SURROGATE` and the problem's
        ``surrogate_options``).
    bounds : {"sound", "authors"}
        The GP disturbance bound of the ``"gp"`` strategies.  ``"sound"``: the planner's
        per-move surrogate bounds, plans certified with the sound bounds of
        :mod:`verimpc.gp`.  ``"authors"``: the authors' 13-point sampled bound of the
        current box (:mod:`verimpc.mpc.authors`) in the planner *and* in the certificate,
        which then certifies a plan only with respect to that unsound bound.
    acceptance : {"certified", "authors"}
        When a solve's plan is used.  ``"certified"``: the independent check
        (:func:`verify_plan` and the betas) confirms the plan.  ``"authors"``: whenever the
        solver's exit flag is ``>= 0`` (converged or iteration limit,
        :func:`verimpc.mpc.authors.exit_flag`), without any re-check and without the
        quasi-Newton retry.
    start : {"shifted", "last-move"}
        The starting point of every solve.  ``"shifted"``: the NLP's previous solution
        shifted by one move (or the stored plan's remaining moves), else its cold-start
        guesses.  ``"last-move"``: the authors' ``lastmv`` cold start, one attempt from
        the last applied move repeated over the horizon, with the betas of the plan it
        came from (at the first step ``(u1, u2, beta_lo, beta_hi) = (0, 0, 3, 0)``,
        :data:`verimpc.mpc.authors.AUTHORS_LAST_MOVE`).

    Notes
    -----
    The NLPs of each kind are built lazily, on first use.  ``start(problem, strategy)``
    begins a run, ``make_step(x)`` decides one control period and ``observe(x_next)``
    learns (:func:`verimpc.algorithms.loop.run_closed_loop`).
    """

    #: Overrides of ``MPCOptions()`` for the Monte Carlo NLPs (the campaign records them in
    #: its configuration).  ``accept_every=0``: no certificate question inside the solves, so
    #: every solve runs to Ipopt's own stop and an applied plan is (27) solved, not its first
    #: certified iterate.  The Monte Carlo compares the strategies' costs, and the first
    #: certified iterate is not the optimum: on seed 501 an Opt plan stopped at coverage
    #: 0.75 where the chance constraint's optimum sits at 0.5.  Over the 100-seed campaign
    #: (seeds 501-600, all 9 strategies, 2 workers, load 3-4, 2026-12-25) the in-solve
    #: question made Pessimism dearer by +1.31 (SE 0.93, paired; means 59.21 against 57.90)
    #: and Opt2 by +0.14 (SE 0.70), Opt2 - Pessimism -7.52 (SE 1.43) against -6.34 (SE 1.30),
    #: and saved no time: 393.7 s against 393 s of wall time, median solve per step
    #: (certificate questions included) Pessimism 55.0 against 46.3 ms, Opt2 67.2 against
    #: 47.2 ms.  ``mpc_options={"accept_every": 20}`` turns it on.
    DEFAULT_MPC: dict = {"accept_every": 0}
    DEFAULT_SURROGATE = {"gap_margin": 0.0}
    BOUNDS = ("sound", "authors")
    ACCEPTANCE = ("certified", "authors")
    STARTS = ("shifted", "last-move")

    def __init__(
        self,
        problem: CostAwareProblem,
        *,
        mpc_options: MPCOptions | dict | None = None,
        surrogate_options: dict | None = None,
        bounds: str = "sound",
        acceptance: str = "certified",
        start: str = "shifted",
    ) -> None:
        if bounds not in self.BOUNDS:
            raise ValueError(f"bounds must be one of {self.BOUNDS}, got {bounds!r}")
        if acceptance not in self.ACCEPTANCE:
            raise ValueError(f"acceptance must be one of {self.ACCEPTANCE}, got {acceptance!r}")
        if start not in self.STARTS:
            raise ValueError(f"start must be one of {self.STARTS}, got {start!r}")
        self.bounds = bounds
        self.acceptance = acceptance
        self.start_rule = start
        self.template = problem
        if isinstance(mpc_options, MPCOptions):
            self.options = mpc_options
        else:
            self.options = MPCOptions.from_any({**self.DEFAULT_MPC, **(mpc_options or {})})
        self.mpc_options = self.options.to_dict()
        self.surrogate_options = {**self.DEFAULT_SURROGATE, **problem.surrogate_options, **(surrogate_options or {})}
        self.cost = problem.mpc_cost if problem.mpc_cost is not None else InputForceCost(0.5)
        self._model = problem.disturbance_model()
        self._fields = list(problem.true_fields)
        self._surrogate: GPSurrogate | None = None
        self._gp_provider: Any = None
        self._anchor: AnchorFieldDisturbance | None = None
        self._mpcs: dict[tuple[str, str], ReachMPC] = {}
        self._table: TabulatedBounds | None = None
        self._run: _StrategyRunState | None = None
        self.build_time = 0.0

    def _provider(self, kind: str) -> Any:
        if kind == "gp":
            if self._surrogate is None:
                self._surrogate = GPSurrogate(self._model, _gp_domain(self.template), **self.surrogate_options)
                self._gp_provider = SampledGamma(self._surrogate) if self.bounds == "authors" else self._surrogate
            return self._gp_provider
        if self._anchor is None:
            # the NLP is shared by all seeds of the family; the weights are the current run's
            self._anchor = AnchorFieldDisturbance(self.template.true_fields, self.template.disturbance_inputs)
            self._anchor.set_fields(self._fields)
        return self._anchor

    def mpc(self, kind: str, rule: str) -> ReachMPC:
        """The NLP of ``kind`` ("gp"/"true") with target rule ``rule`` ("final"/"any")."""
        key = (kind, rule)
        if key not in self._mpcs:
            t0 = time.perf_counter()
            prob = self.template
            guesses = prob.initial_guesses or [np.tile(prob.input_box.center, (prob.D, 1))]
            options: dict[str, Any] = dict(
                D=prob.D,
                h=prob.h,
                substeps=prob.substeps,
                input_box=prob.input_box,
                target_set=prob.goal_set,
                unsafe_sets=prob.unsafe_sets,
                cost=self.cost,
                terminal=rule,
                initial_guesses=list(guesses),
                name=f"{kind}_{rule}",
            )
            if kind == "gp":
                options.update(beta=(0.0, float(prob.beta_max)), min_probability=0.0)
            else:
                options.update(beta=0.0)
            self._mpcs[key] = ReachMPC(prob.system, self._provider(kind), options=self.options, **options)
            self.build_time += time.perf_counter() - t0
        return self._mpcs[key]

    def sound_table(self, model: DisturbanceModel) -> TabulatedBounds:
        """The tabulated sound bounds of ``model`` over the problem's ``gp_domain``, kept
        for the run (its tables follow the model's data; a new model gets new tables)."""
        if self._table is None or self._table.model is not model:
            self._table = TabulatedBounds(model, _gp_domain(self.template))
        return self._table

    def true_field_bounds(self) -> WBounds:
        """The current run's true field at the box centre (the certificate of "Best")."""
        return self._provider("true").w_bounds()

    def certificate_bounds(self, strategy: Strategy, model: DisturbanceModel, result: Any) -> WBounds:
        """The numpy disturbance bounds a plan of ``strategy`` is certified with."""
        if strategy.kind != "gp":
            return self.true_field_bounds()
        b_lo, b_hi = max(float(result.beta_lo), 0.0), max(float(result.beta_hi), 0.0)
        if self.bounds == "authors":
            return sampled_gamma_bounds(model, b_lo, b_hi)
        return self.sound_table(model).w_bounds(beta_lo=b_lo, beta_hi=b_hi)

    def refresh(self, problem: CostAwareProblem, model: Any) -> None:
        """Point the NLPs at this run's data (its GP model and its true wind) — call once
        per run before solving."""
        self._model = model
        self._fields = list(problem.true_fields)
        if self._surrogate is not None:
            self._surrogate.rebind(model)
        if self._anchor is not None:
            self._anchor.set_fields(problem.true_fields)
        for mpc in self._mpcs.values():
            mpc.reset()

    # ------------------------------------------------------------------ a run
    def start(
        self,
        problem: CostAwareProblem,
        strategy: Strategy,
        verify: bool = True,
        keep_plans: bool = False,
        step_budget: float | None = None,
        step_iterations: int | None = None,
    ) -> None:
        """Begin a run of ``strategy`` on ``problem`` (fresh GP data, no stored plan);
        ``step_budget``, ``step_iterations``: see :func:`run_strategy`."""
        budget = step_budget_seconds(step_budget, self.options)
        iterations = step_iteration_budget(step_iterations, step_budget, self.options)
        model = problem.disturbance_model()
        self.refresh(problem, model)
        self._run = _StrategyRunState(problem, strategy, model, bool(verify), bool(keep_plans))
        self._run.step_budget = budget
        self._run.step_iterations = iterations

    def make_step(self, x: np.ndarray) -> StrategyStep:
        """Solve (27) from the true state ``x``, certify, and pick the move to apply: the
        first move of the new plan if accepted, else the next move of the stored plan
        (``control`` None when none is left)."""
        t0 = time.perf_counter()
        run = self._run
        if run is None:
            raise RuntimeError("call start(problem, strategy) before make_step / observe")
        problem, strat, k = run.problem, run.strategy, run.k
        rule = "final" if (k == 0 or problem.goal_relaxation == "paper") else "any"
        key = (strat.kind, rule)
        mpc = self.mpc(*key)
        box0 = problem.state_box(x)
        warm = None
        kwargs: dict[str, Any] = {}
        if self.start_rule == "last-move":
            last = run.last_move
            if last is None:
                box = problem.input_box
                last = np.clip(np.asarray(AUTHORS_LAST_MOVE[: box.n], dtype=float), box.lower, box.upper)
            warm = np.tile(np.asarray(last, dtype=float), (problem.D, 1))
            kwargs["max_attempts"] = 1
            if strat.kind == "gp":
                kwargs["beta_start"] = run.last_betas
        elif run.plan and run.plan_from != key:
            # the stored plan is not this NLP's last solution: start from its remaining moves
            rest = np.asarray(run.plan, dtype=float)
            warm = np.vstack([rest, np.repeat(rest[-1:], problem.D - len(rest), axis=0)])
        elif not run.plan:
            mpc.reset()
        if strat.kind == "gp":
            kwargs.update(
                beta_bounds=(strat.beta_min, strat.beta_max),
                min_probability=0.0 if strat.min_probability is None else strat.min_probability,
            )
        if self.acceptance == "certified" and run.verify and mpc.options.accept_every > 0:
            # the certificate is asked inside the solve too (MPCOptions.accept_every): a
            # solve stops at its first certified plan instead of running to max_iter
            def certified(inputs: np.ndarray, betas: tuple) -> bool:
                plan = SimpleNamespace(inputs=inputs, beta_lo=betas[0], beta_hi=betas[1])
                return bool(np.all(np.isfinite(inputs))) and self._certified(box0, plan, rule)

            kwargs.update(accept=certified, accept_betas=True)
        budget, clock = run.step_budget, time.perf_counter
        if run.step_iterations is not None:  # (counted in Ipopt iterations: deterministic)
            budget, clock = float(run.step_iterations), run.clock
        if budget is not None:  # real-time mode (ReachMPC.solve's deadline, on ``clock``)
            kwargs["deadline"] = clock() + budget
        mpc.clock = clock
        try:
            res = mpc.solve(box0, warm_start=warm, **kwargs)
            in_time = budget is None or clock() < kwargs["deadline"]
            ok = self._acceptable(res, box0, rule)
            if (
                not ok
                and in_time
                and not run.plan
                and mpc.options.hessian != "limited-memory"
                and self.acceptance != "authors"
            ):
                # nothing stored to fall back on (the run would end): one more try with the
                # quasi-Newton Hessian, which finds plans from cold starts where the exact-Hessian
                # path does not (the first step of 16 of 900 Monte Carlo runs)
                retry = mpc.solve(box0, warm_start=warm, hessian="limited-memory", **kwargs)
                retry.wall_time += res.wall_time
                res, ok = retry, self._acceptable(retry, box0, rule)
        finally:
            mpc.clock = time.perf_counter
        if ok:
            run.plan = [u.copy() for u in res.inputs]
            run.plan_betas = (float(res.beta_lo), float(res.beta_hi))
            # the NLP's own warm start (its last solution shifted, with multipliers) is
            # the stored plan only when that solve converged (or was cut by its deadline,
            # which keeps the cut point as the warm start: ReachMPC.solve)
            run.plan_from = key if (res.success or res.status == MPCStatus.DEADLINE) else None
            if run.keep_plans:
                run.plans.append({"step": k, "inputs": res.inputs.copy(), "tube": res.tube})
        else:
            run.plan_from = None
        control = run.plan.pop(0) if run.plan else None
        if control is not None:
            run.last_move, run.last_betas = np.array(control, dtype=float), run.plan_betas
        cost = float(problem.move_cost(control)) if control is not None else 0.0
        return StrategyStep(
            k=k,
            rule=rule,
            result=res,
            accepted=bool(ok),
            control=control,
            cost=cost,
            step_time=time.perf_counter() - t0,
        )

    def _acceptable(self, res: MPCResult, box0: Any, rule: str) -> bool:
        """Whatever the solver returned, only the independent check decides (with
        ``verify``); without it, a converged or feasible solve.  With
        ``acceptance="authors"``: the exit flag alone (``>= 0``)."""
        run = self._run
        assert run is not None
        if self.acceptance == "authors":
            return exit_flag(res) >= 0
        if run.verify:
            return bool(np.all(np.isfinite(res.inputs))) and self._certified(box0, res, rule)
        return bool(res.success or res.feasible)

    def _certified(self, box0: Any, res: Any, rule: str) -> bool:
        """:func:`_certify` of a plan (``res.inputs``, ``res.beta_lo``, ``res.beta_hi``),
        remembered for the last plan asked (the in-solve question and the acceptance)."""
        run = self._run
        assert run is not None
        key = (
            np.asarray(res.inputs, dtype=float).tobytes(),
            float(res.beta_lo),
            float(res.beta_hi),
            np.asarray(box0.lower).tobytes(),
            np.asarray(box0.upper).tobytes(),
            rule,
            run.k,
        )
        if run.last_certificate is not None and run.last_certificate[0] == key:
            return run.last_certificate[1]
        verdict = bool(_certify(run.problem, run.strategy, run.model, self, box0, res, rule))
        run.last_certificate = (key, verdict)
        return verdict

    def observe(self, x_next: np.ndarray) -> None:
        """Observe the disturbance at the state reached."""
        run = self._run
        if run is None:
            raise RuntimeError("call start(problem, strategy) before make_step / observe")
        run.model.observe(*run.problem.observe(x_next))
        run.k += 1


def _certify(
    problem: CostAwareProblem,
    strategy: Strategy,
    model: Any,
    controller: CostAwareController,
    box0: Any,
    res: Any,
    rule: str,
) -> bool:
    """The independent acceptance test of a plan: its tube re-integrated with sound GP
    bounds at the plan's own betas meets the target rule (:func:`verify_plan`), and those
    betas satisfy the bounds and the chance constraint of (27) (checked here in numpy, not
    trusted from the NLP)."""
    w_bounds: WBounds
    if strategy.kind == "gp":
        b_lo, b_hi = float(res.beta_lo), float(res.beta_hi)
        tol = 1e-9
        if not (
            np.isfinite(b_lo)
            and np.isfinite(b_hi)
            and strategy.beta_min - tol <= b_lo <= strategy.beta_max + tol
            and strategy.beta_min - tol <= b_hi <= strategy.beta_max + tol
        ):
            return False
        if strategy.min_probability is not None and not (
            float(coverage_probability(max(b_lo, 0.0), max(b_hi, 0.0))) >= strategy.min_probability - 1e-7
        ):
            return False
    w_bounds = controller.certificate_bounds(strategy, model, res)
    cert = verify_plan(
        problem.system,
        box0,
        res.inputs,
        h=problem.h,
        substeps=problem.substeps,
        w_bounds=w_bounds,
        target_set=problem.goal_set,
        unsafe_sets=problem.unsafe_sets,
        input_box=problem.input_box,
        target_rule=rule,
    )
    return cert.success


def run_strategy(
    problem: CostAwareProblem,
    strategy: Strategy | str,
    *,
    controller: CostAwareController | None = None,
    verify: bool = True,
    max_steps: int | None = None,
    samples_per_step: int = 11,
    keep_plans: bool = False,
    step_budget: float | None = None,
    step_iterations: int | None = None,
) -> StrategyRun:
    """Run one strategy in closed loop on ``problem`` (see the module docstring).

    Parameters
    ----------
    problem : CostAwareProblem
    strategy : Strategy or name in :data:`STRATEGIES`
    controller : CostAwareController, optional
        Reuse NLPs across runs (built on first use otherwise).
    verify : bool
        Re-check every accepted plan's tube independently (default True).
    max_steps : int, optional
        Override of ``problem.max_steps``.
    samples_per_step : int
        Fine trajectory samples per control period.
    keep_plans : bool
        Keep every accepted plan's inputs and tube (for plots).
    step_budget : float, optional
        Real-time mode: the solver time (s) of each control period (``ReachMPC.solve``'s
        ``deadline``: the best plan by then, certified as always; no cold-start retry
        after it).  The run then depends on the machine's speed and load.  None: no limit.
    step_iterations : int, optional
        Deterministic real-time mode: the budget of each control period in Ipopt
        iterations (the starting point included) instead of seconds, on a
        :class:`~verimpc.mpc.solvers.IterationClock`; the same seed gives the same run on
        any machine.  Not together with ``step_budget``.

    Returns
    -------
    StrategyRun
    """
    if isinstance(strategy, str) and strategy not in STRATEGIES:
        raise ValueError(f"strategy must be a Strategy or one of {list(STRATEGIES)}, got {strategy!r}")
    strat = STRATEGIES[strategy] if isinstance(strategy, str) else strategy
    if not isinstance(strat, Strategy):
        raise TypeError("strategy must be a Strategy or a name in STRATEGIES")
    if not isinstance(problem, CostAwareProblem):
        raise TypeError("problem must be a CostAwareProblem")
    limit = problem.max_steps if max_steps is None else int(max_steps)
    ctrl = controller or CostAwareController(problem)
    with single_threaded_blas():
        start = time.perf_counter()
        ctrl.start(problem, strat, verify, keep_plans, step_budget, step_iterations)
        trace = run_closed_loop(ctrl, problem, limit, samples_per_step=samples_per_step)
    steps = [r for r in trace.records if r.control is not None]
    if trace.reached:
        status, message = StrategyRunStatus.REACHED_GOAL, f"{strat.name} reached the goal after {trace.steps} steps"
    elif trace.stopped:
        status = StrategyRunStatus.INFEASIBLE
        message = f"{strat.name}: no acceptable plan and no stored move left at step {trace.steps}"
    else:
        status = StrategyRunStatus.MAX_STEPS
        message = f"{strat.name}: goal not reached within {limit} steps; raise max_steps"
    solved = trace.records
    return StrategyRun(
        strategy=strat.name,
        seed=problem.seed,
        success=bool(trace.reached),
        status=status,
        message=message,
        cost=float(sum(r.cost for r in steps)),
        steps=trace.steps,
        reached=bool(trace.reached),
        solve_times=[r.result.wall_time for r in solved],
        statuses=[r.result.status for r in solved],
        solver_statuses=[r.result.solver_status for r in solved],
        accepted=[r.accepted for r in solved],
        betas=[(r.result.beta_lo, r.result.beta_hi) for r in solved if r.accepted],
        step_costs=[r.cost for r in steps],
        states=trace.states,
        trajectory=trace.trajectory,
        trajectory_times=trace.trajectory_times,
        wall_time=time.perf_counter() - start,
        plans=ctrl._run.plans if ctrl._run is not None else [],
        results=[r.result for r in solved],
    )


def run_pessimistic(problem: CostAwareProblem, **options: Any) -> StrategyRun:
    """Algorithm 2: ``beta_lo = beta_hi = beta_MAX``."""
    return run_strategy(problem, Strategy("Pessimism", "gp", problem.beta_max, problem.beta_max, None), **options)


def run_optimistic(
    problem: CostAwareProblem,
    *,
    min_probability: float = 0.2,
    beta_min: float = 0.0,
    name: str | None = None,
    **options: Any,
) -> StrategyRun:
    """Algorithm 3: ``beta_lo, beta_hi in [beta_min, beta_MAX]`` with ``P >= 1 - eta_o``."""
    strat = Strategy(name or f"Opt(1-eta_o={min_probability:g})", "gp", beta_min, problem.beta_max, min_probability)
    return run_strategy(problem, strat, **options)


def run_true_model(problem: CostAwareProblem, **options: Any) -> StrategyRun:
    """The "Best" baseline: receding-horizon MPC with the true disturbance."""
    return run_strategy(problem, STRATEGIES["Best"], **options)
