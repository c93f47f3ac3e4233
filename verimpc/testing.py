"""Reusable hypothesis strategies and conformance assertions for testing verimpc.

Strategies (hypothesis is imported only when a strategy is built; it is part of the
``test`` extra):

* :func:`boxes` -- whole boxes (``Box``: random corner and widths), optionally degenerate
  (points or near-points) in some coordinates, optionally in a given region;
* :func:`nested_boxes` -- pairs ``(outer, inner)`` with ``inner ⊆ outer``;
* :func:`linear_systems` -- *tame* systems ``x' = A x + B u + E w`` with their exact
  decomposition function (:class:`LinearSystem`), whose embedding tube has a closed form
  (:meth:`LinearSystem.exact_tube`, a matrix exponential), independent of any integrator;
* :func:`gp_posteriors` -- fitted :class:`~verimpc.gp.GaussianProcess` posteriors (any
  input dimension, hyperparameter ranges and number of observations);
* :func:`tame_fields` -- random vector fields ``x_i' = -x_i + tree_i(x, u, w)`` from
  expression trees over the operations of :mod:`verimpc.auto` (:class:`RandomField`,
  numpy and CasADi), *tame by construction*: an expression whose field leaves the
  magnitude limit on the sample region is replaced by its first operand (a leaf always
  qualifies), so no example is rejected.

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
    "tame_fields",
    "LinearSystem",
    "RandomField",
    "assert_decomposition_conditions",
    "assert_encloses",
    "assert_tube_contains",
]


def _st():
    from hypothesis import strategies  # hypothesis is a test dependency

    return strategies


# ============================================================================ strategies
def boxes(
    n: int | None = None,
    *,
    max_dim: int = 4,
    bound: float = 10.0,
    max_width: Any = 5.0,
    allow_points: bool = True,
    lower: tuple[Any, Any] | None = None,
):
    """Strategy of whole :class:`~verimpc.boxes.Box` es: a random lower corner AND random
    edge lengths (drawn per coordinate).

    Parameters
    ----------
    n : int, optional
        Fixed dimension; drawn from ``1..max_dim`` when omitted (fixed by ``lower`` or a
        sequence ``max_width`` when given).
    bound : float
        Lower corners in ``[-bound, bound]`` (unless ``lower`` is given).
    max_width : float or sequence of float
        Largest edge length (per coordinate when a sequence).
    allow_points : bool
        Whether degenerate edges may be drawn: with it, an edge is exactly 0, at most
        1e-6 long, or anything up to ``max_width``; without it at least 1e-3.
    lower : pair of sequences, optional
        ``(lo, hi)``: the range of the lower corner per coordinate (e.g. a case study's
        state region).
    """
    st = _st()
    if lower is not None:
        n = len(lower[0])
    elif np.ndim(max_width) == 1:
        n = len(max_width)
    dims = st.just(int(n)) if n is not None else st.integers(1, max_dim)

    def width(w: float):
        if not allow_points:
            return st.floats(min(1e-3, w), w, allow_nan=False, allow_infinity=False)
        return st.one_of(st.just(0.0), st.floats(0.0, min(1e-6, w)), st.floats(0.0, w))

    @st.composite
    def draw(draw_):
        d = draw_(dims)
        lo_range = (np.full(d, -bound), np.full(d, bound)) if lower is None else lower
        lo = np.array([draw_(st.floats(float(a), float(b))) for a, b in zip(*lo_range, strict=True)], dtype=float)
        widths = np.broadcast_to(np.asarray(max_width, dtype=float), (d,))
        w = np.array([draw_(width(float(m))) for m in widths], dtype=float)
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
                import casadi as ca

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
        lo, hi = out[:, :n], out[:, n : 2 * n]
        # the exact solution has lo <= hi; on a point box expm's rounding can invert them by an ulp
        return np.minimum(lo, hi), np.maximum(lo, hi)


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


def gp_posteriors(
    d: int = 1,
    *,
    min_points: int = 1,
    max_points: int = 6,
    bound: float = 3.0,
    value_bound: float = 2.0,
    lengthscale: tuple[float, float] = (0.3, 2.0),
    signal_variance: tuple[float, float] = (0.1, 4.0),
    noise_variance: tuple[float, float] = (1e-4, 1e-2),
    anisotropic: bool = False,
):
    """Strategy of fitted SE-kernel :class:`~verimpc.gp.GaussianProcess` posteriors: inputs
    in ``[-bound, bound]^d``, targets in ``[-value_bound, value_bound]``, hyperparameters
    uniform in the given ranges (the noise variance log-uniform); with ``anisotropic`` one
    lengthscale per input dimension."""
    from .gp import GaussianProcess

    st = _st()
    pos = st.floats(-bound, bound, allow_nan=False, allow_infinity=False)
    val = st.floats(-value_bound, value_bound, allow_nan=False, allow_infinity=False)
    log_noise = (math.log10(noise_variance[0]), math.log10(noise_variance[1]))

    @st.composite
    def draw(draw_):
        k = draw_(st.integers(min_points, max_points))
        X = np.array(draw_(st.lists(st.lists(pos, min_size=d, max_size=d), min_size=k, max_size=k)), dtype=float)
        y = np.array(draw_(st.lists(val, min_size=k, max_size=k)), dtype=float)
        ell_one = st.floats(*lengthscale)
        ell = np.array([draw_(ell_one) for _ in range(d)]) if anisotropic else draw_(ell_one)
        sf2 = draw_(st.floats(*signal_variance))
        sn2 = 10.0 ** draw_(st.floats(*log_noise))
        return GaussianProcess(ell, sf2, sn2).fit(X, y)

    return draw()


#: Unary and binary operations of :func:`tame_fields` (every one has a rule in
#: :mod:`verimpc.auto`; operations with a restricted domain get arguments inside it on
#: every box: ``sqrt(0.1 + e**2)``, ``log(exp(...))``, ``e / (1.5 + tanh(e))``...).
FIELD_UNARY = (
    "neg",
    "sin",
    "cos",
    "atan",
    "tanh",
    "abs",
    "sq",
    "cube",
    "pow4",
    "exp",
    "sqrt",
    "log",
    "inv",
    "inv_neg",
    "pow_m2",
    "rpow",
    "tan",
    "sinh",
    "erf",
    "scale",
)
FIELD_BINARY = ("add", "sub", "mul", "div", "fmin", "fmax", "pow")


def _positive(e: Any, B: Any, kind: int) -> Any:
    """An expression ``>= 0.1`` on every box, built from ``e`` (a divisor or a log/sqrt argument)."""
    if kind == 0:
        return 0.1 + e * e
    if kind == 1:
        return 1.0 + 0.9 * B.tanh(e)
    if kind == 2:
        return B.exp(0.5 * B.sin(e))
    return B.abs(e) + 0.1


def _evaluate(tree: tuple, x: list, u: list, w: list, B: Any, kinds: int) -> Any:
    op = tree[0]
    if op in ("x", "w"):
        return (x if op == "x" else w)[tree[1]]
    if op == "u":
        return u[tree[1]]
    if op == "c":
        return tree[1]
    k = tree[1]  # the node's integer parameter (positivity wrapper, exponent, scale...)
    a = _evaluate(tree[2], x, u, w, B, kinds)
    pos = lambda e: _positive(e, B, k % kinds)  # noqa: E731
    if op in FIELD_BINARY:
        b = _evaluate(tree[3], x, u, w, B, kinds)
        if op == "add":
            return a + b
        if op == "sub":
            return a - b
        if op == "mul":
            return a * b
        if op == "div":
            return a / pos(b)
        if op == "fmin":
            return B.minimum(a, b)
        if op == "fmax":
            return B.maximum(a, b)
        return pos(a) ** (0.8 * B.tanh(b))  # an interval exponent
    simple = {"sin": B.sin, "cos": B.cos, "atan": B.arctan, "tanh": B.tanh, "abs": B.abs, "erf": B.erf}
    if op in simple:
        return simple[op](a)
    if op == "neg":
        return -a
    if op == "scale":
        return (k % 5 - 2.5) * a
    if op == "sq":
        return a * a if k % 2 else a**2  # the product of one argument with itself, and the power
    if op == "cube":
        return a**3
    if op == "pow4":
        return a**4
    if op == "exp":
        return B.exp(B.sin(a) + 0.3 * a) if k % 2 else B.exp(B.tanh(a))
    if op == "sqrt":
        return B.sqrt(pos(a))
    if op == "log":
        return B.log(pos(a))
    if op == "inv":
        return 1.0 / pos(a)
    if op == "inv_neg":
        return 1.0 / (-pos(a))
    if op == "pow_m2":
        return (-pos(a)) ** -2
    if op == "rpow":
        return pos(a) ** (0.5, 1.5, -0.5, 1.0 / 3.0, 2.5)[k % 5]
    if op == "tan":
        return B.tan(1.4 * B.tanh(a))
    if op == "sinh":
        return B.sinh(0.5 * a)
    raise ValueError(f"unknown operation {op!r}")


def _namespace(*values: Any) -> Any:
    """The backend namespace of ``values`` with ``sinh`` added (not part of :mod:`verimpc.backend`)."""
    import types

    from .backend import backend_of

    B = backend_of(*values)
    if B.name == "casadi":
        import casadi as ca

        return types.SimpleNamespace(**vars(B), sinh=ca.sinh)
    return types.SimpleNamespace(**vars(B), sinh=np.sinh)


def _uses_interval_leaf(tree: tuple) -> bool:
    if tree[0] in ("x", "w"):
        return True
    return any(_uses_interval_leaf(t) for t in tree[2:] if isinstance(t, tuple))


@dataclass(frozen=True)
class RandomField:
    """The field ``f_i(x, u, w) = -x_i + tree_i(x, u, w)`` of :func:`tame_fields` (numpy rows
    ``(..., n)`` or CasADi columns), usable as the ``f`` of :func:`verimpc.auto.mixed_monotone`.

    ``trees[i]`` is a nested tuple: leaves ``("x", j)``, ``("u", j)``, ``("w", j)``,
    ``("c", value)``; nodes ``(op, k, a)`` or ``(op, k, a, b)`` with an integer parameter ``k``.
    """

    trees: tuple
    n: int
    m: int
    p: int
    positive_kinds: int = 4

    def __call__(self, x: Any, u: Any, w: Any) -> Any:
        B = _namespace(x, u, w)
        xs, us, ws = B.split(x, self.n), B.split(u, self.m), B.split(w, self.p)
        return B.stack([-xs[i] + _evaluate(self.trees[i], xs, us, ws, B, self.positive_kinds) for i in range(self.n)])


def tame_fields(
    n: int = 2,
    m: int = 1,
    p: int = 1,
    *,
    depth: int = 3,
    unary: tuple[str, ...] = FIELD_UNARY,
    binary: tuple[str, ...] = FIELD_BINARY,
    positive_kinds: int = 4,
    limit: float = 40.0,
    require_interval_leaf: bool = False,
):
    """Strategy of :class:`RandomField` s: one random expression tree of ``depth`` levels per
    state, ``|f| < limit`` and finite at 400 fixed points of ``x ∈ [-3, 3]^n``,
    ``u ∈ [-1, 1]^m``, ``w ∈ [-1.5, 1.5]^p``.

    Constructive (no filtering): a tree whose component leaves the limit is replaced by its
    first operand, repeatedly (leaves and constants always qualify), so hypothesis never
    rejects an example and shrinks the drawn trees directly.  With
    ``require_interval_leaf`` at least one tree reads ``x`` or ``w`` (otherwise the first
    is ``x_0 + tree``).  ``positive_kinds`` (1-4) selects the positive wrappers used for
    divisors and restricted domains (the fourth is ``|e| + 0.1``).
    """
    st = _st()
    leaf = st.one_of(
        st.tuples(st.just("x"), st.integers(0, n - 1)),
        st.tuples(st.just("u"), st.integers(0, m - 1)),
        st.tuples(st.just("w"), st.integers(0, p - 1)),
        st.tuples(st.just("c"), st.floats(-2.0, 2.0, allow_nan=False).map(lambda v: round(v, 3))),
    )

    def trees(level: int):
        sub = leaf if level <= 1 else st.one_of(trees(level - 1), leaf)
        return st.one_of(
            st.tuples(st.sampled_from(unary), st.integers(0, 9), sub),
            st.tuples(st.sampled_from(binary), st.integers(0, 9), sub, sub),
        )

    rng = np.random.default_rng(0)
    X = rng.uniform(-3, 3, (400, n))
    U = rng.uniform(-1, 1, (400, m))
    W = rng.uniform(-1.5, 1.5, (400, p))
    B = _namespace(X)
    xs, us, ws = B.split(X, n), B.split(U, m), B.split(W, p)

    def tame(tree: tuple, i: int) -> tuple:
        while tree[0] not in ("x", "u", "w", "c"):
            with np.errstate(all="ignore"):
                v = -xs[i] + _evaluate(tree, xs, us, ws, B, positive_kinds)
            if np.all(np.isfinite(v)) and np.max(np.abs(v)) < limit:
                break
            tree = tree[2]
        return tree

    @st.composite
    def draw(draw_):
        ts = []
        for i in range(n):
            ts.append(tame(draw_(trees(depth)), i))
        if require_interval_leaf and not any(_uses_interval_leaf(t) for t in ts):
            ts[0] = tame(("add", 0, ("x", 0), ts[0]), 0)
        return RandomField(tuple(ts), n, m, p, positive_kinds)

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
