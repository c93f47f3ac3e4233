"""Systems the checks run on by default and the sampling domains used for them."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from verimpc.system import MixedMonotoneSystem

__all__ = ["resolve_system", "default_domain"]

_PI = math.pi

#: Sampling domains: ``x``, ``u``, ``w`` are (lower, upper) lists for the pointwise conditions;
#: ``tube_u`` and ``tube_w`` the (smaller) input and disturbance ranges for tubes; ``h`` and
#: ``K`` the period and number of moves of the tubes.
_DOMAINS: dict[str, dict[str, Any]] = {
    "boat": {
        "x": ([-10, -2 * _PI, -10, -10], [10, 2 * _PI, 15, 15]),
        "u": ([-50, -_PI / 2], [50, _PI / 2]),
        "w": ([-5, -5], [5, 5]),
        "tube_x": ([-3, -_PI, -2, -5], [3, _PI, 12, 15]),
        "tube_u": ([-10, -_PI / 2], [10, _PI / 2]),
        "tube_w": ([-3.5, -3.5], [3.5, 3.5]),
        "h": 0.2,
        "K": 3,
    },
    "planar multirotor": {
        "x": ([-6, -8, -2, -8, -2 * _PI, -3 * _PI], [6, 8, 12, 8, 2 * _PI, 3 * _PI]),
        "u": ([-100, -6 * _PI], [100, 6 * _PI]),
        "w": ([-5, -5], [5, 5]),
        "tube_x": ([-5, -2, 0, -2, -0.5, -1], [5, 2, 10, 2, 0.5, 1]),
        "tube_u": ([0, -3], [20, 3]),
        "tube_w": ([-5, -3], [5, 3]),
        "h": 0.2,
        "K": 3,
    },
}
_ALIASES = {"multirotor": "planar multirotor", "quadrotor": "planar multirotor"}


def resolve_system(system: Any) -> MixedMonotoneSystem:
    """``"boat"``/``"multirotor"`` -> the case-study model; a system is returned unchanged."""
    if isinstance(system, MixedMonotoneSystem):
        return system
    if system == "boat":
        from verimpc.models import boat  # noqa: PLC0415

        return boat()
    if system in ("multirotor", "planar multirotor"):
        from verimpc.models import planar_multirotor  # noqa: PLC0415

        return planar_multirotor()
    raise ValueError(f"system must be 'boat', 'multirotor' or a MixedMonotoneSystem, got {system!r}")


def default_domain(system: MixedMonotoneSystem) -> dict[str, Any]:
    """The sampling domain of a case study (by name), or a generic one (``[-3, 3]`` boxes)."""
    name = _ALIASES.get(system.name, system.name)
    if name in _DOMAINS:
        dom = _DOMAINS[name]
    else:
        n, m, p = system.n, system.m, system.p
        dom = {
            "x": ([-3] * n, [3] * n),
            "u": ([-3] * m, [3] * m),
            "w": ([-3] * p, [3] * p),
            "tube_x": ([-1] * n, [1] * n),
            "tube_u": ([-1] * m, [1] * m),
            "tube_w": ([-1] * p, [1] * p),
            "h": 0.1,
            "K": 3,
        }
    out = {}
    for k, v in dom.items():
        out[k] = (np.asarray(v[0], dtype=float), np.asarray(v[1], dtype=float)) if isinstance(v, tuple) else v
    return out
