"""Automatic decomposition functions (Sec. 5.1) for vector fields written with CasADi.

:func:`mixed_monotone` traces ``f`` to an expression graph (:mod:`.graph`), generates
the decomposition function by interval evaluation of that graph with the tight
primitives of :mod:`verimpc.decomposition` (:mod:`.codegen`) and returns a
:class:`~verimpc.system.MixedMonotoneSystem`.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from .. import decomposition as _dec
from ..backend import CASADI, NUMPY, backend_of
from ..decomposition import _extras
from ..system import MixedMonotoneSystem
from .codegen import METHODS, generate_delta, generate_point
from .graph import Graph, UnsupportedOperationError, trace

__all__ = ["mixed_monotone", "AutoDecomposition", "AutoEmbedding", "AutoVectorField"]

logger = logging.getLogger("verimpc.auto")

_NAMESPACE = {
    name: getattr(_dec, name)
    for name in (
        "d_mul",
        "d_scale",
        "d_sin",
        "d_cos",
        "d_square",
        "d_abs",
        "d_div",
        "d_tan",
        "d_powi",
        "d_pow",
        "d_cosh",
        "d_sin_pair",
        "d_cos_pair",
        "d_mul_pair",
        "d_scale_pair",
        "d_square_pair",
        "d_abs_pair",
    )
}
_NAMESPACE.update(INF=float("inf"), NAN=float("nan"))


def _compile(source: str, name: str) -> Callable[..., Any]:
    namespace = dict(_NAMESPACE)
    exec(compile(source, f"<verimpc.auto {name}>", "exec"), namespace)  # noqa: S102 - our own generated code
    return namespace[name]


def _broadcast(out: np.ndarray, batch: tuple) -> np.ndarray:
    shape = batch + out.shape[-1:]
    return out if out.shape == shape else np.array(np.broadcast_to(out, shape))


def _is_mx(*values: Any) -> bool:
    return any(isinstance(v, ca.MX) for v in values)


class _Generated:
    """A generated function of the backend namespace (picklable through its source)."""

    _entry = ""
    _arity = 0

    def __init__(self, source: str, sizes: tuple[int, ...]) -> None:
        self.source = source
        self._sizes = sizes
        self._fn = _compile(source, self._entry)
        self._casadi: ca.Function | None = None

    def __getstate__(self) -> dict:
        state = dict(self.__dict__)
        state["_fn"] = None
        state["_casadi"] = None
        return state

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._fn = _compile(self.source, self._entry)

    def _evaluate(self, *args: Any) -> Any:
        if _is_mx(*args):
            out = self.casadi_function()(
                *[a if isinstance(a, ca.MX) else ca.MX(ca.DM(np.asarray(a, dtype=float))) for a in args]
            )
            return tuple(out) if isinstance(out, (list, tuple)) else out
        B = backend_of(*args)
        X = _extras(B)
        if B is NUMPY:
            with np.errstate(all="ignore"):
                out = self._fn(B, X, *args)
            # components that are constants (or depend on u only) must not drop the batch axes
            batch = np.broadcast_shapes(*[np.shape(a)[:-1] for a in args if np.ndim(a) >= 1])
            if isinstance(out, tuple):
                return tuple(_broadcast(o, batch) for o in out)
            return _broadcast(out, batch)
        return self._fn(B, X, *args)

    def casadi_function(self) -> ca.Function:
        """The function as a ``casadi.Function`` of SX (built once)."""
        if self._casadi is None:
            syms = [ca.SX.sym(f"a{k}", size) for k, size in enumerate(self._sizes)]
            out = self._fn(CASADI, _extras(CASADI), *syms)
            outs = list(out) if isinstance(out, tuple) else [out]
            self._casadi = ca.Function(self._entry.strip("_"), syms, outs, {"cse": True})
        return self._casadi


class AutoDecomposition(_Generated):
    """The generated decomposition function ``delta(x, u, w, xh, wh)``.

    Callable on float lists, numpy arrays (shapes ``(..., n)`` etc., batched on the
    leading axes) and CasADi ``SX`` column vectors (the expression is inlined, so
    derivatives are exact); with ``MX`` arguments it calls :meth:`casadi_function`.

    Attributes
    ----------
    method : str
        ``"natural"``, ``"jacobian"`` or ``"best"``.
    source : str
        The generated Python source.
    graph : Graph
        The traced graph of ``f``.
    """

    _entry = "_delta"

    def __init__(self, graph: Graph, method: str, jacobian: dict | None) -> None:
        self.method = method
        self.graph = graph
        super().__init__(generate_delta(graph, method, jacobian), (graph.n, graph.m, graph.p, graph.n, graph.p))

    def __call__(self, x: Any, u: Any, w: Any, xh: Any, wh: Any) -> Any:
        return self._evaluate(x, u, w, xh, wh)

    def __repr__(self) -> str:
        return f"AutoDecomposition(method={self.method!r}, nodes={len(self.graph.nodes)})"


class AutoEmbedding(_Generated):
    """Both halves of the embedding system (7) in one pass:
    ``embedding(x, xh, u, w, wh) = (delta(x, u, w, xh, wh), delta(xh, u, wh, x, w))``
    for the :class:`AutoDecomposition` of the same graph and method (every node that
    does not depend on the face variable is evaluated once for both halves).  Used by
    :func:`~verimpc.system.embedding_rhs` (``MixedMonotoneSystem.embedding``)."""

    _entry = "_embedding"

    def __init__(self, graph: Graph, method: str, jacobian: dict | None) -> None:
        self.method = method
        super().__init__(
            generate_delta(graph, method, jacobian, joint=True), (graph.n, graph.n, graph.m, graph.p, graph.p)
        )

    def __call__(self, x: Any, xh: Any, u: Any, w: Any, wh: Any) -> tuple[Any, Any]:
        return self._evaluate(x, xh, u, w, wh)


class AutoVectorField(_Generated):
    """Point evaluation ``f(x, u, w)`` of a traced ``casadi.Function`` (same backends as
    :class:`AutoDecomposition`)."""

    _entry = "_f"

    def __init__(self, graph: Graph) -> None:
        super().__init__(generate_point(graph), (graph.n, graph.m, graph.p))

    def __call__(self, x: Any, u: Any, w: Any) -> Any:
        return self._evaluate(x, u, w)


def _check_dim(value: Any, label: str, minimum: int) -> int:
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or value < minimum:
        raise ValueError(f"{label} must be an integer >= {minimum}, got {value!r}")
    return int(value)


def mixed_monotone(
    f: Callable[..., Any] | ca.Function,
    n: int,
    m: int,
    p: int,
    *,
    method: str = "natural",
    name: str | None = None,
    state_names: Sequence[str] = (),
    input_names: Sequence[str] = (),
    disturbance_names: Sequence[str] = (),
) -> MixedMonotoneSystem:
    """A mixed monotone system whose decomposition function is built automatically.

    Parameters
    ----------
    f : callable ``f(x, u, w)`` or casadi.Function
        The vector field of eq. (2), written with CasADi operations or the
        :mod:`verimpc.backend` namespace (it is called once on ``SX`` symbols
        ``x`` (n, 1), ``u`` (m, 1), ``w`` (p, 1)), or a ``casadi.Function`` with these
        three inputs (an ``MX`` function is expanded to ``SX``).
    n, m, p : int
        State, input and disturbance dimensions.
    method : {"natural", "jacobian", "best"}
        * ``"natural"``: interval evaluation of the graph of ``f`` with the tight
          primitives of :mod:`verimpc.decomposition`.  Every primitive is increasing
          in its first and decreasing in its hat arguments on the whole space, so
          conditions (1)-(4) of Sec. 5.1 hold by construction, and the result is
          the exact range of ``f_i`` over the face whenever every interval variable
          occurs once in ``f_i`` (otherwise an enclosure).
        * ``"jacobian"``: the centred mean-value form with an interval enclosure of
          the Jacobian (the construction of ref. [1] / immrax's ``jacif``, see
          :func:`~verimpc.auto.codegen.generate_delta`).  Requires a Lipschitz ``f``
          (no ``floor``, comparisons, ``if_else``...).
        * ``"best"``: componentwise the tighter of the two (components with
          discontinuous operations use the natural rule).
        The Jacobian-based values satisfy condition (1) everywhere and (2)-(4) on
        ordered pairs (``x <= xh, w <= wh`` or the reverse), the region the
        embedding system (7) lives in (it is forward invariant); only the natural
        method is monotone for non-comparable pairs too (away from singular boxes,
        whose ``±inf`` orientation is taken from ``sum(xh - x)``).
    name : str, optional
        Label (default ``"<f name> (automatic)"``).
    state_names, input_names, disturbance_names : sequence of str, optional

    Returns
    -------
    MixedMonotoneSystem
        ``delta`` is an :class:`AutoDecomposition` (component ``i`` of
        ``delta(x, u, w, xh, wh)`` is the lower bound of ``f_i`` over the box with
        ``x_i`` held at its face value; the upper half is the same function with the
        roles swapped, eq. (7)); ``embedding`` an :class:`AutoEmbedding` that returns
        both halves in one pass (used by :func:`~verimpc.system.embedding_rhs`, so the
        tubes share the work of the two halves); ``f`` is the given callable, or an
        :class:`AutoVectorField` for a ``casadi.Function``.  All three run on float
        lists, numpy arrays (batched) and CasADi ``SX`` (inlined, exact derivatives)
        or ``MX`` (a call of the compiled ``casadi.Function``).

    Raises
    ------
    UnsupportedOperationError (a ValueError)
        If ``f`` uses an operation without an interval rule; the message names it.

    Notes
    -----
    Inputs ``u`` (and constants) are exact (``u = uh``).  Singular boxes: an interval
    containing a pole of ``1/y``, ``x/y``, ``y**-k``, ``tan`` or the boundary of the
    domain of ``log``/``y**r`` gives an unbounded bound (``-inf`` lower, ``+inf``
    upper); an interval leaving the domain of ``sqrt``, ``log``, real powers,
    ``asin``, ``acos``, ``atanh``, ``acosh``, ``log1p`` gives ``nan``.  Neither ever
    yields a finite value, and :func:`~verimpc.reach.embedding_tube` then reports the
    tube as ``"non-finite"``.
    """
    start = time.perf_counter()
    n = _check_dim(n, "n", 1)
    m = _check_dim(m, "m", 0)
    p = _check_dim(p, "p", 0)
    if method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    graph = trace(f, n, m, p)
    jacobian = None
    if method != "natural":
        jacobian = {}
        for i, o in enumerate(graph.outputs):
            op = graph.discontinuous[o]
            if op is not None:
                if method == "jacobian":
                    raise UnsupportedOperationError(
                        f"method='jacobian' needs a Lipschitz f, but component {i} uses the discontinuous operation"
                        f" '{op}'; use method='natural' or 'best'"
                    )
                logger.info("component %d uses '%s': method='best' falls back to the natural rule there", i, op)
                continue
            jacobian[i] = {bit: graph.derivative(o, bit) for bit in graph.leaf_bits(graph.deps[o]) if bit != i}
    delta = AutoDecomposition(graph, method, jacobian)
    embedding = AutoEmbedding(graph, method, jacobian)
    field = f if not isinstance(f, ca.Function) else AutoVectorField(graph)
    if name is None:
        name = f"{getattr(f, '__name__', None) or getattr(f, 'name', lambda: 'system')()} (automatic)"
    system = MixedMonotoneSystem(
        n,
        m,
        p,
        field,
        delta,
        name=name,
        state_names=state_names,
        input_names=input_names,
        disturbance_names=disturbance_names,
        embedding=embedding,
    )
    logger.debug(
        "mixed_monotone(%s, method=%s): %d graph nodes, %d generated lines, %.3f s",
        name,
        method,
        len(graph.nodes),
        delta.source.count("\n"),
        time.perf_counter() - start,
    )
    return system
