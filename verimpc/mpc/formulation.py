"""The multiple-shooting NLP of the reachable-set MPC (24)/(27).

Why multiple shooting
---------------------
The tube of a plan is ``D * substeps`` RK4 steps of the embedding system (11) (eq. 23).
Inlining all of them into one expression of the inputs (single shooting) nests every
step into the next: each constraint then depends on every earlier input, the graph
grows to tens of thousands of nodes, and its derivatives are dense.  Here the box at
every integration point, ``(lo_i, hi_i)`` for ``i = 1 .. N``, is a decision variable,
and the tube is imposed by the *gap-closing* equalities

    (lo_{i+1}, hi_{i+1}) = step(lo_i, hi_i, u_{d(i)}, w_{d(i)})      (eq. 23, one RK4 step)

where ``step`` is one small ``casadi.Function`` (a few hundred nodes) reused through
``Function.map`` over the horizon.  Every constraint now touches one or two
integration points (obstacle avoidance on the hull of consecutive boxes), or the
``substeps + 1`` points of one move (disturbance pinning), so the Jacobian and the
exact Hessian of the Lagrangian are block-sparse and cheap; the optimum is the same as
the single-shooting NLP's (the lifted problem is equivalent).

Blocks (the named builders of :class:`MultipleShootingNLP`)
-----------------------------------------------------------
* ``_tube``: the step functions (plan: inputs ``u``; optional tail: the closed-loop
  ``pi_safe`` system without input) and the gap-closing constraints;
* ``_avoidance``: for every consecutive pair of integration boxes, the smooth
  disjunction "the hull avoids the unsafe box" (see :mod:`verimpc.mpc.reach_mpc`);
* ``_disturbance_pinning``: implicit providers (:class:`verimpc.mpc.GPSurrogate`): the
  hull of each move's boxes along the GP input coordinates is a decision variable (an
  equality with the smooth hull of the move's ``substeps + 1`` boxes), and the per-move
  disturbance box ``W_d`` equals the smooth tightest box of the GP bounds sampled on that
  hull (``MPCOptions.pinning="equality"``: log-sum-exp minimum/maximum of the samples, so
  it contains every sample; ``"penalty"``: containment inequalities plus the quadratic
  pinning penalty of the single-shooting formulation).  Lifting the hull makes the GP
  evaluations a function of four scalars per move, which keeps their exact Hessian
  small (without it, it was the largest block); the equality makes ``W_d`` a square,
  well-posed function of the tube instead of a variable held by a penalty among many
  nearly active sample constraints;
* ``_target``: the final (or some control-instant) box inside the target, optionally
  elastic;
* ``_chance``: the chance constraint of (27);
* ``_cost``: the cost object's expression (:mod:`verimpc.mpc.costs`), built on ``SX``
  symbols of the tube rows and called on the NLP's rows.

Every block is a small ``SX`` function of a few entries of the decision vector and the
parameters, mapped over its instances (integration points, segments, moves); the NLP's
exact gradient, Jacobian and Hessian of the Lagrangian are assembled from the blocks'
own small derivative functions (:mod:`verimpc.mpc.assembly`), which is what makes them
cheap and what :mod:`verimpc.mpc.codegen` compiles in seconds (letting CasADi
differentiate the whole expanded NLP gives derivative graphs 2-5 times larger, too large
to compile).  Decision vector layout: normalised inputs ``Z`` (``D*m``, per move),
disturbance boxes ``W`` (``(D+T)*2p``, implicit providers), ``beta_lo, beta_hi``
(Optimism), auxiliary cost variables, terminal slacks, move hulls, then the tube ``S``
(``2n`` per integration point after the initial box, which is a parameter: lower then
upper corner).

Block functions are built through :data:`verimpc.mpc.assembly.FUNCTIONS`: NLPs of one
process on the same model (Algorithm 1's goal and explore MPCs) get one function per
structure (the step, gap-closing, avoidance, hull and pinning blocks; named by the digest
of their graph) and one set of derivatives of it, and the disturbance pinning's numeric
update (``w_update``, never differentiated) is an ``MX`` composition of the move's hull and
the provider's pinning core instead of a second SX graph as large as the core.  The
functions evaluate bitwise as when every NLP built its own (``VERIMPC_SHARE_FUNCTIONS=0``).

What the solver returns is judged as a *plan*: :meth:`MultipleShootingNLP.consistent`
re-integrates the tube of the returned inputs (and moves the disturbance boxes to the
fixed point), so ``MPCResult.constraint_violation`` is the violation of the plan itself,
as single shooting would report it, not of the lifted iterate.

Numeric calls
-------------
A Monte Carlo solve (4-6 Ipopt iterations, some 15 ms) calls the rollout, the judgement
and the cost a dozen times from Python.  Through ``Function.__call__`` each numpy argument
and result is converted to and from a ``DM`` (20-40 us each, more than the small rollout's
own evaluation); :class:`NumericFunction` evaluates them through bound buffers instead,
the same function on the same doubles (so does :class:`verimpc.mpc.solvers.NLPSolver`
for the Ipopt call itself).  The tube of the point :meth:`MultipleShootingNLP.judged`
returned last is read from that point (its rows are the rollout of its inputs, boxes
and betas) instead of integrated again.  ``benchmarks/bench_setup.py`` measured the
``setup`` part of a Monte Carlo solve (parameters and the surrogate's refit, starting
points, judging the result, its tube) at 2.4-2.6 ms per solve with the per-call path and
1.4-1.6 ms with these (``FAST_SETUP``; the same records), of which the GP surrogate's refit
to the step's new data (:meth:`verimpc.mpc.GPSurrogate.values`) is now the largest part
(about 0.5 ms).

Warm start
----------
:meth:`MultipleShootingNLP.shift` turns a previous solution into the next start: the
inputs and disturbance boxes move one move forward (the last one repeated), the tube is
re-integrated from the new initial box (so the start satisfies the gap-closing
constraints exactly), and the multipliers of every per-move block move with them.
"""

from __future__ import annotations

import logging
import os
import threading
import weakref
from collections.abc import Sequence
from contextlib import nullcontext
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import casadi as ca
import numpy as np

from ..backend import lower_softmax, smooth_minmax, softmax, softmin
from ..boxes import Box, checked_coordinates
from ..reach import Tube, rk4_embedding_step
from ..system import MixedMonotoneSystem
from ..wbounds import ConstantBounds
from .assembly import FUNCTIONS, BlockNLP
from .costs import CostContext, CostTerms
from .options import MPCOptions
from .providers import ImplicitProvider

__all__ = ["MPCSpec", "MultipleShootingNLP", "INITIAL_SLACK", "NumericFunction", "FAST_SETUP"]

log = logging.getLogger("verimpc.mpc")

#: Start value of elastic target slacks above the violation of the initial guess.
INITIAL_SLACK = 0.1

#: The symbolic disturbance pinning of each implicit provider (see ``_pin_core``).
_PIN_CORES: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


#: The fast paths of a solve's set-up (issue 13), on unless the environment variable
#: ``VERIMPC_FAST_SETUP`` is ``0``; read at every call, so ``benchmarks/bench_setup.py``
#: runs both in one process.  Off: every numeric CasADi call goes through
#: ``Function.__call__`` and ``DM.full()`` (:class:`NumericFunction`), and nothing computed
#: for one call is reused by the next (:meth:`MultipleShootingNLP.tube` integrates the
#: judged point again, :meth:`verimpc.mpc.ReachMPC._judge_limits` recomputes).  Both give
#: the same numbers.
FAST_SETUP = os.environ.get("VERIMPC_FAST_SETUP", "1") != "0"


