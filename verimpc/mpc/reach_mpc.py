"""The reachable-set MPC (24) and its Pessimistic/Optimistic form (27) on CasADi + Ipopt.

Formulation
-----------
Single shooting: the decision variables are the ``D`` zero-order-hold moves (normalised
to ``[-1, 1]``), for (27) the confidence multipliers ``beta_lo``, ``beta_hi``, and any
auxiliary variables of the cost.  The tube is the RK4 embedding tube of
:func:`verimpc.reach.embedding_tube_function` inlined into one SX graph, so Ipopt gets
exact first and second derivatives from CasADi.  The current box, the provider's data
and a fixed beta are NLP *parameters*: the NLP is built once and re-solved every step.

Disturbance bounds come from a *provider* (:mod:`verimpc.mpc.providers`):

* *explicit* providers (a known constant box, the true field at the box centre, the
  GP mean at the box centre) are evaluated inside every RK stage (eq. 11 as written);
* *implicit* providers (:class:`verimpc.mpc.GPSurrogate`, the default for the GP) make
  the disturbance box ``W[d]`` of every move a decision variable: the move's tube uses
  it as constant bounds (eq. 7) and constraints require it to contain the GP bounds at
  samples of the hull of all boxes of that move, with a quadratic penalty (zero at the
  tightest such box) pinning it.  This needs a few dozen GP evaluations per NLP instead
  of one set per RK stage, and keeps Ipopt's derivatives cheap.

``smooth > 0`` builds the tube with log-sum-exp minima/maxima (conservative, smooth;
the tight functions' kinks otherwise stall Ipopt), an optional ``tail_system`` continues
the tube under ``pi_safe``, and ``terminal_penalty`` makes the target constraint elastic.

Box avoidance
-------------
"The box avoids the unsafe box U" is the disjunction ``max_k s_k >= 0`` over the
separating sides ``s_k`` (``U_lo - r_hi`` and ``r_lo - U_hi`` along every coordinate
that U restricts).  We impose it on the *hull of every two consecutive integration
boxes* (so the tube cannot jump over an obstacle between two points) and replace the
max by a log-sum-exp with temperature ``smoothing``, shifted by ``smoothing*log(K)``:
a smooth constraint that implies the exact disjunction (it is conservative by at most
``smoothing*log(K)``).  This avoids the combinatorial choice of a side, lets Ipopt
switch sides continuously, and needs no re-solves.  The hull's corners are likewise
soft maxima/minima of the two rows (conservative).

Acceptance
----------
:meth:`ReachMPC.solve` reports Ipopt's status; ``success`` means converged (see
:data:`CONVERGED_STATUSES`; an iteration callback keeps the best feasible iterate and
stops Ipopt when it stagnates).  A plan is *used* only after
:func:`verimpc.mpc.verify_plan` certifies it (the closed loops do that), so an
iteration-limit exit is never accepted unverified.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass, field
from typing import Any

import casadi as ca
import numpy as np

from ..backend import lower_softmax, smooth_minmax, softmax, softmin
from ..boxes import Box, checked_coordinates
from ..reach import Tube, embedding_tube_function
from ..system import MixedMonotoneSystem
from ..wbounds import ParamBounds
from .costs import CostContext, CostTerms, MPCCost
from .providers import ExplicitProvider, ImplicitProvider

__all__ = ["ReachMPC", "MPCResult", "CONVERGED_STATUSES"]

log = logging.getLogger("verimpc.mpc")

#: Statuses that count as converged (still subject to verification): Ipopt's two success
#: statuses and ``"Feasible_Stagnated"`` (our iteration callback stopped Ipopt at a feasible
#: iterate whose objective no longer improved).
_INITIAL_SLACK = 10.0

CONVERGED_STATUSES = ("Solve_Succeeded", "Solved_To_Acceptable_Level", "Feasible_Stagnated")


@dataclass
class MPCResult:
    """The outcome of one MPC solve.

    Attributes
    ----------
    success : bool
        Ipopt converged (``status`` in :data:`CONVERGED_STATUSES`) with finite inputs.
    status : str
        Ipopt's return status (or ``"Exception"`` with the message).
    message : str
    inputs : ndarray, shape (D, m)
    tube : Tube or None
        The NLP's own tube at the returned inputs (not a certificate).
    cost : float
    solve_time : float
        Wall time of the solve (all attempts).
    iterations : int
    beta_lo, beta_hi : float
        The confidence multipliers used (decision variables in (27)).
    constraint_violation : float
        Largest violation of the NLP constraints at the returned point.
    attempts : int
        Number of initial guesses tried.
    terminal_violation : float
        Total slack of an elastic target constraint (0 when the NLP's final box is in
        the target; always 0 without ``terminal_penalty``).
    """

    success: bool
    status: str
    message: str
    inputs: np.ndarray
    tube: Tube | None
    cost: float
    solve_time: float
    iterations: int
    beta_lo: float = float("nan")
    beta_hi: float = float("nan")
    constraint_violation: float = float("inf")
    attempts: int = 0
    objective: str = ""
    aux: np.ndarray = field(default_factory=lambda: np.zeros(0))
    terminal_violation: float = 0.0

    @property
    def feasible(self) -> bool:
        """Finite inputs that satisfy the NLP's constraints (max violation <= 1e-6),
        whether or not Ipopt converged; still to be certified."""
        return bool(np.all(np.isfinite(self.inputs)) and self.constraint_violation <= 1e-6)


class _Monitor(ca.Callback):
    """Ipopt iteration callback: remembers the best *feasible* iterate and asks Ipopt to
    stop once the objective of feasible iterates has stagnated.

    The tight decomposition functions are only piecewise smooth, so Ipopt often reaches
    a feasible near-optimal point quickly and then chatters without meeting its dual
    tolerance; since every plan is certified afterwards, the best feasible iterate is
    what we want."""

    def __init__(self, name: str, nx: int, ng: int, patience: int, rel_tol: float, feas_tol: float) -> None:
        ca.Callback.__init__(self)
        self.nx, self.ng = nx, ng
        self.patience, self.rel_tol, self.feas_tol = int(patience), float(rel_tol), float(feas_tol)
        self.bounds: tuple | None = None
        self.reset()
        self.construct(name, {})

    def reset(self) -> None:
        self.best_x: np.ndarray | None = None
        self.best_f = np.inf
        self.since = 0
        self.stopped = False
        self.iterations = 0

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

    def eval(self, arg):
        self.iterations += 1
        x = np.array(arg[0]).reshape(-1)
        f = float(arg[1])
        g = np.array(arg[2]).reshape(-1)
        lbx, ubx, lbg, ubg = self.bounds
        viol = max(
            0.0,
            float(np.max(lbx - x, initial=0.0)),
            float(np.max(x - ubx, initial=0.0)),
            float(np.max(lbg - g, initial=0.0)),
            float(np.max(g - ubg, initial=0.0)),
        )
        if viol <= self.feas_tol and np.isfinite(f):  # only feasible iterates count
            if f < self.best_f - self.rel_tol * (abs(self.best_f) + 1.0) or self.best_x is None:
                self.since = 0
            else:
                self.since += 1
            if f < self.best_f:
                self.best_f, self.best_x = f, x.copy()
        if self.best_x is not None and self.since >= self.patience:
            self.stopped = True
            return [1]
        return [0]


class ReachMPC:
    """The MPC (24) — or (27) when ``beta`` is an interval — built once as an Ipopt NLP.

    Parameters
    ----------
    system : MixedMonotoneSystem
    disturbance : ExplicitProvider or ImplicitProvider
        See :mod:`verimpc.mpc.providers`
        (e.g. :class:`ConstantDisturbance` or :class:`AnchorFieldDisturbance`).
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
        ``terminal_margin``.
    unsafe_sets : sequence of Box
        Boxes every tube segment must avoid by ``avoid_margin``.
    cost : MPCCost
        See :mod:`verimpc.mpc.costs` (``name``, ``build(ctx)``, ``initial_aux(inputs)``).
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
    avoid_margin, terminal_margin, smoothing : float
    max_iter : int
        Ipopt iteration limit per attempt.
    hessian : {"exact", "limited-memory"}
    w_pin : float
        Weight of the quadratic penalty that pins every per-move disturbance box to the
        tightest box containing the sampled bounds (zero at that box).
    w_regularization : float
        Optional weight of the total width of the per-move disturbance boxes added to
        the objective (implicit providers; 0 by default: the boxes are pinned by
        equality constraints).
    tail_system : MixedMonotoneSystem, optional
        A closed-loop system without input (``x' = f(x, pi_safe(x), w)``, see
        :func:`verimpc.algorithms.closed_loop_system`) that continues the tube for
        ``tail_moves`` control periods after the plan; the tail must avoid the unsafe
        sets too (the plan's safe continuation of Algorithm 1's fallback).
    tail_moves : int
        Length of that tail in control periods (0: none).
    terminal_penalty : float, optional
        If given, the target constraint becomes elastic: nonnegative slacks with this
        weight in the objective (an exact l1 penalty).  Ipopt then never faces an
        infeasible NLP; the result's ``terminal_violation`` is the remaining slack, and a
        plan still counts only once its certificate puts the final box in the target.
    max_wall_time : float, optional
        Ipopt wall-time limit per attempt (s); the best feasible iterate found so far
        is returned (and must still be certified).
    smooth : float
        If positive, the planning model's decomposition functions use log-sum-exp
        minima/maxima with this temperature (:func:`verimpc.backend.smooth_minmax`):
        slightly more conservative, infinitely differentiable.  The certificate always
        uses the exact functions.
    patience : int
        Stop after this many further feasible iterates without a relative objective improvement
        of 1e-3 (status ``"Feasible_Stagnated"``; the best feasible iterate is returned).
    initial_guesses : sequence of arrays (D, m), optional
        Cold-start guesses tried after the warm start fails (default: the centre of
        the input box).
    verbose : bool
        Ipopt output.
    name : str
    """

    def __init__(
        self,
        system: MixedMonotoneSystem,
        disturbance: ExplicitProvider | ImplicitProvider,
        *,
        D: int,
        h: float,
        substeps: int,
        input_box: Box,
        target_set: Box | None,
        unsafe_sets: Sequence[Box] = (),
        cost: MPCCost,
        beta: float | tuple[float, float] = 3.0,
        min_probability: float | None = None,
        terminal: str = "final",
        avoid_margin: float = 0.02,
        terminal_margin: float = 0.01,
        smoothing: float = 0.05,
        max_iter: int = 150,
        hessian: str = "exact",
        patience: int = 10,
        smooth: float = 0.0,
        max_wall_time: float | None = None,
        terminal_penalty: float | None = None,
        tail_system: MixedMonotoneSystem | None = None,
        tail_moves: int = 0,
        w_regularization: float = 0.0,
        w_pin: float = 1.0,
        initial_guesses: Sequence[Any] | None = None,
        verbose: bool = False,
        name: str = "reach_mpc",
    ) -> None:
        start = time.perf_counter()
        if not isinstance(system, MixedMonotoneSystem):
            raise TypeError("system must be a MixedMonotoneSystem")
        if not isinstance(D, (int, np.integer)) or D < 1:
            raise ValueError(f"D must be a positive integer, got {D!r}")
        if not isinstance(input_box, Box) or input_box.n != system.m:
            raise ValueError(f"input_box must be a Box of dimension m = {system.m}")
        if terminal not in ("final", "any"):
            raise ValueError(f"terminal must be 'final' or 'any', got {terminal!r}")
        if hessian not in ("exact", "limited-memory"):
            raise ValueError(f"hessian must be 'exact' or 'limited-memory', got {hessian!r}")
        if getattr(disturbance, "p", None) != system.p:
            raise ValueError(f"the disturbance provider must have p = {system.p} components")
        self.system = system
        self.disturbance = disturbance
        self.D, self.h, self.substeps = int(D), float(h), int(substeps)
        self.input_box = input_box
        self.target_set = target_set
        self.unsafe_sets = list(unsafe_sets)
        if not isinstance(tail_moves, (int, np.integer)) or tail_moves < 0:
            raise ValueError(f"tail_moves must be a non-negative integer, got {tail_moves!r}")
        if tail_moves and (
            not isinstance(tail_system, MixedMonotoneSystem)
            or tail_system.n != system.n
            or tail_system.m != 0
            or tail_system.p != system.p
        ):
            raise ValueError("tail_system must be a MixedMonotoneSystem with the same n, p and m = 0")
        self.tail_moves = int(tail_moves)
        self.cost = cost
        self.name = name
        self.terminal = terminal
        self.avoid_margin, self.terminal_margin, self.smoothing = (
            float(avoid_margin),
            float(terminal_margin),
            float(smoothing),
        )
        if np.ndim(beta) == 0:
            self.beta_fixed: float | None = float(beta)
            self.beta_range = (float(beta), float(beta))
        else:
            lo, hi = (float(b) for b in beta)
            if not (0 <= lo <= hi):
                raise ValueError(f"beta range must satisfy 0 <= beta_min <= beta_max, got {beta!r}")
            self.beta_fixed = None
            self.beta_range = (lo, hi)
        if min_probability is not None and not (0.0 <= min_probability < 1.0):
            raise ValueError(f"min_probability (1 - eta_o) must lie in [0, 1), got {min_probability!r}")
        self.min_probability = min_probability
        n, m = system.n, system.m
        ngp = int(disturbance.n_params)
        self._ngp = ngp

        # ---------------------------------------------------------- symbols
        self.implicit = isinstance(disturbance, ImplicitProvider)
        self.smooth = float(smooth)
        smoothing_context = smooth_minmax(self.smooth) if self.smooth > 0 else nullcontext()
        p = system.p
        # inputs are optimised in normalised form z in [-1, 1]: u = centre + half_width * z
        self._u_center = input_box.center.copy()
        self._u_half = np.where(input_box.width > 0, 0.5 * input_box.width, 1.0)
        Z = ca.SX.sym("Z", self.D, m)
        U = ca.repmat(ca.DM(self._u_center).T, self.D, 1) + Z * ca.repmat(ca.DM(self._u_half).T, self.D, 1)
        x0_lo = ca.SX.sym("x0_lo", n)
        x0_hi = ca.SX.sym("x0_hi", n)
        gp = ca.SX.sym("gp", ngp)
        if self.beta_fixed is not None:
            beta_p = ca.SX.sym("beta")
            beta_lo = beta_hi = beta_p
            beta_vars = ca.SX(0, 1)
            p_list = [x0_lo, x0_hi, gp, beta_p]
        else:
            beta_vars = ca.SX.sym("beta", 2)
            beta_lo, beta_hi = beta_vars[0], beta_vars[1]
            p_list = [x0_lo, x0_hi, gp]
        P = ca.vertcat(*p_list)
        T = self.tail_moves
        W = ca.SX.sym("W", self.D + T, 2 * p) if self.implicit else ca.SX(0, 2 * p)
        self._n_w = int(W.numel())

        if self.implicit:
            # per-move disturbance boxes W[d] = (w_lo, w_hi) are decision variables; the tube
            # of move d uses them as constant bounds (eq. 7) and constraints below force
            # them to contain the GP bounds over the hull of all boxes of that move.
            with smoothing_context:
                move_fn = embedding_tube_function(system, 1, self.h, None, substeps=self.substeps, name=f"{name}_move")
                tail_fn = (
                    embedding_tube_function(tail_system, 1, self.h, None, substeps=self.substeps, name=f"{name}_tail")
                    if T
                    else None
                )
            lo_k, hi_k = x0_lo, x0_hi
            rows_lo, rows_hi = [x0_lo.T], [x0_hi.T]
            for d in range(self.D + T):
                if d < self.D:
                    lo_rows, hi_rows = move_fn(lo_k, hi_k, U[d, :], W[d, :].T)
                else:
                    lo_rows, hi_rows = tail_fn(lo_k, hi_k, ca.SX(1, 0), W[d, :].T)
                rows_lo.append(lo_rows[1:, :])
                rows_hi.append(hi_rows[1:, :])
                lo_k, hi_k = lo_rows[-1, :].T, hi_rows[-1, :].T
            lower, upper = ca.vertcat(*rows_lo), ca.vertcat(*rows_hi)
        else:
            w_bounds = ParamBounds(
                lambda lower_, upper_, prm: disturbance.bounds(lower_, upper_, prm[:ngp], prm[ngp], prm[ngp + 1])
            )

            with smoothing_context:
                self._tube_fn = embedding_tube_function(
                    system, self.D, self.h, w_bounds, substeps=self.substeps, n_params=ngp + 2, name=f"{name}_tube"
                )
                tail_fn = (
                    embedding_tube_function(
                        tail_system, T, self.h, w_bounds, substeps=self.substeps, n_params=ngp + 2, name=f"{name}_tail"
                    )
                    if T
                    else None
                )
            prm = ca.vertcat(gp, beta_lo, beta_hi)
            lower, upper = self._tube_fn(x0_lo, x0_hi, U, prm)
            if T:
                t_lo, t_hi = tail_fn(lower[-1, :].T, upper[-1, :].T, ca.SX(T, 0), prm)
                lower, upper = ca.vertcat(lower, t_lo[1:, :]), ca.vertcat(upper, t_hi[1:, :])

        # ---------------------------------------------------------- constraints
        g, lbg, ubg, labels = [], [], [], []
        t_slack = ca.SX(0, 1)

        def add(expr, lb, ub, label):
            g.append(expr)
            lbg.append(lb)
            ubg.append(ub)
            labels.append(label)

        tau = self.smoothing
        N = self.D * self.substeps
        for j, unsafe in enumerate(self.unsafe_sets):
            coords = checked_coordinates(unsafe)
            for i in range((self.D + T) * self.substeps):
                sides = []
                for c in coords:
                    if np.isfinite(unsafe.lower[c]):
                        sides.append(unsafe.lower[c] - softmax([upper[i, c], upper[i + 1, c]], tau))
                    if np.isfinite(unsafe.upper[c]):
                        sides.append(softmin([lower[i, c], lower[i + 1, c]], tau) - unsafe.upper[c])
                if sides:
                    add(lower_softmax(sides, tau), self.avoid_margin, np.inf, f"avoid[{j}][{i}]")
        if self.implicit:
            w_exprs = []
            w_slack = 0.0
            tau_h = 0.2 * tau
            tau_w = 0.2 * tau
            for d in range(self.D + T):
                rows = range(d * self.substeps, (d + 1) * self.substeps + 1)
                for i, idx in enumerate(disturbance.inputs):
                    lo_s = [softmin([lower[r, c] for r in rows], tau_h) for c in idx]
                    hi_s = [softmax([upper[r, c] for r in rows], tau_h) for c in idx]
                    lows, highs = disturbance.sample_bounds(i, lo_s, hi_s, gp, beta_lo, beta_hi)
                    # W[d] must contain the bounds at every sample; the penalty below pins it
                    # to the tightest such box (inequalities alone leave it free along
                    # directions the cost ignores, which stalls Ipopt; the penalty vanishes
                    # at the tight box, so it does not bias the inputs)
                    for k, val in enumerate(lows):
                        add(val - W[d, i], 0.0, np.inf, f"wlo[{d}][{i}][{k}]")
                    for k, val in enumerate(highs):
                        add(W[d, p + i] - val, 0.0, np.inf, f"whi[{d}][{i}][{k}]")
                    w_slack = (
                        w_slack + (softmin(lows, tau_w) - W[d, i]) ** 2 + (W[d, p + i] - softmax(highs, tau_w)) ** 2
                    )
                    w_exprs.append((d, i, lows, highs))
            # W' = the tightest per-move boxes for given (U, W): a fixed-point map used to
            # build consistent initial guesses
            w_next = ca.SX.zeros(self.D + T, 2 * p)
            for d, i, lows, highs in w_exprs:
                w_next[d, i] = softmin(lows, tau_w)
                w_next[d, p + i] = softmax(highs, tau_w)
            self._w_update = ca.Function(
                f"{name}_w_update",
                [x0_lo, x0_hi, Z, W, gp, beta_vars] if self.beta_fixed is None else [x0_lo, x0_hi, Z, W, gp, beta_p],
                [w_next],
            )
        if target_set is not None:
            rows = [N] if terminal == "final" else [d * self.substeps for d in range(1, self.D + 1)]
            per_row = []
            for r in rows:
                slacks = []
                for c in range(n):
                    if np.isfinite(target_set.lower[c]):
                        slacks.append(lower[r, c] - target_set.lower[c])
                    if np.isfinite(target_set.upper[c]):
                        slacks.append(target_set.upper[c] - upper[r, c])
                per_row.append(slacks)
            if terminal == "final":
                target_rows = list(per_row[0])
            else:
                worst = [softmin(s, tau) for s in per_row if s]
                target_rows = [lower_softmax(worst, tau)] if worst else []
            if terminal_penalty is not None:
                # elastic (exact l1 penalty) form: Ipopt then never faces an infeasible
                # problem; a plan counts only if its certified final box is in the target
                t_slack = ca.SX.sym("terminal_slack", len(target_rows))
            for k, expr in enumerate(target_rows):
                if terminal_penalty is not None:
                    expr = expr + t_slack[k]
                add(expr, self.terminal_margin, np.inf, f"target[{k}]" if terminal == "final" else "target[any]")
        if self.min_probability is not None:
            from ..gp import coverage_probability  # noqa: PLC0415

            add(coverage_probability(beta_lo, beta_hi), self.min_probability, 1.0, "chance")

        # ---------------------------------------------------------- cost
        ctx = CostContext(lower, upper, U, self.substeps, self.D, gp, disturbance, beta_lo, beta_hi)
        terms: CostTerms = cost.build(ctx)
        objective = terms.value
        if t_slack.numel():
            objective = objective + float(terminal_penalty) * ca.sum1(t_slack)
        if self.implicit:
            objective = objective + w_pin * w_slack
        if self.implicit and w_regularization > 0:
            objective = objective + w_regularization * ca.sum1(ca.vec(W[:, p:] - W[:, :p]))
        aux = terms.aux if terms.aux is not None else ca.SX(0, 1)
        if terms.g is not None:
            for k in range(terms.g.shape[0]):
                add(terms.g[k], float(terms.lbg[k]), float(terms.ubg[k]), f"cost[{k}]")
        self._n_cost_aux = int(aux.shape[0])

        # ---------------------------------------------------------- NLP
        self._n_tslack = int(t_slack.numel())
        aux = ca.vertcat(aux, t_slack)
        self._n_aux = int(aux.shape[0])
        x = ca.vertcat(ca.vec(Z.T), ca.vec(W.T), beta_vars, aux)
        G = ca.vertcat(*g) if g else ca.SX(0, 1)
        self._lbg = np.array(lbg, dtype=float)
        self._ubg = np.array(ubg, dtype=float)
        self.constraint_labels = labels
        z_lo = np.where(input_box.width > 0, -1.0, 0.0)
        self._lbx = np.concatenate(
            [
                np.tile(z_lo, self.D),
                np.full(self._n_w, -np.inf),
                [self.beta_range[0]] * beta_vars.shape[0],
                terms.aux_lb,
                np.zeros(self._n_tslack),
            ]
        )
        self._ubx = np.concatenate(
            [
                np.tile(-z_lo, self.D),
                np.full(self._n_w, np.inf),
                [self.beta_range[1]] * beta_vars.shape[0],
                terms.aux_ub,
                np.full(self._n_tslack, np.inf),
            ]
        )
        self._g_fn = ca.Function(f"{name}_g", [x, P], [G])
        self._cost_fn = ca.Function(f"{name}_cost", [x, P], [terms.value])
        self._all_tube = ca.Function(
            f"{name}_rows", [ca.vertcat(ca.vec(Z.T), ca.vec(W.T), beta_vars), P], [lower, upper]
        )
        opts = {
            "print_time": False,
            "error_on_fail": False,
            "ipopt.print_level": 5 if verbose else 0,
            "ipopt.sb": "yes",
            "ipopt.max_iter": int(max_iter),
            # the plan is certified afterwards, so a feasible point whose objective has
            # stopped improving is good enough (non-smooth tight bounds make Ipopt chatter)
            "ipopt.tol": 1e-6,
            "ipopt.constr_viol_tol": 1e-6,
            "ipopt.acceptable_tol": 1e-2,
            "ipopt.acceptable_iter": 4,
            "ipopt.acceptable_constr_viol_tol": 1e-4,
            "ipopt.acceptable_dual_inf_tol": 1e2,
            "ipopt.acceptable_compl_inf_tol": 1e-2,
            "ipopt.acceptable_obj_change_tol": 1e-4,
            "ipopt.bound_relax_factor": 0.0,
            "ipopt.hessian_approximation": hessian,
            "ipopt.mu_strategy": "adaptive",
        }
        if max_wall_time is not None:
            opts["ipopt.max_wall_time"] = float(max_wall_time)
        self._monitor = _Monitor(f"{name}_monitor", int(x.shape[0]), int(G.shape[0]), patience, 1e-3, 1e-7)
        self._monitor.bounds = (self._lbx, self._ubx, self._lbg, self._ubg)
        opts["iteration_callback"] = self._monitor
        opts["iteration_callback_ignore_errors"] = False
        # common subexpressions (e.g. the GP features of components sharing an input) once
        objective, G = ca.cse([objective, G])
        self._nlp = {"x": x, "p": P, "f": objective, "g": G}
        self._solver = ca.nlpsol(name, "ipopt", self._nlp, opts)
        self._n_x = int(x.shape[0])
        self._guesses = [np.asarray(gu, dtype=float).reshape(self.D, m) for gu in (initial_guesses or [])]
        if not self._guesses:
            self._guesses = [np.tile(input_box.center, (self.D, 1))]
        self._last: np.ndarray | None = None
        self.build_time = time.perf_counter() - start
        log.info(
            "%s: NLP with %d variables and %d constraints built in %.2f s", name, self._n_x, G.shape[0], self.build_time
        )

    # ------------------------------------------------------------------ helpers
    @property
    def n_variables(self) -> int:
        return self._n_x

    @property
    def n_constraints(self) -> int:
        return int(self._lbg.size)

    def reset(self) -> None:
        """Forget the warm start."""
        self._last = None

    def _split_x(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        n_u = self.D * self.system.m
        n_b = 0 if self.beta_fixed is not None else 2
        u = self._u_center + self._u_half * xs[:n_u].reshape(self.D, self.system.m)
        w = xs[n_u : n_u + self._n_w]
        b = xs[n_u + self._n_w : n_u + self._n_w + n_b]
        aux = xs[n_u + self._n_w + n_b :]
        return u, w, b, aux

    def _initial_w(self, u: np.ndarray, pvec: np.ndarray, betas: np.ndarray, iterations: int = 4) -> np.ndarray:
        """Consistent per-move disturbance boxes for inputs ``u``: a few fixed-point
        iterations of ``W <- bounds over the hulls of the tube built with W``, started
        from the bounds over the initial box."""
        if not self.implicit:
            return np.zeros(0)
        n, p = self.system.n, self.system.p
        box_lo, box_hi = pvec[:n], pvec[n : 2 * n]
        gp = pvec[2 * n : 2 * n + self._ngp]
        extra = [np.asarray(betas, dtype=float)] if self.beta_fixed is None else [pvec[-1]]
        z = (np.asarray(u, dtype=float) - self._u_center) / self._u_half
        # W -> bounds(tube(W)) is monotone, so iterating from W = 0 increases towards the
        # least fixed point
        W = np.zeros((self.D + self.tail_moves, 2 * p))
        for _ in range(iterations):
            W_new = np.array(self._w_update(box_lo, box_hi, z, W, gp, *extra))
            if not np.all(np.isfinite(W_new)):
                break
            W = W_new
        return W.reshape(-1)

    def _x_from_inputs(
        self, inputs: np.ndarray, pvec: np.ndarray, beta: Any = None, b_range: tuple[float, float] | None = None
    ) -> np.ndarray:
        u = np.clip(
            np.asarray(inputs, dtype=float).reshape(self.D, self.system.m), self.input_box.lower, self.input_box.upper
        )
        b_range = self.beta_range if b_range is None else b_range
        if self.beta_fixed is None:
            b = np.clip(np.asarray(beta if beta is not None else (b_range[1],) * 2, dtype=float), *b_range)
        else:
            b = np.zeros(0)
        z = (u - self._u_center) / self._u_half
        parts = [z.reshape(-1), self._initial_w(u, pvec, b), b]
        if self._n_cost_aux:
            parts.append(np.asarray(self.cost.initial_aux(u), dtype=float).reshape(-1))
        if self._n_tslack:
            parts.append(np.full(self._n_tslack, _INITIAL_SLACK))
        return np.concatenate(parts)

    def shifted_inputs(self) -> np.ndarray | None:
        """The previous converged inputs shifted by one move (last move repeated)."""
        if self._last is None:
            return None
        u, _w, _b, _aux = self._split_x(self._last)
        return np.vstack([u[1:], u[-1:]])

    def parameters(self, box0: Box, params: Any = None, beta: float | None = None) -> np.ndarray:
        """The NLP parameter vector for the initial box ``box0``."""
        if not isinstance(box0, Box) or box0.n != self.system.n:
            raise ValueError(f"box0 must be a Box of dimension {self.system.n}")
        gp = np.asarray(self.disturbance.values() if params is None else params, dtype=float).reshape(-1)
        if gp.size != self._ngp:
            raise ValueError(f"params must have {self._ngp} entries, got {gp.size}")
        parts = [box0.lower, box0.upper, gp]
        if self.beta_fixed is not None:
            parts.append([self.beta_fixed if beta is None else float(beta)])
        return np.concatenate(parts)

    def _tube_at(self, xs: np.ndarray, pvec: np.ndarray, u: np.ndarray) -> Tube:
        n_b = 0 if self.beta_fixed is not None else 2
        head = xs[: self.D * self.system.m + self._n_w + n_b]
        lo, hi = (np.array(v) for v in self._all_tube(head, pvec))
        rows = self.D * self.substeps + 1  # the plan's rows (a tail, if any, follows)
        times = np.arange(len(lo)) * (self.h / self.substeps)
        tube = Tube(lo[:rows], hi[:rows], times[:rows], self.h, self.substeps, u)
        if self.tail_moves:
            tube.extra["tail"] = Tube(
                lo[rows - 1 :], hi[rows - 1 :], times[rows - 1 :], self.h, self.substeps, np.zeros((self.tail_moves, 0))
            )
        return tube

    def tube(self, box0: Box, inputs: Any, params: Any = None, beta: Any = None) -> Tube:
        """The NLP's own tube (same RK4 and bounds; consistent per-move disturbance boxes)
        for given inputs and, for (27), ``beta = (beta_lo, beta_hi)``."""
        pvec = self.parameters(box0, params, None if self.beta_fixed is None else beta)
        xs = self._x_from_inputs(inputs, pvec, beta)
        u, _w, _b, _aux = self._split_x(xs)
        return self._tube_at(xs, pvec, u)

    # ------------------------------------------------------------------ solve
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
            Initial input guess tried first (default: the previous solution shifted).
        max_attempts : int, optional
            Cap on the number of initial guesses tried.
        extra_guesses : sequence of arrays (D, m)
            Further guesses tried last (e.g. random restarts).
        beta_bounds : (float, float), optional
            Override of ``[beta_min, beta_max]`` for this solve (eq. 27 with beta as
            decision variables; ``(b, b)`` gives Pessimism with the same NLP).
        min_probability : float, optional
            Override of ``1 - eta_o`` for this solve (needs an NLP built with a
            ``min_probability``).

        Returns
        -------
        MPCResult
        """
        start = time.perf_counter()
        pvec = self.parameters(box0, params, beta)
        lbx, ubx, lbg = self._lbx, self._ubx, self._lbg
        b_range = self.beta_range
        if beta_bounds is not None:
            if self.beta_fixed is not None:
                raise ValueError("beta_bounds needs an NLP built with beta = (beta_min, beta_max)")
            b_range = (float(beta_bounds[0]), float(beta_bounds[1]))
            if not 0 <= b_range[0] <= b_range[1]:
                raise ValueError(f"beta_bounds must satisfy 0 <= lo <= hi, got {beta_bounds!r}")
            n_u = self.D * self.system.m
            lbx, ubx = lbx.copy(), ubx.copy()
            lbx[n_u + self._n_w : n_u + self._n_w + 2] = b_range[0]
            ubx[n_u + self._n_w : n_u + self._n_w + 2] = b_range[1]
        if min_probability is not None:
            if "chance" not in self.constraint_labels:
                raise ValueError("min_probability needs an NLP built with a min_probability")
            if not 0.0 <= min_probability < 1.0:
                raise ValueError(f"min_probability must lie in [0, 1), got {min_probability!r}")
            lbg = lbg.copy()
            lbg[self.constraint_labels.index("chance")] = float(min_probability)
        self._monitor.bounds = (lbx, ubx, lbg, self._ubg)
        candidates: list[np.ndarray] = []
        first = warm_start if warm_start is not None else self.shifted_inputs()
        if first is not None:
            candidates.append(np.asarray(first, dtype=float))
        candidates += self._guesses + [np.asarray(g, dtype=float) for g in extra_guesses]
        if max_attempts is not None:
            candidates = candidates[: max(1, int(max_attempts))]
        best = None
        iterations = 0
        attempts = 0
        for guess in candidates:
            attempts += 1
            x0 = self._x_from_inputs(guess, pvec, b_range=b_range)
            self._monitor.reset()
            try:
                sol = self._solver(x0=x0, p=pvec, lbx=lbx, ubx=ubx, lbg=lbg, ubg=self._ubg)
                stats = self._solver.stats()
                status = str(stats.get("return_status", "unknown"))
                iterations += int(stats.get("iter_count", 0))
                xs = np.array(sol["x"]).reshape(-1)
                fval = float(sol["f"])
                if self._monitor.best_x is not None and (self._monitor.stopped or status not in CONVERGED_STATUSES):
                    # the best feasible iterate beats a final point that is not converged
                    if self._monitor.stopped:
                        status = "Feasible_Stagnated"
                    xs, fval = self._monitor.best_x, self._monitor.best_f
                gv = np.array(self._g_fn(xs, pvec)).reshape(-1)
                viol = float(np.max(np.concatenate([[0.0], lbg - gv, gv - self._ubg]))) if gv.size else 0.0
                ok = status in CONVERGED_STATUSES and bool(np.all(np.isfinite(xs))) and viol <= 1e-6
                fval = float(self._cost_fn(xs, pvec))
                cand = (ok, -viol, status, xs, fval, viol)
            except RuntimeError as exc:  # evaluation errors inside Ipopt callbacks
                log.warning("%s: solver raised %s", self.name, exc)
                cand = (False, -np.inf, "Exception", x0, float("nan"), float("inf"))
            if best is None or cand[:2] > best[:2]:
                best = cand
            if cand[0]:
                break
        converged, _neg, status, xs, fval, viol = best
        u, _w, b, aux = self._split_x(xs)
        inputs = np.clip(u, self.input_box.lower, self.input_box.upper)
        if self.beta_fixed is None:
            b_lo, b_hi = float(b[0]), float(b[1])
        else:
            b_lo = b_hi = float(pvec[-1])
        if converged:
            self._last = xs.copy()
        tube = self._tube_at(xs, pvec, inputs) if np.all(np.isfinite(xs)) else None
        message = f"{self.name}: {status} after {iterations} iterations, max violation {viol:.3g}"
        t_viol = float(np.sum(aux[len(aux) - self._n_tslack :])) if self._n_tslack else 0.0
        return MPCResult(
            bool(converged),
            status,
            message,
            inputs,
            tube,
            fval,
            time.perf_counter() - start,
            iterations,
            b_lo,
            b_hi,
            viol,
            attempts,
            self.cost.name,
            aux,
            t_viol,
        )
