"""Disturbance bounds for CasADi NLPs that are built ONCE while the GP data change.

The MPC of Secs. 6-7 re-solves the same NLP every step after one new observation per
GP.  Baking the observations into the graph would force a rebuild each step and makes
the graph ``O(t^2)`` per evaluation.  :class:`ParametricBounds` instead tabulates, for
every component ``i``, the posterior mean, std and variance on a uniform grid over the
(projected) ``domain`` and passes the tables as a parameter vector to CasADi's
parametric linear interpolant (``casadi.interpolant(..., "linear", grid, 3)`` called as
``F(s, table)``; mapped over the box samples with ``F.map(K)`` so that the table is
passed once).  :meth:`values` recomputes the tables from the model's CURRENT data
(vectorised, ``O(G t^2)`` for ``G`` grid nodes); the graph never changes.

Per call, the graph holds ``n_samples^d`` interpolant evaluations per component
(independent of the number of observations ``t``).

Bound of one component over the state box ``[lower, upper]`` (GP coordinates ``I``):

1. The box ``[l, u] = [min, max](lower[I], upper[I])`` is clamped into the domain
   ``[a, b]``: ``l^c = clip(l, a, b)``, ``u^c = clip(u, a, b)``; every ``x`` of the box is
   within ``e_j = max(a_j - l_j, u_j - b_j, 0)`` per coordinate of a point ``x^c`` of the
   clamped box (``x^c = clip(x)``).
2. ``method="sound"``: ``n_samples`` nodes per dimension on ``[l^c, u^c]``; at each node
   ``s`` the table interpolants ``F_mu, F_sigma, F_var`` (table spacing ``h``) give

   * ``mu(s) in [F_mu(s) - E_mu(h), F_mu(s) + E_mu(h)]``, ``E_mu(h) = sum_j M_j h_j^2 / 8``;
   * ``sigma(s) <= min(F_sigma(s) + sqrt(sf) |h / l|_2 / 2, sqrt(F_var(s) + m(h)))``,
     ``m(h) = sum_j Mvar_j h_j^2 / 8``; ``sigma^2(s) <= F_var(s) + m(h)``

   (interpolation errors, :mod:`verimpc.gp.cells`; the tables store
   ``var + eps_var`` and ``sqrt(var + eps_var)``).  These node bounds go through
   :func:`verimpc.gp.cells.cell_bounds` (spacing of the samples), giving a bound valid
   on all of the clamped box.
3. Outside the domain: ``mu - b sigma`` is ``(Lip_mu + b sqrt(sf))``-Lipschitz in the
   scaled metric, so the clamped-box bound is widened by
   ``(Lip_mu + b sqrt(sf)) sum_j e_j / l_j``; finally it is clipped by the prior-based
   global bound ``-sup_mu - b sqrt(sf)`` (resp. ``sup_mu + b sqrt(sf)``).  A box wholly
   outside the domain therefore gets a valid (possibly loose) bound.

Hence ``method="sound"`` is guaranteed at every point of every box (``beta >= 0``; a
negative beta acts as 0).  Compared with :func:`interval_bounds` ``(method="sound",
n_points=n_samples)`` on a box inside the domain, the parametric bound is looser by at
most :meth:`ParametricBounds.slack` ``= 2 E_mu(h) + 2 eps_mu + beta max(2 E_s(h),
sqrt(2 m(h)))`` (without smoothing).

``method="sampled"``: the authors' heuristic (min / max of ``F_mu -/+ beta F_sigma`` over
``n_samples`` nodes of the clamped box); NOT guaranteed.

``smooth=tau``: conservative log-sum-exp soft min/max (see :mod:`verimpc.gp.cells`).

Parameter vector layout (``n_params`` entries): for each component ``i`` in order,
``[table_i (3 * prod(G_i)), M_i (d_i), lip_mu_i, sup_mu_i, eps_mu_i]``; ``table_i`` is
interleaved ``(mu, sigma, var)`` per grid node, nodes in Fortran order (first GP input
fastest) -- CasADi's interpolant layout.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np

from ..backend import is_symbolic
from ..boxes import Box
from .cells import Ops, cell_bounds, grid_shape, sample_bounds, unit_grid
from .disturbance import DisturbanceModel, beta_component
from .smoothness import MVAR_FACTOR, data_constants, variance_allowance

__all__ = ["ParametricBounds", "default_resolution"]

_N_CONST = 3  # lip_mu, sup_mu, eps_mu


def default_resolution(d: int) -> int:
    """Table nodes per dimension: 1001 (d = 1), 101 (d = 2), 21 (d >= 3)."""
    return 1001 if d == 1 else 101 if d == 2 else 21


class _Component:
    """Static data of one component's table."""

    def __init__(
        self, index: int, inputs: tuple[int, ...], gp: Any, domain: Box, resolution: Any, n_samples: Any, offset: int
    ) -> None:
        d = len(inputs)
        self.index = index
        self.inputs = inputs
        self.d = d
        self.lo = np.asarray(domain.lower, dtype=float)[list(inputs)]
        self.hi = np.asarray(domain.upper, dtype=float)[list(inputs)]
        if not (np.all(np.isfinite(self.lo)) and np.all(np.isfinite(self.hi))):
            raise ValueError(f"domain must be finite on the coordinates {inputs} used by component {index}")
        if np.any(self.hi <= self.lo):
            raise ValueError(f"domain must have positive width on the coordinates {inputs} used by component {index}")
        self.G = grid_shape(default_resolution(d) if resolution is None else resolution, d, "resolution")
        self.shape = grid_shape(n_samples, d, "n_samples")
        self.axes = [np.linspace(self.lo[j], self.hi[j], self.G[j]) for j in range(d)]
        mesh = np.meshgrid(*self.axes, indexing="ij")
        self.nodes = np.stack([m.ravel(order="F") for m in mesh], axis=1)  # (prod G, d), Fortran order
        self.h = (self.hi - self.lo) / (np.asarray(self.G) - 1.0)
        self.ls = gp._ls(d).astype(float)
        self.sf = float(gp.signal_variance)
        self.Mvar = MVAR_FACTOR * self.sf / self.ls**2
        self.e_s_h = 0.5 * math.sqrt(self.sf) * float(np.linalg.norm(self.h / self.ls))
        self.m_h = float(np.sum(self.Mvar * self.h**2) / 8.0)
        self.n_table = 3 * int(np.prod(self.G))
        self.offset = offset
        self.size = self.n_table + d + _N_CONST
        self.interp = ca.interpolant(f"gp_table_{index}", "linear", self.axes, 3)
        self.unit = unit_grid(self.shape)
        self.K = self.unit.shape[1]
        self.mapped = self.interp.map(self.K)
        self.fn: ca.Function | None = None

    def table_values(self, gp: Any) -> np.ndarray:
        mean, var = gp.predict_mean_var(self.nodes)
        var = var + variance_allowance(gp)
        out = np.empty(self.size)
        out[: self.n_table] = np.column_stack([mean, np.sqrt(var), var]).ravel()
        M, lip_mu, sup_mu, eps_mu = data_constants(gp.rkhs_norm, float(np.sum(np.abs(gp.alpha))), self.sf, self.ls)
        out[self.n_table : self.n_table + self.d] = M
        out[self.n_table + self.d :] = (lip_mu, sup_mu, eps_mu)
        return out


