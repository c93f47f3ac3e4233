"""A tiny backend switch so that every formula is written once.

The same model, decomposition function, embedding right-hand side and Runge-Kutta
step is evaluated on numpy arrays (numbers, possibly batched) and on CasADi
``SX``/``MX`` expressions (for Ipopt problems with exact derivatives).  Code obtains
the backend of its arguments with :func:`backend_of` and then only uses the
operations of the returned namespace (``B.sin``, ``B.where``, ``B.split``, ...).

Conventions
-----------
* numpy vectors are 1-D arrays of shape ``(n,)`` or batched arrays ``(..., n)``;
  ``split`` cuts along the last axis and ``stack`` joins along a new last axis
  (broadcasting the pieces).
* scalar vectors are Python lists of floats (used for fast single evaluations);
* CasADi vectors are column vectors ``(n, 1)``; ``split`` returns the ``n``
  scalar entries and ``stack`` is ``vertcat``.
* ``emin``/``emax`` are element-wise on vectors (``minimum``/``maximum`` on scalars);
  ``axpy(a, x, y) = y + a*x`` and ``rk4_sum`` combine vectors of any backend.
* ``where(cond, a, b)`` is ``numpy.where`` or ``casadi.if_else`` (both branches are
  evaluated; the derivative flows through the selected branch).
* ``swap(cond, a, b)`` is the conditional swap ``(where(cond, a, b), where(cond, b, a))``;
  on CasADi ``SX`` the two selections share one negation of ``cond``.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable, Sequence
from contextlib import contextmanager
from contextvars import ContextVar
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
from scipy import special as _special

__all__ = [
    "Backend",
    "backend_of",
    "is_symbolic",
    "smooth_minmax",
    "softmax",
    "softmin",
    "lower_softmax",
    "soft_min2",
    "soft_max2",
    "NUMPY",
    "CASADI",
    "SCALAR",
]

_SYMBOLIC = (ca.SX, ca.MX)


def is_symbolic(*values: Any) -> bool:
    """Return True if any argument is a CasADi ``SX``/``MX`` expression (or a
    list/tuple containing one)."""
    for value in values:
        if isinstance(value, _SYMBOLIC):
            return True
        if isinstance(value, (list, tuple)) and is_symbolic(*value):
            return True
    return False


# ----------------------------------------------------------------------------- numpy
def _np_split(x: Any, n: int) -> list:
    arr = np.asarray(x, dtype=float)
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise ValueError(f"expected a vector with last dimension {n}, got shape {arr.shape}")
    return [arr[..., i] for i in range(n)]


def _np_stack(parts: Sequence[Any]) -> np.ndarray:
    return np.stack(np.broadcast_arrays(*[np.asarray(p, dtype=float) for p in parts]), axis=-1)


def _np_row(matrix: Any, k: int) -> np.ndarray:
    return np.asarray(matrix, dtype=float)[..., k, :]


def _np_vector(x: Any) -> np.ndarray:
    return np.asarray(x, dtype=float)


def _axpy(a: Any, x: Any, y: Any) -> Any:
    return y + a * x


def _rk4_sum(y: Any, dt: float, k1: Any, k2: Any, k3: Any, k4: Any) -> Any:
    return y + (dt / 6.0) * (k1 + 2.0 * (k2 + k3) + k4)


def _np_swap(cond: Any, a: Any, b: Any) -> tuple[Any, Any]:
    return np.where(cond, a, b), np.where(cond, b, a)


# ---------------------------------------------------------------------------- scalar
# Plain Python floats (and lists of them as vectors): the same formulas run about ten
# times faster than on one-element numpy arrays, which matters for single tubes.
def _sc_where(cond: Any, a: Any, b: Any) -> Any:
    return a if cond else b


def _sc_split(x: Any, n: int) -> list:
    if len(x) != n:
        raise ValueError(f"expected a vector of length {n}, got length {len(x)}")
    return list(x)


def _sc_sign(x: float) -> float:
    return (x > 0) - (x < 0)


def _sc_axpy(a: float, x: list, y: list) -> list:
    return [yi + a * xi for xi, yi in zip(x, y, strict=True)]


def _sc_rk4_sum(y: list, dt: float, k1: list, k2: list, k3: list, k4: list) -> list:
    c = dt / 6.0
    return [yi + c * (a + 2.0 * (b + cc) + d) for yi, a, b, cc, d in zip(y, k1, k2, k3, k4, strict=True)]


def _sc_swap(cond: Any, a: Any, b: Any) -> tuple[Any, Any]:
    return (a, b) if cond else (b, a)


_SCALAR_TYPES = frozenset({float, int, bool, np.float64, np.int64})
_CASADI_TYPES = frozenset({ca.SX, ca.MX, ca.DM})


# ---------------------------------------------------------------------------- casadi
def _ca_split(x: Any, n: int) -> list:
    if x.shape == (1, n) and n != 1:
        x = x.T
    if x.shape != (n, 1):
        raise ValueError(f"expected a CasADi column vector of length {n}, got shape {x.shape}")
    return [x[i] for i in range(n)]


def _ca_stack(parts: Sequence[Any]) -> Any:
    return ca.vertcat(*parts)


def _ca_row(matrix: Any, k: int) -> Any:
    return matrix[k, :].T


def _ca_vector(x: Any) -> Any:
    if isinstance(x, _SYMBOLIC):
        return x if x.shape[1] == 1 else x.T
    return ca.DM(np.asarray(x, dtype=float).reshape(-1, 1))


def _ca_where(cond: Any, a: Any, b: Any) -> Any:
    return ca.if_else(cond, a, b)


def _ca_sign(x: Any) -> Any:
    return ca.sign(x)


def _ca_swap(cond: Any, a: Any, b: Any) -> tuple[Any, Any]:
    types = (type(cond), type(a), type(b))
    if ca.SX in types and ca.MX not in types:
        c, a, b = ca.SX(cond), ca.SX(a), ca.SX(b)
        if c.is_scalar() and a.is_scalar() and b.is_scalar():
            # (c ? a : 0) + (!c ? b : 0), sharing the negation between the two outputs
            nc = ca.logic_not(c)
            ifz = ca.OP_IF_ELSE_ZERO
            return (
                ca.SX.binary(ifz, c, a) + ca.SX.binary(ifz, nc, b),
                ca.SX.binary(ifz, c, b) + ca.SX.binary(ifz, nc, a),
            )
    return ca.if_else(cond, a, b), ca.if_else(cond, b, a)


#: Every operation of a backend, declared once: ``op: (numpy, scalar, casadi)``.  The
#: one-definition formulas (decomposition functions, vector fields, the tube integrator) call
#: ``B.<op>`` on the backend of their arguments (:func:`backend_of`).
_OPS: dict[str, tuple[Callable[..., Any], Callable[..., Any], Callable[..., Any]]] = {
    "swap": (_np_swap, _sc_swap, _ca_swap),
    "axpy": (_axpy, _sc_axpy, _axpy),
    "rk4_sum": (_rk4_sum, _sc_rk4_sum, _rk4_sum),
    "emin": (np.minimum, lambda a, b: [min(x, y) for x, y in zip(a, b, strict=True)], ca.fmin),
    "emax": (np.maximum, lambda a, b: [max(x, y) for x, y in zip(a, b, strict=True)], ca.fmax),
    "sin": (np.sin, math.sin, ca.sin),
    "cos": (np.cos, math.cos, ca.cos),
    "tan": (np.tan, math.tan, ca.tan),
    "arctan": (np.arctan, math.atan, ca.atan),
    "tanh": (np.tanh, math.tanh, ca.tanh),
    "exp": (np.exp, math.exp, ca.exp),
    "log": (np.log, math.log, ca.log),
    "sqrt": (np.sqrt, math.sqrt, ca.sqrt),
    "abs": (np.abs, abs, ca.fabs),
    "sign": (np.sign, _sc_sign, _ca_sign),
    # scalar floor/ceil: NaN and inf pass through, as in numpy
    "floor": (np.floor, lambda x: float(math.floor(x)) if math.isfinite(x) else x, ca.floor),
    "ceil": (np.ceil, lambda x: float(math.ceil(x)) if math.isfinite(x) else x, ca.ceil),
    "erf": (_special.erf, math.erf, ca.erf),
    "minimum": (np.minimum, min, ca.fmin),
    "maximum": (np.maximum, max, ca.fmax),
    "where": (np.where, _sc_where, _ca_where),
    "logical_and": (np.logical_and, lambda a, b: bool(a) and bool(b), ca.logic_and),
    "logical_or": (np.logical_or, lambda a, b: bool(a) or bool(b), ca.logic_or),
    "logical_not": (np.logical_not, lambda a: not a, ca.logic_not),
    "split": (_np_split, _sc_split, _ca_split),
    "stack": (_np_stack, list, _ca_stack),
    "row": (_np_row, lambda matrix, k: list(matrix[k]), _ca_row),
    "vector": (_np_vector, lambda x: [float(v) for v in x], _ca_vector),
}


@dataclass(frozen=True)
class Backend:
    """The operations of one array type (numpy arrays, Python floats, CasADi expressions);
    built from :data:`_OPS`, so a backend lacking an operation fails at import."""

    name: str
    pi: float
    swap: Callable[..., Any]
    axpy: Callable[..., Any]
    rk4_sum: Callable[..., Any]
    emin: Callable[..., Any]
    emax: Callable[..., Any]
    sin: Callable[..., Any]
    cos: Callable[..., Any]
    tan: Callable[..., Any]
    arctan: Callable[..., Any]
    tanh: Callable[..., Any]
    exp: Callable[..., Any]
    log: Callable[..., Any]
    sqrt: Callable[..., Any]
    abs: Callable[..., Any]
    sign: Callable[..., Any]
    floor: Callable[..., Any]
    ceil: Callable[..., Any]
    erf: Callable[..., Any]
    minimum: Callable[..., Any]
    maximum: Callable[..., Any]
    where: Callable[..., Any]
    logical_and: Callable[..., Any]
    logical_or: Callable[..., Any]
    logical_not: Callable[..., Any]
    split: Callable[..., Any]
    stack: Callable[..., Any]
    row: Callable[..., Any]
    vector: Callable[..., Any]


def _backend(name: str, column: int) -> Backend:
    return Backend(name=name, pi=math.pi, **{op: impls[column] for op, impls in _OPS.items()})


NUMPY = _backend("numpy", 0)
SCALAR = _backend("scalar", 1)
CASADI = _backend("casadi", 2)


#: The CasADi namespace in force (None: :data:`CASADI`); set by :func:`smooth_minmax` for
#: the current thread / asyncio task only (a context variable: NLPs built concurrently in
#: other threads are unaffected).
_ACTIVE_CASADI: ContextVar[Backend | None] = ContextVar("verimpc_active_casadi", default=None)


# ------------------------------------------------------------------ log-sum-exp smoothing
# The one implementation of the smooth (log-sum-exp) extrema: the planning model's
# decomposition functions (smooth_minmax), the MPC's constraints (softmax/softmin) and the
# smoothed GP cell bounds (verimpc.gp.cells.Ops) all use these.


def soft_min2(a: Any, b: Any, tau: float) -> Any:
    """``-tau log(exp(-a/tau) + exp(-b/tau)) <= min(a, b)`` (within ``tau log 2``), element-wise
    on CasADi expressions, in the stable two-term form ``min - tau log1p(exp(-|a - b|/tau))``."""
    return ca.fmin(a, b) - tau * ca.log1p(ca.exp(-ca.fabs(a - b) / tau))


def soft_max2(a: Any, b: Any, tau: float) -> Any:
    """``tau log(exp(a/tau) + exp(b/tau)) >= max(a, b)`` (within ``tau log 2``), CasADi."""
    return ca.fmax(a, b) + tau * ca.log1p(ca.exp(-ca.fabs(a - b) / tau))


def softmax(values: Any, tau: float) -> Any:
    """Upper smooth maximum ``tau log(sum_k exp(v_k / tau)) >= max(v)`` (exact max if ``tau <= 0``).

    ``max(v) <= softmax(v) <= max(v) + tau log(len(v))``; computed as
    ``m + tau log(sum exp((v - m) / tau))`` with the exact maximum ``m`` (the shift cancels
    in the derivative, so the expression is smooth).

    Parameters
    ----------
    values : sequence of scalars / arrays / CasADi expressions, or one vector
        A list or tuple is reduced element-wise over its items; a single numpy vector or
        CasADi column is reduced over its entries.
    tau : float
    """
    if isinstance(values, (np.ndarray, ca.SX, ca.MX, ca.DM)):  # one vector: reduce its entries
        if isinstance(values, np.ndarray):
            top = np.max(values)
            return top if tau <= 0 else top + tau * np.log(np.sum(np.exp((values - top) / tau)))
        top_ca: Any = ca.mmax(values)
        return top_ca if tau <= 0 else top_ca + tau * ca.log(ca.sum1(ca.exp((values - top_ca) / tau)))
    vals = list(values)
    if not vals:
        raise ValueError("softmax needs at least one value")
    B = backend_of(*vals)
    B = CASADI if B.name == "casadi" else B  # the exact maximum, also inside smooth_minmax
    top = vals[0]
    for v in vals[1:]:
        top = B.maximum(top, v)
    if len(vals) == 1 or tau <= 0:
        return top
    total = 0.0
    for v in vals:
        total = total + B.exp((v - top) / tau)
    return top + tau * B.log(total)


def softmin(values: Any, tau: float) -> Any:
    """Lower smooth minimum ``-softmax(-v) <= min(v)`` (same input forms as :func:`softmax`)."""
    if isinstance(values, (np.ndarray, ca.SX, ca.MX, ca.DM)):
        return -softmax(-values, tau)
    return -softmax([-v for v in values], tau)


def lower_softmax(values: Sequence[Any], tau: float) -> Any:
    """A smooth *lower* bound of ``max(v)``: ``softmax_tau(v) - tau log(len(v))``, so that
    ``lower_softmax(v) >= c`` implies ``max(v) >= c`` (smoothing only makes it stricter)."""
    vals = list(values)
    return softmax(vals, tau) - (tau * math.log(len(vals)) if tau > 0 else 0.0)


@contextmanager
def smooth_minmax(tau: float):
    """Within this context the CasADi backend replaces ``minimum``/``maximum`` (and the
    element-wise ``emin``/``emax``) by log-sum-exp versions with temperature ``tau``:
    ``softmin(a, b) <= min(a, b)`` and ``softmax(a, b) >= max(a, b)``, both within
    ``tau*log 2``, and infinitely differentiable.

    In the joint embeddings of the models (both ends computed together) every ``minimum``
    produces (a piece of) a lower end and every ``maximum`` an upper end on ordered
    boxes, so the smoothed embeddings give valid, slightly wider bounds (tested in
    tests/test_mpc.py, degenerate boxes included).  A single-end function such as
    :func:`~verimpc.decomposition.d_sin` decides its orientation by ``x <= xh`` and at an
    exact tie computes both ends as minima, so there the offset may go either way.
    :class:`verimpc.mpc.ReachMPC` builds its planning
    model this way (option ``smooth``) to give Ipopt smooth derivatives, while plans are
    certified with the exact functions.  numpy and float evaluation are unaffected."""
    if not tau > 0:
        raise ValueError(f"tau must be positive, got {tau!r}")
    t = float(tau)

    def smin(a: Any, b: Any) -> Any:
        return soft_min2(a, b, t)

    def smax(a: Any, b: Any) -> Any:
        return soft_max2(a, b, t)

    token = _ACTIVE_CASADI.set(dataclasses.replace(CASADI, minimum=smin, maximum=smax, emin=smin, emax=smax))
    try:
        yield
    finally:
        _ACTIVE_CASADI.reset(token)


def backend_of(*values: Any) -> Backend:
    """Return the backend namespace for ``values``: CASADI if any of them is a
    CasADi expression (``SX``, ``MX``, ``DM``); SCALAR if all are Python floats/ints
    (or ``numpy.float64``) or Python lists/tuples of them; NUMPY otherwise (arrays,
    batches).  Called by every decomposition function, so it is kept cheap."""
    scalar = True
    for v in values:
        t = type(v)
        if t in _SCALAR_TYPES:
            continue
        if t in _CASADI_TYPES:
            return _ACTIVE_CASADI.get() or CASADI
        if t is list or t is tuple:
            for e in v:
                te = type(e)
                if te in _SCALAR_TYPES:
                    continue
                if te in _CASADI_TYPES:
                    return _ACTIVE_CASADI.get() or CASADI
                scalar = False
            continue
        scalar = False
    return SCALAR if scalar else NUMPY
