"""The expression graph of a traced vector field ``f(x, u, w)``.

:func:`trace` evaluates ``f`` on CasADi ``SX`` symbols (or calls a given
``casadi.Function`` on them), builds an ``SX`` function and reads its instruction list
(``n_instructions``, ``instruction_id``, ``instruction_input``, ``instruction_output``,
``instruction_constant``) into a :class:`Graph`: a hash-consed DAG of scalar nodes
whose operations are the ones listed in :data:`SUPPORTED`.

While the graph is built it is normalised so that the interval rules can be tight:

* integer powers are recognised whatever form CasADi gave them (``x**3`` arrives as
  ``x*sq(x)``, ``x**-2`` as ``1/sq(x)``) and stored as one ``powi`` node with the
  exponent, so that ``x**3`` gets the (tight) monotone rule instead of the product of
  the dependent intervals ``x`` and ``x**2``;
* constant exponents become ``powi``/``powr`` nodes, ``sq``/``inv`` become ``powi``;
* constants are folded and ``x+0, x*1, x*0, x/1, --x`` simplified.

Each node records the set of *interval leaves* it depends on (bit ``j`` for ``x_j``,
bit ``n+k`` for ``w_k``; the inputs ``u`` and constants are exact), and whether a
discontinuous operation occurs below it (the Jacobian construction needs a
Lipschitz ``f``).  :meth:`Graph.derivative` differentiates the graph in forward mode
inside the same representation (``fmin``/``fmax`` get a ``sel`` node, the Clarke
generalised derivative), so Jacobian entries are evaluated by the same interval rules.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["Graph", "Node", "trace", "UnsupportedOperationError", "SUPPORTED", "DISCONTINUOUS"]


class UnsupportedOperationError(ValueError):
    """Raised when ``f`` contains an operation without an interval rule."""


#: Operations with an interval rule (names of :class:`Node` ops).
SUPPORTED = (
    "add",
    "sub",
    "mul",
    "div",
    "neg",
    "twice",
    "powi",
    "powr",
    "pow",
    "sqrt",
    "exp",
    "log",
    "sin",
    "cos",
    "tan",
    "atan",
    "tanh",
    "fabs",
    "fmin",
    "fmax",
    "sinh",
    "cosh",
    "asinh",
    "acosh",
    "asin",
    "acos",
    "atanh",
    "erf",
    "expm1",
    "log1p",
    "floor",
    "ceil",
    "sign",
    "lt",
    "le",
    "not",
    "and",
    "or",
    "ifz",
)

#: Operations that make ``f`` discontinuous (not allowed with ``method="jacobian"``).
DISCONTINUOUS = frozenset({"floor", "ceil", "sign", "lt", "le", "not", "and", "or", "ifz"})
BOOLEAN = frozenset({"lt", "le", "not", "and", "or"})

_OP_NAMES = {getattr(ca, k): k[3:].lower() for k in dir(ca) if k.startswith("OP_")}

_DIRECT = {
    ca.OP_ADD: "add",
    ca.OP_SUB: "sub",
    ca.OP_MUL: "mul",
    ca.OP_DIV: "div",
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
    ca.OP_FMIN: "fmin",
    ca.OP_FMAX: "fmax",
    ca.OP_SINH: "sinh",
    ca.OP_COSH: "cosh",
    ca.OP_ASINH: "asinh",
    ca.OP_ACOSH: "acosh",
    ca.OP_ASIN: "asin",
    ca.OP_ACOS: "acos",
    ca.OP_ATANH: "atanh",
    ca.OP_ERF: "erf",
    ca.OP_EXPM1: "expm1",
    ca.OP_LOG1P: "log1p",
    ca.OP_FLOOR: "floor",
    ca.OP_CEIL: "ceil",
    ca.OP_SIGN: "sign",
    ca.OP_LT: "lt",
    ca.OP_LE: "le",
    ca.OP_NOT: "not",
    ca.OP_AND: "and",
    ca.OP_OR: "or",
    ca.OP_IF_ELSE_ZERO: "ifz",
}


@dataclass(frozen=True)
class Node:
    """One scalar operation.

    Attributes
    ----------
    op : str
        ``"const"``, ``"x"``, ``"u"``, ``"w"`` (leaves) or one of :data:`SUPPORTED`
        (``"sel"`` only appears in derivatives: ``sel(a, b, p, q) = p if a <= b else q``).
    args : tuple of int
        Argument node ids.
    value : float or int or None
        The constant (``const``), the leaf index (``x``/``u``/``w``) or the exponent
        (``powi``/``powr``).
    """

    op: str
    args: tuple = ()
    value: Any = None


def _fold(op: str, vals: list, value: Any) -> float:
    """Constant folding with IEEE semantics (numpy float64, warnings silenced)."""
    a = [np.float64(v) for v in vals]
    with np.errstate(all="ignore"):
        fns: dict[str, Callable[..., Any]] = {
            "add": lambda x, y: x + y,
            "sub": lambda x, y: x - y,
            "mul": lambda x, y: x * y,
            "div": lambda x, y: x / y,
            "neg": lambda x: -x,
            "twice": lambda x: 2.0 * x,
            "powi": lambda x: np.power(x, float(value)),
            "powr": lambda x: np.power(x, float(value)),
            "pow": np.power,
            "sqrt": np.sqrt,
            "exp": np.exp,
            "log": np.log,
            "sin": np.sin,
            "cos": np.cos,
            "tan": np.tan,
            "atan": np.arctan,
            "tanh": np.tanh,
            "fabs": np.abs,
            "fmin": np.fmin,
            "fmax": np.fmax,
            "sinh": np.sinh,
            "cosh": np.cosh,
            "asinh": np.arcsinh,
            "acosh": np.arccosh,
            "asin": np.arcsin,
            "acos": np.arccos,
            "atanh": np.arctanh,
            "erf": lambda x: np.float64(math.erf(x)),
            "expm1": np.expm1,
            "log1p": np.log1p,
            "floor": np.floor,
            "ceil": np.ceil,
            "sign": np.sign,
            "lt": lambda x, y: float(x < y),
            "le": lambda x, y: float(x <= y),
            "not": lambda x: float(x == 0),
            "and": lambda x, y: float(x != 0 and y != 0),
            "or": lambda x, y: float(x != 0 or y != 0),
            "ifz": lambda c, x: x if c != 0 else 0.0,
            "sel": lambda x, y, p, q: p if x <= y else q,
        }
        return float(fns[op](*a))


class Graph:
    """A hash-consed scalar expression DAG over the leaves ``x`` (n), ``u`` (m), ``w`` (p).

    Attributes
    ----------
    nodes : list of Node
    deps : list of int
        Bit mask of the interval leaves each node depends on (``x_j`` -> bit ``j``,
        ``w_k`` -> bit ``n + k``).
    discontinuous : list of str or None
        The first discontinuous operation at or below each node (None if continuous).
    outputs : list of int
        Node ids of ``f_1, ..., f_n``.
    """

    def __init__(self, n: int, m: int, p: int) -> None:
        self.n, self.m, self.p = n, m, p
        self.nodes: list[Node] = []
        self.deps: list[int] = []
        self.discontinuous: list[str | None] = []
        self._powform: list[tuple[int, int]] = []
        self._index: dict[tuple, int] = {}
        self._dmemo: dict[tuple[int, int], int] = {}
        self.outputs: list[int] = []
        self.x = [self._new(Node("x", (), j), 1 << j) for j in range(n)]
        self.u = [self._new(Node("u", (), j), 0) for j in range(m)]
        self.w = [self._new(Node("w", (), k), 1 << (n + k)) for k in range(p)]
        self.zero = self.const(0.0)
        self.one = self.const(1.0)

    # ------------------------------------------------------------ construction
    def _new(self, node: Node, deps: int, disc: str | None = None) -> int:
        key = (node.op, node.args, node.value if node.op != "const" else repr(node.value))
        found = self._index.get(key)
        if found is not None:
            return found
        idx = len(self.nodes)
        self.nodes.append(node)
        self.deps.append(deps)
        self.discontinuous.append(disc)
        self._powform.append((idx, 1))
        self._index[key] = idx
        return idx

    def const(self, value: float) -> int:
        return self._new(Node("const", (), float(value)), 0)

    def is_const(self, i: int, value: float | None = None) -> bool:
        node = self.nodes[i]
        if node.op != "const":
            return False
        return value is None or node.value == value

    def value(self, i: int) -> float:
        return self.nodes[i].value

    def add(self, op: str, *args: int, value: Any = None) -> int:
        """Add (or find) ``op(args)``, simplified; returns the node id."""
        nodes = self.nodes
        if args and all(nodes[a].op == "const" for a in args) and op != "sel":
            return self.const(_fold(op, [nodes[a].value for a in args], value))
        c = self.is_const
        if op == "add":
            a, b = args
            if c(a, 0.0):
                return b
            if c(b, 0.0):
                return a
        elif op == "sub":
            a, b = args
            if c(b, 0.0):
                return a
            if c(a, 0.0):
                return self.add("neg", b)
        elif op == "mul":
            a, b = args
            if c(a, 0.0) or c(b, 0.0):
                return self.zero
            if c(a, 1.0):
                return b
            if c(b, 1.0):
                return a
            if c(a, -1.0):
                return self.add("neg", b)
            if c(b, -1.0):
                return self.add("neg", a)
            (ba, ka), (bb, kb) = self._powform[a], self._powform[b]
            if ba == bb and self.deps[ba]:
                return self.add("powi", ba, value=ka + kb)
        elif op == "div":
            a, b = args
            if c(b, 1.0):
                return a
            if c(a, 0.0) and self.nodes[b].op == "const":
                return self.zero
            (ba, ka), (bb, kb) = self._powform[a], self._powform[b]
            if ba == bb and self.deps[ba]:
                return self.add("powi", ba, value=ka - kb)
            if c(a, 1.0):
                return self.add("powi", b, value=-1)
        elif op == "neg":
            (a,) = args
            if nodes[a].op == "neg":
                return nodes[a].args[0]
        elif op == "twice":
            pass
        elif op == "powi":
            (a,) = args
            k = int(value)
            base, ka = self._powform[a]
            if ka != 1:  # (b**ka)**k = b**(ka*k) for integers
                return self.add("powi", base, value=ka * k)
            if k == 0:
                return self.one
            if k == 1:
                return a
        elif op == "powr":
            (a,) = args
            if float(value).is_integer() and abs(value) <= 64:
                return self.add("powi", a, value=int(value))
            if value == 0.5:
                return self.add("sqrt", a)
        elif op == "pow":
            a, b = args
            if nodes[b].op == "const":
                return self.add("powr", a, value=nodes[b].value)
        deps = 0
        disc = None
        for a in args:
            deps |= self.deps[a]
            disc = disc or self.discontinuous[a]
        if op in DISCONTINUOUS and deps:
            disc = disc or op
        if op in ("not", "and", "or"):
            for a in args:
                if nodes[a].op not in BOOLEAN and nodes[a].op != "const":
                    raise UnsupportedOperationError(
                        f"logical '{op}' of a non-boolean expression (operation '{nodes[a].op}') is not supported"
                    )
        if op == "ifz" and nodes[args[0]].op not in BOOLEAN:
            raise UnsupportedOperationError(
                f"if_else with a non-boolean condition (operation '{nodes[args[0]].op}') is not supported;"
                " use a comparison such as x < y as the condition"
            )
        idx = self._new(Node(op, tuple(args), value), deps, disc)
        if op == "powi" and self._powform[idx] == (idx, 1):
            self._powform[idx] = (args[0], int(value))
        return idx

    # --------------------------------------------------------------- analysis
    def cone(self, roots: list[int]) -> list[int]:
        """Node ids reachable from ``roots`` (topological order)."""
        seen: set[int] = set()
        order: list[int] = []
        stack = [(r, False) for r in roots]
        while stack:
            i, done = stack.pop()
            if done:
                order.append(i)
                continue
            if i in seen:
                continue
            seen.add(i)
            stack.append((i, True))
            stack.extend((a, False) for a in self.nodes[i].args)
        return order

    def leaf_bits(self, mask: int) -> list[int]:
        return [b for b in range(self.n + self.p) if mask >> b & 1]

    def leaf_of_bit(self, bit: int) -> int:
        return self.x[bit] if bit < self.n else self.w[bit - self.n]

    # ---------------------------------------------------------- derivatives
    def derivative(self, i: int, bit: int) -> int:
        """Node id of ``d node_i / d leaf`` (leaf given by its bit), forward mode.

        Raises UnsupportedOperationError for discontinuous operations."""
        if not self.deps[i] >> bit & 1:
            return self.zero
        key = (i, bit)
        if key in self._dmemo:
            return self._dmemo[key]
        node = self.nodes[i]
        op, args, A = node.op, node.args, self.add
        if op in ("x", "w"):
            return self.one
        if op in DISCONTINUOUS:
            raise UnsupportedOperationError(
                f"operation '{op}' is discontinuous: the Jacobian construction needs a Lipschitz f"
            )
        if not args:  # an input or a constant: independent of every leaf
            return self.zero
        d = [self.derivative(a, bit) for a in args]
        a0 = args[0]
        if op == "add":
            r = A("add", d[0], d[1])
        elif op == "sub":
            r = A("sub", d[0], d[1])
        elif op == "neg":
            r = A("neg", d[0])
        elif op == "twice":
            r = A("twice", d[0])
        elif op == "mul":
            r = A("add", A("mul", args[0], d[1]), A("mul", d[0], args[1]))
        elif op == "div":  # (da - v db) / b
            r = A("div", A("sub", d[0], A("mul", i, d[1])), args[1])
        elif op == "powi":
            k = int(node.value)
            r = A("mul", A("mul", self.const(k), A("powi", a0, value=k - 1)), d[0])
        elif op == "powr":
            rr = float(node.value)
            r = A("mul", A("mul", self.const(rr), A("powr", a0, value=rr - 1.0)), d[0])
        elif op == "pow":  # d(a**b) = b a**(b-1) da + log(a) a**b db
            t1 = A("mul", A("mul", args[1], A("pow", a0, A("sub", args[1], self.one))), d[0])
            t2 = A("mul", A("mul", A("log", a0), i), d[1])
            r = A("add", t1, t2)
        elif op == "sqrt":
            r = A("div", d[0], A("twice", i))
        elif op == "exp":
            r = A("mul", i, d[0])
        elif op == "log":
            r = A("div", d[0], a0)
        elif op == "sin":
            r = A("mul", A("cos", a0), d[0])
        elif op == "cos":
            r = A("neg", A("mul", A("sin", a0), d[0]))
        elif op == "tan":
            r = A("mul", A("add", self.one, A("powi", i, value=2)), d[0])
        elif op == "atan":
            r = A("div", d[0], A("add", self.one, A("powi", a0, value=2)))
        elif op == "tanh":
            r = A("mul", A("sub", self.one, A("powi", i, value=2)), d[0])
        elif op == "fabs":
            r = A("mul", A("sign", a0), d[0])
        elif op == "fmin":
            r = A("sel", args[0], args[1], d[0], d[1])
        elif op == "fmax":
            r = A("sel", args[1], args[0], d[0], d[1])
        elif op == "sinh":
            r = A("mul", A("cosh", a0), d[0])
        elif op == "cosh":
            r = A("mul", A("sinh", a0), d[0])
        elif op == "asinh":
            r = A("div", d[0], A("sqrt", A("add", self.one, A("powi", a0, value=2))))
        elif op == "acosh":
            r = A("div", d[0], A("sqrt", A("sub", A("powi", a0, value=2), self.one)))
        elif op == "asin":
            r = A("div", d[0], A("sqrt", A("sub", self.one, A("powi", a0, value=2))))
        elif op == "acos":
            r = A("neg", A("div", d[0], A("sqrt", A("sub", self.one, A("powi", a0, value=2)))))
        elif op == "atanh":
            r = A("div", d[0], A("sub", self.one, A("powi", a0, value=2)))
        elif op == "erf":
            g = A("exp", A("neg", A("powi", a0, value=2)))
            r = A("mul", A("mul", self.const(2.0 / math.sqrt(math.pi)), g), d[0])
        elif op == "expm1":
            r = A("mul", A("exp", a0), d[0])
        elif op == "log1p":
            r = A("div", d[0], A("add", self.one, a0))
        elif op == "sel":
            r = A("sel", args[0], args[1], d[2], d[3])
        else:  # pragma: no cover - every op of SUPPORTED is handled above
            raise UnsupportedOperationError(f"no derivative rule for '{op}'")
        self._dmemo[key] = r
        return r


# --------------------------------------------------------------------- tracing
def _as_column(value: Any, n: int) -> ca.SX:
    if isinstance(value, np.ndarray) and value.dtype == object:  # numpy ufuncs applied to SX
        value = list(value.ravel())
    if isinstance(value, (list, tuple)):
        value = ca.vertcat(*[ca.SX(v) if not isinstance(v, ca.SX) else v for v in value])
    if isinstance(value, (int, float, np.ndarray, ca.DM)):
        value = ca.SX(ca.DM(np.asarray(value, dtype=float).reshape(-1, 1)))
    if isinstance(value, ca.MX):
        raise TypeError(
            "f returned an MX expression for SX arguments; write f with the verimpc backend or casadi"
            " operations that accept SX"
        )
    if not isinstance(value, ca.SX):
        raise TypeError(f"f(x, u, w) must return a casadi expression or a list of them, got {type(value).__name__}")
    if value.numel() != n:
        raise ValueError(f"f(x, u, w) must return {n} components (n = {n}), got shape {value.shape}")
    return ca.densify(ca.reshape(value, n, 1))


def trace(f: Any, n: int, m: int, p: int) -> Graph:
    """Trace ``f(x, u, w)`` (callable or ``casadi.Function``) to a :class:`Graph`.

    Raises
    ------
    UnsupportedOperationError
        If ``f`` uses an operation without an interval rule (the message names it).
    ValueError, TypeError
        If ``f`` has the wrong shape or depends on symbols other than x, u, w.
    """
    xs, us, ws = ca.SX.sym("x", n), ca.SX.sym("u", m), ca.SX.sym("w", p)
    if isinstance(f, ca.Function):
        if f.n_in() != 3:
            raise ValueError(f"a casadi.Function f must have 3 inputs (x, u, w), it has {f.n_in()}")
        for k, (label, size) in enumerate((("x", n), ("u", m), ("w", p))):
            if f.numel_in(k) != size:
                raise ValueError(f"input {k} ({label}) of f must have {size} elements, it has {f.numel_in(k)}")
        g = f
        if f.is_a("MXFunction"):
            try:
                g = f.expand()
            except RuntimeError as exc:
                raise UnsupportedOperationError(f"the MX function f cannot be expanded to SX: {exc}") from exc
        args = [ca.reshape(s, f.size_in(k)) for k, s in enumerate((xs, us, ws))]
        out = g(*args)
        out = out[0] if isinstance(out, (list, tuple)) else out
    elif callable(f):
        out = f(xs, us, ws)
    else:
        raise TypeError("f must be callable f(x, u, w) or a casadi.Function")
    expr = _as_column(out, n)
    try:
        fun = ca.Function("f_traced", [xs, us, ws], [expr], {"cse": True})
    except RuntimeError as exc:
        raise ValueError(f"f depends on symbols other than x, u and w (use inputs u for parameters): {exc}") from exc
    return _read(fun, n, m, p)


def _read(fun: ca.Function, n: int, m: int, p: int) -> Graph:
    g = Graph(n, m, p)
    leaves = (g.x, g.u, g.w)
    work: dict[int, int] = {}
    outputs = [g.zero] * n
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
        elif op == ca.OP_SQ:
            work[out[0]] = g.add("powi", work[ins[0]], value=2)
        elif op == ca.OP_INV:
            work[out[0]] = g.add("powi", work[ins[0]], value=-1)
        elif op in (ca.OP_POW, ca.OP_CONSTPOW):
            work[out[0]] = g.add("pow", work[ins[0]], work[ins[1]])
        elif op == ca.OP_HYPOT:
            a, b = work[ins[0]], work[ins[1]]
            work[out[0]] = g.add("sqrt", g.add("add", g.add("powi", a, value=2), g.add("powi", b, value=2)))
        elif op in _DIRECT:
            work[out[0]] = g.add(_DIRECT[op], *[work[i] for i in ins])
        else:
            name = _OP_NAMES.get(op, str(op))
            raise UnsupportedOperationError(
                f"operation '{name}' (casadi OP_{name.upper()}) has no interval rule; supported: "
                + ", ".join(SUPPORTED)
            )
    g.outputs = outputs
    return g
