"""Tight decomposition functions (Sec. 5.1, eq. 47; [9, eqs. 74-75]).

Convention under test: ``d(x, xh)`` is the exact minimum of the function over
``[x, xh]`` when ``x <= xh`` and the exact maximum over ``[xh, x]`` otherwise.
References are brute force: dense grids on the interval (with the grid error bounded
by the curvature, ``max|phi''| * spacing**2 / 8``, since an interior extremum has a
zero derivative and the endpoints are on the grid) and, for the bilinear ``d_mul``,
grids that contain the corners.  Every function is evaluated on three backends —
numpy arrays (batched), Python floats and CasADi ``SX`` through a ``casadi.Function``
— which must give the same numbers.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from verimpc.decomposition import (
    d_abs,
    d_add,
    d_cos,
    d_decreasing,
    d_increasing,
    d_mul,
    d_neg,
    d_scale,
    d_sin,
    d_square,
    d_sub,
    interval,
)

TWO_PI = 2.0 * math.pi
GRID = 4001


# ----------------------------------------------------------------------------- helpers
def _casadi_function(fn, nargs):
    syms = [ca.SX.sym(f"a{i}") for i in range(nargs)]
    return ca.Function(fn.__name__, syms, [fn(*syms)])


_CA = {
    "d_sin": _casadi_function(d_sin, 2),
    "d_cos": _casadi_function(d_cos, 2),
    "d_square": _casadi_function(d_square, 2),
    "d_abs": _casadi_function(d_abs, 2),
    "d_scale": _casadi_function(d_scale, 3),
    "d_mul": _casadi_function(d_mul, 4),
}


def casadi_eval(name, *args):
    """Evaluate the CasADi version element-wise on numpy arrays (Function.map)."""
    arrs = np.broadcast_arrays(*[np.atleast_1d(np.asarray(a, dtype=float)) for a in args])
    F = _CA[name]
    N = arrs[0].size
    out = F.map(N)(*[a.reshape(1, -1) for a in arrs])
    return np.asarray(out).reshape(arrs[0].shape)


def scalar_eval(fn, *args):
    """Evaluate on Python floats (the SCALAR backend), one element at a time."""
    arrs = np.broadcast_arrays(*[np.atleast_1d(np.asarray(a, dtype=float)) for a in args])
    return np.array([fn(*[float(a[i]) for a in arrs]) for i in range(arrs[0].size)])


def three_backends(name, fn, *args):
    """The numpy, float and CasADi values; asserts they agree."""
    v_np = np.asarray(fn(*[np.asarray(a, dtype=float) for a in args]), dtype=float)
    v_sc = scalar_eval(fn, *args).reshape(v_np.shape)
    v_ca = casadi_eval(name, *args).reshape(v_np.shape)
    np.testing.assert_allclose(v_sc, v_np, rtol=0, atol=1e-12)
    np.testing.assert_allclose(v_ca, v_np, rtol=0, atol=1e-12)
    return v_np


def grid_range(phi, lo, hi, n=GRID):
    """Dense sampling of phi over [lo, hi] (endpoints included), per row."""
    t = np.linspace(0.0, 1.0, n)
    pts = lo[..., None] + (hi - lo)[..., None] * t
    vals = phi(pts)
    return vals.min(-1), vals.max(-1), (hi - lo) / (n - 1)


def check_tight_and_sound(name, fn, phi, curvature, x, xh):
    """d(x, xh) and d(xh, x) against the sampled range of phi between x and xh."""
    x, xh = np.asarray(x, dtype=float), np.asarray(xh, dtype=float)
    lo, hi = np.minimum(x, xh), np.maximum(x, xh)
    smin, smax, step = grid_range(phi, lo, hi)
    slack = curvature * step**2 / 8 + 1e-12
    v = three_backends(name, fn, x, xh)
    vr = three_backends(name, fn, xh, x)
    # min mode where x <= xh, max mode otherwise
    want_v = np.where(x <= xh, smin, smax)
    want_vr = np.where(xh <= x, smin, smax)
    for got, want, is_min in ((v, want_v, x <= xh), (vr, want_vr, xh <= x)):
        # sound: a lower (upper) bound of every sample ...
        assert np.all(np.where(is_min, got <= want + 1e-12, got >= want - 1e-12))
        # ... and tight: no further than the grid error from the sampled extremum
        assert np.all(np.where(is_min, got >= want - slack, got <= want + slack))
    # degenerate interval: the function value
    eq = x == xh
    np.testing.assert_allclose(v[eq], phi(x[eq]), atol=1e-12)


# ----------------------------------------------------------------------------- strategies
centre = st.floats(-40.0, 40.0, allow_nan=False)
widths = st.one_of(
    st.just(0.0),
    st.floats(0.0, 1e-9),
    st.floats(0.0, 1.0),
    st.floats(0.0, 2 * TWO_PI),  # more than a full period
    st.sampled_from([math.pi, TWO_PI, TWO_PI - 1e-9, TWO_PI + 1e-9]),
)
# intervals starting at / around extrema of sin and cos
extremum = st.builds(
    lambda k, q, eps: k * TWO_PI + q * math.pi / 2 + eps,
    st.integers(-5, 5),
    st.integers(0, 3),
    st.sampled_from([0.0, 1e-12, -1e-12, 1e-6, -1e-3]),
)
left = st.one_of(centre, extremum)


@st.composite
def intervals(draw):
    a = draw(left)
    w = draw(widths)
    return (a, a + w) if draw(st.booleans()) else (a + w, a)


# ------------------------------------------------------------------------------ d_sin/cos
@given(intervals())
def test_d_sin_tight_and_sound(iv):
    check_tight_and_sound("d_sin", d_sin, np.sin, 1.0, [iv[0]], [iv[1]])


@given(intervals())
def test_d_cos_tight_and_sound(iv):
    check_tight_and_sound("d_cos", d_cos, np.cos, 1.0, [iv[0]], [iv[1]])


@pytest.mark.parametrize("name, fn, phi", [("d_sin", d_sin, np.sin), ("d_cos", d_cos, np.cos)])
def test_trig_batch_all_widths(name, fn, phi):
    """A seeded batch of 3000 intervals of every width (0 to 5 periods) on numpy,
    floats and CasADi; the exact answers at known extrema are spelled out too."""
    rng = np.random.default_rng(1)
    N = 3000
    x = rng.uniform(-30, 30, N)
    w = np.concatenate(
        [np.zeros(300), rng.uniform(0, 1e-6, 300), rng.uniform(0, 2, 1200), rng.uniform(2, 5 * TWO_PI, 1200)]
    )
    xh = np.where(rng.random(N) < 0.5, x + w, x - w)
    check_tight_and_sound(name, fn, phi, 1.0, x, xh)
    # any interval of width >= 2 pi: -1 (min mode) / +1 (max mode)
    big = np.abs(x - xh) >= TWO_PI
    v = fn(x[big], xh[big])
    np.testing.assert_array_equal(v, np.where(x[big] <= xh[big], -1.0, 1.0))


def test_trig_known_values():
    # interval containing a crest only: the min is the smaller end, the max is 1
    assert d_sin(1.0, 2.0) == pytest.approx(min(math.sin(1.0), math.sin(2.0)))
    assert d_sin(2.0, 1.0) == 1.0
    assert d_sin(4.0, 5.0) == -1.0  # trough 3pi/2 = 4.712 inside
    assert d_sin(5.0, 4.0) == pytest.approx(max(math.sin(4.0), math.sin(5.0)))
    assert d_cos(-0.5, 0.5) == pytest.approx(math.cos(0.5))
    assert d_cos(0.5, -0.5) == 1.0
    assert d_cos(3.0, 3.5) == -1.0
    assert d_sin(0.3, 0.3) == pytest.approx(math.sin(0.3))
    lo, hi = interval(d_sin, 0.0, math.pi)
    assert lo == pytest.approx(0.0, abs=1e-15) and hi == 1.0


@given(intervals(), st.floats(0.0, 3.0), st.floats(0.0, 3.0))
def test_trig_monotone(iv, dx, dxh):
    """Increasing in x, decreasing in xh, everywhere (the decomposition property)."""
    x, xh = iv
    for fn in (d_sin, d_cos):
        assert fn(x + dx, xh) >= fn(x, xh) - 1e-12
        assert fn(x, xh + dxh) <= fn(x, xh) + 1e-12


# -------------------------------------------------------------------------------- d_mul
num = st.floats(-20.0, 20.0, allow_nan=False)
small_or_zero = st.one_of(num, st.just(0.0))


def minmax_reference(b1, b2, b1h, b2h, n=61):
    """Brute-force value of the documented decomposition of y1*y2: for each coordinate
    the interval between b_i and bh_i; min over min-mode coordinates (b_i <= bh_i) of
    max over max-mode coordinates, on grids containing the endpoints and 0."""

    def grid(a, b):
        lo, hi = min(a, b), max(a, b)
        g = np.linspace(lo, hi, n)
        return np.append(g, 0.0) if lo <= 0.0 <= hi else g

    g1, g2 = grid(b1, b1h), grid(b2, b2h)
    P = g1[:, None] * g2[None, :]
    o1, o2 = b1 <= b1h, b2 <= b2h
    if o1 and o2:
        return P.min()
    if not o1 and not o2:
        return P.max()
    if o1:  # y1 min mode, y2 max mode
        return P.max(axis=1).min()
    return P.max(axis=0).min()  # y2 min mode, y1 max mode


@given(small_or_zero, small_or_zero, small_or_zero, small_or_zero)
def test_d_mul_matches_brute_force_everywhere(b1, b2, b1h, b2h):
    """Comparable pairs: the exact min/max of y1*y2 over the box (eq. 47).  Pairs that
    are not comparable: the documented min-max value."""
    got = three_backends("d_mul", d_mul, [b1], [b2], [b1h], [b2h])[0]
    want = minmax_reference(b1, b2, b1h, b2h)
    assert got == pytest.approx(want, rel=1e-12, abs=1e-12)


def test_d_mul_batch_comparable_and_not():
    rng = np.random.default_rng(2)
    N = 4000
    b = rng.uniform(-5, 5, (N, 2))
    bh = rng.uniform(-5, 5, (N, 2))
    b[rng.random((N, 2)) < 0.05] = 0.0
    bh[rng.random((N, 2)) < 0.05] = 0.0
    bh[:500] = b[:500]  # degenerate: the product itself
    bh[500:1000, 0] = b[500:1000, 0]  # one degenerate coordinate
    got = three_backends("d_mul", d_mul, b[:, 0], b[:, 1], bh[:, 0], bh[:, 1])
    want = np.array([minmax_reference(*b[i], *bh[i]) for i in range(N)])
    np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(got[:500], b[:500, 0] * b[:500, 1], atol=1e-12)
    # comparable pairs against dense sampling of the whole box (no special points)
    comp = np.all(b <= bh, axis=1) | np.all(bh <= b, axis=1)
    for i in np.flatnonzero(comp)[:300]:
        g1 = np.linspace(min(b[i, 0], bh[i, 0]), max(b[i, 0], bh[i, 0]), 51)
        g2 = np.linspace(min(b[i, 1], bh[i, 1]), max(b[i, 1], bh[i, 1]), 51)
        P = g1[:, None] * g2[None, :]
        want_i = P.min() if np.all(b[i] <= bh[i]) else P.max()
        assert got[i] == pytest.approx(want_i, abs=1e-12)


@given(num, num, num, num, st.integers(0, 3), st.floats(0.0, 10.0))
def test_d_mul_monotone_everywhere(b1, b2, b1h, b2h, which, t):
    """Increasing in b = (b1, b2), decreasing in bh = (b1h, b2h), on the whole space
    (comparable or not); also continuous across the orientation switch."""
    args = [b1, b2, b1h, b2h]
    base = d_mul(*args)
    moved = list(args)
    moved[which] += t
    value = d_mul(*moved)
    if which < 2:
        assert value >= base - 1e-12 * max(1.0, abs(base))
    else:
        assert value <= base + 1e-12 * max(1.0, abs(base))


def test_d_mul_monotone_along_lines_and_continuous():
    """Sweep each argument across the others (crossing every orientation switch):
    the sequence is monotone and has no jumps larger than the Lipschitz bound."""
    rng = np.random.default_rng(3)
    s = np.linspace(-6, 6, 2401)
    for _ in range(200):
        args = rng.uniform(-4, 4, 4)
        k = rng.integers(4)
        cols = [np.full_like(s, a) for a in args]
        cols[k] = s
        v = d_mul(*cols)
        dv = np.diff(v)
        if k < 2:
            assert np.all(dv >= -1e-12)
        else:
            assert np.all(dv <= 1e-12)
        lip = np.max(np.abs(np.concatenate([args, [6.0]])))
        assert np.all(np.abs(dv) <= lip * (s[1] - s[0]) + 1e-12)


def test_d_mul_non_comparable_documented_value():
    # b1 <= b1h (min mode over [1, 2]), b2 > b2h (max mode over [3, 4]): min_y1 max_y2 = 4
    assert d_mul(1.0, 4.0, 2.0, 3.0) == 4.0
    # mirror: y2 in min mode over [1, 2], y1 max mode over [3, 4]: min_y2 max_y1 = 4
    assert d_mul(4.0, 1.0, 3.0, 2.0) == 4.0
    # both intervals contain 0: the saddle value 0
    assert d_mul(-1.0, 2.0, 1.0, -3.0) == 0.0
    # comparable: eq. (47)
    assert d_mul(-1.0, -2.0, 3.0, 4.0) == min(2.0, -4.0, -6.0, 12.0)
    assert d_mul(3.0, 4.0, -1.0, -2.0) == max(2.0, -4.0, -6.0, 12.0)


# ------------------------------------------------------------ d_square, d_abs, d_scale
@given(intervals())
def test_d_square_tight_and_sound(iv):
    a, b = iv[0] / 4, iv[1] / 4
    check_tight_and_sound("d_square", d_square, np.square, 2.0, [a], [b])


@given(intervals())
def test_d_abs_tight_and_sound(iv):
    # |.| has a kink at 0, not a zero derivative: 0 is added to the reference grid
    x, xh = iv
    v = three_backends("d_abs", d_abs, [x], [xh])[0]
    vr = three_backends("d_abs", d_abs, [xh], [x])[0]
    lo, hi = min(x, xh), max(x, xh)
    g = np.append(np.linspace(lo, hi, GRID), [0.0] if lo <= 0 <= hi else [])
    vals = np.abs(g)
    assert (v, vr) == pytest.approx((vals.min(), vals.max()) if x <= xh else (vals.max(), vals.min()), abs=1e-12)


def test_square_abs_scale_batch():
    rng = np.random.default_rng(4)
    x = rng.uniform(-5, 5, 3000)
    xh = x + rng.choice([0.0, 1.0], 3000) * rng.uniform(-6, 6, 3000)
    check_tight_and_sound("d_square", d_square, np.square, 2.0, x, xh)
    c = np.concatenate([rng.uniform(-3, 3, 2900), np.zeros(100)])
    for a, ah in ((x, xh), (xh, x)):
        got = three_backends("d_scale", d_scale, c, a, ah)
        smin, smax, _ = grid_range(lambda y: c[:, None] * y, np.minimum(a, ah), np.maximum(a, ah), 11)
        np.testing.assert_allclose(got, np.where(a <= ah, smin, smax), atol=1e-12)


@given(st.floats(-5, 5), intervals(), st.floats(0, 3), st.floats(0, 3))
def test_d_scale_tight_and_monotone(c, iv, da, dah):
    a, ah = iv
    got = three_backends("d_scale", d_scale, [c], [a], [ah])[0]
    ends = (c * a, c * ah)
    assert got == pytest.approx(min(ends) if a <= ah else max(ends), abs=1e-12)
    assert d_scale(c, a + da, ah) >= got - 1e-12
    assert d_scale(c, a, ah + dah) <= got + 1e-12


@given(intervals(), st.floats(0, 3), st.floats(0, 3))
def test_square_abs_monotone(iv, da, dah):
    x, xh = iv
    for fn in (d_square, d_abs):
        assert fn(x + da, xh) >= fn(x, xh) - 1e-9
        assert fn(x, xh + dah) <= fn(x, xh) + 1e-9


def test_linear_pieces():
    assert d_add(1.0, 2.0, 5.0, 7.0) == 3.0
    assert d_sub(1.0, 2.0, 5.0, 7.0) == 1.0 - 7.0
    assert d_neg(1.0, 5.0) == -5.0
    assert d_increasing(math.exp, 1.0, 2.0) == math.exp(1.0)
    assert d_decreasing(lambda t: -t, 1.0, 2.0) == -2.0
    # range of exp over [0, 1] and of -t over [1, 2] from the pieces
    assert interval(lambda a, ah: d_increasing(np.exp, a, ah), 0.0, 1.0) == (1.0, math.e)
    assert interval(lambda a, ah: d_neg(a, ah), 1.0, 2.0) == (-2.0, -1.0)


def test_public_pair_helpers_equal_the_single_rules():
    """sin_cos_range, excludes_zero and mul_range_pair (the joint embeddings' pieces) give
    the values of d_sin/d_cos/d_mul on random intervals, both orientations."""
    from verimpc.decomposition import d_cos, d_mul, d_sin, excludes_zero, mul_range_pair, sin_cos_range

    rng = np.random.default_rng(11)
    a, ah = rng.uniform(-3, 3, 400), rng.uniform(-3, 3, 400)
    t, th = rng.uniform(-9, 9, 400), rng.uniform(-9, 9, 400)
    lo, hi = np.minimum(t, th), np.maximum(t, th)
    smin, smax, cmin, cmax = sin_cos_range(lo, hi)
    np.testing.assert_allclose(smin, d_sin(lo, hi), atol=1e-12)
    np.testing.assert_allclose(smax, d_sin(hi, lo), atol=1e-12)
    np.testing.assert_allclose(cmin, d_cos(lo, hi), atol=1e-12)
    np.testing.assert_allclose(cmax, d_cos(hi, lo), atol=1e-12)
    assert np.array_equal(excludes_zero(a, ah), (np.minimum(a, ah) > 0) | (np.maximum(a, ah) < 0))
    o1, o2 = a <= ah, t <= th
    r, rh = np.where(o2, cmin, cmax), np.where(o2, cmax, cmin)
    first, second = mul_range_pair(a, ah, cmin, cmax, o1, o2, excludes_zero(a, ah))
    np.testing.assert_allclose(first, d_mul(a, r, ah, rh), atol=1e-12)
    np.testing.assert_allclose(second, d_mul(ah, rh, a, r), atol=1e-12)
