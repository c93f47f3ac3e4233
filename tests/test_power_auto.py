"""Power tests of verimpc.auto: constant folding, the Jacobian rules, graph analysis and shapes.

Expected values are closed forms (numpy/math on the operation), brute force over a dense
grid of the box, or the documented centred mean-value width ``sum_j max|df/dw_j| * h_j``
with the true derivative maximised over a grid; none is read off the implementation.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest

from verimpc.auto import mixed_monotone
from verimpc.auto.graph import Graph, trace

# ---------------------------------------------------------------- constant folding
FOLD_CASES = [
    ("add", (2.0, 3.0), None, 5.0),
    ("sub", (2.0, 3.0), None, -1.0),
    ("mul", (2.0, 3.0), None, 6.0),
    ("div", (3.0, 2.0), None, 1.5),
    ("neg", (2.0,), None, -2.0),
    ("twice", (1.5,), None, 3.0),
    ("powi", (2.0,), 3, 8.0),
    ("powr", (4.0,), 2.5, 32.0),
    ("pow", (2.0, 0.5), None, math.sqrt(2.0)),
    ("sqrt", (2.0,), None, math.sqrt(2.0)),
    ("exp", (0.7,), None, math.exp(0.7)),
    ("log", (0.7,), None, math.log(0.7)),
    ("sin", (0.7,), None, math.sin(0.7)),
    ("cos", (0.7,), None, math.cos(0.7)),
    ("tan", (0.7,), None, math.tan(0.7)),
    ("atan", (0.7,), None, math.atan(0.7)),
    ("tanh", (0.7,), None, math.tanh(0.7)),
    ("fabs", (-0.7,), None, 0.7),
    ("fmin", (0.7, -0.2), None, -0.2),
    ("fmax", (0.7, -0.2), None, 0.7),
    ("sinh", (0.7,), None, math.sinh(0.7)),
    ("cosh", (0.7,), None, math.cosh(0.7)),
    ("asinh", (0.7,), None, math.asinh(0.7)),
    ("acosh", (1.7,), None, math.acosh(1.7)),
    ("asin", (0.7,), None, math.asin(0.7)),
    ("acos", (0.7,), None, math.acos(0.7)),
    ("atanh", (0.7,), None, math.atanh(0.7)),
    ("erf", (0.7,), None, math.erf(0.7)),
    ("expm1", (0.7,), None, math.expm1(0.7)),
    ("log1p", (0.7,), None, math.log1p(0.7)),
    ("floor", (-0.7,), None, -1.0),
    ("ceil", (-0.7,), None, 0.0),
    ("sign", (-0.7,), None, -1.0),
    ("lt", (2.0, 3.0), None, 1.0),
    ("lt", (3.0, 3.0), None, 0.0),
    ("lt", (4.0, 3.0), None, 0.0),
    ("le", (3.0, 3.0), None, 1.0),
    ("le", (2.0, 3.0), None, 1.0),
    ("le", (4.0, 3.0), None, 0.0),
    ("not", (0.0,), None, 1.0),
    ("not", (1.0,), None, 0.0),
    ("not", (2.0,), None, 0.0),
]
# every truth table entry of and/or, with a "true" value of 2 (nonzero, not 1) too
for _a in (0.0, 1.0, 2.0):
    for _b in (0.0, 1.0, 2.0):
        FOLD_CASES.append(("and", (_a, _b), None, float(_a != 0 and _b != 0)))
        FOLD_CASES.append(("or", (_a, _b), None, float(_a != 0 or _b != 0)))
for _c in (0.0, 1.0, 2.0):
    FOLD_CASES.append(("ifz", (_c, 5.0), None, 5.0 if _c != 0 else 0.0))


@pytest.mark.parametrize(("op", "args", "value", "expected"), FOLD_CASES)
def test_constant_folding_matches_closed_form(op, args, value, expected):
    g = Graph(1, 1, 1)
    node = g.add(op, *[g.const(a) for a in args], value=value)
    assert g.is_const(node)
    assert g.value(node) == pytest.approx(expected, rel=1e-15, abs=0.0)


def test_folding_keeps_ieee_semantics():
    g = Graph(1, 1, 1)
    assert g.value(g.add("div", g.const(1.0), g.const(0.0))) == math.inf
    assert math.isnan(g.value(g.add("log", g.const(-1.0))))
    assert g.value(g.add("twice", g.const(-0.25))) == -0.5


# ---------------------------------------------------------------- graph analysis
def test_cone_is_the_reachable_set_in_topological_order():
    g = trace(lambda x, u, w: [ca.sin(x[0]) * w[0] + u[0], x[1] ** 2], 2, 1, 1)
    for roots in ([g.outputs[0]], [g.outputs[1]], list(g.outputs)):
        # brute-force reachability by repeated expansion
        reach = set(roots)
        while True:
            more = {a for i in reach for a in g.nodes[i].args} - reach
            if not more:
                break
            reach |= more
        order = g.cone(roots)
        assert sorted(order) == sorted(reach)
        assert len(order) == len(set(order))
        pos = {i: k for k, i in enumerate(order)}
        for i in order:
            for a in g.nodes[i].args:
                assert pos[a] < pos[i]
    # the cone of output 1 (x1**2) holds no w and no sin
    ops = {g.nodes[i].op for i in g.cone([g.outputs[1]])}
    assert "w" not in ops and "sin" not in ops and "x" in ops


def test_leaf_of_bit_maps_state_then_disturbance_bits():
    g = Graph(2, 1, 3)
    assert [g.leaf_of_bit(b) for b in range(5)] == [g.x[0], g.x[1], g.w[0], g.w[1], g.w[2]]
    assert [g.nodes[g.leaf_of_bit(b)].op for b in range(5)] == ["x", "x", "w", "w", "w"]
    assert g.leaf_bits(0b10110) == [1, 2, 4]


# ---------------------------------------------------------------- jacobian rules
def _jac_ends(f, p, lo, hi, method="jacobian"):
    system = mixed_monotone(lambda x, u, w: [f(*[w[k] for k in range(p)])], 1, 1, p, method=method)
    z = [0.0]
    a = system.delta(z, z, list(lo), z, list(hi))[0]
    b = system.delta(z, z, list(hi), z, list(lo))[0]
    return float(a), float(b)


# (name, f, derivative, box)
UNARY = [
    ("sqrt", np.sqrt, lambda t: 0.5 / np.sqrt(t), (0.5, 0.9)),
    ("exp", np.exp, np.exp, (-0.4, 0.3)),
    ("log", np.log, lambda t: 1 / t, (0.5, 0.9)),
    ("sin", np.sin, np.cos, (0.2, 0.6)),
    ("cos", np.cos, lambda t: -np.sin(t), (0.2, 0.6)),
    ("tan", np.tan, lambda t: 1 + np.tan(t) ** 2, (0.2, 0.6)),
    ("atan", np.arctan, lambda t: 1 / (1 + t * t), (0.2, 0.6)),
    ("tanh", np.tanh, lambda t: 1 - np.tanh(t) ** 2, (0.2, 0.6)),
    ("fabs", np.abs, np.sign, (-0.6, -0.2)),
    ("sinh", np.sinh, np.cosh, (0.2, 0.6)),
    ("cosh", np.cosh, np.sinh, (0.2, 0.6)),
    ("asinh", np.arcsinh, lambda t: 1 / np.sqrt(1 + t * t), (0.2, 0.6)),
    ("acosh", np.arccosh, lambda t: 1 / np.sqrt(t * t - 1), (1.5, 1.9)),
    ("asin", np.arcsin, lambda t: 1 / np.sqrt(1 - t * t), (0.2, 0.6)),
    ("acos", np.arccos, lambda t: -1 / np.sqrt(1 - t * t), (0.2, 0.6)),
    ("atanh", np.arctanh, lambda t: 1 / (1 - t * t), (0.2, 0.6)),
    ("erf", lambda t: np.vectorize(math.erf)(t), lambda t: 2 / math.sqrt(math.pi) * np.exp(-t * t), (0.2, 0.6)),
    ("expm1", np.expm1, np.exp, (0.2, 0.6)),
    ("log1p", np.log1p, lambda t: 1 / (1 + t), (0.2, 0.6)),
    ("cube", lambda t: t**3, lambda t: 3 * t * t, (0.4, 0.8)),
    ("recip", lambda t: 1 / t, lambda t: -1 / (t * t), (0.4, 0.8)),
    ("pow2.5", lambda t: t**2.5, lambda t: 2.5 * t**1.5, (0.4, 0.8)),
]
_CA = {
    "erf": ca.erf,
    "asinh": ca.asinh,
    "acosh": ca.acosh,
    "atanh": ca.atanh,
    "expm1": ca.expm1,
    "log1p": ca.log1p,
    "fabs": ca.fabs,
    "cube": lambda t: t**3,
    "recip": lambda t: 1 / t,
    "pow2.5": lambda t: t**2.5,
    "asin": ca.asin,
    "acos": ca.acos,
    "atan": ca.atan,
}


@pytest.mark.parametrize(("name", "f", "df", "box"), UNARY, ids=[c[0] for c in UNARY])
def test_jacobian_rule_is_sound_and_has_the_mean_value_width(name, f, df, box):
    fca = _CA.get(name) or getattr(ca, name)
    a, b = box
    lo, hi = _jac_ends(fca, 1, [a], [b])
    grid = np.linspace(a, b, 2001)
    vals = f(grid)
    assert lo <= vals.min() + 1e-12 and hi >= vals.max() - 1e-12
    # centred form: f(c) -/+ max|f'| r, so the width is max|f'| * (b - a) and the centre f(c)
    dmax = np.abs(df(grid)).max()
    assert hi - lo == pytest.approx(dmax * (b - a), rel=1e-6)
    assert 0.5 * (lo + hi) == pytest.approx(float(f(np.array([0.5 * (a + b)]))[0]), rel=1e-9, abs=1e-12)
    # a degenerate box gives f itself
    lo0, hi0 = _jac_ends(fca, 1, [a], [a])
    assert lo0 == pytest.approx(float(f(np.array([a]))[0]), rel=1e-12)
    assert hi0 == pytest.approx(lo0, rel=1e-12)


# two-argument operations: (name, f, partial derivatives, box)
BINARY = [
    ("mul", lambda s, t: s * t, lambda s, t: (t, s), ((0.5, 0.9), (-0.8, -0.3))),
    ("div", lambda s, t: s / t, lambda s, t: (1 / t, -s / (t * t)), ((0.5, 0.9), (1.2, 1.6))),
    ("pow", lambda s, t: s**t, lambda s, t: (t * s ** (t - 1), np.log(s) * s**t), ((1.2, 1.5), (0.5, 0.9))),
    ("fmin", np.fmin, lambda s, t: (np.where(s <= t, 1.0, 0.0), np.where(s <= t, 0.0, 1.0)), ((0.2, 0.4), (0.6, 0.9))),
    ("fmax", np.fmax, lambda s, t: (np.where(s >= t, 1.0, 0.0), np.where(s >= t, 0.0, 1.0)), ((0.2, 0.4), (0.6, 0.9))),
    ("fmin2", np.fmin, lambda s, t: (np.where(s <= t, 1.0, 0.0), np.where(s <= t, 0.0, 1.0)), ((0.6, 0.9), (0.2, 0.4))),
    ("fmax2", np.fmax, lambda s, t: (np.where(s >= t, 1.0, 0.0), np.where(s >= t, 0.0, 1.0)), ((0.6, 0.9), (0.2, 0.4))),
]
_CA2 = {
    "mul": lambda s, t: s * t,
    "div": lambda s, t: s / t,
    "pow": lambda s, t: s**t,
    "fmin": ca.fmin,
    "fmax": ca.fmax,
    "fmin2": ca.fmin,
    "fmax2": ca.fmax,
}


@pytest.mark.parametrize(("name", "f", "df", "box"), BINARY, ids=[c[0] for c in BINARY])
def test_jacobian_rule_of_two_arguments(name, f, df, box):
    (a0, b0), (a1, b1) = box
    lo, hi = _jac_ends(_CA2[name], 2, [a0, a1], [b0, b1])
    S, T = np.meshgrid(np.linspace(a0, b0, 201), np.linspace(a1, b1, 201))
    vals = f(S, T)
    assert lo <= vals.min() + 1e-12 and hi >= vals.max() - 1e-12
    ds, dt = df(S, T)
    width = np.abs(ds).max() * (b0 - a0) + np.abs(dt).max() * (b1 - a1)
    assert hi - lo == pytest.approx(width, rel=1e-6)
    assert 0.5 * (lo + hi) == pytest.approx(float(f(0.5 * (a0 + b0), 0.5 * (a1 + b1))), rel=1e-9)


def test_best_is_the_tighter_of_natural_and_jacobian_per_end():
    # w0*w1 - w0 on a box where natural (dependency) and jacobian differ
    fca = lambda s, t: s * t - s  # noqa: E731
    box_lo, box_hi = [0.9, 1.0], [1.1, 1.2]
    nat = _jac_ends(fca, 2, box_lo, box_hi, method="natural")
    jac = _jac_ends(fca, 2, box_lo, box_hi, method="jacobian")
    best = _jac_ends(fca, 2, box_lo, box_hi, method="best")
    assert nat != pytest.approx(jac)
    assert best[0] == pytest.approx(max(nat[0], jac[0]), rel=1e-12)
    assert best[1] == pytest.approx(min(nat[1], jac[1]), rel=1e-12)
    S, T = np.meshgrid(np.linspace(0.9, 1.1, 101), np.linspace(1.0, 1.2, 101))
    vals = S * T - S
    assert best[0] <= vals.min() + 1e-12 and best[1] >= vals.max() - 1e-12


def test_jacobian_uses_the_face_value_of_the_own_state():
    # f0 = x0 * w0 + x1**2, f1 = sin(x0) - x1 * w0: component i holds x_i at its face
    f = lambda x, u, w: [x[0] * w[0] + x[1] ** 2, ca.sin(x[0]) - x[1] * w[0]]  # noqa: E731
    x, xh = np.array([0.2, -0.3]), np.array([0.5, 0.1])
    w, wh = np.array([0.4]), np.array([0.7])
    for method in ("natural", "jacobian", "best"):
        system = mixed_monotone(f, 2, 1, 1, method=method)
        lo = system.delta(x, [0.0], w, xh, wh)
        hi = system.delta(xh, [0.0], wh, x, w)
        g1, g2 = np.linspace(0, 1, 41), np.linspace(0, 1, 41)
        for i in range(2):
            for face, fv in ((lo, x[i]), (hi, xh[i])):
                vals = []
                for s in g1:
                    for t in g2:
                        xx = x + s * (xh - x)
                        xx[i] = fv
                        ww = w + t * (wh - w)
                        vals.append([xx[0] * ww[0] + xx[1] ** 2, math.sin(xx[0]) - xx[1] * ww[0]][i])
                if face is lo:
                    assert lo[i] <= min(vals) + 1e-12
                else:
                    assert hi[i] >= max(vals) - 1e-12
        # degenerate boxes give f
        pt = system.delta(x, [0.0], w, x, w)
        assert pt == pytest.approx([x[0] * w[0] + x[1] ** 2, math.sin(x[0]) - x[1] * w[0]], rel=1e-12)


# ---------------------------------------------------------------- shapes and literals
def test_constant_and_input_only_components_keep_the_batch_axes():
    f = lambda x, u, w: [ca.SX(1.5) + 0 * x[0], u[0] * 2.0, x[0] * w[0]]  # noqa: E731
    system = mixed_monotone(f, 3, 1, 1)
    N = 4
    X = np.linspace(0, 1, 3 * N).reshape(N, 3)
    W = np.linspace(0.1, 0.4, N).reshape(N, 1)
    out = system.delta(X, np.array([0.5]), W, X + 0.1, W + 0.1)
    assert out.shape == (N, 3)
    assert np.all(out[:, 0] == 1.5) and np.all(out[:, 1] == 1.0)
    lo_emb, hi_emb = system.embedding(X, X + 0.1, np.array([0.5]), W, W + 0.1)
    assert lo_emb.shape == hi_emb.shape == (N, 3)
    # an unbatched call stays unbatched
    single = system.delta(X[0], [0.5], W[0], X[0] + 0.1, W[0] + 0.1)
    assert np.shape(single) == (3,)
    # and a batch of shape (2, 2)
    out2 = system.delta(X.reshape(2, 2, 3), np.array([0.5]), W.reshape(2, 2, 1), X.reshape(2, 2, 3), W.reshape(2, 2, 1))
    assert out2.shape == (2, 2, 3)
    assert out2[..., 2] == pytest.approx((X[:, 0] * W[:, 0]).reshape(2, 2), rel=1e-12)


def test_negative_and_infinite_literals():
    f = lambda x, u, w: [  # noqa: E731
        w[0] * (-2.5) + (-0.75) + ca.fmin(w[0], math.inf) + ca.fmax(w[0], -math.inf) + 1e-300 * w[0]
    ]
    for method in ("natural", "jacobian"):
        system = mixed_monotone(f, 1, 1, 1, method=method)
        for t in (-1.3, 0.0, 2.2):
            expected = -2.5 * t - 0.75 + t + t + 1e-300 * t
            assert system.delta([0.0], [0.0], [t], [0.0], [t])[0] == pytest.approx(expected, rel=1e-12, abs=1e-15)


# ---------------------------------------------------------------- graph simplification rules
def test_simplifications_give_the_algebraic_identities():
    g = Graph(2, 1, 1)
    x, y = g.x
    zero, one = g.zero, g.one
    two, minus1 = g.const(2.0), g.const(-1.0)
    op = lambda i: g.nodes[i].op  # noqa: E731
    assert g.add("add", x, zero) == x and g.add("add", zero, x) == x
    assert op(g.add("add", x, one)) == "add" and op(g.add("add", one, x)) == "add"
    assert g.add("sub", x, zero) == x
    assert op(g.add("sub", x, one)) == "sub"
    neg = g.add("sub", zero, x)
    assert op(neg) == "neg" and g.nodes[neg].args == (x,)
    assert g.add("mul", zero, x) == zero and g.add("mul", x, zero) == zero
    assert g.add("mul", one, x) == x and g.add("mul", x, one) == x
    assert op(g.add("mul", x, two)) == "mul" and op(g.add("mul", two, x)) == "mul"
    for prod in (g.add("mul", minus1, x), g.add("mul", x, minus1)):
        assert op(prod) == "neg" and g.nodes[prod].args == (x,)
    sq = g.add("mul", x, x)
    assert op(sq) == "powi" and g.nodes[sq].value == 2 and g.nodes[sq].args == (x,)
    assert op(g.add("mul", x, y)) == "mul"
    cube = g.add("mul", sq, x)
    assert op(cube) == "powi" and g.nodes[cube].value == 3
    assert g.add("div", x, one) == x
    assert op(g.add("div", x, two)) == "div"
    assert g.add("div", zero, two) == zero
    assert op(g.add("div", zero, x)) == "div"  # 0/x is nan at x = 0: kept
    assert op(g.add("div", one, two)) == "const"
    assert g.add("div", x, x) == one
    inv = g.add("div", one, x)
    assert op(inv) == "powi" and g.nodes[inv].value == -1
    assert op(g.add("div", two, x)) == "div"
    assert g.add("div", cube, x) == sq
    assert g.add("neg", g.add("neg", x)) == x
    # (x**2)**3 = x**6; x**1 = x; x**0 = 1
    p6 = g.add("powi", sq, value=3)
    assert g.nodes[p6].args == (x,) and g.nodes[p6].value == 6
    assert g.add("powi", x, value=1) == x and g.add("powi", x, value=0) == one
    assert op(g.add("powr", x, value=64.0)) == "powi"
    assert op(g.add("powr", x, value=-64.0)) == "powi"
    assert op(g.add("powr", x, value=65.0)) == "powr"
    assert op(g.add("powr", x, value=0.5)) == "sqrt"
    assert op(g.add("powr", x, value=1.5)) == "powr"
    pr = g.add("pow", x, g.const(1.5))
    assert op(pr) == "powr" and g.nodes[pr].value == 1.5
    assert op(g.add("pow", x, y)) == "pow"
    # hash consing: the same expression is one node
    assert g.add("add", x, y) == g.add("add", x, y)
    assert g.add("sel", one, two, x, y) != g.add("sel", two, one, x, y)


def test_dependency_masks_and_discontinuity_flags():
    g = Graph(2, 1, 2)
    x0, x1 = g.x
    (u0,) = g.u
    w0, w1 = g.w
    s = g.add("add", g.add("mul", x1, w1), u0)
    assert g.deps[s] == (1 << 1) | (1 << 3)
    assert g.deps[g.add("sin", u0)] == 0 and g.deps[g.add("mul", x0, w0)] == 0b0101
    assert g.discontinuous[s] is None
    fl = g.add("floor", x0)
    assert g.discontinuous[fl] == "floor"
    assert g.discontinuous[g.add("add", g.add("sin", x1), fl)] == "floor"
    # a discontinuous operation of an input only is exact: not flagged
    assert g.discontinuous[g.add("floor", u0)] is None
    lt = g.add("lt", x0, w0)
    assert g.discontinuous[g.add("and", lt, g.add("le", x1, w1))] == "lt"
    with pytest.raises(ValueError, match="non-boolean.*'sin'"):
        g.add("and", lt, g.add("sin", x0))
    with pytest.raises(ValueError, match="non-boolean.*'add'"):
        g.add("not", s)
    assert g.nodes[g.add("or", lt, g.one)].op == "or"
    with pytest.raises(ValueError, match=r"operation 'mul'"):
        g.add("ifz", g.add("mul", x0, w0), lt)
    assert g.nodes[g.add("ifz", lt, s)].op == "ifz"


# ---------------------------------------------------------------- entry point
def test_best_falls_back_per_component_and_keeps_the_jacobian_for_the_others():
    f = lambda x, u, w: [ca.floor(x[0]) + w[0], w[0] * w[1] - w[0]]  # noqa: E731
    best = mixed_monotone(f, 2, 1, 2, method="best")
    nat = mixed_monotone(f, 2, 1, 2, method="natural")
    g = lambda x, u, w: [x[0] + w[0], w[0] * w[1] - w[0]]  # noqa: E731
    jac = mixed_monotone(g, 2, 1, 2, method="jacobian")
    x, xh = np.array([0.3, 0.0]), np.array([0.6, 0.0])
    w, wh = np.array([0.9, 1.0]), np.array([1.1, 1.2])
    b = best.delta(x, [0.0], w, xh, wh)
    n_ = nat.delta(x, [0.0], w, xh, wh)
    j = jac.delta(x, [0.0], w, xh, wh)
    assert b[0] == pytest.approx(math.floor(0.3) + 0.9)
    assert n_[1] < j[1]  # the jacobian end is the tighter one here
    assert b[1] == pytest.approx(j[1], rel=1e-12)
    with pytest.raises(ValueError, match="component 0 uses the discontinuous operation 'floor'"):
        mixed_monotone(f, 2, 1, 2, method="jacobian")


def test_casadi_function_input_gives_a_vector_field_and_a_name():
    xs, us, ws = ca.SX.sym("x", 2), ca.SX.sym("u", 1), ca.SX.sym("w", 1)
    F = ca.Function("pend", [xs, us, ws], [ca.vertcat(xs[1], -ca.sin(xs[0]) + us[0] * ws[0])])
    system = mixed_monotone(F, 2, 1, 1)
    assert system.name == "pend (automatic)"
    v = np.asarray(system.f([0.4, -0.2], [0.5], [0.3]), dtype=float).ravel()
    assert v == pytest.approx([-0.2, -math.sin(0.4) + 0.15], rel=1e-12)
    anon = mixed_monotone(lambda x, u, w: [x[0]], 1, 0, 0)
    assert anon.name == "<lambda> (automatic)"


@pytest.mark.parametrize(
    "ret",
    [
        lambda x: [x[0], 1.0, 2],
        lambda x: np.array([x[0] * 2, x[1], x[0] + 2.0], dtype=object),
        lambda x: ca.vertcat(x[0], x[1], 3.0),
    ],
    ids=["list-with-numbers", "object-array", "SX-column"],
)
def test_output_forms_of_f_are_read_as_a_column(ret):
    system = mixed_monotone(lambda x, u, w: ret(x), 3, 0, 0)
    z = np.zeros(0)
    pt = [0.25, -0.5, 0.0]
    out = system.delta(np.array(pt), z, z, np.array(pt), z)
    # the same expression evaluated on plain floats
    expected = [float(v) for v in (ret(pt) if not isinstance(ret(pt), ca.DM) else ret(ca.DM(pt)).full().ravel())]
    assert out == pytest.approx(expected, rel=1e-12)


def test_constant_outputs_as_numpy_arrays():
    system = mixed_monotone(lambda x, u, w: np.array([1.5, -2.0]), 2, 0, 0)
    z = np.zeros(0)
    assert system.delta(np.zeros(2), z, z, np.ones(2), z) == pytest.approx([1.5, -2.0])
    system1 = mixed_monotone(lambda x, u, w: 0.75, 1, 0, 0)
    assert system1.delta(np.zeros(1), z, z, np.ones(1), z) == pytest.approx([0.75])


# singular boxes under both methods: a pole gives -inf/+inf (or nan), a domain violation nan, never finite
SINGULAR = [
    ("recip", lambda t: 1 / t, (-1.0, 1.0), "pole"),
    ("recip-edge", lambda t: 1 / t, (0.0, 1.0), "pole"),
    ("inv2", lambda t: t**-2, (-1.0, 1.0), "pole"),
    ("inv3", lambda t: t**-3, (-0.5, 1.0), "pole"),
    ("2/t", lambda t: 2.0 / t, (-1.0, 1.0), "pole"),
    ("-2/t", lambda t: -2.0 / t, (-1.0, 1.0), "pole"),
    ("log-edge", ca.log, (0.0, 1.0), "pole"),
    ("log-out", ca.log, (-0.5, 1.0), "domain"),
    ("log1p-edge", ca.log1p, (-1.0, 0.0), "pole"),
    ("log1p-out", ca.log1p, (-1.5, 0.0), "domain"),
    ("sqrt-out", ca.sqrt, (-0.5, 1.0), "domain"),
    ("powr-neg-edge", lambda t: t**-1.5, (0.0, 1.0), "pole"),
    ("powr-out", lambda t: t**1.5, (-0.5, 1.0), "domain"),
    ("acosh-out", ca.acosh, (0.5, 2.0), "domain"),
    ("asin-out", ca.asin, (-0.5, 1.5), "domain"),
    ("atanh-edge", ca.atanh, (0.0, 1.0), "pole"),
    ("atanh-out", ca.atanh, (0.0, 1.5), "domain"),
]


@pytest.mark.parametrize("method", ["natural", "jacobian"])
@pytest.mark.parametrize(("name", "f", "box", "kind"), SINGULAR, ids=[c[0] for c in SINGULAR])
def test_singular_boxes_never_give_a_finite_bound(method, name, f, box, kind):
    lo, hi = _jac_ends(f, 1, [box[0]], [box[1]], method=method)
    if kind == "domain":
        assert math.isnan(lo) and math.isnan(hi)
    else:
        assert lo == -math.inf or math.isnan(lo)
        assert hi == math.inf or math.isnan(hi)
        assert not (math.isnan(lo) and math.isnan(hi))


def test_jacobian_near_a_domain_edge_stays_finite_and_sound():
    # log1p on [-0.9, 0]: the edge -1 is outside the box, so the bounds are finite
    lo, hi = _jac_ends(ca.log1p, 1, [-0.9], [0.0])
    assert math.isfinite(lo) and math.isfinite(hi)
    grid = np.log1p(np.linspace(-0.9, 0.0, 1001))
    assert lo <= grid.min() and hi >= grid.max()
    # mean-value width: max|1/(1+t)| * 0.9 = 10 * 0.9
    assert hi - lo == pytest.approx(9.0, rel=1e-9)
    # acosh on [1.5, 2] and sqrt on [0.25, 1] likewise
    for f, (a, b), dmax in ((ca.acosh, (1.5, 2.0), 1 / math.sqrt(1.25)), (ca.sqrt, (0.25, 1.0), 1.0)):
        lo, hi = _jac_ends(f, 1, [a], [b])
        assert hi - lo == pytest.approx(dmax * (b - a), rel=1e-9)


def test_logical_and_of_comparisons_in_if_else():
    # f = 1 if (w0 < 0.5 and w1 < 0.5) else 0, natural rule: exact range over each box
    f = lambda x, u, w: [ca.if_else(ca.logic_and(w[0] < 0.5, w[1] < 0.5), 1.0, 0.0)]  # noqa: E731
    system = mixed_monotone(f, 1, 1, 2)
    z = [0.0]
    for box in (((0.0, 0.0), (0.4, 0.4)), ((0.0, 0.0), (0.6, 0.4)), ((0.6, 0.0), (0.9, 0.4)), ((0.6, 0.6), (0.9, 0.9))):
        (a0, a1), (b0, b1) = box
        S, T = np.meshgrid(np.linspace(a0, b0, 31), np.linspace(a1, b1, 31))
        vals = ((S < 0.5) & (T < 0.5)).astype(float)
        lo = system.delta(z, z, [a0, a1], z, [b0, b1])[0]
        hi = system.delta(z, z, [b0, b1], z, [a0, a1])[0]
        assert (lo, hi) == (vals.min(), vals.max())


@pytest.mark.parametrize("r", [0.3, 0.7, 1.5, 2.5])
@pytest.mark.parametrize("method", ["natural", "best"])
def test_real_power_with_a_positive_exponent_is_tight_at_the_domain_edge(r, method):
    # t**r is increasing on [0, 1] for r > 0: the exact range is [0, 1], with no pole at 0
    lo, hi = _jac_ends(lambda t: t**r, 1, [0.0], [1.0], method=method)
    assert (lo, hi) == (0.0, 1.0)


def test_all_constant_components_are_broadcast_to_the_batch():
    # no component depends on x or w: the generated code returns scalars, the batch must be restored
    system = mixed_monotone(lambda x, u, w: [ca.SX(1.5), 2.0 * u[0]], 2, 1, 1)
    X, W = np.zeros((4, 2)), np.zeros((4, 1))
    out = system.delta(X, [0.5], W, X + 1.0, W + 1.0)
    assert out.shape == (4, 2)
    assert np.all(out == np.array([1.5, 1.0]))
    lo, hi = system.embedding(X, X + 1.0, [0.5], W, W + 1.0)
    assert lo.shape == hi.shape == (4, 2)
    assert np.all(hi == np.array([1.5, 1.0]))
    U = np.array([[0.5], [1.0], [-1.0]])  # a batch carried by u only
    out_u = system.delta(np.zeros(2), U, np.zeros(1), np.ones(2), np.ones(1))
    assert out_u.shape == (3, 2)
    assert out_u[:, 1] == pytest.approx([1.0, 2.0, -2.0])
