"""A smooth, cheap, parameterised surrogate of the GP posterior for NLPs built once.

Inside an Ipopt problem the disturbance bounds are evaluated at a few dozen points
per solve and differentiated twice, while the GP data change at every step.  Exact GP
formulas cost O(t) (mean) and O(t^2) (variance) per point; tabulated interpolants are
piecewise linear (kinks that stall Newton steps) and expensive to differentiate with
the table as an input.  :class:`GPSurrogate` instead represents, for every disturbance
component with GP input ``s`` (1-D or 2-D),

    mu(s)      ≈ sum_q a_q exp(-|s - c_q|^2 / (2 l^2))            (centres spaced 0.6 l)
    sigma^2(s) ≈ sf - sum_q b_q exp(-|s - c'_q|^2 / l^2)           (centres spaced 0.6 l/√2)

— the posterior mean is a sum of kernel translates of width ``l`` and the variance
reduction a sum of products of two of them (width ``l/√2``), so both are spanned to
near machine precision by grid translates.  The coefficients are a fixed linear map
(ridge least squares on a fit grid, precomputed once) of the exact posterior on that
grid, recomputed in numpy before each solve; the largest fit residuals on a twice
denser check grid, times a safety factor, are added as margins ``e_mu``, ``e_var``.
Uniform centres make every basis vector cost one exponential and a running product.

The surrogate is C-infinity (smooth for Ipopt) and conservative up to the fit margins
on the domain.  It is a *planning model*: plans are certified afterwards with the
sound bounds of :mod:`verimpc.gp` (:func:`verimpc.mpc.verify_plan`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import casadi as ca
import numpy as np

from ..backend import backend_of
from ..boxes import Box
from ..gp import DisturbanceModel, component_domains, smoothness_constants

__all__ = ["GPSurrogate"]

_FLOOR = 1e-10


class _Basis1D:
    """Uniform Gaussian translates ``exp(-(s - c_q)^2 / (2 w^2))`` on one axis."""

    def __init__(self, lo: float, hi: float, width: float, spacing: float, pad: float) -> None:
        n_half = int(math.ceil((0.5 * (hi - lo) + pad) / spacing))
        self.mid = 0.5 * (lo + hi)
        self.q = np.arange(-n_half, n_half + 1)
        self.centres = self.mid + self.q * spacing
        self.width = float(width)
        self.spacing = float(spacing)
        self.g = np.exp(-0.5 * (self.q * spacing / width) ** 2)
        # beyond this distance from the middle every basis value is below exp(-32): the
        # input is clamped there, which keeps the running products finite (no 0 * inf)
        self.reach = 0.5 * (hi - lo) + pad + 8.0 * width

    @property
    def size(self) -> int:
        return int(self.q.size)

    def matrix(self, s: np.ndarray) -> np.ndarray:
        """Basis values at points ``s`` (k,), shape (k, size)."""
        return np.exp(-0.5 * ((s[:, None] - self.centres[None, :]) / self.width) ** 2)

    def symbolic(self, s: Any) -> list:
        """Basis values at a scalar (numpy/float or CasADi): one exp and running products."""
        B = backend_of(s)
        d = B.minimum(B.maximum(s - self.mid, -self.reach), self.reach)
        base = B.exp(-0.5 * (d / self.width) ** 2)
        r = B.exp(d * self.spacing / self.width**2)
        rinv = B.exp(-d * self.spacing / self.width**2)
        n_half = (self.size - 1) // 2
        up, down = [base], [base]
        for _ in range(n_half):
            up.append(up[-1] * r)
            down.append(down[-1] * rinv)
        vals = down[:0:-1] + up  # q = -n_half .. n_half
        return [v * gq for v, gq in zip(vals, self.g, strict=True)]


class _Kronecker:
    """The design matrix ``kron(M0, M1)`` of a tensor grid (points ``(i0, i1)`` in row-major
    order, as :meth:`_Component._grid`) and a tensor basis (features ``(q0, q1)``, as
    :meth:`_Component._design`), applied without forming it:
    ``kron(M0, M1) @ a = vec(M0 @ A @ M1^T)`` with ``A = a.reshape(q0, q1)``."""

    def __init__(self, mats: Sequence[np.ndarray]) -> None:
        self.M0, self.M1 = (np.asarray(m, dtype=float) for m in mats)

    def __matmul__(self, a: np.ndarray) -> np.ndarray:
        A = np.asarray(a, dtype=float).reshape(self.M0.shape[1], self.M1.shape[1])
        return (self.M0 @ A @ self.M1.T).reshape(-1)


class _KroneckerRidge:
    """``(Phi^T Phi + lam I)^{-1} Phi^T`` for ``Phi = kron(F0, F1)`` (see :meth:`_Component._ridge`,
    the same ``lam = 1e-10 trace(G) / size``), applied through the eigen-decompositions of
    the per-axis Gram matrices ``G_k = F_k^T F_k = V_k diag(l_k) V_k^T``:
    ``(G0 x G1 + lam I)^{-1} = (V0 x V1) diag(1 / (l0 x l1 + lam)) (V0 x V1)^T``."""

    def __init__(self, mats: Sequence[np.ndarray]) -> None:
        self.F0, self.F1 = (np.asarray(m, dtype=float) for m in mats)
        G0, G1 = self.F0.T @ self.F0, self.F1.T @ self.F1
        lam = 1e-10 * np.trace(G0) * np.trace(G1) / (G0.shape[0] * G1.shape[0])
        l0, self.V0 = np.linalg.eigh(G0)
        l1, self.V1 = np.linalg.eigh(G1)
        # (G_k is positive semi-definite; round-off may leave eigenvalues of about -1e-16 |G_k|)
        self.scale = 1.0 / (np.outer(np.maximum(l0, 0.0), np.maximum(l1, 0.0)) + lam)

    def __matmul__(self, y: np.ndarray) -> np.ndarray:
        Y = np.asarray(y, dtype=float).reshape(self.F0.shape[0], self.F1.shape[0])
        Z = self.V0.T @ (self.F0.T @ Y @ self.F1) @ self.V1
        return (self.V0 @ (Z * self.scale) @ self.V1.T).reshape(-1)


class _Component:
    def __init__(
        self, model: DisturbanceModel, i: int, domain: Box, spacing: float, pad: float, fit_step: float, safety: float
    ) -> None:
        gp = model.gps[i]
        self.gp = gp
        self.idx = model.inputs[i]
        self.d = len(self.idx)
        if self.d not in (1, 2):
            raise ValueError(f"GPSurrogate supports 1-D and 2-D GP inputs, component {i} has {self.d}")
        self.ls = gp.lengthscales(self.d)
        self.sf = gp.signal_variance
        lo, hi = domain.lower, domain.upper  # the component's own box (GP input coordinates)
        self.mean_basis = [
            _Basis1D(lo[k], hi[k], self.ls[k], spacing * self.ls[k], pad * self.ls[k]) for k in range(self.d)
        ]
        self.var_basis = [
            _Basis1D(lo[k], hi[k], self.ls[k] / math.sqrt(2.0), spacing * self.ls[k] / math.sqrt(2.0), pad * self.ls[k])
            for k in range(self.d)
        ]
        axes = [
            np.linspace(lo[k], hi[k], max(8, int(math.ceil((hi[k] - lo[k]) / (fit_step * self.ls[k]))) + 1))
            for k in range(self.d)
        ]
        check_axes = [np.linspace(a[0], a[-1], 2 * a.size - 1) for a in axes]
        self.fit_points = self._grid(axes)
        self.check_points = self._grid(check_axes)
        if self.d == 1:
            Phi_m = self._design(self.mean_basis, self.fit_points)
            Phi_v = self._design(self.var_basis, self.fit_points)
            self.P_mean: Any = self._ridge(Phi_m)
            self.P_var: Any = self._ridge(Phi_v)
            self.C_mean: Any = self._design(self.mean_basis, self.check_points)
            self.C_var: Any = self._design(self.var_basis, self.check_points)
        else:
            # 2-D: the grids and the bases are tensor products, so every design matrix is a
            # Kronecker product of two per-axis ones and the fit never forms them (icy
            # vehicle: 14,161 x 529 check matrices, 60 MB, read at every refit)
            self.P_mean = _KroneckerRidge([b.matrix(a) for b, a in zip(self.mean_basis, axes, strict=True)])
            self.P_var = _KroneckerRidge([b.matrix(a) for b, a in zip(self.var_basis, axes, strict=True)])
            self.C_mean = _Kronecker([b.matrix(a) for b, a in zip(self.mean_basis, check_axes, strict=True)])
            self.C_var = _Kronecker([b.matrix(a) for b, a in zip(self.var_basis, check_axes, strict=True)])
        self.n_mean = int(np.prod([b.size for b in self.mean_basis]))
        self.n_var = int(np.prod([b.size for b in self.var_basis]))
        self.safety = float(safety)
        # layout: [a (n_mean), b (n_var), e_mu, e_var, M_1..M_d]
        self.n_params = self.n_mean + self.n_var + 2 + self.d
        #: (gp, gp.data_version, values) of the last fit: the goal, nominal and explore
        #: solves of one control period read the same data (the reference to ``gp`` keeps
        #: its identity from being reused by another object)
        self._cached: tuple | None = None

    @staticmethod
    def _grid(axes: Sequence[np.ndarray]) -> np.ndarray:
        mesh = np.meshgrid(*axes, indexing="ij")
        return np.stack([m.reshape(-1) for m in mesh], axis=1)

    @staticmethod
    def _design(basis: Sequence[_Basis1D], pts: np.ndarray) -> np.ndarray:
        mats = [b.matrix(pts[:, k]) for k, b in enumerate(basis)]
        if len(mats) == 1:
            return mats[0]
        return (mats[0][:, :, None] * mats[1][:, None, :]).reshape(pts.shape[0], -1)

    @staticmethod
    def _ridge(Phi: np.ndarray) -> np.ndarray:
        G = Phi.T @ Phi
        lam = 1e-10 * np.trace(G) / G.shape[0]
        return np.linalg.solve(G + lam * np.eye(G.shape[0]), Phi.T)

    def values(self) -> np.ndarray:
        """The coefficients and margins for the GP's current data (recomputed only when
        its data changed, ``gp.data_version``, or another GP was bound; the hyperparameters
        are those the surrogate's bases were built on, see :meth:`GPSurrogate.rebind`)."""
        gp = self.gp
        hit = self._cached
        if hit is not None and hit[0] is gp and hit[1] == gp.data_version:
            return hit[2].copy()
        version = gp.data_version
        out = self._fit(gp)
        self._cached = (gp, version, out)
        return out.copy()

    def _fit(self, gp: Any) -> np.ndarray:
        mu, sd = gp.predict(self.fit_points)
        red = self.sf - sd**2
        a = self.P_mean @ mu
        b = self.P_var @ red
        mu_c, sd_c = gp.predict(self.check_points)
        e_mu = self.safety * float(np.max(np.abs(self.C_mean @ a - mu_c))) + 1e-9
        e_var = self.safety * float(np.max(np.abs(self.C_var @ b - (self.sf - sd_c**2)))) + 1e-9
        const = smoothness_constants(gp, d=self.d)
        return np.concatenate([a, b, [e_mu, e_var], const.M])

    # --------------------------------------------------------------- evaluation
    def _features(self, basis: Sequence[_Basis1D], s: Sequence[Any]) -> list:
        f0 = basis[0].symbolic(s[0])
        if self.d == 1:
            return f0
        f1 = basis[1].symbolic(s[1])
        return [u * v for u in f0 for v in f1]

    def split(self, params: Any) -> tuple:
        a = params[: self.n_mean]
        b = params[self.n_mean : self.n_mean + self.n_var]
        rest = self.n_mean + self.n_var
        return a, b, params[rest], params[rest + 1], [params[rest + 2 + k] for k in range(self.d)]

    @staticmethod
    def _dot(feats: list, coef: Any) -> Any:
        total = 0.0
        for k, f in enumerate(feats):
            total = total + f * coef[k]
        return total

    def mean_var(self, s: Sequence[Any], params: Any) -> tuple[Any, Any]:
        a, b, _e_mu, _e_var, _M = self.split(params)
        if self.d == 2 and isinstance(params, ca.SX):
            # symbolic 2-D: CasADi's matrix operations instead of some 2,500 Python-level
            # SX operations per point (icy vehicle: about 1 s of each controller build),
            # in the cheaper order f0^T (A f1) (see _sx_dot)
            return self._sx_dot(self.mean_basis, s, a), self.sf - self._sx_dot(self.var_basis, s, b)
        mu = self._dot(self._features(self.mean_basis, s), a)
        var = self.sf - self._dot(self._features(self.var_basis, s), b)
        return mu, var

    @staticmethod
    def _sx_dot(basis: Sequence[_Basis1D], s: Sequence[Any], coef: ca.SX) -> ca.SX:
        """``sum_{q0, q1} f0[q0] f1[q1] coef[q0 n1 + q1]``, symbolic: the function
        :meth:`_dot` computes on the tensor features of :meth:`_features` (row-major:
        ``q0`` outer, ``q1`` inner), evaluated as ``f0^T (A f1)``.

        That is ``n0 n1 + n0`` multiply-adds instead of the ``n0 n1`` products
        ``f0[q0] f1[q1]`` and their weighted sum, and smaller derivatives.  The points
        of a grid that share ``y`` share ``A f1(y)`` too, once the function's common
        subexpressions are eliminated (``cse``), as on the disturbance pinning's sample
        grid.  On the icy vehicle (17 x 17 and 23 x 23 bases):

        - the pinning falls from 23,612 to 7,141 nodes, its Jacobian from 99,773 to
          22,031 and its Hessian from 252,822 to 42,696;
        - the nominal seed's RK4 gap block falls from 5,808 to 4,720 nodes, its Jacobian
          from 66,009 to 40,101 and its Hessian from 191,564 to 99,254;
        - the explore cost's Hessian falls from 101,334 to 40,338.

        The sums run in another order, so the values agree with :meth:`_dot` up to
        round-off."""
        f0 = ca.vertcat(*basis[0].symbolic(s[0]))
        f1 = ca.vertcat(*basis[1].symbolic(s[1]))
        A = ca.reshape(coef, basis[1].size, basis[0].size).T  # A[q0, q1] = coef[q0 n1 + q1]
        return ca.dot(f0, ca.mtimes(A, f1))


