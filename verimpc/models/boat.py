"""The motorboat on a river (Sec. 8.1, eqs. 45-46).

State ``x = (v, psi, x, y)`` (the authors' order), input ``u = (u1 thrust, u2 rudder)``,
disturbance ``w = (w_x, w_y) = (g_x(x), g_y(y))``.
"""

from __future__ import annotations

import math
from typing import Any

from ..backend import backend_of
from ..decomposition import d_cos, d_mul, d_scale, d_sin
from ..system import MixedMonotoneSystem

__all__ = ["boat", "MEAN_FLOW"]

#: Known average river flow f_y in the negative y direction (the code's ``mean_flow``).
MEAN_FLOW = 6.0

_TWO_PI = 2.0 * math.pi


# ----------------------------------------------------------------------------------
# Shared pieces of the joint embeddings (both halves of eq. 7 in one pass).  They are
# decomposition-level helpers (candidates for verimpc.decomposition); the multirotor
# imports them from here.  tests/test_models.py checks that the joint embeddings equal
# the per-half deltas built from verimpc.decomposition on the whole space.
def _sin_cos_ranges(B: Any, lo: Any, hi: Any) -> tuple[Any, Any, Any, Any]:
    """Exact ``(min sin, max sin, min cos, max cos)`` over ``[lo, hi]`` (``lo <= hi``),
    element-wise on any backend ``B``.

    As in :func:`verimpc.decomposition.d_sin` the interval contains a trough (crest)
    iff the largest one ``<= hi`` is ``>= lo``; then the minimum is -1 (the maximum +1),
    else the smaller (larger) end value.  So ``d_sin(x, xh)`` is ``smin`` if
    ``x <= xh`` and ``smax`` otherwise, ``d_sin(xh, x)`` the other one, and likewise for
    ``d_cos`` — equal to those functions up to rounding (cos is evaluated directly, not
    as ``sin(t + pi/2)``, and an extremum within an ulp of an endpoint may be decided
    either way, which changes the value by O(ulp**2))."""
    s_lo, s_hi, c_lo, c_hi = B.sin(lo), B.sin(hi), B.cos(lo), B.cos(hi)
    # in units of periods: an extremum at phase f (sin trough 3/4, crest 1/4, cos trough
    # 1/2, crest 0) lies in [lo, hi] iff floor(hi/2pi - f) >= lo/2pi - f
    a, b = lo / _TWO_PI, hi / _TWO_PI
    s_trough = B.floor(b - 0.75) >= a - 0.75
    s_crest = B.floor(b - 0.25) >= a - 0.25
    c_trough = B.floor(b - 0.5) >= a - 0.5
    c_crest = B.floor(b) >= a
    smin = B.minimum(B.minimum(s_lo, s_hi), 1.0 - 2.0 * s_trough)
    smax = B.maximum(B.maximum(s_lo, s_hi), 2.0 * s_crest - 1.0)
    cmin = B.minimum(B.minimum(c_lo, c_hi), 1.0 - 2.0 * c_trough)
    cmax = B.maximum(B.maximum(c_lo, c_hi), 2.0 * c_crest - 1.0)
    return smin, smax, cmin, cmax


def _excludes_zero(B: Any, a: Any, b: Any) -> Any:
    """``0`` is not in the interval between ``a`` and ``b``: ``min(a, b) > 0`` or ``max(a, b) < 0``."""
    return B.logical_or(B.minimum(a, b) > 0.0, B.maximum(a, b) < 0.0)


def _mul_pair(B: Any, a: Any, ah: Any, rmin: Any, rmax: Any, o1: Any, o2: Any, nonzero_a: Any) -> tuple[Any, Any]:
    """``(d_mul(b, bh), d_mul(bh, b))`` (eq. 47 and its non-comparable extension in
    :func:`verimpc.decomposition.d_mul`) for ``b = (a, r)``, ``bh = (ah, rh)`` where
    the second coordinate pair ``{r, rh}`` is ``{rmin, rmax}``.

    ``o1`` is the orientation of the first coordinate (``a <= ah``), ``o2`` that of the
    second (``r <= rh``, i.e. ``r = rmin``); ``nonzero_a`` says that 0 is not in the
    interval between ``a`` and ``ah``.  At ties (``a == ah`` or ``rmin == rmax``) both
    orientations give the same value (d_mul is continuous across orientation
    switches), so the caller may pass the orientation of the quantities that ``r`` was
    computed from (e.g. ``psi <= psih`` for the range of ``cos psi``).

    The four corner products are the same for both halves; so are the mixed-mode
    values ``min_{a-end} max_{r-end}`` and ``min_{r-end} max_{a-end}`` of d_mul, which
    are 0 (the saddle value) when both intervals contain 0 — d_mul's
    ``min(m, 0)`` there equals 0 because ``m >= 0`` in that case."""
    p1, p2, p3, p4 = a * rmin, a * rmax, ah * rmin, ah * rmax
    mx_a, mx_ah = B.maximum(p1, p2), B.maximum(p3, p4)
    mn4 = B.minimum(B.minimum(p1, p2), B.minimum(p3, p4))
    mx4 = B.maximum(mx_a, mx_ah)
    nonzero = B.logical_or(nonzero_a, B.logical_or(rmin > 0.0, rmax < 0.0))
    m12 = B.where(nonzero, B.minimum(mx_a, mx_ah), 0.0)
    m21 = B.where(nonzero, B.minimum(B.maximum(p1, p3), B.maximum(p2, p4)), 0.0)
    # (o1, o2) = TT: (mn4, mx4); FF: (mx4, mn4); TF: (m12, m21); FT: (m21, m12)
    same = o1 == o2
    first = B.where(same, mn4, m12)
    second = B.where(same, mx4, m21)
    return B.swap(o1, first, second)


