"""A safety controller for the icy-road vehicle that comes to rest and then holds a line,
and the coordinates in which its invariance is certified for all time.

Why braking alone has no finite invariant union of boxes
--------------------------------------------------------
Under the braking ``a = -k v`` the speed decays like ``e^{-k c t}`` (``c = 1 - gamma``
the friction ratio) and never reaches 0, so the car keeps creeping: the position box of
any tube grows for ever (by less and less) and no tube returns into the box it started
from.  A finite union of boxes can only be invariant if the position is *steered back*.

The controller (:class:`IcyLineHold`)
-------------------------------------
With the steering straight (``delta = 0``) the heading is constant and the car moves on a
straight line.  Let ``s = (X - X_r) / cos psi`` be the signed distance along the heading
to the line ``X = X_r`` (``|psi| < pi/2``) and ``r = v + lam s``.  The controller is ::

    a = sat(-k_v r, +-a_max),    delta = 0,

a hard brake (``k_v`` large) towards the slow speed ``-lam s`` that drives the car back to
``X = X_r`` along its heading; it stops there (``s = r = 0`` is the equilibrium).

Line coordinates (:class:`IcyLineCoordinates`)
----------------------------------------------
In ``z = (s, n, psi, r)``, ``n = Y - (X - X_r) tan psi`` (where the line of travel meets
``X = X_r``), the closed loop is, wherever ``|k_v r| <= a_max``, EXACTLY ::

    s' = r - lam s,    n' = 0,    psi' = 0,    r' = (lam - c k_v) r - lam^2 s,

with ``c = 1 - clip(gamma, 0, 0.8)`` in ``[0.2, 1]`` (``s' = X' / cos psi = v``, ``n' = Y' -
X' tan psi = 0``, ``r' = c a + lam v``).  Linear in ``(s, r)`` with one interval
coefficient, so its box embedding is its exact interval tube; its comparison matrix
``[[-lam, 1], [lam^2, lam - c_min k_v]]`` is Hurwitz when ``c_min k_v > 2 lam``, and a box
``[s_lo, s_hi] x [r_lo, r_hi]`` (with ``s_lo < 0 < s_hi``) is invariant when its faces point
inwards: ``lam s_lo <= r_lo <= -lam^2 s_hi / (c_min k_v - lam)`` and ``lam^2 (-s_lo) /
(c_min k_v - lam) <= r_hi <= lam s_hi``.  :func:`icy_line_core` builds such a core.  The
maps ``phi``, ``phi^-1`` are enclosed rigorously
(:class:`~verimpc.models.error_coordinates.MapEnclosure`); the coordinates' domain (no
saturation) is ``|r| <= a_max / k_v``.

Which disturbance bounds: the physical range of the ice coefficient, ``gamma in [0, 0.8]``
(the friction ratio lies in ``[0.2, 1]`` by construction of the field, see
:mod:`verimpc.models.icy_vehicle`) -- a known global bound, so the certificate holds
without any probability attached (for every ice field the learner may face).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..system import MixedMonotoneSystem
from .error_coordinates import MapEnclosure
from .icy_vehicle import GAMMA_RANGE

__all__ = ["IcyLineHold", "IcyLineCoordinates", "icy_line_core", "ICY_HOLD_SAFE"]

#: The region certified for :class:`IcyLineHold` (default gains), state order (X, Y, psi, v):
#: X in [-2, 0], Y in [-4, 4], heading within 0.3 rad of the road's direction, |v| <= 5 --
#: a subset of the problem's safe set ``ICY_SAFE`` (|Y| <= 4.5, any heading).
ICY_HOLD_SAFE = Box([-2.0, -4.0, -0.3, -5.0], [0.0, 4.0, 0.3, 5.0])


@dataclass(frozen=True)
class IcyLineHold:
    """The icy vehicle's line-holding safety controller (module docstring).

    Parameters
    ----------
    x_ref : float
        The line ``X = x_ref`` the car returns to.
    lam : float
        Rate (1/s) of the return along the heading.
    k_v : float
        Brake gain (1/s): ``a = sat(-k_v (v + lam s), +-a_max)``.
    a_max, delta_max : float
        The input box (``|a| <= 600``, ``|delta| <= pi/3``).
    cos_min : float
        ``cos psi`` is floored at this value in ``s`` (only matters far outside the
        certified region, where the heading is almost across the road).

    Notes
    -----
    Call it with a state (4,) (result (2,)), a batch (..., 4) or a CasADi column.
    """

    x_ref: float = -1.0
    lam: float = 1.0
    k_v: float = 90.0
    a_max: float = 600.0
    delta_max: float = math.pi / 3
    cos_min: float = 0.05
    name: str = field(default="icy line hold")

    def __post_init__(self) -> None:
        if not math.isfinite(float(self.x_ref)):
            raise ValueError(f"x_ref must be finite, got {self.x_ref!r}")
        for label in ("lam", "k_v", "a_max", "delta_max", "cos_min"):
            v = float(getattr(self, label))
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{label} must be a finite positive number, got {getattr(self, label)!r}")

    def __call__(self, state: Any) -> Any:
        B = backend_of(state)
        X, _Y, psi, v = B.split(state if B.name != "scalar" else list(state), 4)
        s = (X - self.x_ref) / B.maximum(B.cos(psi), self.cos_min)
        a = B.minimum(B.maximum(-self.k_v * (v + self.lam * s), -self.a_max), self.a_max)
        zero = 0.0 * v
        if B.name == "casadi":
            return B.stack([a, zero])
        if B.name == "numpy" and np.ndim(a) > 0:
            return np.stack(np.broadcast_arrays(a, zero), axis=-1)
        return np.array([float(a), 0.0])

    @property
    def r_max(self) -> float:
        """``a_max / k_v``: the largest ``|r|`` without saturation."""
        return self.a_max / self.k_v

    def invariant_r_range(
        self, s_lo: float, s_hi: float, c_min: float = 1.0 - GAMMA_RANGE[1], slack: float = 0.1
    ) -> tuple | None:
        """A ``[r_lo, r_hi]`` making ``[s_lo, s_hi] x [r_lo, r_hi]`` strictly invariant for
        the linear loop (module docstring: ``r_lo = (1 - slack) lam s_lo``, ``r_hi = (1 -
        slack) lam s_hi``, so the flow crosses every face inwards), or None when there is
        none (or it saturates)."""
        lam, q = self.lam, c_min * self.k_v - self.lam
        if not (q > lam and s_lo < 0 < s_hi and 0 < slack < 1):
            return None
        r_lo, r_hi = max((1 - slack) * lam * s_lo, -self.r_max), min((1 - slack) * lam * s_hi, self.r_max)
        if r_lo >= -(lam**2) * s_hi / q or r_hi <= lam**2 * (-s_lo) / q:
            return None
        return r_lo, r_hi

    def describe(self) -> dict:
        d = {k: getattr(self, k) for k in ("x_ref", "lam", "k_v", "a_max", "delta_max", "cos_min")}
        d["name"] = self.name
        return d


def _z_field(ctrl: IcyLineHold, gamma_range: tuple = GAMMA_RANGE):
    def f(z, u, w):
        B = backend_of(z, w)
        s, _n, _psi, r = B.split(z, 4)
        (g,) = B.split(w, 1)
        c = 1.0 - B.minimum(B.maximum(g, gamma_range[0]), gamma_range[1])
        zero = 0.0 * s
        return B.stack([r - ctrl.lam * s, zero, zero, ctrl.lam * r - ctrl.k_v * (c * r) - ctrl.lam**2 * s])

    return f


class IcyLineCoordinates:
    """Certification coordinates ``z = (s, n, psi, r)`` of :class:`IcyLineHold` (module
    docstring), for :func:`verimpc.algorithms.certify_invariance`.

    ``w_bounds`` (of :meth:`closed_loop`) is a Box of the ice coefficient (e.g. its physical
    range ``[0, 0.8]``); the closed loop clips it to ``gamma_range`` as the model does.
    """

    name = "icy line coordinates"

    def __init__(self, controller: IcyLineHold, gamma_range: tuple = GAMMA_RANGE) -> None:
        if not isinstance(controller, IcyLineHold):
            raise TypeError(f"controller must be an IcyLineHold, got {type(controller).__name__}")
        from ..auto import mixed_monotone

        self.ctrl = controller
        self.gamma_range = (float(gamma_range[0]), float(gamma_range[1]))
        self.system = mixed_monotone(
            _z_field(controller, self.gamma_range),
            4,
            0,
            1,
            name="icy line hold (line coordinates)",
            state_names=("s", "n", "psi", "r"),
            disturbance_names=("gamma",),
        )
        c = controller

        def fwd(w):
            B = backend_of(w)
            X, Y, psi, v = B.split(w, 4)
            s = (X - c.x_ref) / B.cos(psi)
            return B.stack([s, Y - (X - c.x_ref) * B.tan(psi), psi, v + c.lam * s])

        def inv(w):
            B = backend_of(w)
            s, n, psi, r = B.split(w, 4)
            return B.stack([c.x_ref + s * B.cos(psi), n + s * B.sin(psi), psi, r - c.lam * s])

        self._fwd = MapEnclosure(fwd, 4, 4, name="phi")
        self._inv = MapEnclosure(inv, 4, 4, name="phi^-1")

    def closed_loop(self, w_bounds: Any) -> tuple[MixedMonotoneSystem, Any]:
        if not isinstance(w_bounds, Box) or w_bounds.n != 1:
            raise TypeError("IcyLineCoordinates needs a Box of the ice coefficient (dimension 1)")
        lo, hi = w_bounds.lower.copy(), w_bounds.upper.copy()

        def z_bounds(lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
            N = len(lower)
            return np.broadcast_to(lo, (N, 1)).copy(), np.broadcast_to(hi, (N, 1)).copy()

        z_bounds.constant = w_bounds  # type: ignore[attr-defined]
        return self.system, z_bounds

    def to_z(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._fwd(lower, upper)

    def to_x(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return self._inv(lower, upper)

    def domain(self, lower: np.ndarray, upper: np.ndarray) -> np.ndarray:
        """Boxes on which the formula is the true closed loop: no saturation
        (``|k_v r| <= a_max``) and ``|psi| < pi/2``."""
        lower, upper = np.atleast_2d(lower), np.atleast_2d(upper)
        rm = self.ctrl.r_max
        return (
            (lower[:, 3] >= -rm)
            & (upper[:, 3] <= rm)
            & (lower[:, 2] > -0.5 * math.pi + 1e-6)
            & (upper[:, 2] < 0.5 * math.pi - 1e-6)
        )

    def point_to_z(self, x: np.ndarray) -> np.ndarray:
        X, Y, psi, v = (float(a) for a in x)
        s = (X - self.ctrl.x_ref) / math.cos(psi)
        return np.array([s, Y - (X - self.ctrl.x_ref) * math.tan(psi), psi, v + self.ctrl.lam * s])

    def z_field(self, z: np.ndarray, x: np.ndarray, w: np.ndarray) -> np.ndarray:
        return np.asarray(_z_field(self.ctrl, self.gamma_range)(np.asarray(z, dtype=float), None, w), dtype=float)

    def describe(self) -> dict:
        return {
            "name": self.name,
            "z": "(s, n, psi, r) = ((X - x_ref) / cos psi, Y - (X - x_ref) tan psi, psi, v + lam s)",
            "controller": self.ctrl.describe(),
        }


def icy_line_core(
    controller: IcyLineHold, coords: IcyLineCoordinates, region: Box, s_range: tuple[float, float] = (-1.6, 1.4)
) -> Box:
    """An invariant box of the line coordinates containing the image of ``region``: the
    ``(n, psi)`` hull of ``phi(region)``, ``s`` in ``s_range`` and the widest invariant ``r``
    range for it (:meth:`IcyLineHold.invariant_r_range`).

    The default ``s_range`` keeps the car at ``X <= x_ref + 1.4 = 0.4`` (0.1 m short of
    the obstacles at ``X >= 0.5``) and at most 1.6 m behind the line.

    Raises
    ------
    ValueError
        If ``s_range`` has no invariant ``r`` range or does not contain the region's ``s``.
    """
    zl, zh = coords.to_z(region.lower[None], region.upper[None])
    s_lo, s_hi = (float(v) for v in s_range)
    if not (s_lo <= zl[0, 0] and zh[0, 0] <= s_hi):
        raise ValueError(f"s_range {s_range} does not contain the region's s range [{zl[0, 0]:.4g}, {zh[0, 0]:.4g}]")
    rr = controller.invariant_r_range(s_lo, s_hi)
    if rr is None:
        raise ValueError(f"no invariant r range for s in {s_range} with these gains")
    return Box([s_lo, zl[0, 1], zl[0, 2], rr[0]], [s_hi, zh[0, 1], zh[0, 2], rr[1]])
