"""The true continuous-time plant (eq. 2 with ``w = g(x)``), integrated with scipy."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np
from scipy.integrate import solve_ivp

from ..system import MixedMonotoneSystem

__all__ = ["simulate_step"]


def simulate_step(
    system: MixedMonotoneSystem,
    disturbance: Callable[[np.ndarray], np.ndarray],
    x: Any,
    control: Any,
    h: float,
    *,
    samples: int = 21,
    rtol: float = 1e-8,
    atol: float = 1e-10,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Integrate ``x' = f(x, u, g(x))`` over one control period with ``solve_ivp``.

    Parameters
    ----------
    system : MixedMonotoneSystem
    disturbance : callable ``x (n,) -> w (p,)``
        The true ``g``.
    x : array_like (n,)
        State at the start of the period.
    control : array_like (m,) or callable ``x -> u``
        A constant (zero-order-hold) input, or a state feedback applied continuously
        (the paper's ``u(t) = Pi_{k,0}(x(t))`` for ``pi_safe``).
    h : float
        Duration.
    samples : int
        Number of equally spaced output times in ``[0, h]`` (endpoints included).

    Returns
    -------
    x_next : ndarray (n,)
    times : ndarray (samples,)
        Relative times in ``[0, h]``.
    states : ndarray (samples, n)
        The trajectory at ``times`` (dense output of the integrator).
    """
    x0 = np.asarray(x, dtype=float)
    feedback = callable(control)
    u_const = None if feedback else np.asarray(control, dtype=float)

    def rhs(_t: float, state: np.ndarray) -> np.ndarray:
        u = np.asarray(control(state), dtype=float) if feedback else u_const
        return np.asarray(system.f(state, u, np.asarray(disturbance(state), dtype=float)), dtype=float)

    times = np.linspace(0.0, h, max(2, int(samples)))
    sol = solve_ivp(rhs, (0.0, h), x0, method="RK45", rtol=rtol, atol=atol, dense_output=True)
    if not sol.success:
        raise RuntimeError(f"true-plant integration failed: {sol.message}")
    states = sol.sol(times).T
    states[0] = x0
    return states[-1].copy(), times, states
