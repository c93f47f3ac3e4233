"""NLP solver back ends of the reachable-set MPC: Ipopt (default) and SQP.

Both take the functions of :meth:`verimpc.mpc.assembly.BlockNLP.build` (objective and
constraints plus the block-assembled exact gradient, Jacobian and Hessian), so the
solver never differentiates the NLP itself.  :class:`NLPSolver` runs one attempt from a
given primal (and optionally dual) start and returns a :class:`SolverOutput`.

What was measured (this 2-core machine, shared; boat explore NLP with the GP surrogate,
290 variables and 518 constraints): Ipopt with the exact sparse Hessian needs 20-50
iterations from a good start, at about 3 ms of CPU per iteration with compiled
functions (1 ms of function evaluations, 2 ms in MUMPS and the barrier update).
``sqpmethod`` with ``qrqp`` took 35 s for 60 iterations from a cold start (its active-set
QP on the regularised, indefinite Hessian), and with ``osqp`` it diverged from two of
five starts; on the smaller constant-disturbance boat NLP, 20 SQP iterations took
0.55 s (``osqp``), 1.1 s (``proxqp``) and 1.8 s (``daqp``) against 0.3 s for a full
Ipopt solve, while 3 ``qrqp`` iterations (the real-time preset) gave a certified plan in
0.13 s.  ``fatrop`` needs a stage-wise OCP structure, which the per-move disturbance
boxes and hulls (coupling all integration points of a move) do not have.  Ipopt is the
default; ``solver="sqp"`` (:meth:`verimpc.mpc.MPCOptions.real_time`: a bounded number of
SQP iterations from the shifted previous solution) is kept as an option.  In closed loop
(the boat's Algorithm 1, 12 steps, ``real_time(3)``) it took 21 SQP iterations per control
step, but 3-10 s per step on the loaded machine (each ``qrqp`` QP on the 290-variable
explore NLP takes 0.1-0.5 s), and the boat never reached its goal (Ipopt: 7 steps).
Ipopt's own options were tried on the closed loops too: ``mu_strategy="monotone"``
(``mu_init=1e-2``) lost the boat its goal within 12 steps; a 30-iteration budget too, and
40 for the explore MPC reached it after 10 steps instead of 7; on the multirotor Monte
Carlo, ``tol=1e-4``, the monotone barrier and primal-dual warm starts changed the 6-11
iterations of a warm solve by less than the noise.  Whatever a
solver returns, a plan is used only once :func:`verimpc.mpc.verify_plan` certifies it.

Why the wind multirotor's multiple-shooting NLPs ran to the iteration limit (issue 13):
Ipopt does not converge on them (nor on the single-shooting ones: both formulations end
100 iterations of the step-0 explore NLP with ``inf_pr`` near 1e-2 and the barrier
parameter stuck near 0.04; the inputs swing across their whole range from one iteration
to the next, and the velocities at the move boundaries by 3-6 m/s).  Neither scaling
(``nlp_scaling_method``, ``nlp_scaling_max_gradient``), the barrier (``mu_strategy``,
``mu_oracle``), ``recalc_y``, ``alpha_for_y``, ``corrector_type``, penalty pinning, the
limited-memory Hessian nor larger smoothing made it converge.  Single shooting got away
with it because every iterate is a plan, so the monitor saw feasible plans and stopped on
stagnation; a multiple-shooting iterate is a plan only after re-integration, most are
not feasible ones, and the monitor counted only feasible iterates towards ``patience``.
And the NLP is more conservative than the certificate: plans with NLP violations of 0.1-0.7
certify (14 of 21 iterates sampled every 5 iterations of that explore NLP).  Hence the
monitor's rules (:class:`IterationMonitor`): patience over all iterations since the best
feasible plan (``MPCOptions.stagnation``), the in-solve certificate every
``accept_every`` iterations (``accept``), and one-sided judging of equality-pinned
disturbance boxes (``MultipleShootingNLP.judge_lbg``).  Measured over 10 closed-loop steps
of the wind multirotor: 18 of 20 goal solves and 10 of 10 explore solves had run to the
100-iteration limit; afterwards 5 of 21 goal solves did, and 9 of 10 explore solves
stopped at their first certified plan after 20 iterations (one stagnated after 14).  Where the CPU time of an iteration
goes (step-0 explore NLP, 530 variables, 652 constraints, ``print_timing_statistics``):
0.9 ms NLP functions, about 2 ms MUMPS (the KKT solves, with inertia corrections), 0.5 ms
the rest of Ipopt, and 1.5 ms the monitor's judgement (re-integration and NLP evaluation).

Lazy judging (``MPCOptions.judge_every``, default 10): the monitor keeps each iterate and
judges them ``judge_every`` at a time, in order, before every in-solve question and when a
solve ends without converging (:meth:`IterationMonitor.finish`), so the best plan, the
stagnation stop (its iteration) and the questions are those of judging every iterate at
once; only a converged solve is no longer judged.  On the multirotor Monte Carlo (a quiet
machine, 28 warm solves replayed without the monitor: 1.9 ms per Ipopt iteration of which
0.6 ms functions; with it 0.8 ms more per iteration) most solves converge in 3-12
iterations; over seeds 501-510 x 9 strategies (load 3-5) it cut the campaign's wall time by
4 % and the median solve of Pessimism from 82 to 71 ms, Opt2 from 55 to 49 ms, with
identical costs in all 90 runs.  The Monte Carlo solves also ask the plan's certificate
inside the solve (:class:`verimpc.algorithms.strategies.CostAwareController`); both
together: 101.8 s -> 80.6 s (seeds 501-510, 90 runs) and 230 s -> 163 s (seeds 511-530, 180
runs, load 4-5) with the paired mean cost difference +0.58 +- 0.80 (standard error, 180
runs; per strategy within 1.5 standard errors), all runs reaching the goal; over the full
campaign (seeds 501-600) the in-solve certificate saved no time and made Pessimism dearer
(+1.31, SE 0.93), so the Monte Carlo leaves it off by default
(:attr:`verimpc.algorithms.strategies.CostAwareController.DEFAULT_MPC`).  Ipopt options
tried on the 28 replayed solves (total time, iterations, converged): ``mu_oracle`` loqo
or probing (+50 % time, 40 % more iterations), ``min_refinement_steps=0`` (twice the
iterations), ``quality_function_max_section_steps=3``, ``mumps_pivtol=1e-8``,
``nlp_scaling_method="none"``, no MUMPS scaling and a larger first Hessian perturbation
(all within the noise), ``mehrotra_algorithm`` (4x slower); on 86 replayed Monte Carlo solves
``linear_solver="spral"`` took 3 times as long as MUMPS (HSL's ``ma27`` is not in the wheel).
``mumps_pivot_order=0`` (AMD instead of MUMPS's automatic AMF) makes an iteration 5-16 %
cheaper (``benchmarks/bench_ipopt_replay.py``) and a campaign about 13 % faster, but changes
the iterates, so every campaign record, and the wind multirotor's Algorithm 1 reaches its goal
after 18 steps instead of 15; it is not the default (docs/concepts/mpc.md, "Where an Ipopt
iteration goes").

Deadlines (:meth:`verimpc.mpc.ReachMPC.solve`'s ``deadline``, the real-time mode of
:func:`verimpc.algorithms.run_algorithm1`'s ``step_budget``): the monitor stops Ipopt at its
first callback past the deadline, after judging the waiting iterates, so the best plan of the
attempt is returned (status ``"Deadline_Reached"``).  The stop comes within one iteration of the
deadline (2-5 ms on these NLPs); a solve whose deadline has already passed still makes its
first callback, i.e. returns its (judged) starting point.  A deadline can also be read on an
:class:`IterationClock` (the closed loops' ``step_iterations``): the same stop after a number of
iterations shared by the solves of a period, which makes a budgeted run reproducible.

The monitor takes Ipopt's callback through raw buffers (:meth:`IterationMonitor.eval_buffer`):
the DM entry point (:meth:`IterationMonitor.eval`, still used by direct calls) wrapped the six
inputs as DMs and converted them back, about 0.3 ms per iteration (``benchmarks/bench_monitor.py``
runs both side by side; same iterates and decisions).
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, field

import casadi as ca
import numpy as np

from .authors import quiet_stdout
from .formulation import NumericFunction
from .options import MPCOptions

__all__ = ["NLPSolver", "SolverOutput", "CONVERGED_STATUSES", "IterationMonitor", "IterationClock"]

log = logging.getLogger("verimpc.mpc")

#: Statuses that count as converged (still subject to verification): Ipopt's two success
#: statuses, sqpmethod's ``"Solve_Succeeded"``, and ``"Feasible_Stagnated"`` (the iteration
#: monitor stopped Ipopt at a feasible iterate whose objective no longer improved).
CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Feasible_Stagnated")


@dataclass
class SolverOutput:
    """One solver attempt.

    Attributes
    ----------
    x, lam_x, lam_g : ndarray
        Primal point and multipliers returned (the best feasible iterate when the
        monitor stopped the solver).
    status : str
    iterations : int
    solve_time : float
    stats : dict
        Timings of the function evaluations (``t_wall_nlp_*``) and call counts.
    """

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    status: str
    iterations: int
    solve_time: float
    stats: dict = field(default_factory=dict)

    @property
    def converged(self) -> bool:
        return self.status in CONVERGED_STATUSES


class IterationClock:
    """A deterministic clock for deadlines: it reads how many Ipopt iterations (callbacks of
    the iteration monitor, the starting point included) the solves that share it have made.

    A closed loop's iteration budget (``step_iterations`` of
    :func:`verimpc.algorithms.run_algorithm1` and :func:`verimpc.algorithms.run_strategy`)
    gives the solves of a control period deadlines on this clock instead of
    ``time.perf_counter``: the same machinery (:attr:`IterationMonitor.deadline`), but a run
    no longer depends on the machine's speed and load, so the same seed gives the same run."""

    def __init__(self) -> None:
        self.count = 0

    def __call__(self) -> float:
        return float(self.count)

    def tick(self) -> None:
        """One iteration made (the monitor calls it at each callback)."""
        self.count += 1


