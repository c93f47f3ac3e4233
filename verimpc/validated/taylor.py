"""Second-order Taylor models in time with interval coefficients (the step arithmetic).

A :class:`TM` ``(c0, c1, c2)`` of a node of the embedding graph states that along every
admissible path of one integration step

    value(s)  ∈  c0 + s c1 + s^2 c2      for every s in [0, dt],

with interval coefficients (``None`` is an exact zero).  The leaves are the state
corners, ``z(s) ∈ z0 + s B1 + s^2 A2`` (``A2`` is the a-priori guess the Picard test of
:mod:`verimpc.validated.integrator` checks), the inputs and the disturbance bounds
(constant over the step).  The rules propagate the statement through every
operation, pointwise in ``s`` (every coefficient may depend on ``s`` inside its
interval):

* sums and products: the product of the two polynomials, the terms of degree 3 and 4
  folded into ``c2`` with ``s`` and ``s^2`` replaced by ``[0, dt]`` and ``[0, dt^2]``;
* a smooth function ``f`` (Taylor's theorem with the Lagrange remainder):
  ``f(a(s)) ∈ f(a0) + s f'(a0) a1 + s^2 (f'(a0) a2 + f''(R)/2 (a1 + [0, dt] a2)^2)``
  where ``R = a0 + [0, dt] a1 + [0, dt^2] a2`` encloses the node over the step;
* ``min``/``max``, ``|.|`` and selections: when the comparison is decided over the
  whole step — from the Taylor model of the *difference*, which keeps the correlation
  of quantities that drift together, e.g. the two corners of a thin box — the chosen
  branch is exact; otherwise the first-order form ``min(a0, b0) + s hull(a', b')``
  (``a' = a1 + [0, dt] a2``) holds because ``min`` is 1-Lipschitz;
* ``floor``, ``ceil``, ``sign``, comparisons and logic: their range over the step, as a
  constant (``c1 = c2 = None``); ``if_else`` with an undecided condition: the hull of
  the two branches, coefficient by coefficient (valid because ``s >= 0``).

So the outputs enclose the right-hand side of eq. (7) along the step to second order
when every branch is decided (the local error of a step is then ``O(dt^4)``) and to
first order across a switch of a branch.  All interval operations are those of
:class:`verimpc.validated.interval.Arith` (outward rounded).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

from .graph import EmbeddingGraph
from .interval import C_LIBM, Arith, Iv

__all__ = ["TM", "TaylorArith", "evaluate_graph"]


class TM:
    """A Taylor model ``c0 + s c1 + s^2 c2`` in the step time ``s`` (module docstring)."""

    __slots__ = ("c0", "c1", "c2", "nonfinite", "truth", "rng", "slp")

    def __init__(
        self,
        c0: Iv,
        c1: Iv | None = None,
        c2: Iv | None = None,
        nonfinite: bool = False,
        truth: tuple | None = None,
    ) -> None:
        self.c0, self.c1, self.c2, self.nonfinite = c0, c1, c2, nonfinite
        self.truth = truth  # (certainly nonzero, possibly nonzero) of a comparison or logic result
        self.rng: Iv | None = None  # memo of TaylorArith.range
        self.slp: Iv | None = None  # memo of TaylorArith.slope

    @property
    def constant(self) -> bool:
        """No time dependence (``c1 = c2 = 0``)."""
        return self.c1 is None and self.c2 is None


class TaylorArith:
    """Taylor-model rules over an :class:`Arith` for a step of length ``dt`` (a backend
    value, exact).

    ``decisions`` records the outcome of every comparison a rule makes (per node, while
    :func:`evaluate_graph` runs); a later pass over a *smaller* set of paths (a tighter
    ``A2``) may replay them: a comparison decided for every path of the larger set is
    decided for the smaller one."""

    def __init__(self, A: Arith, dt: Any) -> None:
        self.A = A
        self.dt = dt
        self.dt2 = A.up(dt * dt)  # s^2 in [0, dt2]
        self._two_over_sqrt_pi = A.both(2.0 / math.sqrt(math.pi), C_LIBM)
        self.node = -1
        self.decisions: dict = {}
        self.replay = False

    def _decide(self, tag: str, fn: Callable[[], Any]) -> Any:
        key = (self.node, tag)
        if self.replay and key in self.decisions:
            return self.decisions[key]
        value = fn()
        self.decisions[key] = value
        return value

    # ----------------------------------------------------------------- helpers
    def _add(self, a: Iv | None, b: Iv | None) -> Iv | None:
        if a is None:
            return b
        if b is None:
            return a
        return self.A.add(a, b)

    def _mul(self, a: Iv | None, b: Iv | None) -> Iv | None:
        if a is None or b is None:
            return None
        return self.A.mul(a, b)

    def _step(self, c: Iv | None) -> Iv | None:
        return None if c is None else self.A.mul_step(self.dt, c)

    def _step2(self, c: Iv | None) -> Iv | None:
        return None if c is None else self.A.mul_step(self.dt2, c)

    def range(self, t: TM) -> Iv:
        """An enclosure of the node over the whole step: ``c0 + [0, dt] slope``."""
        if t.rng is None:
            t.rng = t.c0 if t.constant else self.A.add(t.c0, self.A.mul_step(self.dt, self.slope(t)))
        return t.rng

    def slope(self, t: TM) -> Iv:
        """``c1 + [0, dt] c2``: ``value(s) - c0 ∈ s * slope`` (0 for a constant)."""
        if t.slp is None:
            s = self._add(t.c1, self._step(t.c2))
            t.slp = s if s is not None else self._zero()
        return t.slp

    def _zero(self) -> Iv:
        return self.A.const(0.0)

    def _pick(self, flags: list, values: list) -> Iv | None:
        """``values[i]`` for the one flag that is 1 (0/1 backend values, exactly one set):
        ``sum flag_i * value_i`` — exact, since all but one term are exact zeros."""
        terms = [(k, v) for k, v in zip(flags, values, strict=True) if v is not None]
        if not terms:
            return None
        lo = hi = None
        for k, v in terms:
            lo = k * v.lo if lo is None else lo + k * v.lo
            hi = k * v.hi if hi is None else hi + k * v.hi
        return Iv(lo, hi)

    def _pick_tm(self, flags: list, tms: list) -> TM:
        c0 = self._pick(flags, [t.c0 for t in tms])
        assert c0 is not None  # every Taylor model has a constant term
        return TM(c0, self._pick(flags, [t.c1 for t in tms]), self._pick(flags, [t.c2 for t in tms]))

    def _three_way(self, first: Any, second: Any) -> list:
        """0/1 flags ``(first, second and not first, neither)``."""
        A = self.A
        k1 = A.as_bool(first)
        k2 = A.as_bool(A.B.logical_and(A.B.logical_not(first), second))
        k3 = A.as_bool(A.B.logical_not(A.B.logical_or(first, second)))
        return [k1, k2, k3]

    # ------------------------------------------------------------- arithmetic
    def add(self, a: TM, b: TM) -> TM:
        return TM(self.A.add(a.c0, b.c0), self._add(a.c1, b.c1), self._add(a.c2, b.c2))

    def neg(self, a: TM) -> TM:
        A = self.A
        return TM(A.neg(a.c0), None if a.c1 is None else A.neg(a.c1), None if a.c2 is None else A.neg(a.c2))

    def sub(self, a: TM, b: TM) -> TM:
        A = self.A

        def d(x: Iv | None, y: Iv | None) -> Iv | None:
            if y is None:
                return x
            if x is None:
                return A.neg(y)
            return A.sub(x, y)

        return TM(A.sub(a.c0, b.c0), d(a.c1, b.c1), d(a.c2, b.c2))

    def scale(self, c: float, a: TM) -> TM:
        A = self.A
        return TM(
            A.scale(c, a.c0), None if a.c1 is None else A.scale(c, a.c1), None if a.c2 is None else A.scale(c, a.c2)
        )

    def divide_const(self, a: TM, c: Iv) -> TM:
        A = self.A
        return TM(A.div(a.c0, c), None if a.c1 is None else A.div(a.c1, c), None if a.c2 is None else A.div(a.c2, c))

    def mul(self, a: TM, b: TM) -> TM:
        if a is b:
            return self.sqr(a)
        A = self.A
        if a.constant and b.constant:
            return TM(A.mul(a.c0, b.c0))
        m, add = self._mul, self._add
        c0 = A.mul(a.c0, b.c0)
        c1 = add(m(a.c0, b.c1), m(a.c1, b.c0))
        c2 = add(add(m(a.c1, b.c1), m(a.c0, b.c2)), m(a.c2, b.c0))
        c2 = add(c2, self._step(add(m(a.c1, b.c2), m(a.c2, b.c1))))
        c2 = add(c2, self._step2(m(a.c2, b.c2)))
        return TM(c0, c1, c2)

    def sqr(self, a: TM) -> TM:
        A = self.A
        if a.constant:
            return TM(A.sqr(a.c0))
        add = self._add
        c1 = None if a.c1 is None else A.scale(2.0, A.mul(a.c0, a.c1))
        c2 = add(None if a.c1 is None else A.sqr(a.c1), None if a.c2 is None else A.scale(2.0, A.mul(a.c0, a.c2)))
        c2 = add(c2, self._step(None if a.c1 is None or a.c2 is None else A.scale(2.0, A.mul(a.c1, a.c2))))
        c2 = add(c2, self._step2(None if a.c2 is None else A.sqr(a.c2)))
        return TM(A.sqr(a.c0), c1, c2)

    def unary(self, a: TM, f: Callable[[Iv], Iv], df: Callable[[Iv], Iv], d2f: Callable[[Iv], Iv]) -> TM:
        """``f(a)`` by Taylor's theorem with the Lagrange remainder (module docstring)."""
        A = self.A
        c0 = f(a.c0)
        if a.constant:
            return TM(c0)
        d0 = df(a.c0)
        curv = A.scale(0.5, A.mul(d2f(self.range(a)), A.sqr(self.slope(a))))
        c1 = self._mul(d0, a.c1)
        c2 = self._add(self._mul(d0, a.c2), curv)
        return TM(c0, c1, c2)

    def inv(self, a: TM) -> TM:
        A = self.A
        return self.unary(
            a,
            A.inv,
            lambda x: A.neg(A.inv(A.sqr(x))),
            lambda x: A.scale(2.0, A.inv(A.powi(x, 3))),
        )

    def div(self, a: TM, b: TM) -> TM:
        if b.constant and b.c0.value is not None:
            return self.divide_const(a, b.c0)
        if a.constant and b.constant:
            return TM(self.A.div(a.c0, b.c0))
        return self.mul(a, self.inv(b))

    # ------------------------------------------------------------- selections
    def _order(self, a: TM, b: TM) -> tuple[Any, Any, Any, Any]:
        """``(a <= b certainly, a <= b possibly, b <= a certainly, b <= a possibly)`` over
        the whole step, from the Taylor model of ``b - a`` (which keeps the correlation
        of the two) or, for two constants, from their intervals (exact comparisons)."""
        if a.constant and b.constant:
            x, y = a.c0, b.c0
            return x.hi <= y.lo, x.lo <= y.hi, y.hi <= x.lo, y.lo <= x.hi
        d = self._difference(a, b)
        return d.lo >= 0.0, d.hi >= 0.0, d.hi <= 0.0, d.lo <= 0.0

    def _difference(self, a: TM, b: TM) -> Iv:
        """An enclosure of ``b - a`` over the step, ``(b0 - a0) + [0, dt] (b' - a')``
        (``'`` the slopes), which keeps the common drift of the two out of the width."""
        A = self.A
        return A.add(A.sub(b.c0, a.c0), A.mul_step(self.dt, A.sub(self.slope(b), self.slope(a))))

    def _strict(self, a: TM, b: TM) -> tuple[Any, Any]:
        """``(a < b certainly, a < b possibly)``."""
        if a.constant and b.constant:
            return a.c0.hi < b.c0.lo, a.c0.lo < b.c0.hi
        d = self._difference(a, b)
        return d.lo > 0.0, d.hi > 0.0

    def _truth(self, certain: Any, possible: Any) -> TM:
        A = self.A
        return TM(Iv(A.as_bool(certain), A.as_bool(possible)), truth=(certain, possible))

    def lt(self, a: TM, b: TM) -> TM:
        return self._truth(*self._strict(a, b))

    def le(self, a: TM, b: TM) -> TM:
        c, p, _, _ = self._order(a, b)
        return self._truth(c, p)

    def eq(self, a: TM, b: TM) -> TM:
        B = self.A.B
        le_c, le_p, ge_c, ge_p = self._order(a, b)
        return self._truth(B.logical_and(le_c, ge_c), B.logical_and(le_p, ge_p))

    def ne(self, a: TM, b: TM) -> TM:
        return self.logical_not(self.eq(a, b))

    def _nonzero(self, a: TM, tag: str = "nonzero") -> tuple[Any, Any]:
        """(``a != 0`` certainly, possibly) over the step (``tag`` names the decision among
        those of one node)."""
        if a.truth is not None:
            return a.truth

        def compute() -> tuple[Any, Any]:
            B = self.A.B
            r = self.range(a)
            return B.logical_or(r.lo > 0.0, r.hi < 0.0), B.logical_or(r.lo != 0.0, r.hi != 0.0)

        return self._decide(tag, compute)

    def logical_not(self, a: TM) -> TM:
        B = self.A.B
        c, p = self._nonzero(a)
        return self._truth(B.logical_not(p), B.logical_not(c))

    def logical_and(self, a: TM, b: TM) -> TM:
        B = self.A.B
        (ca_, pa), (cb, pb) = self._nonzero(a, "a"), self._nonzero(b, "b")
        return self._truth(B.logical_and(ca_, cb), B.logical_and(pa, pb))

    def logical_or(self, a: TM, b: TM) -> TM:
        B = self.A.B
        (ca_, pa), (cb, pb) = self._nonzero(a, "a"), self._nonzero(b, "b")
        return self._truth(B.logical_or(ca_, cb), B.logical_or(pa, pb))

    def if_else_zero(self, cond: TM, x: TM) -> TM:
        """``x`` if ``cond != 0`` else 0: coefficient by coefficient ``x`` (certainly),
        ``hull(x, 0)`` (possibly) or 0, written as ``p min(c, 0) + k max(c, 0)`` for the
        lower end (``k``, ``p`` the 0/1 certain/possible flags; exact on finite values)."""
        A = self.A
        B = A.B
        certain, possible = self._nonzero(cond)
        if x.nonfinite:
            A.poison_if(possible)
            return TM(self._zero())
        k, p = A.as_bool(certain), A.as_bool(possible)

        def coef(c: Iv) -> Iv:
            lo = p * B.minimum(c.lo, 0.0) + k * B.maximum(c.lo, 0.0)
            hi = p * B.maximum(c.hi, 0.0) + k * B.minimum(c.hi, 0.0)
            return Iv(lo, hi)

        return TM(coef(x.c0), None if x.c1 is None else coef(x.c1), None if x.c2 is None else coef(x.c2))

    def select(self, cond: TM, x: TM, y: TM) -> TM:
        """``x`` if ``cond != 0`` else ``y``; the coefficient-wise hull when undecided
        (valid since ``s >= 0``)."""
        certain, possible = self._nonzero(cond)
        if x.nonfinite and y.nonfinite:
            # both branches unbounded (e.g. the +-inf of a pole branch of a quotient): the
            # result is unbounded too; whoever uses it poisons the step (a select whose
            # condition discards it does not)
            return x
        if x.nonfinite or y.nonfinite:
            A = self.A
            A.poison_if(possible if x.nonfinite else A.B.logical_not(certain))
            return y if x.nonfinite else x
        A = self.A

        def hull(p: Iv | None, q: Iv | None) -> Iv | None:
            if p is None and q is None:
                return None
            return A.hull(p if p is not None else self._zero(), q if q is not None else self._zero())

        both = TM(A.hull(x.c0, y.c0), hull(x.c1, y.c1), hull(x.c2, y.c2))
        B = A.B
        return self._pick_tm(self._three_way(certain, B.logical_not(possible)), [x, y, both])

    def minimum(self, a: TM, b: TM, maximum: bool = False) -> TM:
        A = self.A
        pick = A.maximum if maximum else A.minimum
        if a.constant and b.constant:
            return TM(pick(a.c0, b.c0))
        a_le_b, b_le_a = self._decide("order", lambda: self._order(a, b)[::2])
        fallback = TM(pick(a.c0, b.c0), A.hull(self.slope(a), self.slope(b)))
        first, second = (b, a) if maximum else (a, b)
        return self._pick_tm(self._three_way(a_le_b, b_le_a), [first, second, fallback])

    def abs(self, a: TM) -> TM:
        A = self.A
        if a.constant:
            return TM(A.abs(a.c0))

        def compute() -> tuple[Any, Any]:
            r = self.range(a)
            return r.lo >= 0.0, r.hi <= 0.0

        pos, neg = self._decide("sign", compute)
        m = A.mag(self.slope(a))
        fallback = TM(A.abs(a.c0), Iv(-m, m))
        return self._pick_tm(self._three_way(pos, neg), [a, self.neg(a), fallback])

    def step_function(self, a: TM, fn: Callable[[Iv], Iv]) -> TM:
        """``floor``, ``ceil``, ``sign``: the range over the step, as a constant."""
        return TM(fn(self.range(a)))


