"""Every decomposition primitive equals the exact range of its function, by enumeration.

For a one-argument rule ``d`` and an interval ``[lo, hi]`` the pair ``(d(lo, hi), d(hi, lo))``
must be ``(min, max)`` of the function over the interval.  The expected values are the
minimum and maximum over a dense grid that contains the end points and every critical
point inside (crests/troughs of sin and cos, 0 for squares, absolute values, cosh and
even powers): for these functions the extrema lie on such points, so the grid values are
exact.  Two-argument rules are checked on boxes the same way (the grid holds the corners
and 0, resp. 1 for powers) in both orientations and in the mixed min-max mode of
:func:`verimpc.decomposition.d_mul`.  Each rule is evaluated on all three backends:
Python floats, numpy arrays and CasADi ``SX`` (they must agree).
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

import verimpc.decomposition as D

RNG_SEED = 11
N_INTERVALS = 60


def _grid(lo: float, hi: float, crit: list[float], size: int = 801) -> np.ndarray:
    pts = [p for p in crit if lo <= p <= hi]
    return np.unique(np.concatenate([np.linspace(lo, hi, size), pts, [lo, hi]]))


def _periodic(lo, hi, phase, period):
    k0, k1 = math.floor((lo - phase) / period) - 1, math.ceil((hi - phase) / period) + 1
    return [phase + k * period for k in range(k0, k1 + 1)]


def _three_backends(d, *args):
    """``d`` on floats, on numpy arrays (one element) and on CasADi SX, as floats."""
    as_float = float(d(*[float(a) for a in args]))
    as_np = float(np.asarray(d(*[np.array([a], dtype=float) for a in args])).reshape(-1)[0])
    syms = [ca.SX.sym(f"a{i}") for i in range(len(args))]
    out = d(*syms)
    fn = ca.Function("d", syms, [out if isinstance(out, ca.SX) else ca.SX(out)])
    as_ca = float(fn(*[float(a) for a in args]))
    return as_float, as_np, as_ca


def _same(a, b, tol=1e-9):
    if math.isnan(a) or math.isnan(b):
        return math.isnan(a) and math.isnan(b)
    if math.isinf(a) or math.isinf(b):
        return a == b
    return abs(a - b) <= tol * (1.0 + abs(a) + abs(b))


# rule, function, critical points(lo, hi), interval sampler(rng) -> (lo, hi)
ONE_ARG = {
    "sin": (D.d_sin, np.sin, lambda lo, hi: _periodic(lo, hi, math.pi / 2, math.pi), (-8.0, 8.0)),
    "cos": (D.d_cos, np.cos, lambda lo, hi: _periodic(lo, hi, 0.0, math.pi), (-8.0, 8.0)),
    "square": (D.d_square, np.square, lambda lo, hi: [0.0], (-3.0, 3.0)),
    "abs": (D.d_abs, np.abs, lambda lo, hi: [0.0], (-3.0, 3.0)),
    "cosh": (D.d_cosh, np.cosh, lambda lo, hi: [0.0], (-3.0, 3.0)),
    "exp": (D.d_exp, np.exp, lambda lo, hi: [], (-3.0, 3.0)),
    "atan": (D.d_atan, np.arctan, lambda lo, hi: [], (-3.0, 3.0)),
    "tanh": (D.d_tanh, np.tanh, lambda lo, hi: [], (-3.0, 3.0)),
    "neg": (D.d_neg, np.negative, lambda lo, hi: [], (-3.0, 3.0)),
    "sqrt": (D.d_sqrt, np.sqrt, lambda lo, hi: [], (0.0, 5.0)),
    "log": (D.d_log, np.log, lambda lo, hi: [], (0.01, 5.0)),
    "inv+": (D.d_inv, np.reciprocal, lambda lo, hi: [], (0.1, 4.0)),
    "inv-": (D.d_inv, np.reciprocal, lambda lo, hi: [], (-4.0, -0.1)),
    "tan": (D.d_tan, np.tan, lambda lo, hi: [], (-1.5, 1.5)),
    "scale+": (lambda a, ah: D.d_scale(1.7, a, ah), lambda x: 1.7 * x, lambda lo, hi: [], (-3.0, 3.0)),
    "scale-": (lambda a, ah: D.d_scale(-0.6, a, ah), lambda x: -0.6 * x, lambda lo, hi: [], (-3.0, 3.0)),
}
for _k in (-3, -2, -1, 0, 1, 2, 3, 4):
    _dom = (0.2, 3.0) if _k < 0 else (-3.0, 3.0)
    ONE_ARG[f"powi{_k}"] = (
        (lambda k: lambda a, ah: D.d_powi(k, a, ah))(_k),
        (lambda k: lambda x: np.power(x, float(k)))(_k),
        lambda lo, hi: [0.0],
        _dom,
    )
    if _k < 0:
        ONE_ARG[f"powi{_k}neg"] = (ONE_ARG[f"powi{_k}"][0], ONE_ARG[f"powi{_k}"][1], lambda lo, hi: [], (-3.0, -0.2))
for _r in (0.0, 1.0, 0.5, 1.5, -0.5, -2.5):
    ONE_ARG[f"powr{_r}"] = (
        (lambda r: lambda a, ah: D.d_powr(r, a, ah))(_r),
        (lambda r: lambda x: np.power(x, r))(_r),
        lambda lo, hi: [],
        (0.1, 4.0),
    )


def _intervals(rng, dom):
    lo_d, hi_d = dom
    out = []
    for _ in range(N_INTERVALS):
        a, b = np.sort(rng.uniform(lo_d, hi_d, 2))
        if rng.random() < 0.2:
            b = a  # a point interval
        out.append((float(a), float(b)))
    return out


@pytest.mark.parametrize("name", sorted(ONE_ARG))
def test_one_argument_rule_is_the_exact_range(name):
    d, f, crit, dom = ONE_ARG[name]
    rng = np.random.default_rng(RNG_SEED)
    for lo, hi in _intervals(rng, dom):
        vals = f(_grid(lo, hi, crit(lo, hi)))
        exp_min, exp_max = float(vals.min()), float(vals.max())
        cases = ((_three_backends(d, lo, hi), exp_min, "min"), (_three_backends(d, hi, lo), exp_max, "max"))
        for got, exp, label in cases:
            for backend, g in zip(("float", "numpy", "casadi"), got, strict=True):
                assert _same(g, exp), f"{name} {label} over [{lo}, {hi}] on {backend}: {g} != {exp}"


@pytest.mark.parametrize(
    ("pair", "single"),
    [
        (D.d_sin_pair, D.d_sin),
        (D.d_cos_pair, D.d_cos),
        (D.d_square_pair, D.d_square),
        (D.d_abs_pair, D.d_abs),
        (lambda a, ah: D.d_scale_pair(-1.3, a, ah), lambda a, ah: D.d_scale(-1.3, a, ah)),
        (lambda a, ah: D.d_scale_pair(0.4, a, ah), lambda a, ah: D.d_scale(0.4, a, ah)),
    ],
)
def test_pair_rules_equal_two_single_calls_in_both_orientations(pair, single):
    rng = np.random.default_rng(3)
    a = rng.uniform(-7, 7, 400)
    ah = a + rng.uniform(-3, 3, 400)
    ah[:40] = a[:40]
    first, second = pair(a, ah)
    np.testing.assert_allclose(first, single(a, ah), rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(second, single(ah, a), rtol=1e-12, atol=1e-12)
    f0, s0 = pair(float(a[0]), float(ah[0]))  # float backend
    assert _same(float(f0), float(single(a[0], ah[0]))) and _same(float(s0), float(single(ah[0], a[0])))


# ---------------------------------------------------------------- two arguments
TWO_ARG = {
    "mul": (D.d_mul, np.multiply, [0.0], [0.0], (-3.0, 3.0), (-3.0, 3.0)),
    "div+": (D.d_div, np.divide, [0.0], [], (-3.0, 3.0), (0.2, 3.0)),
    "div-": (D.d_div, np.divide, [0.0], [], (-3.0, 3.0), (-3.0, -0.2)),
    "pow": (D.d_pow, np.power, [1.0], [0.0], (0.2, 3.0), (-2.0, 2.0)),
    "fmin": (D.d_fmin, np.minimum, [], [], (-3.0, 3.0), (-3.0, 3.0)),
    "fmax": (D.d_fmax, np.maximum, [], [], (-3.0, 3.0), (-3.0, 3.0)),
    "add": (D.d_add, np.add, [], [], (-3.0, 3.0), (-3.0, 3.0)),
    "sub": (D.d_sub, np.subtract, [], [], (-3.0, 3.0), (-3.0, 3.0)),
}


def _minmax(f, g1, g2, mode1, mode2):
    """min over the min-mode coordinates of max over the max-mode ones (both min: the min,
    both max: the max)."""
    V = f(g1[:, None], g2[None, :])
    if mode1 == mode2:
        return float(V.min()) if mode1 == "min" else float(V.max())
    if mode1 == "min":  # coordinate 1 min, coordinate 2 max
        return float(V.max(axis=1).min())
    return float(V.max(axis=0).min())


@pytest.mark.parametrize("name", sorted(TWO_ARG))
def test_two_argument_rule_is_the_exact_min_max_value(name):
    d, f, crit1, crit2, dom1, dom2 = TWO_ARG[name]
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(40):
        p1 = np.sort(rng.uniform(*dom1, 2))
        p2 = np.sort(rng.uniform(*dom2, 2))
        g1, g2 = _grid(p1[0], p1[1], crit1, 201), _grid(p2[0], p2[1], crit2, 201)
        for o1 in (0, 1):
            for o2 in (0, 1):
                # orientation o = 0: (b, bh) = (lo, hi), min mode; o = 1: (hi, lo), max mode
                b1, b1h = (p1[0], p1[1]) if o1 == 0 else (p1[1], p1[0])
                b2, b2h = (p2[0], p2[1]) if o2 == 0 else (p2[1], p2[0])
                exp = _minmax(f, g1, g2, ("min", "max")[o1], ("min", "max")[o2])
                got_all = _three_backends(d, b1, b2, b1h, b2h)
                for backend, got in zip(("float", "numpy", "casadi"), got_all, strict=True):
                    assert _same(got, exp, 1e-8), f"{name} {o1}{o2} {p1} {p2} on {backend}: {got} != {exp}"


def test_mul_pair_equals_two_single_calls():
    rng = np.random.default_rng(5)
    b = rng.uniform(-2, 2, (4, 500))
    b[:, :50] = np.round(b[:, :50])  # ties and zeros
    first, second = D.d_mul_pair(*b)
    np.testing.assert_allclose(first, D.d_mul(*b), atol=1e-12)
    np.testing.assert_allclose(second, D.d_mul(b[2], b[3], b[0], b[1]), atol=1e-12)


# ---------------------------------------------------------------- poles, domains, IEEE
@pytest.mark.parametrize(
    ("d", "args", "expected"),
    [
        (D.d_inv, (-1.0, 2.0), -math.inf),  # interval contains the pole: unbounded below
        (D.d_inv, (2.0, -1.0), math.inf),
        (D.d_inv, (0.0, 0.0), math.inf),  # 1/0 (IEEE)
        (D.d_div, (1.0, -1.0, 2.0, 1.0), -math.inf),  # denominator interval [-1, 1]
        (D.d_div, (2.0, 1.0, 1.0, -1.0), math.inf),
        (D.d_tan, (1.0, 2.0), -math.inf),  # pi/2 inside
        (D.d_tan, (2.0, 1.0), math.inf),
        (lambda a, ah: D.d_powi(-1, a, ah), (-1.0, 1.0), -math.inf),
        (lambda a, ah: D.d_powi(-2, a, ah), (-1.0, 2.0), 0.25),  # min of x^-2 stays finite
        (lambda a, ah: D.d_powi(-2, a, ah), (2.0, -1.0), math.inf),
        (lambda a, ah: D.d_powi(-3, a, ah), (1.0, -1.0), math.inf),
        (D.d_sqrt, (-0.5, 1.0), math.nan),  # leaves the domain
        (D.d_log, (1.0, -0.5), math.nan),
        (D.d_log, (0.0, 1.0), -math.inf),
        (lambda a, ah: D.d_powr(0.5, a, ah), (-1.0, 1.0), math.nan),
        (lambda a, ah: D.d_powr(-0.5, a, ah), (0.0, 1.0), 1.0),  # decreasing: the value at ah
        (lambda a, ah: D.d_powr(-0.5, a, ah), (1.0, 0.0), math.inf),
        (D.d_pow, (-1.0, 2.0, 1.0, 3.0), math.nan),
        (D.d_pow, (0.0, 2.0, 1.0, 3.0), 0.0),  # base interval [0, 1]: the minimum 0 at the base 0
        (D.d_inv, (0.0, 1.0), -math.inf),  # an end point on the pole counts as containing it
        (D.d_inv, (-1.0, 0.5), -math.inf),
        (D.d_div, (1.0, 0.0, 2.0, 1.0), -math.inf),
    ],
)
def test_poles_and_domains_on_every_backend(d, args, expected):
    for backend, got in zip(("float", "numpy", "casadi"), _three_backends(d, *args), strict=True):
        assert _same(got, expected), f"{backend}: {got} != {expected}"


def test_float_helpers_follow_ieee_instead_of_raising():
    X = D._EXTRAS["scalar"]
    assert X.div(1.0, 0.0) == math.inf and X.div(-1.0, 0.0) == -math.inf and X.div(1.0, -0.0) == -math.inf
    assert math.isnan(X.div(0.0, 0.0))
    assert X.powi(0.0, -1) == math.inf and X.powi(-0.0, -1) == -math.inf and X.powi(0.0, -2) == math.inf
    assert X.powi(-2.0, 3) == -8.0 and X.powi(1e200, 3) == math.inf and X.powi(-1e200, 3) == -math.inf
    assert math.isnan(X.powr(-1.0, 0.5)) and X.powr(0.0, 0.5) == 0.0 and X.powr(0.0, -0.5) == math.inf
    assert X.powr(0.0, 0.0) == 1.0 and X.powr(4.0, 0.5) == 2.0 and X.powr(1e300, 2.0) == math.inf
    assert math.isnan(X.pow(-2.0, 0.5)) and X.pow(-2.0, 3.0) == -8.0 and X.pow(0.0, -1.0) == math.inf
    assert X.pow(-0.0, -1.0) == -math.inf and X.pow(0.0, -2.0) == math.inf and X.pow(10.0, 400.0) == math.inf
    assert math.isnan(X.pow(math.nan, 1.0)) and math.isnan(X.pow(1.0, math.nan))
    assert X.pow(0.0, 0.5) == 0.0 and X.pow(0.25, 0.5) == 0.5 and X.pow(-0.0, -2.0) == math.inf
    assert X.pow(-0.0, -3.0) == -math.inf and X.pow(-1e200, 3.0) == -math.inf
    assert X.powi(-0.0, -2) == math.inf and X.powi(-1e200, 2) == math.inf and X.powi(-0.0, -3) == -math.inf
    assert X.sign(0.5) == 1.0 and X.sqrt(0.0) == 0.0 and X.div(-2.0, 0.0) == -math.inf
    assert [X.sign(v) for v in (2.0, -3.0, 0.0)] == [1.0, -1.0, 0.0] and math.isnan(X.sign(math.nan))
    assert math.isnan(X.sqrt(-1.0)) and X.sqrt(4.0) == 2.0
    assert X.log(0.0) == -math.inf and math.isnan(X.log(-1.0)) and X.log(math.e) == pytest.approx(1.0)
    assert X.acosh(1.0) == 0.0 and X.acosh(math.inf) == math.inf and math.isnan(X.acosh(0.5))
    assert X.asin(-1.0) == -math.pi / 2 and X.asin(1.0) == math.pi / 2 and math.isnan(X.asin(1.5))
    assert X.acos(-1.0) == math.pi and X.acos(1.0) == 0.0 and X.acos(0.0) == pytest.approx(math.pi / 2)
    assert X.atanh(-1.0) == -math.inf and X.atanh(1.0) == math.inf and math.isnan(X.atanh(math.nan))
    assert X.log1p(-1.0) == -math.inf and X.log1p(0.0) == 0.0 and math.isnan(X.log1p(-2.0))


# ---------------------------------------------------------------- automatic decompositions (verimpc.auto)
def _auto_model():
    def f(x, u, w):
        return ca.vertcat(ca.sin(x[1]) * w[0] + u[0], x[0] * ca.cos(w[0]) + ca.tanh(x[1]) - ca.exp(-x[0] * 0.0))

    def f_np(x1, x2, u, w):
        return np.sin(x2) * w + u, x1 * np.cos(w) + np.tanh(x2) - 1.0

    return f, f_np


@pytest.mark.parametrize("method", ["natural", "best", "jacobian"])
def test_auto_decomposition_is_the_exact_face_range_for_single_occurrences(method):
    """Component i of delta(x, u, w, xh, wh) is the minimum of f_i over the box with x_i held
    at its face x_i (the upper half: the maximum with x_i = xh_i).  Here every interval
    variable occurs once in each f_i, so the natural rule (and "best") is exact and the
    Jacobian rule an enclosure; the expected values come from a dense grid with the
    critical points of sin and cos."""
    from verimpc.auto import mixed_monotone

    f, f_np = _auto_model()
    sysm = mixed_monotone(f, 2, 1, 1, method=method)
    rng = np.random.default_rng(4)
    for _ in range(25):
        x = rng.uniform(-2, 2, 2)
        xh = x + rng.uniform(0, 1.5, 2)
        w, wh = sorted(rng.uniform(-2, 2, 2))
        u = rng.uniform(-1, 1, 1)
        lo = np.asarray(sysm.delta(x, u, np.array([w]), xh, np.array([wh])), dtype=float).reshape(-1)
        hi = np.asarray(sysm.delta(xh, u, np.array([wh]), x, np.array([w])), dtype=float).reshape(-1)
        gx2 = _grid(x[1], xh[1], _periodic(x[1], xh[1], math.pi / 2, math.pi), 301)
        gx1 = _grid(x[0], xh[0], [], 301)
        gw = _grid(w, wh, _periodic(w, wh, 0.0, math.pi), 301)
        f1 = f_np(0.0, gx2[:, None], u[0], gw[None, :])[0]
        f2_lo = f_np(gx1[:, None], x[1], u[0], gw[None, :])[1]  # x2 held at its lower face
        f2_hi = f_np(gx1[:, None], xh[1], u[0], gw[None, :])[1]  # ... at its upper face
        exact_lo = np.array([f1.min(), f2_lo.min()])
        exact_hi = np.array([f1.max(), f2_hi.max()])
        if method == "jacobian":
            assert np.all(lo <= exact_lo + 1e-9) and np.all(hi >= exact_hi - 1e-9)
        else:
            np.testing.assert_allclose(lo, exact_lo, atol=1e-9)
            np.testing.assert_allclose(hi, exact_hi, atol=1e-9)
        # the joint embedding returns both halves
        e_lo, e_hi = sysm.embedding(x, xh, u, np.array([w]), np.array([wh]))
        np.testing.assert_allclose(np.asarray(e_lo, dtype=float).reshape(-1), lo, atol=1e-12)
        np.testing.assert_allclose(np.asarray(e_hi, dtype=float).reshape(-1), hi, atol=1e-12)
        # condition (1): a point box gives f
        fx = np.asarray(sysm.f(x, u, np.array([w])), dtype=float).reshape(-1)
        at = np.asarray(sysm.delta(x, u, np.array([w]), x, np.array([w])), dtype=float).reshape(-1)
        np.testing.assert_allclose(at, fx, atol=1e-12)


# ---------------------------------------------------------------- ties: the switching points of every rule
TIE_INTERVALS = [(0.0, 1.3), (-1.3, 0.0), (0.0, 0.0), (0.7, 0.7), (-0.7, -0.7), (-1.1, 1.1), (1.5, 1.5)]


@pytest.mark.parametrize("name", sorted(ONE_ARG))
def test_one_argument_rule_at_ties_and_zeros(name):
    """End points on 0 and point intervals (where an orientation or a zero test switches)."""
    d, f, crit, dom = ONE_ARG[name]
    for lo, hi in TIE_INTERVALS:
        lo, hi = min(max(lo, dom[0]), dom[1]), min(max(hi, dom[0]), dom[1])
        if lo > hi:
            continue
        vals = f(_grid(lo, hi, crit(lo, hi)))
        for got, exp in ((_three_backends(d, lo, hi), vals.min()), (_three_backends(d, hi, lo), vals.max())):
            for g in got:
                assert _same(g, float(exp)), f"{name} on [{lo}, {hi}]: {g} != {exp}"


@pytest.mark.parametrize("name", ["mul", "div+", "div-", "pow", "fmin", "fmax"])
def test_two_argument_rule_at_ties_and_zeros(name):
    d, f, crit1, crit2, dom1, dom2 = TWO_ARG[name]
    ends1 = sorted({min(max(v, dom1[0]), dom1[1]) for v in (-1.0, 0.0, 1.0, 2.0)})
    ends2 = sorted({min(max(v, dom2[0]), dom2[1]) for v in (-1.0, 0.0, 1.0, 2.0)})
    for a in ends1:
        for b in ends1:
            for c in ends2:
                for e in ends2:
                    p1, p2 = (min(a, b), max(a, b)), (min(c, e), max(c, e))
                    g1, g2 = _grid(*p1, crit1, 41), _grid(*p2, crit2, 41)
                    for o1 in (0, 1):
                        for o2 in (0, 1):
                            b1, b1h = p1 if o1 == 0 else p1[::-1]
                            b2, b2h = p2 if o2 == 0 else p2[::-1]
                            exp = _minmax(f, g1, g2, ("min", "max")[o1], ("min", "max")[o2])
                            got = float(np.asarray(d(*(np.array([v]) for v in (b1, b2, b1h, b2h)))).reshape(-1)[0])
                            assert _same(got, exp, 1e-8), f"{name} {(b1, b2, b1h, b2h)}: {got} != {exp}"
                            pair = D.d_mul_pair if name == "mul" else None
                            if pair is not None:
                                first, second = pair(np.array([b1]), np.array([b2]), np.array([b1h]), np.array([b2h]))
                                assert _same(float(first[0]), exp, 1e-8)
                                exp2 = _minmax(f, g1, g2, ("max", "min")[o1], ("max", "min")[o2])
                                assert _same(float(second[0]), exp2, 1e-8)
