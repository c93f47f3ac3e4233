"""Disturbance-bound providers: what an MPC built once needs to know about ``w``.

An NLP is built once per problem, while the disturbance knowledge (GP data) changes
at every step.  A *provider* therefore splits the disturbance bounds into a fixed
symbolic formula and a parameter vector that is refreshed before every solve.  Two
kinds, two :class:`typing.Protocol` s:

* :class:`ExplicitProvider` -- ``p``, ``n_params``, ``values() -> ndarray (n_params,)``
  and ``bounds(lower, upper, params, beta_lo, beta_hi) -> (w_lo, w_hi)``: bounds over
  the state box ``[lower, upper]`` as CasADi expressions (eq. 11, or eq. 25 with the
  confidence multipliers), evaluated inside every RK stage;
* :class:`ImplicitProvider` -- ``p``, ``inputs``, ``n_params``, ``values()``,
  ``sample_bounds(i, lo_s, hi_s, params, beta_lo, beta_hi)`` and ``mean_std(i, s,
  params)``: the MPC makes one disturbance box per move a decision variable that must
  contain the sampled bounds (:class:`verimpc.mpc.GPSurrogate`).

``mean_std(i, s, params) -> (mu, sigma)`` also serves costs that reward information
(eq. 49).

The GP provider is the implicit :class:`verimpc.mpc.GPSurrogate`.  This module holds the
explicit ones: a known constant box, the exact (true) disturbance field for the
certainty-equivalent "Best" baseline, and the GP mean at the box centre (the nominal
model that seeds the goal MPC).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any, Protocol, runtime_checkable

import casadi as ca
import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..gp.posterior import casadi_se_mean_var, numpy_se_mean
from ..wbounds import ConstantBounds, WBounds

__all__ = [
    "ExplicitProvider",
    "ImplicitProvider",
    "ConstantDisturbance",
    "ExactDisturbance",
    "AnchorFieldDisturbance",
    "MeanDisturbance",
]


@runtime_checkable
class ExplicitProvider(Protocol):
    """Disturbance bounds evaluated inside every RK stage of the NLP's tube (eq. 11)."""

    p: int
    n_params: int

    def values(self) -> np.ndarray:
        """The current parameter vector, shape (n_params,)."""
        ...

    def bounds(self, lower: Any, upper: Any, params: Any, beta_lo: Any = None, beta_hi: Any = None) -> tuple[Any, Any]:
        """``(w_lo, w_hi)`` over the state box ``[lower, upper]`` (CasADi columns)."""
        ...


@runtime_checkable
class ImplicitProvider(Protocol):
    """A GP model the NLP samples: per-move disturbance boxes are decision variables
    that must contain :meth:`sample_bounds` (see :class:`verimpc.mpc.ReachMPC`)."""

    p: int
    inputs: list
    n_params: int

    def values(self) -> np.ndarray:
        """The current parameter vector, shape (n_params,)."""
        ...

    def sample_bounds(
        self, i: int, lo_s: Sequence[Any], hi_s: Sequence[Any], params: Any, beta_lo: Any, beta_hi: Any
    ) -> tuple[list, list]:
        """Lower / upper values of component ``i`` at samples of the box ``[lo_s, hi_s]``."""
        ...

    def mean_std(self, i: int, s: Any, params: Any) -> tuple[Any, Any]:
        """Mean and std of component ``i`` at the GP input ``s``."""
        ...


def _at_centre(inputs: Sequence[tuple], lower: Any, upper: Any, value: Callable[[int, Any], Any]) -> tuple[Any, Any]:
    """``(w, w)`` with ``w_i = value(i, s_i)`` at the GP inputs ``s_i`` of the box centre
    (numpy vector or CasADi column) — the point models' "bounds"."""
    B = backend_of(lower, upper)
    c = 0.5 * (lower + upper)
    vals = []
    for i, idx in enumerate(inputs):
        s = (
            c[idx[0]]
            if len(idx) == 1
            else (B.stack([c[k] for k in idx]) if B.name == "casadi" else np.asarray([c[k] for k in idx]))
        )
        vals.append(value(i, s))
    w = B.stack(vals) if B.name != "numpy" else np.array([float(np.asarray(v)) for v in vals])
    return w, w


class ConstantDisturbance:
    """A known constant disturbance box ``w in [w_lo, w_hi]`` (eq. 7 with constant
    ``(w, wh)``); ``beta_lo``/``beta_hi`` are ignored."""

    n_params = 0

    def __init__(self, box: Box) -> None:
        if not isinstance(box, Box):
            raise TypeError("box must be a Box")
        self.box = box
        self.p = box.n

    def values(self) -> np.ndarray:
        return np.zeros(0)

    def bounds(self, lower: Any, upper: Any, params: Any, beta_lo: Any = None, beta_hi: Any = None):
        B = backend_of(lower, upper)
        return B.vector(self.box.lower), B.vector(self.box.upper)

    def w_bounds(self) -> ConstantBounds:
        """The box as a :class:`~verimpc.wbounds.WBounds` for :func:`verimpc.reach.embedding_tube`."""
        return ConstantBounds(self.box.lower.copy(), self.box.upper.copy())


