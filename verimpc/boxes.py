"""Hyperrectangles and the southeast order (Sec. 3 of the paper).

A :class:`Box` is the paper's ``[x, y] = {z : x <= z <= y}``; ``Box.from_embedding(a)``
is ``[[a]]`` for ``a = (x, y)`` in ``R^{2n}``.  :func:`se_leq` is the southeast order,
for which eq. (1) holds: for ordered pairs ``(x, x') <=_SE (y, y')`` iff
``[y, y'] ⊆ [x, x']``.
"""

from __future__ import annotations

from typing import Any

import numpy as np

__all__ = ["Box", "se_leq", "as_vector", "checked_coordinates"]


def as_vector(value: Any, name: str, *, size: int | None = None, allow_inf: bool = False) -> np.ndarray:
    """Convert ``value`` to a float64 1-D array, raising a ``ValueError`` that names
    ``name`` for a wrong shape, an empty vector, NaN, or (unless ``allow_inf``) ±inf."""
    try:
        arr = np.array(value, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a numeric vector, got {type(value).__name__}") from exc
    if arr.ndim == 0:
        arr = arr.reshape(1)
    if arr.ndim != 1:
        raise ValueError(f"{name} must be a 1-D vector, got an array of shape {arr.shape}")
    if arr.size == 0:
        raise ValueError(f"{name} must not be empty")
    if size is not None and arr.size != size:
        raise ValueError(f"{name} must have length {size}, got {arr.size}")
    if np.isnan(arr).any():
        raise ValueError(f"{name} contains NaN at index {int(np.flatnonzero(np.isnan(arr))[0])}")
    if not allow_inf and np.isinf(arr).any():
        raise ValueError(f"{name} contains ±inf at index {int(np.flatnonzero(np.isinf(arr))[0])}")
    return arr


class Box:
    """An immutable closed hyperrectangle ``[lower, upper]`` in ``R^n``.

    Parameters
    ----------
    lower, upper : array_like, shape (n,)
        Corners with ``lower <= upper`` componentwise.
    allow_inf : bool, default False
        Permit infinite bounds (an unbounded side).  ``sample`` and ``center``
        then refuse to work on the unbounded components.

    Raises
    ------
    ValueError
        For mismatched lengths, empty input, NaN, ±inf (unless allowed) or
        ``lower > upper`` in any component (the message names the component).
    """

    __slots__ = ("_lower", "_upper")
    _lower: np.ndarray
    _upper: np.ndarray

    def __init__(self, lower: Any, upper: Any, *, allow_inf: bool = False) -> None:
        lo = as_vector(lower, "lower", allow_inf=allow_inf)
        hi = as_vector(upper, "upper", allow_inf=allow_inf)
        if lo.shape != hi.shape:
            raise ValueError(f"lower and upper must have the same length, got {lo.size} and {hi.size}")
        bad = np.flatnonzero(lo > hi)
        if bad.size:
            i = int(bad[0])
            raise ValueError(
                f"inverted box: lower[{i}] = {lo[i]!r} > upper[{i}] = {hi[i]!r} "
                "(lower must be <= upper in every component)"
            )
        lo.setflags(write=False)
        hi.setflags(write=False)
        object.__setattr__(self, "_lower", lo)
        object.__setattr__(self, "_upper", hi)

    def __setattr__(self, name: str, value: Any) -> None:  # immutability
        raise AttributeError("Box is immutable")

    def __reduce__(self):  # pickling and copying (immutable slots need an explicit recipe)
        return (_rebuild_box, (self._lower.copy(), self._upper.copy()))

    # ------------------------------------------------------------------ basic data
    @property
    def lower(self) -> np.ndarray:
        """Lower corner, shape (n,) (read-only)."""
        return self._lower

    @property
    def upper(self) -> np.ndarray:
        """Upper corner, shape (n,) (read-only)."""
        return self._upper

    @property
    def n(self) -> int:
        """Dimension of the box."""
        return int(self._lower.size)

    def __len__(self) -> int:
        return self.n

    @property
    def center(self) -> np.ndarray:
        """Centre ``(lower + upper) / 2``, shape (n,)."""
        return 0.5 * (self._lower + self._upper)

    @property
    def width(self) -> np.ndarray:
        """Edge lengths ``upper - lower``, shape (n,)."""
        return self._upper - self._lower

    def __repr__(self) -> str:
        return f"Box(lower={self._lower.tolist()}, upper={self._upper.tolist()})"

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Box):
            return NotImplemented
        return bool(np.array_equal(self._lower, other._lower) and np.array_equal(self._upper, other._upper))

    def __hash__(self) -> int:
        return hash((self._lower.tobytes(), self._upper.tobytes()))

    # ------------------------------------------------------------------ predicates
    def _check_other(self, other: Box, name: str) -> None:
        if not isinstance(other, Box):
            raise TypeError(f"{name} must be a Box, got {type(other).__name__}")
        if other.n != self.n:
            raise ValueError(f"{name} has dimension {other.n}, expected {self.n}")

    def contains(self, point: Any, tol: float = 0.0) -> bool:
        """True if ``point`` (shape (n,)) lies in the closed box enlarged by ``tol``.
        A batch of points (shape (k, n)) gives a boolean array of shape (k,)."""
        p = np.asarray(point, dtype=float)
        if p.shape[-1:] != (self.n,):
            raise ValueError(f"point must have last dimension {self.n}, got shape {p.shape}")
        inside = np.all((p >= self._lower - tol) & (p <= self._upper + tol), axis=-1)
        return bool(inside) if inside.ndim == 0 else inside

    def contains_box(self, other: Box, tol: float = 0.0) -> bool:
        """True if ``other ⊆ self`` (closed boxes, enlarged by ``tol``)."""
        self._check_other(other, "other")
        return bool(np.all(other._lower >= self._lower - tol) and np.all(other._upper <= self._upper + tol))

    def intersects(self, other: Box) -> bool:
        """True if the closed boxes share a point (a shared face counts)."""
        self._check_other(other, "other")
        return bool(np.all(self._lower <= other._upper) and np.all(other._lower <= self._upper))

    # ------------------------------------------------------------------ constructions
    def sample(self, rng: np.random.Generator | int | None, k: int) -> np.ndarray:
        """``k`` points drawn uniformly from the whole box, shape (k, n).

        ``rng`` is a ``numpy.random.Generator`` or a seed."""
        if not isinstance(k, (int, np.integer)) or k < 0:
            raise ValueError(f"k must be a non-negative integer, got {k!r}")
        if not np.all(np.isfinite(self.width)):
            raise ValueError("cannot sample an unbounded box")
        gen = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        return self._lower + gen.random((int(k), self.n)) * self.width

    def vertices(self) -> np.ndarray:
        """All ``2**n`` corners, shape (2**n, n)."""
        idx = (np.arange(2**self.n)[:, None] >> np.arange(self.n)[None, :]) & 1
        return np.where(idx == 1, self._upper, self._lower)

    def inflate(self, amount: Any) -> Box:
        """The box enlarged by ``amount`` (scalar or shape (n,)) on every side."""
        a = np.broadcast_to(np.asarray(amount, dtype=float), (self.n,))
        return Box(self._lower - a, self._upper + a, allow_inf=True)

    def hull(self, other: Box) -> Box:
        """Smallest box containing both."""
        self._check_other(other, "other")
        return Box(np.minimum(self._lower, other._lower), np.maximum(self._upper, other._upper), allow_inf=True)

    def project(self, indices: Any) -> Box:
        """The box of the coordinates ``indices``."""
        idx = np.asarray(indices, dtype=int)
        return Box(self._lower[idx], self._upper[idx], allow_inf=True)

    @classmethod
    def from_point(cls, point: Any, radius: Any = 0.0) -> Box:
        """The box ``point ± radius``."""
        p = as_vector(point, "point")
        rad = as_vector(radius, "radius")
        if rad.size not in (1, p.size):
            raise ValueError(f"radius must be a scalar or have length {p.size}, got {rad.size}")
        r = np.broadcast_to(rad, p.shape)
        if np.any(r < 0):
            raise ValueError("radius must be non-negative")
        return cls(p - r, p + r)

    @classmethod
    def from_embedding(cls, a: Any) -> Box:
        """The paper's ``[[a]]``: for ``a = (x, y)`` in ``R^{2n}`` the box ``[x, y]``."""
        vec = as_vector(a, "a", allow_inf=True)
        if vec.size % 2:
            raise ValueError(f"a must have even length 2n, got {vec.size}")
        n = vec.size // 2
        return cls(vec[:n], vec[n:], allow_inf=True)

    def to_embedding(self) -> np.ndarray:
        """The embedding vector ``(lower, upper)`` in ``R^{2n}``, shape (2n,)."""
        return np.concatenate([self._lower, self._upper])


