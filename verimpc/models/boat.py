"""The motorboat on a river (Sec. 8.1, eqs. 45-46).

State ``x = (v, psi, x, y)`` (the authors' order), input ``u = (u1 thrust, u2 rudder)``,
disturbance ``w = (w_x, w_y) = (g_x(x), g_y(y))``.
"""

from __future__ import annotations

from typing import Any

from ..backend import backend_of
from ..decomposition import d_cos, d_mul, d_scale, d_sin, excludes_zero, mul_range_pair, sin_cos_range
from ..system import MixedMonotoneSystem

__all__ = ["boat", "MEAN_FLOW"]

#: Known average river flow f_y in the negative y direction (the code's ``mean_flow``).
MEAN_FLOW = 6.0


def boat(*, mean_flow: float = MEAN_FLOW, auto: bool = False) -> MixedMonotoneSystem:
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
        smin, smax, cmin, cmax = sin_cos_range(B.minimum(psi, psih), B.maximum(psi, psih), B)
        nonzero_v = excludes_zero(v, vh, B)
        # d^x: d_mul((v, d_cos(psi, psih)), (vh, d_cos(psih, psi)))
        mx_lo, mx_hi = mul_range_pair(v, vh, cmin, cmax, ov, op, nonzero_v, B)
        # d^y: d_mul((vh, d_sin(psih, psi)), (v, d_sin(psi, psih))): both orientations flipped
        nov, nop = vh < v, psih < psi
        my_lo, my_hi = mul_range_pair(vh, v, smin, smax, nov, nop, nonzero_v, B)
        # d^psi = 0.15 d_scale(u2, v, vh)
        ps_lo, ps_hi = B.swap(pos, pv, pvh)
        low = B.stack([-v + u1, 0.15 * ps_lo, mx_lo + wx, -my_lo - fy + wy])
        high = B.stack([-vh + u1, 0.15 * ps_hi, mx_hi + wxh, -my_hi - fy + wyh])
        return low, high

    names: dict[str, Any] = dict(
        state_names=("v", "psi", "x", "y"), input_names=("u1", "u2"), disturbance_names=("w_x", "w_y")
    )
    if auto:
        from ..auto import mixed_monotone  # optional construction

        return mixed_monotone(f, 4, 2, 2, name="boat (automatic)", **names)
    return MixedMonotoneSystem(4, 2, 2, f, delta, name="boat", embedding=embedding, **names)