#: Statistics that a function buffer accumulates over its evaluations (see
#: :meth:`NumericFunction.stats`).
_COUNTERS = ("n_call_", "t_wall_", "t_proc_")


class NumericFunction:
    """A ``casadi.Function`` with dense inputs, evaluated on numpy arrays.

    ``Function.__call__`` converts every numpy argument to a ``DM`` and every result back
    (``DM.full()``): 20-40 us per argument and result in CasADi 3.8, more than the
    evaluation itself for the small rollout, judging and cost functions a solve calls
    a dozen times.  Through :meth:`casadi.Function.buffer` the arguments are copied into
    bound arrays (column-major, CasADi's order) and the results read from bound arrays:
    the same function evaluated on the same doubles, so the same numbers.

    Parameters
    ----------
    fn : casadi.Function
        Every input dense.

    Notes
    -----
    Calling returns one C-ordered ndarray of shape ``(size1_out(i), size2_out(i))`` per
    output (structural zeros filled in), as ``DM.full()``.  The buffers are per thread.
    With :data:`FAST_SETUP` off it calls ``fn`` and ``full()`` instead.
    """

    def __init__(self, fn: ca.Function) -> None:
        for i in range(fn.n_in()):
            if not fn.sparsity_in(i).is_dense():
                raise ValueError(f"input {i} of {fn.name()} is not dense")
        self.fn = fn
        self._shapes_in = [(fn.size1_in(i), fn.size2_in(i)) for i in range(fn.n_in())]
        self._defaults = [float(fn.default_in(i)) for i in range(fn.n_in())]
        self._out = []
        for i in range(fn.n_out()):
            sp = fn.sparsity_out(i)
            rows, cols = sp.get_triplet()
            self._out.append((sp.size1(), sp.size2(), None if sp.is_dense() else (np.asarray(rows), np.asarray(cols))))
        self._local = threading.local()

    @staticmethod
    def cached(cache: dict, fn: ca.Function) -> NumericFunction:
        """The :class:`NumericFunction` of ``fn`` kept in ``cache`` (keyed by the function
        object: a function replaced by another, e.g. by its compiled twin, gets its own)."""
        hit = cache.get(id(fn))
        if hit is None or hit.fn is not fn:
            hit = cache[id(fn)] = NumericFunction(fn)
        return hit

    def _buffers(self) -> tuple:
        loc = self._local
        if getattr(loc, "evaluate", None) is None:
            inp = [np.zeros(r * c) for r, c in self._shapes_in]
            res = [np.zeros(self.fn.nnz_out(i)) for i in range(self.fn.n_out())]
            buf, evaluate = self.fn.buffer()
            for i, a in enumerate(inp):
                buf.set_arg(i, memoryview(a))  # type: ignore[call-arg, arg-type]
            for i, r in enumerate(res):
                buf.set_res(i, memoryview(r))  # type: ignore[call-arg, arg-type]
            loc.buf, loc.evaluate, loc.inp, loc.res = buf, evaluate, inp, res
            loc.calls, loc.stats_of, loc.totals, loc.last_stats = 0, -1, {}, {}
        return loc.buf, loc.evaluate, loc.inp, loc.res

    def stats(self) -> dict:
        """``fn.stats()`` of this thread's last evaluation (a solver's return status,
        iterations, call counts and timings).

        A buffer keeps its statistics in its own memory and, unlike a call, does not reset
        the call counters and timers (``n_call_*``, ``t_wall_*``, ``t_proc_*``) between
        evaluations: they are returned as the differences since the previous ``stats()`` of
        this thread, i.e. of the last evaluation when asked after each one (as
        :class:`verimpc.mpc.solvers.NLPSolver` does)."""
        loc = self._local
        if not FAST_SETUP or getattr(loc, "buf", None) is None:
            return dict(self.fn.stats())
        if loc.stats_of == loc.calls:  # asked again about the same evaluation
            return dict(loc.last_stats)
        raw = dict(loc.buf.stats())
        totals = {k: v for k, v in raw.items() if k.startswith(_COUNTERS) and isinstance(v, (int, float))}
        out = {**raw, **{k: v - loc.totals.get(k, 0) for k, v in totals.items()}}
        loc.totals, loc.last_stats, loc.stats_of = totals, out, loc.calls
        return dict(out)

    def __call__(self, *args: Any) -> list[np.ndarray]:
        if len(args) != len(self._shapes_in):
            raise ValueError(f"{self.fn.name()} takes {len(self._shapes_in)} arguments, got {len(args)}")
        if not FAST_SETUP:
            return [v.full() for v in self.fn.call(list(args))]
        buf, evaluate, inp, res = self._buffers()
        for i, (a, x, (r, c)) in enumerate(zip(inp, args, self._shapes_in, strict=True)):
            v = np.asarray(x, dtype=float)
            if v.size == 0 and a.size:  # an empty argument is the input's default, as for CasADi
                a[:] = self._defaults[i]
            elif r == 1 or c == 1:  # a vector: either way round, as CasADi takes it
                if v.size != a.size:
                    raise ValueError(f"{self.fn.name()}: an argument of size {v.size} for an input of size {a.size}")
                a[:] = v.reshape(-1)
            elif v.shape == (r, c):
                a[:] = v.T.reshape(-1)  # column-major, as CasADi stores a matrix
            else:
                raise ValueError(f"{self.fn.name()}: an argument of shape {v.shape} for an input of shape ({r}, {c})")
        self._local.calls += 1
        evaluate()
        if buf.ret() != 0:
            raise RuntimeError(f"evaluation of {self.fn.name()} failed")
        out = []
        for values, (r, c, nz) in zip(res, self._out, strict=True):
            if nz is None:
                out.append(np.array(values.reshape(c, r).T, order="C"))
            else:
                full = np.zeros((r, c))
                full[nz[0], nz[1]] = values
                out.append(full)
        return out


@dataclass(frozen=True)
class MPCSpec:
    """The problem data of one MPC (24)/(27), validated by :class:`verimpc.mpc.ReachMPC`.

    Attributes
    ----------
    system : MixedMonotoneSystem
    disturbance : provider
        Explicit (``bounds(lower, upper, params, beta_lo, beta_hi)``) or implicit
        (:class:`~verimpc.mpc.providers.ImplicitProvider`) disturbance provider.
    D, h, substeps : int, float, int
    input_box : Box
    target_set : Box or None
    unsafe_sets : tuple of Box
    cost : cost object (:mod:`verimpc.mpc.costs`)
    beta_fixed : float or None
        A fixed confidence multiplier (an NLP parameter), or None for the decision
        variables ``beta_lo, beta_hi`` in ``beta_range`` (eq. 27).
    beta_range : (float, float)
    min_probability : float or None
    terminal : {"final", "any"}
    tail_system : MixedMonotoneSystem or None
    tail_moves : int
    name : str
    """

    system: MixedMonotoneSystem
    disturbance: Any
    D: int
    h: float
    substeps: int
    input_box: Box
    target_set: Box | None
    unsafe_sets: tuple
    cost: Any
    beta_fixed: float | None
    beta_range: tuple
    min_probability: float | None
    terminal: str
    tail_system: MixedMonotoneSystem | None
    tail_moves: int
    name: str

    @cached_property
    def implicit(self) -> bool:
        """Whether the provider is implicit (computed once: an ``isinstance`` check against
        the runtime protocol costs some 20 us, and a solve asks it a dozen times)."""
        return isinstance(self.disturbance, ImplicitProvider)

    @property
    def n_params(self) -> int:
        return int(self.disturbance.n_params)

    @property
    def n_rows(self) -> int:
        """Integration points of plan and tail, initial box excluded."""
        return (self.D + self.tail_moves) * self.substeps

    @property
    def u_center(self) -> np.ndarray:
        return self._u_scaling[0].copy()

    @property
    def u_half(self) -> np.ndarray:
        """Half the input box's widths (1 where it is flat), read-only."""
        return self._u_scaling[1]

    @cached_property
    def _u_scaling(self) -> tuple[np.ndarray, np.ndarray]:
        half = np.where(self.input_box.width > 0, 0.5 * self.input_box.width, 1.0)
        half.flags.writeable = False
        return self.input_box.center.copy(), half


