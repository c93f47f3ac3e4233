"""Building blocks of the certification coordinates of the case studies' safety
controllers (:mod:`verimpc.models.boat_station`, :mod:`verimpc.models.wind_hover`).

* :class:`GaussianSum`: the posterior mean of a 1-D SE-kernel GP and its derivative,
  written with backend operations (so a controller can feed it forward);
* :class:`RangeTable`: sound ranges of a smooth scalar function over intervals;
* :func:`dead_zone`: ``a - sat(a)`` in a form whose natural interval is exact;
* :func:`interval_product`: the exact range of a product of two intervals;
* :class:`CorrectedEmbedding`: the embedding of a closed loop ``f = f_lin + c`` that is
  linear (and contracting) where its inputs do not saturate: on every box, the linear
  form's decomposition plus the range of the saturation correction ``c`` over the box,
  computed from an interval enclosure of the input demands (``c`` is zero where nothing
  saturates).  Continuous in the corners and written with backend operations, so the
  validated integrator (:mod:`verimpc.validated`) can trace it;
* :class:`MapEnclosure`: rigorous outer enclosures of a map over batches of boxes
  (natural interval evaluation in outward-rounded interval arithmetic).

Why the sum bounds the field on the faces of a box (the condition of the embedding
theorem, Mueller's face condition): on the face ``x_i = lo_i`` of ``[lo, hi]`` the linear
decomposition bounds ``f_lin,i`` from below, and the minimum of ``c_i`` over the whole
box bounds ``c_i`` there; so their sum bounds ``f_i = f_lin,i + c_i`` from below (upper
bounds alike).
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
    "CorrectedEmbedding",
    "interval_product",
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


def interval_product(B: Any, al: Any, ah: Any, bl: Any, bh: Any) -> tuple[Any, Any]:
    """The range ``[min, max]`` of ``a b`` over ``a in [al, ah]``, ``b in [bl, bh]`` (the
    four corner products; exact, and ``[0, 0]`` when either factor is ``[0, 0]``)."""
    p1, p2, p3, p4 = al * bl, al * bh, ah * bl, ah * bh
    return (
        B.minimum(B.minimum(p1, p2), B.minimum(p3, p4)),
        B.maximum(B.maximum(p1, p2), B.maximum(p3, p4)),
    )


class CorrectedEmbedding:
    """Both halves of the embedding of a closed loop ``f = f_lin + c`` that is linear (and
    contracting) where its inputs do not saturate (module docstring).

    On a box ``[x, xh]`` the lower half of component ``i`` is ::

        max( lin_i(x, xh) + min c_i([x, xh]),  exact_i(x, xh) for each exact form )

    where ``lin`` is the decomposition of the unsaturated form, ``c = f - f_lin`` the
    saturation correction (zero where no input saturates) and ``[min c_i, max c_i]`` its
    range over the whole box, computed by ``correction`` from the enclosures of the input
    demands over the box.  Each term bounds ``f_i`` from below on the face ``x_i = x``
    of the box (``lin_i`` on the face, the correction on the whole box), so the maximum is
    a valid lower bound too; every term is a continuous function of the corners, so the
    embedding is continuous (what :mod:`verimpc.validated` needs), unlike a mode switch.
    Written with backend operations: it runs on numpy batches and traces on CasADi.

    Parameters
    ----------
    linear : MixedMonotoneSystem
        The closed loop where nothing saturates (``m = 0``).
    demands : MixedMonotoneSystem
        The map ``w = (z, w[aux]) -> demands`` (its disturbance argument is the input of
        the map; the map's enclosure over the box is its embedding at ``[w, wh]``).
    aux : slice
        The disturbance channels of the closed loop that ``demands`` takes after ``z``.
    correction : callable ``(B, lo, hi) -> (c_lo, c_hi)``
        The range of the correction of every component (sequences of ``n`` backend
        values) from the demands' enclosure (``lo[k]``, ``hi[k]``: the ends of demand ``k``).
    exact : sequence of MixedMonotoneSystem, optional
        Decompositions of the exact closed loop, intersected as well.
    """

    def __init__(
        self,
        linear: MixedMonotoneSystem,
        demands: MixedMonotoneSystem,
        aux: slice,
        correction: Callable[..., tuple[Sequence[Any], Sequence[Any]]],
        exact: Sequence[MixedMonotoneSystem] = (),
    ) -> None:
        self.linear = linear
        self.demands = demands
        self.aux = aux
        self.correction = correction
        self.exact = list(exact)

    def __call__(self, x: Any, xh: Any, u: Any, w: Any, wh: Any) -> tuple[Any, Any]:
        B = backend_of(x, xh, w, wh)
        if B.name == "scalar":
            B = backend_of(np.zeros(1))
            low, high = self(
                np.asarray(x, float)[None],
                np.asarray(xh, float)[None],
                None,
                np.asarray(w, float)[None],
                np.asarray(wh, float)[None],
            )
            return low[0].tolist(), high[0].tolist()
        n, k = self.linear.n, self.demands.n
        if B.name == "numpy":
            x, xh, w, wh = (np.atleast_2d(np.asarray(a, dtype=float)) for a in (x, xh, w, wh))
            N = x.shape[0]
            u0 = np.zeros((N, 0))
            zk = np.zeros((N, k))
            a_lo, a_hi = np.hstack([x, w[:, self.aux]]), np.hstack([xh, wh[:, self.aux]])

            def col(v: Any, i: int) -> Any:
                return v[:, i]

            def stack(parts: list) -> Any:
                return np.column_stack(parts)
        else:
            u0 = ca_empty()
            zk = B.vector(np.zeros(k))
            a_lo, a_hi = B.stack([x, w[self.aux]]), B.stack([xh, wh[self.aux]])

            def col(v: Any, i: int) -> Any:
                return v[i]

            stack = B.stack
        with np.errstate(all="ignore"):
            dl, dh = joint_embedding(self.demands)(zk, zk, u0, a_lo, a_hi)
            c_lo, c_hi = self.correction(B, [col(dl, i) for i in range(k)], [col(dh, i) for i in range(k)])
            la, lb = joint_embedding(self.linear)(x, xh, u0, w, wh)
            low = stack([col(la, i) + c_lo[i] for i in range(n)])
            high = stack([col(lb, i) + c_hi[i] for i in range(n)])
            for s in self.exact:
                a, b = joint_embedding(s)(x, xh, u0, w, wh)
                if B.name == "numpy":
                    low, high = np.fmax(low, np.asarray(a, dtype=float)), np.fmin(high, np.asarray(b, dtype=float))
                else:
                    low, high = B.maximum(low, a), B.minimum(high, b)
        if B.name == "numpy":  # a diverged box (inf - inf) is unbounded, never NaN
            low = np.where(np.isnan(low), -np.inf, low)
            high = np.where(np.isnan(high), np.inf, high)
        return low, high


def ca_empty() -> Any:
    """An empty CasADi column (no inputs)."""
    import casadi as ca

    return ca.SX(0, 1)


class MapEnclosure:
    """Outer enclosure of a map ``y = F(a)`` over boxes of ``a``, rigorous in floating point.

    The enclosure is the natural interval evaluation of ``F`` (the decomposition of
    :func:`verimpc.auto.mixed_monotone` of the map, with the map's argument passed as the
    "disturbance", which varies over the whole box), evaluated in the outward-rounded
    interval arithmetic of :mod:`verimpc.validated.interval`: the returned boxes contain
    the exact real range of that decomposition, hence of ``F``.  A box on which the
    evaluation meets a domain violation or an overflow gets ``(-inf, inf)``.

    Parameters
    ----------
    fn : callable ``a -> y``
        Written with backend operations (traced on CasADi).
    n_in, n_out : int
    """

    def __init__(self, fn: Callable[[Any], Any], n_in: int, n_out: int, name: str = "map") -> None:
        from ..auto import mixed_monotone
        from ..validated.graph import trace_embedding

        self.n_in, self.n_out = int(n_in), int(n_out)
        self.name = name
        self._sys = mixed_monotone(lambda x, u, w: fn(w), self.n_out, 0, self.n_in, name=name)
        self._graph = trace_embedding(self._sys)

    def __call__(self, lower: np.ndarray, upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Enclosures of ``F`` over the rows ``[lower[k], upper[k]]`` (N, n_in): (N, n_out) each."""
        from ..backend import NUMPY
        from ..validated.interval import Arith
        from ..validated.taylor import TM, TaylorArith, evaluate_graph

        lower, upper = np.atleast_2d(np.asarray(lower, dtype=float)), np.atleast_2d(np.asarray(upper, dtype=float))
        lo, hi = np.minimum(lower, upper), np.maximum(lower, upper)
        N, g = len(lo), self._graph
        out_lo = np.full((N, self.n_out), -np.inf)
        out_hi = np.full((N, self.n_out), np.inf)
        ok = np.all(np.isfinite(lo) & np.isfinite(hi), axis=1)
        if not ok.any():
            return out_lo, out_hi
        lo, hi = lo[ok], hi[ok]
        A = Arith(NUMPY, 0.0)
        T = TaylorArith(A, 0.0)
        zero = np.zeros(len(lo))
        leaves = [TM(A.exact(zero)) for _ in g.leaves]
        w = [A.exact(lo[:, j].copy()) for j in range(g.p)] + [A.exact(hi[:, j].copy()) for j in range(g.p)]
        with np.errstate(all="ignore"):
            out, _ = evaluate_graph(g, T, leaves, [], w)
            poison = np.broadcast_to(np.asarray(A.poison(), dtype=float), (len(lo),))
            res_lo = np.column_stack([np.broadcast_to(out[j].c0.lo, (len(lo),)) for j in range(self.n_out)])
            res_hi = np.column_stack(
                [np.broadcast_to(out[self.n_out + j].c0.hi, (len(lo),)) for j in range(self.n_out)]
            )
        good = np.isfinite(poison) & np.all(np.isfinite(res_lo) & np.isfinite(res_hi), axis=1)
        res_lo[~good], res_hi[~good] = -np.inf, np.inf
        out_lo[ok], out_hi[ok] = res_lo, res_hi
        return out_lo, out_hi