def _unary_rules(T: TaylorArith) -> dict[str, tuple]:
    """``op -> (f, f', f'')`` as interval functions, for :meth:`TaylorArith.unary`."""
    A = T.A

    def neg(fn: Callable[[Iv], Iv]) -> Callable[[Iv], Iv]:
        return lambda x: A.neg(fn(x))

    def one_plus_sq(x: Iv) -> Iv:
        return A.add(A.const(1.0), A.sqr(x))

    def tan_d(x: Iv) -> Iv:
        return one_plus_sq(A.tan(x))

    def tanh_d(x: Iv) -> Iv:
        return A.sub(A.const(1.0), A.sqr(A.tanh(x)))

    def gauss(x: Iv) -> Iv:
        return A.mul(T._two_over_sqrt_pi, A.exp(A.neg(A.sqr(x))))

    return {
        "sin": (A.sin, A.cos, neg(A.sin)),
        "cos": (A.cos, neg(A.sin), neg(A.cos)),
        "exp": (A.exp, A.exp, A.exp),
        "expm1": (A.expm1, A.exp, A.exp),
        "log": (A.log, A.inv, lambda x: A.neg(A.inv(A.sqr(x)))),
        "log1p": (
            A.log1p,
            lambda x: A.inv(A.add(A.const(1.0), x)),
            lambda x: A.neg(A.inv(A.sqr(A.add(A.const(1.0), x)))),
        ),
        "sqrt": (
            A.sqrt,
            lambda x: A.inv(A.scale(2.0, A.sqrt(x))),
            lambda x: A.neg(A.inv(A.scale(4.0, A.mul(x, A.sqrt(x))))),
        ),
        "tan": (A.tan, tan_d, lambda x: A.scale(2.0, A.mul(A.tan(x), tan_d(x)))),
        "atan": (
            A.atan,
            lambda x: A.inv(one_plus_sq(x)),
            lambda x: A.neg(A.scale(2.0, A.mul(x, A.inv(A.sqr(one_plus_sq(x)))))),
        ),
        "tanh": (A.tanh, tanh_d, lambda x: A.neg(A.scale(2.0, A.mul(A.tanh(x), tanh_d(x))))),
        "sinh": (A.sinh, A.cosh, A.sinh),
        "cosh": (A.cosh, A.sinh, A.cosh),
        "asinh": (
            A.asinh,
            lambda x: A.inv(A.sqrt(one_plus_sq(x))),
            lambda x: A.neg(A.mul(x, A.inv(A.mul(one_plus_sq(x), A.sqrt(one_plus_sq(x)))))),
        ),
        "erf": (A.erf, gauss, lambda x: A.neg(A.scale(2.0, A.mul(x, gauss(x))))),
    }


