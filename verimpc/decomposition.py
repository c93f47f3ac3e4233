"""Tight decomposition functions of elementary operations (Sec. 5.1, eq. 47).

Convention (the paper's ``d^{sin}``, ``d^{cos}``, ``d^{b1 b2}`` and ref. [9, eqs. 74-75]):
a decomposition ``d(x, xh)`` of a scalar function ``φ`` returns

* the exact minimum of ``φ`` over ``[x, xh]`` when ``x <= xh``;
* the exact maximum of ``φ`` over ``[xh, x]`` when ``xh <= x``;
* ``φ(x)`` when ``x == xh``.

So ``(d(x, xh), d(xh, x))`` is the exact range of ``φ`` over the interval between
``x`` and ``xh``, and ``d`` is increasing in ``x`` and decreasing in ``xh`` — the
property that makes compositions of these pieces decomposition functions.

For several arguments (``d_mul``) each coordinate carries its own orientation:
a coordinate with ``b_i <= bh_i`` is in *min mode* over ``[b_i, bh_i]``, one with
``bh_i < b_i`` in *max mode* over ``[bh_i, b_i]``.  The value is

    min over the min-mode coordinates of max over the max-mode coordinates of φ,

which is eq. (47) when all coordinates share one orientation (comparable pairs) and,
for pairs that are not comparable, still a valid decomposition value: it is
increasing in every ``b_i`` and decreasing in every ``bh_i`` everywhere, equals
``φ(b)`` at ``b = bh`` and is continuous across the orientation switches.

Every function works element-wise on numpy arrays (with broadcasting) and on CasADi
``SX``/``MX`` expressions, from the same code (see :mod:`verimpc.backend`).
"""

from __future__ import annotations

import math
from typing import Any, Callable

from .backend import backend_of

__all__ = [
    "d_sin",
    "d_cos",
    "d_mul",
    "d_add",
    "d_sub",
    "d_neg",
    "d_scale",
    "d_increasing",
    "d_decreasing",
    "d_square",
    "d_abs",
    "interval",
]

_TWO_PI = 2.0 * math.pi


def d_sin(x: Any, xh: Any) -> Any:
    """Tight decomposition function of ``sin`` ([9, eq. 74]).

    Parameters
    ----------
    x, xh : float, ndarray or casadi expression (broadcast element-wise)

    Returns
    -------
    ``min sin`` over ``[x, xh]`` if ``x <= xh``, ``max sin`` over ``[xh, x]`` otherwise.
    An interval of any width is handled (``-1``/``+1`` as soon as it contains a
    trough/crest, in particular for widths >= 2π).

    Notes
    -----
    With ``s = +1`` for ``x <= xh`` and ``s = -1`` otherwise, the maximum of ``sin`` over
    ``[xh, x]`` is ``-min sin`` over ``[-x, -xh]`` (``sin`` is odd), so both cases are
    ``s * min_{[s x, s xh]} sin``.  That minimum is ``-1`` when the largest trough
    ``3π/2 + 2πk <= s xh`` is ``>= s x``, else the smaller end value.
    """
    B = backend_of(x, xh)
    s = 1.0 - 2.0 * (x > xh)
    a, b = s * x, s * xh
    trough = 1.5 * math.pi + _TWO_PI * B.floor((b - 1.5 * math.pi) / _TWO_PI)
    ends = B.minimum(s * B.sin(x), s * B.sin(xh))
    return s * B.minimum(ends, 1.0 - 2.0 * (trough >= a))


def d_cos(x: Any, xh: Any) -> Any:
    """Tight decomposition function of ``cos`` ([9, eq. 75]), via
    ``cos(t) = sin(t + π/2)``; same convention as :func:`d_sin`."""
    return d_sin(x + 0.5 * math.pi, xh + 0.5 * math.pi)


