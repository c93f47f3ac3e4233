"""Maximum-marginal-likelihood hyperparameters through scikit-learn.

The authors' code fixes the hyperparameters (docs/reference/case_studies.md §0); this is offered for
users whose disturbance scale is unknown.  The kernel is
``ConstantKernel(sf) * RBF(l per dimension) + WhiteKernel(noise)``, i.e. exactly the
model of :class:`~verimpc.gp.posterior.GaussianProcess` (zero prior mean, no
``normalize_y``); the optimiser is scikit-learn's L-BFGS-B with random restarts.
"""

from __future__ import annotations

import logging
from typing import Any

import numpy as np

from .posterior import GaussianProcess

__all__ = ["fit_hyperparameters"]

_log = logging.getLogger("verimpc.gp")


def _bounds(value: Any, name: str) -> tuple[float, float]:
    try:
        lo, hi = (float(v) for v in value)
    except (TypeError, ValueError) as exc:
        raise ValueError(f"{name} must be a pair (low, high), got {value!r}") from exc
    if not (0 < lo < hi < np.inf):
        raise ValueError(f"{name} must satisfy 0 < low < high < inf, got {value!r}")
    return lo, hi


def fit_hyperparameters(
    X: Any,
    y: Any,
    *,
    lengthscale: Any = 1.0,
    signal_variance: float = 1.0,
    noise_variance: float = 1e-2,
    per_dimension: bool = True,
    lengthscale_bounds: tuple[float, float] = (1e-2, 1e3),
    signal_variance_bounds: tuple[float, float] = (1e-4, 1e4),
    noise_variance_bounds: tuple[float, float] = (1e-8, 1e1),
    n_restarts_optimizer: int = 5,
    seed: int | None = 0,
) -> GaussianProcess:
    """Fit ``(lengthscale, signal_variance, noise_variance)`` by maximum marginal likelihood.

    Parameters
    ----------
    X : array_like, shape (t, d) or (t,)
    y : array_like, shape (t,)
    lengthscale, signal_variance, noise_variance :
        Initial values (positive).
    per_dimension : bool
        One lengthscale per input dimension (ARD) or a single one.
    lengthscale_bounds, signal_variance_bounds, noise_variance_bounds : (low, high)
        Search boxes of scikit-learn's optimiser.
    n_restarts_optimizer : int >= 0
        Extra random restarts (drawn log-uniformly inside the bounds).
    seed : int or None
        ``random_state`` of the restarts (same seed -> same result).

    Returns
    -------
    GaussianProcess
        Configured with the fitted hyperparameters and fitted to ``(X, y)``.
    """
    from sklearn.gaussian_process import GaussianProcessRegressor
    from sklearn.gaussian_process.kernels import RBF, ConstantKernel, WhiteKernel

    Xa = np.asarray(X, dtype=float)
    if Xa.ndim == 1:
        Xa = Xa[:, None]
    if Xa.ndim != 2 or Xa.shape[0] < 1:
        raise ValueError(f"X must have shape (t, d) with t >= 1, got {np.shape(X)}")
    ya = np.asarray(y, dtype=float).reshape(-1)
    if ya.shape[0] != Xa.shape[0]:
        raise ValueError(f"X has {Xa.shape[0]} rows but y has {ya.shape[0]} entries")
    if not (np.all(np.isfinite(Xa)) and np.all(np.isfinite(ya))):
        raise ValueError("X and y must not contain NaN or inf")
    if not isinstance(n_restarts_optimizer, (int, np.integer)) or n_restarts_optimizer < 0:
        raise ValueError(f"n_restarts_optimizer must be a non-negative integer, got {n_restarts_optimizer!r}")
    # validates positivity of the initial values
    init = GaussianProcess(lengthscale, signal_variance, noise_variance)
    d = Xa.shape[1]
    l0 = init.lengthscales(d) if (init.lengthscale.size == d or init.lengthscale.size == 1) else None
    if l0 is None:
        raise ValueError(f"lengthscale must be a scalar or have {d} entries")
    l_init = l0 if per_dimension else float(np.mean(l0))
    kernel = ConstantKernel(init.signal_variance, _bounds(signal_variance_bounds, "signal_variance_bounds")) * RBF(
        l_init, _bounds(lengthscale_bounds, "lengthscale_bounds")
    ) + WhiteKernel(init.noise_variance, _bounds(noise_variance_bounds, "noise_variance_bounds"))
    reg = GaussianProcessRegressor(
        kernel=kernel, alpha=1e-10, normalize_y=False, n_restarts_optimizer=int(n_restarts_optimizer), random_state=seed
    )
    reg.fit(Xa, ya)
    k = reg.kernel_
    sf = float(k.k1.k1.constant_value)
    ls = np.atleast_1d(np.asarray(k.k1.k2.length_scale, dtype=float))
    noise = float(k.k2.noise_level) + 1e-10
    _log.debug(
        "fit_hyperparameters: sf=%g, l=%s, noise=%g, log-ML=%g", sf, ls, noise, reg.log_marginal_likelihood_value_
    )
    gp = GaussianProcess(ls if ls.size > 1 else float(ls[0]), sf, noise)
    return gp.fit(Xa, ya)