class IterationMonitor(ca.Callback):
    """Ipopt iteration callback: remembers the best *feasible* iterate and asks Ipopt to
    stop once the objective of feasible iterates has stagnated for ``patience``
    iterations (a relative improvement below ``rel_tol``).

    The tight decomposition functions are only piecewise smooth, so Ipopt often reaches
    a feasible near-optimal point quickly and then chatters without meeting its dual
    tolerance; since every plan is certified afterwards, the best feasible iterate is
    what we want."""

    def __init__(self, name: str, nx: int, ng: int, patience: int, rel_tol: float, feas_tol: float) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.patience, self.rel_tol, self.feas_tol = int(patience), float(rel_tol), float(feas_tol)
        self.bounds: tuple | None = None
        #: optional ``check(x) -> (violation, objective, point)`` replacing the iterate's own
        #: violation and objective (multiple shooting: the iterate with its tube re-integrated);
        #: it runs only on iterates whose own violation is at most ``prefilter`` (default: all
        #: of them; on the boat, iterates far from the lifted constraints still carried the
        #: plans that reached the goal, and a 1e-2 filter lost them)
        self.check = None
        self.prefilter = np.inf
        #: optional ``accept(point) -> bool`` (e.g. "the plan's certificate passes"), asked
        #: every ``accept_every`` iterations about the best feasible plan so far (else the
        #: current iterate's plan); a plan it accepts stops the solver (``accepted``)
        self.accept = None
        self.accept_every = 0
        #: count every iteration since the last improvement (``MPCOptions.stagnation =
        #: "iterations"``), not only the feasible ones
        self.count_all = False
        #: judge the iterates lazily, ``judge_every`` at a time (``MPCOptions.judge_every``;
        #: 1: every iterate when it arrives); see :meth:`finish`
        self.judge_every = 1
        #: optional wall-clock deadline (a ``time.perf_counter()`` value): the first callback
        #: after it judges the waiting iterates and stops the solver (``timed_out``), so a
        #: solve returns its best plan so far within about one iteration of the deadline
        self.deadline: float | None = None
        #: what the deadline is read on: ``time.perf_counter`` (seconds) or an
        #: :class:`IterationClock` (iterations; the monitor advances it at every callback)
        self.clock: Callable[[], float] = time.perf_counter
        self.reset()
        self.construct(name, {})

    def reset(self) -> None:
        self.best_x: np.ndarray | None = None
        self.best_f = np.inf
        self.since = 0
        self.stopped = False
        self.accepted = False
        self.timed_out = False
        self.iterations = 0
        self.judged = 0
        self.accept_time = 0.0
        self._asked: bytes | None = None
        self._pending: list[tuple[int, np.ndarray, float, float]] = []
        #: the callback (1 = Ipopt's iteration 0) whose iterate triggered the stop
        self.stop_call: int | None = None

    def get_n_in(self):
        return ca.nlpsol_n_out()

    def get_n_out(self):
        return 1

    def get_name_in(self, i):
        return ca.nlpsol_out(i)

    def get_name_out(self, i):
        return "ret"

    def get_sparsity_in(self, i):
        name = ca.nlpsol_out(i)
        if name == "f":
            return ca.Sparsity.scalar()
        if name in ("x", "lam_x"):
            return ca.Sparsity.dense(self.nx)
        if name in ("g", "lam_g"):
            return ca.Sparsity.dense(self.ng)
        return ca.Sparsity(0, 0)

    def has_eval_buffer(self) -> bool:
        # Ipopt calls the monitor through raw buffers (:meth:`eval_buffer`): wrapping its
        # six inputs as DMs and converting them back cost about 0.2 ms per iteration, a
        # tenth of a warm Monte Carlo solve
        return True

    def eval_buffer(self, arg, res) -> int:
        """The solver's entry point: ``arg`` are read-only buffers of the iterate (``x``,
        ``f``, ``g``, ``lam_x``, ``lam_g``, ``lam_p``), ``res[0]`` the buffer of the return
        flag (1: stop the solver).  Same decisions as :meth:`eval`."""
        g_buf = arg[2]
        stop = self.observe(
            np.frombuffer(arg[0], dtype=float).copy(),
            float(np.frombuffer(arg[1], dtype=float)[0]),
            lambda: np.frombuffer(g_buf, dtype=float),
        )
        np.frombuffer(res[0], dtype=float)[0] = float(stop)
        return 0

    def eval(self, arg):
        """The same as :meth:`eval_buffer` on DM inputs (a direct ``monitor(...)`` call)."""
        g_dm = arg[2]
        return [int(self.observe(np.array(arg[0]).reshape(-1), float(arg[1]), lambda: np.array(g_dm).reshape(-1)))]

    def observe(self, x: np.ndarray, f: float, g: Callable[[], np.ndarray]) -> bool:
        """One iterate: its point ``x`` (n_x,) (kept, not copied), objective ``f`` and a
        getter of its constraints ``g`` (n_g,) (read only when the iterate's own violation
        is needed).  Returns whether the solver should stop."""
        self.iterations += 1
        viol = 0.0  # (replaced by the check's own judgement when every iterate is checked)
        if self.check is None or np.isfinite(self.prefilter):
            gk = g()
            if self.bounds is None:
                raise RuntimeError("IterationMonitor.bounds must be set before a solve")
            lbx, ubx, lbg, ubg = self.bounds
            viol = max(
                0.0,
                float(np.max(lbx - x, initial=0.0)),
                float(np.max(x - ubx, initial=0.0)),
                float(np.max(lbg - gk, initial=0.0)),
                float(np.max(gk - ubg, initial=0.0)),
            )
        self._pending.append((self.iterations, x, f, viol))
        clock = self.clock
        if isinstance(clock, IterationClock):
            clock.tick()
        if self.deadline is not None and clock() >= self.deadline:
            # out of time: the best plan among the iterates so far is the answer
            if not self._judge_pending():
                self.stopped, self.timed_out, self.stop_call = True, True, self.iterations
            return True
        accept = self.accept
        ask = accept is not None and self.accept_every and self.iterations % self.accept_every == 0
        if (ask or len(self._pending) >= max(1, self.judge_every)) and self._judge_pending():
            return True
        if ask and accept is not None:
            cand = self.best_x if self.best_x is not None else x
            key = cand.tobytes()
            if np.all(np.isfinite(cand)) and key != self._asked:  # (the same plan is asked once)
                self._asked = key
                t0 = time.perf_counter()
                ok = accept(cand)
                self.accept_time += time.perf_counter() - t0
                if ok:
                    self.best_x, self.accepted, self.stopped = cand.copy(), True, True
                    self.stop_call = self.iterations
                    return True
        return False

    def _judge_pending(self) -> bool:
        """Judge the waiting iterates in the order they came (what :meth:`eval` did for
        each iterate before ``judge_every``); True when one of them triggered the
        stagnation stop (the later ones are then dropped, as an eager monitor would never
        have seen them)."""
        pending, self._pending = self._pending, []
        for call, x, f, viol in pending:
            if self.check is not None and viol <= self.prefilter:
                viol, f, x = self.check(x)
                self.judged += 1
            feasible = viol <= self.feas_tol and np.isfinite(f)  # only feasible iterates count
            if feasible:
                if f < self.best_f - self.rel_tol * (abs(self.best_f) + 1.0) or self.best_x is None:
                    self.since = 0
                else:
                    self.since += 1
                if f < self.best_f:
                    self.best_f, self.best_x = f, x.copy()
            elif self.count_all and self.best_x is not None:
                self.since += 1  # an infeasible iterate is no progress either
            if self.best_x is not None and self.since >= self.patience:
                self.stopped, self.stop_call = True, call
                return True
        return False

    def finish(self, converged: bool) -> None:
        """After the solver returned: judge the iterates still waiting, unless the solver
        converged (then its own point is the answer and the waiting iterates would only
        matter if the monitor had stopped on one of them; with ``judge_every = 1`` none
        wait).  A solve that did not converge is judged completely, so its best plan and a
        stagnation stop are exactly those of an eager monitor."""
        if converged:
            self._pending = []
        elif self._pending:
            self._judge_pending()


