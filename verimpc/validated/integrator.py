"""The validated step and tube (the method is described in :mod:`verimpc.validated`).

:class:`StepFunction` compiles one step of the embedding system into a single
``casadi.Function`` (interval Taylor models of :mod:`.taylor`, outward rounded by
:mod:`.interval`); :func:`validated_tube` drives it: Picard test, guesses, step halving,
bounds of eq. (11), and assembles the :class:`~verimpc.reach.Tube`.

The driver of a tube is a generator (``_tube``): it yields whenever it needs an
evaluation of the step function or the bounds over a state box, so the same driver serves
one tube (:func:`validated_tube`: the compiled code or CasADi's VM, one evaluation at a
time) and many (:func:`validated_tubes`: every round, all tubes' evaluations in one call of
the lane interpreter of :mod:`.native`, all bounds requests in one batched call) — each
tube of a batch is exactly the tube of its box alone.
"""

from __future__ import annotations

import logging
import math
import threading
import time
import weakref
from collections import OrderedDict
from collections.abc import Generator
from typing import Any

import casadi as ca
import numpy as np

from ..backend import CASADI, NUMPY
from ..boxes import Box
from ..system import MixedMonotoneSystem
from ..wbounds import ConstantBounds, ParamBounds
from . import native
from .graph import EmbeddingGraph, deterministic_coordinates, trace_embedding
from .interval import DBL_MAX, Arith, Iv
from .taylor import TM, TaylorArith, evaluate_graph

__all__ = ["StepFunction", "step_function", "validated_tube", "validated_tubes", "DEFECT"]

logger = logging.getLogger("verimpc.validated")

#: Absolute allowance added to every enclosure of the right-hand side (see the package
#: docstring: it covers the placement of the extrema of sin/cos at multiples of fl(pi)/2
#: by the library's decomposition functions, which can misstate a range by at most
#: (2.5e-16 (1 + |x|/pi))^2 / 2 < 1e-15 for angles |x| < 1e7).
DEFECT = 1e-15
#: Detail outputs of the step function (each ``2L``: lower ends, upper ends).
_DETAIL_KEYS = ("B1", "c0", "newA2", "a2", "c03", "A2t", "R", "E")
#: Evaluations of one step function after which the ``"auto"`` engine compiles it to
#: straight-line C in the background (:mod:`.native`; about a second of VM time).
COMPILE_AFTER = 5000
#: Relative (and absolute) slack of the linear coefficients beyond the start derivative.
_B1_SLACK = 2.0**-40


