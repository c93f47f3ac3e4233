"""Shared assertions of the model tests: conditions (2)-(4) of Sec. 5.1."""

from __future__ import annotations

import numpy as np


def _unit(size, j):
    e = np.zeros(size)
    e[j] = 1.0
    return e


def assert_sign_conditions(system, x, u, w, xh, wh, step):
    """Conditions (2)-(4) for moves of size ``step`` (array (N,) or scalar) of each
    coordinate; with a tiny step this is a central finite difference."""
    n, p = system.n, system.p
    step = np.broadcast_to(np.asarray(step, dtype=float), (x.shape[0],))[:, None]
    scale = 1.0 + np.abs(system.delta(x, u, w, xh, wh))
    tol = 1e-10 * scale
    for j in range(n):
        e = _unit(n, j) * step
        dx = system.delta(x + e, u, w, xh, wh) - system.delta(x - e, u, w, xh, wh)
        off = np.arange(n) != j
        bad = dx[:, off] < -tol[:, off]
        assert not bad.any(), f"condition (2) fails for x_{j}: {dx[:, off][bad][:3]}"
        dxh = system.delta(x, u, w, xh + e, wh) - system.delta(x, u, w, xh - e, wh)
        assert not (dxh > tol).any(), f"condition (3) fails for xh_{j}: {dxh[dxh > tol][:3]}"
    for k in range(p):
        e = _unit(p, k) * step
        dw = system.delta(x, u, w + e, xh, wh) - system.delta(x, u, w - e, xh, wh)
        assert not (dw < -tol).any(), f"condition (4) fails for w_{k}"
        dwh = system.delta(x, u, w, xh, wh + e) - system.delta(x, u, w, xh, wh - e)
        assert not (dwh > tol).any(), f"condition (4) fails for wh_{k}"
