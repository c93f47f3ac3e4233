"""The embedding system (7) as a scalar expression graph, for interval evaluation.

:func:`trace_embedding` evaluates :func:`verimpc.system.embedding_rhs` of a
:class:`~verimpc.system.MixedMonotoneSystem` on CasADi ``SX`` symbols and reads the
instruction list of the resulting function into an :class:`EmbeddingGraph`: a
hash-consed DAG of scalar operations.  Its *leaves* are the corners of the state box,
the disturbance bounds and the inputs; its outputs are the right-hand side
``(delta(lo, u, w_lo, hi, w_hi), delta(hi, u, w_hi, lo, w_lo))`` of eq. (7).

Deterministic coordinates.  A set ``D`` of state coordinates whose initial box is a
point and whose dynamics depend only on ``x_D``, ``u`` and point-valued disturbances
stays a point: ``lo_D = hi_D`` along the embedding solution (condition (1) of Sec. 5.1
gives ``delta_D(x, x) = f_D(x)``).  :func:`trace_embedding` can substitute ``hi_D :=
lo_D`` symbolically — one leaf per such coordinate — so that the orientation tests of
the decomposition (``x <= xh``, ``min(x, xh)``, ...) fold to constants instead of
sitting on their switching surface, where an interval evaluation would have to take
the hull of both branches.  :func:`deterministic_coordinates` finds the largest such
``D`` from the dependencies of the graph.

The reader only applies exact simplifications (``x - x = 0``, ``x <= x`` is true,
``min(x, x) = x``, ``if_else(1, x) = x``, ``x * x**k = x**(k+1)``, ...) and turns
CasADi's ``(c ? x : 0) + (!c ? y : 0)`` back into one ``select(c, x, y)`` (the hull of
the two branches when ``c`` is undecided, not the sum of two hulls with 0); the constants
of the graph are the binary64 numbers the code computed and are taken as exact.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from typing import Any

import casadi as ca

from ..system import MixedMonotoneSystem, embedding_rhs

__all__ = ["Node", "EmbeddingGraph", "trace_embedding", "deterministic_coordinates", "UnsupportedOperationError"]


class UnsupportedOperationError(ValueError):
    """The embedding uses an operation without a validated (interval Taylor) rule."""


@dataclass(frozen=True)
class Node:
    """One scalar operation: ``op`` applied to the nodes ``args``; ``value`` is the
    constant (``const``), the leaf index (``x``, ``u``, ``w``) or the integer/real
    exponent (``powi``, ``powr``)."""

    op: str
    args: tuple = ()
    value: Any = None


_UNARY = {
    ca.OP_NEG: "neg",
    ca.OP_TWICE: "twice",
    ca.OP_SQRT: "sqrt",
    ca.OP_EXP: "exp",
    ca.OP_LOG: "log",
    ca.OP_SIN: "sin",
    ca.OP_COS: "cos",
    ca.OP_TAN: "tan",
    ca.OP_ATAN: "atan",
    ca.OP_TANH: "tanh",
    ca.OP_FABS: "fabs",
    ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh",
    ca.OP_ASINH: "asinh",
    ca.OP_ERF: "erf",
    ca.OP_EXPM1: "expm1",
    ca.OP_LOG1P: "log1p",
    ca.OP_FLOOR: "floor",
    ca.OP_CEIL: "ceil",
    ca.OP_SIGN: "sign",
    ca.OP_NOT: "not",
}
_BINARY = {
    ca.OP_ADD: "add",
    ca.OP_SUB: "sub",
    ca.OP_MUL: "mul",
    ca.OP_DIV: "div",
    ca.OP_FMIN: "fmin",
    ca.OP_FMAX: "fmax",
    ca.OP_LT: "lt",
    ca.OP_LE: "le",
    ca.OP_EQ: "eq",
    ca.OP_NE: "ne",
    ca.OP_AND: "and",
    ca.OP_OR: "or",
    ca.OP_IF_ELSE_ZERO: "ifz",
}
_OP_NAMES = {getattr(ca, k): k[3:].lower() for k in dir(ca) if k.startswith("OP_")}


@dataclass
class EmbeddingGraph:
    """The right-hand side of eq. (7) as a DAG (nodes in topological order).

    Attributes
    ----------
    n, m, p : int
        Dimensions of the system.
    D : frozenset of int
        Deterministic coordinates (one leaf each, ``hi_j := lo_j``).
    nodes : list of Node
    outputs : list of int
        Node ids of the ``2n`` components: the derivative of ``lo_j`` (index ``j``)
        and of ``hi_j`` (index ``n + j``).
    leaves : list of tuple
        ``("lo", j)`` or ``("hi", j)`` per ``x`` leaf, in leaf order: ``lo_0 ..
        lo_{n-1}`` then ``hi_j`` for ``j`` not in ``D``.
    leaf_output : list of int
        For each leaf the output that is its derivative.
    deps : list of int
        Per node, the bit mask of leaves it depends on (bit ``i`` for ``x`` leaf ``i``,
        bit ``L + k`` for disturbance leaf ``k``; ``L = len(leaves)``).
    """

    n: int
    m: int
    p: int
    D: frozenset
    nodes: list = field(default_factory=list)
    outputs: list = field(default_factory=list)
    leaves: list = field(default_factory=list)
    leaf_output: list = field(default_factory=list)
    deps: list = field(default_factory=list)
    _index: dict = field(default_factory=dict, repr=False)

    # ------------------------------------------------------------ construction
    def _new(self, node: Node, deps: int) -> int:
        key = (node.op, node.args, node.value if node.op != "const" else repr(node.value))
        found = self._index.get(key)
        if found is not None:
            return found
        self.nodes.append(node)
        self.deps.append(deps)
        self._index[key] = len(self.nodes) - 1
        return len(self.nodes) - 1

    def const(self, v: float) -> int:
        return self._new(Node("const", (), float(v)), 0)

    def _is_const(self, i: int, v: float | None = None) -> bool:
        node = self.nodes[i]
        return node.op == "const" and (v is None or node.value == v)

    def add(self, op: str, *args: int, value: Any = None) -> int:
        """Add (or find) ``op(args)`` after the exact simplifications of the module docstring."""
        c = self._is_const
        if len(args) == 2 and args[0] == args[1]:
            a = args[0]
            if op in ("fmin", "fmax", "and", "or"):
                return a
            if op in ("sub",):
                return self.const(0.0)
            if op in ("le", "eq"):
                return self.const(1.0)
            if op in ("lt", "ne"):
                return self.const(0.0)
        if op == "ifz":
            cond, x = args
            if c(cond):
                return x if self.nodes[cond].value != 0.0 else self.const(0.0)
            if c(x, 0.0):
                return x
        if op == "select":
            cond, x, y = args
            if c(cond):
                return x if self.nodes[cond].value != 0.0 else y
            if x == y:
                return x
        if op == "add":
            sel = self._selection(*args)
            if sel is not None:
                return sel
        if op == "mul":
            a, b = args
            for s, t in ((a, b), (b, a)):
                node = self.nodes[t]
                if node.op == "powi" and node.args[0] == s:
                    return self.add("powi", s, value=int(node.value) + 1)
        deps = 0
        for a in args:
            deps |= self.deps[a]
        return self._new(Node(op, tuple(args), value), deps)

    def _selection(self, a: int, b: int) -> int | None:
        """``(c ? x : 0) + (!c ? y : 0)`` — how CasADi writes ``if_else(c, x, y)`` — as one
        ``select(c, x, y)`` node: an interval evaluation of the sum would not know that the
        two conditions exclude each other."""
        na, nb = self.nodes[a], self.nodes[b]
        if na.op != "ifz" or nb.op != "ifz":
            return None
        (ca_, xa), (cb, xb) = na.args, nb.args
        if self.nodes[cb].op == "not" and self.nodes[cb].args[0] == ca_:
            return self.add("select", ca_, xa, xb)
        if self.nodes[ca_].op == "not" and self.nodes[ca_].args[0] == cb:
            return self.add("select", cb, xb, xa)
        return None

    # -------------------------------------------------------------- queries
    @property
    def n_leaves(self) -> int:
        return len(self.leaves)

    def output_deps(self, j: int) -> int:
        """Leaves (bit mask) that the two halves of coordinate ``j`` depend on."""
        return self.deps[self.outputs[j]] | self.deps[self.outputs[self.n + j]]


def _leaves(n: int, D: frozenset) -> list[tuple[str, int]]:
    return [("lo", j) for j in range(n)] + [("hi", j) for j in range(n) if j not in D]


def trace_embedding(system: MixedMonotoneSystem, D: Iterable[int] = ()) -> EmbeddingGraph:
    """Trace the embedding system (7) of ``system`` to an :class:`EmbeddingGraph`.

    Parameters
    ----------
    system : MixedMonotoneSystem
        Its ``embedding`` (or ``delta``) must accept CasADi ``SX`` column vectors — every
        function written with :mod:`verimpc.backend` does.
    D : iterable of int
        Deterministic coordinates (see the module docstring); ``hi_j := lo_j`` for them.

    Raises
    ------
    UnsupportedOperationError
        If the embedding uses an operation without a validated rule (the message names it).
    TypeError
        If the decomposition cannot be evaluated on CasADi symbols.
    """
    n, m, p = system.n, system.m, system.p
    D = frozenset(int(j) for j in D)
    if any(j < 0 or j >= n for j in D):
        raise ValueError(f"D must contain state indices in [0, {n}), got {sorted(D)}")
    leaves = _leaves(n, D)
    xs = ca.SX.sym("x", len(leaves))
    us = ca.SX.sym("u", m)
    ws = ca.SX.sym("w", 2 * p)
    pos = {leaf: i for i, leaf in enumerate(leaves)}
    lo = ca.vertcat(*[xs[pos[("lo", j)]] for j in range(n)])
    hi = ca.vertcat(*[xs[pos[("lo", j)]] if j in D else xs[pos[("hi", j)]] for j in range(n)])
    try:
        d_lo, d_hi = embedding_rhs(system, lo, hi, us, ws[:p], ws[p:])
        out = ca.vertcat(_column(d_lo, n), _column(d_hi, n))
        fun = ca.Function("embedding", [xs, us, ws], [out], {"cse": True})
    except (TypeError, NotImplementedError, RuntimeError, AttributeError) as exc:
        raise TypeError(
            f"the embedding of {system.name!r} cannot be evaluated on CasADi symbols ({type(exc).__name__}: {exc});"
            " method='validated' needs a decomposition written with verimpc.backend operations"
        ) from exc
    g = EmbeddingGraph(n, m, p, D)
    g.leaves = leaves
    g.leaf_output = [j for j in range(n)] + [n + j for _, j in leaves[n:]]
    _read(g, fun)
    return g


def _column(value: Any, n: int) -> ca.SX:
    if isinstance(value, (list, tuple)):
        value = ca.vertcat(*[ca.SX(v) for v in value])
    value = ca.SX(value)
    if value.numel() != n:
        raise TypeError(f"the embedding returned {value.numel()} components, expected n = {n}")
    return ca.densify(ca.reshape(value, n, 1))


def _read(g: EmbeddingGraph, fun: ca.Function) -> None:
    L = len(g.leaves)
    x_leaves = [g._new(Node("x", (), i), 1 << i) for i in range(L)]
    u_leaves = [g._new(Node("u", (), j), 0) for j in range(g.m)]
    w_leaves = [g._new(Node("w", (), k), 1 << (L + k)) for k in range(2 * g.p)]
    leaves = (x_leaves, u_leaves, w_leaves)
    work: dict[int, int] = {}
    outputs = [g.const(0.0)] * (2 * g.n)
    A = g.add
    for k in range(fun.n_instructions()):
        op = fun.instruction_id(k)
        ins = fun.instruction_input(k)
        out = fun.instruction_output(k)
        if op == ca.OP_INPUT:
            work[out[0]] = leaves[ins[0]][ins[1]]
        elif op == ca.OP_OUTPUT:
            outputs[out[1]] = work[ins[0]]
        elif op == ca.OP_CONST:
            work[out[0]] = g.const(fun.instruction_constant(k))
        elif op == ca.OP_ASSIGN:
            work[out[0]] = work[ins[0]]
        elif op in _UNARY:
            work[out[0]] = A(_UNARY[op], work[ins[0]])
        elif op in _BINARY:
            work[out[0]] = A(_BINARY[op], work[ins[0]], work[ins[1]])
        elif op == ca.OP_SQ:
            work[out[0]] = A("powi", work[ins[0]], value=2)
        elif op == ca.OP_INV:
            work[out[0]] = A("div", g.const(1.0), work[ins[0]])
        elif op == ca.OP_HYPOT:
            a, b = work[ins[0]], work[ins[1]]
            work[out[0]] = A("sqrt", A("add", A("powi", a, value=2), A("powi", b, value=2)))
        elif op in (ca.OP_CONSTPOW, ca.OP_POW):
            a, b = work[ins[0]], work[ins[1]]
            node = g.nodes[b]
            if node.op == "const" and float(node.value).is_integer() and abs(node.value) <= 64:
                work[out[0]] = A("powi", a, value=int(node.value))
            elif node.op == "const":
                work[out[0]] = A("powr", a, value=float(node.value))
            else:  # a**b = exp(b log a) (a > 0 is then required)
                work[out[0]] = A("exp", A("mul", b, A("log", a)))
        else:
            name = _OP_NAMES.get(op, str(op))
            raise UnsupportedOperationError(
                f"operation '{name}' (casadi OP_{name.upper()}) has no validated interval rule"
            )
    g.outputs = outputs
    _prune(g)


def _prune(g: EmbeddingGraph) -> None:
    """Drop the nodes no output depends on (e.g. the two ``ifz`` halves that became one
    ``select``): an interval evaluation of a dead ``ifz`` of an infinite constant would
    poison the step although nothing uses it.  Leaves are kept; order is preserved."""
    live = [False] * len(g.nodes)
    stack = list(g.outputs)
    while stack:
        i = stack.pop()
        if not live[i]:
            live[i] = True
            stack.extend(g.nodes[i].args)
    for i, node in enumerate(g.nodes):
        if node.op in ("x", "u", "w"):
            live[i] = True
    if all(live):
        return
    new_id: dict[int, int] = {}
    nodes: list[Node] = []
    deps: list[int] = []
    for i, node in enumerate(g.nodes):
        if live[i]:
            new_id[i] = len(nodes)
            nodes.append(Node(node.op, tuple(new_id[a] for a in node.args), node.value))
            deps.append(g.deps[i])
    g.nodes, g.deps = nodes, deps
    g.outputs = [new_id[o] for o in g.outputs]
    g._index = {(nd.op, nd.args, nd.value if nd.op != "const" else repr(nd.value)): k for k, nd in enumerate(nodes)}


def deterministic_coordinates(
    graph: EmbeddingGraph, point: Iterable[bool], w_point: Iterable[bool] | None = None
) -> frozenset:
    """The largest set ``D`` of coordinates that stay points (module docstring).

    Parameters
    ----------
    graph : EmbeddingGraph
        Traced with ``D = ()``.
    point : sequence of bool, length n
        ``True`` where the initial box is a point (``lower_j == upper_j``).
    w_point : sequence of bool, length p, optional
        ``True`` where the disturbance bound is a point for the whole tube (constant
        bounds only); default: none.

    Returns
    -------
    frozenset of int
        ``j`` is in ``D`` iff its box is a point, both halves of its dynamics depend only
        on coordinates in ``D`` (either corner) and point disturbances, and ``j`` lies on
        no cycle of these dependencies.  (One leaf per coordinate loses the face
        structure of the embedding: for ``x' = -k x`` an interval evaluation over ``[x]``
        grows the width by ``1 + k dt`` per step where the embedding shrinks it; without
        cycles the widths only accumulate the spread of the inputs of each coordinate.)
    """
    if graph.D:
        raise ValueError("deterministic_coordinates needs the graph traced with D = ()")
    n, p = graph.n, graph.p
    L = graph.n_leaves
    point = [bool(v) for v in point]
    wp = [False] * p if w_point is None else [bool(v) for v in w_point]
    leaf_coord = [j for _, j in graph.leaves]
    D = {j for j in range(n) if point[j]}
    uses = {}
    for j in range(n):
        mask = graph.output_deps(j)
        bits = [b for b in range(L + 2 * p) if mask >> b & 1]
        uses[j] = (
            {leaf_coord[b] for b in bits if b < L},
            all(wp[(b - L) % p] for b in bits if b >= L),
        )
    changed = True
    while changed:
        changed = False
        for j in sorted(D):
            coords, w_ok = uses[j]
            if not w_ok or not coords <= D or _on_cycle(j, uses, D):
                D.discard(j)
                changed = True
    return frozenset(D)


def _on_cycle(j: int, uses: dict, D: set) -> bool:
    """``j`` reaches itself through the dependencies inside ``D``."""
    seen: set[int] = set()
    stack = [k for k in uses[j][0] if k in D]
    while stack:
        k = stack.pop()
        if k == j:
            return True
        if k in seen:
            continue
        seen.add(k)
        stack.extend(c for c in uses[k][0] if c in D)
    return False
