"""Reusable hypothesis strategies and conformance assertions for testing verimpc.

Strategies (hypothesis is imported only when a strategy is built; it is part of the
``test`` extra):

* :func:`boxes` -- whole boxes (``Box``), optionally degenerate (points) in some coordinates;
* :func:`nested_boxes` -- pairs ``(outer, inner)`` with ``inner ⊆ outer``;
* :func:`linear_systems` -- *tame* systems ``x' = A x + B u + E w`` with their exact
  decomposition function (:class:`LinearSystem`), whose embedding tube has a closed form
  (:meth:`LinearSystem.exact_tube`, a matrix exponential), independent of any integrator;
* :func:`gp_posteriors` -- fitted :class:`~verimpc.gp.GaussianProcess` posteriors in 1-3
  dimensions with a few well-separated observations.

Conformance assertions (plain numpy, usable from any test):

* :func:`assert_decomposition_conditions` -- conditions (1)-(4) of Sec. 5.1 at sampled
  points, by ordered finite moves (not derivatives: a decomposition must be monotone);
* :func:`assert_encloses` -- bounds ``lo <= values <= hi`` with a tolerance, reporting the
  worst violation;
* :func:`assert_tube_contains` -- every state of a set of sampled trajectories lies in the
  tube row of its time.

Nothing here is used by the library itself.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from .backend import is_symbolic
from .boxes import Box
from .system import MixedMonotoneSystem

__all__ = [
    "boxes",
    "nested_boxes",
    "linear_systems",
    "gp_posteriors",
    "LinearSystem",
    "assert_decomposition_conditions",
    "assert_encloses",
    "assert_tube_contains",
]


def _st():
    from hypothesis import strategies  # noqa: PLC0415  (hypothesis is a test dependency)

    return strategies


# ============================================================================ strategies
def boxes(
    n: int | None = None,
    *,
    max_dim: int = 4,
    bound: float = 10.0,
    max_width: float = 5.0,
    allow_points: bool = True,
):
    """Strategy of :class:`~verimpc.boxes.Box` es with corners in ``[-bound, bound + max_width]``.

    Parameters
    ----------
    n : int, optional
        Fixed dimension; drawn from ``1..max_dim`` when omitted.
    max_width : float
        Largest edge length.
    allow_points : bool
        Whether edges of length exactly 0 may be drawn (degenerate coordinates).
    """
    st = _st()
    dims = st.just(int(n)) if n is not None else st.integers(1, max_dim)
    coord = st.floats(-bound, bound, allow_nan=False, allow_infinity=False)
    width = st.floats(0.0 if allow_points else 1e-3, max_width, allow_nan=False, allow_infinity=False)

    @st.composite
    def draw(draw_):
        d = draw_(dims)
        lo = np.array(draw_(st.lists(coord, min_size=d, max_size=d)), dtype=float)
        w = np.array(draw_(st.lists(width, min_size=d, max_size=d)), dtype=float)
        return Box(lo, lo + w)

    return draw()


def nested_boxes(n: int | None = None, **box_options: Any):
    """Strategy of pairs ``(outer, inner)`` of boxes with ``inner ⊆ outer`` (faces may coincide)."""
    st = _st()
    frac = st.floats(0.0, 1.0, allow_nan=False)

    @st.composite
    def draw(draw_):
        outer = draw_(boxes(n, **box_options))
        a = np.array(draw_(st.lists(frac, min_size=outer.n, max_size=outer.n)))
        b = np.array(draw_(st.lists(frac, min_size=outer.n, max_size=outer.n)))
        lo_f, hi_f = np.minimum(a, b), np.maximum(a, b)
        inner = Box(outer.lower + lo_f * outer.width, outer.lower + hi_f * outer.width)
        inner = Box(np.clip(inner.lower, outer.lower, outer.upper), np.clip(inner.upper, outer.lower, outer.upper))
        return outer, inner

    return draw()


@dataclass(frozen=True)
class LinearSystem:
    """A tame test system ``x' = A x + B u + E w`` and its exact (tight) decomposition.

    The decomposition splits ``A`` into its diagonal, its non-negative and its negative
    off-diagonal part and ``E`` by sign: ``delta(x, u, w, xh, wh) = (diag A + A+) x + A- xh
    + B u + E+ w + E- wh``.  The embedding system (7) is then *linear* in ``(x, xh)``, so
    the tube under a constant input and disturbance box is a matrix exponential
    (:meth:`exact_tube`).
    """

    A: np.ndarray
    B: np.ndarray
    E: np.ndarray

    @property
    def n(self) -> int:
        return int(self.A.shape[0])

    def _parts(self):
        n = self.n
        diag = np.diag(np.diag(self.A))
        off = self.A - diag
        Ap = diag + np.where(off > 0, off, 0.0)
        Am = np.where(off < 0, off, 0.0)
        Ep, Em = np.where(self.E > 0, self.E, 0.0), np.where(self.E < 0, self.E, 0.0)
        assert Ap.shape == (n, n)
        return Ap, Am, Ep, Em

    def system(self, *, joint_embedding: bool = False) -> MixedMonotoneSystem:
        """The :class:`~verimpc.system.MixedMonotoneSystem` (numpy, batched on leading axes, and CasADi).
        With ``joint_embedding`` it also supplies an ``embedding`` (both halves in one call)."""
        A, B, E = self.A, self.B, self.E
        Ap, Am, Ep, Em = self._parts()

        def lin(M, v):  # M v for numpy rows (..., k) and CasADi columns (k, 1)
            if is_symbolic(v) or type(v).__module__.startswith("casadi"):
                import casadi as ca  # noqa: PLC0415

                return ca.mtimes(ca.DM(M), ca.reshape(v, M.shape[1], 1))
            return np.asarray(v, dtype=float) @ M.T

        def f(x, u, w):
            return lin(A, x) + lin(B, u) + lin(E, w)

        def delta(x, u, w, xh, wh):
            return lin(Ap, x) + lin(Am, xh) + lin(B, u) + lin(Ep, w) + lin(Em, wh)

        def embedding(x, xh, u, w_lo, w_hi):
            return delta(x, u, w_lo, xh, w_hi), delta(xh, u, w_hi, x, w_lo)

        return MixedMonotoneSystem(
            self.n,
            B.shape[1],
            E.shape[1],
            f,
            delta,
            name="linear test system",
            embedding=embedding if joint_embedding else None,
        )

    def exact_tube(self, box0: Box, u: Any, w: Box, times: Any) -> tuple[np.ndarray, np.ndarray]:
        """Closed-form solution of the embedding system (7) from ``box0`` under the constant
        input ``u`` and disturbance box ``w``, at ``times`` (shape (T,)); returns
        ``(lower, upper)`` of shape (T, n).  Uses ``expm`` of the augmented matrix
        ``[[M, c], [0, 0]]`` (no numerical integration)."""
        Ap, Am, Ep, Em = self._parts()
        n = self.n
        u = np.asarray(u, dtype=float).reshape(-1)
        M = np.block([[Ap, Am], [Am, Ap]])
        c = np.concatenate(
            [self.B @ u + Ep @ w.lower + Em @ w.upper, self.B @ u + Ep @ w.upper + Em @ w.lower],
        )
        aug = np.zeros((2 * n + 1, 2 * n + 1))
        aug[: 2 * n, : 2 * n] = M
        aug[: 2 * n, 2 * n] = c
        z0 = np.concatenate([box0.lower, box0.upper, [1.0]])
        out = np.array([scipy.linalg.expm(aug * float(t)) @ z0 for t in np.asarray(times, dtype=float)])
        return out[:, :n], out[:, n : 2 * n]


def linear_systems(n: int | None = None, *, max_dim: int = 3, m: int = 1, p: int = 1, scale: float = 1.0):
    """Strategy of :class:`LinearSystem` s with entries of ``A``, ``B``, ``E`` in ``[-scale, scale]``
    (diagonal of ``A`` in ``[-scale, 0]`` so that tubes stay moderate) and at least one
    negative off-diagonal entry of ``A`` when ``n > 1`` (so both halves of the embedding
    interact)."""
    st = _st()
    dims = st.just(int(n)) if n is not None else st.integers(1, max_dim)
    entry = st.floats(-scale, scale, allow_nan=False, allow_infinity=False).map(lambda v: round(v, 3))

    @st.composite
    def draw(draw_):
        d = draw_(dims)
        A = np.array(draw_(st.lists(entry, min_size=d * d, max_size=d * d))).reshape(d, d)
        A[np.diag_indices(d)] = -np.abs(np.diag(A))
        if d > 1 and not np.any((A - np.diag(np.diag(A))) < 0):
            A[0, 1] = -abs(A[0, 1]) - 0.25
        B = np.array(draw_(st.lists(entry, min_size=d * m, max_size=d * m))).reshape(d, m)
        E = np.array(draw_(st.lists(entry, min_size=d * p, max_size=d * p))).reshape(d, p)
        return LinearSystem(A, B, E)

    return draw()


def gp_posteriors(d: int = 1, *, min_points: int = 1, max_points: int = 6, bound: float = 3.0):
    """Strategy of fitted SE-kernel :class:`~verimpc.gp.GaussianProcess` posteriors on ``[-bound, bound]^d``
    (lengthscale 0.3-2, signal variance 0.1-4, noise variance 1e-4-1e-2)."""
    from .gp import GaussianProcess  # noqa: PLC0415

    st = _st()
    pos = st.floats(-bound, bound, allow_nan=False, allow_infinity=False)
    val = st.floats(-2.0, 2.0, allow_nan=False, allow_infinity=False)

    @st.composite
    def draw(draw_):
        k = draw_(st.integers(min_points, max_points))
        X = np.array(draw_(st.lists(st.lists(pos, min_size=d, max_size=d), min_size=k, max_size=k)), dtype=float)
        y = np.array(draw_(st.lists(val, min_size=k, max_size=k)), dtype=float)
        ell = draw_(st.floats(0.3, 2.0))
        sf2 = draw_(st.floats(0.1, 4.0))
        sn2 = draw_(st.floats(1e-4, 1e-2))
        return GaussianProcess(ell, sf2, sn2).fit(X, y)

    return draw()


# ============================================================================ assertions
def assert_encloses(lo: Any, values: Any, hi: Any, *, tol: float = 0.0, what: str = "values") -> None:
    """Assert ``lo - tol <= values <= hi + tol`` elementwise (broadcasting), naming the worst
    violation."""
    lo, v, hi = (np.asarray(a, dtype=float) for a in (lo, values, hi))
    below = np.broadcast_to(lo - tol - v, np.broadcast_shapes(lo.shape, v.shape, hi.shape))
    above = np.broadcast_to(v - hi - tol, below.shape)
    if np.any(np.isnan(below)) or np.any(np.isnan(above)):
        raise AssertionError(f"{what}: NaN in the bounds or the values")
    worst = max(float(below.max(initial=-math.inf)), float(above.max(initial=-math.inf)))
    if worst > 0:
        idx = np.unravel_index(int(np.argmax(np.maximum(below, above))), below.shape)
        raise AssertionError(f"{what} leave their bounds by {worst:.3g} at index {tuple(int(i) for i in idx)}")


def assert_decomposition_conditions(
    system: MixedMonotoneSystem,
    x: np.ndarray,
    u: np.ndarray,
    w: np.ndarray,
    xh: np.ndarray,
    wh: np.ndarray,
    *,
    step: float = 1e-3,
    rtol: float = 1e-9,
) -> None:
    """Conditions (1)-(4) of Sec. 5.1 at the sample rows (shapes (N, n), (N, m), (N, p)):

    (1) ``delta(x, u, w, x, w) = f(x, u, w)``; (2) ``delta_i`` non-decreasing in ``x_j``,
    ``j != i``; (3) non-increasing in every ``xh_j``; (4) non-decreasing in ``w``,
    non-increasing in ``wh`` -- each monotonicity tested by moving one argument up by
    ``step`` (a finite, ordered move, so a decomposition that is monotone only
    infinitesimally at the samples still has to hold over ``step``)."""
    n, p = system.n, system.p
    base = np.asarray(system.delta(x, u, w, xh, wh), dtype=float)
    tol = rtol * (1.0 + np.abs(base))
    d1 = np.asarray(system.delta(x, u, w, x, w), dtype=float) - np.asarray(system.f(x, u, w), dtype=float)
    if np.any(np.abs(d1) > tol):
        raise AssertionError(f"condition (1) fails: |delta(x,u,w,x,w) - f| up to {np.abs(d1).max():.3g}")
    for j in range(n):
        e = np.zeros(n)
        e[j] = step
        up = np.asarray(system.delta(x + e, u, w, xh, wh), dtype=float) - base
        off = np.arange(n) != j
        if np.any(up[:, off] < -tol[:, off]):
            raise AssertionError(f"condition (2) fails: delta decreases in x_{j}")
        uph = np.asarray(system.delta(x, u, w, xh + e, wh), dtype=float) - base
        if np.any(uph > tol):
            raise AssertionError(f"condition (3) fails: delta increases in xh_{j}")
    for k in range(p):
        e = np.zeros(p)
        e[k] = step
        if np.any(np.asarray(system.delta(x, u, w + e, xh, wh), dtype=float) - base < -tol):
            raise AssertionError(f"condition (4) fails: delta decreases in w_{k}")
        if np.any(np.asarray(system.delta(x, u, w, xh, wh + e), dtype=float) - base > tol):
            raise AssertionError(f"condition (4) fails: delta increases in wh_{k}")


def assert_tube_contains(tube: Any, states: Any, *, tol: float = 0.0) -> None:
    """Assert that ``states`` (shape (R, len(tube), n): R trajectories sampled at the tube's
    rows) lie in the tube's boxes ``[tube.lower[i], tube.upper[i]]`` up to ``tol``."""
    s = np.asarray(states, dtype=float)
    if s.ndim == 2:
        s = s[None]
    assert_encloses(tube.lower[None], s, tube.upper[None], tol=tol, what="trajectory states")