def evaluate_graph(
    graph: EmbeddingGraph,
    T: TaylorArith,
    x_leaves: list[TM],
    u: list[Iv],
    w: list[Iv],
    previous: list[TM] | None = None,
) -> tuple[list[TM], list[TM]]:
    """The Taylor models of the ``2n`` outputs of ``graph`` (eq. 7 along the step).

    Parameters
    ----------
    graph : EmbeddingGraph
    T : TaylorArith
    x_leaves : list of TM, one per leaf of the graph
    u, w : list of Iv
        The inputs (``m``) and the disturbance bounds (``2p``: lower then upper), constant
        over the step.
    previous : list of TM, optional
        The node values of a pass over a *larger* set of paths (same ``T``): its
        constant nodes are reused and its decisions replayed (see :class:`TaylorArith`).

    Returns
    -------
    (outputs, values) : the output Taylor models and those of every node.
    """
    A = T.A
    rules = _unary_rules(T)
    T.replay = previous is not None
    values: list[TM | None] = [None] * len(graph.nodes)
    for i, node in enumerate(graph.nodes):
        T.node = i
        op = node.op
        if previous is not None and op not in ("x",) and previous[i].constant:
            values[i] = previous[i]
            continue
        if op == "const":
            v = float(node.value)
            values[i] = TM(A.const(v), nonfinite=not math.isfinite(v))
            continue
        if op == "x":
            values[i] = x_leaves[node.value]
            continue
        if op == "u":
            values[i] = TM(u[node.value])
            continue
        if op == "w":
            values[i] = TM(w[node.value])
            continue
        args = [values[j] for j in node.args]
        if op == "ifz" and not args[0].nonfinite:
            values[i] = T.if_else_zero(args[0], args[1])
            continue
        if op == "select" and not args[0].nonfinite:
            values[i] = T.select(*args)
            continue
        if op in _COMPARISONS and sum(a.nonfinite for a in args) == 1:
            # a comparison with an infinite constant (``|x| == inf`` of an overflow test):
            # decided, since every other value is finite (or the step is poisoned anyway)
            inf_node = graph.nodes[node.args[0] if args[0].nonfinite else node.args[1]]
            const = inf_node.value if inf_node.op == "const" else math.nan
            if not math.isnan(const):
                values[i] = TM(A.const(_compare_with_infinity(op, const, args[0].nonfinite)))
                continue
        if any(a.nonfinite for a in args):  # an inf/nan constant outside an if_else: always fail
            A.poison_terms.append(math.nan)
            values[i] = TM(A.const(0.0))
            continue
        values[i] = _apply(T, rules, op, node, args)
    T.replay = False
    done = [v for v in values if v is not None]
    assert len(done) == len(values)  # nodes are in topological order: every one is evaluated
    return [done[o] for o in graph.outputs], done


