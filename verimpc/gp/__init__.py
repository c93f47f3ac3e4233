"""Gaussian-process disturbance models (Sec. 5.2 and 7 of the paper).

* :class:`GaussianProcess` -- SE-kernel posterior (eqs. 13-15), O(t^2) updates;
* :func:`fit_hyperparameters` -- maximum marginal likelihood via scikit-learn;
* :func:`beta_t`, :func:`tau_t` -- eq. (17) and the discretisation of Sec. 5.2;
* :func:`interval_bounds` -- the reference gamma bounds over a box (``"sound"``,
  ``"paper"``, ``"sampled"``);
* :func:`coverage_probability`, :func:`symmetric_beta` -- the chance constraint of (27);
* :class:`DisturbanceModel` -- one GP per disturbance component (data, observe, predict);
* :func:`disturbance_bounds`, :class:`IntervalBounds` -- eq. (25) for a whole model;
* :class:`TabulatedBounds` -- guaranteed numpy bounds from posterior tables, O(1) per box;
* :func:`sound_bounds` -- the façade: the sound :class:`~verimpc.wbounds.WBounds` of a model.

Layering (imports point one way): ``posterior -> smoothness, cells -> intervals ->
disturbance -> tabulated -> bounds``.
"""

from .bounds import IntervalBounds, disturbance_bounds, sound_bounds
from .confidence import Eq17Beta, beta_t, coverage_probability, se_kernel_constants, symmetric_beta, tau_t
from .disturbance import DisturbanceModel, component_domains
from .hyperparameters import fit_hyperparameters
from .intervals import interval_bounds
from .posterior import GaussianProcess, se_kernel
from .smoothness import SmoothnessConstants, smoothness_constants
from .tabulated import TabulatedBounds

__all__ = [
    "GaussianProcess",
    "se_kernel",
    "fit_hyperparameters",
    "beta_t",
    "Eq17Beta",
    "se_kernel_constants",
    "tau_t",
    "coverage_probability",
    "symmetric_beta",
    "interval_bounds",
    "DisturbanceModel",
    "component_domains",
    "disturbance_bounds",
    "IntervalBounds",
    "TabulatedBounds",
    "sound_bounds",
    "SmoothnessConstants",
    "smoothness_constants",
]
