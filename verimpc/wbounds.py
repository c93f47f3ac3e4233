"""Disturbance bounds over a state box: the one interface of eqs. (7) and (11).

A *w-bounds* object maps the corners of a state box to a disturbance box valid over it::

    w_bounds(lower, upper) -> (w_lo, w_hi)

(:class:`WBounds`).  :func:`verimpc.reach.embedding_tube` and
:func:`verimpc.mpc.verify_plan` take one (or a constant :class:`~verimpc.boxes.Box`).
It is implemented by

* :class:`ConstantBounds` -- a known box that does not depend on the state (eq. 7);
* the sound GP bounds of :func:`verimpc.gp.sound_bounds` (eq. 25: the tabulated engine
  :class:`verimpc.gp.TabulatedBounds` over a domain, or the reference
  :func:`verimpc.gp.interval_bounds` per component);
* the known field at the box centre of the "Best" baseline
  (:meth:`verimpc.mpc.AnchorFieldDisturbance.w_bounds`).

Inside a ``casadi.Function`` built once (:func:`verimpc.reach.embedding_tube_function`)
the bounds may also read the function's parameter vector; such bounds are wrapped in
:class:`ParamBounds` (``fn(lower, upper, params)``), so the tube builder knows the
signature from the type instead of counting arguments.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol, runtime_checkable

__all__ = ["WBounds", "ConstantBounds", "ParamBounds"]


@runtime_checkable
class WBounds(Protocol):
    """``(lower, upper) -> (w_lo, w_hi)``: a disturbance box valid over the state box
    ``[min(lower, upper), max(lower, upper)]`` (numpy vectors ``(n,)`` in, ``(p,)`` out;
    implementations that support it also take CasADi columns)."""

    def __call__(self, lower: Any, upper: Any) -> tuple[Any, Any]: ...


class ConstantBounds:
    """Disturbance bounds that do not depend on the box (eq. 7 with constant ``(w, wh)``).

    :func:`verimpc.reach.rk4_embedding_step` recognises the type and then skips forming
    the stage boxes.

    Parameters
    ----------
    w_lo, w_hi : vector, shape (p,)
        The bounds, in the representation of the backend that will use them (float
        lists, numpy arrays or CasADi columns).
    """

    __slots__ = ("w_lo", "w_hi")

    def __init__(self, w_lo: Any, w_hi: Any) -> None:
        self.w_lo = w_lo
        self.w_hi = w_hi

    def __call__(self, lower: Any, upper: Any) -> tuple[Any, Any]:
        return self.w_lo, self.w_hi

    def __repr__(self) -> str:
        return f"ConstantBounds({self.w_lo!r}, {self.w_hi!r})"


@dataclass(frozen=True)
class ParamBounds:
    """Bounds that read the parameter vector of a tube function built once.

    ``fn(lower, upper, params) -> (w_lo, w_hi)`` with CasADi corners and the parameter
    vector ``params`` of :func:`verimpc.reach.embedding_tube_function` (e.g. GP data or a
    confidence multiplier).
    """

    fn: Callable[[Any, Any, Any], tuple[Any, Any]]

    def __post_init__(self) -> None:
        if not callable(self.fn):
            raise TypeError(f"fn must be callable (lower, upper, params) -> (w_lo, w_hi), got {self.fn!r}")

    def __call__(self, lower: Any, upper: Any, params: Any) -> tuple[Any, Any]:
        return self.fn(lower, upper, params)
