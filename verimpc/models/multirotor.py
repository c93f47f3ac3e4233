"""The planar multirotor in a wind field (Sec. 8.2, eqs. 50-51).

State ``x = (y, v_y, z, v_z, theta, omega)`` (the authors' order), input
``u = (u1 thrust, u2 roll angular acceleration)``, disturbance ``w = (g_1(z), g_2(z))``.
As in eq. (51) and the authors' code, ``theta' = omega`` and ``omega' = u2`` (eq. (50)
writes ``theta' = u2``; docs/reference/case_studies.md §2 explains the difference).
"""

from __future__ import annotations

from typing import Any

from ..backend import backend_of
from ..decomposition import d_cos, d_scale, d_sin, sin_cos_range
from ..system import MixedMonotoneSystem

__all__ = ["planar_multirotor", "GRAVITY"]

#: Gravitational acceleration a_g.
GRAVITY = 9.81


def planar_multirotor(*, gravity: float = GRAVITY, auto: bool = False) -> MixedMonotoneSystem:
    """The multirotor dynamics (50) with the decomposition function (51).

    Parameters
    ----------
    gravity : float, default 9.81
        ``a_g``.
    auto : bool, default False
        Build the decomposition automatically (:mod:`verimpc.auto`).

    Returns
    -------
    MixedMonotoneSystem with n = 6, m = 2, p = 2.
    """
    ag = float(gravity)

    def f(x, u, w):
        B = backend_of(x, u, w)
        _y, vy, _z, vz, th, om = B.split(x, 6)
        u1, u2 = B.split(u, 2)
        w1, w2 = B.split(w, 2)
        return B.stack([vy, -u1 * B.sin(th) + w1, vz, u1 * B.cos(th) - ag + w2, om, u2])

    def delta(x, u, w, xh, wh):
        B = backend_of(x, u, w, xh, wh)
        _y, vy, _z, vz, th, om = B.split(x, 6)
        _yh, _vyh, _zh, _vzh, thh, _omh = B.split(xh, 6)
        u1, u2 = B.split(u, 2)
        w1, w2 = B.split(w, 2)
        # eq. (51): d^{b1b2}((u1, s), (u1, sh)) with the exact factor u1 equals
        # d_scale(u1, s, sh) (u1*s if u1 >= 0 else u1*sh), the same values with fewer operations
        d_vy = -d_scale(u1, d_sin(thh, th), d_sin(th, thh)) + w1
        d_vz = d_scale(u1, d_cos(th, thh), d_cos(thh, th)) - ag + w2
        return B.stack([vy, d_vy, vz, d_vz, om, u2])

    def embedding(x, xh, u, w, wh):
        # Both halves of eq. (7) with delta = eq. (51), sharing the sin/cos ranges of
        # theta.  d_scale(u1, d(thh, th), d(th, thh)) picks the max of the range when
        # (u1 >= 0) == (th <= thh) and the min otherwise (tests/test_models.py checks
        # equality with delta on the whole space).
        B = backend_of(x, xh, u, w, wh)
        _y, vy, _z, vz, th, om = B.split(x, 6)
        _yh, vyh, _zh, vzh, thh, omh = B.split(xh, 6)
        u1, u2 = B.split(u, 2)
        w1, w2 = B.split(w, 2)
        w1h, w2h = B.split(wh, 2)
        smin, smax, cmin, cmax = sin_cos_range(B.minimum(th, thh), B.maximum(th, thh), B)
        same = (u1 >= 0) == (th <= thh)
        s_lo, s_hi = B.swap(same, smax, smin)
        c_lo, c_hi = B.swap(same, cmin, cmax)
        low = B.stack([vy, -(u1 * s_lo) + w1, vz, u1 * c_lo - ag + w2, om, u2])
        high = B.stack([vyh, -(u1 * s_hi) + w1h, vzh, u1 * c_hi - ag + w2h, omh, u2])
        return low, high

    names: dict[str, Any] = dict(
        state_names=("y", "v_y", "z", "v_z", "theta", "omega"),
        input_names=("u1", "u2"),
        disturbance_names=("g_1", "g_2"),
    )
    if auto:
        from ..auto import mixed_monotone  # optional construction

        return mixed_monotone(f, 6, 2, 2, name="planar multirotor (automatic)", **names)
    return MixedMonotoneSystem(6, 2, 2, f, delta, name="planar multirotor", embedding=embedding, **names)
