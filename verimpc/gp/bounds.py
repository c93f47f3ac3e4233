"""Eq. (25) over a state box for a whole :class:`DisturbanceModel`, and the one façade.

* :func:`disturbance_bounds` -- the reference: :func:`~verimpc.gp.interval_bounds` per
  component on its GP inputs, ``gamma_lo`` from ``mu - beta_lo sigma`` and ``gamma_hi``
  from ``mu + beta_hi sigma``; numpy or CasADi corners and multipliers (data baked in).
* :class:`IntervalBounds` -- the same at fixed multipliers, as a
  :class:`~verimpc.wbounds.WBounds` ``(lower, upper) -> (w_lo, w_hi)`` (eq. 11).
* :func:`sound_bounds` -- the sound bounds a closed loop certifies with: over a known
  ``domain`` the tabulated engine :class:`~verimpc.gp.TabulatedBounds` (``O(1)`` per box,
  numpy), else :class:`IntervalBounds` with ``method="sound"``.  The engine is chosen
  by the caller's explicit ``domain=``, never switched behind its back, and nothing is
  cached here: a caller that certifies many plans on one model keeps the
  :class:`~verimpc.gp.TabulatedBounds` (its tables follow the data versions).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np

from .._validation import beta_component, pick_entries
from ..backend import is_symbolic
from ..boxes import Box
from .disturbance import DisturbanceModel
from .intervals import interval_bounds
from .tabulated import TabulatedBounds

__all__ = ["disturbance_bounds", "IntervalBounds", "sound_bounds"]


def disturbance_bounds(
    model: DisturbanceModel,
    lower: Any,
    upper: Any,
    beta_lo: Any = 3.0,
    beta_hi: Any = None,
    method: str = "sound",
    **options: Any,
) -> tuple[Any, Any]:
    """Eq. (25): ``(w_lo, w_hi)`` of every component over the state box ``[lower, upper]``.

    Parameters
    ----------
    model : DisturbanceModel
    lower, upper : array_like (n,) or CasADi (n, 1)
        Full-state corners (ordered per coordinate by min / max).
    beta_lo, beta_hi : scalar or length-p vector (numpy or CasADi)
        Multipliers of the lower and the upper bound (``beta_hi`` defaults to ``beta_lo``).
    method : {"sound", "sampled", "paper"}
        See :func:`verimpc.gp.interval_bounds`.
    **options
        Passed to :func:`interval_bounds` (``n_points``, ``smooth``, ``t``, ``tau``, ...).
        For ``method="paper"`` a ``domain`` Box over the FULL state is projected onto
        each component's input coordinates.

    Returns
    -------
    w_lo, w_hi : ndarray (p,) or CasADi (p, 1)
    """
    if not isinstance(model, DisturbanceModel):
        raise TypeError(f"model must be a DisturbanceModel, got {type(model).__name__}")
    if beta_hi is None:
        beta_hi = beta_lo
    symbolic = is_symbolic(lower, upper, beta_lo, beta_hi)
    los, his = [], []
    for i, (gp, idx) in enumerate(zip(model.gps, model.inputs, strict=True)):
        if symbolic:
            lo_c = pick_entries(lower, idx, "lower")
            hi_c = pick_entries(upper, idx, "upper")
        else:
            lo_c = model.check_state(lower, "lower")[list(idx)]
            hi_c = model.check_state(upper, "upper")[list(idx)]
        b_lo = beta_component(beta_lo, i, model.p, "beta_lo")
        b_hi = beta_component(beta_hi, i, model.p, "beta_hi")
        opts = options
        dom = options.get("domain")
        if isinstance(dom, Box) and dom.n >= model.min_state_dim and dom.n != len(idx):
            opts = dict(options, domain=Box(dom.lower[list(idx)], dom.upper[list(idx)]))
        wl, wh = interval_bounds(gp, lo_c, hi_c, (b_lo, b_hi), method=method, **opts)
        los.append(wl)
        his.append(wh)
    if symbolic:
        return ca.vertcat(*los), ca.vertcat(*his)
    return np.array(los, dtype=float), np.array(his, dtype=float)


class IntervalBounds:
    """:func:`disturbance_bounds` at fixed multipliers: a :class:`~verimpc.wbounds.WBounds`.

    Works on numpy and on CasADi corners; reads the model's data at call time (numpy)
    or at graph construction time (CasADi, data baked in).

    Parameters
    ----------
    model : DisturbanceModel
    beta_lo, beta_hi : scalar or length-p vector
        ``beta_hi`` defaults to ``beta_lo``.
    method : {"sound", "sampled", "paper"}
    **options
        Passed to :func:`disturbance_bounds`.
    """

    def __init__(
        self, model: DisturbanceModel, *, beta_lo: Any = 3.0, beta_hi: Any = None, method: str = "sound", **options: Any
    ) -> None:
        if not isinstance(model, DisturbanceModel):
            raise TypeError(f"model must be a DisturbanceModel, got {type(model).__name__}")
        self.model = model
        self.beta_lo = beta_lo
        self.beta_hi = beta_lo if beta_hi is None else beta_hi
        self.method = method
        self.options = options

    def __call__(self, lower: Any, upper: Any) -> tuple[Any, Any]:
        return disturbance_bounds(self.model, lower, upper, self.beta_lo, self.beta_hi, self.method, **self.options)

    def __repr__(self) -> str:
        return f"IntervalBounds({self.model!r}, method={self.method!r})"


def sound_bounds(
    model: DisturbanceModel,
    *,
    domain: Any = None,
    beta: Any = 3.0,
    beta_lo: Any = None,
    beta_hi: Any = None,
    **table_options: Any,
):
    """The sound eq. (25) bounds of ``model`` as a :class:`~verimpc.wbounds.WBounds`.

    Parameters
    ----------
    model : DisturbanceModel
    domain : Box or sequence of Box, optional
        Where the posterior is tabulated (a Box over the full state, or one Box per
        component in its GP input coordinates).  Given: the bounds come from a new
        :class:`~verimpc.gp.TabulatedBounds` (numpy corners, ``O(1)`` per box, boxes
        outside the domain handled by its ``outside=`` rule).  Omitted: from
        :class:`IntervalBounds` (``method="sound"``, numpy and CasADi corners).
    beta : scalar or length-p vector
        Multiplier of both ends; ``beta_lo`` / ``beta_hi`` override one end each.
    **table_options
        ``spacing``, ``max_nodes``, ``outside``, ``range_query`` of
        :class:`~verimpc.gp.TabulatedBounds` (only with a domain).

    Returns
    -------
    WBounds
        ``(lower, upper) -> (w_lo (p,), w_hi (p,))``; the model's current data are read
        at every call.
    """
    b_lo = beta if beta_lo is None else beta_lo
    b_hi = beta if beta_hi is None else beta_hi
    if domain is None:
        if table_options:
            raise TypeError(f"sound_bounds without a domain takes no table options, got {sorted(table_options)}")
        return IntervalBounds(model, beta_lo=b_lo, beta_hi=b_hi, method="sound")
    return TabulatedBounds(model, domain, **table_options).w_bounds(beta_lo=b_lo, beta_hi=b_hi)