class ParametricBounds:
    """Eq. (25) bounds whose GP data enter as a parameter vector (build once, update by :meth:`values`).

    Parameters
    ----------
    model : DisturbanceModel
        Read at every :meth:`values` call (its GPs may gain observations).
    domain : Box
        Box over the FULL state; only the coordinates used by the GPs matter (finite,
        positive width there).
    resolution : int or sequence, optional
        Table nodes per GP input dimension (default :func:`default_resolution`).
    method : {"sound", "sampled"}
    n_samples : int or sequence
        Box samples per GP input dimension (default 11, the authors' value).
    smooth : float, optional
        Log-sum-exp temperature (conservative soft min/max).

    Attributes
    ----------
    n_params : int
        Length of the parameter vector of :meth:`values`.
    """

    def __init__(
        self,
        model: DisturbanceModel,
        domain: Box,
        resolution: Any = None,
        method: str = "sound",
        n_samples: Any = 11,
        smooth: float | None = None,
    ) -> None:
        if not isinstance(model, DisturbanceModel):
            raise TypeError(f"model must be a DisturbanceModel, got {type(model).__name__}")
        if not isinstance(domain, Box):
            raise TypeError(f"domain must be a Box over the full state, got {type(domain).__name__}")
        if domain.n < model.min_state_dim:
            raise ValueError(
                f"domain has dimension {domain.n} but the model uses state index {model.min_state_dim - 1}"
            )
        if method not in ("sound", "sampled"):
            raise ValueError(f"method must be 'sound' or 'sampled', got {method!r}")
        Ops(False, smooth)  # validates smooth
        self.model = model
        self.domain = domain
        self.method = method
        self.smooth = smooth
        self.n = domain.n
        self.components: list[_Component] = []
        offset = 0
        for i, (gp, idx) in enumerate(zip(model.gps, model.inputs, strict=True)):
            comp = _Component(i, idx, gp, domain, resolution, n_samples, offset)
            self.components.append(comp)
            offset += comp.size
        self.n_params = offset

    @property
    def p(self) -> int:
        """Number of disturbance components."""
        return len(self.components)

    # ------------------------------------------------------------------ data
    def values(self) -> np.ndarray:
        """The parameter vector for the model's current data, shape (n_params,)."""
        for comp, gp in zip(self.components, self.model.gps, strict=True):
            if gp.signal_variance != comp.sf or not np.allclose(gp._ls(comp.d), comp.ls):
                raise ValueError(f"the hyperparameters of GP {comp.index} changed since the tables were built")
        return np.concatenate([c.table_values(gp) for c, gp in zip(self.components, self.model.gps, strict=True)])

    def _check_params(self, params: Any, symbolic: bool) -> Any:
        if symbolic:
            if isinstance(params, (ca.SX, ca.MX, ca.DM)):
                v = ca.vec(params)
                if v.shape[0] != self.n_params:
                    raise ValueError(f"params must have n_params = {self.n_params} entries, got {v.shape[0]}")
                return v
            arr = np.asarray(params, dtype=float).reshape(-1)
            if arr.size != self.n_params:
                raise ValueError(f"params must have n_params = {self.n_params} entries, got {arr.size}")
            return ca.DM(arr)
        arr = np.asarray(params, dtype=float).reshape(-1)
        if arr.size != self.n_params:
            raise ValueError(f"params must have n_params = {self.n_params} entries, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError("params contains NaN or inf")
        return arr

    # ------------------------------------------------------------------ evaluation helpers
    # All helpers take the component-local parameter slice ``P`` (``comp.size`` entries).
    @staticmethod
    def _consts(comp: _Component, P: Any) -> tuple[list, Any, Any, Any]:
        base = comp.n_table
        M = [P[base + j] for j in range(comp.d)]
        return M, P[base + comp.d], P[base + comp.d + 1], P[base + comp.d + 2]

    @staticmethod
    def _interp(comp: _Component, S: Any, P: Any, symbolic: bool) -> tuple[Any, Any, Any]:
        """Table interpolation at the columns of ``S`` (d, K): (mu, sigma, var) vectors (K,)."""
        table = P[: comp.n_table]
        if symbolic:
            K = S.shape[1]
            fn = comp.mapped if K == comp.K else comp.interp.map(K)
            out = fn(S, table)
            return out[0, :].T, out[1, :].T, out[2, :].T
        vals = np.reshape(np.asarray(table), (3,) + tuple(comp.G), order="F")
        res = _multilinear(comp.axes, vals, np.asarray(S, dtype=float))
        return res[0], res[1], res[2]

    def _component_bounds(
        self, comp: _Component, lo_s: Any, hi_s: Any, P: Any, b_lo: Any, b_hi: Any, symbolic: bool
    ) -> tuple[Any, Any]:
        """Bounds of one component over the GP-input box with corners ``lo_s``, ``hi_s`` (d,)."""
        ops = Ops(symbolic, self.smooth)
        d = comp.d
        if symbolic:
            lo, hi = ca.fmin(lo_s, hi_s), ca.fmax(lo_s, hi_s)
            a, b = ca.DM(comp.lo), ca.DM(comp.hi)
            clo, chi = ca.fmin(ca.fmax(lo, a), b), ca.fmin(ca.fmax(hi, a), b)
            excess = ca.fmax(ca.fmax(a - lo, hi - b), 0.0)
            S = ca.repmat(clo, 1, comp.K) + ca.repmat(chi - clo, 1, comp.K) * ca.DM(comp.unit)
        else:
            lo, hi = np.minimum(lo_s, hi_s), np.maximum(lo_s, hi_s)
            clo, chi = np.clip(lo, comp.lo, comp.hi), np.clip(hi, comp.lo, comp.hi)
            excess = np.maximum(np.maximum(comp.lo - lo, hi - comp.hi), 0.0)
            S = clo[:, None] + (chi - clo)[:, None] * comp.unit
        mu, sig, var = self._interp(comp, S, P, symbolic)
        if self.method == "sampled":
            return sample_bounds(ops, mu, sig, b_lo, b_hi)
        M, lip_mu, sup_mu, eps_mu = self._consts(comp, P)
        e_mu_h = 0.0
        for j in range(d):
            e_mu_h = e_mu_h + M[j] * (comp.h[j] ** 2 / 8.0)
        var_hi = var + comp.m_h
        sig_hi = ops.fmin(sig + comp.e_s_h, ops.sqrt(var_hi))
        delta = [(chi[j] - clo[j]) / (comp.shape[j] - 1) for j in range(d)]
        w_lo, w_hi = cell_bounds(
            ops,
            comp.shape,
            mu - e_mu_h - eps_mu,
            mu + e_mu_h + eps_mu,
            sig_hi,
            var_hi,
            delta,
            M,
            comp.Mvar,
            comp.ls,
            comp.sf,
            b_lo,
            b_hi,
        )
        bl, bh = ops.fmax(b_lo, 0.0), ops.fmax(b_hi, 0.0)
        sq = math.sqrt(comp.sf)
        dist = 0.0
        for j in range(d):
            dist = dist + excess[j] / comp.ls[j]
        w_lo = ops.max2_down(w_lo - (lip_mu + bl * sq) * dist, -sup_mu - eps_mu - bl * sq)
        w_hi = ops.min2_up(w_hi + (lip_mu + bh * sq) * dist, sup_mu + eps_mu + bh * sq)
        return w_lo, w_hi

    def _casadi_component(self, comp: _Component) -> ca.Function:
        """``(lo[d], hi[d], P[size], beta_lo, beta_hi) -> (w_lo, w_hi)`` of one component, built
        once: every symbolic :meth:`bounds` call adds ONE call node per component (cheap to
        build, the table is passed by reference in MX and copied once per call in SX)."""
        if comp.fn is None:
            lo, hi = ca.SX.sym("lo", comp.d), ca.SX.sym("hi", comp.d)
            P = ca.SX.sym("P", comp.size)
            bl, bh = ca.SX.sym("beta_lo"), ca.SX.sym("beta_hi")
            wl, wh = self._component_bounds(comp, lo, hi, P, bl, bh, True)
            comp.fn = ca.Function(
                f"gp_bounds_{comp.index}",
                [lo, hi, P, bl, bh],
                [wl, wh],
                ["lo", "hi", "P", "beta_lo", "beta_hi"],
                ["w_lo", "w_hi"],
                {"never_inline": True},
            )
        return comp.fn

    # ------------------------------------------------------------------ public evaluation
    def bounds(self, lower: Any, upper: Any, params: Any, beta_lo: Any = 3.0, beta_hi: Any = None) -> tuple[Any, Any]:
        """Eq. (25) bounds ``(w_lo, w_hi)`` over the full-state box ``[lower, upper]``.

        Parameters
        ----------
        lower, upper : CasADi (n, 1) or array_like (n,)
        params : CasADi (n_params, 1) or array_like (n_params,)
            From :meth:`values` (numeric) or a CasADi parameter symbol.
        beta_lo, beta_hi : scalar or length-p vector (CasADi or numeric)

        Returns
        -------
        w_lo, w_hi : CasADi (p, 1) if any argument is symbolic, else ndarray (p,)
        """
        if beta_hi is None:
            beta_hi = beta_lo
        symbolic = is_symbolic(lower, upper, params, beta_lo, beta_hi)
        if symbolic:
            lower = _column(lower, self.n, "lower")
            upper = _column(upper, self.n, "upper")
        else:
            lower = _vector(lower, self.n, "lower")
            upper = _vector(upper, self.n, "upper")
        params = self._check_params(params, symbolic)
        los, his = [], []
        for comp in self.components:
            b_lo = beta_component(beta_lo, comp.index, self.p, "beta_lo")
            b_hi = beta_component(beta_hi, comp.index, self.p, "beta_hi")
            if not symbolic:
                b_lo, b_hi = float(b_lo), float(b_hi)
                if not (math.isfinite(b_lo) and math.isfinite(b_hi)):
                    raise ValueError("beta_lo and beta_hi must be finite")
            idx = list(comp.inputs)
            P = params[comp.offset : comp.offset + comp.size]
            if symbolic:
                wl, wh = self._casadi_component(comp)(lower[idx], upper[idx], P, b_lo, b_hi)
            else:
                wl, wh = self._component_bounds(comp, lower[idx], upper[idx], P, b_lo, b_hi, False)
            los.append(wl)
            his.append(wh)
        if symbolic:
            return ca.vertcat(*los), ca.vertcat(*his)
        return np.array([float(v) for v in los]), np.array([float(v) for v in his])

    def mean_std(self, i: int, s: Any, params: Any) -> tuple[Any, Any]:
        """Table-interpolated posterior mean and std of component ``i`` at GP input ``s``.

        ``s`` (d_i,) or CasADi (d_i, 1) is clamped into the domain first.  The std is
        the interpolated ``sqrt(var + eps_var)`` (piecewise linear; used by exploration
        costs such as eq. (49)).

        Returns
        -------
        mu, sigma : floats or CasADi scalars
        """
        if not 0 <= int(i) < self.p:
            raise ValueError(f"i must be in [0, {self.p}), got {i!r}")
        comp = self.components[int(i)]
        symbolic = is_symbolic(s, params)
        params = self._check_params(params, symbolic)
        if symbolic:
            sv = _column(s, comp.d, "s")
            sv = ca.fmin(ca.fmax(sv, ca.DM(comp.lo)), ca.DM(comp.hi))
            out = comp.interp(sv, params[comp.offset : comp.offset + comp.n_table])
            return out[0], out[1]
        sv = np.clip(_vector(s, comp.d, "s"), comp.lo, comp.hi)
        mu, sig, _ = self._interp(comp, sv[:, None], params[comp.offset : comp.offset + comp.size], False)
        return float(mu[0]), float(sig[0])

    def slack(self, beta: float, params: Any | None = None) -> np.ndarray:
        """Documented looseness vs. ``interval_bounds(method="sound", n_points=n_samples)``
        on boxes inside the domain (no smoothing), per component, shape (p,):
        ``2 E_mu(h) + 2 eps_mu + beta max(2 E_s(h), sqrt(2 m(h)))``."""
        params = self.values() if params is None else self._check_params(params, False)
        out = np.empty(self.p)
        b = max(float(beta), 0.0)
        for comp in self.components:
            M, _, _, eps_mu = self._consts(comp, params[comp.offset : comp.offset + comp.size])
            e_mu_h = float(np.sum(np.asarray(M) * comp.h**2) / 8.0)
            out[comp.index] = 2 * e_mu_h + 2 * eps_mu + b * max(2 * comp.e_s_h, math.sqrt(2 * comp.m_h))
        return out

    def function(self, symbolic: str = "SX", name: str = "gp_bounds") -> ca.Function:
        """``casadi.Function (lower[n], upper[n], params[n_params], beta_lo[p], beta_hi[p]) -> (w_lo[p], w_hi[p])``."""
        sym = {"SX": ca.SX, "MX": ca.MX}.get(symbolic)
        if sym is None:
            raise ValueError(f"symbolic must be 'SX' or 'MX', got {symbolic!r}")
        lo, hi = sym.sym("lower", self.n), sym.sym("upper", self.n)
        par = sym.sym("params", self.n_params)
        bl, bh = sym.sym("beta_lo", self.p), sym.sym("beta_hi", self.p)
        wl, wh = self.bounds(lo, hi, par, bl, bh)
        return ca.Function(
            name, [lo, hi, par, bl, bh], [wl, wh], ["lower", "upper", "params", "beta_lo", "beta_hi"], ["w_lo", "w_hi"]
        )

    def tube_bounds(self, n_beta: int = 1) -> tuple[Callable[[Any, Any, Any], tuple[Any, Any]], int]:
        """A ``(lower, upper, params) -> (w_lo, w_hi)`` callable for ``embedding_tube_function``.

        The tube's parameter vector is ``[values() (n_params), beta_lo (n_beta), beta_hi (n_beta)]``
        with ``n_beta`` 1 (shared) or p (per component).

        Returns
        -------
        callable, int
            The callable and the total parameter length ``n_params + 2 n_beta``.
        """
        if n_beta not in (1, self.p):
            raise ValueError(f"n_beta must be 1 or p = {self.p}, got {n_beta!r}")
        N = self.n_params

        def w_bounds(lower: Any, upper: Any, params: Any) -> tuple[Any, Any]:
            return self.bounds(lower, upper, params[:N], params[N : N + n_beta], params[N + n_beta : N + 2 * n_beta])

        return w_bounds, N + 2 * n_beta


def _multilinear(axes: list[np.ndarray], vals: np.ndarray, S: np.ndarray) -> np.ndarray:
    """Multilinear interpolation of ``vals`` (m, G_1, ..., G_d) at the columns of ``S`` (d, K)
    (points inside the grid), shape (m, K)."""
    d, K = S.shape
    idx = []
    frac = []
    for j in range(d):
        ax = axes[j]
        k = np.clip(np.searchsorted(ax, S[j], side="right") - 1, 0, ax.size - 2)
        idx.append(k)
        frac.append(np.clip((S[j] - ax[k]) / (ax[k + 1] - ax[k]), 0.0, 1.0))
    out = np.zeros((vals.shape[0], K))
    for corner in range(2**d):
        w = np.ones(K)
        sel = [slice(None)]
        for j in range(d):
            bit = (corner >> j) & 1
            w = w * (frac[j] if bit else 1.0 - frac[j])
            sel.append(idx[j] + bit)
        out += w * vals[tuple(sel)]
    return out


def _column(x: Any, n: int, name: str) -> Any:
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        v = x if x.shape[1] == 1 else x.T
        if v.shape != (n, 1):
            raise ValueError(f"{name} must be a ({n}, 1) CasADi vector, got shape {x.shape}")
        return v
    return ca.DM(_vector(x, n, name))


def _vector(x: Any, n: int, name: str) -> np.ndarray:
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.size != n:
        raise ValueError(f"{name} must have {n} entries, got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite")
    return arr