class StepFunction:
    """One validated step of the embedding system of a system, compiled.

    The ``casadi.Function`` maps one input vector to one output vector (layouts in
    ``layout_in`` / ``layout_out``).  Inputs: the state box ``box`` (``lo``, ``hi``), the
    history of the quadratic coefficients ``hist`` (midpoints of the last two images and
    the last radius, ``3L``; ``L`` leaves), a flag ``jump`` (the input changed), an
    explicit guess ``a2x`` (``2L``) used when ``use_a2x`` is 1, an extra hull ``b1x`` of
    the linear coefficients (``2L``), a state box ``s`` that the step must stay in when
    ``check_s`` is 1 (bounds of eq. 11), the input ``u``, the bounds ``w`` (``2p``) and the
    step ``dt``.  Outputs: ``ok`` (1 iff the Picard test and the ``s`` test pass),
    ``next`` (the end box), ``enc`` (the box of the whole step), ``hist`` (the history for
    the next step) and, for retries and finer enclosures, ``B1``, ``c0``, ``newA2``,
    ``a2`` (the guess used), ``c03`` and ``A2t`` (the pair ``z(s) - z0 ∈ s c03 + s^2 A2t``
    of the last pass), ``R`` (the step's box), ``E`` (the end box; each ``2L``, lower ends
    then upper ends) and the ``poison`` sum.

    The guess of the quadratic coefficients is the last image extrapolated linearly,
    widened by twice its radius, 1.5 times the last change and 5 % of its size (100 %
    after an input change); only the Picard test sees it — the endpoint uses the image.

    Parameters
    ----------
    graph : EmbeddingGraph
    key : str, optional
        :func:`verimpc.validated.native.graph_key` of ``graph`` (computed if not given).
    """

    def __init__(self, graph: EmbeddingGraph, key: str | None = None) -> None:
        start = time.perf_counter()
        self.graph = graph
        self.key = native.graph_key(graph) if key is None else key
        n, m, p = graph.n, graph.m, graph.p
        L = graph.n_leaves
        self.D = sorted(graph.D)
        self.L, self.n = L, n
        sizes = (
            ("box", 2 * n),
            ("hist", 3 * L),
            ("jump", 1),
            ("use_a2x", 1),
            ("a2x", 2 * L),
            ("b1x", 2 * L),
            ("s", 2 * n),
            ("check_s", 1),
            ("u", m),
            ("w", 2 * p),
            ("dt", 1),
            ("zero", 1),
        )
        self.layout_in = _layout(sizes)
        self.n_in = sum(size for _, size in sizes)
        out_sizes = [("ok", 1), ("next", 2 * n), ("enc", 2 * n), ("hist", 3 * L)]
        out_sizes += [(key, 2 * L) for key in _DETAIL_KEYS] + [("poison", 1)]
        self.layout_out = _layout(out_sizes)
        self.n_out = sum(size for _, size in out_sizes)
        self._init_state()
        cached = native.load_step(graph, self.key)
        if cached is not None and cached.nnz_in(0) == self.n_in and cached.nnz_out(0) == self.n_out:
            self.function = cached
            self.build_time = time.perf_counter() - start
            logger.debug("validated step of %s (D=%s) loaded from the cache", graph, self.D)
            return
        self._build(graph)
        self.build_time = time.perf_counter() - start
        native.store_step(graph, self.function, self.build_time, self.key)
        logger.debug(
            "validated step of %s (D=%s): %d instructions, built in %.2f s",
            graph,
            self.D,
            self.function.n_instructions(),
            self.build_time,
        )

    def _init_state(self) -> None:
        self._local = threading.local()
        self._program: Any = None
        self._program_read = False
        self._program_lock = threading.Lock()
        self._compiled: ca.Function | None = None
        self._cache_checked = False
        self._compile_failed = False
        self._compile_started = False
        self._compile_lock = threading.Lock()
        self._job: Any = None
        self._evals = 0

    def _build(self, graph: EmbeddingGraph) -> None:
        """Trace the three passes of the step on CasADi symbols into ``self.function``."""
        n, L = graph.n, self.L
        inp = ca.SX.sym("in", self.n_in)

        def part(name: str) -> list:
            sl = self.layout_in[name]
            return [inp[i] for i in range(sl.start, sl.stop)]

        box, hist, a2x, b1x, s_box, u, w = (part(k) for k in ("box", "hist", "a2x", "b1x", "s", "u", "w"))
        jump, use_a2x, check_s = part("jump")[0], part("use_a2x")[0], part("check_s")[0]
        dt, zero = part("dt")[0], part("zero")[0]
        lo, hi = box[:n], box[n:]
        A = Arith(CASADI, zero)
        T = TaylorArith(A, dt)
        c0_leaf = []
        for kind, j in graph.leaves:
            if kind == "lo" and j in graph.D:
                c0_leaf.append(Iv(lo[j], hi[j]))  # one leaf for a point coordinate
            else:
                c0_leaf.append(A.exact(lo[j] if kind == "lo" else hi[j]))
        u_iv = [A.exact(v) for v in u]
        w_iv = [A.exact(v) for v in w]
        defect = Iv(-DEFECT, DEFECT)
        # the guess of the quadratic coefficients (not rigorous: it is tested)
        a2 = []
        for i in range(L):
            m0, m1, r1 = hist[i], hist[L + i], hist[2 * L + i]
            drift = m1 - m0
            rad = 2.0 * r1 + 1.5 * ca.fabs(drift) + (0.05 + 0.95 * jump) * ca.fabs(m1) + 1e-9
            mid = m1 + drift
            a2.append(Iv(ca.if_else(use_a2x, a2x[i], mid - rad), ca.if_else(use_a2x, a2x[L + i], mid + rad)))
        # pass 1: the right-hand side at the start of the step (plain interval evaluation)
        out0, _ = evaluate_graph(graph, T, [TM(c) for c in c0_leaf], u_iv, w_iv)
        B1 = []
        for i in range(L):
            # slack for rounding-level differences between this pass and the Taylor pass
            g0 = A.add(out0[graph.leaf_output[i]].c0, defect)
            slack = (A.B.abs(g0.lo) + A.B.abs(g0.hi)) * _B1_SLACK + _B1_SLACK
            g0 = Iv(g0.lo - slack, g0.hi + slack)
            B1.append(A.hull(g0, Iv(b1x[i], b1x[L + i])))
        zero_iv = A.const(0.0)
        third = A.div(A.exact(dt), A.const(3.0))  # dt / 3
        half_dt2 = A.scale(0.5, A.both(dt * dt))
        dt3_3 = A.mul(A.both(dt * dt), third)

        def picard(a2_iv: list, previous: list | None = None) -> tuple[list, list, list]:
            """(c0, c1, c2) of the leaves' derivatives, newA2 = c1/2 + [0, dt/3] c2, node values."""
            leaves = [TM(c0_leaf[i], B1[i], a2_iv[i]) for i in range(L)]
            out, values = evaluate_graph(graph, T, leaves, u_iv, w_iv, previous)
            coefs, new = [], []
            for i in range(L):
                o = out[graph.leaf_output[i]]
                c0 = A.add(o.c0, defect)
                c1 = o.c1 if o.c1 is not None else zero_iv
                c2 = o.c2 if o.c2 is not None else zero_iv
                coefs.append((c0, c1, c2))
                new.append(A.add(A.scale(0.5, c1), A.mul_step(third.hi, c2)))
            return coefs, new, values

        # pass 2: Taylor models along the step, leaves z(s) in z0 + s B1 + s^2 A2 (the guess)
        coefs, new_a2, values = picard(a2)
        # pass 3 (valid when newA2 is inside the guess, i.e. when ok): the same with the
        # tighter A2 := newA2, for the endpoint; pass 2's decisions are replayed
        coefs3, new_a2_3, _ = picard(new_a2, values)
        rows: dict[str, list] = {k: [] for k in _DETAIL_KEYS}
        ok = 1
        for i in range(L):
            c0, c1, c2 = coefs3[i]
            # each pass encloses the path as z0 + s c0 + s^2 newA2 (its own pair): the boxes
            # of the step from both passes, intersected
            r2 = A.add(A.add(c0_leaf[i], A.mul_step(dt, coefs[i][0])), A.mul_step(T.dt2, new_a2[i]))
            r3 = A.add(c0_leaf[i], A.quadratic_range(c0, new_a2_3[i], 0.0, dt))
            r = A.intersect(r2, r3)
            e = A.add(A.add(c0_leaf[i], A.mul(A.exact(dt), c0)), A.add(A.mul(half_dt2, c1), A.mul(dt3_3, c2)))
            e = A.intersect(e, r)  # both enclose z(dt)
            out_node = graph.nodes[graph.outputs[graph.leaf_output[i]]]
            if out_node.op == "const" and out_node.value == 0.0:
                # an identically zero right-hand side (a constant of motion): the exact
                # solution keeps its start value, so the leaf's interval is exact as it is
                r = e = c0_leaf[i]
            values_i = (B1[i], coefs[i][0], new_a2[i], a2[i], c0, new_a2_3[i], r, e)
            for key, iv in zip(_DETAIL_KEYS, values_i, strict=True):
                rows[key].append(iv)
            b1, g = B1[i], coefs[i][0]
            ok = ca.logic_and(ok, ca.logic_and(g.lo >= b1.lo, g.hi <= b1.hi))
            ok = ca.logic_and(ok, ca.logic_and(new_a2[i].lo >= a2[i].lo, new_a2[i].hi <= a2[i].hi))
        # state layout: lower ends of the lo leaves, upper ends of the hi leaves
        hi_leaf = {j: i for i, (kind, j) in enumerate(graph.leaves) if kind == "hi"}
        lo_of = list(range(n))
        hi_of = [hi_leaf.get(j, j) for j in range(n)]

        def state(key: str) -> list:
            return [rows[key][lo_of[j]].lo for j in range(n)] + [rows[key][hi_of[j]].hi for j in range(n)]

        enc = state("R")
        inside_s = 1
        for j in range(n):
            inside_s = ca.logic_and(inside_s, ca.logic_and(enc[j] >= s_box[j], enc[n + j] <= s_box[n + j]))
        ok = ca.logic_and(ok, ca.logic_or(ca.logic_not(check_s), inside_s))
        new_hist = [hist[L + i] for i in range(L)]
        new_hist += [0.5 * (iv.lo + iv.hi) for iv in new_a2]
        new_hist += [0.5 * (iv.hi - iv.lo) for iv in new_a2]
        blocks = [("ok", [ok]), ("next", state("E")), ("enc", enc), ("hist", new_hist)]
        for key in _DETAIL_KEYS:
            blocks.append((key, [iv.lo for iv in rows[key]] + [iv.hi for iv in rows[key]]))
        blocks.append(("poison", [A.poison()]))
        if _layout([(k, len(v)) for k, v in blocks]) != self.layout_out:  # pragma: no cover - a coding error
            raise AssertionError("the step function's outputs do not match layout_out")
        self.function = ca.Function(
            "validated_step", [inp], [ca.vertcat(*[e for _, v in blocks for e in v])], {"cse": True}
        )

    def buffers(self) -> tuple:
        """``(evaluate, inp, res)``: the input and output arrays bound to the function
        (one set per thread); fill ``inp`` (``layout_in``), call ``evaluate()``, read ``res``.

        The function is the compiled straight-line code of the step when it is available
        (:mod:`.native`: the same instruction list, the same numbers), else CasADi's VM."""
        target = self._single()
        loc = self._local
        if getattr(loc, "target", None) is not target:
            inp = np.zeros(self.n_in)
            res = np.zeros(self.n_out)
            buf, evaluate = target.buffer()
            # the stub declares a size argument that the binding does not accept
            buf.set_arg(0, memoryview(inp))  # type: ignore[call-arg, arg-type]
            buf.set_res(0, memoryview(res))  # type: ignore[call-arg, arg-type]
            loc.target, loc.buf, loc.evaluate, loc.inp, loc.res = target, buf, evaluate, inp, res
        return loc.evaluate, loc.inp, loc.res

    def _single(self) -> ca.Function:
        """The function that evaluates one step: the compiled code or the VM's."""
        mode = native.engine()
        if mode == "vm" or self.function.n_instructions() > native.MAX_COMPILED_INSTRUCTIONS:
            return self.function
        with self._compile_lock:
            if self._compiled is None and not self._cache_checked:
                self._cache_checked = True
                self._compiled = native.compiled_function(self.function)
            job = self._job
            if self._compiled is None and job is not None and job.finished.is_set():
                self._compiled = job.load()  # a background compilation has finished
                self._job = None
            if self._compiled is None and mode == "c" and not self._compile_failed:
                self._compiled = native.compile_function(self.function)  # now, in this thread
                self._compile_failed = self._compiled is None
            return self._compiled if self._compiled is not None else self.function

    def count(self, calls: int) -> None:
        """Record ``calls`` evaluations; with the ``"auto"`` engine, a step function used
        for :data:`COMPILE_AFTER` evaluations is compiled in a background thread (once:
        the C source is generated here, only the compiler runs in the thread; the VM
        serves until the next tube finds the library loaded, with the same numbers)."""
        self._evals += int(calls)
        if (
            self._evals < COMPILE_AFTER
            or self._compiled is not None
            or self._compile_started
            or native.engine() != "auto"
            or self.function.n_instructions() > native.MAX_COMPILED_INSTRUCTIONS
            or native.find_compiler() is None
        ):
            return
        with self._compile_lock:
            if self._compile_started:
                return
            self._compile_started = True
            job = native.start_compile(self.function)
            if job is None:
                return
            self._job = job
        threading.Thread(target=job.run, name="verimpc-validated-compile", daemon=True).start()

    def program(self) -> Any:
        """The instruction list for the lane interpreter (:mod:`.native`; read once), or
        None when the engine in force cannot run it (then CasADi's VM is used)."""
        if native.engine() == "vm":
            return None
        with self._program_lock:
            if not self._program_read:
                self._program = native.program(self.function)
                self._program_read = True
        return self._program if native.library() is not None else None

    def part(self, res: np.ndarray, key: str) -> tuple[np.ndarray, np.ndarray]:
        """A ``2L`` (or ``2n``) output block as (lower ends, upper ends)."""
        sl = self.layout_out[key]
        half = (sl.stop - sl.start) // 2
        return res[sl.start : sl.start + half], res[sl.start + half : sl.stop]