def _shift(values: np.ndarray, blocks: Sequence[tuple[int, int, int]]) -> np.ndarray:
    """Shift every ``(offset, size, per_move)`` segment of ``values`` by one move (the
    last move repeated)."""
    out = np.array(values, dtype=float, copy=True)
    for offset, size, per_move in blocks:
        if per_move and size > per_move:
            seg = values[offset : offset + size]
            out[offset : offset + size] = np.concatenate([seg[per_move:], seg[-per_move:]])
    return out


def _take(v: Any, start: int, stop: int) -> Any:
    """``v[start:stop]`` as a column (empty when ``stop <= start``; CasADi slices a 1x1
    matrix into a row)."""
    if stop <= start:
        return type(v)(0, 1)
    return v[start:stop]


class MultipleShootingNLP:
    """The NLP of (24)/(27) in multiple-shooting form (see the module docstring).

    Parameters
    ----------
    spec : MPCSpec
    options : MPCOptions

    Attributes
    ----------
    blocks : BlockNLP
        The constraint/objective blocks (:mod:`verimpc.mpc.assembly`).
    n_x : int
    lbx, ubx, lbg, ubg : ndarray
    labels : list of str
        One per constraint.
    layout : dict of slices
        Where ``z``, ``w``, ``beta``, ``aux``, ``tslack`` and the tube ``s`` sit in ``x``.
    """

    def __init__(self, spec: MPCSpec, options: MPCOptions) -> None:
        self.spec, self.options = spec, options
        s = spec.substeps
        self.n, self.m, self.p = spec.system.n, spec.system.m, spec.system.p
        self.N = spec.D * s  # plan integration points (after the initial box)
        self.NT = spec.tail_moves * s  # tail integration points
        self._layout()
        self._implicit_gaps: dict[str, ca.Function] = {}  # integrator="trapezoidal"
        self.blocks = BlockNLP(self.n_x, self.n_p, f"{spec.name}_nlp")
        self._tube()
        self._avoidance()
        self._disturbance_pinning()
        self._target()
        self._chance()
        self._cost()
        self._bounds()
        self._rollout = self._rollout_function()
        self._functions: dict | None = None
        self._judge_fn: ca.Function | None = None
        self._numeric: dict[int, NumericFunction] = {}
        self._judged_point: tuple[bytes, bytes] | None = None  # (x, p) of the last judged point
        self.compile_report: Any = None

    # ------------------------------------------------------------------- layout
    def _layout(self) -> None:
        spec, n, m, p = self.spec, self.n, self.m, self.p
        D, T = spec.D, spec.tail_moves
        self._cost_terms()  # sizes of the cost's auxiliary variables
        self.n_beta = 2 if spec.beta_fixed is None else 0
        self.n_tslack = self._n_target_rows() if self.options.terminal_penalty is not None else 0
        # the hull of each move's boxes along every GP input coordinate (lower, upper)
        self.hull_coords = [c for idx in spec.disturbance.inputs for c in idx] if spec.implicit else []
        self.n_hull = 2 * len(self.hull_coords)
        sizes = {
            "z": D * m,
            "w": (D + T) * 2 * p if spec.implicit else 0,
            "beta": self.n_beta,
            "aux": self.n_cost_aux,
            "tslack": self.n_tslack,
            "hull": (D + T) * self.n_hull,
            "s": (self.N + self.NT) * 2 * n,
        }
        self.layout, k = {}, 0
        for name, size in sizes.items():
            self.layout[name] = slice(k, k + size)
            k += size
        self.n_x = k
        self.n_p = 2 * n + spec.n_params + (1 if spec.beta_fixed is not None else 0)

    def _iz(self, d: int) -> np.ndarray:
        return self.layout["z"].start + d * self.m + np.arange(self.m)

    def _iw(self, d: int) -> np.ndarray:
        return self.layout["w"].start + d * 2 * self.p + np.arange(2 * self.p)

    def _ib(self) -> np.ndarray:
        return self.layout["beta"].start + np.arange(self.n_beta)

    def _irow(self, i: int) -> np.ndarray:
        """Indices of tube row ``i`` in ``(x, p)``: row 0 is the initial box (parameters)."""
        if i == 0:
            return self.n_x + np.arange(2 * self.n)
        return self.layout["s"].start + (i - 1) * 2 * self.n + np.arange(2 * self.n)

    def _ihull(self, d: int) -> np.ndarray:
        return self.layout["hull"].start + d * self.n_hull + np.arange(self.n_hull)

    def _p_gp(self) -> np.ndarray:
        return 2 * self.n + np.arange(self.spec.n_params)

    def _p_beta(self) -> np.ndarray:
        return np.array([self.n_p - 1]) if self.spec.beta_fixed is not None else np.zeros(0, dtype=int)

    def _views(self, x: Any, p: Any) -> dict:
        """Symbolic views of a full decision vector and parameter vector."""
        spec, n, m, L = self.spec, self.n, self.m, self.layout
        D, T = spec.D, spec.tail_moves
        rows = ca.horzcat(p[: 2 * n], ca.reshape(x[L["s"]], 2 * n, self.N + self.NT))
        z = ca.reshape(x[L["z"]], m, D)
        u = ca.repmat(ca.DM(spec.u_center), 1, D) + z * ca.repmat(ca.DM(spec.u_half), 1, D)
        if spec.beta_fixed is None:
            blo, bhi = x[L["beta"]][0], x[L["beta"]][1]
        else:
            blo = bhi = p[self.n_p - 1]
        W = ca.reshape(x[L["w"]], 2 * self.p, D + T) if spec.implicit else None
        return {
            "rows": rows,
            "u": u,
            "W": W,
            "beta_lo": blo,
            "beta_hi": bhi,
            "gp": p[2 * n : 2 * n + spec.n_params],
            "aux": x[L["aux"]],
            "tslack": x[L["tslack"]],
        }

    def _function(
        self, stem: str, inputs: list, outputs: list, opts: dict | None = None, names: tuple = ()
    ) -> ca.Function:
        """A block (or step) function ``inputs -> outputs``, shared with every NLP of the
        process that builds one of the same structure (:data:`verimpc.mpc.assembly.
        FUNCTIONS`; named ``<stem>_<digest>``, or ``<spec.name>_<stem>`` with the cache
        disabled)."""
        return FUNCTIONS.function(f"{self.spec.name}_{stem}", stem, inputs, outputs, opts, names)

    def _smooth_ctx(self):
        return smooth_minmax(self.options.smooth) if self.options.smooth > 0 else nullcontext()

    # ---------------------------------------------------------------- the tube
    def _step_function(self, system: MixedMonotoneSystem, stem: str) -> ca.Function:
        """One RK4 step of the embedding system (eq. 23 over ``h / substeps``):
        ``(xx (2n), u (m), wp) -> xx_next`` with ``wp`` the move's disturbance box
        ``(w_lo, w_hi)`` (implicit providers) or ``(params, beta_lo, beta_hi)``."""
        spec, n, p = self.spec, self.n, self.p
        ngp = spec.n_params
        xx = ca.SX.sym("xx", 2 * n)
        u = ca.SX.sym("u", system.m)
        if spec.implicit:
            wp = ca.SX.sym("w", 2 * p)
            bounds: Any = ConstantBounds(wp[:p], wp[p:])
        else:
            wp = ca.SX.sym("prm", ngp + 2)
            provider = spec.disturbance

            def bounds(lower, upper):
                return provider.bounds(lower, upper, _take(wp, 0, ngp), wp[ngp], wp[ngp + 1])

        dt = spec.h / spec.substeps
        if self.options.integrator == "trapezoidal":
            from .authors import trapezoidal_functions

            name = f"{spec.name}_{stem}"
            with self._smooth_ctx():
                step, self._implicit_gaps[name] = trapezoidal_functions(system, xx, u, wp, dt, bounds, name)
            return step
        with self._smooth_ctx():
            lo, hi = rk4_embedding_step(system, xx[:n], xx[n:], u, dt, bounds)
        return self._function(stem, [xx, u, wp], [ca.vertcat(lo, hi)], {"cse": True}, (["xx", "u", "w"], ["xx_next"]))

    def _gap_block(self, step: ca.Function, stem: str, with_input: bool) -> ca.Function:
        """``vx = (row_i, [z_d], [W_d | betas], row_{i+1}), vp = ([params, beta]) ->
        step(row_i, u, w) - row_{i+1}`` (the gap-closing constraint)."""
        spec, n, m = self.spec, self.n, self.m
        parts = [ca.SX.sym("row", 2 * n)]
        if with_input:
            parts.append(ca.SX.sym("z", m))
        if spec.implicit:
            parts.append(ca.SX.sym("w", 2 * self.p))
        elif self.n_beta:
            parts.append(ca.SX.sym("beta", 2))
        parts.append(ca.SX.sym("next", 2 * n))
        vx = ca.vertcat(*parts)
        n_vp = 0 if spec.implicit else spec.n_params + (1 if spec.beta_fixed is not None else 0)
        vp = ca.SX.sym("vp", n_vp)
        u = ca.DM(spec.u_center) + ca.DM(spec.u_half) * parts[1] if with_input else ca.SX(0, 1)
        if spec.implicit:
            wp = parts[-2]
        elif self.n_beta:
            wp = ca.vertcat(vp, parts[-2])
        else:
            wp = ca.vertcat(_take(vp, 0, spec.n_params), vp[-1], vp[-1])
        implicit = self._implicit_gaps.get(step.name())
        gap = implicit(parts[0], u, wp, parts[-1]) if implicit is not None else step(parts[0], u, wp) - parts[-1]
        return self._function(stem, [vx, vp], [gap, ca.SX(0.0)], {"cse": True})

    def _tube(self) -> None:
        spec, s = self.spec, self.spec.substeps
        D, T = spec.D, spec.tail_moves
        self.f_step = self._step_function(spec.system, "step")
        self.f_tail: ca.Function | None = None
        if T:
            assert spec.tail_system is not None  # validated by ReachMPC
            self.f_tail = self._step_function(spec.tail_system, "tail_step")
        vp = None if spec.implicit else np.concatenate([self._p_gp(), self._p_beta()])[None, :]

        def index(i: int, d: int, with_input: bool) -> np.ndarray:
            parts = [self._irow(i)]
            if with_input:
                parts.append(self._iz(d))
            if spec.implicit:
                parts.append(self._iw(d))
            elif self.n_beta:
                parts.append(self._ib())
            parts.append(self._irow(i + 1))
            return np.concatenate(parts)

        two_n = 2 * self.n
        fn = self._gap_block(self.f_step, "gap", True)
        ix = np.stack([index(i, i // s, True) for i in range(self.N)])
        self.blocks.add("dynamics", fn, ix, vp, labels=lambda k, j: f"dyn[{k}][{j}]", per_move=two_n * s)
        if self.f_tail is not None:
            fn_t = self._gap_block(self.f_tail, "gap_tail", False)
            ix_t = np.stack([index(i, D + (i - self.N) // s, False) for i in range(self.N, self.N + self.NT)])
            self.blocks.add("dynamics_tail", fn_t, ix_t, vp, labels=lambda k, j: f"dyn_tail[{k}][{j}]")

    # ---------------------------------------------------------------- avoidance
    def _avoidance(self) -> None:
        """The hull of every two consecutive integration boxes avoids every unsafe box:
        ``lower_softmax(separating sides) >= avoid_margin`` (conservative smooth max)."""
        spec, n = self.spec, self.n
        tau = self.options.smoothing
        vx = ca.SX.sym("rows", 4 * n)
        a, b = vx[: 2 * n], vx[2 * n :]
        outs, which = [], []
        for j, unsafe in enumerate(spec.unsafe_sets):
            sides = []
            for c in checked_coordinates(unsafe):
                if np.isfinite(unsafe.lower[c]):
                    sides.append(unsafe.lower[c] - softmax([a[n + c], b[n + c]], tau))
                if np.isfinite(unsafe.upper[c]):
                    sides.append(softmin([a[c], b[c]], tau) - unsafe.upper[c])
            if sides:
                outs.append(lower_softmax(sides, tau))
                which.append(j)
        if not outs:
            return
        fn = self._function("avoid", [vx, ca.SX.sym("vp", 0)], [ca.vertcat(*outs), ca.SX(0.0)], {"cse": True})
        margin = self.options.avoid_margin
        J = len(which)
        for label, first, last, per_move in (
            ("avoid", 0, self.N, J * spec.substeps),
            ("avoid_tail", self.N, self.N + self.NT, 0),
        ):
            if last > first:
                ix = np.stack([np.concatenate([self._irow(i), self._irow(i + 1)]) for i in range(first, last)])
                self.blocks.add(
                    label,
                    fn,
                    ix,
                    lbg=margin,
                    ubg=np.inf,
                    labels=[f"avoid[{which[q]}][{first + k}]" for k in range(last - first) for q in range(J)],
                    per_move=per_move,
                )

    # ------------------------------------------------------ disturbance pinning
    def _hull_exprs(self, blk: Any) -> list:
        """The hull of a move's boxes ``blk`` (2n, s+1) along the GP input coordinates:
        ``[lo_c, hi_c for c in hull_coords]`` (conservative smooth min/max)."""
        n, s = self.n, self.spec.substeps
        tau_h = 0.2 * self.options.smoothing
        out = []
        for c in self.hull_coords:
            out.append(softmin([blk[c, r] for r in range(s + 1)], tau_h))
            out.append(softmax([blk[n + c, r] for r in range(s + 1)], tau_h))
        return out

    def _pin_core(self) -> tuple[ca.Function, list]:
        """``(hull, W_d, gp, beta_lo, beta_hi) -> (g, penalty, W_tight)``: ``W_d`` contains
        the sampled GP bounds over the hull of the move's boxes (constraints ``g >= 0``),
        the pinning penalty and the tightest such box; and the labels of ``g``.

        Built once per provider and smoothing and shared by the NLPs built on it (goal,
        explore): its symbolic GP evaluations are the slowest part of a build, and they
        depend only on the provider's structure (its data are parameters)."""
        p = self.p
        provider = self.spec.disturbance
        tau_w = 0.2 * self.options.smoothing
        key = (tau_w, tuple(self.hull_coords))
        try:
            per = _PIN_CORES.setdefault(provider, {})
        except TypeError:  # a provider that cannot be weakly referenced: no sharing
            per = {}
        if key in per:
            return per[key]
        hull = ca.SX.sym("hull", self.n_hull)
        w = ca.SX.sym("w", 2 * p)
        gp = ca.SX.sym("gp", self.spec.n_params)
        blo, bhi = ca.SX.sym("beta_lo"), ca.SX.sym("beta_hi")
        g: list = []
        pen: Any = 0.0
        labels: list = []
        w_next: list = [None] * (2 * p)
        k = 0
        for i, idx in enumerate(provider.inputs):
            lo_s = [hull[k + 2 * j] for j in range(len(idx))]
            hi_s = [hull[k + 2 * j + 1] for j in range(len(idx))]
            k += 2 * len(idx)
            lows, highs = provider.sample_bounds(i, lo_s, hi_s, gp, blo, bhi)
            # W_d must contain the bounds at every sample; the penalty pins it to the
            # tightest such box (inequalities alone leave it free along directions the
            # cost ignores, which stalls the solver; the penalty vanishes at the tight box)
            g += [val - w[i] for val in lows] + [w[p + i] - val for val in highs]
            labels += [f"wlo[{i}][{q}]" for q in range(len(lows))] + [f"whi[{i}][{q}]" for q in range(len(highs))]
            lo_t, hi_t = softmin(lows, tau_w), softmax(highs, tau_w)
            pen = pen + (lo_t - w[i]) ** 2 + (w[p + i] - hi_t) ** 2
            w_next[i], w_next[p + i] = lo_t, hi_t
        fn = ca.Function(
            "pin_core",
            [hull, w, gp, blo, bhi],
            [ca.vertcat(*g), pen, ca.vertcat(*w_next)],
            {"cse": True},
        )
        per[key] = (fn, labels)
        return fn, labels

    def _disturbance_pinning(self) -> None:
        """Implicit providers: the hull of every move's boxes is a decision variable
        (``hull_d = smooth hull of the move's rows``, an equality), and ``W_d`` must
        contain the GP bounds sampled on it.  Lifting the hull keeps the expensive GP
        evaluations a function of a few scalars, so their Hessian stays small."""
        spec, n, s = self.spec, self.n, self.spec.substeps
        D, T = spec.D, spec.tail_moves
        self.f_pin = None
        if not spec.implicit:
            return
        n_rows = 2 * n * (s + 1)
        # hull_d = hull(rows of move d)
        vx = ca.SX.sym("vx", n_rows + self.n_hull)
        blk = ca.reshape(vx[:n_rows], 2 * n, s + 1)
        hull_fn = self._function(
            "hull",
            [vx, ca.SX.sym("vp", 0)],
            [ca.vertcat(*self._hull_exprs(blk)) - vx[n_rows:], ca.SX(0.0)],
            {"cse": True},
        )
        # W_d contains the sampled bounds over hull_d
        vx2 = ca.SX.sym("vx", self.n_hull + 2 * self.p + self.n_beta)
        vp = ca.SX.sym("vp", spec.n_params + (1 if spec.beta_fixed is not None else 0))
        hull, w = vx2[: self.n_hull], vx2[self.n_hull : self.n_hull + 2 * self.p]
        blo, bhi = (vx2[-2], vx2[-1]) if self.n_beta else (vp[-1], vp[-1])
        core, labels = self._pin_core()
        g, pen, wn_h = core(hull, w, _take(vp, 0, spec.n_params), blo, bhi)
        equality = self.options.pinning == "equality"
        if equality:  # W_d is the (smooth) tightest box: a square, well-posed system
            labels = [f"w_lo[{i}]" for i in range(self.p)] + [f"w_hi[{i}]" for i in range(self.p)]
            pin_fn = self._function("pin", [vx2, vp], [wn_h - w, ca.SX(0.0)], {"cse": True})
        else:
            pin_fn = self._function("pin", [vx2, vp], [g, pen], {"cse": True})
        # the same map for numeric fixed-point iterations: (rows, W_d, gp, betas) -> W_d',
        # an MX composition of the move's hull and the shared core (it is never
        # differentiated, so it needs no SX graph of its own: building and hashing one, as
        # large as the core, was a tenth of the icy vehicle's build)
        blk2 = ca.SX.sym("rows", 2 * n, s + 1)
        hull_of = ca.Function("hull_of_rows", [blk2], [ca.vertcat(*self._hull_exprs(blk2))], {"cse": True})
        rows_mx, w_mx, gp_mx = (
            ca.MX.sym("rows", 2 * n, s + 1),
            ca.MX.sym("w", 2 * self.p),
            ca.MX.sym("gp", spec.n_params),
        )
        b_mx = [ca.MX.sym("beta_lo"), ca.MX.sym("beta_hi")]
        _g, _pen, wn = core(hull_of(rows_mx), w_mx, gp_mx, *b_mx)
        self.f_pin = ca.Function(f"{spec.name}_w_update", [rows_mx, w_mx, gp_mx, *b_mx], [wn])
        vp_idx = np.concatenate([self._p_gp(), self._p_beta()])[None, :]
        for suffix, moves, plan in (("", range(D), True), ("_tail", range(D, D + T), False)):
            if not len(moves):
                continue
            ix_h = np.stack(
                [
                    np.concatenate([*(self._irow(i) for i in range(d * s, (d + 1) * s + 1)), self._ihull(d)])
                    for d in moves
                ]
            )
            self.blocks.add(
                f"hull{suffix}",
                hull_fn,
                ix_h,
                labels=[f"hull[{q}]@{d}" for d in moves for q in range(self.n_hull)],
                per_move=self.n_hull if plan else 0,
            )
            ix_p = np.stack([np.concatenate([self._ihull(d), self._iw(d), self._ib()]) for d in moves])
            self.blocks.add(
                f"pin{suffix}",
                pin_fn,
                ix_p,
                vp_idx,
                lbg=0.0,
                ubg=0.0 if equality else np.inf,
                labels=[f"{lab}@{d}" for d in moves for lab in labels],
                f_weight=0.0 if equality else self.options.w_pin,
                per_move=len(labels) if plan else 0,
            )

    # ------------------------------------------------------------------- target
    def _n_target_rows(self) -> int:
        spec = self.spec
        if spec.target_set is None:
            return 0
        if spec.terminal == "any":
            return 1
        t = spec.target_set
        return int(np.sum(np.isfinite(t.lower)) + np.sum(np.isfinite(t.upper)))

    def _target_exprs(self, rows: Any) -> list:
        """The target slacks (``>= terminal_margin`` when met) on the row matrix."""
        spec, n, s = self.spec, self.n, self.spec.substeps
        target = spec.target_set
        assert target is not None
        tau = self.options.smoothing
        idx = [self.N] if spec.terminal == "final" else [d * s for d in range(1, spec.D + 1)]
        per_row = []
        for r in idx:
            slacks = []
            for c in range(n):
                if np.isfinite(target.lower[c]):
                    slacks.append(rows[c, r] - target.lower[c])
                if np.isfinite(target.upper[c]):
                    slacks.append(target.upper[c] - rows[n + c, r])
            per_row.append(slacks)
        if spec.terminal == "final":
            return list(per_row[0])
        worst = [softmin(sl, tau) for sl in per_row if sl]
        return [lower_softmax(worst, tau)] if worst else []

    def _full_block(self, name: str, build, **kw: Any) -> None:
        """A single-instance block over the whole ``(x, p)``."""
        x, p = ca.SX.sym("x", self.n_x), ca.SX.sym("p", self.n_p)
        g, f = build(self._views(x, p))
        g = ca.vertcat(*g) if isinstance(g, list) else g
        fn = self._function(name, [x, p], [g, f], {"cse": True})
        self.blocks.add(name, fn, np.arange(self.n_x), np.arange(self.n_p), **kw)

    def _target(self) -> None:
        spec = self.spec
        self.f_target = None
        if spec.target_set is None or not self._n_target_rows():
            return
        rows_sx = ca.SX.sym("rows", 2 * self.n, self.N + self.NT + 1)
        self.f_target = ca.Function(f"{spec.name}_target", [rows_sx], [ca.vertcat(*self._target_exprs(rows_sx))])

        def build(v):
            tg = self.f_target(v["rows"])
            return (tg + v["tslack"] if self.n_tslack else tg), ca.SX(0.0)

        n_rows = self._n_target_rows()
        labels = [f"target[{k}]" for k in range(n_rows)] if spec.terminal == "final" else ["target[any]"]
        self._full_block("target", build, lbg=self.options.terminal_margin, ubg=np.inf, labels=labels)

    # ------------------------------------------------------------------- chance
    def _chance(self) -> None:
        if self.spec.min_probability is None:
            return
        from ..gp import coverage_probability

        def build(v):
            return coverage_probability(v["beta_lo"], v["beta_hi"]), ca.SX(0.0)

        self._full_block("chance", build, lbg=self.spec.min_probability, ubg=1.0, labels=["chance"])

    # --------------------------------------------------------------------- cost
    def _cost_terms(self) -> None:
        """The cost object's expression as a function of the tube rows (SX)."""
        spec = self.spec
        R = self.N + self.NT + 1
        n, m = spec.system.n, spec.system.m
        lower, upper = ca.SX.sym("lower", R, n), ca.SX.sym("upper", R, n)
        inputs = ca.SX.sym("inputs", spec.D, m)
        gp = ca.SX.sym("gp", spec.n_params)
        blo, bhi = ca.SX.sym("beta_lo"), ca.SX.sym("beta_hi")
        ctx = CostContext(lower, upper, inputs, spec.substeps, spec.D, gp, spec.disturbance, blo, bhi)
        terms: CostTerms = spec.cost.build(ctx)
        aux = terms.aux if terms.aux is not None else ca.SX(0, 1)
        g = terms.g if terms.g is not None else ca.SX(0, 1)
        self._f_cost = ca.Function(
            f"{spec.name}_cost_terms", [lower, upper, inputs, gp, blo, bhi, aux], [terms.value, g], {"cse": True}
        )
        self.n_cost_aux = int(aux.shape[0])
        self._cost_bounds = (np.asarray(terms.aux_lb, float), np.asarray(terms.aux_ub, float))
        self._cost_g_bounds = (np.asarray(terms.lbg, float), np.asarray(terms.ubg, float), int(g.shape[0]))

    def _cost_value(self, v: dict) -> tuple[Any, Any]:
        n = self.n
        return self._f_cost(
            v["rows"][:n, :].T, v["rows"][n:, :].T, v["u"].T, v["gp"], v["beta_lo"], v["beta_hi"], v["aux"]
        )

    def _cost(self) -> None:
        spec, o = self.spec, self.options

        def build(v):
            value, g = self._cost_value(v)
            if self.n_tslack:
                value = value + float(o.terminal_penalty) * ca.sum1(v["tslack"])
            if spec.implicit and o.w_regularization > 0:
                W = v["W"]
                value = value + o.w_regularization * ca.sum1(ca.vec(W[self.p :, :] - W[: self.p, :]))
            return g, value

        lbg, ubg, k = self._cost_g_bounds
        self._full_block("cost", build, lbg=lbg, ubg=ubg, labels=[f"cost[{j}]" for j in range(k)])
        x, p = ca.SX.sym("x", self.n_x), ca.SX.sym("p", self.n_p)
        self.cost_fn = ca.Function(f"{spec.name}_cost_value", [x, p], [self._cost_value(self._views(x, p))[0]])

    # ------------------------------------------------------------------- bounds
    def _bounds(self) -> None:
        spec, L = self.spec, self.layout
        z_lo = np.where(spec.input_box.width > 0, -1.0, 0.0)
        lbx, ubx = np.full(self.n_x, -np.inf), np.full(self.n_x, np.inf)
        lbx[L["z"]], ubx[L["z"]] = np.tile(z_lo, spec.D), np.tile(-z_lo, spec.D)
        lbx[L["beta"]], ubx[L["beta"]] = spec.beta_range
        lbx[L["aux"]], ubx[L["aux"]] = self._cost_bounds
        lbx[L["tslack"]] = 0.0
        self.lbx, self.ubx = lbx, ubx
        self.lbg, self.ubg, self.labels = self.blocks.lbg, self.blocks.ubg, self.blocks.labels
        # how a *plan* is judged (ReachMPC._judge): an equality-pinned disturbance box only
        # has to contain the tightest box (``W_d >= tight`` is conservative for the tube),
        # so the pin rows ``tight - W_d = 0`` count one-sided there: ``w_lo`` rows may be
        # positive (lower corner below the tight one), ``w_hi`` rows negative
        self.judge_lbg, self.judge_ubg = self.lbg.copy(), self.ubg.copy()
        if spec.implicit and self.options.pinning == "equality":
            for k, lab in enumerate(self.labels):
                if lab.startswith("w_lo["):
                    self.judge_ubg[k] = np.inf
                elif lab.startswith("w_hi["):
                    self.judge_lbg[k] = -np.inf
        two_n, s = 2 * self.n, spec.substeps
        self._x_shift = [
            (L["z"].start, spec.D * self.m, self.m),
            (L["w"].start, spec.D * 2 * self.p if spec.implicit else 0, 2 * self.p),
            (L["hull"].start, spec.D * self.n_hull, self.n_hull),
            (L["s"].start, self.N * two_n, two_n * s),
        ]
        self._g_shift = [(b.offset, b.size, b.per_move) for b in self.blocks.blocks]

    # ------------------------------------------------------------------ numerics
    def _rollout_function(self) -> ca.Function:
        """``(x0_lo, x0_hi, Z (m, D), W (2p, D+T), gp, beta_lo, beta_hi) -> (rows (2n,
        N+NT+1), W' (2p, D+T), target slacks)``: the tube of given inputs and disturbance
        boxes, the tightest boxes over it (one fixed-point step) and its target slacks."""
        spec, n, p = self.spec, self.n, self.p
        D, T, s = spec.D, spec.tail_moves, spec.substeps
        x0_lo, x0_hi = ca.MX.sym("x0_lo", n), ca.MX.sym("x0_hi", n)
        Z = ca.MX.sym("Z", self.m, D)
        W = ca.MX.sym("W", 2 * p, D + T)
        gp = ca.MX.sym("gp", spec.n_params)
        blo, bhi = ca.MX.sym("beta_lo"), ca.MX.sym("beta_hi")
        U = ca.repmat(ca.DM(spec.u_center), 1, D) + Z * ca.repmat(ca.DM(spec.u_half), 1, D)
        xx0 = ca.vertcat(x0_lo, x0_hi)
        prm = ca.vertcat(gp, blo, bhi)

        def w_cols(moves):
            return W[:, [d for d in moves for _ in range(s)]] if spec.implicit else prm

        u_cols = U[:, [d for d in range(D) for _ in range(s)]]
        plan = self.f_step.mapaccum(self.N)(xx0, u_cols, w_cols(range(D)))
        rows = ca.horzcat(xx0, plan)
        if self.f_tail is not None:
            tail = self.f_tail.mapaccum(self.NT)(plan[:, -1], ca.MX(0, self.NT), w_cols(range(D, D + T)))
            rows = ca.horzcat(rows, tail)
        if self.f_pin is not None:
            blocks = ca.horzcat(*[rows[:, d * s : (d + 1) * s + 1] for d in range(D + T)])
            w_next = self.f_pin.map(D + T)(blocks, W, gp, blo, bhi)
        else:
            w_next = ca.MX(2 * p, 0)
        tg = self.f_target(rows) if self.f_target is not None else ca.MX(0, 1)
        if self.n_hull:
            blk = ca.SX.sym("rows", 2 * n, s + 1)
            self._hull_map = ca.Function("hull", [blk], [ca.vertcat(*self._hull_exprs(blk))]).map(D + T)
        return ca.Function(f"{spec.name}_rollout", [x0_lo, x0_hi, Z, W, gp, blo, bhi], [rows, w_next, tg])

    def _numeric_fn(self, fn: ca.Function) -> NumericFunction:
        """The :class:`NumericFunction` of one of the NLP's functions (the rollout is
        replaced by its compiled twin on :meth:`functions`: keyed by the object)."""
        return NumericFunction.cached(self._numeric, fn)

    def _betas(self, pvec: np.ndarray, betas: np.ndarray | None) -> tuple[float, float]:
        if self.spec.beta_fixed is not None or betas is None:
            return float(pvec[-1]), float(pvec[-1])
        return float(betas[0]), float(betas[1])

    def rollout(self, pvec: np.ndarray, z: np.ndarray, W: np.ndarray, betas: np.ndarray | None) -> tuple:
        """Numeric tube rows ``(2n, N+NT+1)``, tightest disturbance boxes and target slacks."""
        n, ngp = self.n, self.spec.n_params
        b = self._betas(pvec, betas)
        rollout = self._numeric_fn(self._rollout)
        rows, w_next, tg = rollout(pvec[:n], pvec[n : 2 * n], z, W, pvec[2 * n : 2 * n + ngp], b[0], b[1])
        return rows, w_next, tg.reshape(-1)

    def functions(self) -> dict:
        """The NLP functions for :class:`verimpc.mpc.solvers.NLPSolver`: objective,
        constraints and their block-assembled exact derivatives; with ``options.jit`` the
        small block functions are compiled (:func:`verimpc.mpc.codegen.compile_functions`).

        With shared functions (:data:`verimpc.mpc.assembly.FUNCTIONS`) every block
        function is compiled with its derivatives into a library of its own, named and
        keyed by its digest: the NLPs of one model (goal, explore) compile their common
        blocks once, and a later NLP of the same structure finds them on disk.  The
        rollout (and, without sharing, everything) goes into the NLP's own library."""
        if self._functions is None:
            compiled = None
            if self.options.compile:
                from .codegen import CompileReport, compile_functions

                compiled, reports = {}, []
                derived, digests = self.blocks.derived_functions(), self.blocks.digests()
                for stem, group, reverse in self._compile_groups(digests):
                    names = {f.name() for f in group}
                    out, report = compile_functions(
                        group,
                        name=stem,
                        cache_dir=self.options.cache_dir,
                        flags=self.options.jit_flags,
                        with_reverse=reverse,
                        max_nodes=self.options.jit_max_nodes,
                        derived={k: v for k, v in derived.items() if k in names},
                        digests={k: v for k, v in digests.items() if k in names},
                    )
                    compiled.update(out)
                    reports.append(report)
                self.compile_report = CompileReport.combine(reports)
                self._rollout = compiled[self._rollout.name()]
            self._functions = self.blocks.build(compiled)
        return self._functions

    def _compile_groups(self, digests: dict) -> list[tuple[str, list, list]]:
        """``(library stem, functions, functions with a reverse derivative)`` per library:
        one per shared block function (with its derivatives), and the NLP's own (the
        rollout and every block function without a digest, with theirs)."""
        small = self.blocks.small_functions()
        shared: dict[str, dict] = {}  # block function name -> its group, by name
        for b in self.blocks.blocks:
            if b.fn.name() in digests:
                group = shared.setdefault(b.fn.name(), {})
                for fn in [b.fn] + [f for f, _sp in b.derivatives.values()]:
                    group.setdefault(fn.name(), fn)
        in_groups = {name for group in shared.values() for name in group}
        own = [f for f in small if f.name() not in in_groups] + [self._rollout]
        own_reverse = list({b.fn.name(): b.fn for b in self.blocks.blocks if b.fn.name() not in shared}.values())
        groups = [(name, list(group.values()), [group[name]]) for name, group in shared.items()]
        return [*groups, (self.spec.name, own, own_reverse)]

    def objective_and_constraints(self, xs: np.ndarray, pvec: np.ndarray) -> tuple[float, np.ndarray]:
        """``(f, g)`` at a point (the NLP's objective, penalties included)."""
        f, g = self.functions()["nlp"](xs, pvec)
        return float(f), g.full().reshape(-1)

    def judged(self, xs: np.ndarray, pvec: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
        """``(point, f, g)``: :meth:`consistent` of ``xs`` and the NLP's objective and
        constraints there, in one call of one ``casadi.Function`` (the iteration monitor
        judges every iterate this way; the same arithmetic as :meth:`consistent` followed
        by :meth:`objective_and_constraints`, without a dozen Python round trips)."""
        if not np.all(np.isfinite(xs)):  # (CasADi's fmin/fmax would clip a NaN input away)
            return np.asarray(xs, dtype=float), float("nan"), np.full(self.lbg.size, np.nan)
        if self._judge_fn is None:
            self._judge_fn = self._judge_function()
        point, f, g = self._numeric_fn(self._judge_fn)(xs, pvec)
        point = point.reshape(-1)
        # the point's tube rows are its rollout: :meth:`tube` of it need not integrate again
        self._judged_point = (point.tobytes(), np.asarray(pvec, dtype=float).tobytes())
        return point, float(f[0, 0]), g.reshape(-1)

    def _judge_function(self, w_updates: int = 2) -> ca.Function:
        """``(x, p) -> (consistent(x), f, g)`` as one MX function (see :meth:`judged`)."""
        spec, L, n, p_ = self.spec, self.layout, self.n, self.p
        D, T = spec.D, spec.tail_moves
        nlp = self.functions()["nlp"]  # also swaps in the compiled rollout
        x, p = ca.MX.sym("x", self.n_x), ca.MX.sym("p", self.n_p)
        z = ca.fmin(ca.fmax(x[L["z"]], ca.DM(self.lbx[L["z"]])), ca.DM(self.ubx[L["z"]]))
        z = ca.reshape(z, self.m, D)
        if self.n_beta:
            blo, bhi = x[L["beta"]][0], x[L["beta"]][1]
        else:
            blo = bhi = p[self.n_p - 1]
        x0_lo, x0_hi, gp = p[:n], p[n : 2 * n], p[2 * n : 2 * n + spec.n_params]
        W = ca.reshape(x[L["w"]], 2 * p_, D + T) if spec.implicit else ca.MX(2 * p_, 0)
        if spec.implicit:
            for _ in range(w_updates):  # fixed-point steps; a non-finite update is ignored
                _rows, w_new, _tg = self._rollout(x0_lo, x0_hi, z, W, gp, blo, bhi)
                finite = ca.mmin(ca.vec(w_new - w_new == 0))
                W = ca.if_else(finite, w_new, W)
        rows, _wn, tg = self._rollout(x0_lo, x0_hi, z, W, gp, blo, bhi)
        ts = x[L["tslack"]]
        if self.n_tslack:
            need = ca.fmax(self.options.terminal_margin - tg, 0.0)
            # (if_else without short-circuit is NaN-safe: the branch not taken is never read)
            ts = ca.fmax(ts, ca.if_else(need - need == 0, need, ts))
        parts = [ca.vec(z), ca.vec(W), x[L["beta"]], x[L["aux"]], ts]
        if self.n_hull:
            s = spec.substeps
            blocks = ca.horzcat(*[rows[:, d * s : (d + 1) * s + 1] for d in range(D + T)])
            parts.append(ca.vec(self._hull_map(blocks)))
        else:
            parts.append(ca.MX(0, 1))
        parts.append(ca.vec(rows[:, 1:]))
        point = ca.vertcat(*parts)
        f, g = nlp(point, p)
        return ca.Function(f"{spec.name}_judge", [x, p], [point, f, g])

    def consistent(self, xs: np.ndarray, pvec: np.ndarray, w_updates: int = 2) -> np.ndarray:
        """``xs`` as a plan: its inputs and betas with the disturbance boxes moved
        ``w_updates`` fixed-point steps towards consistency with the tube, the tube (and
        hulls) re-integrated, and elastic target slacks raised to what that tube needs.
        The gap-closing constraints then hold exactly; the remaining violations are those
        of the plan itself (what single shooting would report for these inputs)."""
        spec = self.spec
        z = np.clip(xs[self.layout["z"]], self.lbx[self.layout["z"]], self.ubx[self.layout["z"]])
        z = z.reshape(spec.D, self.m).T
        _u, W, b, aux, ts = self.split(xs)
        if spec.implicit and w_updates:
            W = self._fixed_point_w(pvec, z, b, W, iterations=w_updates)
        rows, _wn, tg = self.rollout(pvec, z, W, b)
        if self.n_tslack:
            need = np.maximum(self.options.terminal_margin - tg, 0.0)
            ts = np.maximum(ts, np.where(np.isfinite(need), need, ts))
        return self._assemble_x(z, W, b, aux, ts, rows)

    def split(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(inputs (D, m), W (2p, D+T), betas, cost aux, terminal slacks)`` of a decision vector."""
        spec, L = self.spec, self.layout
        z = xs[L["z"]].reshape(spec.D, self.m)
        u = spec.u_center + spec.u_half * z
        W = xs[L["w"]].reshape(-1, 2 * self.p).T if spec.implicit else np.zeros((2 * self.p, 0))
        return u, W, xs[L["beta"]], xs[L["aux"]], xs[L["tslack"]]

    def _hull_values(self, rows: np.ndarray) -> np.ndarray:
        if not self.n_hull:
            return np.zeros(0)
        s = self.spec.substeps
        blocks = np.concatenate(
            [rows[:, d * s : (d + 1) * s + 1] for d in range(self.spec.D + self.spec.tail_moves)], 1
        )
        return self._numeric_fn(self._hull_map)(blocks)[0].T.reshape(-1)

    def _assemble_x(self, z, W, b, aux, ts, rows) -> np.ndarray:
        L = self.layout
        xs = np.zeros(self.n_x)
        xs[L["z"]] = np.asarray(z).T.reshape(-1)
        xs[L["w"]] = np.asarray(W).T.reshape(-1)
        xs[L["beta"]] = b
        xs[L["aux"]] = aux
        xs[L["tslack"]] = ts
        xs[L["hull"]] = self._hull_values(rows)
        xs[L["s"]] = np.asarray(rows)[:, 1:].T.reshape(-1)
        return xs

    def _fixed_point_w(self, pvec, z, b, W=None, iterations: int = 4) -> np.ndarray:
        spec = self.spec
        if not spec.implicit:
            return np.zeros((2 * self.p, 0))
        # W -> bounds(tube(W)) is monotone, so iterating from W = 0 increases towards the
        # least fixed point
        W = np.zeros((2 * self.p, spec.D + spec.tail_moves)) if W is None else W
        for _ in range(iterations):
            _rows, W_new, _tg = self.rollout(pvec, z, W, b)
            if not np.all(np.isfinite(W_new)):
                break
            W = W_new
        return W

    def _slacks(self, tg: np.ndarray) -> np.ndarray:
        if not self.n_tslack:
            return np.zeros(0)
        need = np.maximum(self.options.terminal_margin - tg, 0.0)
        return np.where(np.isfinite(need), need, 0.0) + INITIAL_SLACK

    def initial_point(self, inputs: np.ndarray, pvec: np.ndarray, betas: np.ndarray) -> np.ndarray:
        """A start consistent with the inputs: disturbance boxes from a few fixed-point
        iterations, the tube integrated from the initial box, slacks that meet the
        target constraint."""
        spec = self.spec
        u = np.clip(np.asarray(inputs, dtype=float).reshape(spec.D, self.m), spec.input_box.lower, spec.input_box.upper)
        z = ((u - spec.u_center) / spec.u_half).T
        b = np.asarray(betas, dtype=float).reshape(-1)
        W = self._fixed_point_w(pvec, z, b)
        rows, _wn, tg = self.rollout(pvec, z, W, b)
        aux = np.asarray(spec.cost.initial_aux(u), dtype=float).reshape(-1) if self.n_cost_aux else np.zeros(0)
        return self._assemble_x(z, W, b, aux, self._slacks(tg), rows)

    def shift(
        self, xs: np.ndarray, pvec: np.ndarray, lam_x: np.ndarray | None, lam_g: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None, np.ndarray | None]:
        """The previous solution moved one move forward (see the module docstring)."""
        spec = self.spec
        u, W, b, aux, _ts = self.split(xs)
        u = np.vstack([u[1:], u[-1:]])
        z = ((u - spec.u_center) / spec.u_half).T
        if spec.implicit:
            Wd = W[:, : spec.D]
            W = np.concatenate([Wd[:, 1:], Wd[:, -1:], W[:, spec.D :]], axis=1)
            W = self._fixed_point_w(pvec, z, b, W, iterations=1)
        rows, _wn, tg = self.rollout(pvec, z, W, b)
        if self.n_cost_aux:
            aux = np.asarray(spec.cost.initial_aux(u), dtype=float).reshape(-1)
        x_new = self._assemble_x(z, W, b, aux, self._slacks(tg), rows)
        lx = None if lam_x is None else _shift(lam_x, self._x_shift)
        lg = None if lam_g is None else _shift(lam_g, self._g_shift)
        return x_new, lx, lg

    def tube(self, xs: np.ndarray, pvec: np.ndarray, inputs: np.ndarray) -> Tube:
        """The tube of a decision vector's inputs, disturbance boxes and betas
        (re-integrated from the initial box, so it satisfies eq. 23 exactly)."""
        spec, n, s = self.spec, self.n, self.spec.substeps
        memo = self._judged_point
        if (
            FAST_SETUP
            and memo is not None
            and memo[0] == np.asarray(xs, dtype=float).tobytes()
            and memo[1] == np.asarray(pvec, dtype=float).tobytes()
        ):
            # the last point :meth:`judged` returned: its tube rows are the rollout of its
            # inputs, disturbance boxes and betas (the same function on the same numbers)
            rows = np.concatenate([pvec[: 2 * n, None], xs[self.layout["s"]].reshape(-1, 2 * n).T], axis=1)
        else:
            z = xs[self.layout["z"]].reshape(spec.D, self.m).T
            _u, W, b, _aux, _ts = self.split(xs)
            rows, _wn, _tg = self.rollout(pvec, z, W, b)
        lo, hi = rows[:n].T, rows[n:].T
        times = np.arange(lo.shape[0]) * (spec.h / s)
        k = self.N + 1
        tube = Tube(lower=lo[:k], upper=hi[:k], times=times[:k], h=spec.h, substeps=s, inputs=inputs)
        if spec.tail_moves:
            tube.extra["tail"] = Tube(
                lower=lo[k - 1 :],
                upper=hi[k - 1 :],
                times=times[k - 1 :],
                h=spec.h,
                substeps=s,
                inputs=np.zeros((spec.tail_moves, 0)),
            )
        return tube