def _quiet_qp(options: MPCOptions, name: str) -> contextlib.AbstractContextManager:
    """:func:`~verimpc.mpc.authors.quiet_stdout` around ``sqpmethod`` with qpOASES, which
    prints a licence banner per instance whatever its ``printLevel``; nothing otherwise."""
    if options.solver == "sqp" and options.qpsol == "qpoases":
        return quiet_stdout(f"{name} (qpoases)")
    return contextlib.nullcontext()


def ipopt_options(options: MPCOptions, max_iter: int | None = None) -> dict:
    """The Ipopt settings of :class:`MPCOptions` (tolerances as in the first formulation:
    every plan is certified afterwards, so an acceptable point is good enough)."""
    opts = {
        "print_time": False,
        "error_on_fail": False,
        "ipopt.print_level": 5 if options.verbose else 0,
        "ipopt.sb": "yes",
        "ipopt.max_iter": int(options.max_iter if max_iter is None else max_iter),
        "ipopt.tol": 1e-6,
        "ipopt.constr_viol_tol": 1e-6,
        "ipopt.acceptable_tol": 1e-2,
        "ipopt.acceptable_iter": 4,
        "ipopt.acceptable_constr_viol_tol": 1e-4,
        "ipopt.acceptable_dual_inf_tol": 1e2,
        "ipopt.acceptable_compl_inf_tol": 1e-2,
        "ipopt.acceptable_obj_change_tol": 1e-4,
        "ipopt.bound_relax_factor": 0.0,
        "ipopt.hessian_approximation": options.hessian,
        "ipopt.mu_strategy": "adaptive",
    }
    if options.max_wall_time is not None:
        opts["ipopt.max_wall_time"] = float(options.max_wall_time)
    return opts


