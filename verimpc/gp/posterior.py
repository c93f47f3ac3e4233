"""Zero-mean Gaussian-process posterior with a squared-exponential kernel (eqs. 13-15).

Kernel (the authors' ``fit_params.m``)::

    k(a, b) = signal_variance * exp(-0.5 * sum_i ((a_i - b_i) / lengthscale_i)**2)

``signal_variance`` is the prior *variance* (the MATLAB ``sigma_f``), ``noise_variance``
the observation-noise variance ``sigma^2`` of eqs. (13)-(14) (the MATLAB ``sigma_n**2``).
"""

from __future__ import annotations

from typing import Any

import casadi as ca
import numpy as np
from scipy.linalg import solve_triangular

from ..backend import backend_of, is_symbolic

__all__ = ["GaussianProcess", "se_kernel", "casadi_se_mean_var", "numpy_se_mean"]

#: Relative jitter added to the diagonal when a Cholesky factorisation fails.
_JITTER_STEPS = (0.0, 1e-12, 1e-10, 1e-8, 1e-6)


def _positive(value: Any, name: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a positive number (or array of them), got {type(value).__name__}") from exc
    if arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{name} must be positive and finite, got {value!r}")
    return arr


def se_kernel(A: np.ndarray, Bm: np.ndarray, lengthscale: np.ndarray, signal_variance: float) -> np.ndarray:
    """Squared-exponential kernel matrix, shape (len(A), len(Bm)); ``A`` (a, d), ``Bm`` (b, d)."""
    As = A / lengthscale
    Bs = Bm / lengthscale
    sq = np.sum(As**2, 1)[:, None] + np.sum(Bs**2, 1)[None, :] - 2.0 * As @ Bs.T
    return signal_variance * np.exp(-0.5 * np.maximum(sq, 0.0))


def casadi_se_mean_var(
    S: Any,
    X: np.ndarray,
    lengthscale: np.ndarray,
    signal_variance: float,
    weights: Any,
    cholesky_inverse: np.ndarray | None = None,
) -> tuple[Any, Any]:
    """SE-kernel posterior mean (13) and variance (15) at the columns of ``S``, in CasADi.

    ``mean_k = sum_j weights_j k(x_j, s_k)`` and, when ``cholesky_inverse`` (``L^{-1}``) is
    given, ``var_k = sf - |L^{-1} k(X, s_k)|^2`` (clipped at 0).  The one CasADi copy of the
    kernel: :class:`GaussianProcess` (data baked in) and the anchor-weight fields of
    :mod:`verimpc.mpc.providers` (``weights`` an NLP parameter) both use it.

    Parameters
    ----------
    S : CasADi, shape (d, K)
        Query points as columns.
    X : ndarray, shape (t, d)
        Observation (anchor) inputs.
    lengthscale : ndarray, shape (d,)
    signal_variance : float
    weights : array_like (t,) or CasADi column (t, 1)
        ``alpha`` of eq. (13).
    cholesky_inverse : ndarray (t, t), optional

    Returns
    -------
    mean : CasADi (1, K)
    var : CasADi (1, K), or None without ``cholesky_inverse``
    """
    t, d = X.shape
    K = S.shape[1]
    sq = 0.0
    for i in range(d):
        diff = (ca.repmat(S[i, :], t, 1) - ca.repmat(ca.DM(X[:, i]), 1, K)) / lengthscale[i]
        sq = sq + diff * diff
    Kx = signal_variance * ca.exp(-0.5 * sq)
    w = weights if isinstance(weights, (ca.SX, ca.MX, ca.DM)) else ca.DM(np.asarray(weights, dtype=float))
    mean = ca.mtimes(w.T, Kx)
    if cholesky_inverse is None:
        return mean, None
    V = ca.mtimes(ca.DM(cholesky_inverse), Kx)
    return mean, ca.fmax(signal_variance - ca.sum1(V * V), 0.0)


def numpy_se_mean(pts: np.ndarray, X: np.ndarray, lengthscale: np.ndarray, signal_variance: float, weights: Any) -> Any:
    """``sum_j weights_j k(x_j, s)`` (eq. 13) at the points ``pts`` (..., d), numpy: the numpy
    twin of :func:`casadi_se_mean_var` (direct differences, no expanded squares)."""
    diff = (pts[..., None, :] - X) / lengthscale
    k = signal_variance * np.exp(-0.5 * np.sum(diff * diff, axis=-1))
    return k @ weights


class GaussianProcess:
    """Zero-mean GP regression with a squared-exponential kernel.

    Parameters
    ----------
    lengthscale : float or array_like, shape (d,)
        Scalar (isotropic) or per-input-dimension lengthscale ``l``.
    signal_variance : float
        Prior variance ``k(x, x)``.
    noise_variance : float
        Observation noise variance ``sigma^2`` (eqs. 13-14).

    Notes
    -----
    The posterior is computed from a Cholesky factor ``L`` of ``K_t + sigma^2 I``
    (a small relative jitter is added only if the factorisation fails);
    :meth:`add_observation` extends ``L`` by one row in O(t^2).  Predicted variances
    are clipped at 0, so ``predict`` never returns NaN.
    """

    def __init__(self, lengthscale: Any, signal_variance: float, noise_variance: float) -> None:
        self.lengthscale = _positive(lengthscale, "lengthscale").reshape(-1)
        self.signal_variance = float(_positive(signal_variance, "signal_variance"))
        self.noise_variance = float(_positive(noise_variance, "noise_variance"))
        self._X: np.ndarray | None = None
        self._y: np.ndarray | None = None
        self._L: np.ndarray | None = None
        self._alpha: np.ndarray | None = None
        self._z: np.ndarray | None = None  # L^{-1} y, extended in O(t) per observation
        self.jitter = 0.0
        self._cache: dict = {}
        self._version = 0  # bumped by every data change (fit / add_observation)

    # ----------------------------------------------------------------- data
    @property
    def data_version(self) -> int:
        """Counter incremented by every :meth:`fit` and :meth:`add_observation`.

        Cheap change detection for caches of posterior values (e.g.
        :class:`verimpc.gp.TabulatedBounds`): equal versions of the same object mean
        the same data.  Hyperparameters are not tracked (treat them as fixed)."""
        return self._version

    @property
    def input_dim(self) -> int | None:
        """Dimension ``d`` of the inputs (None before any data)."""
        return None if self._X is None else int(self._X.shape[1])

    @property
    def n_observations(self) -> int:
        """Number of observations ``t``."""
        return 0 if self._X is None else int(self._X.shape[0])

    @property
    def X(self) -> np.ndarray:
        """Observation inputs, shape (t, d)."""
        return np.empty((0, self.lengthscale.size)) if self._X is None else self._X.copy()

    @property
    def y(self) -> np.ndarray:
        """Observation values, shape (t,)."""
        return np.empty(0) if self._y is None else self._y.copy()

    @property
    def alpha(self) -> np.ndarray:
        """Weights ``(K_t + sigma^2 I)^{-1} y`` of eq. (13), shape (t,)."""
        return np.empty(0) if self._alpha is None else self._alpha.copy()

    @property
    def cholesky(self) -> np.ndarray:
        """Lower Cholesky factor of ``K_t + (sigma^2 + jitter) I``, shape (t, t)."""
        return np.empty((0, 0)) if self._L is None else self._L.copy()

    def lengthscales(self, d: int) -> np.ndarray:
        """The lengthscale per input dimension, shape (d,) (a scalar lengthscale repeated)."""
        if self.lengthscale.size == 1:
            return np.full(d, self.lengthscale[0])
        if self.lengthscale.size != d:
            raise ValueError(f"lengthscale has {self.lengthscale.size} entries but the inputs have dimension {d}")
        return self.lengthscale

    def _as_inputs(self, X: Any, name: str) -> np.ndarray:
        try:
            arr = np.asarray(X, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name} must be a numeric array of shape (k, d), got {type(X).__name__}") from exc
        d = (
            self.input_dim
            if self.input_dim is not None
            else (self.lengthscale.size if self.lengthscale.size > 1 else None)
        )
        if arr.ndim == 0:
            arr = arr.reshape(1, 1)
        elif arr.ndim == 1:
            arr = arr.reshape(-1, 1) if (d in (None, 1)) else arr.reshape(1, -1)
        if arr.ndim != 2:
            raise ValueError(f"{name} must have shape (k, d), got {np.shape(X)}")
        if d is not None and arr.shape[1] != d:
            raise ValueError(f"{name} must have {d} columns, got {arr.shape[1]}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
        return arr

    def _factor(self, K: np.ndarray) -> np.ndarray:
        base = self.signal_variance + self.noise_variance
        for rel in _JITTER_STEPS:
            try:
                L = np.linalg.cholesky(K + (self.noise_variance + rel * base) * np.eye(K.shape[0]))
                self.jitter = rel * base
                return L
            except np.linalg.LinAlgError:
                continue
        raise np.linalg.LinAlgError("kernel matrix is not positive definite even with jitter")

    def fit(self, X: Any, y: Any) -> GaussianProcess:
        """Condition on observations ``X`` (t, d) (or (t,) for d = 1) and ``y`` (t,)."""
        self._cache = {}
        self._version += 1
        self._X = None
        Xa = self._as_inputs(X, "X")
        try:
            ya = np.asarray(y, dtype=float).reshape(-1)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"y must be a numeric vector of shape (t,), got {type(y).__name__}") from exc
        if ya.shape[0] != Xa.shape[0]:
            raise ValueError(f"X has {Xa.shape[0]} rows but y has {ya.shape[0]} entries")
        if not np.all(np.isfinite(ya)):
            raise ValueError("y contains NaN or inf")
        if Xa.shape[0] == 0:
            self._X = self._y = self._L = self._alpha = self._z = None
            return self
        ls = self.lengthscales(Xa.shape[1])
        K = se_kernel(Xa, Xa, ls, self.signal_variance)
        self._L = self._factor(K)
        self._X, self._y = Xa, ya
        self._z = solve_triangular(self._L, ya, lower=True, check_finite=False)
        self._alpha = solve_triangular(self._L, self._z, lower=True, trans="T", check_finite=False)
        return self

    def add_observation(self, x: Any, y: float) -> GaussianProcess:
        """Append one observation, extending the Cholesky factor in O(t^2).

        Equivalent to refitting on all data (up to rounding), but without the
        O(t^3) factorisation."""
        self._cache = {}
        self._version += 1
        if self._X is None:
            return self.fit(np.atleast_2d(np.asarray(x, dtype=float).reshape(1, -1)), [y])
        X0, y0, L0, _alpha0, z0 = self._fitted()
        xa = self._as_inputs(np.asarray(x, dtype=float).reshape(1, -1), "x")
        yv = float(y)
        if not np.isfinite(yv):
            raise ValueError("y must be finite")
        ls = self.lengthscales(xa.shape[1])
        kx = se_kernel(X0, xa, ls, self.signal_variance)[:, 0]
        lrow = solve_triangular(L0, kx, lower=True, check_finite=False)
        diag = self.signal_variance + self.noise_variance + self.jitter - float(lrow @ lrow)
        if diag <= 1e-14 * (self.signal_variance + self.noise_variance):
            # numerically singular: fall back to a refit (adds jitter if needed)
            return self.fit(np.vstack([X0, xa]), np.append(y0, yv))
        t = L0.shape[0]
        L = np.empty((t + 1, t + 1))
        L[:t, :t] = L0
        L[:t, t] = 0.0
        L[t, :t] = lrow
        L[t, t] = np.sqrt(diag)
        self._L = L
        self._X = np.vstack([X0, xa])
        self._y = np.append(y0, yv)
        # forward substitution extends by one entry; one back substitution gives alpha
        self._z = z = np.append(z0, (yv - float(lrow @ z0)) / L[t, t])
        self._alpha = solve_triangular(L, z, lower=True, trans="T", check_finite=False)
        return self

    def _fitted(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """``(X, y, L, alpha, z)`` of a GP with data (:meth:`fit` sets all five together)."""
        X, y, L, alpha, z = self._X, self._y, self._L, self._alpha, self._z
        if X is None or y is None or L is None or alpha is None or z is None:
            raise RuntimeError("the GP has no data yet: call fit() or observe() first")
        return X, y, L, alpha, z

    # ----------------------------------------------------------------- posterior
    def predict(self, Xq: Any) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (13) and standard deviation (15) at ``Xq`` (k, d) or (k,).

        Returns
        -------
        mean, std : ndarray, shape (k,)
        """
        mean, var = self.predict_mean_var(Xq)
        return mean, np.sqrt(var)

    def predict_mean_var(self, Xq: Any) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean (13) and variance (15) at ``Xq`` (k, d) or (k,).

        The variance is clipped at 0 (``predict``'s std is its square root).

        Returns
        -------
        mean, var : ndarray, shape (k,)
        """
        Q = self._as_inputs(Xq, "Xq")
        if self._X is None:
            return np.zeros(Q.shape[0]), np.full(Q.shape[0], self.signal_variance)
        ls = self.lengthscales(Q.shape[1])
        Ks = se_kernel(self._X, Q, ls, self.signal_variance)
        mean = Ks.T @ self._alpha
        V = solve_triangular(self._L, Ks, lower=True, check_finite=False)
        var = self.signal_variance - np.sum(V * V, axis=0)
        return mean, np.clip(var, 0.0, None)

    @property
    def rkhs_norm(self) -> float:
        """RKHS norm of the posterior mean, ``sqrt(alpha^T K_t alpha)`` (noise-free ``K_t``).

        ``mu = sum_j alpha_j k(., x_j)`` lies in the RKHS of ``k``; this norm bounds
        every derivative of ``mu`` through the reproducing property.  Computed directly
        from ``K_t alpha`` (not as ``y^T alpha - sigma^2 |alpha|^2``, which cancels
        badly when ``K_t`` is ill-conditioned).  Cached until the data change.
        """
        if self._X is None:
            return 0.0
        if "rkhs_norm" not in self._cache:
            K = se_kernel(self._X, self._X, self.lengthscales(self._X.shape[1]), self.signal_variance)
            self._cache["rkhs_norm"] = float(np.sqrt(max(float(self._alpha @ (K @ self._alpha)), 0.0)))
        return self._cache["rkhs_norm"]

    def cholesky_inverse(self) -> np.ndarray:
        """``L^{-1}`` (t, t) for the CasADi expressions (cached until the data change)."""
        if self._L is None:
            return np.empty((0, 0))
        if "linv" not in self._cache:
            self._cache["linv"] = solve_triangular(self._L, np.eye(self._L.shape[0]), lower=True)
        return self._cache["linv"]

    def mean(self, x: Any) -> Any:
        """Posterior mean for numpy (shape (...,) for d = 1 or (..., d)) or a CasADi
        column vector ``x`` (d, 1) — one formula for both backends."""
        if self._X is None:
            return 0.0 * x if is_symbolic(x) else np.zeros(np.shape(x)[:-1] if np.ndim(x) > 1 else np.shape(x))
        d = self._X.shape[1]
        ls = self.lengthscales(d)
        if backend_of(x).name == "casadi":
            return casadi_se_mean_var(_column(x, d), self._X, ls, self.signal_variance, self._alpha)[0]
        xa = np.asarray(x, dtype=float)
        pts = xa[..., None] if d == 1 and (xa.ndim == 0 or xa.shape[-1] != 1) else xa
        return numpy_se_mean(pts, self._X, ls, self.signal_variance, self._alpha)

    def casadi_mean_std(self, x: Any, variance_floor: float | None = None) -> tuple[Any, Any]:
        """Posterior mean and std as CasADi expressions of a symbolic ``x`` (d, 1).

        The observations are fixed (embedded as constants).  The std is
        ``sqrt(max(var, floor))`` with ``floor = 1e-12 * signal_variance`` by default so
        that derivatives stay finite at the data points (numpy's :meth:`predict`
        clips at 0; the two differ by at most ``1e-6 * sqrt(signal_variance)``).
        """
        if not is_symbolic(x):
            raise TypeError("casadi_mean_std needs a CasADi SX/MX column vector")
        floor = 1e-12 * self.signal_variance if variance_floor is None else float(variance_floor)
        if self._X is None:
            return 0.0 * x[0], ca.sqrt(self.signal_variance) + 0.0 * x[0]
        d = self._X.shape[1]
        mean, var = casadi_se_mean_var(
            _column(x, d), self._X, self.lengthscales(d), self.signal_variance, self._alpha, self.cholesky_inverse()
        )
        return mean, ca.sqrt(ca.fmax(var, floor))

    def copy(self) -> GaussianProcess:
        """An independent copy (same hyperparameters and data)."""
        other = GaussianProcess(self.lengthscale.copy(), self.signal_variance, self.noise_variance)
        if self._X is not None:
            X, y, L, alpha, z = self._fitted()
            other._X, other._y, other._L, other._alpha, other._z = X.copy(), y.copy(), L.copy(), alpha.copy(), z.copy()
            other.jitter = self.jitter
        other._version = self._version
        return other

    def __repr__(self) -> str:
        return (
            f"GaussianProcess(lengthscale={self.lengthscale.tolist()}, signal_variance={self.signal_variance}, "
            f"noise_variance={self.noise_variance}, t={self.n_observations})"
        )


def _column(x: Any, d: int) -> Any:
    """A CasADi point as a (d, 1) column (a (1, d) row is transposed)."""
    if x.shape == (d, 1):
        return x
    if x.shape == (1, d):
        return x.T
    raise ValueError(f"x must be a CasADi ({d}, 1) column, got shape {x.shape}")
