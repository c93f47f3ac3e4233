"""The first, single-shooting formulation of the MPC (24)/(27) (kept for comparison).

Single shooting: the decision variables are the ``D`` zero-order-hold moves (normalised
to ``[-1, 1]``), for (27) the confidence multipliers, the per-move disturbance boxes of
implicit providers and any auxiliary variables of the cost.  The tube is the RK4
embedding tube of :func:`verimpc.reach.embedding_tube_function` inlined into one SX
graph, and CasADi differentiates that graph (``MPCOptions(hessian="limited-memory")`` is
what the closed loops used: the exact Hessian of the inlined graph is dense and huge).
Explicit providers are evaluated inside every RK stage; implicit providers pin every
move's disturbance box ``W[d]`` with the sampled-bound inequalities and a quadratic
penalty (``MPCOptions(pinning="penalty")``).  See :mod:`verimpc.mpc.formulation` for the
multiple-shooting formulation that replaced it, and :meth:`MPCOptions.legacy` for the
settings under which the closed loops ran it.
"""

from __future__ import annotations

from contextlib import nullcontext
from typing import Any

import casadi as ca
import numpy as np

from ..backend import lower_softmax, smooth_minmax, softmax, softmin
from ..boxes import checked_coordinates
from ..reach import Tube, embedding_tube_function
from ..wbounds import ParamBounds
from .costs import CostContext, CostTerms
from .formulation import MPCSpec
from .options import MPCOptions

__all__ = ["SingleShootingNLP"]

#: Start value of the elastic target slacks.
_INITIAL_SLACK = 10.0


