"""Building blocks of the certification coordinates of the case studies' safety
controllers (:mod:`verimpc.models.boat_station`, :mod:`verimpc.models.wind_hover`).

* :class:`GaussianSum`: the posterior mean of a 1-D SE-kernel GP and its derivative,
  written with backend operations (so a controller can feed it forward);
* :class:`RangeTable`: sound ranges of a smooth scalar function over intervals;
* :func:`dead_zone`: ``a - sat(a)`` in a form whose natural interval is exact;
* :class:`ModeEmbedding`: the embedding of a closed loop that is linear (and
  contracting) where its inputs do not saturate and exactly nonlinear elsewhere: on every
  box it intersects the decompositions of the exact forms and, when an interval
  enclosure of the input demands over the box stays inside the input box, the linear
  form (valid there);
* :class:`MapEnclosure`: outer enclosures of a map over batches of boxes (natural
  interval evaluation by :func:`verimpc.auto.mixed_monotone`, with the map's argument
  passed as the "disturbance", which varies over the whole box).

Why the mode switch keeps a decomposition monotone: each candidate is a decomposition
valid on the boxes where it is used, and the linear form's validity condition holds on
every sub-box of a box where it holds; so on a smaller box at least the same candidates
are used, and the maximum of the lower (minimum of the upper) bounds can only tighten.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from typing import Any

import numpy as np

from ..backend import backend_of
from ..system import MixedMonotoneSystem

__all__ = [
    "GaussianSum",
    "RangeTable",
    "gaussian_sum_tables",
    "dead_zone",
    "ModeEmbedding",
    "MapEnclosure",
    "joint_embedding",
]


def joint_embedding(system: MixedMonotoneSystem) -> Callable[..., Any]:
    """The system's joint embedding ``(x, xh, u, w, wh) -> (low, high)`` (systems built by
    :func:`verimpc.auto.mixed_monotone` always have one)."""
    emb = system.embedding
    if emb is None:
        raise ValueError(f"{system.name} has no joint embedding")
    return emb


class GaussianSum:
    """``m(s) = sum_i c_i exp(-(s - s_i)^2 / (2 l^2))`` on one input, with ``m'(s)``:
    the posterior mean of a 1-D SE-kernel GP (``c = sf * alpha``, eq. 13).

    Parameters
    ----------
    centers, weights : array_like (k,)
    lengthscale : float

    Attributes
    ----------
    bounds : (float, float, float, float)
        ``sup`` of ``|m|``, ``|m'|``, ``|m''|`` and of the third derivative over the real line
        (``max |u e^{-u^2/2}| = e^{-1/2}``, ``max |(u^2 - 1) e^{-u^2/2}| = 1``,
        ``max |(3u - u^3) e^{-u^2/2}| < 1.3801``).
    """

    def __init__(self, centers: Any, weights: Any, lengthscale: float) -> None:
        self.centers = np.asarray(centers, dtype=float).reshape(-1)
        self.weights = np.asarray(weights, dtype=float).reshape(-1)
        if self.centers.shape != self.weights.shape:
            raise ValueError("centers and weights must have the same length")
        if not (np.all(np.isfinite(self.centers)) and np.all(np.isfinite(self.weights))):
            raise ValueError("centers and weights must be finite")
        self.lengthscale = float(lengthscale)
        if not (math.isfinite(self.lengthscale) and self.lengthscale > 0):
            raise ValueError(f"lengthscale must be positive, got {lengthscale!r}")
        total = float(np.sum(np.abs(self.weights)))
        ls = self.lengthscale
        # max |k-th derivative of e^{-u^2/2}|: 1, e^{-1/2}, 1 and 1.3801 (at u = 0.742)
        self.bounds = (total, total * math.exp(-0.5) / ls, total / ls**2, 1.3801 * total / ls**3)

    @classmethod
    def from_gp(cls, gp: Any) -> GaussianSum:
        """The posterior mean of a fitted 1-D :class:`~verimpc.gp.GaussianProcess`."""
        if gp.n_observations == 0:
            return cls([0.0], [0.0], float(gp.lengthscale[0]))
        if gp.X.shape[1] != 1:
            raise ValueError("GaussianSum needs a GP on one input")
        return cls(gp.X[:, 0], gp.alpha * gp.signal_variance, float(gp.lengthscale[0]))

    def __call__(self, B: Any, s: Any) -> tuple[Any, Any]:
        """``(m(s), m'(s))`` on backend ``B``."""
        val = 0.0 * s
        der = 0.0 * s
        inv = 1.0 / self.lengthscale**2
        for c, w in zip(self.centers.tolist(), self.weights.tolist(), strict=True):
            d = s - c
            e = w * B.exp(-0.5 * inv * d * d)
            val = val + e
            der = der - inv * d * e
        return val, der

    def second(self, B: Any, s: Any) -> Any:
        """The second derivative ``m''(s)`` on backend ``B``."""
        out = 0.0 * s
        inv = 1.0 / self.lengthscale**2
        for c, w in zip(self.centers.tolist(), self.weights.tolist(), strict=True):
            d = s - c
            out = out + w * (inv * inv * d * d - inv) * B.exp(-0.5 * inv * d * d)
        return out

    def value(self, s: float) -> tuple[float, float]:
        """``(m(s), m'(s))`` for a float."""
        v, d = self(backend_of(0.0), float(s))
        return float(v), float(d)

    def describe(self) -> dict:
        return {"centers": self.centers.tolist(), "weights": self.weights.tolist(), "lengthscale": self.lengthscale}


class RangeTable:
    """Sound range of a smooth scalar function over intervals of ``[a, b]``.

    Node values on a uniform grid (spacing ``h``) are widened by ``L h / 2`` (``L`` a
    bound of ``|f'|``: every point of a grid cell is within ``h/2`` of a node) and by
    ``1e-12 (1 + |f|)`` for their floating-point round-off; a query interval is rounded
    out to the grid and answered by a sparse table (``O(1)``, vectorised over rows).
    Outside ``[a, b]`` the global bound ``-/+ sup`` is returned.

    Parameters
    ----------
    fn : callable ``s (k,) -> f(s) (k,)``
    lipschitz : float
        Bound of ``|f'|`` on ``[a, b]``.
    sup : float
        Bound of ``|f|`` on the real line.
    a, b, spacing : float
    """

    def __init__(self, fn: Callable, lipschitz: float, sup: float, a: float, b: float, spacing: float) -> None:
        if not (b > a and spacing > 0):
            raise ValueError(f"need a < b and spacing > 0, got {a!r}, {b!r}, {spacing!r}")
        n = int(math.ceil((b - a) / spacing)) + 1
        self.a, self.h = float(a), float(b - a) / (n - 1)
        self.b = self.a + (n - 1) * self.h
        s = self.a + self.h * np.arange(n)
        vals = np.asarray(fn(s), dtype=float)
        pad = 0.5 * float(lipschitz) * self.h + 1e-12 * (1.0 + np.abs(vals))
        self.sup = float(sup) * (1.0 + 1e-12) + 1e-12
        lo, hi = [vals - pad], [vals + pad]
        j = 1
        while 2**j <= n:
            half = 2 ** (j - 1)
            lo.append(np.minimum(lo[-1][:-half], lo[-1][half:]))
            hi.append(np.maximum(hi[-1][:-half], hi[-1][half:]))
            j += 1
        self._lo, self._hi = lo, hi

    def __call__(self, lower: Any, upper: Any) -> tuple[np.ndarray, np.ndarray]:
        """Ranges over ``[lower[k], upper[k]]``, each shape (N,)."""
        lower = np.atleast_1d(np.asarray(lower, dtype=float))
        upper = np.atleast_1d(np.asarray(upper, dtype=float))
        out_lo = np.full(lower.shape, -self.sup)
        out_hi = np.full(lower.shape, self.sup)
        ok = (lower >= self.a) & (upper <= self.b) & (lower <= upper)
        if ok.any():
            k0 = np.floor((lower[ok] - self.a) / self.h).astype(int)
            k1 = np.minimum(np.ceil((upper[ok] - self.a) / self.h).astype(int), len(self._lo[0]) - 1)
            k0 = np.minimum(k0, k1)
            lev = np.floor(np.log2(k1 - k0 + 1)).astype(int)
            res_lo = np.empty(k0.shape)
            res_hi = np.empty(k0.shape)
            for j in np.unique(lev):
                sel = lev == j
                i0, i1 = k0[sel], k1[sel] - 2**j + 1
                res_lo[sel] = np.minimum(self._lo[j][i0], self._lo[j][i1])
                res_hi[sel] = np.maximum(self._hi[j][i0], self._hi[j][i1])
            out_lo[ok] = np.maximum(res_lo, -self.sup)
            out_hi[ok] = np.minimum(res_hi, self.sup)
        return out_lo, out_hi


def gaussian_sum_tables(g: GaussianSum, a: float, b: float, spacing: float, second: bool = False) -> tuple:
    """Range tables of ``m`` and ``m'`` (and of ``m''`` with ``second``) on ``[a, b]``."""
    B = backend_of(np.zeros(1))
    sup0, sup1, sup2, sup3 = g.bounds
    tables: tuple[RangeTable, ...] = (
        RangeTable(lambda s: g(B, s)[0], sup1, sup0, a, b, spacing),
        RangeTable(lambda s: g(B, s)[1], sup2, sup1, a, b, spacing),
    )
    if second:
        tables += (RangeTable(lambda s: g.second(B, s), sup3, sup2, a, b, spacing),)
    return tables


def dead_zone(B: Any, a: Any, m: float) -> Any:
    """``a - sat(a, -/+ m)`` as ``max(a - m, 0) + min(a + m, 0)``: two monotone pieces,
    so its natural interval is exact (``[0, 0]`` when ``|a| <= m`` on the whole box)."""
    return B.maximum(a - m, 0.0) + B.minimum(a + m, 0.0)


class ModeEmbedding:
    """Both halves of the embedding of a closed loop (see the module docstring).

    Parameters
    ----------
    exact : sequence of MixedMonotoneSystem
        Decompositions of the exact closed loop (same ``n``, ``m = 0``, ``p``);
        intersected on every box.
    linear : MixedMonotoneSystem
        The closed loop where nothing saturates.
    demands : MixedMonotoneSystem
        A map ``w = (z, w[aux]) -> demands`` (as a function of its disturbance argument).
    aux : slice
        The disturbance channels that ``demands`` takes after ``z``.
    admissible : callable ``(low (N, k), high (N, k)) -> bool (N,)``
        True where the demands' enclosure proves that ``linear`` is the exact field.
    splits : dict ``{coordinate: pieces}``, optional
        Enclose the demands as the hull of their enclosures over a uniform split of
        the box along these state coordinates (tighter; the cost grows with the
        product of the pieces).
    """

    def __init__(
        self,
        exact: Sequence[MixedMonotoneSystem],
        linear: MixedMonotoneSystem,
        demands: MixedMonotoneSystem,
        aux: slice,
        admissible: Callable[[np.ndarray, np.ndarray], np.ndarray],
        splits: dict | None = None,
    ) -> None:
        self.splits = dict(splits or {})
        self.exact = list(exact)
        self.linear = linear
        self.demands = demands
        self.aux = aux
        self.admissible = admissible

    def __call__(self, x: Any, xh: Any, u: Any, w: Any, wh: Any) -> tuple[Any, Any]:
        scalar = isinstance(x, list)
        x, xh, w, wh = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x, xh, w, wh))
        N = x.shape[0]
        lo, hi = np.minimum(x, xh), np.maximum(x, xh)
        u0 = np.zeros((N, 0))
        wlo, whi = np.minimum(w, wh), np.maximum(w, wh)
        with np.errstate(all="ignore"):
            dl, dh = self._demands(lo, hi, wlo[:, self.aux], whi[:, self.aux])
            ok = np.asarray(self.admissible(dl, dh), dtype=bool)
            low = np.full(x.shape, -np.inf)
            high = np.full(x.shape, np.inf)
            for s in self.exact:
                a, b = joint_embedding(s)(x, xh, u0, w, wh)
                low = np.fmax(low, np.asarray(a, dtype=float))
                high = np.fmin(high, np.asarray(b, dtype=float))
            if ok.any():
                a, b = joint_embedding(self.linear)(x, xh, u0, w, wh)
                m = ok[:, None]
                low = np.where(m, np.fmax(low, np.asarray(a, dtype=float)), low)
                high = np.where(m, np.fmin(high, np.asarray(b, dtype=float)), high)
        if scalar:
            return low[0].tolist(), high[0].tolist()
        return low, high

    def _demands(self, lo: np.ndarray, hi: np.ndarray, alo: np.ndarray, ahi: np.ndarray) -> tuple:
        """Enclosure of the demands over each box (hull over the split pieces)."""
        N = len(lo)
        if self.splits:
            pieces = [(i, k) for i, k in self.splits.items() if k > 1]
            grids = np.stack(np.meshgrid(*[np.arange(k) for _, k in pieces], indexing="ij"), -1).reshape(
                -1, len(pieces)
            )
            K = len(grids)
            slo = np.repeat(lo, K, axis=0)
            shi = np.repeat(hi, K, axis=0)
            idx = np.tile(grids, (N, 1))
            for col, (i, k) in enumerate(pieces):
                w = (hi[:, i] - lo[:, i]) / k
                base = np.repeat(lo[:, i], K)
                step = np.repeat(w, K)
                slo[:, i] = base + idx[:, col] * step
                shi[:, i] = np.where(idx[:, col] == k - 1, np.repeat(hi[:, i], K), base + (idx[:, col] + 1) * step)
            alo, ahi = np.repeat(alo, K, axis=0), np.repeat(ahi, K, axis=0)
        else:
            slo, shi, K = lo, hi, 1
        zk = np.zeros((len(slo), self.demands.n))
        dl, dh = joint_embedding(self.demands)(
            zk, zk, np.zeros((len(slo), 0)), np.hstack([slo, alo]), np.hstack([shi, ahi])
        )
        dl = np.asarray(dl, dtype=float).reshape(N, K, -1).min(axis=1)
        dh = np.asarray(dh, dtype=float).reshape(N, K, -1).max(axis=1)
        return dl, dh


class MapEnclosure:
    """Outer enclosure of a map ``y = F(a)`` over boxes of ``a``.

    Parameters
    ----------
    fn : callable ``a -> y``
        Written with backend operations (traced on CasADi).
    n_in, n_out : int
    """

    def __init__(self, fn: Callable[[Any], Any], n_in: int, n_out: int, name: str = "map") -> None:
        from ..auto import mixed_monotone

        self.n_in, self.n_out = int(n_in), int(n_out)
        self._sys = mixed_monotone(lambda x, u, w: fn(w), self.n_out, 0, self.n_in, name=name)

    def __call__(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Enclosures of ``F`` over the rows ``[lower[k], upper[k]]`` (N, n_in): (N, n_out) each."""
        lower, upper = np.atleast_2d(lower), np.atleast_2d(upper)
        lo, hi = np.minimum(lower, upper), np.maximum(lower, upper)
        N = len(lo)
        z = np.zeros((N, self.n_out))
        with np.errstate(all="ignore"):
            a, b = joint_embedding(self._sys)(z, z, np.zeros((N, 0)), lo, hi)
        return np.asarray(a, dtype=float), np.asarray(b, dtype=float)
