"""One GP per disturbance component: the bounding functions of eqs. (10)-(12) and (25).

:class:`DisturbanceModel` couples ``p`` :class:`GaussianProcess` objects with the state
coordinates each component depends on (boat: ``g_x(x)`` -> state index 2, ``g_y(y)`` ->
index 3; multirotor: ``g_1(z), g_2(z)`` -> index 2; a 2-D field ``g(X, Y)`` -> a pair of
indices).  It provides

* ``observe`` / ``predict`` on full states;
* ``bounds(lower, upper, beta_lo, beta_hi)`` -- eq. (25): for the state box
  ``[lower, upper]`` the pair ``(gamma_lo, gamma_hi)`` of every component, with
  ``gamma_lo`` built from ``mu - beta_lo sigma`` and ``gamma_hi`` from
  ``mu + beta_hi sigma`` (numpy or CasADi, data baked in);
* ``w_bounds(...)`` -- the callable ``(lower, upper) -> (w_lo, w_hi)`` that
  :func:`verimpc.reach.embedding_tube` expects (the embedding system (11)); with
  ``method="sound"`` and ``domain=`` it runs on the cached tables of ``tabulated(domain)``
  (:class:`~verimpc.gp.tabulated.TabulatedBounds`, O(1) per box);
* ``parametric(domain, ...)`` -- a :class:`~verimpc.gp.parametric.ParametricBounds` whose
  CasADi graph is built once while the data change every step (tables as parameters).
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from typing import Any

import casadi as ca
import numpy as np

from ..backend import is_symbolic
from ..boxes import Box
from .intervals import interval_bounds
from .posterior import GaussianProcess

__all__ = ["DisturbanceModel", "beta_component"]


def beta_component(beta: Any, i: int, p: int, name: str) -> Any:
    """Entry ``i`` of a multiplier given as a scalar or a length-``p`` vector (numpy or CasADi)."""
    if isinstance(beta, (ca.SX, ca.MX, ca.DM)):
        if beta.numel() == 1:
            return beta if not isinstance(beta, ca.DM) else float(beta)
        if beta.numel() != p:
            raise ValueError(f"{name} must be a scalar or have {p} entries, got shape {beta.shape}")
        v = ca.vec(beta)[i]
        return float(v) if isinstance(v, ca.DM) else v
    arr = np.asarray(beta, dtype=float)
    if arr.ndim == 0 or arr.size == 1:
        return float(arr.reshape(-1)[0])
    if arr.size != p:
        raise ValueError(f"{name} must be a scalar or have {p} entries, got shape {arr.shape}")
    return float(arr.reshape(-1)[i])


class DisturbanceModel:
    """``p`` independent GP disturbance components on (subsets of) the state.

    Parameters
    ----------
    gps : sequence of GaussianProcess, length p
    inputs : sequence of int or tuple of int, length p
        State coordinates of each component's GP input (``inputs[i]`` has ``d_i``
        entries, matching the GP's input dimension).
    names : sequence of str, optional

    Attributes
    ----------
    gps : list of GaussianProcess
    inputs : list of tuple of int
    names : list of str
    """

    def __init__(self, gps: Sequence[GaussianProcess], inputs: Sequence[Any], names: Sequence[str] | None = None):
        gps = list(gps)
        if not gps:
            raise ValueError("gps must contain at least one GaussianProcess")
        for i, g in enumerate(gps):
            if not isinstance(g, GaussianProcess):
                raise TypeError(f"gps[{i}] must be a GaussianProcess, got {type(g).__name__}")
        inputs = list(inputs)
        if len(inputs) != len(gps):
            raise ValueError(f"inputs must have one entry per GP ({len(gps)}), got {len(inputs)}")
        norm = []
        for i, idx in enumerate(inputs):
            tup = (idx,) if isinstance(idx, (int, np.integer)) else tuple(idx)
            if not tup or any(isinstance(j, bool) or not isinstance(j, (int, np.integer)) or j < 0 for j in tup):
                raise ValueError(f"inputs[{i}] must be a non-empty tuple of non-negative state indices, got {idx!r}")
            if len(set(tup)) != len(tup):
                raise ValueError(f"inputs[{i}] repeats a state index: {idx!r}")
            d_gp = (
                gps[i].input_dim
                if gps[i].input_dim is not None
                else (gps[i].lengthscale.size if gps[i].lengthscale.size > 1 else None)
            )
            if d_gp is not None and d_gp != len(tup):
                raise ValueError(f"inputs[{i}] has {len(tup)} indices but gps[{i}] has input dimension {d_gp}")
            norm.append(tuple(int(j) for j in tup))
        if names is None:
            names = [f"w{i}" for i in range(len(gps))]
        names = list(names)
        if len(names) != len(gps):
            raise ValueError(f"names must have {len(gps)} entries, got {len(names)}")
        self.gps = gps
        self.inputs = norm
        self.names = [str(n) for n in names]
        self._tabulated: dict = {}  # TabulatedBounds per (domain, options), see tabulated()

    # ------------------------------------------------------------------ basics
    @property
    def p(self) -> int:
        """Number of disturbance components."""
        return len(self.gps)

    @property
    def min_state_dim(self) -> int:
        """Smallest state dimension compatible with ``inputs``."""
        return 1 + max(max(t) for t in self.inputs)

    def _state(self, x: Any, name: str) -> np.ndarray:
        arr = np.asarray(x, dtype=float).reshape(-1)
        if arr.size < self.min_state_dim:
            raise ValueError(f"{name} must have at least {self.min_state_dim} entries, got {arr.size}")
        if not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} contains NaN or inf")
        return arr

    def observe(self, x_state: Any, w: Any) -> DisturbanceModel:
        """Add one observation per component: ``(x_state[inputs[i]], w[i])``.

        Parameters
        ----------
        x_state : array_like, shape (n,)
        w : array_like, shape (p,)
        """
        x = self._state(x_state, "x_state")
        wv = np.asarray(w, dtype=float).reshape(-1)
        if wv.size != self.p:
            raise ValueError(f"w must have p = {self.p} entries, got {wv.size}")
        if not np.all(np.isfinite(wv)):
            raise ValueError("w contains NaN or inf")
        for gp, idx, wi in zip(self.gps, self.inputs, wv, strict=True):
            gp.add_observation(x[list(idx)], float(wi))
        return self

    def predict(self, states: Any) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and std of every component at states ``(k, n)``.

        Returns
        -------
        mean, std : ndarray, shape (k, p)
        """
        S = np.asarray(states, dtype=float)
        if S.ndim == 1:
            S = S[None, :]
        if S.ndim != 2 or S.shape[1] < self.min_state_dim:
            raise ValueError(f"states must have shape (k, n) with n >= {self.min_state_dim}, got {np.shape(states)}")
        mean = np.empty((S.shape[0], self.p))
        std = np.empty((S.shape[0], self.p))
        for i, (gp, idx) in enumerate(zip(self.gps, self.inputs, strict=True)):
            mean[:, i], std[:, i] = gp.predict(S[:, list(idx)])
        return mean, std

    # ------------------------------------------------------------------ bounds
    def bounds(
        self, lower: Any, upper: Any, beta_lo: Any = 3.0, beta_hi: Any = None, method: str = "sound", **options: Any
    ) -> tuple[Any, Any]:
        """Eq. (25): ``(w_lo, w_hi)`` over the state box ``[lower, upper]``.

        Parameters
        ----------
        lower, upper : array_like (n,) or CasADi (n, 1)
            Full-state corners (ordered per coordinate by min / max).
        beta_lo, beta_hi : scalar or length-p vector (numpy or CasADi)
            Multipliers of the lower and the upper bound (``beta_hi`` defaults to
            ``beta_lo``).
        method : {"sound", "sampled", "paper"}
            See :func:`verimpc.gp.interval_bounds`.
        **options
            Passed to :func:`interval_bounds` (``n_points``, ``smooth``, ``t``, ``tau``, ...).
            For ``method="paper"`` a ``domain`` Box over the FULL state is projected onto
            each component's input coordinates.

        Returns
        -------
        w_lo, w_hi : ndarray (p,) or CasADi (p, 1)
        """
        if beta_hi is None:
            beta_hi = beta_lo
        symbolic = is_symbolic(lower, upper, beta_lo, beta_hi)
        los, his = [], []
        for i, (gp, idx) in enumerate(zip(self.gps, self.inputs, strict=True)):
            if symbolic:
                lo_c = _pick(lower, idx, "lower")
                hi_c = _pick(upper, idx, "upper")
            else:
                lo_c = self._state(lower, "lower")[list(idx)]
                hi_c = self._state(upper, "upper")[list(idx)]
            b_lo = beta_component(beta_lo, i, self.p, "beta_lo")
            b_hi = beta_component(beta_hi, i, self.p, "beta_hi")
            opts = options
            dom = options.get("domain")
            if isinstance(dom, Box) and dom.n >= self.min_state_dim and dom.n != len(idx):
                opts = dict(options, domain=Box(dom.lower[list(idx)], dom.upper[list(idx)]))
            wl, wh = interval_bounds(gp, lo_c, hi_c, (b_lo, b_hi), method, **opts)
            los.append(wl)
            his.append(wh)
        if symbolic:
            return ca.vertcat(*los), ca.vertcat(*his)
        return np.array(los, dtype=float), np.array(his, dtype=float)

    def w_bounds(
        self,
        beta: Any = 3.0,
        method: str = "sound",
        beta_lo: Any = None,
        beta_hi: Any = None,
        domain: Box | None = None,
        **options: Any,
    ) -> Callable[[Any, Any], tuple[Any, Any]]:
        """The callable ``(lower, upper) -> (w_lo, w_hi)`` for ``embedding_tube`` (eq. 11).

        ``beta_lo``/``beta_hi`` default to ``beta``.  The callable works on numpy and on
        CasADi corners; it reads the model's data at call time (numpy) or at graph
        construction time (CasADi, data baked in).

        With ``method="sound"`` and a ``domain`` (Box over the FULL state), numpy corners
        are answered by the cached :class:`~verimpc.gp.tabulated.TabulatedBounds` of
        :meth:`tabulated` (same guarantee, ``O(1)`` per box; rebuilt automatically when the
        data change); ``options`` may then hold its ``spacing``, ``max_nodes``,
        ``outside`` and ``range_query``.  CasADi corners still take the
        :func:`interval_bounds` path.  Without a domain the behaviour is unchanged.
        """
        b_lo = beta if beta_lo is None else beta_lo
        b_hi = beta if beta_hi is None else beta_hi
        if method == "sound" and domain is not None:
            tab_keys = {"spacing", "max_nodes", "outside", "range_query"}
            unknown = set(options) - tab_keys
            if unknown:
                raise TypeError(
                    f"w_bounds(method='sound', domain=...) does not accept {sorted(unknown)}; "
                    f"expected any of {sorted(tab_keys)}"
                )
            table = self.tabulated(domain, **options)
            fast = table.w_bounds(beta_lo=b_lo, beta_hi=b_hi)

            def w_bounds_tab(lower: Any, upper: Any) -> tuple[Any, Any]:
                if is_symbolic(lower, upper) or isinstance(lower, ca.DM) or isinstance(upper, ca.DM):
                    return self.bounds(lower, upper, b_lo, b_hi, "sound")
                return fast(lower, upper)

            return w_bounds_tab
        if domain is not None:
            options = dict(options, domain=domain)

        def w_bounds(lower: Any, upper: Any) -> tuple[Any, Any]:
            return self.bounds(lower, upper, b_lo, b_hi, method, **options)

        return w_bounds

    def tabulated(self, domain: Box, spacing: float | None = None, **options: Any) -> TabulatedBounds:  # noqa: F821
        """The cached :class:`~verimpc.gp.tabulated.TabulatedBounds` of this model on ``domain``.

        One object per (domain, spacing, options); its tables follow the GPs' data
        versions, so the cache never serves stale bounds."""
        from .tabulated import TabulatedBounds

        if not isinstance(domain, Box):
            raise TypeError(f"domain must be a Box over the full state, got {type(domain).__name__}")
        cache = self.__dict__.setdefault("_tabulated", {})
        key = (domain.lower.tobytes(), domain.upper.tobytes(), spacing, tuple(sorted(options.items())))
        table = cache.get(key)
        if table is None:
            if len(cache) >= 8:
                cache.clear()
            table = cache[key] = TabulatedBounds(self, domain, spacing, **options)
        return table

    def parametric(
        self,
        domain: Any,
        resolution: Any = None,
        method: str = "sound",
        n_samples: Any = 11,
        smooth: float | None = None,
    ) -> ParametricBounds:  # noqa: F821
        """Tabulated bounds for NLPs built once (see :class:`~verimpc.gp.parametric.ParametricBounds`)."""
        from .parametric import ParametricBounds

        return ParametricBounds(self, domain, resolution=resolution, method=method, n_samples=n_samples, smooth=smooth)

    def __getstate__(self) -> dict:
        # pickles (joblib workers) do not carry the cached tables; they are rebuilt lazily
        state = self.__dict__.copy()
        state["_tabulated"] = {}
        return state

    def copy(self) -> DisturbanceModel:
        """An independent copy (the GPs are copied)."""
        return DisturbanceModel([g.copy() for g in self.gps], list(self.inputs), list(self.names))

    def __repr__(self) -> str:
        triples = zip(self.names, self.inputs, self.gps, strict=True)
        parts = ", ".join(f"{n}{idx}:t={g.n_observations}" for n, idx, g in triples)
        return f"DisturbanceModel({parts})"


def _pick(x: Any, idx: tuple[int, ...], name: str) -> Any:
    """Entries ``idx`` of a CasADi column (or numpy vector) as a CasADi column."""
    if isinstance(x, (ca.SX, ca.MX, ca.DM)):
        v = x if x.shape[1] == 1 else x.T
        if v.shape[0] <= max(idx):
            raise ValueError(f"{name} has {v.shape[0]} entries, need index {max(idx)}")
        return v[list(idx)]
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.size <= max(idx):
        raise ValueError(f"{name} has {arr.size} entries, need index {max(idx)}")
    return ca.DM(arr[list(idx)])
