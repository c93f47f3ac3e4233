"""The validated step and tube (the method is described in :mod:`verimpc.validated`).

:class:`StepFunction` compiles one step of the embedding system into a single
``casadi.Function`` (interval Taylor models of :mod:`.taylor`, outward rounded by
:mod:`.interval`); :func:`validated_tube` drives it: Picard test, guesses, step halving,
bounds of eq. (11), and assembles the :class:`~verimpc.reach.Tube`.
"""

from __future__ import annotations

import logging
import threading
import time
import weakref
from typing import Any

import casadi as ca
import numpy as np

from ..backend import CASADI, NUMPY
from ..boxes import Box
from ..system import MixedMonotoneSystem
from .graph import EmbeddingGraph, deterministic_coordinates, trace_embedding
from .interval import DBL_MAX, Arith, Iv
from .taylor import TM, TaylorArith, evaluate_graph

__all__ = ["StepFunction", "step_function", "validated_tube", "DEFECT"]

logger = logging.getLogger("verimpc.validated")

#: Absolute allowance added to every enclosure of the right-hand side (see the package
#: docstring: it covers the placement of the extrema of sin/cos at multiples of fl(pi)/2
#: by the library's decomposition functions, which can misstate a range by at most
#: (2.5e-16 (1 + |x|/pi))^2 / 2 < 1e-15 for angles |x| < 1e7).
DEFECT = 1e-15
#: Outputs of the step function (each ``2L``: lower ends, upper ends).
_OUT_KEYS = ("B1", "c0", "newA2", "E", "R", "A2t")
#: Relative (and absolute) slack of the linear coefficients beyond the start derivative.
_B1_SLACK = 2.0**-40