class ExactDisturbance:
    """The true disturbance ``w = g(x)`` (known model, for the "Best" baseline).

    Parameters
    ----------
    fields : sequence of callables
        ``fields[i](s)`` is ``g_i`` at the GP-input coordinates ``s`` of the state; each
        must accept numpy arrays and CasADi expressions (e.g. :class:`AnchorField`).
    inputs : sequence of index tuples
        State coordinates each field depends on.

    Notes
    -----
    ``bounds`` evaluates every field at the centre of the box, for both ends.  This is
    exact for point tubes (zero-width boxes, the certainty-equivalent MPC with a
    known model), which is the only use; it is not a bound over a wide box.
    """

    n_params = 0

    def __init__(self, fields: Sequence[Callable[[Any], Any]], inputs: Sequence[Sequence[int]]) -> None:
        if len(fields) != len(inputs):
            raise ValueError("fields and inputs must have the same length")
        self.fields = list(fields)
        self.inputs = [tuple(int(i) for i in idx) for idx in inputs]
        self.p = len(self.fields)

    def values(self) -> np.ndarray:
        return np.zeros(0)

    def __call__(self, x: Any) -> Any:
        """``g(x)`` for a state vector (numpy (n,) or CasADi column)."""
        xv = x if backend_of(x).name == "casadi" else np.asarray(x, dtype=float)
        return self.bounds(xv, xv, None)[0]

    def bounds(self, lower: Any, upper: Any, params: Any, beta_lo: Any = None, beta_hi: Any = None):
        return _at_centre(self.inputs, lower, upper, lambda i, s: self.fields[i](s))


class AnchorFieldDisturbance:
    """The true disturbance ``w_i = g_i(x)`` given as GP-mean fields through fixed anchor
    points (:class:`verimpc.models.AnchorField`), with the anchor *weights* as NLP
    parameters: one NLP serves every Monte Carlo seed whose fields share the anchor
    positions and hyperparameters (the "Best" baseline of Sec. 8.2).

    ``bounds`` evaluates each field at the centre of the box for both ends: exact for
    the point tubes (zero-width boxes) of a certainty-equivalent MPC, not a bound over
    a wide box.
    """

    n_params: int

    def __init__(self, fields: Sequence[Any], inputs: Sequence[Sequence[int]]) -> None:
        if len(fields) != len(inputs):
            raise ValueError("fields and inputs must have the same length")
        self.inputs = [tuple(int(i) for i in idx) for idx in inputs]
        self.p = len(self.inputs)
        self._templates = [
            (np.asarray(f.gp.X, dtype=float), f.gp.lengthscale.copy(), float(f.gp.signal_variance)) for f in fields
        ]
        self._sizes = [t[0].shape[0] for t in self._templates]
        self.n_params = int(sum(self._sizes))
        self.fields = list(fields)

    def set_fields(self, fields: Sequence[Any]) -> None:
        """Use the weights of ``fields`` (same anchors and hyperparameters required)."""
        if len(fields) != self.p:
            raise ValueError(f"need {self.p} fields")
        for f, (X, ls, sf) in zip(fields, self._templates, strict=True):
            if (
                f.gp.X.shape != X.shape
                or not np.allclose(f.gp.X, X)
                or not np.allclose(f.gp.lengthscale, ls)
                or not np.isclose(f.gp.signal_variance, sf)
            ):
                raise ValueError("fields must share the template's anchor points and hyperparameters")
        self.fields = list(fields)

    def values(self) -> np.ndarray:
        return np.concatenate([f.gp.alpha for f in self.fields])

    def _value(self, i: int, s: Any, params: Any) -> Any:
        X, ls, sf = self._templates[i]
        off = int(sum(self._sizes[:i]))
        d = len(self.inputs[i])
        ls_d = np.full(d, float(ls[0])) if ls.size == 1 else ls
        weights = params[off : off + X.shape[0]]
        pts = [s] if d == 1 else [s[c] for c in range(d)]
        if backend_of(s, weights).name == "casadi":
            S = ca.vertcat(*pts)
            w = ca.vec(weights) if isinstance(weights, (ca.SX, ca.MX, ca.DM)) else weights
            return casadi_se_mean_var(S, X, ls_d, sf, w)[0]
        point = np.array([float(np.asarray(v)) for v in pts])
        return float(numpy_se_mean(point, X, ls_d, sf, np.asarray(weights, dtype=float)))

    def bounds(self, lower: Any, upper: Any, params: Any, beta_lo: Any = None, beta_hi: Any = None):
        return _at_centre(self.inputs, lower, upper, lambda i, s: self._value(i, s, params))

    def w_bounds(self) -> WBounds:
        """The known field as a :class:`~verimpc.wbounds.WBounds`: numpy
        ``(lower, upper) -> (w, w)`` at the box centre with the current fields."""
        params = self.values()

        def fn(lower: Any, upper: Any):
            return self.bounds(np.asarray(lower, dtype=float), np.asarray(upper, dtype=float), params)

        return fn


class MeanDisturbance:
    """The posterior *mean* of an implicit GP provider (e.g. :class:`GPSurrogate`) at the
    centre of the box, for both ends: the nominal (certainty-equivalent) model used to
    plan a point trajectory that seeds the tube NLP.  Not a bound."""

    n_params: int

    def __init__(self, provider: Any) -> None:
        self.provider = provider
        self.p = provider.p
        self.inputs = list(provider.inputs)
        self.n_params = int(provider.n_params)

    def values(self) -> np.ndarray:
        return self.provider.values()

    def bounds(self, lower: Any, upper: Any, params: Any, beta_lo: Any = None, beta_hi: Any = None):
        return _at_centre(self.inputs, lower, upper, lambda i, s: self.provider.mean_std(i, s, params)[0])

    def mean_std(self, i: int, s: Any, params: Any):
        return self.provider.mean_std(i, s, params)
