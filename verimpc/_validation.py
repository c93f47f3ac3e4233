"""Argument normalisers shared by the GP bound engines and the scalar study.

Each raises a ``TypeError`` / ``ValueError`` that names the argument and what was expected.

* numbers: :func:`finite_float`;
* confidence multipliers: :func:`split_beta`, :func:`beta_component`, :func:`beta_list`;
* box corners: :func:`corner_vector` (one GP input, numpy or CasADi),
  :func:`corner_list` (a full state as floats), :func:`pick_entries` (state entries as a
  CasADi column).
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np

__all__ = ["finite_float", "split_beta", "beta_component", "beta_list", "corner_vector", "corner_list", "pick_entries"]

_CASADI = (ca.SX, ca.MX, ca.DM)


def finite_float(value: Any, name: str, expected: str = "a number") -> float:
    """``float(value)``; ``TypeError`` if it is not ``expected``, ``ValueError`` if not finite."""
    try:
        out = float(value)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be {expected}, got {value!r}") from exc
    if not math.isfinite(out):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return out


def split_beta(beta: Any) -> tuple[Any, Any]:
    """``(beta_lo, beta_hi)`` from a scalar (both) or a pair."""
    if isinstance(beta, (tuple, list)):
        if len(beta) != 2:
            raise ValueError(f"beta must be a scalar or a pair (beta_lo, beta_hi), got {beta!r}")
        return beta[0], beta[1]
    return beta, beta


def beta_component(beta: Any, i: int, p: int, name: str) -> Any:
    """Entry ``i`` of a multiplier given as a scalar or a length-``p`` vector (numpy or CasADi)."""
    if isinstance(beta, _CASADI):
        if beta.numel() == 1:
            return beta if not isinstance(beta, ca.DM) else float(beta)
        if beta.numel() != p:
            raise ValueError(f"{name} must be a scalar or have {p} entries, got shape {beta.shape}")
        v = ca.vec(beta)[i]
        return float(v) if isinstance(v, ca.DM) else v
    try:
        arr = np.asarray(beta, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a number or a vector of {p} numbers, got {type(beta).__name__}") from exc
    if arr.ndim == 0 or arr.size == 1:
        return float(arr.reshape(-1)[0])
    if arr.size != p:
        raise ValueError(f"{name} must be a scalar or have {p} entries, got shape {arr.shape}")
    return float(arr.reshape(-1)[i])


def beta_list(beta: Any, p: int, name: str) -> list[float]:
    """A numeric multiplier (scalar or length ``p``) as ``p`` finite floats."""
    try:
        arr = (
            np.asarray(beta, dtype=float).reshape(-1) if not isinstance(beta, (int, float)) else np.array([beta], float)
        )
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a number or a vector of {p} numbers, got {type(beta).__name__}") from exc
    if arr.size == 1:
        arr = np.full(p, float(arr[0]))
    if arr.size != p:
        raise ValueError(f"{name} must be a scalar or have {p} entries, got shape {np.shape(beta)}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {beta!r}")
    return [float(v) for v in arr]


def _float_vector(value: Any, name: str, d: int) -> np.ndarray:
    try:
        return np.asarray(value, dtype=float).reshape(-1)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric vector of length {d}, got {type(value).__name__}") from exc


def corner_vector(value: Any, d: int, name: str, symbolic: bool) -> Any:
    """A box corner in a GP's input space: a finite numpy ``(d,)`` vector, or (``symbolic``)
    a CasADi ``(d, 1)`` column."""
    if symbolic:
        if isinstance(value, _CASADI):
            v = value if value.shape[1] == 1 else value.T
            if v.shape != (d, 1):
                raise ValueError(f"{name} must be a ({d}, 1) CasADi vector, got shape {value.shape}")
            return v
        arr = _float_vector(value, name, d)
        if arr.size != d or not np.all(np.isfinite(arr)):
            raise ValueError(f"{name} must be a finite vector of length {d}")
        return ca.DM(arr)
    arr = _float_vector(value, name, d)
    if arr.size != d:
        raise ValueError(f"{name} must have {d} entries (the GP input dimension), got {arr.size}")
    if not np.all(np.isfinite(arr)):
        raise ValueError(f"{name} must be finite, got {value!r}")
    return arr


def corner_list(x: Any, n_min: int, name: str) -> list[float]:
    """A full-state corner as a list of floats (at least ``n_min`` entries; a vector, or a
    (1, n) / (n, 1) array)."""
    if not isinstance(x, np.ndarray):
        try:
            x = np.asarray(x, dtype=float)
        except (TypeError, ValueError) as exc:
            raise TypeError(f"{name} must be a numeric vector, got {type(x).__name__}") from exc
    if x.ndim > 2 or (x.ndim == 2 and min(x.shape) != 1):
        raise ValueError(f"{name} must be a vector, got shape {x.shape}")
    v = x.reshape(-1).tolist() if x.dtype == float else x.astype(float).reshape(-1).tolist()
    if len(v) < n_min:
        raise ValueError(f"{name} must have at least {n_min} entries, got {len(v)}")
    return v


def pick_entries(x: Any, idx: tuple[int, ...], name: str) -> Any:
    """Entries ``idx`` of a CasADi column (or numpy vector) as a CasADi column."""
    if isinstance(x, _CASADI):
        v = x if x.shape[1] == 1 else x.T
        if v.shape[0] <= max(idx):
            raise ValueError(f"{name} has {v.shape[0]} entries, need index {max(idx)}")
        return v[list(idx)]
    arr = np.asarray(x, dtype=float).reshape(-1)
    if arr.size <= max(idx):
        raise ValueError(f"{name} has {arr.size} entries, need index {max(idx)}")
    return ca.DM(arr[list(idx)])
