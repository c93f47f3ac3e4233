"""Gaussian-process disturbance models (Sec. 5.2 and 7 of the paper).

* :class:`GaussianProcess` -- SE-kernel posterior (eqs. 13-15), O(t^2) updates;
* :func:`fit_hyperparameters` -- maximum marginal likelihood via scikit-learn;
* :func:`beta_t`, :func:`tau_t` -- eq. (17) and the discretisation of Sec. 5.2;
* :func:`interval_bounds` -- gamma bounds over a box (``"sound"``, ``"paper"``, ``"sampled"``);
* :func:`coverage_probability`, :func:`symmetric_beta` -- the chance constraint of (27);
* :class:`DisturbanceModel` -- one GP per disturbance component (eqs. 11, 25);
* :class:`ParametricBounds` -- the same bounds for CasADi NLPs built once;
* :class:`TabulatedBounds` -- guaranteed numpy bounds from posterior tables, O(1) per box.
"""

from .confidence import beta_t, coverage_probability, symmetric_beta, tau_t
from .disturbance import DisturbanceModel
from .hyperparameters import fit_hyperparameters
from .intervals import interval_bounds
from .parametric import ParametricBounds
from .posterior import GaussianProcess, se_kernel
from .smoothness import SmoothnessConstants, smoothness_constants
from .tabulated import TabulatedBounds

__all__ = [
    "GaussianProcess",
    "se_kernel",
    "fit_hyperparameters",
    "beta_t",
    "tau_t",
    "coverage_probability",
    "symmetric_beta",
    "interval_bounds",
    "DisturbanceModel",
    "ParametricBounds",
    "TabulatedBounds",
    "SmoothnessConstants",
    "smoothness_constants",
]