def d_mul(b1: Any, b2: Any, b1h: Any, b2h: Any) -> Any:
    """Tight decomposition function of the product ``b1 * b2`` (the paper's
    ``d^{b1 b2}``, eq. 47).

    Parameters
    ----------
    b1, b2 : first arguments ``b = (b1, b2)``
    b1h, b2h : second arguments ``bh = (b1h, b2h)``

    Returns
    -------
    If ``b <= bh`` componentwise: the minimum of the four corner products (the exact
    minimum of ``y1*y2`` over ``[b, bh]``).  If ``bh <= b``: the maximum.  For pairs
    that are not comparable (e.g. ``b1 <= b1h`` but ``b2 > b2h``) it does not raise:
    it returns ``min_{y1 in [b1, b1h]} max_{y2 in [b2h, b2]} y1*y2`` (and the mirror
    image for the other mixed case), a value that keeps the decomposition monotone
    (increasing in ``b``, decreasing in ``bh``) on the whole space.
    """
    B = backend_of(b1, b2, b1h, b2h)
    c11, c12, c21, c22 = b1 * b2, b1 * b2h, b1h * b2, b1h * b2h
    o1 = b1 <= b1h
    o2 = b2 <= b2h
    # comparable pairs: s * min(s * corners), s = +1 (min, b <= bh) or -1 (max, bh <= b)
    s = 2.0 * o1 - 1.0
    same = s * B.minimum(B.minimum(s * c11, s * c12), B.minimum(s * c21, s * c22))
    # coordinate 1 in min mode over [b1, b1h], coordinate 2 in max mode over [b2h, b2]:
    # g(y1) = max(y1*b2h, y1*b2) is convex with minimum 0 at y1 = 0 when b2h <= 0 <= b2.
    m12 = B.minimum(B.maximum(c11, c12), B.maximum(c21, c22))
    z12 = B.logical_and(B.logical_and(b1 <= 0, b1h >= 0), B.logical_and(b2h <= 0, b2 >= 0))
    m12 = B.where(z12, B.minimum(m12, 0.0), m12)
    # coordinate 2 in min mode over [b2, b2h], coordinate 1 in max mode over [b1h, b1]
    m21 = B.minimum(B.maximum(c11, c21), B.maximum(c12, c22))
    z21 = B.logical_and(B.logical_and(b2 <= 0, b2h >= 0), B.logical_and(b1h <= 0, b1 >= 0))
    m21 = B.where(z21, B.minimum(m21, 0.0), m21)
    mixed = B.where(o1, m12, m21)
    return B.where(o1 == o2, same, mixed)


def d_add(a: Any, b: Any, ah: Any, bh: Any) -> Any:
    """Decomposition of ``a + b``: ``a + b`` (increasing in both arguments)."""
    return a + b


def d_sub(a: Any, b: Any, ah: Any, bh: Any) -> Any:
    """Decomposition of ``a - b``: ``a - bh``."""
    return a - bh


def d_neg(a: Any, ah: Any) -> Any:
    """Decomposition of ``-a``: ``-ah``."""
    return -ah


def d_scale(c: Any, a: Any, ah: Any) -> Any:
    """Decomposition of ``c * a`` for a known coefficient ``c`` (number, array or
    CasADi expression that is not an interval): ``c*a`` if ``c >= 0`` else ``c*ah``."""
    B = backend_of(c, a, ah)
    return B.where(c >= 0, c * a, c * ah)


def d_increasing(phi: Callable[[Any], Any], a: Any, ah: Any) -> Any:
    """Decomposition of a monotone increasing ``phi``: ``phi(a)``."""
    return phi(a)


def d_decreasing(phi: Callable[[Any], Any], a: Any, ah: Any) -> Any:
    """Decomposition of a monotone decreasing ``phi``: ``phi(ah)``."""
    return phi(ah)


def d_square(a: Any, ah: Any) -> Any:
    """Tight decomposition of ``a**2``: the minimum over ``[a, ah]`` is 0 when the
    interval contains 0, else the smaller end square; the maximum over ``[ah, a]`` is
    the larger end square."""
    B = backend_of(a, ah)
    sq, sqh = a * a, ah * ah
    zero_in = B.logical_and(a <= 0, ah >= 0)
    low = B.where(zero_in, 0.0, B.minimum(sq, sqh))
    return B.where(a <= ah, low, B.maximum(sq, sqh))


def d_abs(a: Any, ah: Any) -> Any:
    """Tight decomposition of ``|a|`` (same structure as :func:`d_square`)."""
    B = backend_of(a, ah)
    v, vh = B.abs(a), B.abs(ah)
    zero_in = B.logical_and(a <= 0, ah >= 0)
    low = B.where(zero_in, 0.0, B.minimum(v, vh))
    return B.where(a <= ah, low, B.maximum(v, vh))


def interval(d: Callable[..., Any], lower: Any, upper: Any) -> tuple[Any, Any]:
    """Range of a one-argument decomposition over ``[lower, upper]``:
    ``(d(lower, upper), d(upper, lower))``."""
    return d(lower, upper), d(upper, lower)