class StepFunction:
    """One validated step of the embedding system of a system, compiled.

    The ``casadi.Function`` maps one input vector — the leaves' start values ``x0``
    (``L``), the upper ends ``dhi`` of the deterministic leaves, an extra hull ``b1x``
    for the linear coefficients (``2L``), the guess ``a2`` of the quadratic coefficients
    (``2L``), the input ``u``, the disturbance bounds ``w`` (``2p``), the step ``dt``
    and a zero — to ``B1`` (the linear coefficients used), ``c0`` (the derivative
    enclosure at the start of the step), ``newA2`` (the Picard image of the quadratic
    coefficients), the endpoint enclosure ``E`` and the enclosure ``R`` of the whole
    step (each ``2L``: lower ends then upper ends) and the poison sum.

    Parameters
    ----------
    graph : EmbeddingGraph
    """

    def __init__(self, graph: EmbeddingGraph) -> None:
        start = time.perf_counter()
        self.graph = graph
        n, m, p = graph.n, graph.m, graph.p
        L = graph.n_leaves
        self.D = sorted(graph.D)
        nD = len(self.D)
        self.L, self.nD = L, nD
        self.layout_in = {}
        sizes = (("x0", L), ("dhi", nD), ("b1x", 2 * L), ("a2", 2 * L), ("u", m), ("w", 2 * p), ("dt", 1), ("zero", 1))
        offset = 0
        for name, size in sizes:
            self.layout_in[name] = slice(offset, offset + size)
            offset += size
        self.n_in = offset
        inp = ca.SX.sym("in", self.n_in)

        def part(name: str) -> list:
            sl = self.layout_in[name]
            return [inp[i] for i in range(sl.start, sl.stop)]

        x0, dhi, b1x, a2, u, w = (part(k) for k in ("x0", "dhi", "b1x", "a2", "u", "w"))
        dt, zero = part("dt")[0], part("zero")[0]
        A = Arith(CASADI, zero)
        T = TaylorArith(A, dt)
        dpos = {j: k for k, j in enumerate(self.D)}
        c0_leaf = []
        for i, (_kind, j) in enumerate(graph.leaves):
            if i < n and j in dpos:
                c0_leaf.append(Iv(x0[i], dhi[dpos[j]]))
            else:
                c0_leaf.append(A.exact(x0[i]))
        u_iv = [A.exact(v) for v in u]
        w_iv = [A.exact(v) for v in w]
        defect = Iv(-DEFECT, DEFECT)
        # pass 1: the right-hand side at the start of the step (plain interval evaluation)
        out0, _ = evaluate_graph(graph, T, [TM(c) for c in c0_leaf], u_iv, w_iv)
        B1 = []
        for i in range(L):
            # slack for rounding-level differences between this pass and the Taylor pass
            g0 = A.add(out0[graph.leaf_output[i]].c0, defect)
            slack = (A.B.abs(g0.lo) + A.B.abs(g0.hi)) * _B1_SLACK + _B1_SLACK
            g0 = Iv(g0.lo - slack, g0.hi + slack)
            B1.append(A.hull(g0, Iv(b1x[i], b1x[L + i])))
        # pass 2: Taylor models along the step, leaves z(s) in z0 + s B1 + s^2 A2 (the guess)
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

        coefs, new_a2, values = picard([Iv(a2[i], a2[L + i]) for i in range(L)])
        # pass 3 (valid when newA2 is inside the guess, which the caller checks): the same
        # with the tighter A2 := newA2, for the endpoint; pass 2's decisions are replayed
        coefs3, new_a2_3, _ = picard(new_a2, values)
        rows: dict[str, list] = {k: [] for k in _OUT_KEYS}
        for i in range(L):
            c0, c1, c2 = coefs3[i]
            a2_tight = A.intersect(new_a2[i], new_a2_3[i])
            r = A.add(A.add(c0_leaf[i], A.mul_step(dt, coefs[i][0])), A.mul_step(T.dt2, a2_tight))
            e = A.add(A.add(c0_leaf[i], A.mul(A.exact(dt), c0)), A.add(A.mul(half_dt2, c1), A.mul(dt3_3, c2)))
            e = A.intersect(e, r)  # both enclose z(dt)
            for key, iv in zip(_OUT_KEYS, (B1[i], coefs[i][0], new_a2[i], e, r, a2_tight), strict=True):
                rows[key].append(iv)
        outputs = []
        self.layout_out = {}
        offset = 0
        for key in _OUT_KEYS:
            outputs.extend([iv.lo for iv in rows[key]] + [iv.hi for iv in rows[key]])
            self.layout_out[key] = (slice(offset, offset + L), slice(offset + L, offset + 2 * L))
            offset += 2 * L
        outputs.append(A.poison())
        self.poison_index = offset
        self.n_out = offset + 1
        self.function = ca.Function("validated_step", [inp], [ca.vertcat(*outputs)], {"cse": True})
        self.build_time = time.perf_counter() - start
        self._local = threading.local()
        logger.debug(
            "validated step of %s (D=%s): %d instructions, built in %.2f s",
            graph,
            self.D,
            self.function.n_instructions(),
            self.build_time,
        )

    def _buffers(self) -> tuple:
        loc = self._local
        if not hasattr(loc, "buf"):
            inp = np.zeros(self.n_in)
            res = np.zeros(self.n_out)
            buf, evaluate = self.function.buffer()
            buf.set_arg(0, memoryview(inp))
            buf.set_res(0, memoryview(res))
            loc.buf, loc.evaluate, loc.inp, loc.res = buf, evaluate, inp, res
        return loc.evaluate, loc.inp, loc.res

    def __call__(
        self,
        x0: np.ndarray,
        dhi: np.ndarray,
        b1x: np.ndarray,
        a2: np.ndarray,
        u: np.ndarray,
        w: np.ndarray,
        dt: float,
    ) -> np.ndarray:
        """Evaluate one step; returns the output vector (see the class docstring)."""
        evaluate, inp, res = self._buffers()
        li = self.layout_in
        inp[li["x0"]] = x0
        inp[li["dhi"]] = dhi
        inp[li["b1x"]] = b1x
        inp[li["a2"]] = a2
        inp[li["u"]] = u
        inp[li["w"]] = w
        inp[li["dt"]] = dt
        inp[li["zero"]] = 0.0
        evaluate()
        return res.copy()

    def part(self, res: np.ndarray, key: str) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = self.layout_out[key]
        return res[lo], res[hi]


_CACHE: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()
_CACHE_LOCK = threading.Lock()


def step_function(system: MixedMonotoneSystem, D: frozenset = frozenset()) -> StepFunction:
    """The compiled :class:`StepFunction` of ``system`` with deterministic coordinates
    ``D`` (cached per system)."""
    with _CACHE_LOCK:
        per = _CACHE.setdefault(system, {})
        fn = per.get(D)
    if fn is None:
        fn = StepFunction(trace_embedding(system, D))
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