def boat(mean_flow: float = MEAN_FLOW, auto: bool = False) -> MixedMonotoneSystem:
    """The boat dynamics (45) with the hand-derived decomposition function (46).

    Parameters
    ----------
    mean_flow : float, default 6
        ``f_y`` of eq. (45).
    auto : bool, default False
        Build the decomposition automatically from ``f`` (:mod:`verimpc.auto`)
        instead of using eq. (46).

    Returns
    -------
    MixedMonotoneSystem with n = 4, m = 2, p = 2.
    """
    fy = float(mean_flow)

    def f(x, u, w):
        B = backend_of(x, u, w)
        v, psi, _px, _py = B.split(x, 4)
        u1, u2 = B.split(u, 2)
        wx, wy = B.split(w, 2)
        return B.stack([-v + u1, 0.15 * v * u2, v * B.cos(psi) + wx, -v * B.sin(psi) - fy + wy])

    def delta(x, u, w, xh, wh):
        B = backend_of(x, u, w, xh, wh)
        v, psi, _px, _py = B.split(x, 4)
        vh, psih, _pxh, _pyh = B.split(xh, 4)
        u1, u2 = B.split(u, 2)
        wx, wy = B.split(w, 2)
        d_v = -v + u1
        # 0.15 * d^{b1b2}((v, u2), (vh, u2)) of eq. (46): u2 is exact, so the product
        # decomposition reduces to scaling by u2 (same values, fewer operations)
        d_psi = 0.15 * d_scale(u2, v, vh)
        d_x = d_mul(v, d_cos(psi, psih), vh, d_cos(psih, psi)) + wx
        d_y = -d_mul(vh, d_sin(psih, psi), v, d_sin(psi, psih)) - fy + wy
        return B.stack([d_v, d_psi, d_x, d_y])

    def embedding(x, xh, u, w, wh):
        # Both halves of eq. (7) with delta = eq. (46), sharing the sin/cos ranges of
        # psi and the corner products; equal to (delta(x, u, w, xh, wh),
        # delta(xh, u, wh, x, w)) on the whole space (tests/test_models.py).
        B = backend_of(x, xh, u, w, wh)
        v, psi, _px, _py = B.split(x, 4)
        vh, psih, _pxh, _pyh = B.split(xh, 4)
        u1, u2 = B.split(u, 2)
        wx, wy = B.split(w, 2)
        wxh, wyh = B.split(wh, 2)
        pos = u2 >= 0
        pv, pvh = u2 * v, u2 * vh
        ov = v <= vh
        op = psi <= psih
        smin, smax, cmin, cmax = _sin_cos_ranges(B, B.minimum(psi, psih), B.maximum(psi, psih))
        nonzero_v = _excludes_zero(B, v, vh)
        # d^x: d_mul((v, d_cos(psi, psih)), (vh, d_cos(psih, psi)))
        mx_lo, mx_hi = _mul_pair(B, v, vh, cmin, cmax, ov, op, nonzero_v)
        # d^y: d_mul((vh, d_sin(psih, psi)), (v, d_sin(psi, psih))): both orientations flipped
        nov, nop = vh < v, psih < psi
        my_lo, my_hi = _mul_pair(B, vh, v, smin, smax, nov, nop, nonzero_v)
        # d^psi = 0.15 d_scale(u2, v, vh)
        ps_lo, ps_hi = B.swap(pos, pv, pvh)
        low = B.stack([-v + u1, 0.15 * ps_lo, mx_lo + wx, -my_lo - fy + wy])
        high = B.stack([-vh + u1, 0.15 * ps_hi, mx_hi + wxh, -my_hi - fy + wyh])
        return low, high

    names = dict(state_names=("v", "psi", "x", "y"), input_names=("u1", "u2"), disturbance_names=("w_x", "w_y"))
    if auto:
        from ..auto import mixed_monotone  # noqa: PLC0415  (optional construction, issue 7)

        return mixed_monotone(f, 4, 2, 2, name="boat (automatic)", **names)
    return MixedMonotoneSystem(4, 2, 2, f, delta, name="boat", embedding=embedding, **names)