_COMPARISONS = ("lt", "le", "eq", "ne")


def _compare_with_infinity(op: str, const: float, const_first: bool) -> float:
    """``a op b`` (1.0 or 0.0) when one side is the infinite constant ``const`` and the other
    any finite number."""
    if op == "eq":
        return 0.0
    if op == "ne":
        return 1.0
    # lt / le with a finite x: x < +inf, not x < -inf; +inf < x never, -inf < x always
    finite_below = const > 0  # x < const
    return float(not finite_below) if const_first else float(finite_below)


def _powi(T: TaylorArith, a: TM, k: int) -> TM:
    A = T.A
    if k == 2:
        return T.sqr(a)
    if k < 0:
        return T.inv(_powi(T, a, -k))
    return T.unary(
        a,
        lambda x: A.powi(x, k),
        lambda x: A.scale(float(k), A.powi(x, k - 1)),
        lambda x: A.scale(float(k * (k - 1)), A.powi(x, k - 2)),
    )


def _apply(T: TaylorArith, rules: dict, op: str, node: Any, a: list[TM]) -> TM:
    A = T.A
    if op == "add":
        return T.add(a[0], a[1])
    if op == "sub":
        return T.sub(a[0], a[1])
    if op == "mul":
        return T.mul(a[0], a[1])
    if op == "div":
        return T.div(a[0], a[1])
    if op == "neg":
        return T.neg(a[0])
    if op == "twice":
        return T.scale(2.0, a[0])
    if op == "powi":
        return _powi(T, a[0], int(node.value))
    if op == "powr":
        r = float(node.value)

        def pw(e: float) -> Callable[[Iv], Iv]:
            return lambda x: A.exp(A.scale(e, A.log(x)))

        return T.unary(
            a[0],
            pw(r),
            lambda x: A.scale(r, pw(r - 1.0)(x)),
            lambda x: A.scale(r * (r - 1.0), pw(r - 2.0)(x)),
        )
    if op in rules:
        return T.unary(a[0], *rules[op])
    if op == "fabs":
        return T.abs(a[0])
    if op == "fmin":
        return T.minimum(a[0], a[1])
    if op == "fmax":
        return T.minimum(a[0], a[1], maximum=True)
    if op == "floor":
        return T.step_function(a[0], A.floor)
    if op == "ceil":
        return T.step_function(a[0], A.ceil)
    if op == "sign":
        return T.step_function(a[0], A.sign)
    if op == "lt":
        return T.lt(a[0], a[1])
    if op == "le":
        return T.le(a[0], a[1])
    if op == "eq":
        return T.eq(a[0], a[1])
    if op == "ne":
        return T.ne(a[0], a[1])
    if op == "not":
        return T.logical_not(a[0])
    if op == "and":
        return T.logical_and(a[0], a[1])
    if op == "or":
        return T.logical_or(a[0], a[1])
    raise AssertionError(f"no rule for {op!r}")  # pragma: no cover - the reader admits only the ops above