def _inflate(lo: np.ndarray, hi: np.ndarray, rel: float) -> tuple[np.ndarray, np.ndarray]:
    r = rel * (hi - lo) + 0.05 * rel * (np.abs(lo) + np.abs(hi)) + 1e-9
    return lo - r, hi + r


class _Bounds:
    """``w_bounds`` as ``bounds(lower, upper) -> w`` (``2p``: lower ends, upper ends)."""

    def __init__(self, w_bounds: Any, p: int) -> None:
        self.p = p
        if isinstance(w_bounds, Box):
            if w_bounds.n != p:
                raise ValueError(f"w_bounds has dimension {w_bounds.n}, the system has p = {p}")
            self.constant = np.concatenate([w_bounds.lower, w_bounds.upper])
            self.point = w_bounds.lower == w_bounds.upper
            self.fn = None
        elif callable(w_bounds):
            self.constant = None
            self.point = None
            self.fn = w_bounds
        else:
            raise TypeError("w_bounds must be a Box or a callable (lower, upper) -> (w_lo, w_hi)")

    def __call__(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        if self.constant is not None:
            return self.constant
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
        self, system: MixedMonotoneSystem, bounds: _Bounds, box0: Box, max_halvings: int, splits: int = 1
    ) -> None:
        self.n = system.n
        self.splits = int(splits)
        graph = _full_graph(system)
        w_point = bounds.point if bounds.point is not None else None
        D = deterministic_coordinates(graph, box0.lower == box0.upper, w_point)
        self.fn = step_function(system, D)
        self.D = self.fn.D
        self.bounds = bounds
        self.max_halvings = int(max_halvings)
        L = self.fn.L
        g = self.fn.graph
        self.lo_leaf = np.arange(self.n)
        hi_pos = {j: i for i, (kind, j) in enumerate(g.leaves) if kind == "hi"}
        self.hi_leaf = np.array([hi_pos.get(j, j) for j in range(self.n)])  # D: the lo leaf
        self.nonD_hi = np.array([j for kind, j in g.leaves if kind == "hi"], dtype=int)
        self.Didx = np.array(self.D, dtype=int)
        self.last: tuple | None = None  # (mid, radius) of the last accepted quadratic coefficients
        self.before: tuple | None = None
        self.b1x = np.concatenate([np.full(L, _EMPTY_LO), np.full(L, _EMPTY_HI)])
        self.calls = 0
        self.halvings = 0
        self.u_prev: np.ndarray | None = None

    # ---------------------------------------------------------------- one step
    def _leaves(self, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        x0 = np.concatenate([lo, hi[self.nonD_hi]])
        return x0, hi[self.Didx]

    def _state_box(self, lo_l: np.ndarray, hi_l: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """State box from leaf enclosures: lower ends of the lo leaves, upper ends of the hi leaves."""
        return lo_l[self.lo_leaf], hi_l[self.hi_leaf]

    def try_step(self, lo: np.ndarray, hi: np.ndarray, u: np.ndarray, dt: float) -> tuple | None:
        """One step of length ``dt`` from the box ``[lo, hi]``: ``(lo', hi', enc_lo, enc_hi)``
        or None when no a-priori enclosure was found (after a few Picard retries)."""
        fn = self.fn
        L = fn.L
        x0, dhi = self._leaves(lo, hi)
        a2 = self._guess(u, L)
        self.u_prev = u
        b1x = self.b1x.copy()
        state_guess = None
        if self.bounds.fn is not None:
            state_guess = self._initial_state_guess(lo, hi, dt)
        for _attempt in range(5):
            if self.bounds.fn is not None:
                w = self.bounds(*state_guess)
                if not np.all(np.isfinite(w)) or np.any(w[: self.bounds.p] > w[self.bounds.p :]):
                    raise _Failure("bad-bounds", f"w_bounds returned {w} over the box {state_guess}")
            else:
                w = self.bounds.constant
            res = fn(x0, dhi, b1x, a2, u, w, dt)
            self.calls += 1
            if not np.isfinite(res).all():
                return None  # overflow or a domain violation: only a smaller step can help
            b1_lo, b1_hi = fn.part(res, "B1")
            c0_lo, c0_hi = fn.part(res, "c0")
            na_lo, na_hi = fn.part(res, "newA2")
            r_lo, r_hi = fn.part(res, "R")
            bad_b1 = (c0_lo < b1_lo) | (c0_hi > b1_hi)
            bad_a2 = (na_lo < a2[:L]) | (na_hi > a2[L:])
            ok_s = True
            if state_guess is not None:
                s_lo, s_hi = self._state_box(r_lo, r_hi)
                ok_s = bool(np.all(s_lo >= state_guess[0]) and np.all(s_hi <= state_guess[1]))
            if not bad_b1.any() and not bad_a2.any() and ok_s:
                e_lo, e_hi = fn.part(res, "E")
                lo1, hi1 = self._state_box(e_lo, e_hi)
                if self.splits > 1:
                    enc_lo, enc_hi = self._sub_enclosures(x0, dhi, res, dt)
                else:
                    enc_lo, enc_hi = self._state_box(r_lo, r_hi)
                self._remember(na_lo, na_hi)
                return lo1, hi1, enc_lo, enc_hi
            # retry: widen only what failed
            if bad_b1.any():
                nlo, nhi = _inflate(np.minimum(b1_lo, c0_lo), np.maximum(b1_hi, c0_hi), 0.1)
                b1x[:L] = np.where(bad_b1, nlo, b1x[:L])
                b1x[L:] = np.where(bad_b1, nhi, b1x[L:])
            if bad_a2.any():
                nlo, nhi = _inflate(np.minimum(a2[:L], na_lo), np.maximum(a2[L:], na_hi), 0.5)
                a2[:L] = np.where(bad_a2, nlo, a2[:L])
                a2[L:] = np.where(bad_a2, nhi, a2[L:])
            if not ok_s:  # grow the box on the sides the step went beyond, by 10 % of the reach
                s_lo, s_hi = self._state_box(r_lo, r_hi)
                g_lo, g_hi = state_guess
                reach_lo = np.maximum(g_lo - s_lo, 0.0)
                reach_hi = np.maximum(s_hi - g_hi, 0.0)
                state_guess = (
                    np.minimum(g_lo, s_lo) - 0.1 * (reach_lo + (lo - s_lo).clip(0)) - 1e-12,
                    np.maximum(g_hi, s_hi) + 0.1 * (reach_hi + (s_hi - hi).clip(0)) + 1e-12,
                )
        return None

    def _sub_enclosures(self, x0: np.ndarray, dhi: np.ndarray, res: np.ndarray, dt: float) -> tuple:
        """Enclosures of ``splits`` equal parts ``[s_k, s_k+1]`` of an accepted step:
        ``z(s) ∈ z0 + s c0 + s^2 A2`` for every ``s`` (outward rounded in numpy); shapes
        (splits, n)."""
        A = Arith(NUMPY, 0.0)
        s = np.arange(self.splits + 1) * (dt / self.splits)
        s[0], s[-1] = 0.0, dt
        sa, sb = s[:-1, None], s[1:, None]
        start_hi = x0.copy()
        start_hi[self.Didx] = dhi
        c0 = Iv(*self.fn.part(res, "c0"))
        a2 = Iv(*self.fn.part(res, "A2t"))
        s2 = Iv(np.maximum(A.down(sa * sa), 0.0), A.up(sb * sb))
        with np.errstate(all="ignore"):
            r = A.add(A.add(Iv(x0, start_hi), A.mul(Iv(sa, sb), c0)), A.mul(s2, a2))
            finite = np.all(np.isfinite(A.poison()))
        if not finite:  # cannot happen for a finite accepted step; keep the whole-step box then
            r_lo, r_hi = self.fn.part(res, "R")
            lo, hi = self._state_box(r_lo, r_hi)
            return np.tile(lo, (self.splits, 1)), np.tile(hi, (self.splits, 1))
        return r.lo[:, self.lo_leaf], r.hi[:, self.hi_leaf]

    def _guess(self, u: np.ndarray, L: int) -> np.ndarray:
        """Guess of the quadratic coefficients (only the Picard test sees it; the endpoint
        uses the image): the last accepted image, its midpoint extrapolated linearly,
        widened by its radius, the last change and 5 % (100 % after an input change)."""
        if self.last is None:
            return np.zeros(2 * L)
        m1, r1 = self.last
        if self.before is not None:
            m0, _ = self.before
            drift = m1 - m0
        else:
            drift = np.zeros_like(m1)
        jump = self.u_prev is not None and not np.array_equal(u, self.u_prev)
        mid = m1 + drift
        rad = 2.0 * r1 + 1.5 * np.abs(drift) + (1.0 if jump else 0.05) * np.abs(m1) + 1e-9
        return np.concatenate([mid - rad, mid + rad])

    def _remember(self, lo: np.ndarray, hi: np.ndarray) -> None:
        self.before = self.last
        self.last = (0.5 * (lo + hi), 0.5 * (hi - lo))

    def _initial_state_guess(self, lo: np.ndarray, hi: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
        """A state box that probably contains the step (for bounds that depend on the box):
        the box grown by the last step's motion."""
        motion = getattr(self, "_last_motion", None)
        if motion is None:
            grow = 1e-3 * (np.abs(lo) + np.abs(hi)) + 1e-6
            return lo - grow, hi + grow
        pad = 1e-9 * (1.0 + np.abs(lo) + np.abs(hi))
        return lo - 1.1 * motion[0] - pad, hi + 1.1 * motion[1] + pad

    def advance(
        self, lo: np.ndarray, hi: np.ndarray, u: np.ndarray, dt: float, t0: float, depth: int = 0
    ) -> tuple[np.ndarray, np.ndarray, list]:
        """Integrate ``[t0, t0 + dt]``, halving the step when needed; returns the end box and
        the step enclosures ``[(t0, t1, lo, hi), ...]``."""
        step = self.try_step(lo, hi, u, dt)
        if step is not None:
            lo1, hi1, elo, ehi = step
            if self.bounds.fn is not None:  # per side: how far the step's enclosure reached out
                e_lo, e_hi = np.atleast_2d(elo).min(axis=0), np.atleast_2d(ehi).max(axis=0)
                self._last_motion = (np.maximum(lo - e_lo, 0.0), np.maximum(e_hi - hi, 0.0))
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
        self.last = self.before = None
        half = 0.5 * dt
        lo_m, hi_m, enc1 = self.advance(lo, hi, u, half, t0, depth + 1)
        lo_e, hi_e, enc2 = self.advance(lo_m, hi_m, u, half, t0 + half, depth + 1)
        return lo_e, hi_e, enc1 + enc2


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
        Rows at the substep points and ``enclosures`` — one box per integration step
        (more where a step was halved) containing every true state over that step.
    """
    from ..reach import StepEnclosures, Tube  # noqa: PLC0415  (reach dispatches to this module)

    start = time.perf_counter()
    n = system.n
    bounds = _Bounds(w_bounds, system.p)
    K = u_seq.shape[0]
    dt = h / (substeps * steps_per_substep)
    rows_lo = [box0.lower.copy()]
    rows_hi = [box0.upper.copy()]
    enclosures: list = []
    status, message, success = "ok", "", True
    integ = None
    try:
        integ = _Integrator(system, bounds, box0, max_halvings, enclosure_splits)
        lo, hi = box0.lower.astype(float), box0.upper.astype(float)
        step = 0
        for k in range(K):
            u = u_seq[k]
            for _ in range(substeps):
                for _ in range(steps_per_substep):
                    t0 = step * dt
                    lo, hi, enc = integ.advance(lo, hi, u, dt, t0)
                    enclosures.extend(enc)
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
    if enclosures:
        enc = StepEnclosures(
            np.array([e[2] for e in enclosures]),
            np.array([e[3] for e in enclosures]),
            np.array([e[0] for e in enclosures]),
            np.array([e[1] for e in enclosures]),
        )
    else:
        enc = StepEnclosures(np.zeros((0, n)), np.zeros((0, n)), np.zeros(0), np.zeros(0))
    extra = {
        "method": "validated",
        "deterministic_coordinates": [] if integ is None else list(integ.D),
        "step_calls": 0 if integ is None else integ.calls,
        "halvings": 0 if integ is None else integ.halvings,
    }
    return Tube(
        np.array(rows_lo),
        np.array(rows_hi),
        times,
        float(h),
        int(substeps),
        u_seq,
        success=success,
        status=status,
        message=message,
        compute_time=time.perf_counter() - start,
        extra=extra,
        enclosures=enc,
    )
