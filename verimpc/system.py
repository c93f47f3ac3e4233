"""Mixed monotone systems and their embedding systems (Sec. 5.1, eqs. 2 and 7)."""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .backend import backend_of, is_symbolic

__all__ = ["MixedMonotoneSystem", "embedding_rhs"]


@dataclass(frozen=True)
class MixedMonotoneSystem:
    """A system ``x' = f(x, u, w)`` (eq. 2) with a decomposition function ``delta``.

    Parameters
    ----------
    n, m, p : int
        State, input and disturbance dimensions.
    f : callable ``f(x, u, w) -> x'``
        The vector field.  Written against :mod:`verimpc.backend`, it accepts numpy
        arrays (``x`` shape (..., n), ``u`` (..., m), ``w`` (..., p); result (..., n))
        or CasADi column vectors.
    delta : callable ``delta(x, u, w, xh, wh) -> (n,)``
        A decomposition function satisfying conditions (1)-(4) of Sec. 5.1.
    name : str
        A label.
    state_names, input_names, disturbance_names : sequence of str, optional
        Labels of the coordinates (used by plots and reports).
    """

    n: int
    m: int
    p: int
    f: Callable[..., Any]
    delta: Callable[..., Any]
    name: str = "system"
    state_names: Sequence[str] = field(default=())
    input_names: Sequence[str] = field(default=())
    disturbance_names: Sequence[str] = field(default=())
    embedding: Callable[..., Any] | None = None

    def __post_init__(self) -> None:
        for label in ("n", "m", "p"):
            value = getattr(self, label)
            if not isinstance(value, (int, np.integer)) or isinstance(value, bool) or value < 0:
                raise ValueError(f"{label} must be a non-negative integer, got {value!r}")
        if self.n < 1:
            raise ValueError(f"n must be at least 1, got {self.n}")
        if not callable(self.f):
            raise TypeError("f must be callable f(x, u, w)")
        if not callable(self.delta):
            raise TypeError("delta must be callable delta(x, u, w, xh, wh)")
        if self.embedding is not None and not callable(self.embedding):
            raise TypeError("embedding must be None or callable embedding(x, xh, u, w_lo, w_hi)")
        for label, size in (("state_names", self.n), ("input_names", self.m), ("disturbance_names", self.p)):
            names = tuple(getattr(self, label))
            if names and len(names) != size:
                raise ValueError(f"{label} must have {size} entries, got {len(names)}")
            object.__setattr__(self, label, names)

    # ------------------------------------------------------------------ checks
    def _check(self, value: Any, size: int, name: str) -> Any:
        if is_symbolic(value):
            return value
        arr = np.asarray(value, dtype=float)
        if arr.ndim == 0 or arr.shape[-1] != size:
            raise ValueError(f"{name} must have last dimension {size}, got shape {arr.shape}")
        return arr

    def dynamics(self, x: Any, u: Any, w: Any) -> Any:
        """``f(x, u, w)`` with shape checks (numpy) — eq. (2)."""
        return self.f(self._check(x, self.n, "x"), self._check(u, self.m, "u"), self._check(w, self.p, "w"))

    def decomposition(self, x: Any, u: Any, w: Any, xh: Any, wh: Any) -> Any:
        """``delta(x, u, w, xh, wh)`` with shape checks (numpy)."""
        return self.delta(
            self._check(x, self.n, "x"),
            self._check(u, self.m, "u"),
            self._check(w, self.p, "w"),
            self._check(xh, self.n, "xh"),
            self._check(wh, self.p, "wh"),
        )


def embedding_rhs(system: MixedMonotoneSystem, x: Any, xh: Any, u: Any, w_lo: Any, w_hi: Any) -> tuple[Any, Any]:
    """The two halves of the embedding system, eq. (7):

    ``x'  = delta(x,  u, w_lo, xh, w_hi)`` and ``xh' = delta(xh, u, w_hi, x, w_lo)``.

    Parameters
    ----------
    system : MixedMonotoneSystem
    x, xh : lower and upper corner, shape (..., n) (numpy) or (n, 1) (CasADi)
    u : input, shape (..., m)
    w_lo, w_hi : disturbance bounds, shape (..., p)

    Returns
    -------
    (dx, dxh) : the derivatives of the lower and the upper corner.

    Notes
    -----
    When the system provides a joint ``embedding`` it is used (both halves in one
    call, sharing subexpressions).  Otherwise, with numpy both halves are evaluated
    in a single batched call of ``delta`` (the two halves stacked on a new leading
    axis), which halves the interpreter overhead of small problems.
    """
    if not isinstance(system, MixedMonotoneSystem):
        raise TypeError(f"system must be a MixedMonotoneSystem, got {type(system).__name__}")
    if system.embedding is not None:  # it dispatches on the backend itself
        return system.embedding(x, xh, u, w_lo, w_hi)
    B = backend_of(x, xh, u, w_lo, w_hi)
    if B.name != "numpy":  # casadi expressions or plain float lists
        return (system.delta(x, u, w_lo, xh, w_hi), system.delta(xh, u, w_hi, x, w_lo))
    x = np.asarray(x, dtype=float)
    xh = np.asarray(xh, dtype=float)
    w_lo = np.asarray(w_lo, dtype=float)
    w_hi = np.asarray(w_hi, dtype=float)
    both = system.delta(
        np.stack(np.broadcast_arrays(x, xh)),
        np.asarray(u, dtype=float),
        np.stack(np.broadcast_arrays(w_lo, w_hi)),
        np.stack(np.broadcast_arrays(xh, x)),
        np.stack(np.broadcast_arrays(w_hi, w_lo)),
    )
    return both[0], both[1]