class SingleShootingNLP:
    """The single-shooting NLP (see the module docstring); same interface as
    :class:`verimpc.mpc.formulation.MultipleShootingNLP`."""

    def __init__(self, spec: MPCSpec, options: MPCOptions) -> None:
        self.spec, self.options = spec, options
        system, disturbance, name = spec.system, spec.disturbance, spec.name
        n, m, p = system.n, system.m, system.p
        D, T, s = spec.D, spec.tail_moves, spec.substeps
        self.n, self.m, self.p = n, m, p
        ngp = spec.n_params
        smoothing_context = smooth_minmax(options.smooth) if options.smooth > 0 else nullcontext()
        u_center, u_half = spec.u_center, spec.u_half
        Z = ca.SX.sym("Z", D, m)
        U = ca.repmat(ca.DM(u_center).T, D, 1) + Z * ca.repmat(ca.DM(u_half).T, D, 1)
        x0_lo, x0_hi = ca.SX.sym("x0_lo", n), ca.SX.sym("x0_hi", n)
        gp = ca.SX.sym("gp", ngp)
        if spec.beta_fixed is not None:
            beta_p = ca.SX.sym("beta")
            beta_lo = beta_hi = beta_p
            beta_vars = ca.SX(0, 1)
            p_list = [x0_lo, x0_hi, gp, beta_p]
        else:
            beta_vars = ca.SX.sym("beta", 2)
            beta_lo, beta_hi = beta_vars[0], beta_vars[1]
            p_list = [x0_lo, x0_hi, gp]
        P = ca.vertcat(*p_list)
        W = ca.SX.sym("W", D + T, 2 * p) if spec.implicit else ca.SX(0, 2 * p)
        self._n_w = int(W.numel())
        tail_system: Any = spec.tail_system
        tail_fn: Any = None
        if spec.implicit:
            with smoothing_context:
                move_fn = embedding_tube_function(system, 1, spec.h, None, substeps=s, name=f"{name}_move")
                if T:
                    tail_fn = embedding_tube_function(tail_system, 1, spec.h, None, substeps=s, name=f"{name}_tail")
            lo_k, hi_k = x0_lo, x0_hi
            rows_lo, rows_hi = [x0_lo.T], [x0_hi.T]
            for d in range(D + T):
                if d < D:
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
                tube_fn = embedding_tube_function(
                    system, D, spec.h, w_bounds, substeps=s, n_params=ngp + 2, name=f"{name}_tube"
                )
                if T:
                    tail_fn = embedding_tube_function(
                        tail_system, T, spec.h, w_bounds, substeps=s, n_params=ngp + 2, name=f"{name}_tail"
                    )
            prm = ca.vertcat(gp, beta_lo, beta_hi)
            lower, upper = tube_fn(x0_lo, x0_hi, U, prm)
            if T:
                t_lo, t_hi = tail_fn(lower[-1, :].T, upper[-1, :].T, ca.SX(T, 0), prm)
                lower, upper = ca.vertcat(lower, t_lo[1:, :]), ca.vertcat(upper, t_hi[1:, :])

        g, lbg, ubg, labels = [], [], [], []
        t_slack = ca.SX(0, 1)

        def add(expr, lb, ub, label):
            g.append(expr)
            lbg.append(lb)
            ubg.append(ub)
            labels.append(label)

        tau = options.smoothing
        N = D * s
        for j, unsafe in enumerate(spec.unsafe_sets):
            coords = checked_coordinates(unsafe)
            for i in range((D + T) * s):
                sides = []
                for c in coords:
                    if np.isfinite(unsafe.lower[c]):
                        sides.append(unsafe.lower[c] - softmax([upper[i, c], upper[i + 1, c]], tau))
                    if np.isfinite(unsafe.upper[c]):
                        sides.append(softmin([lower[i, c], lower[i + 1, c]], tau) - unsafe.upper[c])
                if sides:
                    add(lower_softmax(sides, tau), options.avoid_margin, np.inf, f"avoid[{j}][{i}]")
        w_slack = 0.0
        if spec.implicit:
            w_exprs = []
            tau_h = tau_w = 0.2 * tau
            for d in range(D + T):
                rows = range(d * s, (d + 1) * s + 1)
                for i, idx in enumerate(disturbance.inputs):
                    lo_s = [softmin([lower[r, c] for r in rows], tau_h) for c in idx]
                    hi_s = [softmax([upper[r, c] for r in rows], tau_h) for c in idx]
                    lows, highs = disturbance.sample_bounds(i, lo_s, hi_s, gp, beta_lo, beta_hi)
                    for k, val in enumerate(lows):
                        add(val - W[d, i], 0.0, np.inf, f"wlo[{d}][{i}][{k}]")
                    for k, val in enumerate(highs):
                        add(W[d, p + i] - val, 0.0, np.inf, f"whi[{d}][{i}][{k}]")
                    w_slack = (
                        w_slack + (softmin(lows, tau_w) - W[d, i]) ** 2 + (W[d, p + i] - softmax(highs, tau_w)) ** 2
                    )
                    w_exprs.append((d, i, lows, highs))
            w_next = ca.SX.zeros(D + T, 2 * p)
            for d, i, lows, highs in w_exprs:
                w_next[d, i] = softmin(lows, tau_w)
                w_next[d, p + i] = softmax(highs, tau_w)
            self._w_update = ca.Function(
                f"{name}_w_update",
                [x0_lo, x0_hi, Z, W, gp, beta_vars] if spec.beta_fixed is None else [x0_lo, x0_hi, Z, W, gp, beta_p],
                [w_next],
            )
        target_set = spec.target_set
        if target_set is not None:
            target_rows_idx = [N] if spec.terminal == "final" else [d * s for d in range(1, D + 1)]
            per_row = []
            for r in target_rows_idx:
                slacks = []
                for c in range(n):
                    if np.isfinite(target_set.lower[c]):
                        slacks.append(lower[r, c] - target_set.lower[c])
                    if np.isfinite(target_set.upper[c]):
                        slacks.append(target_set.upper[c] - upper[r, c])
                per_row.append(slacks)
            if spec.terminal == "final":
                target_rows = list(per_row[0])
            else:
                worst = [softmin(sl, tau) for sl in per_row if sl]
                target_rows = [lower_softmax(worst, tau)] if worst else []
            if options.terminal_penalty is not None:
                t_slack = ca.SX.sym("terminal_slack", len(target_rows))
            for k, expr in enumerate(target_rows):
                if options.terminal_penalty is not None:
                    expr = expr + t_slack[k]
                add(
                    expr, options.terminal_margin, np.inf, f"target[{k}]" if spec.terminal == "final" else "target[any]"
                )
        if spec.min_probability is not None:
            from ..gp import coverage_probability

            add(coverage_probability(beta_lo, beta_hi), spec.min_probability, 1.0, "chance")

        ctx = CostContext(lower, upper, U, s, D, gp, disturbance, beta_lo, beta_hi)
        terms: CostTerms = spec.cost.build(ctx)
        objective = terms.value
        if t_slack.numel():
            objective = objective + float(options.terminal_penalty or 0.0) * ca.sum1(t_slack)
        if spec.implicit:
            objective = objective + options.w_pin * w_slack
        if spec.implicit and options.w_regularization > 0:
            objective = objective + options.w_regularization * ca.sum1(ca.vec(W[:, p:] - W[:, :p]))
        aux = terms.aux if terms.aux is not None else ca.SX(0, 1)
        if terms.g is not None:
            for k in range(terms.g.shape[0]):
                add(terms.g[k], float(terms.lbg[k]), float(terms.ubg[k]), f"cost[{k}]")
        self.n_cost_aux = int(aux.shape[0])
        self.n_tslack = int(t_slack.numel())
        self.n_beta = int(beta_vars.shape[0])
        x = ca.vertcat(ca.vec(Z.T), ca.vec(W.T), beta_vars, aux, t_slack)
        G = ca.vertcat(*g) if g else ca.SX(0, 1)
        self.lbg = np.array(lbg, dtype=float)
        self.ubg = np.array(ubg, dtype=float)
        self.labels = labels
        z_lo = np.where(spec.input_box.width > 0, -1.0, 0.0)
        self.lbx = np.concatenate(
            [
                np.tile(z_lo, D),
                np.full(self._n_w, -np.inf),
                [spec.beta_range[0]] * self.n_beta,
                terms.aux_lb,
                np.zeros(self.n_tslack),
            ]
        )
        self.ubx = np.concatenate(
            [
                np.tile(-z_lo, D),
                np.full(self._n_w, np.inf),
                [spec.beta_range[1]] * self.n_beta,
                terms.aux_ub,
                np.full(self.n_tslack, np.inf),
            ]
        )
        n_u = D * m
        sizes = {"z": n_u, "w": self._n_w, "beta": self.n_beta, "aux": self.n_cost_aux, "tslack": self.n_tslack}
        self.layout, k = {}, 0
        for key, size in sizes.items():
            self.layout[key] = slice(k, k + size)
            k += size
        self.n_x = int(x.shape[0])
        self.g_fn = ca.Function(f"{name}_g", [x, P], [G])
        self.cost_fn = ca.Function(f"{name}_cost", [x, P], [terms.value])
        self._all_tube = ca.Function(
            f"{name}_rows", [ca.vertcat(ca.vec(Z.T), ca.vec(W.T), beta_vars), P], [lower, upper]
        )
        # common subexpressions (e.g. the GP features of components sharing an input) once
        objective, G = ca.cse([objective, G])
        self._f_fn = ca.Function(f"{name}_f", [x, P], [objective])
        self._nlp = {"x": x, "p": P, "f": objective, "g": G}

    # ------------------------------------------------------------------ interface
    def functions(self) -> dict:
        """The NLP for :class:`verimpc.mpc.solvers.NLPSolver` (CasADi differentiates it)."""
        return {"nlp": self._nlp}

    def split(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        spec, L = self.spec, self.layout
        u = spec.u_center + spec.u_half * xs[L["z"]].reshape(spec.D, self.m)
        W = xs[L["w"]].reshape(-1, 2 * self.p).T if spec.implicit else np.zeros((2 * self.p, 0))
        return u, W, xs[L["beta"]], xs[L["aux"]], xs[L["tslack"]]

    def _initial_w(self, u: np.ndarray, pvec: np.ndarray, betas: np.ndarray, iterations: int = 4) -> np.ndarray:
        """A few fixed-point iterations of ``W <- bounds over the hulls of the tube built
        with W``, started from zero (monotone: it increases towards the least fixed point)."""
        spec, n, p = self.spec, self.n, self.p
        if not spec.implicit:
            return np.zeros(0)
        box_lo, box_hi = pvec[:n], pvec[n : 2 * n]
        gp = pvec[2 * n : 2 * n + spec.n_params]
        extra = [np.asarray(betas, dtype=float)] if spec.beta_fixed is None else [pvec[-1]]
        z = (np.asarray(u, dtype=float) - spec.u_center) / spec.u_half
        W = np.zeros((spec.D + spec.tail_moves, 2 * p))
        for _ in range(iterations):
            W_new = np.array(self._w_update(box_lo, box_hi, z, W, gp, *extra))
            if not np.all(np.isfinite(W_new)):
                break
            W = W_new
        return W.reshape(-1)

    def initial_point(self, inputs: np.ndarray, pvec: np.ndarray, betas: np.ndarray) -> np.ndarray:
        spec = self.spec
        u = np.clip(np.asarray(inputs, dtype=float).reshape(spec.D, self.m), spec.input_box.lower, spec.input_box.upper)
        b = np.asarray(betas, dtype=float).reshape(-1)
        z = (u - spec.u_center) / spec.u_half
        parts = [z.reshape(-1), self._initial_w(u, pvec, b), b]
        if self.n_cost_aux:
            parts.append(np.asarray(spec.cost.initial_aux(u), dtype=float).reshape(-1))
        if self.n_tslack:
            parts.append(np.full(self.n_tslack, _INITIAL_SLACK))
        return np.concatenate(parts)

    def shift(self, xs: np.ndarray, pvec: np.ndarray, lam_x: Any, lam_g: Any) -> tuple[np.ndarray, None, None]:
        """The previous inputs shifted by one move (primal only, rebuilt like a guess)."""
        u, _w, b, _aux, _ts = self.split(xs)
        return self.initial_point(np.vstack([u[1:], u[-1:]]), pvec, b), None, None

    def consistent(self, xs: np.ndarray, pvec: np.ndarray) -> np.ndarray:
        """Single shooting: every point is consistent with its inputs."""
        return xs

    def objective_and_constraints(self, xs: np.ndarray, pvec: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f, g)`` at a point (the NLP's objective, penalties included)."""
        return float(self._f_fn(xs, pvec)), np.array(self.g_fn(xs, pvec)).reshape(-1)

    def judged(self, xs: np.ndarray, pvec: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """``(point, f, g)`` of a point (it is its own plan)."""
        f, g = self.objective_and_constraints(xs, pvec)
        return xs, f, g

    def tube(self, xs: np.ndarray, pvec: np.ndarray, inputs: np.ndarray) -> Tube:
        spec = self.spec
        head = xs[: self.layout["beta"].stop]
        lo, hi = (np.array(v) for v in self._all_tube(head, pvec))
        rows = spec.D * spec.substeps + 1  # the plan's rows (a tail, if any, follows)
        times = np.arange(len(lo)) * (spec.h / spec.substeps)
        tube = Tube(
            lower=lo[:rows], upper=hi[:rows], times=times[:rows], h=spec.h, substeps=spec.substeps, inputs=inputs
        )
        if spec.tail_moves:
            tube.extra["tail"] = Tube(
                lower=lo[rows - 1 :],
                upper=hi[rows - 1 :],
                times=times[rows - 1 :],
                h=spec.h,
                substeps=spec.substeps,
                inputs=np.zeros((spec.tail_moves, 0)),
            )
        return tube