def _rebuild_box(lower: np.ndarray, upper: np.ndarray) -> Box:
    return Box(lower, upper, allow_inf=True)


def se_leq(a: Any, b: Any) -> bool | np.ndarray:
    """Southeast order on ``R^{2n}`` (Sec. 3): ``(x, x') <=_SE (y, y')`` iff
    ``x <= y`` and ``y' <= x'`` componentwise.

    Parameters
    ----------
    a, b : array_like, shape (..., 2n)
        Embedding vectors (batched along leading axes).

    Returns
    -------
    bool or ndarray of bool, shape (...)
    """
    av = np.asarray(a, dtype=float)
    bv = np.asarray(b, dtype=float)
    if av.shape[-1] != bv.shape[-1]:
        raise ValueError(f"a and b must have the same last dimension, got {av.shape} and {bv.shape}")
    if av.shape[-1] % 2:
        raise ValueError(f"embedding vectors must have even length 2n, got {av.shape[-1]}")
    n = av.shape[-1] // 2
    res = np.all(av[..., :n] <= bv[..., :n], axis=-1) & np.all(bv[..., n:] <= av[..., n:], axis=-1)
    return bool(res) if np.ndim(res) == 0 else res


def checked_coordinates(box: Box, reference: Box | None = None) -> np.ndarray:
    """Coordinates along which an unsafe box actually restricts the state.

    A coordinate whose interval is unbounded (or, given ``reference``, covers the
    reference box's extent there) can never separate a tube box from it; dropping it
    keeps the avoidance constraints small (the authors check only positions).

    Returns
    -------
    ndarray of int
        The indices, ascending.
    """
    lo, hi = box.lower, box.upper
    keep = np.isfinite(lo) | np.isfinite(hi)
    if reference is not None:
        keep &= ~((lo <= reference.lower) & (hi >= reference.upper))
    return np.flatnonzero(keep)