def _layout(sizes: Any) -> dict:
    out, offset = {}, 0
    for name, size in sizes:
        out[name] = slice(offset, offset + size)
        offset += size
    return out


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_CACHE_LOCK = threading.Lock()
#: Step functions by :func:`~verimpc.validated.native.graph_key` of their graph: a system
#: whose embedding traces to the same graph as an earlier one (each run of a campaign
#: builds its own system objects) gets the same :class:`StepFunction` — the same
#: function, its compiled code already loaded — instead of deserialising it again.
_BY_KEY: OrderedDict[str, StepFunction] = OrderedDict()
#: Step functions kept in :data:`_BY_KEY` (the least recently used go first).
BY_KEY_SIZE = 32


def step_function(system: MixedMonotoneSystem, D: frozenset = frozenset()) -> StepFunction:
    """The compiled :class:`StepFunction` of ``system`` with deterministic coordinates
    ``D`` (cached per system, and per graph across systems: equal graphs, equal keys,
    equal step functions)."""
    with _CACHE_LOCK:
        per = _CACHE.setdefault(system, {})
        fn = per.get(D)
    if fn is None:
        with _CACHE_LOCK:
            full = per.get("graph")
        # without deterministic coordinates the graph is the full one (the same call)
        graph = full if (not D and full is not None) else trace_embedding(system, D)
        key = native.graph_key(graph)
        with _CACHE_LOCK:
            fn = _BY_KEY.get(key)
            if fn is not None:
                _BY_KEY.move_to_end(key)
        if fn is None:
            fn = StepFunction(graph, key)
            with _CACHE_LOCK:
                _BY_KEY[key] = fn
                while len(_BY_KEY) > BY_KEY_SIZE:
                    _BY_KEY.popitem(last=False)
        with _CACHE_LOCK:
            per[D] = fn
    return fn