class NLPSolver:
    """A solver for the NLP functions of :meth:`BlockNLP.build` (or a plain CasADi NLP).

    Parameters
    ----------
    functions : dict
        ``"nlp"`` and, for the block-assembled NLP, ``"grad_f"``, ``"jac_g"``,
        ``"hess_lag"``, ``"hess_lag_full"``, ``"jac_fg"``; or ``{"nlp": {"x", "p", "f",
        "g"}}`` (CasADi differentiates it).
    n_x, n_g : int
    options : MPCOptions
    name : str
    """

    def __init__(self, functions: dict, n_x: int, n_g: int, options: MPCOptions, name: str) -> None:
        self.options, self.name = options, name
        self.n_x, self.n_g = int(n_x), int(n_g)
        nlp = functions["nlp"]
        custom = isinstance(nlp, ca.Function)
        self.monitor: IterationMonitor | None = None
        self._warm: ca.Function | None = None
        self._numeric: dict[int, NumericFunction] = {}  # the Ipopt solvers' buffered calls
        if options.derivatives == "finite-difference":
            from .authors import finite_difference_functions

            functions = {**functions, **finite_difference_functions(nlp)}
        self.fd_callback = functions.get("fd_callback")  # alive while the solver is
        if options.solver == "ipopt":
            opts = ipopt_options(options)
            if custom:
                opts.update(grad_f=functions["grad_f"], jac_g=functions["jac_g"])
                if options.hessian == "exact":
                    opts["hess_lag"] = functions["hess_lag"]
                opts.update(calc_lam_p=False)
            if options.monitor:
                self.monitor = IterationMonitor(
                    f"{name}_monitor", self.n_x, self.n_g, options.patience, 1e-3, options.monitor_tol
                )
                self.monitor.count_all = options.stagnation == "iterations"
                self.monitor.judge_every = int(options.judge_every)
                opts["iteration_callback"] = self.monitor
                opts["iteration_callback_ignore_errors"] = False
            opts.update(options.solver_options)
            self._cold = ca.nlpsol(name, "ipopt", nlp, opts)
            warm = {
                **opts,
                "ipopt.warm_start_init_point": "yes",
                "ipopt.warm_start_bound_push": 1e-6,
                "ipopt.warm_start_mult_bound_push": 1e-6,
                "ipopt.mu_init": 1e-3,
            }
            warm.update(options.solver_options)
            if options.warm_start == "primal-dual":
                self._warm = ca.nlpsol(f"{name}_warm", "ipopt", nlp, warm)
        else:
            qp_opts: dict = {"error_on_fail": False}
            if options.qpsol == "qrqp":
                qp_opts.update(print_iter=False, print_header=False, print_info=False)
            elif options.qpsol == "qpoases":
                qp_opts.update(printLevel="none")
            elif options.qpsol == "osqp":
                qp_opts["osqp"] = {"verbose": False, "eps_abs": 1e-6, "eps_rel": 1e-6}
            opts = {
                "print_time": False,
                "error_on_fail": False,
                "print_header": False,
                "print_iteration": options.verbose,
                "print_status": False,
                "max_iter": int(options.max_iter),
                "qpsol": options.qpsol,
                "qpsol_options": qp_opts,
                "convexify_strategy": "regularize",
                "tol_pr": 1e-6,
                "tol_du": 1e-4,
            }
            if custom:
                opts.update(hess_lag=functions["hess_lag_full"], jac_fg=functions["jac_fg"], calc_lam_p=False)
            if options.hessian != "exact":
                opts["hessian_approximation"] = "limited-memory"
                opts.pop("hess_lag", None)
            opts.update(options.solver_options)
            with _quiet_qp(options, name):
                self._cold = ca.nlpsol(name, "sqpmethod", nlp, opts)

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
        check=None,
        accept=None,
        deadline: float | None = None,
        clock: Callable[[], float] | None = None,
    ) -> SolverOutput:
        """One attempt from ``x0`` (and the multipliers, if given and warm starts of the
        duals are on); ``check`` is the monitor's feasibility test and ``accept`` its
        in-solve acceptance test of a point (see :class:`IterationMonitor`; status
        ``"Accepted_Plan"`` when it stopped the solver).  ``deadline`` (a
        ``time.perf_counter()`` value; needs the monitor) stops the solver at its first
        iteration after that time with its best plan so far, or its last iterate when none
        was feasible (status ``"Deadline_Reached"``); ``clock`` is what it is read on
        (default ``time.perf_counter``; an :class:`IterationClock` counts iterations)."""
        if deadline is not None and self.monitor is None:
            raise ValueError("a deadline needs the Ipopt iteration monitor (solver='ipopt', monitor=True)")
        start = time.perf_counter()
        warm = self._warm is not None and lam_x0 is not None and lam_g0 is not None
        solver: ca.Function = self._warm if (warm and self._warm is not None) else self._cold
        if self.monitor is not None:
            self.monitor.bounds = (lbx, ubx, lbg, ubg)
            self.monitor.check = check
            self.monitor.accept = accept
            self.monitor.accept_every = int(self.options.accept_every)
            self.monitor.deadline = None if deadline is None else float(deadline)
            self.monitor.clock = time.perf_counter if clock is None else clock
            self.monitor.reset()
        if self.options.solver == "ipopt":
            # through the solver's buffers (the same doubles, without a DM per argument and
            # result: about 0.5 ms of a 15 ms Monte Carlo solve; see formulation.NumericFunction)
            numeric = NumericFunction.cached(self._numeric, solver)
            zx, zg = np.zeros(self.n_x), np.zeros(self.n_g)  # (the defaults; read on warm starts only)
            out = numeric(x0, p, lbx, ubx, lbg, ubg, lam_x0 if warm else zx, lam_g0 if warm else zg)
            sol = dict(zip([solver.name_out(i) for i in range(solver.n_out())], out, strict=True))
            stats = numeric.stats()
        else:
            args: dict = dict(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=lbg, ubg=ubg)
            if warm:
                args.update(lam_x0=lam_x0, lam_g0=lam_g0)
            with _quiet_qp(self.options, self.name):
                sol = solver(**args)
            try:
                stats = dict(solver.stats())
            except RuntimeError:  # sqpmethod without a status string
                stats = {}
        status = str(stats.get("return_status", "unknown"))
        if self.monitor is not None:
            self.monitor.finish(status in CONVERGED_STATUSES)
        x = np.array(sol["x"]).reshape(-1)
        lam_x = np.array(sol["lam_x"]).reshape(-1)
        lam_g = np.array(sol["lam_g"]).reshape(-1)
        mon = self.monitor
        if mon is not None and mon.timed_out:
            status = "Deadline_Reached"
        if mon is not None and mon.best_x is not None and (mon.stopped or status not in CONVERGED_STATUSES):
            # the best feasible iterate beats a final point that is not converged
            if mon.accepted:
                status = "Accepted_Plan"
            elif mon.stopped and not mon.timed_out:
                status = "Feasible_Stagnated"
            x = mon.best_x
        iterations = int(stats.get("iter_count", 0))
        if mon is not None and mon.stopped and mon.stop_call is not None:
            # the iteration at which an eager monitor stopped (a lazy one notices later)
            iterations = min(iterations, mon.stop_call - 1)
        timings = {k: float(v) for k, v in stats.items() if k.startswith(("t_wall_", "n_call_"))}
        timings["warm"] = bool(warm)
        if mon is not None:
            timings["n_judged"] = float(mon.judged)
            timings["t_accept"] = mon.accept_time  # in-solve questions (inside t_wall_callback_fun)
        return SolverOutput(x, lam_x, lam_g, status, iterations, time.perf_counter() - start, timings)
