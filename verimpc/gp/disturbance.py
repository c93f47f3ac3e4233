"""One GP per disturbance component: the data behind eqs. (10)-(12) and (25).

:class:`DisturbanceModel` couples ``p`` :class:`GaussianProcess` objects with the state
coordinates each component depends on (boat: ``g_x(x)`` -> state index 2, ``g_y(y)`` ->
index 3; multirotor: ``g_1(z), g_2(z)`` -> index 2; a 2-D field ``g(X, Y)`` -> a pair of
indices).  It is data plus ``observe`` / ``predict`` on full states; the box bounds of
eq. (25) built on it live in :mod:`verimpc.gp.bounds` (:func:`verimpc.gp.sound_bounds`).
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from ..boxes import Box
from .posterior import GaussianProcess

__all__ = ["DisturbanceModel", "component_domains"]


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
        if isinstance(gps, (str, bytes)) or not hasattr(gps, "__iter__"):
            raise TypeError(f"gps must be a sequence of GaussianProcess, got {type(gps).__name__}")
        gps = list(gps)
        if not gps:
            raise ValueError("gps must contain at least one GaussianProcess")
        for i, g in enumerate(gps):
            if not isinstance(g, GaussianProcess):
                raise TypeError(f"gps[{i}] must be a GaussianProcess, got {type(g).__name__}")
        if isinstance(inputs, (str, bytes)) or not hasattr(inputs, "__iter__"):
            raise TypeError(f"inputs must be a sequence of state indices or index tuples, got {type(inputs).__name__}")
        inputs = list(inputs)
        if len(inputs) != len(gps):
            raise ValueError(f"inputs must have one entry per GP ({len(gps)}), got {len(inputs)}")
        norm = []
        for i, idx in enumerate(inputs):
            try:
                tup = (idx,) if isinstance(idx, (int, np.integer)) else tuple(idx)
            except TypeError as exc:
                raise ValueError(f"inputs[{i}] must be a state index or a tuple of them, got {idx!r}") from exc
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

    # ------------------------------------------------------------------ basics
    @property
    def p(self) -> int:
        """Number of disturbance components."""
        return len(self.gps)

    @property
    def min_state_dim(self) -> int:
        """Smallest state dimension compatible with ``inputs``."""
        return 1 + max(max(t) for t in self.inputs)

    def check_state(self, x: Any, name: str) -> np.ndarray:
        """A full state (at least :attr:`min_state_dim` finite entries) as a float vector."""
        try:
            arr = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name} must be a numeric vector, got {type(x).__name__}") from exc
        if arr.ndim > 2 or (arr.ndim == 2 and min(arr.shape) != 1):
            raise ValueError(f"{name} must be a vector, got shape {arr.shape}")
        arr = arr.reshape(-1)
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
        x = self.check_state(x_state, "x_state")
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

    def copy(self) -> DisturbanceModel:
        """An independent copy (the GPs are copied)."""
        return DisturbanceModel([g.copy() for g in self.gps], list(self.inputs), list(self.names))

    def __repr__(self) -> str:
        triples = zip(self.names, self.inputs, self.gps, strict=True)
        parts = ", ".join(f"{n}{idx}:t={g.n_observations}" for n, idx, g in triples)
        return f"DisturbanceModel({parts})"


def component_domains(inputs: Sequence[Sequence[int]], domain: Any) -> list[Box]:
    """Per-component domains in each GP's own input coordinates.

    Parameters
    ----------
    inputs : sequence of index tuples, length p
        State coordinates of each component's GP input (``DisturbanceModel.inputs``).
    domain : Box or sequence of Box
        Either one Box per component in its GP input coordinates (``domain[i].n ==
        len(inputs[i])``), or a Box over the full state, which is projected onto every
        component's inputs.

    Returns
    -------
    list of Box, length p
        Finite boxes of positive width (``ValueError`` otherwise, naming the component).
    """
    p = len(inputs)
    if isinstance(domain, Box):
        need = 1 + max(max(t) for t in inputs)
        if domain.n < need:
            raise ValueError(f"domain has dimension {domain.n} but the model uses state index {need - 1}")
        doms = [Box(domain.lower[list(idx)], domain.upper[list(idx)], allow_inf=True) for idx in inputs]
    elif isinstance(domain, (list, tuple)) and all(isinstance(b, Box) for b in domain):
        if len(domain) != p:
            raise ValueError(f"domain needs one Box per disturbance component ({p}), got {len(domain)}")
        doms = list(domain)
    else:
        raise TypeError(
            f"domain must be a Box over the full state or a sequence of {p} Boxes (one per component), "
            f"got {type(domain).__name__}"
        )
    for i, (idx, dom) in enumerate(zip(inputs, doms, strict=True)):
        if dom.n != len(idx):
            raise ValueError(f"domain of component {i} has dimension {dom.n}, its GP input has {len(idx)}")
        if not (np.all(np.isfinite(dom.lower)) and np.all(np.isfinite(dom.upper))):
            raise ValueError(f"domain must be finite on the coordinates {idx} used by component {i}")
        if np.any(dom.upper <= dom.lower):
            raise ValueError(f"domain must have positive width on the coordinates {idx} used by component {i}")
    return doms
