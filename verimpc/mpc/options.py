"""The numerical options of the reachable-set MPC, in one frozen dataclass.

:class:`MPCOptions` is the single source of the MPC defaults: the closed loops of
Algorithm 1 (:class:`verimpc.algorithms.Algorithm1Controller`) and of Algorithms 2-3
(:class:`verimpc.algorithms.CostAwareController`) both start from ``MPCOptions()`` and
change only what their problems need (the goal MPC's elastic target, for instance).
The *problem* data of an MPC (system, horizon, sets, cost, beta) are the arguments of
:class:`verimpc.mpc.ReachMPC`; everything here only changes how the NLP is formulated
and solved, never which plans are acceptable (a plan is applied only once
:func:`verimpc.mpc.verify_plan` certifies it).

Solvers
-------
``solver="ipopt"`` (default) runs Ipopt with the exact, sparse Hessian of the
multiple-shooting NLP.  ``solver="sqp"`` runs CasADi's ``sqpmethod`` with the QP solver
``qpsol`` (``"qrqp"``, ``"osqp"``, ``"hpipm"``, ...), and ``max_iter`` bounds its SQP
iterations; :meth:`MPCOptions.real_time` is that real-time-iteration preset (a fixed
number of SQP iterations per step, warm-started from the shifted previous plan).
See :mod:`verimpc.mpc.solvers` for what was measured.  A wall-clock bound per control
period is not an option of the NLP but of the solve: ``ReachMPC.solve(deadline=...)``
stops Ipopt (through the iteration monitor) at its first iteration past the deadline with
its best plan so far and continues that solve at the next period; the closed loop of
Algorithm 1 sets it from ``run_algorithm1(step_budget=...)``.

Code generation
---------------
With ``jit`` (by default whenever a C compiler is found) the NLP's small block functions
(one RK4 step, one obstacle check, one disturbance pinning, ... and their exact
derivatives) are compiled to C and loaded as a shared library; compiled libraries are
cached on disk (``cache_dir``, default ``~/.cache/verimpc/casadi``) under a hash of the
functions, so a second build of the same model costs no compilation.  Without a
compiler CasADi's virtual machine evaluates the same functions (same results, about
four times slower); see :mod:`verimpc.mpc.codegen`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

__all__ = ["MPCOptions", "FORMULATIONS", "SOLVERS", "WARM_STARTS", "INTEGRATORS", "DERIVATIVES"]

FORMULATIONS = ("multiple-shooting", "single-shooting")
SOLVERS = ("ipopt", "sqp")
WARM_STARTS = ("primal-dual", "primal", "none")
INTEGRATORS = ("rk4", "trapezoidal")
DERIVATIVES = ("exact", "finite-difference")


@dataclass(frozen=True)
class MPCOptions:
    """How the MPC (24)/(27) is formulated and solved.

    Attributes
    ----------
    formulation : {"multiple-shooting", "single-shooting"}
        ``"multiple-shooting"`` (default; :mod:`verimpc.mpc.formulation`): the boxes at
        every integration point are decision variables tied by one small RK4-step
        function mapped over the horizon.  ``"single-shooting"``: the earlier
        formulation with the whole tube inlined (kept for comparison).
    smooth : float
        Log-sum-exp temperature of the planning model's decomposition minima/maxima
        (:func:`verimpc.backend.smooth_minmax`; 0 = exact, kinked functions).
    smoothing : float
        Temperature of the smooth disjunctions (obstacle avoidance, ``"any"`` target).
    avoid_margin, terminal_margin : float
        Required separation from the unsafe boxes and inset of the final box in the
        target, in the NLP.
    terminal_penalty : float or None
        Weight of the elastic target constraint's slacks (None: hard constraint).
    pinning : {"equality", "penalty"}
        How the per-move disturbance box ``W_d`` of an implicit provider
        (:class:`verimpc.mpc.GPSurrogate`) is tied to the GP bounds sampled on the hull of
        the move's boxes.  ``"equality"`` (multiple shooting): ``W_d`` equals the smooth
        tightest box (log-sum-exp min/max of the samples, conservative); ``"penalty"``:
        ``W_d`` contains every sample, pinned by a quadratic penalty (single shooting).
    w_pin, w_regularization : float
        Penalty weight of ``pinning="penalty"`` and width regularisation of the
        per-move disturbance boxes.
    solver : {"ipopt", "sqp"}
    qpsol : str
        QP solver of ``solver="sqp"``.
    hessian : {"exact", "limited-memory"}
    max_iter : int
        Iteration limit per attempt (Ipopt or SQP iterations).
    max_wall_time : float or None
        Wall-time limit per attempt (s).
    monitor : bool
        Ipopt only (default on): a Python iteration callback keeps the best *plan* seen
        (multiple shooting: an iterate's inputs with the tube re-integrated, checked when
        the iterate itself is nearly feasible) and stops Ipopt once the objective of
        feasible plans stagnates for ``patience`` iterations (status
        ``"Feasible_Stagnated"``).  Ipopt's last iterate of a non-converged solve is often
        worse than a plan it passed on the way; on the boat the monitor made the
        difference between reaching the goal in 7 steps and not within 14.
    patience : int
    stagnation : {"feasible", "iterations"}
        What ``patience`` counts: only the feasible iterates (``"feasible"``, default; in
        single shooting nearly every iterate is a plan), or every Ipopt iteration since the
        best feasible plan last improved (``"iterations"``).  In multiple shooting an
        iterate is a plan only once re-integrated, and most iterates of the chattering goal
        NLPs are not feasible plans, so counting only feasible ones kept the goal solves of
        the wind multirotor running to ``max_iter`` (18 of 20 solves over 10 steps);
        Algorithm 1's goal MPC can use ``"iterations"`` (``goal_stagnation=``; its default
        :data:`verimpc.algorithms.algorithm1.GOAL_STAGNATION` is ``"feasible"``, because
        ``"iterations"`` also stopped goal solves that would still have been certified).  As
        a default it stopped other solves short of their optimum (the Monte Carlo NLPs; the
        boat's nominal seed).
    monitor_tol : float
        Largest constraint violation of an iterate the monitor counts as feasible.
    accept_every : int
        With the monitor and a ``ReachMPC.solve(accept=...)`` test (the closed loops pass
        the plan's certificate): every ``accept_every`` Ipopt iterations the monitor asks
        the test about the best feasible plan so far, else the current iterate's plan, and
        stops Ipopt at the first plan it accepts (status ``"Accepted_Plan"``); 0 disables.
        Ipopt's iterates on these NLPs chatter long after their plans certify (wind
        multirotor, explore NLP at step 0: 14 of 21 plans sampled every 5 iterations
        certified, none of the 100 iterates converged), and the NLP is more conservative
        than the certificate, so asking the certificate every 20 iterations ends most
        solves after 20-40 iterations; each question costs one certificate (50-150 ms).
    judge_every : int
        The monitor judges the iterates (re-integration and NLP evaluation, about 0.2-1 ms
        each) lazily, ``judge_every`` at a time, in the order they came; a solve that
        converges is not judged further (its own point is the answer), one that does not
        is judged completely at the end, so its best plan and a stagnation stop are those
        of judging every iterate at once (1), only a stop comes up to ``judge_every - 1``
        iterations later.  Most warm-started solves of the Monte Carlo converge within
        3-12 iterations and then need no judgement at all.
    accept_slack : float
        With an elastic target (``terminal_penalty``), the monitor asks ``accept`` only
        about plans whose total target slack (in the NLP) is at most this: most goal
        plans far from the goal cannot be certified, and a question costs as much as
        10-30 iterations.  Only a performance gate: the solve's final plan is judged by
        ``accept`` whatever its slack.  The certified goal plans measured had NLP slacks
        0.05 (icy vehicle), 0.12 (boat) and 0.69-0.74 (wind multirotor); the uncertified
        ones of the wind multirotor 1.2-49.
    warm_start : {"primal", "primal-dual", "none"}
        Start each solve from the previous solution shifted by one move: inputs,
        tube and disturbance boxes (``"primal"``, default) and also the multipliers
        (``"primal-dual"``; for Ipopt a second instance with ``warm_start_init_point``).
        Measured on the multirotor Monte Carlo (3 seeds x Pessimism/Opt2, 42 solves): 12.4
        Ipopt iterations per solve with ``"primal"``, 13.0 with ``"primal-dual"``, 21.9
        with ``"none"``.
    jit : bool or None
        Compile the NLP's small block functions to C (see the module docstring).  None
        (default): compile when a C compiler is found, unless the environment variable
        ``VERIMPC_JIT`` is ``0`` (the test suite sets it: compiling costs tens of seconds
        per new model, interpreting only speed).
    jit_flags : tuple of str
        Compiler flags of ``jit``.
    jit_max_nodes : int
        Larger functions stay interpreted (see :func:`verimpc.mpc.codegen.compile_functions`):
        compile time and compiler memory grow with a function's size.  With ``-O1`` a
        function of 99,254 nodes (the icy vehicle's nominal gap Hessian) compiles in 21 s
        with a compiler peak of 0.60 GB, and one of 191,564 in 29 s with 1.19 GB.
        Compiled, they evaluate 2.2-3 times faster than interpreted, with bitwise the same
        values.  The default was 60,000 until the 2-D GP surrogate's symbolic evaluation
        (``_sx_dot`` in :mod:`verimpc.mpc.surrogate`) took the order ``f0^T (A f1)``.
        That order shrank the icy vehicle's pinning Jacobian and Hessian from 99,773 and
        252,822 nodes to 22,031 and 42,696.  It shrank its nominal seed's gap Jacobian
        and Hessian from 66,009 and 191,564 to 40,101 and 99,254, and its explore cost's
        Hessian from 101,334 to 40,338.  With 120,000 all of them compile, and no function of the boat, the wind
        multirotor or the Monte Carlo exceeds 46,000 nodes.  Before, compiling the large
        pinning functions with ``-O0`` (6.5 min of gcc, peak 1.6 GB) made them 2.4-2.9
        times *slower* than interpreting them, and ``-O1`` had not finished after 6
        minutes (2.6 GB).
    cache_dir : str or None
        Directory of the compiled libraries (None: ``~/.cache/verimpc/casadi``).
    verbose : bool
        Solver output.
    solver_options : mapping
        Extra options passed to the solver plugin (e.g. ``{"ipopt.mu_init": 1e-3}``).
    integrator : {"rk4", "trapezoidal"}
        The planning model's rule per integration step (``h / substeps``): ``"rk4"``
        (default, eq. 23), or the implicit trapezoidal rule of MATLAB's ``nlmpc``
        (multiple shooting only; :mod:`verimpc.mpc.authors`).
    derivatives : {"exact", "finite-difference"}
        ``"finite-difference"``: the constraint Jacobian and the objective gradient by
        forward differences of the NLP functions (as fmincon does when no derivatives are
        supplied; needs ``hessian="limited-memory"``; :mod:`verimpc.mpc.authors`).  The
        NLP functions then stay interpreted (``jit`` resolves to False and ``jit=True`` is
        refused): the colouring of the differences needs the Jacobian's sparsity pattern,
        which CasADi cannot propagate through compiled (``External``) block functions.
    elastic : float or None
        ``solver="sqp"`` only: solve the l1-elastic reformulation of the NLP's
        constraints with this penalty, so that every QP subproblem is feasible (as
        fmincon's SQP does; :class:`verimpc.mpc.authors.ElasticNLPSolver`).  None: off.
    """

    formulation: str = "multiple-shooting"
    smooth: float = 0.01
    smoothing: float = 0.05
    avoid_margin: float = 0.02
    terminal_margin: float = 0.01
    terminal_penalty: float | None = None
    pinning: str = "equality"
    w_pin: float = 1.0
    w_regularization: float = 0.0
    solver: str = "ipopt"
    qpsol: str = "qrqp"
    hessian: str = "exact"
    max_iter: int = 100
    max_wall_time: float | None = None
    monitor: bool = True
    patience: int = 10
    stagnation: str = "feasible"
    monitor_tol: float = 1e-6
    accept_every: int = 20
    accept_slack: float = 1.0
    judge_every: int = 10
    warm_start: str = "primal"
    jit: bool | None = None
    jit_flags: tuple = ("-O1",)
    jit_max_nodes: int = 120_000
    cache_dir: str | None = None
    verbose: bool = False
    solver_options: Mapping[str, Any] = field(default_factory=dict)
    integrator: str = "rk4"
    derivatives: str = "exact"
    elastic: float | None = None

    def __post_init__(self) -> None:
        choices = {
            "formulation": FORMULATIONS,
            "solver": SOLVERS,
            "hessian": ("exact", "limited-memory"),
            "warm_start": WARM_STARTS,
            "pinning": ("equality", "penalty"),
            "integrator": INTEGRATORS,
            "derivatives": DERIVATIVES,
            "stagnation": ("iterations", "feasible"),
        }
        for label, allowed in choices.items():
            if getattr(self, label) not in allowed:
                raise ValueError(f"{label} must be one of {allowed}, got {getattr(self, label)!r}")
        for label in (
            "smooth",
            "smoothing",
            "avoid_margin",
            "terminal_margin",
            "w_pin",
            "w_regularization",
            "monitor_tol",
            "accept_slack",
        ):
            value = getattr(self, label)
            if not (isinstance(value, (int, float)) and value >= 0):
                raise ValueError(f"{label} must be a non-negative number, got {value!r}")
        if not isinstance(self.accept_every, int) or isinstance(self.accept_every, bool) or self.accept_every < 0:
            raise ValueError(f"accept_every must be a non-negative integer, got {self.accept_every!r}")
        for label in ("max_iter", "patience", "jit_max_nodes", "judge_every"):
            value = getattr(self, label)
            if not isinstance(value, int) or isinstance(value, bool) or value < 1:
                raise ValueError(f"{label} must be a positive integer, got {value!r}")
        if self.terminal_penalty is not None and not self.terminal_penalty > 0:
            raise ValueError(f"terminal_penalty must be positive or None, got {self.terminal_penalty!r}")
        if self.max_wall_time is not None and not self.max_wall_time > 0:
            raise ValueError(f"max_wall_time must be positive or None, got {self.max_wall_time!r}")
        if self.integrator != "rk4" and self.formulation != "multiple-shooting":
            raise ValueError(f"integrator={self.integrator!r} needs formulation='multiple-shooting'")
        if self.derivatives != "exact" and (
            self.hessian != "limited-memory" or self.formulation != "multiple-shooting"
        ):
            raise ValueError(
                f"derivatives={self.derivatives!r} needs hessian='limited-memory' and formulation='multiple-shooting'"
            )
        if self.derivatives == "finite-difference" and self.jit:
            raise ValueError(
                "derivatives='finite-difference' needs jit=False or None: the sparsity of the "
                "differenced Jacobian cannot be read through compiled functions"
            )
        if self.elastic is not None and not (
            isinstance(self.elastic, (int, float)) and self.elastic > 0 and self.solver == "sqp"
        ):
            raise ValueError(f"elastic must be a positive penalty with solver='sqp' (or None), got {self.elastic!r}")
        if not isinstance(self.solver_options, Mapping):
            raise TypeError("solver_options must be a mapping of solver option names to values")
        object.__setattr__(self, "solver_options", dict(self.solver_options))
        object.__setattr__(self, "jit_flags", tuple(str(f) for f in self.jit_flags))

    @property
    def compile(self) -> bool:
        """Whether the NLP functions are compiled (``jit``, resolved for None; never with
        finite-difference derivatives)."""
        if self.derivatives == "finite-difference":
            return False
        if self.jit is not None:
            return bool(self.jit)
        import os

        return os.environ.get("VERIMPC_JIT", "1") != "0"

    def replace(self, **changes: Any) -> MPCOptions:
        """A copy with some fields changed (unknown names raise ``TypeError``)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def from_any(cls, options: MPCOptions | Mapping[str, Any] | None = None, **changes: Any) -> MPCOptions:
        """``options`` (an :class:`MPCOptions`, a dict of its fields, or None for the
        defaults) with ``changes`` applied on top."""
        if options is None:
            base = cls()
        elif isinstance(options, MPCOptions):
            base = options
        elif isinstance(options, Mapping):
            unknown = sorted(set(options) - {f.name for f in dataclasses.fields(cls)})
            if unknown:
                raise TypeError(f"unknown MPC option(s) {unknown}")
            base = cls(**dict(options))
        else:
            raise TypeError(f"options must be MPCOptions, a dict or None, got {type(options).__name__}")
        return base.replace(**changes) if changes else base

    @classmethod
    def real_time(cls, iterations: int = 3, **changes: Any) -> MPCOptions:
        """Real-time iterations: at most ``iterations`` SQP iterations per solve, warm
        started from the shifted previous primal-dual solution."""
        return cls(solver="sqp", max_iter=int(iterations), warm_start="primal-dual", **changes)

    @classmethod
    def legacy(cls, **changes: Any) -> MPCOptions:
        """The single-shooting formulation with the settings the closed loops used before
        multiple shooting (limited-memory Hessian, the stagnation monitor, penalty
        pinning, primal warm starts, 60 Ipopt iterations): for comparisons."""
        base = dict(
            formulation="single-shooting",
            hessian="limited-memory",
            monitor=True,
            monitor_tol=1e-7,
            stagnation="feasible",
            accept_every=0,
            judge_every=1,
            pinning="penalty",
            warm_start="primal",
            max_iter=60,
        )
        return cls(**{**base, **changes})

    def to_dict(self) -> dict:
        """The fields as a plain dict (JSON-serialisable values)."""
        out = dataclasses.asdict(self)
        out["jit_flags"] = list(self.jit_flags)
        return out