def _full_graph(system: MixedMonotoneSystem) -> EmbeddingGraph:
    with _CACHE_LOCK:
        per = _CACHE.setdefault(system, {})
        g = per.get("graph")
    if g is None:
        g = trace_embedding(system, ())
        with _CACHE_LOCK:
            per["graph"] = g
    return g


# ------------------------------------------------------------------------ driver
_EMPTY_LO, _EMPTY_HI = DBL_MAX, -DBL_MAX


def _valid_bounds(w: np.ndarray, p: int) -> bool:
    """``w`` (``2p``: lower ends, upper ends) is finite and ordered (on Python floats: a few
    entries, cheaper than numpy's reductions; NaN fails every comparison)."""
    values = w.tolist()
    for x in values:
        if not -math.inf < x < math.inf:
            return False
    for a, b in zip(values[:p], values[p:], strict=True):
        if not a <= b:
            return False
    return True


def _inflate(lo: np.ndarray, hi: np.ndarray, rel: float) -> tuple[np.ndarray, np.ndarray]:
    r = rel * (hi - lo) + 0.05 * rel * (np.abs(lo) + np.abs(hi)) + 1e-9
    return lo - r, hi + r


class _Bounds:
    """``w_bounds`` as ``bounds(lower, upper) -> w`` (``2p``: lower ends, upper ends)."""

    def __init__(self, w_bounds: Any, p: int) -> None:
        self.p = p
        self.constant: np.ndarray | None = None
        self.point: np.ndarray | None = None
        self.fn: Any = None
        self.stacked: Any = None
        if isinstance(w_bounds, ConstantBounds):
            lo, hi = (np.asarray(v, dtype=float).ravel() for v in (w_bounds.w_lo, w_bounds.w_hi))
            w_bounds = Box(lo, hi)
        if isinstance(w_bounds, ParamBounds):
            raise TypeError("ParamBounds read the parameter vector of embedding_tube_function; use a WBounds here")
        if isinstance(w_bounds, Box):
            if w_bounds.n != p:
                raise ValueError(f"w_bounds has dimension {w_bounds.n}, the system has p = {p}")
            self.constant = np.concatenate([w_bounds.lower, w_bounds.upper])
            self.point = w_bounds.lower == w_bounds.upper
        elif callable(w_bounds):
            self.fn = w_bounds
            # the same numbers as concatenating fn's pair, in one array (TabulatedWBounds)
            self.stacked = getattr(w_bounds, "_stacked_bounds", None)
        else:
            raise TypeError("w_bounds must be a Box or a callable (lower, upper) -> (w_lo, w_hi)")

    def __call__(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        if self.constant is not None:
            return self.constant
        if self.stacked is not None:
            w = np.asarray(self.stacked(lower, upper), dtype=float)
            if w.shape != (2 * self.p,):
                raise ValueError(f"w_bounds returned {w.size // 2} bounds per side, the system has p = {self.p}")
            return w
        w_lo, w_hi = self.fn(np.array(lower), np.array(upper))
        w_lo = np.asarray(w_lo, dtype=float).reshape(self.p)
        return np.concatenate([w_lo, np.asarray(w_hi, dtype=float).reshape(self.p)])


class _Failure(Exception):
    def __init__(self, status: str, message: str) -> None:
        super().__init__(message)
        self.status, self.message = status, message


class _Integrator:
    """Sequential validated steps of one tube (state, guesses, enclosures)."""

    def __init__(
        self,
        system: MixedMonotoneSystem,
        bounds: _Bounds,
        box0: Box,
        max_halvings: int,
        splits: int = 1,
        own_buffers: bool = False,
    ) -> None:
        self.n = system.n
        self.splits = int(splits)
        D = _deterministic(system, box0, bounds)
        self.fn = fn = step_function(system, D)
        self.D = fn.D
        self.bounds = bounds
        self.max_halvings = int(max_halvings)
        if own_buffers:  # a lane of a batch: the scheduler evaluates inp into res
            self.evaluate: Any = None
            self.inp, self.res = np.zeros(fn.n_in), np.zeros(fn.n_out)
        else:
            self.evaluate, self.inp, self.res = fn.buffers()
        li, lo_ = fn.layout_in, fn.layout_out
        self.sl_box, self.sl_hist, self.sl_u, self.sl_w = li["box"], li["hist"], li["u"], li["w"]
        self.i_jump, self.i_use, self.i_dt, self.i_check = (
            li["jump"].start,
            li["use_a2x"].start,
            li["dt"].start,
            li["check_s"].start,
        )
        self.sl_a2x, self.sl_b1x, self.sl_s = li["a2x"], li["b1x"], li["s"]
        box, sb = li["box"], li["s"]
        self.sl_s_lo, self.sl_s_hi = slice(sb.start, sb.start + self.n), slice(sb.start + self.n, sb.stop)
        self.sl_box_lo = slice(box.start, box.start + self.n)
        self.sl_box_hi = slice(box.start + self.n, box.stop)
        self.b1x_dirty = False  # b1x differs from its empty value (after a retry)
        self.o_ok, self.o_next, self.o_enc, self.o_hist = (
            lo_["ok"].start,
            lo_["next"],
            lo_["enc"],
            lo_["hist"],
        )
        if self.o_next.stop != self.o_enc.start:  # pragma: no cover - a coding error
            raise AssertionError("the step function's outputs 'next' and 'enc' must be adjacent")
        self.o_next_enc = slice(self.o_next.start, self.o_enc.stop)
        self.retry_parts = []  # (lower ends, upper ends) of B1, c0, newA2, a2, as fn.part
        for key in ("B1", "c0", "newA2", "a2"):
            sl = lo_[key]
            half = (sl.stop - sl.start) // 2
            self.retry_parts += [slice(sl.start, sl.start + half), slice(sl.start + half, sl.stop)]
        self.inp[:] = 0.0
        self.empty_b1x = np.concatenate([np.full(fn.L, _EMPTY_LO), np.full(fn.L, _EMPTY_HI)])
        self.inp[self.sl_b1x] = self.empty_b1x
        self.inp[self.i_use] = 1.0  # no history yet: the explicit guess 0
        self.inp[li["zero"].start] = 0.0
        if bounds.fn is None:
            self.inp[self.sl_w] = bounds.constant
        self.u_prev: np.ndarray | None = None
        self.motion: tuple | None = None
        self.calls = 0
        self.halvings = 0

    def try_step(self, lo: np.ndarray, hi: np.ndarray, u: np.ndarray, dt: float) -> Generator[Any, Any, tuple | None]:
        """One step of length ``dt`` from the box ``[lo, hi]``: ``(lo', hi', enc_lo, enc_hi)``
        or None when no a-priori enclosure was found (after a few Picard retries).

        A generator: it yields None whenever ``inp`` is ready to be evaluated into ``res``,
        and a state box ``(lower, upper)`` when it needs the bounds over it (the driver
        sends back ``self.bounds(lower, upper)``): :func:`validated_tube` answers one
        request at a time, :func:`validated_tubes` all tubes' requests of a round at once.
        The bounds are asked once per state box: a retry of the step on the same box (the
        box grows only when the step went beyond it) reuses them (eq. 11 needs
        ``W = w_bounds(S)`` once per box ``S``)."""
        fn, inp, res, n = self.fn, self.inp, self.res, self.n
        L = fn.L
        inp[self.sl_box_lo] = lo
        inp[self.sl_box_hi] = hi
        inp[self.sl_u] = u
        inp[self.i_dt] = dt
        prev = self.u_prev
        inp[self.i_jump] = 0.0 if prev is None or u is prev or np.array_equal(u, prev) else 1.0
        self.u_prev = u
        state_guess = None
        if self.bounds.fn is not None:
            state_guess = self._initial_state_guess(lo, hi)
            inp[self.i_check] = 1.0
        asked = None  # the state box whose bounds are in inp (a retry on the same box reuses them)
        for _attempt in range(5):
            if state_guess is not None and state_guess is not asked:
                w = yield state_guess  # the driver answers with self.bounds(*state_guess)
                asked = state_guess
                if not _valid_bounds(w, self.bounds.p):
                    raise _Failure("bad-bounds", f"w_bounds returned {w} over the box {state_guess}")
                inp[self.sl_w] = w
                inp[self.sl_s_lo], inp[self.sl_s_hi] = state_guess
            yield  # evaluate inp -> res
            self.calls += 1
            if not np.isfinite(res).all():
                break  # overflow or a domain violation: only a smaller step can help
            if res[self.o_ok] == 1.0:
                both = res[self.o_next_enc].copy()  # the blocks "next" and "enc", adjacent
                nxt = both[: 2 * n]
                if self.splits > 1:
                    elo, ehi = self._sub_enclosures(lo, hi, dt)
                else:
                    elo, ehi = both[2 * n : 3 * n], both[3 * n :]
                inp[self.sl_hist] = res[self.o_hist]
                inp[self.i_use] = 0.0
                if self.b1x_dirty:
                    inp[self.sl_b1x] = self.empty_b1x
                    self.b1x_dirty = False
                return nxt[:n], nxt[n:], elo, ehi
            # retry: widen only what failed
            b1_lo, b1_hi, c0_lo, c0_hi, na_lo, na_hi, a2_lo, a2_hi = (res[sl] for sl in self.retry_parts)
            bad_b1 = (c0_lo < b1_lo) | (c0_hi > b1_hi)
            if bad_b1.any():
                nlo, nhi = _inflate(np.minimum(b1_lo, c0_lo), np.maximum(b1_hi, c0_hi), 0.1)
                b1x = inp[self.sl_b1x]
                b1x[:L] = np.where(bad_b1, nlo, b1x[:L])
                b1x[L:] = np.where(bad_b1, nhi, b1x[L:])
                inp[self.sl_b1x] = b1x
                self.b1x_dirty = True
            bad_a2 = (na_lo < a2_lo) | (na_hi > a2_hi)
            nlo, nhi = _inflate(np.minimum(a2_lo, na_lo), np.maximum(a2_hi, na_hi), 0.5)
            inp[self.sl_a2x] = np.concatenate([np.where(bad_a2, nlo, a2_lo), np.where(bad_a2, nhi, a2_hi)])
            inp[self.i_use] = 1.0
            if state_guess is not None:  # grow the box on the sides the step went beyond
                enc = res[self.o_enc]
                s_lo, s_hi = enc[:n], enc[n:]
                g_lo, g_hi = state_guess
                if (s_lo < g_lo).any() or (s_hi > g_hi).any():
                    state_guess = (
                        np.minimum(g_lo, s_lo)
                        - 0.1 * (np.maximum(g_lo - s_lo, 0.0) + np.maximum(lo - s_lo, 0.0))
                        - 1e-12,
                        np.maximum(g_hi, s_hi)
                        + 0.1 * (np.maximum(s_hi - g_hi, 0.0) + np.maximum(s_hi - hi, 0.0))
                        + 1e-12,
                    )
        inp[self.i_use] = 1.0  # a failed step: restart the guesses
        inp[self.sl_a2x] = 0.0
        inp[self.sl_b1x] = self.empty_b1x
        self.b1x_dirty = False
        return None

    def _sub_enclosures(self, lo: np.ndarray, hi: np.ndarray, dt: float) -> tuple:
        """Enclosures of ``splits`` equal parts ``[s_k, s_k+1]`` of an accepted step:
        ``z(s) ∈ z0 + s c0 + s^2 A2`` for every ``s`` (outward rounded in numpy); shapes
        (splits, n)."""
        fn = self.fn
        A = Arith(NUMPY, 0.0)
        s = np.arange(self.splits + 1) * (dt / self.splits)
        s[0], s[-1] = 0.0, dt
        sa, sb = s[:-1, None], s[1:, None]
        g = fn.graph
        start_lo = np.array([lo[j] if kind == "lo" else hi[j] for kind, j in g.leaves])
        start_hi = np.array([hi[j] if (kind == "hi" or j in g.D) else lo[j] for kind, j in g.leaves])
        c0 = Iv(*fn.part(self.res, "c03"))  # the pair (c0, newA2) of the last Taylor pass
        a2 = Iv(*fn.part(self.res, "A2t"))
        with np.errstate(all="ignore"):
            r = A.add(Iv(start_lo, start_hi), A.quadratic_range(c0, a2, sa, sb))
            finite = np.all(np.isfinite(A.poison()))
        enc = self.res[self.o_enc]
        n = self.n
        if not finite:  # cannot happen for a finite accepted step; keep the whole-step box then
            return np.tile(enc[:n], (self.splits, 1)), np.tile(enc[n:], (self.splits, 1))
        hi_leaf = {j: i for i, (kind, j) in enumerate(g.leaves) if kind == "hi"}
        hi_of = [hi_leaf.get(j, j) for j in range(n)]
        return np.maximum(r.lo[:, :n], enc[:n]), np.minimum(r.hi[:, hi_of], enc[n:])

    def _initial_state_guess(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """A state box that probably contains the step (for bounds that depend on the box):
        the box grown on each side by 1.1 times the last step's reach beyond its box."""
        if self.motion is None:
            grow = 1e-3 * (np.abs(lo) + np.abs(hi)) + 1e-6
            return lo - grow, hi + grow
        # per coordinate on Python floats (the same binary64 operations as numpy's
        # pad = 1e-9 (1 + |lo| + |hi|), lo - 1.1 m0 - pad, hi + 1.1 m1 + pad; cheaper for few)
        g_lo, g_hi = [], []
        for lj, hj, m0, m1 in zip(lo.tolist(), hi.tolist(), self.motion[0], self.motion[1], strict=True):
            pad = 1e-9 * (1.0 + abs(lj) + abs(hj))
            g_lo.append(lj - 1.1 * m0 - pad)
            g_hi.append(hj + 1.1 * m1 + pad)
        return np.array(g_lo), np.array(g_hi)

    def advance(
        self, lo: np.ndarray, hi: np.ndarray, u: np.ndarray, dt: float, t0: float, depth: int = 0
    ) -> Generator[Any, Any, tuple[np.ndarray, np.ndarray, list]]:
        """Integrate ``[t0, t0 + dt]``, halving the step when needed; returns the end box and
        the step enclosures ``[(t0, t1, lo, hi), ...]`` (a generator, as :meth:`try_step`)."""
        step = yield from self.try_step(lo, hi, u, dt)
        if step is not None:
            lo1, hi1, elo, ehi = step
            if self.bounds.fn is not None:  # per side: how far the step's enclosure reached out
                e_lo, e_hi = (elo, ehi) if elo.ndim == 1 else (elo.min(axis=0), ehi.max(axis=0))
                # max(lo - e_lo, 0), max(e_hi - hi, 0) as Python floats (an accepted step is
                # finite; the sign of a zero motion cannot change the guess: pad > 0 follows)
                self.motion = (
                    [d if d > 0.0 else 0.0 for d in map(float.__sub__, lo.tolist(), e_lo.tolist())],
                    [d if d > 0.0 else 0.0 for d in map(float.__sub__, e_hi.tolist(), hi.tolist())],
                )
            if self.splits > 1:
                edges = t0 + np.arange(self.splits + 1) * (dt / self.splits)
                edges[0], edges[-1] = t0, t0 + dt
                return lo1, hi1, [(edges[k], edges[k + 1], elo[k], ehi[k]) for k in range(self.splits)]
            return lo1, hi1, [(t0, t0 + dt, elo, ehi)]
        if depth >= self.max_halvings:
            raise _Failure(
                "no-enclosure",
                f"no a-priori enclosure of the step at t = {t0:.6g} s even with dt = {dt:.3g} s "
                f"({depth} halvings): the vector field may blow up or be too stiff",
            )
        self.halvings += 1
        half = 0.5 * dt
        lo_m, hi_m, enc1 = yield from self.advance(lo, hi, u, half, t0, depth + 1)
        lo_e, hi_e, enc2 = yield from self.advance(lo_m, hi_m, u, half, t0 + half, depth + 1)
        return lo_e, hi_e, enc1 + enc2


def _completed_rows(rows_lo: list) -> int:
    """Rows (after the first) computed before a failure."""
    k = 0
    for r in rows_lo[1:]:
        if not np.all(np.isfinite(r)):
            break
        k += 1
    return k


def _deterministic(system: MixedMonotoneSystem, box0: Box, bounds: _Bounds) -> frozenset:
    point = tuple(bool(v) for v in box0.lower == box0.upper)
    w_point = None if bounds.point is None else tuple(bool(v) for v in bounds.point)
    key = ("D", point, w_point)
    with _CACHE_LOCK:
        per = _CACHE.setdefault(system, {})
        D = per.get(key)
    if D is None:
        D = deterministic_coordinates(_full_graph(system), point, w_point)
        with _CACHE_LOCK:
            per[key] = D
    return D


def validated_tube(
    system: MixedMonotoneSystem,
    box0: Box,
    u_seq: np.ndarray,
    h: float,
    w_bounds: Any,
    *,
    substeps: int,
    steps_per_substep: int = 1,
    max_halvings: int = 8,
    enclosure_splits: int = 1,
) -> Any:
    """The validated reachable tube (see :mod:`verimpc.validated`); arguments are checked
    by :func:`verimpc.reach.embedding_tube`, which calls this with ``method="validated"``.

    Returns
    -------
    Tube
        Rows at the substep points and ``enclosures`` — one box per interval between two
        rows (or ``enclosure_splits`` per interval) containing every true state over it.
    """
    start = time.perf_counter()
    gen = _tube(system, box0, u_seq, h, w_bounds, substeps, steps_per_substep, max_halvings, enclosure_splits, False)
    integ = next(gen)
    evaluate, bounds = integ.evaluate, integ.bounds  # buffers bound to the compiled code or the VM
    try:
        request = next(gen)
        while True:
            if request is None:
                evaluate()
                request = gen.send(None)
            else:
                request = gen.send(bounds(*request))
    except StopIteration as stop:
        tube = stop.value
    tube.wall_time = time.perf_counter() - start
    return tube


def validated_tubes(
    system: MixedMonotoneSystem,
    boxes0: Any,
    u_seq: Any,
    h: float,
    w_bounds: Any,
    *,
    substeps: int,
    steps_per_substep: int = 1,
    max_halvings: int = 8,
    enclosure_splits: int = 1,
    w_bounds_batch: Any = None,
) -> list:
    """Validated tubes of many initial boxes under the same inputs, evaluated in lanes.

    Each tube is exactly the tube :func:`validated_tube` returns for its box (the same
    steps, guesses, halvings and outward-rounded numbers: every tube runs the same driver;
    only the evaluations of the step function are batched — one call of the C
    interpreter of :mod:`.native` per round for all tubes that need one, or CasADi's VM
    lane by lane when the interpreter is not available).

    Parameters
    ----------
    system : MixedMonotoneSystem
    boxes0 : sequence of Box
        Initial boxes (dimension ``n``).
    u_seq : array_like, shape (K, m)
    h : float
    w_bounds : Box or callable ``(lower, upper) -> (w_lo, w_hi)``
        As for :func:`verimpc.reach.embedding_tube` (a callable is called per tube and
        step with that tube's box).
    substeps, steps_per_substep, max_halvings, enclosure_splits : int
        As for :func:`verimpc.reach.embedding_tube`.
    w_bounds_batch : callable ``(lower, upper) -> (w_lo, w_hi)``, optional
        For a callable ``w_bounds``: the same bounds for many boxes at once (``lower``,
        ``upper`` of shape (N, n), results (N, p)), row ``k`` equal to ``w_bounds`` of box
        ``k`` (then the tubes are still exactly the single ones); the bounds requests of a
        round are answered by one call (not with the engine ``"vm"``, the former path).

    Returns
    -------
    list of Tube
        One per box, in order (``wall_time``: the whole batch).
    """
    from ..reach import _check_steps, _check_validated, check_inputs

    if not isinstance(system, MixedMonotoneSystem):
        raise TypeError("system must be a MixedMonotoneSystem")
    boxes = list(boxes0) if not isinstance(boxes0, Box) else [boxes0]
    for b in boxes:
        if not isinstance(b, Box):
            raise TypeError(f"boxes0 must be a sequence of Box, got an element of type {type(b).__name__}")
        if b.n != system.n:
            raise ValueError(f"boxes0 has a box of dimension {b.n}, the system has n = {system.n}")
    u = check_inputs(u_seq, system.m)
    _check_steps(h, substeps, steps_per_substep)
    _check_validated(system, w_bounds, max_halvings, enclosure_splits)
    start = time.perf_counter()
    args = (u, float(h), w_bounds, int(substeps), int(steps_per_substep), int(max_halvings), int(enclosure_splits))
    tubes: list = [None] * len(boxes)
    pending: list = []  # [index, generator, integrator, request]
    for k, b in enumerate(boxes):
        g = _tube(system, b, *args, True)
        integ = next(g)
        pending.append([k, g, integ, next(g)])

    def advance(entry: list, value: Any) -> bool:
        try:
            entry[3] = entry[1].send(value)
            return True
        except StopIteration as stop:
            tubes[entry[0]] = stop.value
            return False

    if native.engine() == "vm":  # the former path throughout: one bounds call per box
        w_bounds_batch = None
    while pending:
        asking = [e for e in pending if e[3] is not None]
        while asking:  # bounds requests first: one call for all of them when w_bounds_batch is given
            answers = _bounds_lanes(asking, w_bounds_batch)
            done = {id(e) for e, a in zip(asking, answers, strict=True) if not advance(e, a)}
            pending = [e for e in pending if id(e) not in done]
            asking = [e for e in pending if e[3] is not None]
        if not pending:
            break
        _evaluate_lanes([e[2] for e in pending])
        pending = [e for e in pending if advance(e, None)]
    wall = time.perf_counter() - start
    for t in tubes:
        t.wall_time = wall
    return tubes


def _bounds_lanes(entries: list, batch: Any) -> list:
    """The bounds over the state boxes the entries ask for (``2p`` each, as
    :class:`_Bounds` returns them): one call of ``batch`` on the stacked boxes, or the
    tubes' own bounds one by one."""
    if batch is None:
        return [e[2].bounds(*e[3]) for e in entries]
    p = entries[0][2].bounds.p
    lower = np.array([e[3][0] for e in entries])
    upper = np.array([e[3][1] for e in entries])
    w_lo, w_hi = batch(lower, upper)
    w_lo = np.asarray(w_lo, dtype=float).reshape(len(entries), p)
    w_hi = np.asarray(w_hi, dtype=float).reshape(len(entries), p)
    return [np.concatenate([w_lo[i], w_hi[i]]) for i in range(len(entries))]


def _evaluate_lanes(integrators: list) -> None:
    """``res := step(inp)`` for every integrator, grouped by step function: one call of the
    C interpreter per group (lanes), or the VM per integrator."""
    groups: dict[int, list] = {}
    for integ in integrators:
        groups.setdefault(id(integ.fn), []).append(integ)
    for group in groups.values():
        fn = group[0].fn
        prog = fn.program() if len(group) > 1 else None
        if prog is None:
            evaluate, inp, res = fn.buffers()
            for integ in group:
                inp[:] = integ.inp
                evaluate()
                integ.res[:] = res
            continue
        out = prog.evaluate(np.stack([integ.inp for integ in group]))
        for integ, row in zip(group, out, strict=True):
            integ.res[:] = row


def _tube(
    system: MixedMonotoneSystem,
    box0: Box,
    u_seq: np.ndarray,
    h: float,
    w_bounds: Any,
    substeps: int,
    steps_per_substep: int,
    max_halvings: int,
    enclosure_splits: int,
    own_buffers: bool,
) -> Generator[Any, None, Any]:
    """The driver of one validated tube, as a generator: it first yields its
    :class:`_Integrator`, then yields None for each evaluation of the step function
    (``integ.inp -> integ.res``) and a state box for each bounds request (see
    :meth:`_Integrator.try_step`), and returns the :class:`~verimpc.reach.Tube`."""
    from ..reach import StepEnclosures, Tube, TubeStatus  # reach dispatches to this module

    start = time.perf_counter()
    n = system.n
    K = u_seq.shape[0]
    dt = h / (substeps * steps_per_substep)
    rows_lo = [box0.lower.copy()]
    rows_hi = [box0.upper.copy()]
    pieces: list = []
    status, message, success = "ok", "", True
    bounds = _Bounds(w_bounds, system.p)
    integ = _Integrator(system, bounds, box0, max_halvings, enclosure_splits, own_buffers)
    yield integ
    try:
        lo, hi = box0.lower.astype(float), box0.upper.astype(float)
        step = 0
        for k in range(K):
            u = u_seq[k]
            for _ in range(substeps):
                for _ in range(steps_per_substep):
                    t0 = step * dt
                    lo, hi, enc = yield from integ.advance(lo, hi, u, dt, t0)
                    pieces.extend(enc)
                    step += 1
                rows_lo.append(lo)
                rows_hi.append(hi)
    except _Failure as exc:
        status, message, success = exc.status, exc.message, False
    N = K * substeps + 1
    while len(rows_lo) < N:  # a failed tube: the rest is unknown
        rows_lo.append(np.full(n, np.nan))
        rows_hi.append(np.full(n, np.nan))
    times = np.arange(N) * (h / substeps)
    done_rows = len(rows_lo) - 1 if success else _completed_rows(rows_lo)
    if pieces and done_rows > 0:
        raw = StepEnclosures(
            np.array([e[2] for e in pieces]),
            np.array([e[3] for e in pieces]),
            np.array([e[0] for e in pieces]),
            np.array([e[1] for e in pieces]),
        )
        # one box per (part of a) row interval: merge the steps of a row (steps_per_substep >
        # 1, halved steps); edges are the rows' times split into enclosure_splits parts
        parts = int(enclosure_splits)
        edges = (times[:done_rows, None] + (h / substeps) * np.arange(parts)[None, :] / parts).ravel()
        edges = np.r_[edges, times[done_rows]]
        if len(raw) == len(edges) - 1:
            enclosures = StepEnclosures(raw.lower, raw.upper, edges[:-1], edges[1:])
        else:
            enclosures = raw.merged(edges)
    else:
        enclosures = StepEnclosures(np.zeros((0, n)), np.zeros((0, n)), np.zeros(0), np.zeros(0))
    integ.fn.count(integ.calls)
    extra = {
        "method": "validated",
        "deterministic_coordinates": list(integ.D),
        "step_calls": integ.calls,
        "halvings": integ.halvings,
    }
    return Tube.from_rows(
        rows_lo,
        rows_hi,
        h=h,
        substeps=substeps,
        inputs=u_seq,
        success=success,
        status=TubeStatus(status),
        message=message,
        wall_time=time.perf_counter() - start,
        extra=extra,
        enclosures=enclosures,
    )
