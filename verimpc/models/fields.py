"""Ground-truth disturbance fields of the case studies.

In the authors' code every true disturbance is itself a GP posterior mean through
fixed anchor points, computed with the same squared-exponential kernel and
hyperparameters as the learner of that case study (docs/reference/case_studies.md, section 0).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..gp.posterior import GaussianProcess

__all__ = ["AnchorField", "BOAT_GP", "MULTIROTOR_GP", "boat_river", "multirotor_wind"]

#: (lengthscale, signal variance, noise variance) of the boat folder (sf = 3, l = 2, sn = 0.01).
BOAT_GP = (2.0, 3.0, 0.01**2)
#: (lengthscale, signal variance, noise variance) of the multirotor folder (sf = 5, l = 2, sn = 0.1).
MULTIROTOR_GP = (2.0, 5.0, 0.1**2)


class AnchorField:
    """A scalar field ``g(s)`` equal to the GP posterior mean through anchor points.

    Parameters
    ----------
    points : array_like, shape (a,) or (a, d)
        Anchor inputs.
    values : array_like, shape (a,)
        Anchor values.
    lengthscale : float or array_like of shape (d,)
        GP lengthscale(s).
    signal_variance, noise_variance : float
        GP prior variance and observation-noise variance.
    name : str

    Notes
    -----
    Calling the field works on numpy arrays (shape (...,) for d = 1, (..., d)
    otherwise) and on CasADi expressions (a scalar or a (d, 1) column).
    """

    def __init__(
        self, points: Any, values: Any, lengthscale: Any, signal_variance: float, noise_variance: float, name: str = "g"
    ) -> None:
        self.points = np.asarray(points, dtype=float)
        self.values = np.asarray(values, dtype=float).reshape(-1)
        self.name = name
        self.gp = GaussianProcess(lengthscale, signal_variance, noise_variance).fit(self.points, self.values)

    def __call__(self, s: Any) -> Any:
        return self.gp.mean(s)

    def __repr__(self) -> str:
        return f"AnchorField({self.name!r}, {self.values.size} anchors)"


def boat_river() -> tuple[AnchorField, AnchorField]:
    """The river flow ``(g_x(x), g_y(y))`` of Sec. 8.1 (anchors of docs/reference/case_studies.md §1)."""
    gx = AnchorField([10, 5, 2, 0, -2, -7, -10], [-3, -1, 2, 3, 0, 1, -2], *BOAT_GP, name="g_x")
    gy = AnchorField([-3, 0, 2, 5, -5, 7, 9, 11, 13], [2, 1, -2, -2, -3, -1, 1, 3, 2], *BOAT_GP, name="g_y")
    return gx, gy


#: Altitudes of the Monte Carlo wind anchors (docs/reference/case_studies.md §2).
WIND_ANCHOR_Z = np.array([-2.0, 0.0, 2.0, 4.0, 6.0, 8.0, 10.0, 12.0])


def multirotor_wind(seed: int) -> tuple[AnchorField, AnchorField]:
    """The Monte Carlo wind ``(g_1(z), g_2(z))`` of run ``seed`` (Sec. 8.2).

    Rebuilt exactly as the MATLAB code does: ``rng(seed); rand`` is
    ``numpy.random.RandomState(seed).rand`` for ``seed > 0``; the first 8 draws give
    the ``g_1`` anchor values ``U(-4, 4)``, the next 8 the ``g_2`` values ``U(-2, 2)``.
    """
    if not isinstance(seed, (int, np.integer)) or seed <= 0:
        raise ValueError(f"seed must be a positive integer (MATLAB rng(seed)), got {seed!r}")
    r = np.random.RandomState(int(seed)).rand(16)
    g1 = AnchorField(WIND_ANCHOR_Z, r[:8] * 8 - 4, *MULTIROTOR_GP, name="g_1")
    g2 = AnchorField(WIND_ANCHOR_Z, r[8:16] * 4 - 2, *MULTIROTOR_GP, name="g_2")
    return g1, g2