class GPSurrogate:
    """Parameterised smooth surrogate of a :class:`~verimpc.gp.DisturbanceModel` (an
    *implicit* disturbance provider for :class:`~verimpc.mpc.ReachMPC`).

    Parameters
    ----------
    model : DisturbanceModel
        Read (not copied): :meth:`values` uses its current data.
    domain : Box or sequence of Box
        One Box per component in its GP input coordinates, or a state box projected onto
        every component's inputs (bounded there); the fit is exact-to-margin there.
    spacing : float
        Centre spacing in lengthscales of each basis' own width (0.6: fit residuals of
        about 1e-4 in the mean and 1e-2 in the std for the boat).
    pad : float
        Centres extend this many lengthscales beyond the domain.
    fit_step : float
        Fit-grid step in lengthscales.
    safety : float
        Factor on the measured fit residuals.
    n_samples : int
        Sample points per axis of a hull in :meth:`sample_bounds`.
    gap_margin : float
        Factor on the between-sample margin of :meth:`sample_bounds` (1: the rigorous
        curvature/Lipschitz margin; 0: samples only, like the authors' bound — the
        certificate still uses sound bounds).

    Notes
    -----
    An :class:`~verimpc.mpc.providers.ImplicitProvider`: ``p``, ``inputs``, ``n_params``,
    ``values()``, ``sample_bounds(i, lo_s, hi_s, params, beta_lo, beta_hi)``,
    ``mean_std(i, s, params)``.
    """

    def __init__(
        self,
        model: DisturbanceModel,
        domain: Box | Sequence[Box],
        *,
        spacing: float = 0.6,
        pad: float = 1.0,
        fit_step: float = 0.125,
        safety: float = 1.5,
        n_samples: int = 5,
        gap_margin: float = 1.0,
    ) -> None:
        if not isinstance(model, DisturbanceModel):
            raise TypeError("model must be a DisturbanceModel")
        domains = component_domains(model.inputs, domain)
        if n_samples < 2:
            raise ValueError("n_samples must be at least 2")
        self.model = model
        self.p = model.p
        self.inputs = list(model.inputs)
        self.n_samples = int(n_samples)
        if not gap_margin >= 0:
            raise ValueError(f"gap_margin must be non-negative, got {gap_margin!r}")
        self.gap_margin = float(gap_margin)
        self.components = [_Component(model, i, domains[i], spacing, pad, fit_step, safety) for i in range(model.p)]
        self.offsets = np.cumsum([0] + [c.n_params for c in self.components])
        self.n_params = int(self.offsets[-1])

    def rebind(self, model: DisturbanceModel) -> None:
        """Read ``model`` from now on (a new run with the same structure: the same
        inputs and GP hyperparameters), so an NLP built on this surrogate is reused."""
        if not isinstance(model, DisturbanceModel) or model.p != self.p or list(model.inputs) != self.inputs:
            raise ValueError("the new model must have the same components and inputs")
        for comp, gp in zip(self.components, model.gps, strict=True):
            same = np.allclose(gp.lengthscales(comp.d), comp.ls) and np.isclose(gp.signal_variance, comp.sf)
            if not same:
                raise ValueError("the new model's GP hyperparameters differ from the surrogate's")
            comp.gp = gp
        self.model = model

    def values(self) -> np.ndarray:
        """Current coefficients and margins, shape (n_params,)."""
        return np.concatenate([c.values() for c in self.components])

    def _params(self, i: int, params: Any) -> Any:
        return params[int(self.offsets[i]) : int(self.offsets[i + 1])]

    def mean_std(self, i: int, s: Any, params: Any) -> tuple[Any, Any]:
        """Surrogate mean and std of component ``i`` at the GP input ``s`` (scalar, or a
        length-2 sequence for 2-D inputs)."""
        comp = self.components[i]
        pts = [s] if comp.d == 1 else [s[0], s[1]]
        mu, var = comp.mean_var(pts, self._params(i, params))
        B = backend_of(mu, var)
        return mu, B.sqrt(B.maximum(var, _FLOOR))

    def sample_bounds(
        self, i: int, lo_s: Sequence[Any], hi_s: Sequence[Any], params: Any, beta_lo: Any, beta_hi: Any
    ) -> tuple[list, list]:
        """Conservative values of ``mu - beta_lo sigma`` (lower) and ``mu + beta_hi sigma``
        (upper) at a grid of ``n_samples`` points per axis of the box ``[lo_s, hi_s]`` in
        component ``i``'s input space.  Each value includes the fit margins and the
        between-sample margin ``sum_k M_k D_k^2 / 8 + beta sqrt(sf) |D / l| / 2``
        (``D`` the sample spacing; see :mod:`verimpc.gp.smoothness`), so the minimum
        of the lower values bounds the lower function on the whole box (up to the fit
        margins)."""
        comp = self.components[i]
        prm = self._params(i, params)
        _a, _b, e_mu, e_var, M = comp.split(prm)
        K = self.n_samples
        axes = []
        spacing = []
        for k in range(comp.d):
            step = (hi_s[k] - lo_s[k]) / (K - 1)
            spacing.append(step)
            axes.append([lo_s[k] + step * j for j in range(K)])
        curv = 0.0
        scaled_sq = 0.0
        for k in range(comp.d):
            curv = curv + M[k] * spacing[k] ** 2 / 8.0
            scaled_sq = scaled_sq + (spacing[k] / comp.ls[k]) ** 2
        B = backend_of(scaled_sq, beta_lo, beta_hi)
        # |D / l|_2 (smoothed by 1e-6 in 2-D so the derivative stays finite at D = 0)
        gap = spacing[0] / comp.ls[0] if comp.d == 1 else B.sqrt(scaled_sq + 1e-12)
        lip = math.sqrt(comp.sf) * 0.5 * gap * self.gap_margin
        curv = curv * self.gap_margin
        lows, highs = [], []
        points = [[x] for x in axes[0]] if comp.d == 1 else [[x, y] for x in axes[0] for y in axes[1]]
        for pt in points:
            mu, var = comp.mean_var(pt, prm)
            sd = B.sqrt(B.maximum(var + e_var, _FLOOR))
            lows.append(mu - e_mu - beta_lo * sd - curv - beta_lo * lip)
            highs.append(mu + e_mu + beta_hi * sd + curv + beta_hi * lip)
        return lows, highs
